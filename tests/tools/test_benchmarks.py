"""The benchmarks run (on the smallest settings) and write the fields their page tables read."""

from tools.benchmarks import stop_rule


def test_the_stop_rule_benchmark_measures_every_variant_it_is_given():
    variants = (("fast", "chil-fast", {}), ("paper, target", "chil", {"target_bits": 9.0}))
    rows = stop_rule.run("paper", 1, variants)
    assert [r["variant"] for r in rows] == ["fast", "paper, target"]
    for r in rows:
        assert r["outcome"] in ("REACHED", "NOT_REACHED", "INFEASIBLE", "FAULT")
        assert r["programming_raw_readings"] >= r["programming_readings"] > 0 and r["programming_lab_time_s"] > 0
    assert rows[0]["bits"] >= 9.0 and rows[0]["outcome"] == "REACHED"  # the default method on the paper's chip
