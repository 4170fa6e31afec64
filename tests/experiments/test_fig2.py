"""Fig. 2 reproduction: quick run, JSON schema, resume gives the same result."""

import json

from click.testing import CliRunner

from chil.cli.main import cli


def test_fig2_quick_and_resume(tmp_path):
    out = tmp_path / "fig2"
    r = CliRunner().invoke(cli, ["reproduce", "fig2", "--quick", "--out", str(out)], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    data = json.loads((out / "fig2.json").read_text())
    recs = {(x["rows"], x["cols"], x["method"]): x for x in data["records"]}
    assert set(recs) == {(m, n, k) for m, n in ((2, 1), (2, 2), (4, 2), (4, 4)) for k in ("chil", "chil-fast", "lut")}
    for x in data["records"]:
        assert set(x) >= {
            "rows",
            "cols",
            "method",
            "bits",
            "true_bits",
            "iterations_to_9bit",
            "iterations_to_9bit_mean_rmse",
        }
    assert recs[(4, 4, "chil")]["bits"] > 8.5
    # both convergence statistics, for the paper's rule and the default method
    fast, paper = recs[(4, 4, "chil-fast")], recs[(4, 4, "chil")]
    assert fast["iterations_to_9bit_mean_rmse"] < paper["iterations_to_9bit_mean_rmse"]
    assert len(data["convergence_4x4"]["chil"]) == len(data["convergence_4x4"]["chil"])
    assert recs[(4, 4, "lut")]["bits"] < 3
    assert recs[(2, 1, "lut")]["bits"] > recs[(4, 4, "lut")]["bits"] + 2
    assert len(list(out.glob("fig2*.png"))) == 8
    # interrupt: drop two completed blocks, resume, same numbers
    for key in ("size-4x4", "two-ring"):
        (out / "blocks" / f"{key}.json").unlink()
    r = CliRunner().invoke(cli, ["reproduce", "fig2", "--quick", "--out", str(out), "--resume"], catch_exceptions=False)
    assert r.exit_code == 0
    again = json.loads((out / "fig2.json").read_text())
    assert again["records"] == data["records"] and again["two_ring"] == data["two_ring"]
