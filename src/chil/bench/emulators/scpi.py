"""A SCPI instrument as the standards describe it: parsing, error queue, common commands.

What the emulators share (IEEE 488.2 and SCPI-1999 rules), so that a driver that works here is
not relying on shortcuts a real instrument would refuse:

* a program message may hold several commands joined by ``;``; a command without a leading
  ``:`` continues at the level of the previous one (``:SOUR1:CURR 1E-3;VOLT 2`` sets
  ``:SOUR1:VOLT``); the replies of the queries in one message come back in one line joined by
  ``;``;
* headers match in long or short form in any case, with optional nodes (``[:LEVel]``) and
  numeric suffixes (``SENSe#`` - 1 when omitted);
* numbers may carry unit suffixes (``1542.2nm``, ``10 dBm``, ``5 mA``);
* errors go to a queue read by ``:SYSTem:ERRor[:NEXT]?`` (``+0,"No error"`` when empty); a full
  queue replaces its newest entry by ``-350,"Queue overflow"``; an unknown header queues
  ``-113``, a bad argument ``-104``/``-222``/``-224``, a conflict ``-221``;
* any exception inside an emulator becomes ``-300,"Device-specific error; ..."`` - the
  connection never dies and the query simply gets no reply, as on an instrument;
* numbers are decimal (``NaN`` and ``INF`` are refused, ``-104``); ``MINimum``/``MAXimum``/``DEFault``
  where the command allows them (:func:`number_or_limit`);
* ``SETTINGS``: settings an instrument accepts and reports back that no physics depends on
  (NPLC, ranges, display, …), each with its type and range, so that clients that set them work;
* ``*IDN?``, ``*CLS``, ``*RST`` (resets the instrument state), ``*OPC?``, ``*OPC``, ``*WAI``,
  ``*ESR?``, ``*ESE``, ``*STB?``.
"""

from __future__ import annotations

import re

__all__ = ["ScpiError", "ScpiEmulator", "number", "number_or_limit", "boolean", "header_regex", "split_message"]

