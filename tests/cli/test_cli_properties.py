"""The whole class of bad input, over the CLI (hypothesis): whatever values any option of any command is given --
NaN, inf, negatives, empty strings, complex numbers, text, paths under a file, existing records, damaged records --
the exit code is one of the documented ones (0, 2, 3, 4, 130), never 1 or a traceback, and a failed command leaves
no half-written folder or file behind (and an existing record untouched).

Small banks and short runs keep it fast: the commands that would run for minutes when every value is good
(figures, studies) are only given values among which one is bad.
"""

import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chil.cli.main import cli
from chil.records import RunRecord

DOCUMENTED = {0, 2, 3, 4, 130}

BAD = ["nan", "inf", "-inf", "-1", "1e400", "", "abc", "1+2j", "-0.5", "1e9", "1,nan", " "]
GOOD = ["0.5", "1", "2", "9", "3"]
VALUES = st.sampled_from(BAD + GOOD)
#: Values no option accepts (for the long commands, which must fail at the door).
BAD_ONLY = st.sampled_from(["nan", "inf", "-inf", "1e400", "", "abc", "1+2j", " ", "1,nan"])
#: Output paths: new, under a file, a file where a folder goes, an existing record, an empty folder.
OUT = st.sampled_from(["{tmp}/new", "{tmp}/a/b/new", "{file}/sub", "{file}", "{rec}", "{empty}"])
PARAMS = st.sampled_from(["q_loaded=nan", "ambient_offset_K=1e9", "crosstalk_scale=1", "nosuch=1", "x", "rows=2.5"])
TARGETS = st.sampled_from(["random", "{file}", "{tmp}/none.npy", "{complex}", "{nan}", "{wrong}"])


def _options(pool: dict):
    """A strategy of option lists: a subset of ``pool``'s options, each with a drawn value."""
    names = sorted(pool)
    return st.lists(st.sampled_from(names), unique=True, max_size=len(names)).flatmap(
        lambda chosen: st.tuples(*[st.tuples(st.just(n), pool[n]) for n in chosen]) if chosen else st.just(())
    )


COMMANDS = {
    "program": (
        ["program", "--rows", "1", "--cols", "2", "--max-iterations", "4"],
        {
            "--target-bits": VALUES,
            "--patience": VALUES,
            "--max-lab-time": VALUES,
            "--average": VALUES,
            "--seed": VALUES,
            "--param": PARAMS,
            "--target": TARGETS,
            "--record": OUT,
            "--plan": st.sampled_from(["none", "{file}", "{tmp}/missing.json"]),
            "--prep": st.sampled_from(["{file}", "{tmp}/missing.json", "{rec}/prep.json"]),
        },
        set(),
    ),
    "sweep": (
        ["sweep", "--chips", "1", "--trials", "1", "--rows", "1", "--cols", "2", "--scheduler", "serial"],
        {
            "--param": st.sampled_from(["crosstalk_scale", "fab_resonance_sigma_nm", "nosuch"]),
            "--values": VALUES,
            "--out": OUT,
            "--set": PARAMS,
            "--scheduler-timeout": VALUES,
        },
        {"--param", "--values", "--out"},
    ),
    "sweep-table": (
        ["sweep-table"],
        {"--records": st.sampled_from(["a={tmp}", "a={rec}", "={tmp}", "a", "a={corrupt}"]), "--yield-bits": VALUES},
        {"--records"},
    ),
    "compare": (
        ["compare", "--methods", "lut", "--trials", "1"],
        {"--sizes": st.sampled_from(["2", "3", "", "nan", "2,x"]), "--temperatures": VALUES, "--out": OUT},
        {"--out", "--sizes"},
    ),
    "track": (
        ["track", "--rows", "1", "--cols", "2", "--duration", "1"],
        {
            "--threshold-bits": VALUES,
            "--stop-bits": VALUES,
            "--duty-cycle": VALUES,
            "--profile": st.sampled_from(["constant:1", "ramp:nan/min", "walk:0.01", "step:2@0.5", "bogus", "ramp:1"]),
            "--out": OUT,
        },
        {"--out"},
    ),
    "plan": (
        ["plan", "--rows", "1", "--cols", "2"],
        {"--target-range": st.sampled_from(["0.1,0.8", "0.9,0.1", "nan,1", "0,2", "x"]), "--out": OUT},
        {"--out"},
    ),
    "calibrate": (["calibrate", "--rows", "1", "--cols", "2"], {"--out": OUT, "--ring": VALUES}, {"--out"}),
    "params": (["params"], {"--param": PARAMS, "--preset": st.sampled_from(["paper-4x4", "nosuch"])}, set()),
}

#: Commands that run for minutes when every value is good: always given one bad value.
LONG = {
    "reproduce figs3": ("--delta-T", "--target"),
    "reproduce fig4": ("--entries", "--sizes"),
    "reproduce fig5": ("--ramp",),
    "study peer-tuning": ("--set",),
    "study fig2i-causes": ("--set",),
}


