"""Keithley Series 2600B SourceMeters over TSP, one unit or several joined by TSP-Link as one bank.

TSP (Lua) statements from the *Series 2600B System SourceMeter Reference Manual* (TSP command
reference): ``smuX.source.func`` (``smuX.OUTPUT_DCAMPS`` = 0, ``smuX.OUTPUT_DCVOLTS`` = 1),
``smuX.source.leveli`` (A), ``smuX.source.limitv`` (compliance, V), ``smuX.source.output``
(``smuX.OUTPUT_OFF`` = 0 / ``OUTPUT_ON`` = 1), ``smuX.source.compliance`` (true while limited),
``smuX.measure.i()``, and ``errorqueue.next()`` (code, message, severity, node). Values are
read with ``print(...)``; several values in one ``print`` come back tab-separated in one line,
so the whole bank is read in one round-trip. A unit on TSP-Link node ``N`` is addressed as
``node[N].smua``; the unit the computer talks to (node 1 here) as ``smua``.

pymeasure's :class:`pymeasure.instruments.keithley.Keithley2600` covers one unit with plain
(non-pymeasure) channels and truncating validators; this driver adds TSP-Link nodes, strict
validators and the heater limit, and could replace it upstream.

Channel ids: ``"<node><smu>"``, e.g. ``"1a"``, ``"1b"``, ``"2a"``. The guard lets through only the
assignments above (``source.func`` only to ``OUTPUT_DCAMPS``, ``source.levelv`` only toward 0 V) and
``print`` of the readable attributes; the resynchronisation after an interrupted exchange is
``print("chil-sync-<n>")``, whose echo cannot be mistaken for any reading.
"""

from __future__ import annotations

import re

import numpy as np
from pymeasure.instruments import Channel, Instrument
from pymeasure.instruments.validators import strict_discrete_set, strict_range

from chil.bench.drivers.heater import FoundState, heater_current_control, voltage_down_control
from chil.bench.drivers.source import HeaterOutput, HeaterSource, rules
from chil.bench.errors import InstrumentError
from chil.chip import LimitError

__all__ = ["Keithley2600B", "Keithley2600BChannel", "K2600B_MODELS"]

#: model -> (SMUs per unit, DC current range mA, voltage range V), 2600B data sheet.
K2600B_MODELS = {
    "2601B": ("a", 3000.0, 40.0),
    "2602B": ("ab", 3000.0, 40.0),
    "2604B": ("ab", 3000.0, 40.0),
    "2611B": ("a", 1500.0, 200.0),
    "2612B": ("ab", 1500.0, 200.0),
    "2614B": ("ab", 1500.0, 200.0),
    "2634B": ("ab", 1500.0, 200.0),
    "2635B": ("a", 1500.0, 200.0),
    "2636B": ("ab", 1500.0, 200.0),
}


_SMU = r"(?P<ch>(?:node\[\d+\]\.)?smu[ab])"
_READABLE = re.compile(
    r"^(?:node\[\d+\]\.)?smu[ab]\.(source\.(leveli|levelv|limitv|func|output|compliance)|measure\.[iv]\(\))$"
    r"|^errorqueue\.(next\(\)|count)$"
)


def _tsp_bool(v) -> bool:
    return str(v).strip().lower() == "true"


