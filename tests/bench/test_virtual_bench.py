"""End to end over the virtual bench: PyVISA (pyvisa-py) on 127.0.0.1 sockets, every example bench file.

Model, initialisation and the default programming method run through BenchChip -> pymeasure drivers
-> PyVISA -> TCP -> emulated instruments -> twin. The virtual bench checks that no heater ever rose
above its ring's limit.
"""

import dataclasses
import os
import socket

import numpy as np
import pytest
from benchfiles import EXAMPLE_FILES, EXAMPLES, small_bench_dict

from chil.bench import BenchChip, load_bench, parse_bench
from chil.bench.errors import LinkError
from chil.bench.server import VirtualBenchServer
from chil.bench.virtual import VirtualBench, virtual_twin
from chil.control import program
from chil.control.bringup.initialise import initialise
from chil.control.model.build import build_model
from chil.experiments.targets import random_targets
from chil.metrics import bit_precision

pyvisa = pytest.importorskip("pyvisa")
pytest.importorskip("pyvisa_py")

FILES = [pytest.param(p, marks=pytest.mark.slow) if "pm100" in p.name else p for p in EXAMPLE_FILES]


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in EXAMPLE_FILES])
def test_default_method_reaches_9_bits_over_pyvisa(path, tmp_path):
    config = dataclasses.replace(
        load_bench(path), settle_time_s=0.0, ramp_dwell_s=0.0, record=str(tmp_path / "run.json")
    )
    vb = VirtualBench(config, virtual_twin(config))
    with VirtualBenchServer(vb) as server:
        for name, address in server.addresses.items():  # each instrument as its bench file names it: INSTR or SOCKET
            kind = "::SOCKET" if config.instruments[name].address.upper().endswith("::SOCKET") else "::INSTR"
            if config.instruments[name].address.upper().startswith("ASRL"):
                kind = "::SOCKET"  # a serial port is served as a raw socket
            assert address.startswith("TCPIP::127.0.0.1::") and address.endswith(kind), address
        with BenchChip(config.with_addresses(server.addresses)) as chip:
            model = build_model(chip)
            init = initialise(chip, model)
            targets = random_targets(np.random.default_rng(5), (3, config.rows, config.cols))
            measured, true = [], []
            for target in targets:
                res = program(chip, target, model, p0_mA2=init.p_mA2)
                measured.append(res.weights)
                true.append(vb.twin.true_weights())
            stats = chip.message_stats()["total"]
    bits = bit_precision(np.stack(measured), targets, axis=None)  # pooled over 3 targets (paper eq. 3)
    assert bits >= 9.0, f"{path.name}: the default method reached {bits:.2f} measured bits over the virtual bench"
    assert bit_precision(np.stack(true), targets, axis=None) >= 9.0
    assert vb.violations == [] and vb.max_current_mA <= float(config.i_max_mA.max()) + 1e-9
    assert vb.max_step_mA <= config.ramp_step_mA + 1e-9
    assert stats["queries"] > 0 and server.errors == []


def _tcp(address):
    return int(address.split("::")[2])


def test_server_answers_in_range_and_reports_what_is_not():
    config = parse_bench(small_bench_dict(), source="t.toml")
    vb = VirtualBench(config, virtual_twin(config))
    rm = pyvisa.ResourceManager("@py")
    with VirtualBenchServer(vb) as server:
        res = rm.open_resource(server.socket_addresses["heaters"], read_termination="\n", write_termination="\n")
        try:
            res.write(":SOUR1:CURR 4")  # beyond the B2902A's 3.03 A
            assert res.query(":SYST:ERR?").startswith("-222")
            res.write(":SOUR1:CURR:LEV:IMM:AMPL 0.005;:SOUR1:FUNC:MODE CURR")
            assert float(res.query(":SOUR1:CURR?")) == pytest.approx(0.005)
            res.write(":SOURce1:BOGus 1")
            assert res.query(":SYSTem:ERRor?").startswith("-113") and res.query(":SYST:ERR?").startswith("+0")
        finally:
            res.close()
            rm.close()


def test_a_dropped_meter_connection_leaves_the_heaters_at_zero(tmp_path):
    data = small_bench_dict(record=str(tmp_path / "run.json"))
    data["virtual"]["faults"] = ["drop-connection:meter:60"]
    config = parse_bench(data, source="t.toml")
    vb = VirtualBench(config, virtual_twin(config))
    with VirtualBenchServer(vb) as server:
        cfg = dataclasses.replace(config.with_addresses(server.addresses))
        cfg.instruments["meter"] = dataclasses.replace(cfg.instruments["meter"], timeout_s=0.5)
        with pytest.raises(Exception) as e:
            with BenchChip(cfg) as chip:
                chip.set_controls(np.array([[49.0], [25.0]]))
                for _ in range(100):
                    chip.measure(np.array([1.0]))
        assert isinstance(e.value, LinkError) and e.value.instrument == "meter", repr(e.value)
        assert "meter" in str(e.value) and cfg.instruments["meter"].address in str(e.value)
    np.testing.assert_allclose(vb.heater_currents_mA(), 0.0)


def test_server_binds_loopback_only_and_shuts_down():
    config = parse_bench(small_bench_dict(), source="t.toml")
    server = VirtualBenchServer(VirtualBench(config, virtual_twin(config))).start()
    port = _tcp(server.socket_addresses["meter"])
    server.stop()
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=0.5).close()


def test_example_files_name_only_drivers_with_emulators():
    from chil.bench.drivers import DRIVERS
    from chil.bench.emulators import EMULATORS

    assert set(DRIVERS) == set(EMULATORS)
    assert {p.name for p in EXAMPLES.glob("*.toml")} >= {
        "paper-bench.toml",
        "b2902a-pm100-bench.toml",
        "keithley-8164-bench.toml",
    }


@pytest.mark.device
def test_real_instrument_answers_idn_and_has_no_errors():
    """On a real bench: CHIL_DEVICE_ADDRESS = a VISA address of a SCPI instrument chil supports."""
    from pymeasure.instruments import Instrument, SCPIMixin

    class Any(SCPIMixin, Instrument):
        pass

    from chil.bench.drivers.source import raise_errors
    from chil.bench.link.adapters import open_visa_adapter

    d = Any(open_visa_adapter(os.environ["CHIL_DEVICE_ADDRESS"], visa_library=""), "device")
    try:
        assert "," in d.id
        raise_errors(d)
    finally:
        d.adapter.close()
