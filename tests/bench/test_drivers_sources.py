"""Replay tests (pymeasure ``expected_protocol``) of the heater-source drivers and their heater limit.

Each case lists the exact (command, reply) exchanges, reply None for a write; a write the limit
refuses must send nothing (any message would break the protocol).
"""

import numpy as np
import pytest
from pymeasure.test import expected_protocol

from chil.bench import InstrumentError, Keithley2400Heater, Keithley2600B, KeysightB2900, QontrolQ8
from chil.chip import LimitError

K2400_PREPARE = [(":SOUR:CLE:AUTO OFF", None), (":FORM:ELEM VOLT,CURR,RES,TIME,STAT", None)]


# ------------------------------------------------------------------------------------ Keysight B2900
def test_b2900_commands():
    with expected_protocol(
        KeysightB2900,
        [
            (":OUTP1:ON:AUTO 0", None),
            (":OUTP2:ON:AUTO 0", None),
            (":SOUR1:FUNC:MODE CURR", None),
            (":SOUR1:FUNC:MODE?", "CURR"),
            (":SOUR2:CURR 5.000000E-03", None),
            (":SOUR2:CURR?", "+5.00000000E-03"),
            (":SENS1:VOLT:PROT 6", None),
            (":SENS1:VOLT:PROT?", "+6.0E+00"),
            (":SENS2:VOLT:PROT:TRIP?", "1"),
            (":OUTP1 1", None),
            (":OUTP1?", "1"),
            (":MEAS:CURR? (@2)", "+4.99E-03"),
            (":MEAS:CURR? (@1,2)", "+1.0E-03,+4.99E-03"),
        ],
        model="B2902A",
    ) as d:
        d.prepare()  # the automatic output-on off before any measurement (B2900 SCPI reference, OUTPut)
        d.channel(1).source_mode = "current"
        assert d.channel(1).source_mode == "current"
        d.channel(2).current_mA = 5.0
        assert d.channel(2).current_mA == pytest.approx(5.0)
        d.channel(1).compliance_V = 6
        assert d.channel(1).compliance_V == 6.0
        assert d.channel(2).compliance_tripped is True
        d.channel(1).output_enabled = True
        assert d.channel(1).output_enabled is True
        assert d.channel(2).measured_current_mA == pytest.approx(4.99)
        np.testing.assert_allclose(d.measure_currents_mA(["1", "2"]), [1.0, 4.99])


@pytest.mark.parametrize("value", [10.5, -11.0, 3100.0, float("nan"), "five"])
def test_b2900_refuses_a_current_above_the_ring_limit_before_writing(value):
    with expected_protocol(KeysightB2900, [], model="B2902A") as d:
        d.channel(1).limit.limit_mA = 10.0
        with pytest.raises(LimitError, match="nothing was written"):
            d.channel(1).current_mA = value


def test_b2900_ramps_down_from_a_read_back_above_its_range():
    """Defect 1 at the driver: 3.2 A read back on a 3.03 A channel with a 10 mA ring limit - every step toward
    zero is allowed, a step up or a jump to the other sign is not."""
    with expected_protocol(
        KeysightB2900,
        [(":SOUR1:CURR?", "+3.2E+00"), (":SOUR1:CURR 3.100000E+00", None), (":SOUR1:CURR 1.000000E-03", None)],
        model="B2901A",
    ) as d:
        ch = d.channel(1)
        ch.limit.limit_mA = 10.0
        assert ch.current_mA == pytest.approx(3200.0)
        ch.current_mA = 3100.0
        with pytest.raises(LimitError):
            ch.current_mA = 3150.0  # above the present current: a step up
        with pytest.raises(LimitError):
            ch.current_mA = -3000.0  # the other sign is not toward zero
        ch.current_mA = 1.0


def test_b2900_models_and_bad_channel():
    with expected_protocol(KeysightB2900, [], model="B2901A") as d:
        assert list(d.heaters) == ["1"]
        with pytest.raises(ValueError, match="no heater channel"):
            d.channel(2)
    with pytest.raises(ValueError, match="unknown B2900 model"):
        with expected_protocol(KeysightB2900, [], model="B2999Z"):
            pass


def test_check_errors_drains_the_queue():
    from chil.bench.drivers.source import raise_errors

    with expected_protocol(
        KeysightB2900,
        [("SYST:ERR?", '-222,"Data out of range"'), ("SYST:ERR?", '+0,"No error"'), ("SYST:ERR?", '+0,"No error"')],
    ) as d:
        with pytest.raises(InstrumentError, match="-222"):
            raise_errors(d)
        raise_errors(d)


# ------------------------------------------------------------------------------------ Qontrol
def test_qontrol_set_get_and_ok_replies():
    with expected_protocol(
        QontrolQ8,
        [
            ("I3=5.0000", "OK"),
            ("I3?", "4.9980"),
            ("VMAX3=6.000", "OK"),
            ("V3?", "1.8990"),
            ("V3=0", "OK"),
            ("ID?", "Q8iv-0123"),
        ],
        model="Q8iv",
        channels=8,
    ) as d:
        d.channel(3).current_mA = 5.0
        assert d.channel(3).measured_current_mA == pytest.approx(4.998)
        d.channel(3).compliance_V = 6.0
        assert d.channel(3).voltage_V == pytest.approx(1.899)
        d.channel(3).output_enabled = False
        assert d.id == "Q8iv-0123"


