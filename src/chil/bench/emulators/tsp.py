"""Emulated Keithley 2600B SourceMeters on TSP-Link: the TSP statements ``chil.bench.drivers.keithley_2600`` sends.

One statement per message: ``print(e1, e2, ...)`` (values tab-separated, numbers as ``%.5e``,
booleans ``true``/``false``), an assignment ``<smu>.<attr> = <value>`` (spaces optional), a call
(``reset()``, ``<smu>.reset()``, ``errorqueue.clear()``, a bare ``<smu>.measure.i()``). ``<smu>`` is
``smua``/``smub`` of the unit addressed or ``node[N].smua`` on TSP-Link. Attributes: ``source.leveli``,
``levelv``, ``limiti``, ``limitv``, ``rangei``, ``rangev``, ``autorangei``, ``autorangev``, ``func``,
``output``, ``compliance`` (read only); ``measure.nplc``, ``rangei``, ``rangev``, ``autorangei``,
``autorangev``; ``sense``; readings ``measure.i()``, ``measure.v()``, ``measure.r()``; ``errorqueue.next()``,
``errorqueue.count`` and the constants ``OUTPUT_DCAMPS`` (0), ``OUTPUT_DCVOLTS`` (1), ``OUTPUT_OFF`` (0),
``OUTPUT_ON`` (1) - everything pymeasure's ``Keithley2600`` sends. A string literal prints as itself
(``print("x")``). IEEE 488.2 ``*IDN?``, ``*CLS``, ``*RST``, ``*OPC?`` are accepted too. Anything else
queues a TSP syntax error (-285); ``nan``/``inf`` (nil in Lua) -285; a value out of range -222; an internal
exception -286 (runtime error) - never a dead link.
"""

from __future__ import annotations

import re

from chil.bench.emulators.sources import EmulatedOutput

__all__ = ["Keithley2600Emulator"]

_SMU = r"(?:node\[(\d+)\]\.)?smu([ab])"
_INERT = (
    "source.limiti",
    "source.rangei",
    "source.rangev",
    "source.autorangei",
    "source.autorangev",
    "measure.nplc",
    "measure.rangei",
    "measure.rangev",
    "measure.autorangei",
    "measure.autorangev",
    "sense",
)
_SETTABLE = ("source.leveli", "source.levelv", "source.limitv", "source.func", "source.output") + _INERT
_ATTR = re.compile(
    rf"^{_SMU}\.(source\.(?:leveli|levelv|limiti|limitv|rangei|rangev|autorangei|autorangev|func|output|compliance)|"
    r"measure\.(?:nplc|rangei|rangev|autorangei|autorangev|[ivr]\(\))|sense|"
    r"OUTPUT_DCAMPS|OUTPUT_DCVOLTS|OUTPUT_OFF|OUTPUT_ON)$"
)
_ASSIGN = re.compile(rf"^{_SMU}\.({'|'.join(re.escape(a) for a in _SETTABLE)})\s*=\s*(.+)$")
_CALL = re.compile(rf"^{_SMU}\.measure\.[ivr]\(\)$")
_CONST = {"OUTPUT_DCAMPS": 0, "OUTPUT_DCVOLTS": 1, "OUTPUT_OFF": 0, "OUTPUT_ON": 1}


class _TspError(Exception):
    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code, self.message = code, message


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return f"{float(v):.5e}"
    return str(v)


