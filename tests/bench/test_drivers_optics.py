"""Replay tests (pymeasure ``expected_protocol``) of the power-meter, laser and VOA drivers."""

import numpy as np
import pytest
from pymeasure.test import expected_protocol
from pyvisa.util import to_ieee_block

from chil.bench import (
    N7776C,
    InstrumentError,
    Keysight816x,
    KeysightN77xx,
    KeysightN776x,
    OverRangeError,
    ThorlabsPM100,
)
from chil.bench.drivers.meter import check_power


def _block(values, datatype="f"):
    return to_ieee_block(np.asarray(values, dtype="<f4" if datatype == "f" else "<f8"), datatype, False)


# ------------------------------------------------------------------------------------ N77xx
def _configure_port(n):
    return [
        (f":SENS{n}:FUNC:STAT LOGG,STOP", None),
        (f":TRIG{n}:INP IGN", None),
        (f":INIT{n}:CONT 0", None),
        (f":SENS{n}:POW:UNIT 1", None),
        (f":SENS{n}:POW:RANG:AUTO 0", None),
        (f":SENS{n}:POW:RANG 0DBM", None),
        (f":SENS{n}:POW:WAV 1.543000E-06", None),
    ]


def test_n77xx_configure_sets_the_trigger_state_of_every_port():
    pairs = [p for n in (1, 2, 3, 4) for p in _configure_port(n)]
    pairs += [(f":SENS{n}:POW:ATIM 1.000000E-03", None) for n in (1, 2, 3, 4)]
    with expected_protocol(KeysightN77xx, pairs, model="N7744C") as d:
        d.configure_meter(["1", "2"], range_dBm=0, wavelength_nm=1543.0, averaging_time_s=1e-3)


def test_n77xx_read_is_one_read_pow_all_block():
    with expected_protocol(KeysightN77xx, [(":READ:POW:ALL?", _block([1e-5, 2e-5, 3e-5, 4e-5]))]) as d:
        np.testing.assert_allclose(d.read_powers_W(["2", "4"]), [2e-5, 4e-5], rtol=1e-6)
    with expected_protocol(KeysightN77xx, [(":READ:POW:ALL?", _block([1e-5, 2e-5]))]) as d:
        with pytest.raises(InstrumentError, match="expected 4"):
            d.read_powers_W(["1"])


def test_n77xx_arms_every_port_before_logging_starts():
    pairs = [(f":SENS{n}:FUNC:STAT LOGG,STOP", None) for n in (1, 2, 3, 4)]
    for n in (1, 2, 3, 4):
        pairs += [(f":SENS{n}:FUNC:PAR:LOGG 1500,2.500000E-05", None), (f":TRIG{n}:INP SME", None)]
    pairs += [
        (":SENS1:FUNC:STAT LOGG,STAR", None),
        (":SENS3:FUNC:STAT LOGG,STAR", None),
        (":SENS1:FUNC:STAT?", "LOGGING_STABILITY,PROGRESS"),
        (":SENS3:FUNC:STAT?", "LOGGING_STABILITY,PROGRESS"),
        (":SENS1:FUNC:RES?", _block([1e-6, 2e-6])),
        (":SENS3:FUNC:RES?", _block([3e-6, 4e-6])),
    ]
    with expected_protocol(KeysightN77xx, pairs) as d:
        d.arm_logging(["1", "3"], 1500, 2.5e-5)
        logged = d.logged_W(["1", "3"])
        np.testing.assert_allclose(logged, [[1e-6, 2e-6], [3e-6, 4e-6]], rtol=1e-6)


def test_n77xx_a_port_that_does_not_arm_raises():
    pairs = [(f":SENS{n}:FUNC:STAT LOGG,STOP", None) for n in (1, 2, 3, 4)]
    for n in (1, 2, 3, 4):
        pairs += [(f":SENS{n}:FUNC:PAR:LOGG 10,1.000000E-04", None), (f":TRIG{n}:INP SME", None)]
    pairs += [(":SENS1:FUNC:STAT LOGG,STAR", None), (":SENS1:FUNC:STAT?", "NONE,COMPLETE")]
    with expected_protocol(KeysightN77xx, pairs) as d:
        with pytest.raises(InstrumentError, match="did not arm"):
            d.arm_logging(["1"], 10, 1e-4)


