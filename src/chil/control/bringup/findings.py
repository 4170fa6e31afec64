"""What a preparation found and decided, for people and for the record: a :class:`Finding` per fact.

Every step of :func:`chil.prepare` that checks something (the cold spectra, the one-ring model, the
initialisation, the identification, the channel plan) says what it saw as findings: which rings, the
cause, and the next step where the user can do something. A finding is either a *note* (what was
checked and decided, nothing to do) or a *problem* (rings that cannot be reached, a measurement that
was not trusted, a step that failed and what took its place); problems are named in the message of
every programming result of the session.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

__all__ = ["Finding", "NOTE", "PROBLEM", "problems", "summary", "as_reasons"]

#: What was checked and decided (nothing to do).
NOTE = "note"
#: Something the user must know: rings out of reach, a measurement not trusted, a step that failed.
PROBLEM = "problem"


def _rings_text(rings) -> str:
    shown = ", ".join(f"({i},{j})" for i, j in rings[:8])
    return shown + (f" and {len(rings) - 8} more" if len(rings) > 8 else "")


@dataclass(frozen=True)
class Finding:
    """One finding: ``step`` that made it ("cold spectra", "model", "initialisation", "identification", "plan",
    "bring-up"), ``cause`` (what was seen), the ``rings`` ((row, col) pairs) it concerns, ``advice`` (the
    next step, "" if none) and ``level`` (:data:`NOTE` or :data:`PROBLEM`)."""

    step: str
    cause: str
    rings: tuple = ()
    advice: str = ""
    level: str = NOTE

    def __post_init__(self):
        if self.level not in (NOTE, PROBLEM):
            raise ValueError(f"finding level must be {NOTE!r} or {PROBLEM!r}, got {self.level!r}")
        object.__setattr__(self, "rings", tuple((int(i), int(j)) for i, j in self.rings))

    @property
    def problem(self) -> bool:
        """Whether the user must know (a :data:`PROBLEM`)."""
        return self.level == PROBLEM

    def text(self) -> str:
        """One line: step, rings, cause and advice."""
        rings = f"ring(s) {_rings_text(self.rings)}: " if self.rings else ""
        advice = f" -> {self.advice}" if self.advice else ""
        return f"{self.step}: {rings}{self.cause}{advice}"

    def as_dict(self) -> dict:
        """Plain data (JSON)."""
        return {
            "step": self.step,
            "level": self.level,
            "rings": [list(r) for r in self.rings],
            "cause": self.cause,
            "advice": self.advice,
        }

    @classmethod
    def from_dict(cls, d: dict) -> Finding:
        """The finding :meth:`as_dict` wrote (ValueError for a malformed one)."""
        try:
            return cls(
                step=str(d["step"]),
                cause=str(d["cause"]),
                rings=tuple(tuple(r) for r in d.get("rings", ())),
                advice=str(d.get("advice", "")),
                level=str(d.get("level", NOTE)),
            )
        except (KeyError, TypeError) as e:
            raise ValueError(f"malformed finding {d!r} ({e})") from None


def as_reasons(findings, why: str) -> tuple:
    """``findings`` that a later step answered (e.g. the bring-up they called for), as notes saying so."""
    return tuple(dataclasses.replace(f, level=NOTE, advice=why) if f.problem else f for f in findings)


def problems(findings) -> tuple:
    """The findings the user must know (:data:`PROBLEM`)."""
    return tuple(f for f in findings if f.problem)


def summary(findings, *, limit: int = 4) -> str:
    """The problems among ``findings`` in one clause for a result's message ("" when there is none)."""
    found = problems(findings)
    if not found:
        return ""
    text = "; ".join(f.text() for f in found[:limit])
    if len(found) > limit:
        text += f"; ... ({len(found) - limit} more in session.report())"
    return "preparation: " + text
