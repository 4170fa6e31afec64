"""The plan search's numerics: the collision count between two columns against a brute-force count."""

import numpy as np

from chil.control.bringup.plan.search import RingPhysics, pair_penalty


def _physics(rng, rows, *, fsr_nm, found_fraction=0.9):
    shape = (rows, 2)
    return RingPhysics(
        lambda0_nm=rng.uniform(1540, 1545, shape),
        fsr_nm=np.where(rng.random(shape) < 0.1, np.nan, rng.uniform(0.8, 1.2, shape) * fsr_nm),
        depth=rng.uniform(0.8, 0.99, shape),
        fwhm_nm=0.15,
        reach_nm=np.full(shape, 2.5),
        shift_per_mA2_nm=0.025,
        crosstalk_fraction=0.05,
        found=rng.random(shape) < found_fraction,
        heater_ohm=np.full(shape, 2000.0),
        budget_mW=1e3,
    )


def _brute_force_hits(phys, col, here, there, delta_hi, guard_nm):
    """Rings of ``col`` with an order k = +-1, +-2 within ``guard_nm`` of ``there`` over [top - delta_hi, top]."""
    fsr = np.nan_to_num(phys.fsr_nm[:, col], nan=1e9)
    hits = np.zeros((here.size, there.size), int)
    for i, h in enumerate(here):
        for j, t in enumerate(there):
            for r in np.flatnonzero(phys.found[:, col]):
                tops = h + np.array([-2, -1, 1, 2]) * fsr[r]
                gaps = np.maximum(0.0, np.maximum(tops - delta_hi[r, col] - t, t - tops))
                hits[i, j] += bool(np.any(gaps < guard_nm))
    return hits


def test_pair_penalty_counts_every_colliding_ring_once_as_a_brute_force_count():
    rng = np.random.default_rng(7)
    # a short FSR makes the windows of one ring's orders overlap: each ring must still count once
    for fsr_nm in (4.5, 1.0):
        phys = _physics(rng, 40, fsr_nm=fsr_nm)
        delta_hi = rng.uniform(0.1, 0.4, (40, 2))
        lam_a = np.linspace(1540.0, 1541.5, 23)
        lam_b = np.linspace(1540.2, 1546.0, 31)
        out = pair_penalty(
            phys, 0, 1, lam_a, lam_b, delta_hi, min_spacing_nm=0.45, guard_nm=0.37, nominal_spacing_nm=0.7
        )
        hits = _brute_force_hits(phys, 0, lam_a, lam_b, delta_hi, 0.37)
        hits += _brute_force_hits(phys, 1, lam_b, lam_a, delta_hi, 0.37).T
        gap = lam_b[None, :] - lam_a[:, None]
        expected = np.where(gap >= 0.45, 0.0, -np.inf) - 30.0 * np.clip(0.7 - gap, 0, None) / 0.15 - 800.0 * hits
        np.testing.assert_array_equal(np.isfinite(out), np.isfinite(expected))
        ok = np.isfinite(expected)
        np.testing.assert_allclose(out[ok], expected[ok], rtol=0, atol=1e-9)
        assert hits.max() > 0  # the case is not empty


def test_pair_penalty_without_guard_only_scores_the_spacing():
    rng = np.random.default_rng(8)
    phys = _physics(rng, 5, fsr_nm=4.5)
    out = pair_penalty(phys, 0, 1, [1540.0], [1540.1, 1541.0], np.full((5, 2), 0.3), min_spacing_nm=0.5, guard_nm=0.0)
    assert out[0, 0] == -np.inf and out[0, 1] == 0.0


def test_the_banded_search_over_band_candidates_equals_masking_the_others():
    from chil.control.bringup.plan.search import banded_path, best_path

    rng = np.random.default_rng(11)
    for _ in range(40):
        k = [int(v) for v in rng.integers(1, 30, size=int(rng.integers(2, 6)))]
        scores = [np.where(rng.uniform(size=n) < 0.2, -np.inf, rng.normal(size=n)) for n in k]
        lams = [np.sort(rng.uniform(0.0, 3.0, n)) for n in k]
        trans = [
            np.where(rng.uniform(size=(k[j + 1], k[j])) < 0.3, -np.inf, rng.normal(size=(k[j + 1], k[j])))
            for j in range(len(k) - 1)
        ]
        best = None  # the definition: every band start, the candidates outside the band scored -inf
        for start in np.arange(lams[0].min(), lams[0].max() + 0.05, 0.1):
            masked = [
                np.where((lam >= start - 1e-9) & (lam <= start + 1.0), s, -np.inf)
                for s, lam in zip(scores, lams, strict=True)
            ]
            try:
                idx, total = best_path(masked, trans)
            except ValueError:
                continue
            if best is None or total > best[1]:
                best = (idx, total)
        try:
            got = banded_path(scores, trans, lams, 1.0, 0.1)
        except ValueError:
            assert best is None
            continue
        if best is None:
            best = best_path(scores, trans)
        np.testing.assert_array_equal(got[0], best[0])
        assert got[1] == best[1]