def test_qontrol_over_voltage_is_a_compliance_trip_and_a_refused_set_raises():
    with expected_protocol(
        QontrolQ8,
        [
            ("I2=20.0000", "E01:02"),
            (None, "OK"),
            ("I2?", "15.7800"),
            ("I9=1.0000", "E12:09"),
        ],
        model="Q8iv",
        channels=16,
    ) as d:
        d.channel(2).current_mA = 20.0
        assert d.channel(2).compliance_tripped is True
        assert d.channel(2).measured_current_mA == pytest.approx(15.78)
        with pytest.raises(InstrumentError, match="E12"):
            d.channel(9).current_mA = 1.0
        assert d.check_errors() == []


def test_qontrol_error_lines_before_a_reply_are_recorded():
    with expected_protocol(QontrolQ8, [("I0?", "E02:05"), (None, "1.0000")], model="Q8b") as d:
        assert d.channel(0).current_mA == pytest.approx(1.0)
        assert d.check_errors() == [(2, 5)]


def test_qontrol_full_scale_is_the_range():
    with expected_protocol(QontrolQ8, [("I1?", "30.0000"), ("I1=29.0000", "OK")], model="Q8iv") as d:
        with pytest.raises(LimitError, match="range 24"):
            d.channel(0).current_mA = 25.0
        d.channel(1).limit.limit_mA = 10.0
        assert d.channel(1).current_mA == 30.0  # a channel found above full scale ...
        d.channel(1).current_mA = 29.0  # ... can be ramped down


# ------------------------------------------------------------------------------------ Keithley 2600B over TSP
def test_k2600_tsp_link_channels_and_bulk_reads():
    with expected_protocol(
        Keithley2600B,
        [
            ("smua.source.leveli = 5.000000e-03", None),
            ("node[2].smub.source.limitv = 6", None),
            ("print(node[2].smub.source.func)", "0.00000e+00"),
            ("print(smua.source.output)", "1.00000e+00"),
            (
                "print(smua.measure.i(), smub.measure.i(), node[2].smua.measure.i())",
                "5.00000e-03\t0.00000e+00\t1.0e-03",
            ),
            ("print(smua.source.compliance, node[2].smub.source.compliance)", "false\ttrue"),
            ("print(smua.source.leveli, node[2].smua.source.leveli)", "5.00000e-03\t1.00000e-03"),
        ],
        model="2602B",
        nodes=[1, 2],
    ) as d:
        assert list(d.heaters) == ["1a", "1b", "2a", "2b"]
        d.channel("1a").current_mA = 5.0
        d.channel("2b").compliance_V = 6
        assert d.channel("2b").source_mode == "current"
        assert d.channel("1a").output_enabled is True
        np.testing.assert_allclose(d.measure_currents_mA(["1a", "1b", "2a"]), [5.0, 0.0, 1.0])
        assert d.compliance_tripped(["1a", "2b"]).tolist() == [False, True]
        np.testing.assert_allclose(d.read_setpoints_mA(["1a", "2a"]), [5.0, 1.0])
        assert d.channel("2a").limit.present_mA == pytest.approx(1.0)


def test_k2600_errorqueue_and_limits():
    with expected_protocol(
        Keithley2600B,
        [
            ("print(errorqueue.next())", "-285\tTSP Syntax error\t2\t1"),
            ("print(errorqueue.next())", "0\tQueue Is Empty\t0\t0"),
            ("errorqueue.clear()", None),
        ],
        model="2612B",
    ) as d:
        assert d.check_errors() == [(-285, "TSP Syntax error")]
        d.clear()
        with pytest.raises(ValueError):
            d.channel("1a").compliance_V = 250.0  # 2612B: 200 V
        d.channel("1b").limit.limit_mA = 10.0
        with pytest.raises(LimitError):
            d.channel("1b").current_mA = 12.0
    with pytest.raises(ValueError, match="nodes"):
        with expected_protocol(Keithley2600B, [], nodes=[1, 1]):
            pass


# ------------------------------------------------------------------------------------ Keithley 2400
def test_k2400_routes_source_current_through_the_limit_and_reads_with_read():
    """Nothing is sent at construction; ``:READ?`` (never ``:MEASure?``, which switches the output on) after
    ``:SOUR:CLE:AUTO OFF``."""
    with expected_protocol(
        Keithley2400Heater,
        K2400_PREPARE
        + [
            (":SOUR:CURR 2.000000E-03", None),
            (":SOUR:CURR?", "+2.000000E-03"),
            (":READ?", "+7.6E-01,+2.0E-03,+3.8E+02,+1.0E+00,+0.0E+00"),
            (":SENS:VOLT:PROT:TRIP?", "0"),
        ],
    ) as d:
        d.prepare()
        d.output.limit.limit_mA = 10.0
        d.source_current = 2e-3  # pymeasure's own property, in A
        assert d.source_current == pytest.approx(2e-3)
        with pytest.raises(LimitError):
            d.source_current = 0.05
        with pytest.raises(LimitError):
            d.heater("1").current_mA = 11.0
        assert d.output.measured_current_mA == pytest.approx(2.0)
        assert d.output.compliance_tripped is False
