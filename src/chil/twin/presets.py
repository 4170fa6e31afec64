"""The named presets of the twin (`chil params --presets`, `--preset NAME`): the paper chip and generated banks."""

from __future__ import annotations

import difflib

from chil.twin.params import BankParams, generated_bank, paper_4x4

__all__ = ["PRESETS", "PRESET_NOTES", "LARGE_DIE", "preset"]


#: Generator overrides for dies of a thousand rings and more (docs/performance.md, "Large dies"): a shorter
#: long-range crosstalk floor (a heat-sunk substrate), and channels with room for the fabrication spread plus the
#: neighbours' heating (1 nm apart, resonances 0.8 nm blue of their lasers at zero current). Without them the
#: common-mode heating of 1 024 heaters leaves no channel plan that programs a 64 x 16 bank (docs/bring-up.md §10).
LARGE_DIE = {
    "crosstalk_floor_length_um": 200.0,
    "design_detuning_nm": -0.8,
    "fsr_guard_nm": 2.0,
    "channel_spacing_nm": 1.0,
}


def _gen(rows, cols, **design):
    return lambda **kw: generated_bank(rows=rows, cols=cols, **{**design, **kw})


#: Named presets; each is a callable that accepts parameter overrides.
PRESETS = {
    "paper-4x4": paper_4x4,
    "gen-8x8": _gen(8, 8),
    "gen-16x16": _gen(16, 16),
    "gen-64x16": _gen(64, 16, **LARGE_DIE),
}

#: What each preset is (``chil params --presets``).
PRESET_NOTES = {
    "paper-4x4": "the paper's chip",
    "gen-8x8": "generated bank, 0.7 nm channels",
    "gen-16x16": "generated bank, 0.7 nm channels",
    "gen-64x16": "generated large die: heat-sunk substrate, 1 nm channels (LARGE_DIE)",
}


def preset(name: str, **overrides) -> BankParams:
    """Look up a preset by name (``chil params --presets`` lists them)."""
    if name not in PRESETS:
        close = difflib.get_close_matches(name, PRESETS, n=3)
        hint = f" Did you mean {', '.join(close)}?" if close else ""
        raise ValueError(f"unknown preset {name!r}; allowed: {', '.join(PRESETS)}.{hint}")
    return PRESETS[name](**overrides)
