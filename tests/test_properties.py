"""Property-based tests (hypothesis): limits, no NaN setpoints, statuses vs history, record round trips."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chil.control import program
from chil.control.result import Outcome, StopReason
from chil.experiments.pipeline import trial_chip
from chil.metrics import bits_from_rmse
from chil.records import load_program, record_program
from chil.twin import faults as F

SETTINGS = settings(
    max_examples=12, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture]
)

FAULTS = st.sampled_from(["none", "open", "stuck", "nan", "inf", "saturation", "dropout", "coupling", "jump"])
METHODS = st.sampled_from(["chil-fast", "chil", "finite-difference", "dither"])


def _fault(kind, chip, rng):
    t0 = chip.counters.lab_time_s
    return {
        "none": None,
        "open": F.OpenHeater([(int(rng.integers(4)), int(rng.integers(4)))], shape=(4, 4)),
        "stuck": F.StuckHeater([(1, 1)], shape=(4, 4), p_mA2=float(rng.uniform(0, 100))),
        "nan": F.BadReadings(rows=[int(rng.integers(4))], probability=0.5, rng=rng),
        "inf": F.BadReadings(rows=[0, 3], value=np.inf),
        "saturation": F.DetectorSaturation(max_mW=float(rng.uniform(0.3, 0.9)) * chip.params.channel_power_mW),
        "dropout": F.LaserDropout(channels=[int(rng.integers(4))], probability=0.3, rng=rng),
        "coupling": F.CouplingLoss(loss_dB=float(rng.uniform(0.5, 6)), start_s=t0 + float(rng.uniform(0, 0.2))),
        "jump": F.TemperatureJump(jump_K=float(rng.uniform(-30, 30)), start_s=t0 + 0.05),
    }[kind]


def _run(prep, seed, kind, method="chil", **options):
    rng = np.random.default_rng(seed)
    targets = rng.uniform(0.0, 1.0, (3, 4, 4))
    chip = trial_chip(prep, 3, seed=seed)
    fault = _fault(kind, chip, rng)
    if fault is not None:
        chip.faults.append(fault)
    setpoints = []
    real_set = chip.set_controls

    def spy(p):
        setpoints.append(np.array(p, dtype=float))
        real_set(p)

    chip.set_controls = spy
    res = program(
        chip,
        targets,
        prep.model,
        method=method,
        p0_mA2=np.broadcast_to(prep.init.p_mA2, targets.shape),
        max_iterations=12,
        **options,
    )
    return res, setpoints, chip


@SETTINGS
@given(seed=st.integers(0, 2**31 - 1), kind=FAULTS, method=METHODS)
def test_setpoints_are_finite_and_within_limits(paper_prepared, seed, kind, method):
    res, setpoints, chip = _run(paper_prepared, seed, kind, method)
    lim = chip.limits
    for p in setpoints:
        assert np.all(np.isfinite(p))
        assert np.all(p >= 0) and np.all(p <= lim.p_max_mA2)
        assert np.all(lim.total_power(p) <= lim.total_power_mW * (1 + 1e-9))
    assert np.all(np.isfinite(res.p_mA2))


@SETTINGS
@given(seed=st.integers(0, 2**31 - 1), kind=FAULTS, method=METHODS, target_bits=st.one_of(st.none(), st.floats(5, 10)))
def test_statuses_are_consistent_with_the_history(paper_prepared, seed, kind, method, target_bits):
    res, _, _ = _run(paper_prepared, seed, kind, method, target_bits=target_bits)
    h = res.history
    assert np.all(res.iterations <= 12) and len(h) <= 13
    # history RMSE is the RMSE over the rings it says it counted
    for k in range(len(h)):
        for t in range(3):
            m = h.healthy[k, t]
            if m.any():
                expected = np.sqrt(np.mean((h.weights[k, t][m] - res.target[t][m]) ** 2))
                assert np.isclose(h.rmse[k, t], expected)
    for t, (reason, outcome) in enumerate(zip(res.trial_stop_reason, res.trial_outcome, strict=True)):
        last = int(res.iterations[t])
        if reason is StopReason.TARGET_REACHED:
            assert bits_from_rmse(h.rmse[last, t]) >= target_bits + res.options["margin_bits"]
        if reason is StopReason.MAX_ITERATIONS:
            assert last == 12
        trial_flags = [k for k in res.flagged_rings if k[0] == t]
        if outcome is Outcome.FAULT:  # hardware evidence only: flagged rings, no light at all, an instrument error
            no_light = not np.any(h.usable[-1, t])
            assert trial_flags or no_light or reason is StopReason.INSTRUMENT_ERROR
        assert (outcome is Outcome.REACHED) == bool(res.reached_per_trial()[t])
        if outcome is Outcome.REACHED:
            assert res.bits_per_trial()[t] >= res.requested_bits
    assert res.reached == all(res.reached_per_trial())


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1), kind=FAULTS)
def test_records_round_trip(paper_prepared, tmp_path_factory, seed, kind):
    res, _, _ = _run(paper_prepared, seed, kind)
    folder = tmp_path_factory.mktemp("rec")
    record_program(folder, res, config={"kind": kind}, seed=seed)
    back = load_program(folder)
    assert back.outcome is res.outcome and back.trial_outcome == res.trial_outcome
    assert back.stop_reason is res.stop_reason and back.trial_stop_reason == res.trial_stop_reason
    assert back.flagged_rings == res.flagged_rings and back.common_mode == res.common_mode
    assert np.array_equal(back.weights, res.weights, equal_nan=True)
    assert np.array_equal(back.history.weights, res.history.weights, equal_nan=True)
    assert np.array_equal(back.history.rmse, res.history.rmse, equal_nan=True)


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=5),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=8), kids, max_size=4),
    max_leaves=12,
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(content=JSON_VALUES)
def test_any_target_json_is_loaded_or_rejected_with_the_file_name(tmp_path_factory, content):
    import json

    from chil.experiments.targets import load_target_file

    f = tmp_path_factory.mktemp("t") / "target.json"
    f.write_text(json.dumps(content))
    try:
        t = load_target_file(f, (4, 4))
    except ValueError as e:
        assert str(f) in str(e)
    else:
        assert t.shape == (4, 4) and np.all((t >= 0) & (t <= 1))


MODEL_FIELDS = st.fixed_dictionaries(
    {"schema": st.just("chil.one-ring-model/1")},
    optional={
        k: JSON_VALUES for k in ("gamma_nm_per_mA2", "g_min_per_mA2", "g_max_per_mA2", "p_switch_mA2", "ring", "data")
    },
)


@settings(max_examples=40, deadline=None)
@given(d=MODEL_FIELDS)
def test_any_model_json_is_loaded_or_rejected_with_the_source(d):
    import json

    from chil.control import OneRingModel

    try:
        m = OneRingModel.from_json(json.dumps(d), source="m.json")
    except ValueError as e:
        assert str(e).startswith("m.json: ")
    else:
        assert 0 < m.g_min_per_mA2 < m.g_max_per_mA2 and m.gamma_nm_per_mA2 > 0


@SETTINGS
@given(seed=st.integers(0, 2**31 - 1), kind=FAULTS, iterations=st.floats(2.0, 40.0))
def test_runs_end_within_the_lab_time_limit(paper_prepared, seed, kind, iterations):
    p = paper_prepared.chip.params
    per_iteration = p.settle_time_s + p.cols * p.integration_time_s * p.n_average
    limit = iterations * per_iteration
    res, _, _ = _run(paper_prepared, seed, kind, max_lab_time_s=limit)
    assert res.counters.lab_time_s <= limit + 1e-9
    assert np.all(res.iterations <= 12)


@SETTINGS
@given(
    st.integers(0, 2**31 - 1),
    st.floats(50.0, 2000.0),
    st.floats(0.0, 0.8),
)
def test_projection_onto_the_limits_keeps_fixed_rings_and_the_budget(seed, budget_mW, share_fixed):
    """ChipLimits.clip(p, fixed=...): within every ring's limit and the total budget; rings that must not move do
    not, while they fit in the budget (the others make room)."""
    from chil.chip import ChipLimits

    rng = np.random.default_rng(seed)
    limits = ChipLimits(np.full((3, 4), 100.0), rng.uniform(300.0, 460.0, (3, 4)), budget_mW)
    p = rng.uniform(-10.0, 120.0, (2, 3, 4))
    fixed = rng.uniform(size=p.shape) < share_fixed
    out = limits.clip(p, fixed=fixed)
    assert np.all(out >= 0) and np.all(out <= 100.0) and np.all(limits.total_power(out) <= budget_mW * (1 + 1e-9))
    within = np.clip(p, 0.0, 100.0)
    fits = limits.total_power(np.where(fixed, within, 0.0)) <= budget_mW * (1 - 1e-9)
    np.testing.assert_allclose(
        np.where(fixed & fits[:, None, None], out, 0), np.where(fixed & fits[:, None, None], within, 0)
    )
    np.testing.assert_array_equal(limits.clip(within * 0.0), within * 0.0)
