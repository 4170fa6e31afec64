"""Property: no sequence of BenchChip or driver calls makes an emulated heater exceed its ring's limit, and
every error or signal leaves every heater at zero (read back), reached in steps of at most ``ramp_step_mA``."""

import os
import signal

import numpy as np
from benchfiles import local_chip, small_bench_dict
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chil.bench import BenchInterrupted, HeaterFault
from chil.chip import LimitError

GRID = np.arange(1541.4, 1541.9, 0.002)
current = st.floats(-40.0, 160.0, allow_nan=False)
OPS = st.lists(
    st.one_of(
        st.tuples(st.just("set"), st.lists(st.floats(-20.0, 160.0, allow_nan=False), min_size=2, max_size=2)),
        st.tuples(st.just("driver"), st.sampled_from([1, 2]), current),
        st.tuples(st.just("measure"), st.floats(0.0, 1.0)),
        st.tuples(st.just("spectrum"), st.just(None)),
        st.tuples(st.just("behind"), st.sampled_from([1, 2]), st.floats(0.0, 9.9)),
    ),
    max_size=7,
)


class Stop(Exception):
    pass


def _run(chip, vb, ops, ending):
    for op in ops:
        try:
            if op[0] == "set":
                chip.set_controls(np.array(op[1]).reshape(2, 1))
            elif op[0] == "driver":  # a script writing through the driver: the channel's own limit applies
                steps = vb.max_step_mA  # (its own step, not a chil ramp)
                try:
                    chip.source.channel(op[1]).current_mA = op[2]
                finally:
                    vb.max_step_mA = steps
            elif op[0] == "measure":
                chip.measure(np.array([op[1]]))
            elif op[0] == "spectrum":
                chip.read_spectra(GRID)
            else:  # a colleague at the instrument's front panel, within the limit
                steps = vb.max_step_mA
                vb.handle("heaters", f":SOUR{op[1]}:CURR {op[2] * 1e-3:.6e}")
                vb.max_step_mA = steps
        except LimitError:
            pass
        except ValueError as e:  # an input the VOA cannot reach
            assert "attenuation" in str(e)
    if ending == "error":
        raise Stop("boom")
    if ending == "ctrl-c":
        raise KeyboardInterrupt
    if ending in ("SIGTERM", "SIGHUP"):
        os.kill(os.getpid(), getattr(signal, ending))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    ops=OPS,
    ending=st.sampled_from(["normal", "error", "ctrl-c", "SIGTERM", "SIGHUP"]),
    found=st.one_of(st.none(), st.floats(10.5, 60.0)),
)
def test_no_sequence_exceeds_a_limit_and_every_ending_is_zero(ops, ending, found):
    faults = [] if found is None else [f"heater-above-limit:heaters:2={found:.3f}"]
    chip, vb = local_chip(small_bench_dict(), faults=faults)
    behind = any(op[0] == "behind" for op in ops)
    try:
        with chip:
            _run(chip, vb, ops, ending)
    except (Stop, KeyboardInterrupt) as e:
        assert ending != "normal"
        assert not isinstance(e, BenchInterrupted) or e.signal_name == ending
    except HeaterFault:  # a current changed behind chil's back is found at the next update
        assert behind
    else:
        assert ending == "normal"
    assert vb.violations == []  # no channel ever rose above its ring's limit
    np.testing.assert_allclose(vb.heater_currents_mA(), 0.0, atol=1e-9)
    np.testing.assert_allclose([o.set_A for o in vb.outputs()], 0.0, atol=1e-12)  # the setpoints read back zero
    if not behind:  # chil ramps from what it knows; a change behind its back is caught, not foreseen
        assert vb.max_step_mA <= 1.0 + 1e-9  # every change chil made was a ramp step
