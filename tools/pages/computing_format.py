"""How docs/computing.md prints numbers and tables."""

from __future__ import annotations

from tools.pages.pagekit import row

PAPER_KEYS = (
    ("eigvec_error_mean", "first eigenvector error (eq. 6)"),
    ("eigval_error_mean", "first eigenvalue error (eq. 7)"),
    ("decomposition_error_mean", "eigendecomposition error (eq. 8, RMS)"),
)


def g(x, digits: int = 2) -> str:
    """A number as the tables print it (2 significant digits; '-' for None)."""
    return "-" if x is None else f"{x:.{digits}g}"


def pct(x) -> str:
    return f"{100 * x:.1f} %"


def yes(ok: bool) -> str:
    return "yes" if ok else "**no**"


def cmd(rec: dict) -> str:
    return f"`{rec['command']}`"


def table(header, rows) -> str:
    """A Markdown table of ``rows`` already written as rows (:func:`row`), with ``header``."""
    return "\n".join([row(*header), row(*["---"] * len(header)), *rows])


__all__ = ["PAPER_KEYS", "g", "pct", "yes", "cmd", "row", "table"]
