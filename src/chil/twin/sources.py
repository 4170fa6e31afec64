"""The sources every default of the twin cites (``BankParams`` fields name one of these keys)."""

from __future__ import annotations

__all__ = ["SOURCES"]

SOURCES = {
    "paper": "Liu et al., 'High-precision programming of large-scale ring resonator circuits with minimal "
    "pre-calibration' (the ChiL paper), main text and Supplementary 1-6.",
    "bogaerts2012": "W. Bogaerts et al., 'Silicon microring resonators', Laser Photonics Rev. 6, 47 (2012): "
    "add-drop formulas, n_g ~ 4.2 and n_eff ~ 2.4 for 220 x 500 nm strip waveguides, ~80 pm/K.",
    "chrostowski2014": "L. Chrostowski et al., 'Impact of fabrication non-uniformity on chip-scale silicon "
    "photonic integrated circuits', OFC 2014, Th2A.37: within-die resonance spreads of a few tenths of a nm.",
    "jacques2019": "Crosstalk of ~1.8 % at 30 um, ~1.1 % at 60 um and ~0.8 % at 90 um of the self-heating "
    "shift, as quoted for published 3-D thermal simulations of SOI metal heaters in the project's issue 2; "
    "M. Jacques et al., 'Optimization of thermo-optic phase-shifter design and mitigation of thermal "
    "crosstalk on the SOI platform', Opt. Express 27, 10456 (2019) simulates and measures crosstalk of this "
    "kind versus heater separation (its figures were not checked offline). Kernel fitted to the three "
    "points by chil.physics.thermal.fit_crosstalk_kernel.",
    "n7744c": "Keysight N7744C/N7745C multiport power meter data sheet: averaging time from 1 us, "
    "noise floor of tens of pW (order of magnitude used here).",
    "n7776c": "Keysight N7776C tunable laser source (the laser of chil's bench driver, chil.bench.optics): "
    "tunable across the S, C and L bands (about 1480-1640 nm, depending on option) with a 0.1 pm setting "
    "resolution (order of magnitude from the N777xC data sheet, not checked offline). The paper's four "
    "tunable lasers (KG-TLS, Supplementary 2) are of the same kind.",
    "zortman2010": "W. A. Zortman, D. C. Trotter, M. R. Watts, 'Silicon photonics manufacturing', Opt. Express 18, "
    "23598 (2010): microdisk resonances within 1 THz (~8 nm) across a six-inch SOI wafer and within 105 GHz "
    "(~0.84 nm) inside one die, dominated by the wafer-scale thickness variation. Read as a systematic "
    "gradient, ~8 nm over a 75 mm wafer radius is a tilt of order 0.1 nm/mm (this reading is ours; the "
    "paper's maps were not checked offline). Off by default so that published twin results stay reproducible.",
    "calibrated": "Calibrated so the twin reproduces the paper's measured precisions (LUT ~5.4 bit at 2 rings, "
    "~1.5 bit at 16; ChiL ~9.4 bit at 2 rings): `chil study twin-calibration`, table in docs/parameters.md.",
    "design": "Design choice of this twin (documented in docs/parameters.md), not a measured value.",
    "assumed": "Assumed typical lab value; override with --param for your bench.",
}
