"""Independently written clients on the emulators: every ordinary call of theirs works (issue 21, case 6).

The clients are not chil's: the vendor's ``qontrol`` package (over a pseudo-terminal, as it opens the
backplane's USB serial port), pymeasure's own ``Keithley2600``, ``Keithley2400``, ``KeysightN7776C`` and
``ThorlabsPM100USB`` drivers (over the virtual bench's HiSLIP ``::INSTR`` and raw ``::SOCKET`` addresses,
with PyVISA's default terminations on INSTR), and PyVISA sending the programming guides' own syntax to
the B2900, the N77xx, the 816x and the N776x. Each call is tried once and recorded; the test asserts that
every call worked and that the committed record (``docs/data/bench/interop.json``, the source of the
interop table in docs/bench.md) is the one this run produces. Regenerate it with
``CHIL_WRITE_RECORDS=1 python -m pytest -q tests/bench/test_interop.py`` (then
``python -m tools.pages.write_tables``).

Before issue 21, 20 of these calls failed - every failure the emulator refusing what the instrument
accepts (``Iall?``, ``IVEC0=``, ``smua.source.limiti``, ``:MEASURE:VOLTAGE?``, ``:READ?``,
``sour0:wav:swe:star?``, ``:INP1:ATT MAX``, …) - and no ``::INSTR`` address was served at all.
"""

import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from benchfiles import EXAMPLES, example_dict, small_bench_dict

from chil.bench import parse_bench
from chil.bench.server import VirtualBenchServer
from chil.bench.virtual import VirtualBench, virtual_twin

pyvisa = pytest.importorskip("pyvisa")
pytest.importorskip("pyvisa_py")
qontrol = pytest.importorskip("qontrol")

RECORD = Path(__file__).resolve().parents[2] / "docs" / "data" / "bench" / "interop.json"
SCHEMA = "chil.bench-interop/1"
COMMAND = "CHIL_WRITE_RECORDS=1 python -m pytest -q tests/bench/test_interop.py"


class Calls:
    """Try calls, record (call, ok, error)."""

    def __init__(self):
        self.rows: list[dict] = []

    def __call__(self, label: str, fn, check=None):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                value = fn()
            if check is not None and not check(value):
                raise AssertionError(f"unexpected value {value!r}")
            self.rows.append({"call": label, "ok": True, "error": None})
        except Exception as e:  # recorded, asserted below
            self.rows.append({"call": label, "ok": False, "error": f"{type(e).__name__}: {e}"[:200]})


def _serve(data, **kwargs):
    config = parse_bench(data, source="interop.toml")
    return VirtualBenchServer(VirtualBench(config, virtual_twin(config)), **kwargs).start()


def _qontrol(calls: Calls) -> None:
    server = _serve(example_dict(EXAMPLES / "paper-bench.toml"), serial="pty")
    try:
        q = qontrol.QXOutput(serial_port_name=server.ptys["heaters"].port_name, response_timeout=0.2)
        try:
            calls(
                "QXOutput(serial_port_name=...) - ID, nup=0, nupall?, vfull?, ifull?",
                lambda: q.n_chs,
                lambda n: n == 16,
            )
            calls("device_id", lambda: q.device_id, lambda v: v.startswith("Q8iv-"))
            calls("chain", lambda: [d["device_type"] for d in q.chain], lambda v: v == ["Q8iv", "Q8iv"])
            calls("v_full, i_full", lambda: (q.v_full, q.i_full), lambda v: v == (12.0, 24.0))
            calls("vmax[0] = 6.0", lambda: q.vmax.__setitem__(0, 6.0))
            calls("vmax[0]", lambda: q.vmax[0], lambda v: v == 6.0)
            calls("imax[0] = 20.0", lambda: q.imax.__setitem__(0, 20.0))
            calls("i[3] = 5.0", lambda: q.i.__setitem__(3, 5.0))
            calls("i[3] (measured)", lambda: q.i[3], lambda v: abs(v - 5.0) < 1e-3)
            calls("v[3] (measured)", lambda: q.v[3], lambda v: abs(v - 1.9) < 1e-3)
            calls("i[2:5] = 1.0", lambda: q.i.__setitem__(slice(2, 5), 1.0))
            calls("v[1] = 1.0", lambda: q.v.__setitem__(1, 1.0))
            calls("get_all_values('I') - Iall?", lambda: q.get_all_values("I"), lambda v: len(v) == 16)
            calls("get_all_values('V') - Vall?", lambda: q.get_all_values("V"), lambda v: len(v) == 16)
            calls("set_all_values('I', [0.5] * 16) - IVEC", lambda: q.set_all_values("I", [0.5] * 16))
            calls("i[15]", lambda: q.i[15], lambda v: abs(v - 0.5) < 1e-3)
            calls("firmware", lambda: q.firmware, lambda v: v is not None)
            calls("issue_command('nchan', operator='?')", lambda: q.issue_command("nchan", operator="?"))
            calls("set_all_values('I', 0)", lambda: q.set_all_values("I", 0))
        finally:
            q.close()
    finally:
        server.stop()


