"""Emulated Qontrol Q8iv / Q8b daisy chain, speaking the ASCII protocol of ``chil.bench.drivers.qontrol``.

``I<ch>=<mA>`` (current mode), ``V<ch>=<V>`` (voltage mode), ``VMAX<ch>=<V>`` (compliance), answered
``OK``; ``I<ch>?`` / ``V<ch>?`` return the measured current (mA) / voltage (V); ``ID?``,
``NCHAN?``, ``VFULL?`` (e.g. ``12.0 V``), ``IFULL?`` (e.g. ``24.0 mA``), ``FIRMWARE?``,
``NUP=0``, ``NUPALL?``. Errors are lines ``E<code>:<channel>``: a current beyond full scale is
refused with ``E11``, a bad channel with ``E12``, an unknown command with ``E10``; a current the
compliance limits reports ``E01`` (over-voltage) before its ``OK``. Any internal exception is
answered ``E00:00`` (unknown error) - the link stays up.
"""

from __future__ import annotations

import re

import numpy as np

from chil.bench.emulators.scpi import ScpiError
from chil.bench.emulators.sources import EmulatedOutput

__all__ = ["QontrolEmulator"]

_CMD = re.compile(r"^([A-Za-z]+?)(\d*)\s*([=?])\s*(.*)$")


class QontrolEmulator:
    """A Qontrol chain of ``channels`` outputs (model from the driver name)."""

    def __init__(self, bench, spec):
        from chil.bench.drivers.qontrol import QONTROL_MODELS

        self.bench, self.spec = bench, spec
        self.model = spec.info.fixed["model"]
        self.i_full, self.v_full = QONTROL_MODELS[self.model]
        self.n = int(spec.options.get("channels", 8))
        self.outputs = {
            str(c): EmulatedOutput(bench, spec.name, str(c), range_A=self.i_full * 1e-3, max_V=self.v_full)
            for c in range(self.n)
        }
        self.reset()

    def reset(self) -> None:
        for o in self.outputs.values():
            o.reset()
            o.comp_V, o.on = self.v_full, True  # no output relay; 0 V voltage mode carries no current

    def handle(self, message: str) -> bytes | None:
        try:
            lines = self._command(message.strip())
        except Exception:  # never let an emulator bug close the link
            lines = ["E00:00"]
        return "\n".join(lines).encode() if lines else None

    def _out(self, ch: str) -> EmulatedOutput:
        if ch not in self.outputs:
            raise LookupError(ch)
        return self.outputs[ch]

    def _command(self, text: str) -> list[str]:
        m = _CMD.match(text)
        if m is None:
            return ["E10:00"]
        cmd, ch, op, value = m.group(1).upper(), m.group(2), m.group(3), m.group(4).strip()
        if op == "?":
            return self._get(cmd, ch)
        return self._set(cmd, ch, value)

    def _get(self, cmd: str, ch: str) -> list[str]:
        fixed = {
            "ID": f"{self.model}-00C1",
            "NCHAN": str(self.n),
            "VFULL": f"{self.v_full:.1f} V",
            "IFULL": f"{self.i_full:.1f} mA",
            "FIRMWARE": "v2.4.1",
            "NUPALL": "\n".join(f"{self.model}-00C{k}: {k}" for k in range(max(1, self.n // 8))),
        }
        if cmd in fixed and not ch:
            return [fixed[cmd]]
        if cmd not in ("I", "V", "VMAX") or not ch:
            return ["E10:00"]
        try:
            o = self._out(ch)
        except LookupError:
            return [f"E12:{int(ch):02d}"]
        if cmd == "I":
            return [f"{o.actual_A() * 1e3:.4f}"]
        if cmd == "V":
            r = o.load_ohm
            return [f"{o.actual_A() * r if np.isfinite(r) else (o.comp_V if o.tripped() else 0.0):.4f}"]
        return [f"{o.comp_V:.4f}"]

    def _set(self, cmd: str, ch: str, value: str) -> list[str]:
        if cmd == "NUP" and not ch:
            return ["OK"]
        if cmd not in ("I", "V", "VMAX") or not ch:
            return ["E10:00"]
        try:
            o = self._out(ch)
            v = float(value)
        except LookupError:
            return [f"E12:{int(ch):02d}"]
        except ValueError:
            return [f"E11:{int(ch):02d}"]
        try:
            if cmd == "I":
                o.write_current(v * 1e-3)
                o.write_mode("CURR")
            elif cmd == "V":
                o.write_voltage(v)
                o.write_mode("VOLT")
            else:
                o.write_compliance(v)
        except ScpiError:
            return [f"E11:{int(ch):02d}"]
        return ([f"E01:{int(ch):02d}"] if o.tripped() else []) + ["OK"]
