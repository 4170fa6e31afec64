"""Fault modes of the virtual bench (``[virtual] faults``, ``chil virtual-bench --fault``), checked against the
bench file: a fault that names no instrument or channel of the file is refused (ValueError: exit code 2), never
silently not applied. What each fault does is :mod:`chil.bench.virtual`'s and :mod:`chil.bench.server`'s.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FAULT_KINDS", "check_fault"]

#: fault modes of the virtual bench.
FAULT_KINDS = (
    "heater-above-limit",
    "voltage-mode",
    "open-heater",
    "stale-reading",
    "drop-connection",
    "hang",
    "swap",
    "laser-locked",
)
_FAULT_FORMS = {
    "heater-above-limit": "heater-above-limit:<source>:<channel>=<mA>",
    "voltage-mode": "voltage-mode:<source>:<channel>=<V>",
    "open-heater": "open-heater:<source>:<channel>",
    "stale-reading": "stale-reading:<meter>",
    "drop-connection": "drop-connection:<instrument>[:<messages>]",
    "hang": "hang:<instrument>[:<messages>]",
    "swap": "swap:<instrument>:<a>,<instrument>:<b>",
    "laser-locked": "laser-locked:<laser>",
}


def _unknown(fault: str, name: str, instruments: dict) -> str:
    return f"fault {fault!r} names {name!r}, which is not in [instruments] ({', '.join(instruments)})"


def check_fault(fault: str, instruments: dict) -> str:
    """``fault`` if it names a known kind and instruments/channels of the bench file; ValueError otherwise."""
    kind, _, arg = str(fault).partition(":")
    if kind not in FAULT_KINDS:
        raise ValueError(f"unknown fault {fault!r}; kinds: {', '.join(FAULT_KINDS)}")
    form = _FAULT_FORMS[kind]

    def channel(text: str) -> None:
        name, _, cid = text.partition(":")
        if name not in instruments:
            raise ValueError(
                f"fault {fault!r} names {name!r}, which is not in [instruments] ({', '.join(instruments)})"
            )
        if cid not in instruments[name].channel_ids:
            raise ValueError(
                f"fault {fault!r}: {name!r} has no channel {cid!r} ({', '.join(instruments[name].channel_ids)})"
            )

    try:
        if kind in ("heater-above-limit", "voltage-mode"):
            target, _, value = arg.partition("=")
            channel(target)
            if not np.isfinite(float(value)):
                raise ValueError
        elif kind == "open-heater":
            channel(arg)
        elif kind == "swap":
            a, b = arg.split(",")
            channel(a)
            channel(b)
        else:
            name, _, n = arg.partition(":")
            if name not in instruments:
                raise ValueError(
                    f"fault {fault!r} names {name!r}, which is not in [instruments] ({', '.join(instruments)})"
                )
            if n and int(n) < 0:
                raise ValueError
    except ValueError as e:
        if str(e):
            raise
        raise ValueError(f"fault {fault!r} is malformed; write {form}") from None
    return fault
