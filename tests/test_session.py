"""The front door: chil.prepare(chip) -> Session; program, save / load, report, errors."""

import json

import numpy as np
import pytest

import chil
from chil.twin import make_twin, paper_4x4


@pytest.fixture(scope="module")
def session():
    return chil.prepare(make_twin(paper_4x4(), seed=0))


def test_prepare_then_program_reaches_9_bits_with_the_default_method(session):
    target = np.random.default_rng(1).uniform(0.05, 0.9, (4, 4))
    res = session.program(target)
    assert res.method == "chil-fast" and res.reached and res.bits >= 9.0
    assert res.calibration.spectra == session.calibration.spectra > 0  # the preparation's cost is reported
    assert session.preparation == "check: fast" and session.plan is None  # the default checked: no bring-up needed
    assert set(session.cost) == {"model", "init", "model_counters", "init_counters"}


def test_the_paper_rule_and_options_go_through_program(session):
    target = np.full((4, 4), 0.5)
    res = session.program(target, method="chil", max_iterations=3)
    assert res.method == "chil" and int(np.max(res.iterations)) <= 3
    with pytest.raises(ValueError, match="unknown option"):
        session.program(target, no_such_option=1)


def test_a_saved_preparation_programs_the_same_chip_again(session, tmp_path):
    path = tmp_path / "prep.json"
    session.save(path)
    saved = json.loads(path.read_text())
    assert saved["schema"] == chil.session.SESSION_SCHEMA and saved["chip"]["rows"] == 4
    again = chil.Session.load(path, make_twin(paper_4x4(), seed=0))
    np.testing.assert_array_equal(again.init.p_mA2, session.init.p_mA2)
    assert again.model == session.model and again.preparation == "loaded"
    assert again.calibration.spectra == session.calibration.spectra
    res = again.program(np.random.default_rng(2).uniform(0.05, 0.9, (4, 4)))
    assert res.reached


def test_a_preparation_for_another_bank_or_a_bad_file_is_refused(session, tmp_path):
    path = tmp_path / "prep.json"
    session.save(path)
    from chil.twin import generated_bank

    with pytest.raises(ValueError, match=r"4 x 4 bank; this chip is 2 x 2"):
        chil.Session.load(path, make_twin(generated_bank(rows=2, cols=2), seed=0))
    (tmp_path / "other.json").write_text('{"schema": "something else"}')
    with pytest.raises(ValueError, match="not a chil preparation"):
        chil.Session.load(tmp_path / "other.json", session.chip)
    broken = json.loads(path.read_text())
    del broken["init"]
    (tmp_path / "broken.json").write_text(json.dumps(broken))
    with pytest.raises(ValueError, match="missing or malformed field 'init'"):
        chil.Session.load(tmp_path / "broken.json", session.chip)
    with pytest.raises(ValueError, match="does not exist"):
        chil.Session.load(tmp_path / "nothing.json", session.chip)


def test_the_report_says_what_the_preparation_found(session):
    text = session.report()
    assert f"ring {session.model.ring}" in text and "spectra" in text and "mA" in text


def test_bad_preparation_arguments_are_clear_errors():
    chip = make_twin(paper_4x4(), seed=0)
    with pytest.raises(ValueError, match="unknown preparation 'quick'; allowed: fast, paper"):
        chil.prepare(chip, preparation="quick")
    with pytest.raises(ValueError, match="plan file .* does not exist|does not exist"):
        chil.prepare(chip, plan="no-such-plan.json")