_NUM = re.compile(r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*([A-Za-z/]*)\s*$")
_UNIT = {
    "": 1.0,
    "M": 1.0,
    "NM": 1e-9,
    "PM": 1e-12,
    "UM": 1e-6,
    "S": 1.0,
    "MS": 1e-3,
    "US": 1e-6,
    "A": 1.0,
    "MA": 1e-3,
    "UA": 1e-6,
    "V": 1.0,
    "MV": 1e-3,
    "DB": 1.0,
    "DBM": 1.0,
    "NM/S": 1e-9,
    "M/S": 1.0,
    "W": 1.0,
    "MW": 1e-3,
    "UW": 1e-6,
    "NW": 1e-9,
    "PW": 1e-12,
}


class ScpiError(Exception):
    """A command the instrument refuses: queued as ``code,"message"``."""

    def __init__(self, code: int, message: str):
        super().__init__(f'{code},"{message}"')
        self.code, self.message = code, message


def number(arg: str, *, default_unit: str = "") -> float:
    """A SCPI number with optional unit suffix, in SI base units (dB and dBm as given; MIN/MAX refused)."""
    m = _NUM.match(arg)
    unit = (m.group(2).upper() if m else "") or default_unit.upper()
    if not m or unit not in _UNIT:
        raise ScpiError(-104, f"Data type error; {arg.strip()!r}")
    return float(m.group(1)) * _UNIT[unit]


def number_or_limit(arg: str, low: float, high: float, *, default=None, default_unit: str = "") -> float:
    """A number (SI units) or MINimum / MAXimum / DEFault; -222 outside [low, high]."""
    word = arg.strip().upper()
    named = {"MIN": low, "MINIMUM": low, "MAX": high, "MAXIMUM": high, "DEF": default, "DEFAULT": default}
    v = named.get(word) if word in named else number(arg, default_unit=default_unit)
    if v is None:
        raise ScpiError(-224, f"Illegal parameter value; {arg.strip()!r}")
    if not low <= v <= high:
        raise ScpiError(-222, f"Data out of range; {v:g} outside [{low:g}, {high:g}]")
    return v


def boolean(arg: str) -> bool:
    """A SCPI boolean argument (1/ON/0/OFF) as a bool; a ValueError for anything else."""
    a = arg.strip().upper()
    if a in ("1", "ON", "+1"):
        return True
    if a in ("0", "OFF", "+0"):
        return False
    raise ScpiError(-104, f"Data type error; {arg.strip()!r}")


def _node(text: str) -> str:
    numbered = text.endswith("#")
    word = text.rstrip("#")
    short = "".join(c for c in word if not c.islower()) or word
    long_, short_ = re.escape(word.upper()), re.escape(short.upper())
    alt = long_ if short_ == long_ else f"(?:{long_}|{short_})"
    return alt + (r"(\d*)" if numbered else "")


def header_regex(pattern: str) -> re.Pattern:
    """``'SENSe#[:CHANnel#]:POWer:ATIMe?'`` -> a regex of the upper-cased header; '#' captures a suffix."""
    query = pattern.endswith("?")
    body = pattern.rstrip("?").lstrip(":")
    out = ""
    for opt, node in re.findall(r"\[:?([A-Za-z#*]+)\]|:?([A-Za-z#*]+)", body):
        out += f"(?::{_node(opt)})?" if opt else (":" if out else "") + _node(node)
    return re.compile("^:?" + out + (r"\?" if query else "") + "$")


def split_message(message: str) -> list[str]:
    """Split a program message at ``;`` outside quotes and parentheses."""
    out, cur, depth, quote = [], "", 0, None
    for ch in message:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        elif ch == ";" and depth == 0:
            out.append(cur)
            cur = ""
            continue
        cur += ch
    out.append(cur)
    return [c.strip() for c in out if c.strip()]


class ScpiEmulator:
    """Base of the SCPI emulators: subclasses list ``COMMANDS`` = ((pattern, method name), ...).

    A method takes ``(suffixes, args)`` - the numeric suffixes of its header (1 where omitted) and
    the argument text - and returns a reply (str or bytes) for a query, None for a command.
    """

    COMMANDS: tuple = ()
    #: (header pattern without '?', kind, default): kind ("num", low, high), ("bool",) or ("choice", (words...))
    SETTINGS: tuple = ()
    IDN = "chil,virtual-instrument,0,1.0"
    #: Error queue length (SCPI-99 requires at least 2; instruments keep 10-100).
    ERROR_QUEUE = 30

    def __init__(self, bench, spec):
        self.bench, self.spec = bench, spec
        self.errors: list[str] = []
        common = (
            ("*IDN?", "_idn"),
            ("*CLS", "_cls"),
            ("*RST", "_rst"),
            ("*OPC?", "_opc_q"),
            ("*OPC", "_noop"),
            ("*WAI", "_noop"),
            ("*ESR?", "_esr"),
            ("*ESE", "_set_ese"),
            ("*ESE?", "_get_ese"),
            ("*STB?", "_stb"),
            ("SYSTem:ERRor[:NEXT]?", "_syst_err"),
            ("SYSTem:ERRor:COUNt?", "_err_count"),
        )
        self._table = [(header_regex(p), getattr(self, m)) for p, m in common + tuple(self.COMMANDS)]
        for k, (pattern, kind, default) in enumerate(self.SETTINGS):
            self._table.append((header_regex(pattern), self._setting_setter(k, kind)))
            self._table.append((header_regex(pattern + "?"), self._setting_getter(k, kind, default)))
        self.settings: dict = {}
        self.ese = 0
        self.reset()

    # ------------------------------------------------------------------ subclass hooks
    def reset(self) -> None:
        """Instrument state after power-on / ``*RST`` (the error queue is kept, as ``*RST`` does)."""

    # ------------------------------------------------------------------ message handling
    def push_error(self, code: int, message: str) -> None:
        if len(self.errors) < self.ERROR_QUEUE:
            self.errors.append(f'{code},"{message}"')
        else:
            self.errors[-1] = '-350,"Queue overflow"'

    def handle(self, message: str) -> bytes | None:
        """Process one program message; return the reply (without terminator) or None."""
        replies: list = []
        path: list[str] = []
        for unit in split_message(message):
            header, _, args = unit.partition(" ")
            if path and not header.startswith((":", "*")):
                header = ":" + ":".join(path + [header])
            if not header.startswith("*"):
                path = header.lstrip(":").rstrip("?").split(":")[:-1]
            try:
                out = self._dispatch(header, args)
            except ScpiError as e:
                self.push_error(e.code, e.message)
                continue
            except Exception as e:  # an emulator bug must look like an instrument error, never kill the link
                self.push_error(-300, f"Device-specific error; {type(e).__name__}: {e}")
                continue
            if out is not None:
                replies.append(out)
        if not replies:
            return None
        if len(replies) == 1:
            return replies[0] if isinstance(replies[0], bytes) else str(replies[0]).encode()
        return b";".join(r if isinstance(r, bytes) else str(r).encode() for r in replies)

    def _dispatch(self, header: str, args: str):
        key = header.upper()
        for regex, method in self._table:
            m = regex.match(key)
            if m is not None:
                return method(tuple(int(g) if g else 1 for g in m.groups()), args)
        raise ScpiError(-113, "Undefined header")

    # ------------------------------------------------------------------ inert settings
    def _setting_setter(self, k: int, kind: tuple):
        def set_(sfx, args):
            if kind[0] == "num":
                value = number_or_limit(args, kind[1], kind[2], default=kind[1])
            elif kind[0] == "bool":
                value = boolean(args)
            else:
                word = args.strip().strip("'\"").upper()
                match = [c for c in kind[1] if word and c.upper().startswith(word[:4])]
                if not match:
                    raise ScpiError(-224, f"Illegal parameter value; {args.strip()!r}")
                value = match[0]
            self.settings[(k, sfx)] = value

        return set_

    def _setting_getter(self, k: int, kind: tuple, default):
        def get(sfx, args):
            value = self.settings.get((k, sfx), default)
            if kind[0] == "num":
                limit = {"MIN": kind[1], "MAX": kind[2]}.get(args.strip().upper()[:3])
                return f"{limit if limit is not None else value:+.6E}"
            if kind[0] == "bool":
                return "1" if value else "0"
            return str(value)

        return get

    # ------------------------------------------------------------------ common commands
    def _idn(self, sfx, args):
        return self.IDN

    def _cls(self, sfx, args):
        self.errors.clear()

    def _rst(self, sfx, args):
        self.settings.clear()
        self.reset()

    def _opc_q(self, sfx, args):
        return "1"

    def _noop(self, sfx, args):
        return None

    def _esr(self, sfx, args):
        return "0"

    def _set_ese(self, sfx, args):
        self.ese = int(number_or_limit(args, 0, 255))

    def _get_ese(self, sfx, args):
        return str(self.ese)

    def _stb(self, sfx, args):
        return "4" if self.errors else "0"

    def _syst_err(self, sfx, args):
        return self.errors.pop(0) if self.errors else '+0,"No error"'

    def _err_count(self, sfx, args):
        return str(len(self.errors))
