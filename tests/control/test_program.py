"""program(): every registered method through one API, target validation, options, exit-code semantics."""

import numpy as np
import pytest

import catalogue
from chil.control import DEFAULT_METHOD, METHODS, ProgramResult, program
from chil.experiments.targets import random_targets


def test_every_registered_method_programs_through_the_same_api(paper_prepared):
    target = random_targets(np.random.default_rng(31), (4, 4))
    for name in METHODS:
        chip = catalogue.make("paper")
        res = program(chip, target, paper_prepared.model, method=name, p0_mA2=paper_prepared.init.p_mA2)
        assert isinstance(res, ProgramResult) and res.method == name and res.options["method"] == name
        assert np.all(np.isfinite(res.weights)) and res.counters.readings > 0
        assert set(res.summary()) >= {
            "method",
            "outcome",
            "stop_reason",
            "reached",
            "bits",
            "iterations",
            "programming",
        }


def test_the_default_method_is_the_best_one(paper_prepared):
    assert DEFAULT_METHOD == list(METHODS)[0]
    targets = random_targets(np.random.default_rng(32), (6, 4, 4))
    from chil.experiments.pipeline import run_trials

    fast, _ = run_trials(paper_prepared, targets, seed=32, target_bits=9.0)
    paper, _ = run_trials(paper_prepared, targets, method="chil", seed=32, target_bits=9.0)
    assert fast.method == DEFAULT_METHOD
    assert np.median(fast.iterations_to(9.0)) < np.median(paper.iterations_to(9.0))


def test_bad_targets_and_options_name_what_is_wrong(paper_prepared):
    chip = catalogue.make("paper")
    m = paper_prepared.model
    with pytest.raises(ValueError, match=r"target has shape \(3, 4\); this chip is 4 x 4"):
        program(chip, np.full((3, 4), 0.5), m)
    t = np.full((4, 4), 0.5)
    t[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf at \[\(1, 2\)\].*finite weights in \[0, 1\]"):
        program(chip, t, m)
    t[1, 2] = 1.3
    with pytest.raises(ValueError, match=r"must lie in \[0, 1\].*first outside at \(1, 2\).*clip_targets=True"):
        program(chip, t, m)
    with pytest.warns(UserWarning, match="clipped 1 weight"):
        res = program(chip, t, m, clip_targets=True, max_iterations=1)
    assert res.target.max() == 1.0
    t[1, 2] = 0.99
    with pytest.raises(ValueError, match=r"\[0.002, 0.97\] \(the weights this chip reaches\).*\(1, 2\)"):
        program(chip, t, m, reachable=(0.002, 0.97))
    with pytest.raises(ValueError, match="unknown option.*delta_mA2 for method 'chil'.*allowed: eta, max_step_mA2"):
        program(chip, np.full((4, 4), 0.5), m, method="chil", delta_mA2=1.0)
    with pytest.raises(ValueError, match="unknown programming method 'newton'; allowed: chil-fast, chil"):
        program(chip, np.full((4, 4), 0.5), m, method="newton")
    with pytest.raises(ValueError, match="max_lab_time_s must be > 0 s"):
        program(chip, np.full((4, 4), 0.5), m, max_lab_time_s=-1)
    with pytest.raises(ValueError, match=r"eta must be in \(0, 1\], got 2"):
        program(chip, np.full((4, 4), 0.5), m, eta=2)


def test_reached_means_the_requested_precision_not_the_stop_rule(paper_prepared):
    chip = catalogue.make("paper")
    target = random_targets(np.random.default_rng(33), (4, 4))
    res = program(
        chip,
        target,
        paper_prepared.model,
        method="chil",
        p0_mA2=paper_prepared.init.p_mA2,
        max_iterations=40,
        patience=40,
    )
    assert (
        res.stop_reason.name == "MAX_ITERATIONS" and res.bits >= 9.0 and res.reached
    )  # ended by the limit, yet reached
    res = program(
        chip,
        target,
        paper_prepared.model,
        method="chil",
        p0_mA2=paper_prepared.init.p_mA2,
        max_iterations=40,
        requested_bits=14.0,
    )
    assert not res.reached


def test_the_method_sees_the_channels_the_chip_has_now(monkeypatch):
    """A channel plan retunes the lasers after the one-ring model was taken: chil-fast's row model (the other
    rings' tails) must use the channels the chip has now, not those the model recorded."""
    from chil.control.methods.chil_fast.chil_fast import ChilFast
    from chil.control.model.build import build_model

    chip = catalogue.make("paper")
    model = build_model(chip)
    chip.set_channel_wavelengths(chip.channel_wavelengths_nm + 0.2)
    seen = {}
    init = ChilFast.init

    def spy(self, problem, p0_mA2, *, hint=None):
        seen["channels"] = problem.channels_nm
        return init(self, problem, p0_mA2, hint=hint)

    monkeypatch.setattr(ChilFast, "init", spy)
    program(chip, np.full((4, 4), 0.5), model, max_iterations=1)
    np.testing.assert_allclose(seen["channels"], chip.channel_wavelengths_nm)
    assert not np.allclose(seen["channels"], model.data["channel_wavelengths_nm"])