@pytest.mark.parametrize(
    "action",
    [
        lambda d: setattr(d.port(1), "averaging_time_s", 20.0),
        lambda d: setattr(d.port(1), "range_dBm", -15),
        lambda d: setattr(d.port(1), "wavelength_nm", 1100.0),
        lambda d: setattr(d.port(1), "trigger_input", "SOFT"),
        lambda d: d.port(1).set_logging(0, 1e-4),
        lambda d: d.port(1).set_logging(10, 1e-9),
        lambda d: d.port(5),
    ],
)
def test_n77xx_validators_raise_before_writing(action):
    with expected_protocol(KeysightN77xx, [], model="N7744A") as d:
        with pytest.raises(ValueError):
            action(d)


def test_over_range_markers_and_the_range_limit():
    with pytest.raises(OverRangeError):
        check_power([1e-6, 9.91e37], range_dBm=None, where="pm")
    with pytest.raises(OverRangeError):
        check_power([1e-6, float("nan")], range_dBm=None, where="pm")
    with pytest.raises(OverRangeError, match="reading 1"):
        check_power([1e-6, 2.5e-3], range_dBm=0, where="pm")  # 2.5 mW on the 0 dBm range (reads to ~2 mW)
    np.testing.assert_allclose(check_power([1e-6, 1.9e-3], range_dBm=0, where="pm"), [1e-6, 1.9e-3])


# ------------------------------------------------------------------------------------ 816x modules
def _pairs_block(values):
    from pyvisa.util import to_ieee_block

    return to_ieee_block(values, "H", False).decode("latin-1")


def test_816x_master_slave_rules_and_one_read_per_mainframe():
    """Issue 21 case 5: master-only settings (averaging time, range mode, input trigger, continuous triggering,
    logging) go to channel 1 only - the 81635A's slave head refuses them (User's Guide Table 2; Programming
    Guide "dual sensors") - and every head is read by one ``:READ1:POW:ALL?`` (slot, channel order from
    ``:READ1:POW:ALL:CONF?``). The code before sent every setting and a ``:READ`` to ``:CHAN2``."""
    pairs = [
        (":READ1:POW:ALL:CONF?", _pairs_block([1, 1, 1, 2, 2, 1])),
        (":TRIG:CONF DEF", None),
        (":SENS1:CHAN1:FUNC:STAT LOGG,STOP", None),
        (":TRIG1:CHAN1:INP IGN", None),
        (":INIT1:CHAN1:CONT 0", None),
        (":SENS1:CHAN1:POW:RANG:AUTO 0", None),
    ]
    for m in (1, 2):
        pairs += [
            (f":SENS1:CHAN{m}:POW:UNIT 1", None),
            (f":SENS1:CHAN{m}:POW:RANG -10DBM", None),
            (f":SENS1:CHAN{m}:POW:WAV 1.550000E-06", None),
        ]
    pairs += [
        (":SENS1:CHAN1:POW:ATIM 1.000000E-03", None),
        (":READ1:POW:ALL?", _block([1.2e-5, 3.4e-6, 7.0e-7])),
    ]
    with expected_protocol(Keysight816x, pairs, slots={1: "81635A", 2: "81634B"}) as d:
        assert list(d.sensors) == ["1.1", "1.2", "2.1"]
        d.configure_meter(["1.1", "1.2"], range_dBm=-10, wavelength_nm=1550.0, averaging_time_s=1e-3)
        np.testing.assert_allclose(d.read_powers_W(["1.2", "1.1"]), [3.4e-6, 1.2e-5])
        values = {"averaging_time_s": 1e-3, "auto_range": False, "trigger_input": "SME", "continuous": False}
        for setting, value in values.items():
            with pytest.raises(ValueError, match="slave head"):  # refused before anything is sent
                setattr(d.sensor("1.2"), setting, value)