def _k2600(calls: Calls) -> None:
    from pymeasure.instruments.keithley import Keithley2600

    server = _serve(example_dict(EXAMPLES / "keithley-8164-bench.toml"))
    try:
        k = Keithley2600(server.socket_addresses["smu"], read_termination="\n", write_termination="\n")
        a = k.ChA
        calls("id", lambda: k.id, lambda v: "2602B" in v)
        calls("ChA.source_mode = 'current'", lambda: setattr(a, "source_mode", "current"))
        calls("ChA.source_mode", lambda: a.source_mode, lambda v: v == "current")
        calls("ChA.compliance_voltage = 6", lambda: setattr(a, "compliance_voltage", 6))
        calls("ChA.compliance_current = 0.01", lambda: setattr(a, "compliance_current", 0.01))
        calls("ChA.source_current_range = 0.01", lambda: setattr(a, "source_current_range", 0.01))
        calls("ChA.source_current = 0.002", lambda: setattr(a, "source_current", 0.002))
        calls("ChA.source_output = 'ON'", lambda: setattr(a, "source_output", "ON"))
        calls("ChA.measure_current()", lambda: a.measure_current())
        calls("ChA.current", lambda: a.current, lambda v: abs(v - 0.002) < 1e-9)
        calls("ChA.measure_voltage()", lambda: a.measure_voltage())
        calls("ChA.voltage", lambda: a.voltage, lambda v: abs(v - 0.76) < 1e-6)
        calls("ChA.resistance", lambda: a.resistance, lambda v: abs(v - 380.0) < 1e-3)
        calls("ChA.current_range = 0.01", lambda: setattr(a, "current_range", 0.01))
        calls("ChA.auto_range_source()", lambda: a.auto_range_source())
        calls("ChA.apply_current(compliance_voltage=6)", lambda: a.apply_current(compliance_voltage=6))
        calls("ChA.ramp_to_current(0.0, steps=3, pause=0)", lambda: a.ramp_to_current(0.0, steps=3, pause=0))
        calls("ChA.source_current", lambda: a.source_current, lambda v: v == 0.0)
        calls("ChA.wires_mode = '2'", lambda: setattr(a, "wires_mode", "2"))
        calls("ChA.shutdown()", lambda: a.shutdown())
        calls("next_error", lambda: k.next_error, lambda v: v[0] == 0)
        k.adapter.close()
    finally:
        server.stop()


def _k2400(calls: Calls) -> None:
    from pymeasure.instruments.keithley import Keithley2400

    server = _serve(example_dict(EXAMPLES / "keithley-8164-bench.toml"))
    try:
        k = Keithley2400(server.instr_addresses["k2400"])
        calls("Keithley2400(...) - :FORMAT:ELEMENTS", lambda: k.id, lambda v: "2400" in v)
        calls("reset()", lambda: k.reset())
        calls("apply_current(compliance_voltage=6)", lambda: k.apply_current(compliance_voltage=6))
        calls("source_current_range = 0.01", lambda: setattr(k, "source_current_range", 0.01))
        calls("source_current = 0.002", lambda: setattr(k, "source_current", 0.002))
        calls("compliance_voltage = 6", lambda: setattr(k, "compliance_voltage", 6))
        calls("enable_source()", lambda: k.enable_source())
        calls("source_enabled", lambda: k.source_enabled, lambda v: v is True)
        calls("measure_current()", lambda: k.measure_current())
        calls("current - :READ?", lambda: k.current, lambda v: abs(v - 0.002) < 1e-9)
        calls("measure_voltage()", lambda: k.measure_voltage())
        calls("voltage", lambda: k.voltage, lambda v: abs(v - 0.76) < 1e-6)
        calls("current_nplc = 1", lambda: setattr(k, "current_nplc", 1))
        calls("current_range = 0.01", lambda: setattr(k, "current_range", 0.01))
        calls("auto_range_source()", lambda: k.auto_range_source())
        calls("ramp_to_current(0.0, steps=3, pause=0)", lambda: k.ramp_to_current(0.0, steps=3, pause=0))
        calls("source_mode", lambda: k.source_mode, lambda v: v == "current")
        calls("wires", lambda: k.wires, lambda v: v in (2, 4))
        calls("display_enabled = True", lambda: setattr(k, "display_enabled", True))
        calls("disable_source()", lambda: k.disable_source())
        calls("check_errors()", lambda: k.check_errors(), lambda v: v == [])
        calls("shutdown()", lambda: k.shutdown())
        k.adapter.close()
    finally:
        server.stop()