class Keithley2600Emulator:
    """2600B units on TSP-Link nodes ``spec.options['nodes']``."""

    IDN = "Keithley Instruments Inc., Model 2602B, VIRTUAL, chil"

    def __init__(self, bench, spec):
        from chil.bench.drivers.keithley_2600 import K2600B_MODELS

        self.bench, self.spec = bench, spec
        model = spec.options.get("model", "2602B")
        smus, range_mA, v_max = K2600B_MODELS[model]
        self.IDN = f"Keithley Instruments Inc., Model {model}, VIRTUAL, chil"
        self.outputs = {
            f"{n}{s}": EmulatedOutput(bench, spec.name, f"{n}{s}", range_A=range_mA * 1e-3, max_V=v_max)
            for n in spec.options.get("nodes", [1])
            for s in smus
        }
        self.errors: list[tuple] = []
        self.inert: dict = {}

    def reset(self) -> None:
        for o in self.outputs.values():
            o.reset()
        self.inert = {}

    def handle(self, message: str) -> bytes | None:
        text = message.strip()
        try:
            out = self._statement(text)
        except _TspError as e:
            self._push(e.code, e.message)
            return None
        except Exception as e:  # an emulator bug: a runtime error, the link stays up
            self._push(-286, f"TSP Runtime error: {type(e).__name__}: {e}")
            return None
        return None if out is None else out.encode()

    def _push(self, code: int, message: str) -> None:
        if len(self.errors) < 30:
            self.errors.append((code, message))
        else:
            self.errors[-1] = (-350, "Queue overflow")

    def _smu(self, node, smu) -> EmulatedOutput:
        key = f"{int(node) if node else 1}{smu}"
        if key not in self.outputs:
            raise _TspError(-285, f"TSP Syntax error: attempt to index a nil value (smu{smu} on node {node or 1})")
        return self.outputs[key]

    def _statement(self, text: str):
        common = {"*IDN?": self.IDN, "*OPC?": "1"}
        if text.upper() in common:
            return common[text.upper()]
        if text.upper() in ("*CLS", "ERRORQUEUE.CLEAR()"):
            self.errors.clear()
            return None
        if text.upper() == "*RST" or text == "reset()":
            self.reset()
            return None
        m = re.match(rf"^{_SMU}\.reset\(\)$", text)
        if m:
            self._smu(*m.groups()).reset()
            return None
        if _CALL.match(text):  # a reading called as a statement: measured, nothing printed
            return None
        m = re.match(r"^print\((.*)\)$", text, re.S)
        if m:
            return "\t".join(_fmt(v) for e in _split(m.group(1)) for v in self._value(e))
        m = _ASSIGN.match(text)
        if m:
            self._assign(self._smu(m.group(1), m.group(2)), m.group(3), m.group(4).strip())
            return None
        raise _TspError(-285, f"TSP Syntax error at line 1: unexpected symbol near '{text[:30]}'")

    def _number(self, text: str) -> float:
        m = re.match(rf"^{_SMU}\.(OUTPUT_\w+)$", text)
        if m and m.group(3) in _CONST:
            return float(_CONST[m.group(3)])
        try:
            v = float(text)
        except ValueError:
            raise _TspError(-285, f"TSP Syntax error: bad value '{text[:30]}'") from None
        if text.strip().lower().lstrip("+-") in ("nan", "inf", "infinity"):  # nil in Lua
            raise _TspError(-285, f"TSP Syntax error: attempt to use a nil value ('{text[:30]}')")
        return v

    def _assign(self, o: EmulatedOutput, attr: str, value: str) -> None:
        v = self._number(value)
        try:
            if attr == "source.leveli":
                o.write_current(v)
            elif attr == "source.levelv":
                o.write_voltage(v)
            elif attr == "source.limitv":
                o.write_compliance(v)
            elif attr == "source.func" or attr == "func":
                o.write_mode("CURR" if v == 0 else "VOLT")
            elif attr in ("source.output", "output"):
                o.write_output(v != 0)
            elif attr == "source.limiti":
                o.write_compliance_current(v)
                self.inert[(o.id, attr)] = v
            else:
                self.inert[(o.id, attr)] = v
        except Exception as e:
            raise _TspError(-222, f"Parameter data out of range: {e}") from None

    def _value(self, expr: str) -> tuple:
        if len(expr) >= 2 and expr[0] == expr[-1] and expr[0] in "\"'":
            return (expr[1:-1],)
        if expr == "errorqueue.next()":
            code, msg = self.errors.pop(0) if self.errors else (0, "Queue Is Empty")
            return (code, msg, 0, 0)
        if expr == "errorqueue.count":
            return (len(self.errors),)
        m = _ATTR.match(expr)
        if m is None:
            return (self._number(expr),)
        o, attr = self._smu(m.group(1), m.group(2)), m.group(3)
        values = {
            "source.leveli": o.set_A,
            "source.levelv": o.set_V,
            "source.limitv": o.comp_V,
            "source.func": 0 if o.mode == "CURR" else 1,
            "source.output": 1 if o.on else 0,
            "source.compliance": o.tripped(),
            "source.limiti": o.comp_A,
            "measure.i()": o.actual_A(),
            "measure.v()": o.volts(),
            "measure.r()": o.volts() / o.actual_A() if o.actual_A() else 9.91e37,
        }
        if attr in values:
            return (values[attr],)
        if attr in _CONST:
            return (_CONST[attr],)
        defaults = {"measure.nplc": 1.0, "sense": 0.0, "source.autorangei": 1.0, "source.autorangev": 1.0}
        return (self.inert.get((o.id, attr), defaults.get(attr, 0.0)),)


def _split(args: str) -> list[str]:
    out, cur, depth = [], "", 0
    for ch in args:
        if ch in "([":
            depth += 1
        elif ch in ")]":
            depth -= 1
        if ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
            continue
        cur += ch
    if cur.strip():
        out.append(cur.strip())
    return out