def test_816x_slave_reads_with_fetch_and_a_missing_head_is_named():
    with expected_protocol(
        Keysight816x,
        [(":READ1:CHAN1:POW?", "+1.0E-05"), (":FETC1:CHAN2:POW?", "+2.0E-06")],
        slots={1: "81635A"},
    ) as d:
        assert d.sensor("1.1").power_W == pytest.approx(1e-5)
        assert d.sensor("1.2").power_W == pytest.approx(2e-6)
    with expected_protocol(Keysight816x, [(":READ1:POW:ALL:CONF?", _pairs_block([1, 1]))], slots={1: "81635A"}) as d:
        with pytest.raises(InstrumentError, match="no power-meter head 1.2"):
            d.configure_meter(["1.1"], range_dBm=-10, wavelength_nm=1550.0, averaging_time_s=1e-3)
    with pytest.raises(ValueError, match="unknown power-meter module"):
        with expected_protocol(Keysight816x, [], slots={1: "81600B"}):
            pass


def test_816x_logging_per_head():
    pairs = [
        (":SENS2:CHAN1:FUNC:STAT LOGG,STOP", None),
        (":SENS2:CHAN1:FUNC:PAR:LOGG 5,1.000000E-04", None),
        (":TRIG2:CHAN1:INP SME", None),
        (":SENS2:CHAN1:FUNC:STAT LOGG,STAR", None),
        (":SENS2:CHAN1:FUNC:STAT?", "LOGGING_STABILITY,PROGRESS"),
        (":SENS2:CHAN1:FUNC:STAT?", "LOGGING_STABILITY,COMPLETE"),
        (":SENS2:CHAN1:FUNC:RES?", _block([1e-6] * 5)),
    ]
    with expected_protocol(Keysight816x, pairs, slots={2: "81634B"}) as d:
        d.arm_logging(["2.1"], 5, 1e-4)
        assert d.logging_done(["2.1"])
        assert len(d.logged_W(["2.1"])[0]) == 5


# ------------------------------------------------------------------------------------ Thorlabs PM100 (pymeasure)
PM100_INIT = [("SYST:SENSOR:IDN?", "S155C,17011234,01-Jan-2024,1,18,289")]


def test_pm100_configure_and_read():
    pairs = PM100_INIT + [
        ("SENS:POW:UNIT W", None),
        ("SENS:POW:RANG:AUTO 0", None),
        ("SENS:POW:RANG 1.000000E-03", None),
        ("SENS:CORR:WAV? MIN", "8.0E+02"),
        ("SENS:CORR:WAV? MAX", "1.7E+03"),
        ("SENS:CORR:WAV 1542.5", None),
        ("SENS:AVER 1", None),
        ("MEAS:POW?", "1.234E-05"),
    ]
    with expected_protocol(ThorlabsPM100, pairs) as d:
        d.configure_meter(["1"], range_dBm=0, wavelength_nm=1542.5, averaging_time_s=3e-3)
        np.testing.assert_allclose(d.read_powers_W(["1"]), [1.234e-5])


def test_pm100_refuses_a_wavelength_outside_its_sensor():
    """pymeasure's own setter truncates silently; this one refuses before writing."""
    pairs = PM100_INIT + [("SENS:CORR:WAV? MIN", "8.0E+02"), ("SENS:CORR:WAV? MAX", "1.7E+03")]
    with expected_protocol(ThorlabsPM100, pairs) as d:
        with pytest.raises(ValueError):
            d.wavelength_nm = 1900.0