def _n7776c(calls: Calls) -> None:
    from pymeasure.instruments.keysight import KeysightN7776C

    server = _serve(small_bench_dict())
    try:
        laser = KeysightN7776C(server.instr_addresses["laser1"])
        calls("id", lambda: laser.id, lambda v: "N7776C" in v)
        calls("locked", lambda: laser.locked, lambda v: v is False)
        calls("output_power_dBm = 5", lambda: setattr(laser, "output_power_dBm", 5))
        calls("output_power_dBm", lambda: laser.output_power_dBm, lambda v: abs(v - 5) < 1e-6)
        calls("output_power_mW", lambda: laser.output_power_mW, lambda v: abs(v - 10**0.5) < 1e-4)
        calls("wavelength = 1542.2", lambda: setattr(laser, "wavelength", 1542.2))
        calls("wavelength", lambda: laser.wavelength, lambda v: abs(v - 1542.2) < 1e-6)
        calls("output_enabled = True", lambda: setattr(laser, "output_enabled", True))
        calls("sweep_wl_start = 1541", lambda: setattr(laser, "sweep_wl_start", 1541))
        calls("sweep_wl_start", lambda: laser.sweep_wl_start, lambda v: abs(v - 1541) < 1e-6)
        calls("sweep_wl_stop = 1543", lambda: setattr(laser, "sweep_wl_stop", 1543))
        calls("sweep_wl_stop", lambda: laser.sweep_wl_stop, lambda v: abs(v - 1543) < 1e-6)
        calls("sweep_step = 0.01", lambda: setattr(laser, "sweep_step", 0.01))
        calls("sweep_step", lambda: laser.sweep_step, lambda v: abs(v - 0.01) < 1e-9)
        calls("sweep_speed = 1", lambda: setattr(laser, "sweep_speed", 1))
        calls("sweep_speed", lambda: laser.sweep_speed, lambda v: abs(v - 1) < 1e-9)
        calls("sweep_mode = 'CONT'", lambda: setattr(laser, "sweep_mode", "CONT"))
        calls("sweep_twoway = False", lambda: setattr(laser, "sweep_twoway", False))
        calls("trigger_out = 'STF'", lambda: setattr(laser, "trigger_out", "STF"))
        calls("trigger_in = 'IGN'", lambda: setattr(laser, "trigger_in", "IGN"))
        calls("wl_logging = True", lambda: setattr(laser, "wl_logging", True))
        calls("valid_sweep_params()", lambda: laser.valid_sweep_params(), lambda v: v is True)
        calls("sweep_state = 1", lambda: setattr(laser, "sweep_state", 1))
        calls("sweep_points", lambda: laser.sweep_points, lambda v: int(v) == 201)
        calls("get_wl_data()", lambda: laser.get_wl_data(), lambda v: len(v) == 201)
        calls("output_enabled = False", lambda: setattr(laser, "output_enabled", False))
        laser.adapter.close()
    finally:
        server.stop()


def _pm100(calls: Calls) -> None:
    from pymeasure.instruments.thorlabs import ThorlabsPM100USB

    server = _serve(example_dict(EXAMPLES / "b2902a-pm100-bench.toml"))
    try:
        pm = ThorlabsPM100USB(server.instr_addresses["pm0"])
        calls("ThorlabsPM100USB(...) - SYST:SENSOR:IDN?", lambda: pm.sensor_name, lambda v: v == "S155C")
        calls("id", lambda: pm.id, lambda v: "PM100" in v)
        calls("wavelength_min, wavelength_max", lambda: (pm.wavelength_min, pm.wavelength_max), lambda v: v[1] > v[0])
        calls("wavelength = 1550", lambda: setattr(pm, "wavelength", 1550))
        calls("wavelength", lambda: pm.wavelength, lambda v: v == 1550)
        calls("power", lambda: pm.power, lambda v: v >= 0)
        for text in ("SENS:POW:DC:UNIT W", "SENS:POW:DC:RANG:AUTO 1", "POW:DC:RANG:UPP 0.01", "CONF:POW", "READ?"):
            calls(f"write/query {text!r}", lambda t=text: pm.ask(t) if t.endswith("?") else pm.write(t))
        calls("check_errors()", lambda: pm.check_errors(), lambda v: v == [])
        pm.adapter.close()
    finally:
        server.stop()


