"""A shared catalogue of seeded test chips: name -> BankParams factory and seed.

Use ``make(name)`` for a fresh twin, or the session fixtures in conftest.py for a
characterised + initialised one (``prepared("paper")``).
"""

from __future__ import annotations

import functools

from chil.twin import generated_bank, make_twin, paper_4x4

CHIPS = {
    "paper": (lambda: paper_4x4(), 1),
    "paper-quiet": (
        lambda: paper_4x4(
            relative_power_noise=0.0, detector_noise_mW=0.0, osa_noise=0.0, ambient_wander_K_per_sqrt_s=0.0
        ),
        1,
    ),
    "paper-2x1": (lambda: paper_4x4(rows=2, cols=1, wavelengths_nm=(1542.2,), radius_um=(20.0,)), 2),
    "gen-8x8": (lambda: generated_bank(rows=8, cols=8), 3),
    # the fault matrix's chip (chil faults --seed 0): ring (2, 3) sits cold on laser 2
    "paper-s0": (lambda: paper_4x4(), 0),
}


def params(name):
    return CHIPS[name][0]()


def make(name, **kw):
    factory, seed = CHIPS[name]
    return make_twin(factory(), seed=kw.pop("seed", seed), **kw)


@functools.cache
def prepared(name):
    """Model + initialisation for a catalogue chip (cached per test session; do not mutate)."""
    from chil import prepare

    factory, seed = CHIPS[name]
    return prepare(make_twin(factory(), seed=seed), preparation="paper")


# ---------------------------------------------------------------------- bring-up (issue 13)
#: Twin chips with realistic fabrication spread; "paper-spread": 0.5 nm within-die spread, every row of a
#: spectrum in one sweep (a swept laser and a multiport meter). With the present pipeline (dips assigned by
#: order, lasers where they are) its rings are mis-assigned and it ends near 2 true bits; identified and
#: planned it reaches 9+.
CHIPS.update(
    {
        "paper-spread": (lambda: paper_4x4(fab_resonance_sigma_nm=0.5, spectrum_rows_per_sweep=4), 2),
        "paper-spread-b": (lambda: paper_4x4(fab_resonance_sigma_nm=0.5, spectrum_rows_per_sweep=4), 6),
        # a heater range (P_max = 25 mA^2, 0.6 nm) too small for the spread: no plan makes every ring reachable
        "paper-weak-heaters": (
            lambda: paper_4x4(fab_resonance_sigma_nm=0.5, i_max_mA=5.0, spectrum_rows_per_sweep=4),
            2,
        ),
    }
)

#: Chips of the independent model (tests/independent_chip.py): name -> (IndependentParams overrides, seed).
INDEPENDENT = {
    "indep": ({"rows": 4, "cols": 4}, 1),
    "indep-tunable": ({"rows": 4, "cols": 4, "tunable": True}, 1),
    "indep-spread": ({"rows": 4, "cols": 4, "sigma_nm": 0.4, "tunable": True}, 2),
    "indep-spread-b": ({"rows": 4, "cols": 4, "sigma_nm": 0.4, "tunable": True}, 9),
    "indep-8x8": ({"rows": 8, "cols": 8, "tunable": True}, 3),
}


def make_independent(name, **kw):
    """A fresh chip of the independent model from the catalogue."""
    from independent_chip import IndependentChip, IndependentParams

    overrides, seed = INDEPENDENT[name]
    return IndependentChip(IndependentParams().with_(**overrides), seed=kw.pop("seed", seed), **kw)