class Keithley2600BChannel(HeaterOutput, Channel):
    """One SMU (``smua``/``smub``) of one unit; ``{ch}`` is its TSP name, e.g. ``node[2].smua``."""

    def __init__(self, parent, id, *, tsp_name: str, **kwargs):
        self.tsp_name = tsp_name
        super().__init__(parent, id, **kwargs)

    def insert_id(self, command: str) -> str:
        return command.format_map({"ch": self.tsp_name})

    source_mode = Channel.control(
        "print({ch}.source.func)",
        "{ch}.source.func = %d",
        """Control the source function: 'current' (OUTPUT_DCAMPS) or 'voltage' (OUTPUT_DCVOLTS).""",
        validator=strict_discrete_set,
        values={"current": 0, "voltage": 1},
        map_values=True,
        get_process=lambda v: int(round(v)),
    )

    current_mA = heater_current_control(
        "print({ch}.source.leveli)",
        "{ch}.source.leveli = %.6e",
        """Control the current setpoint in mA (sent in A), within the channel's HeaterLimit.""",
    )

    source_voltage_V = voltage_down_control(
        "print({ch}.source.levelv)", "{ch}.source.levelv = %.6e", """Control the source voltage, V: only toward 0 V."""
    )

    measured_current_mA = Channel.measurement(
        "print({ch}.measure.i())", """Measure the output current, mA.""", get_process=lambda v: v * 1e3
    )

    compliance_V = Channel.control(
        "print({ch}.source.limitv)",
        "{ch}.source.limitv = %g",
        """Control the compliance (voltage limit) while sourcing current, V.""",
        validator=strict_range,
        values=(0.0, 40.0),
        dynamic=True,
    )

    compliance_tripped = Channel.measurement(
        "print({ch}.source.compliance)",
        """Get whether the SMU is limited by its compliance (bool).""",
        cast=str,
        get_process=_tsp_bool,
    )

    output_enabled = Channel.control(
        "print({ch}.source.output)",
        "{ch}.source.output = %d",
        """Control the output (bool).""",
        validator=strict_discrete_set,
        values={True: 1, False: 0},
        map_values=True,
        get_process=lambda v: int(round(v)),
    )