# ------------------------------------------------------------------------------------ N7776C laser (pymeasure)
def test_n7776c_sweep_configuration():
    pairs = [
        ("sour0:wav:swe:mode CONT", None),
        ("sour0:wav:swe:star 1540.000000nm", None),
        ("sour0:wav:swe:stop 1541.000000nm", None),
        ("sour0:wav:swe:step 0.002000nm", None),
        ("sour0:wav:swe:speed 50.000000nm/s", None),
        ("sour0:wav:swe:cycl 1", None),
        ("SOUR0:WAV:SWE:LLOG 1", None),
        ("TRIG0:OUTP STF", None),
        ("sour0:wav:swe:chec?", "0,OK"),
        ("sour0:wav:swe 1", None),
        ("sour0:read:data? llog", _block([1540e-9, 1540.002e-9], "d")),
    ]
    with expected_protocol(N7776C, pairs) as d:
        assert d.configure_sweep(start_nm=1540.0, stop_nm=1541.0, step_nm=0.002, speed_nm_s=50.0) == 501
        d.check_sweep()
        d.sweep_state = 1
        np.testing.assert_allclose(d.lambda_log_nm(), [1540.0, 1540.002])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(start_nm=1540.0, stop_nm=1541.0, step_nm=0.002, speed_nm_s=16.0), "speed"),
        (dict(start_nm=1540.0, stop_nm=1561.0, step_nm=0.0002, speed_nm_s=1.0), "100001"),
        (dict(start_nm=1541.0, stop_nm=1540.0, step_nm=0.002, speed_nm_s=1.0), "above start"),
        (dict(start_nm=1400.0, stop_nm=1541.0, step_nm=0.002, speed_nm_s=1.0), "outside"),
        (dict(start_nm=1540.0, stop_nm=1541.0, step_nm=0.00001, speed_nm_s=1.0), "step"),
    ],
)
def test_n7776c_refuses_a_sweep_it_cannot_run_before_writing(kwargs, match):
    with expected_protocol(N7776C, []) as d:
        with pytest.raises(ValueError, match=match):
            d.configure_sweep(**kwargs)


def test_n7776c_rejected_sweep_settle_lock_and_power():
    pairs = [
        ("sour0:wav:swe:chec?", '373,"Number of triggers exceeds allowed limit"'),
        ("*OPC?", "1"),
        (":LOCK?", "1"),
        ("SOUR0:POW:UNIT 0", None),
        ("SOUR0:POW 10.000 dBm", None),
        ("sour0:wav 1542.200000nm", None),
        ("*OPC?", "1"),
    ]
    with expected_protocol(N7776C, pairs) as d:
        with pytest.raises(InstrumentError, match="373"):
            d.check_sweep()
        d.settle()
        with pytest.raises(InstrumentError, match="locked"):
            d.check_unlocked()
        d.power_dBm = 10.0
        with pytest.raises(ValueError):
            d.power_dBm = 20.0
        d.set_wavelength_settled(1542.2)


def test_n7776c_manual_stepping():
    pairs = [
        ("sour0:wav:swe:mode MAN", None),
        ("sour0:wav:swe:star 1540.000000nm", None),
        ("sour0:wav:swe:stop 1540.010000nm", None),
        ("sour0:wav:swe:step 0.002000nm", None),
        ("SOUR0:WAV:SWE:LLOG 0", None),
        ("TRIG0:OUTP DIS", None),
        ("sour0:wav:swe:chec?", "0,OK"),
        ("sour0:wav:swe 1", None),
        ("*OPC?", "1"),
        ("sour0:wav:swe:step:next", None),
        ("*OPC?", "1"),
        ("sour0:wav:swe 0", None),
    ]
    with expected_protocol(N7776C, pairs) as d:
        assert d.start_stepping(start_nm=1540.0, stop_nm=1540.01, step_nm=0.002) == 6
        d.step_settled()
        d.stop_sweep()


# ------------------------------------------------------------------------------------ N776x VOA
def test_n776x_commands_and_validation():
    pairs = [
        (":INP2:ATT 3.000", None),
        (":INP2:ATT?", "+3.000000E+00"),
        (":INP2:WAV 1.542900E-06", None),
        (":OUTP2:STAT 1", None),
        (":OUTP2:STAT?", "1"),
        ("*OPC?", "1"),
    ]
    with expected_protocol(KeysightN776x, pairs, model="N7762A") as d:
        d.channel(2).attenuation_dB = 3.0
        assert d.channel(2).attenuation_dB == 3.0
        d.channel(2).wavelength_nm = 1542.9
        d.channel(2).shutter_open = True
        assert d.channel(2).shutter_open is True
        d.settle()
        with pytest.raises(ValueError):
            d.channel(1).attenuation_dB = 45.0
        with pytest.raises(ValueError):
            d.channel(3)
