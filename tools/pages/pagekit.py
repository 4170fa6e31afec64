"""What every page writer uses: the repository root, records by path, Markdown tables, number formats."""

from __future__ import annotations

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"


def load(rel: str, *, root: Path = ROOT, writer: str = "the page writers") -> dict:
    """The JSON record at ``rel`` (relative to ``root``); a SystemExit naming it when it is missing."""
    path = root / rel
    if not path.is_file():
        raise SystemExit(f"{rel} is missing: run the command {writer} lists for it first")
    return json.loads(path.read_text())


def row(*cells) -> str:
    """One Markdown table row."""
    return "| " + " | ".join(str(c) for c in cells) + " |"


def table(header, rows) -> str:
    """A Markdown table: the header, its rule, then ``rows`` (sequences of cells)."""
    return "\n".join([row(*header), "|" + "---|" * len(header), *(row(*r) for r in rows)])


def write_page(path: Path, text: str, argv=None) -> int:
    """A page writer's ``main``: write ``text`` to ``path``, or with ``--check`` (in ``argv``) only say whether the
    page on disk is out of date (exit status 1)."""
    import sys

    check = "--check" in (sys.argv[1:] if argv is None else argv)
    if check:
        stale = not path.is_file() or path.read_text() != text
        if stale:
            print(f"out of date: {path.relative_to(ROOT)}")
        return int(stale)
    path.write_text(text)
    print(f"wrote {path.relative_to(ROOT)}")
    return 0


def f(v, fmt=".2f", none="-"):
    """``v`` in ``fmt``, or ``none`` for None."""
    return none if v is None else format(v, fmt)