class Keithley2600B(HeaterSource, Instrument):
    """2600B SourceMeter(s): ``nodes`` lists the TSP-Link nodes of the bank (1 = the unit addressed)."""

    RULES = rules(
        (rf"{_SMU}\.source\.func = 0", "mode_current"),
        (rf"{_SMU}\.source\.leveli = {{v}}", "current_A"),
        (rf"{_SMU}\.source\.levelv = {{v}}", "volts_down"),
        (rf"{_SMU}\.source\.limitv = {{v}}", None),
        (rf"{_SMU}\.source\.output = {{v}}", "output"),
        (r"errorqueue\.clear\(\)|\*IDN\?", None),
    )

    def __init__(self, adapter, name: str = "Keithley 2600B", *, model: str = "2602B", nodes=(1,), **kwargs):
        if model not in K2600B_MODELS:
            raise ValueError(f"unknown 2600B model {model!r}; choose one of {', '.join(K2600B_MODELS)}")
        nodes = tuple(int(n) for n in nodes)
        if not nodes or len(set(nodes)) != len(nodes) or not all(1 <= n <= 64 for n in nodes):
            raise ValueError(f"nodes must be distinct TSP-Link node numbers in 1..64, got {nodes}")
        kwargs.setdefault("includeSCPI", False)
        super().__init__(adapter, name, **kwargs)
        self.model, self.nodes = model, nodes
        smus, range_mA, v_max = K2600B_MODELS[model]
        self.heaters = {}
        for node in nodes:
            for smu in smus:
                tsp = f"smu{smu}" if node == 1 else f"node[{node}].smu{smu}"
                ch = self.add_child(Keithley2600BChannel, f"{node}{smu}", tsp_name=tsp)
                ch._init_heater(range_mA=range_mA, where=f"{name} {tsp}")
                ch.compliance_V_values = (0.0, v_max)
                self.heaters[f"{node}{smu}"] = ch

    def wire_channel(self, text: str):
        """The channel whose TSP name is ``text`` (``smua``, ``node[2].smub``)."""
        for ch in self.heaters.values():
            if ch.tsp_name == text:
                return ch
        raise LimitError(f"{self.name}: {text} is not one of this bank's SMUs; nothing was written")

    def guard(self, command: str) -> None:
        """``print`` of readable attributes only, and the assignments of ``RULES`` (LimitError otherwise)."""
        text = command.strip()
        m = re.fullmatch(r"print\((.*)\)", text, re.S)
        if m is None:
            return super().guard(text)
        bad = [e for e in (x.strip() for x in m.group(1).split(",")) if not _READABLE.match(e)]
        if bad:
            raise LimitError(f"{self.name}: {text!r} prints {bad[0]!r}, which chil does not read; nothing was written")

    def sync_message(self) -> tuple[str, object]:
        """``print("chil-sync-<n>")``: its reply is the marker itself."""
        marker = f"chil-sync-{self._sync_count + 1}"
        return f'print("{marker}")', lambda line: line == marker

    def found_states(self, ids) -> list[FoundState]:
        """Output, function, setpoints in one ``print``; the measured current of the SMUs that are on in another."""
        names = [self.heater(i).tsp_name for i in ids]
        exprs = [f"{n}.source.{a}" for n in names for a in ("output", "func", "leveli", "levelv")]
        flat = self.values("print(" + ", ".join(exprs) + ")", separator="\t")
        if len(flat) != 4 * len(ids):
            raise InstrumentError(f"{self.name}: print of {len(exprs)} values returned {len(flat)}")
        rows = [flat[4 * k : 4 * k + 4] for k in range(len(ids))]
        on_ids = [i for i, r in zip(ids, rows, strict=True) if round(float(r[0])) == 1]
        measured = dict(zip(on_ids, self.measure_currents_mA(on_ids), strict=True)) if on_ids else {}
        out = []
        for i, (on, func, li, lv) in zip(ids, rows, strict=True):
            ch, mode = self.heater(i), "current" if round(float(func)) == 0 else "voltage"
            state = FoundState(round(float(on)) == 1, mode, float(measured.get(i, 0.0)), float(lv), float(li) * 1e3)
            ch.limit.observe(state.measured_mA if state.on else state.setpoint_mA)
            ch.volts.observe(state.voltage_V)
            ch.current_mode_known = mode == "current"
            out.append(state)
        return out

    def _print_all(self, ids, expression: str, *, cast=float) -> list:
        names = [self.heater(i).tsp_name for i in ids]
        values = self.values(
            "print(" + ", ".join(expression.format(ch=n) for n in names) + ")", separator="\t", cast=cast
        )
        if len(values) != len(names):
            raise InstrumentError(f"{self.name}: print of {len(names)} values returned {len(values)}")
        return values

    def read_setpoints_mA(self, ids) -> np.ndarray:
        """Every listed SMU's ``source.leveli`` in one ``print`` (mA)."""
        out = np.asarray(self._print_all(ids, "{ch}.source.leveli"), dtype=float) * 1e3
        for i, v in zip(ids, out, strict=True):
            self.heater(i).limit.observe(v)
        return out

    def measure_currents_mA(self, ids) -> np.ndarray:
        """Every listed SMU's ``measure.i()`` in one ``print`` (mA)."""
        return np.asarray(self._print_all(ids, "{ch}.measure.i()"), dtype=float) * 1e3

    def compliance_tripped(self, ids) -> np.ndarray:
        """Every listed SMU's ``source.compliance`` in one ``print``."""
        return np.array([_tsp_bool(v) for v in self._print_all(ids, "{ch}.source.compliance", cast=str)])

    @property
    def id(self) -> str:
        """Get the identification (``*IDN?``, accepted by the 2600B TSP command interface)."""
        return self.ask("*IDN?").strip()

    def clear(self) -> None:
        """``errorqueue.clear()``."""
        self.write("errorqueue.clear()")

    def check_errors(self) -> list:
        """Drain ``errorqueue.next()`` until code 0; returns (code, message) pairs."""
        errors = []
        for _ in range(64):
            parts = self.ask("print(errorqueue.next())").strip().split("\t")
            try:
                code = int(float(parts[0]))
            except ValueError:
                raise InstrumentError(f"{self.name}: unreadable errorqueue.next() reply {parts!r}") from None
            if code == 0:
                break
            errors.append((code, parts[1] if len(parts) > 1 else ""))
        return errors
