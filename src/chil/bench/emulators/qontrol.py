"""Emulated Qontrol Q8iv / Q8b daisy chain, speaking the ASCII protocol of ``chil.bench.drivers.qontrol``.

Commands in either case (Qontrol's own ``qontrol.py`` sends ``nup=0``, ``nupall?``, ``vfull?`` in lower
case): ``I<ch>=<mA>`` (current mode), ``V<ch>=<V>`` (voltage mode), ``VMAX<ch>=<V>`` (compliance),
``IMAX<ch>=<mA>``, ``IVEC<first>=<mA>,<mA>,…`` / ``VVEC<first>=…`` (one module's channels at once), answered
``OK``; ``I<ch>?`` / ``V<ch>?`` return the measured current (mA) / voltage (V), ``IALL?`` / ``VALL?`` every
channel's, one line each; ``ID?``, ``NCHAN?``, ``VFULL?`` (e.g. ``12.0 V``), ``IFULL?`` (e.g. ``24.0 mA``),
``FIRMWARE?``, ``NUP=0``, ``NUP?``, ``NUPALL?`` (one line ``<type>-<serial> : <index>`` per module). Errors
are lines ``E<code>:<channel>``: a current beyond full scale or a value that is not a finite number
(``nan``, ``inf``) is refused with ``E11``, a bad channel with ``E12``, an unknown command with ``E10``; a
current the compliance limits reports ``E01`` (over-voltage) before its ``OK``. Any internal exception is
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
        if str(int(ch)) not in self.outputs:
            raise LookupError(ch)
        return self.outputs[str(int(ch))]

    def _command(self, text: str) -> list[str]:
        m = _CMD.match(text)
        if m is None:
            return ["E10:00"]
        cmd, ch, op, value = m.group(1).upper(), m.group(2), m.group(3), m.group(4).strip()
        if op == "?":
            return self._get(cmd, ch)
        return self._set(cmd, ch, value)

    def _get(self, cmd: str, ch: str) -> list[str]:
        modules = max(1, -(-self.n // 8))
        fixed = {
            "ID": f"{self.model}-00C0",
            "NCHAN": str(self.n),
            "VFULL": f"{self.v_full:.1f} V",
            "IFULL": f"{self.i_full:.1f} mA",
            "FIRMWARE": "v2.4.1",
            "NUP": str(modules - 1),
            "NUPALL": "\n".join(f"{self.model}-00C{k} : {k}" for k in range(modules)),
        }
        if cmd in fixed and not ch:
            return [fixed[cmd]]
        if cmd in ("IALL", "VALL") and not ch:
            return [self._get(cmd[0], str(c))[0] for c in range(8 * modules)]
        if cmd not in ("I", "V", "VMAX", "IMAX") or not ch:
            return ["E10:00"]
        try:
            o = self._out(ch)
        except LookupError:
            return [f"E12:{int(ch):02d}"]
        if cmd == "I":
            return [f"{o.actual_A() * 1e3:.4f}"]
        if cmd == "V":
            return [f"{o.volts():.4f}"]
        if cmd == "IMAX":
            return [f"{o.comp_A * 1e3:.4f}"]
        return [f"{o.comp_V:.4f}"]

    def _set(self, cmd: str, ch: str, value: str) -> list[str]:
        if cmd == "NUP" and not ch:
            return ["OK"]
        if cmd in ("IVEC", "VVEC") and ch:
            values = value.split(",")
            out: list[str] = []
            for k, text in enumerate(values):
                lines = self._set(cmd[0], str(int(ch) + k), text.strip())
                out += [line for line in lines if line != "OK"]
            return out + ["OK"]
        if cmd not in ("I", "V", "VMAX", "IMAX") or not ch:
            return ["E10:00"]
        try:
            o = self._out(ch)
            v = float(value)
            if not np.isfinite(v):
                raise ValueError(value)
        except LookupError:
            return [f"E12:{int(ch):02d}"]
        except ValueError:
            return [f"E11:{int(ch):02d}"]
        try:
            if cmd == "I":  # the level first, then the mode: a channel taken over at the current it carries
                o.write_current(v * 1e-3)
                o.write_mode("CURR")
            elif cmd == "V":
                o.write_voltage(v)
                o.write_mode("VOLT")
            elif cmd == "IMAX":
                o.write_compliance_current(v * 1e-3)
            else:
                o.write_compliance(v)
        except ScpiError:
            return [f"E11:{int(ch):02d}"]
        return ([f"E01:{int(ch):02d}"] if o.tripped() else []) + ["OK"]