MANUAL = {  # instrument name on the example bench -> programming-guide syntax
    "smu1": [
        ":SOUR1:FUNC:MODE CURR",
        ":SOUR1:CURR:RANG:AUTO ON",
        ":SOUR1:CURR 1E-3",
        ':SENS1:FUNC "CURR","VOLT"',
        ":SENS1:CURR:NPLC 1",
        ":SENS1:VOLT:PROT 6",
        ":OUTP1:ON:AUTO OFF",
        ":OUTP1 ON",
        ":MEAS? (@1)",
        ":MEAS:CURR? (@1)",
        ":MEAS:VOLT? (@1)",
        ":OUTP1 OFF",
    ],
    "mainframe": [
        ":SENS1:CHAN1:POW:WAV 1550NM",
        ":SENS1:CHAN1:POW:UNIT W",
        ":SENS1:CHAN1:POW:ATIM 1MS",
        ":INIT1:CHAN1:CONT 0",
        "trig1:outp dis",
        ":READ1:CHAN1:POW?",
        ":FETC1:CHAN2:POW?",
        ":READ1:POW:ALL:CONF?",
        ":READ1:POW:ALL?",
        ":SENS1:CHAN1:FUNC:PAR:LOGG 10,1MS",
    ],
    "voa": [":INP1:WAV 1550NM", ":INP1:ATT 3", ":INP1:ATT MAX", ":INP1:ATT? MAX", ":INP1:ATT?", ":OUTP1:STAT ON"],
}


def _send(res, text: str):
    """One programming-guide message; its reply, after an empty error queue is confirmed."""
    if "ALL" in text:
        return res.query_binary_values(text, datatype="H" if "CONF" in text else "f")
    out = res.query(text) if "?" in text else res.write(text)
    err = res.query(":SYST:ERR?")
    if not err.startswith("+0"):
        raise RuntimeError(err)
    return out


def _manual(calls: Calls) -> None:
    rm = pyvisa.ResourceManager("@py")
    for path, names in (
        (EXAMPLES / "b2902a-pm100-bench.toml", ["smu1"]),
        (EXAMPLES / "keithley-8164-bench.toml", ["mainframe", "voa"]),
    ):
        server = _serve(example_dict(path))
        try:
            for name in names:
                res = rm.open_resource(server.instr_addresses[name])  # PyVISA's defaults
                for text in MANUAL[name]:
                    calls(f"{name}: {text}", lambda r=res, t=text: _send(r, t))
                res.close()
        finally:
            server.stop()
    rm.close()


CLIENTS = {
    f"qontrol {qontrol.__version__} (QXOutput, pseudo-terminal)": _qontrol,
    "pymeasure Keithley2600 (SOCKET)": _k2600,
    "pymeasure Keithley2400 (HiSLIP INSTR)": _k2400,
    "pymeasure KeysightN7776C (HiSLIP INSTR)": _n7776c,
    "pymeasure ThorlabsPM100USB (HiSLIP INSTR)": _pm100,
    "PyVISA, programming-guide syntax (HiSLIP INSTR)": _manual,
}


def test_real_clients_on_the_emulators(tmp_path):
    record = {"schema": SCHEMA, "command": COMMAND, "clients": {}}
    for client, run in CLIENTS.items():
        calls = Calls()
        run(calls)
        record["clients"][client] = calls.rows
    failed = [(c, r["call"], r["error"]) for c, rows in record["clients"].items() for r in rows if not r["ok"]]
    out = RECORD if os.environ.get("CHIL_WRITE_RECORDS") else tmp_path / "interop.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=1) + "\n")
    assert failed == []
    assert sum(len(rows) for rows in record["clients"].values()) >= 100
    committed = json.loads(RECORD.read_text())
    assert committed == record, f"{RECORD} is stale: {COMMAND}"
    assert np.isfinite(len(record["clients"]))