@st.composite
def invocations(draw):
    """(argv, the options drawn) of one command invocation."""
    if draw(st.integers(0, 4)) == 0:  # the long commands, one bad value each
        name = draw(st.sampled_from(sorted(LONG)))
        option = draw(st.sampled_from(LONG[name]))
        value = draw(BAD_ONLY)
        if option == "--set":
            value = draw(st.sampled_from(["targets", "seed", "variants", "nosuch", "etas"])) + "=" + value
        return [*name.split(), "--out", draw(OUT), option, value]
    if draw(st.integers(0, 6)) == 0:
        kind = draw(st.sampled_from(["resume", "plot"]))
        return [kind, draw(st.sampled_from(["{tmp}/none", "{file}", "{empty}", "{junk}", "{trunc}", "{rec}/run.json"]))]
    name = draw(st.sampled_from(sorted(COMMANDS)))
    base, pool, required = COMMANDS[name]
    argv = list(base)
    for option, value in draw(_options(pool)):
        argv += [option, value]
    for option in required - set(argv):
        argv += [option, draw(pool[option])]
    return argv


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    """A complete programming record (copied into every example's folder as {rec})."""
    rec = tmp_path_factory.mktemp("records") / "rec"
    r = CliRunner().invoke(cli, ["program", "--rows", "1", "--cols", "2", "--record", str(rec)])
    assert r.exit_code == 0, r.output
    return rec


def _scene(tmp: Path, record: Path) -> dict:
    """The files and folders of one example: a plain file, an empty folder, an existing record, damaged ones."""
    (tmp / "file").write_text("not a record")
    (tmp / "empty").mkdir()
    shutil.copytree(record, tmp / "rec")
    shutil.copytree(record, tmp / "trunc")
    (tmp / "trunc" / "result.npz").write_bytes((record / "result.npz").read_bytes()[:50])
    (tmp / "junk").mkdir()
    (tmp / "junk" / "run.json").write_text('{"schema": "chil.run/1", "command": "sweep", "config": {"cli": {"x": 1}}}')
    (tmp / "corrupt").mkdir()
    (tmp / "corrupt" / "sweep.csv").write_bytes(b"name,value\n\x00\xff,\n")
    np.save(tmp / "complex.npy", np.full((1, 2), 0.5 + 1j))
    np.save(tmp / "nan.npy", np.full((1, 2), np.nan))
    np.save(tmp / "wrong.npy", np.full((3, 3), 0.5))
    names = ("file", "empty", "rec", "trunc", "junk", "corrupt")
    return {
        "tmp": str(tmp),
        **{n: str(tmp / n) for n in names},
        **{k: str(tmp / f"{k}.npy") for k in ("complex", "nan", "wrong")},
    }


def _snapshot(tmp: Path) -> dict:
    return {str(p.relative_to(tmp)): p.read_bytes() for p in sorted(tmp.rglob("*")) if p.is_file()}


def _whole(tmp: Path, path: Path) -> bool:
    """A file that belongs to a complete or interrupted run record, or is itself a whole JSON record."""
    for folder in path.parents:
        if folder == tmp.parent:
            break
        if (folder / "run.json").is_file():
            meta = json.loads((folder / "run.json").read_text())
            return bool(meta.get("complete") or meta.get("status") == "interrupted")
    try:
        return "schema" in json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError):
        return False


def _half_written(tmp: Path, before: dict, code: int) -> list:
    """What a failed command left that is not a whole record: temporary files, set-aside records, new files
    outside a complete or interrupted record, changes to what was there."""
    left = []
    for p in tmp.rglob("*"):
        if ".tmp" in p.name or ".replaced-" in p.name or p.name.startswith(".write-check-"):
            left.append(str(p))
    after = _snapshot(tmp)
    changed = [k for k in before if k in after and after[k] != before[k] and not k.startswith("rec/plots")]
    new = [k for k in after if k not in before and not k.startswith(("rec/plots/", "trunc/plots/"))]
    if code != 0:
        left += changed
        for k in new:
            if not _whole(tmp, tmp / k):
                left.append(k)
    return left


@settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(invocation=invocations())
def test_no_input_gives_exit_1_or_a_traceback_or_a_half_written_record(invocation, record):
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        names = _scene(tmp, record)
        argv = [a.format(**names) for a in invocation]
        before = _snapshot(tmp)
        r = CliRunner().invoke(cli, argv)
        assert r.exit_code in DOCUMENTED, (argv, r.output[-3000:])
        assert r.exception is None or isinstance(r.exception, SystemExit), (argv, repr(r.exception))
        assert "Traceback" not in r.output, (argv, r.output[-3000:])
        assert not _half_written(tmp, before, r.exit_code), (argv, _half_written(tmp, before, r.exit_code))
        assert RunRecord.open(tmp / "rec").meta["complete"]  # the existing record is whole
