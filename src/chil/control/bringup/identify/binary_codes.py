"""The binary codes of the ring identification (:mod:`.identify`, ``code="binary"``): 2 B + 1 sweeps.

B ~ log2(cols) + 1.

Each of the B bits of a column's code gives a direct pattern (the columns with the bit set heated) and its
complement (the others heated, by 1.3-1.8 times that), both sized from the cold sweep (:func:`choose_shifts`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["column_codes", "choose_shifts", "probe_patterns", "COMPLEMENT_RATIO"]


def column_codes(cols: int) -> np.ndarray:
    """(B, cols) 0/1 codes: column j is heated in the direct pattern of bit b where ``codes[b, j]`` is 1.

    Constant-weight codes (every code has floor(B / 2) bits set, B the smallest odd number of bits
    with enough such codes -- odd, so that no code is another's complement and two rings in one dip
    never cancel in every bit), chosen so that every bit is set in about as many columns: each direct pattern
    heats about half of the columns and its complement the rest, so the crosstalk shift of the unheated
    rings stays a small, similar fraction of the probe in every pattern. No code is all zeros: a dip
    that moves in no pattern belongs to no heater.
    """
    from itertools import combinations
    from math import comb

    n_bits = 3
    while comb(n_bits, n_bits // 2) < cols:
        n_bits += 2
    pool = list(combinations(range(n_bits), n_bits // 2))
    codes = np.zeros((n_bits, cols))
    count = np.zeros(n_bits)
    for j in range(cols):  # balance the patterns too: take the code whose bits are the least used so far
        bits = min(pool, key=lambda b: (max(count[list(b)]), sum(count[list(b)])))
        pool.remove(bits)
        codes[list(bits), j] = 1.0
        count[list(bits)] += 1
    return codes


def choose_shifts(l0_rows, step_nm: float, fwhm_nm: float, *, shift_nm: float | None = None) -> tuple[float, float]:
    """The direct probe's shift (nm) and the complement's ratio to it: where the cold spectra hold the fewest
    pairs of dips that far apart (their autocorrelation, summed over rows, is lowest), so that a heated
    dip seldom lands on another ring's dip -- a design whose rings sit a probe apart would otherwise
    collide in every row. Direct shifts from 2.2 to 3.5 line widths, ratios from 1.3 to 1.8."""
    import scipy.fft

    x = np.asarray(l0_rows, dtype=float)
    n = x.shape[-1]
    size = scipy.fft.next_fast_len(2 * n, real=True)
    f = scipy.fft.rfft(x - x.mean(axis=-1, keepdims=True), size, axis=-1)
    corr = scipy.fft.irfft(f * np.conj(f), size, axis=-1).sum(axis=0)[:n]
    at = lambda d: float(np.interp(d / step_nm, np.arange(n), corr))  # noqa: E731
    near = lambda d: max(at(d + e * fwhm_nm) for e in (-0.3, 0.0, 0.3))  # noqa: E731
    d_options = [float(shift_nm)] if shift_nm is not None else list(np.linspace(2.2, 3.5, 14) * fwhm_nm)
    best = min((near(d) + near(r * d), d, r) for d in d_options for r in np.linspace(1.3, 1.8, 11))
    return best[1], float(best[2])


#: Probe of the complementary patterns relative to the direct ones by default: not a simple ratio, so that
#: a dip that lands on another ring's dip in one pattern does not do so in its complement as well.
COMPLEMENT_RATIO = 1.45


def probe_patterns(cols: int, probe_mA2: float, *, ratio: float = COMPLEMENT_RATIO) -> tuple[np.ndarray, np.ndarray]:
    """(2 B + 1, cols) heater powers (mA^2) per column -- cold, then for every bit b the direct pattern
    (columns with bit b set, at ``probe_mA2``) and its complement (the others, at ``ratio`` x
    ``probe_mA2``) -- and the probe of each coded pattern (2 B,)."""
    codes = column_codes(cols)
    rows, probes = [np.zeros(cols)], []
    for c in codes:
        rows += [probe_mA2 * c, ratio * probe_mA2 * (1 - c)]
        probes += [probe_mA2, ratio * probe_mA2]
    return np.asarray(rows), np.asarray(probes)
