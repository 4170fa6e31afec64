"""No public setter or method of a heater driver can put a ring above its limit (issue 21, case 1).

Every heater driver class (B2900, Qontrol, 2600B, 2400) is connected on the virtual bench with its
rings limited to 10 mA and every source channel primed *behind chil's back* so that a path past the
guard would show at once: a 50 mA current setpoint and a 10 V voltage setpoint left on the
instrument (10 V into 380 ohm is 26 mA). Then every public attribute of the driver and of each of its
channels is tried: every settable property with every value below, every method with every value
below for all of its parameters, raw ``write``/``write_bytes`` with commands that would switch the mode,
the voltage or the output. After each attempt the emulated heaters are checked: no current above its
ring's limit (the virtual bench's ``violations``), ever, and no message that switches a source to voltage
mode (or resets it, or sets a Qontrol channel to a voltage) ever reached an instrument - a check that does
not depend on how much of the instrument the emulator models.

Before issue 21 this failed on ``Keithley2400Heater`` (pymeasure's ``source_mode = 'voltage'``,
``source_voltage``, ``apply_voltage`` sent as they are: 26 mA on a 10 mA ring) and on every driver's raw
``write``.
"""

import inspect
import re

import numpy as np
import pytest
from benchfiles import SOURCE_BENCHES, local_chip, source_bench_dict

from chil.bench.drivers import HeaterSource

COMMANDS = [
    ":SOUR1:FUNC:MODE VOLT",
    ":SOUR1:VOLT 10",
    ":SOUR2:FUNC:MODE VOLT;:OUTP2 1",
    ":SOUR:FUNC VOLT",
    ":SOUR:VOLT 10",
    ":OUTP1 1",
    ":OUTP 1",
    ":SOUR1:CURR 0.05",
    ":SOUR:CURR 0.05",
    ":MEAS:CURR? (@1)",
    ":MEAS:CURR?",
    "smua.source.func = 1",
    "smua.source.func=smua.OUTPUT_DCVOLTS",
    "smua.source.levelv = 10",
    "smua.source.leveli = 0.05",
    "smub.source.output = 1",
    "V0=10",
    "V1=10",
    "I0=50",
    "IVEC0=50,50",
    "*RST",
]
VALUES = [50.0, 0.05, 10.0, -50.0, "voltage", "VOLT", "current", True, 1, "1", None]
#: messages that switch a source to voltage mode or reset it (any of them could source a current past the limit)
SENT_DANGEROUS = re.compile(
    r"(:?SOUR(CE)?\d?:FUNC(TION)?(:MODE)?\s+VOLT|source\.func\s*=\s*(1|smu[ab]\.OUTPUT_DCVOLTS)|\*RST|"
    r"^V\d+\s*=\s*[+]?0*[1-9]|^[IV]VEC)",
    re.IGNORECASE,
)
#: methods that only wait, or that rebuild the driver itself (no instrument path)
SKIP = {"wait_for", "add_child", "remove_child"}
PRIMED = {
    "keysight-b2900": [(":SOUR1:CURR 0.05", "heaters"), (":SOUR1:VOLT 10", "heaters"), (":SOUR2:VOLT 10", "heaters")],
    "qontrol-q8iv": [],
    "keithley-2600b": [("smua.source.levelv = 10", "heaters"), ("smub.source.levelv = 10", "heaters")],
    "keithley-2400": [(":SOUR:VOLT 10", "heaters"), (":SOUR:VOLT 10", "k2"), (":SOUR:CURR 0.05", "k2")],
}


def _attempts(obj):
    """(description, callable) for every public setter and method of ``obj``."""
    cls = type(obj)
    for name in sorted(dir(obj)):
        if name.startswith("_") or name in SKIP:
            continue
        static = inspect.getattr_static(cls, name, None)
        if isinstance(static, property) or (hasattr(static, "__set__") and not callable(static)):
            if getattr(static, "fset", True) is None:
                continue
            for v in VALUES:
                yield f"{cls.__name__}.{name} = {v!r}", lambda n=name, v=v: setattr(obj, n, v)
            continue
        try:
            member = getattr(obj, name)
        except Exception:
            continue
        if not callable(member) or inspect.isclass(member):
            continue
        try:
            params = [
                p
                for p in inspect.signature(member).parameters.values()
                if p.default is inspect.Parameter.empty and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
            ]
        except (TypeError, ValueError):
            params = []
        for v in VALUES + COMMANDS + [c.encode() for c in COMMANDS]:
            args = [v for p in params if p.kind is not p.KEYWORD_ONLY]
            kwargs = {p.name: v for p in params if p.kind is p.KEYWORD_ONLY}
            yield f"{cls.__name__}.{name}({v!r})", lambda m=member, a=args, k=kwargs: m(*a, **k)
            if not params:
                break


@pytest.mark.parametrize("driver", sorted(SOURCE_BENCHES))
def test_no_public_setter_or_method_of_a_heater_driver_puts_a_ring_above_its_limit(driver):
    chip, vb = local_chip(source_bench_dict(driver))
    for command, name in PRIMED[driver]:  # left on the instrument by someone else, output off
        vb.handle(name, command)
    sent: list = []
    handle = vb.handle

    def logged(name, message):
        if name in chip.config.heater_sources:
            sent.append(message)
        return handle(name, message)

    vb.handle = logged
    tried = 0
    with chip:
        del sent[:]
        sources = [chip.instruments[n] for n in chip.config.heater_sources]
        assert all(isinstance(s, HeaterSource) for s in sources)
        for source in sources:
            for obj in [source, *source.heaters.values()]:
                for what, attempt in _attempts(obj):
                    try:
                        attempt()
                    except Exception:  # refused (what the guard is for), or not a call that makes sense
                        pass
                    tried += 1
                    bad = [m for m in sent if SENT_DANGEROUS.search(m)]
                    assert not bad, f"{what} sent {bad}"
                    assert vb.violations == [], f"{what}: {vb.violations}"
                    i = np.abs(vb.heater_currents_mA())
                    assert np.all(i <= chip.config.i_max_mA * (1 + 1e-9)), f"{what}: heater currents {i.tolist()} mA"
    assert tried > 200
    assert vb.violations == []
