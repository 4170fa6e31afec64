"""Fig. 4: the photonic eigen-solver (power iteration + deflation) on a ChiL-programmed bank.

For each matrix size, ``n_matrices`` random symmetric matrices run in lock-step on a batched
twin of the prepared chip (one matrix per trial, the same fabricated bank, independent
noise). Matrices larger than the bank are tiled (:class:`chil.apps.mvm.PhotonicMatrix`).
Every matrix-vector product of eqs. 4-5 is done on the chip; each deflated matrix is
programmed again (``method``, the paper's rule "chil" by default). Defaults: ``scaling="fit"``
(each tile's entry range onto the whole transmission window; ``"paper"`` is Supplementary 8's
A / max|A|, which on this twin misses the paper's eigenvalue error: docs/computing.md and
:mod:`chil.experiments.figures.fig4_limits`), power iteration with averaging that rises as it converges
(:class:`chil.apps.eigen.Averaging` up to ``n_average``). Errors (eqs. 6-8) are against
``numpy.linalg.eigh``; ``eigval_error_bank_part_mean`` is the part of the first eigenvalue's
error that the bank's true state (twin only) explains at the start of the Rayleigh product.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from chil.apps.eigen import (
    Averaging,
    decomposition_error,
    eigen_decompose,
    eigval_error,
    eigvec_error,
    random_symmetric,
    rayleigh_quotient,
    reference_eigh,
)
from chil.apps.mvm import PhotonicMatrix, measure_range
from chil.experiments.pipeline import trial_chip
from chil.records import atomic_write_json
from chil.session import prepare
from chil.twin import make_twin

__all__ = ["run_fig4", "solve_size", "mvm_accuracy", "averaging_levels", "PAPER"]

#: The paper's means over 100 random 4x4 matrices (section 3.3).
PAPER = {"eigvec_error_mean": 1.8e-4, "eigval_error_mean": 3.5e-4, "decomposition_error_mean": 3.5e-3}

FULL_SIZES = {4: 100, 8: 100, 16: 20}
QUICK_SIZES = {4: 20, 8: 5}


class _Digital:
    """numpy products with the same interface as a PhotonicMatrix (reference run of the algorithm)."""

    def __init__(self, matrix):
        self.matrix = np.asarray(matrix, dtype=float)

    def matvec(self, v, n_average=None):
        return np.einsum("...ij,...j->...i", self.matrix, v)


def averaging_levels(n_average: int) -> tuple:
    """Averaging ladder of the adaptive power iteration: factors of 4 below ``n_average``, ending at it."""
    levels = [int(n_average)]
    while levels[0] / 4 >= 2:
        levels.insert(0, round(levels[0] / 4))
    return tuple(sorted({1, *levels}))


def solve_size(
    prep,
    t_range,
    *,
    n: int,
    n_matrices: int,
    seed: int,
    n_average: int,
    low: float,
    high: float,
    tolerance: float,
    max_iterations: int,
    correct_steps: int = 3,
    scaling: str = "fit",
    method: str = "chil",
    averaging: str = "adaptive",
    n_pairs: int | None = None,
) -> dict:
    """Decompose ``n_matrices`` random symmetric n x n matrices on the chip; errors and costs.

    ``correct_steps`` ChiL steps on the bank before each Rayleigh product (0: none): the
    chip's temperature wanders during the power iterations, and the eigenvalue is first
    order in the weights' error (the eigenvector only second order). ``scaling``: how each
    (deflated) matrix is mapped onto transmissions (:func:`chil.apps.mvm.tile_mapping`).
    ``method``: how each matrix is programmed (readings averaged ``n_average`` times).
    ``averaging``: "adaptive" (:class:`chil.apps.eigen.Averaging` up to ``n_average``) or "fixed"
    (every product averaged ``n_average`` times). ``n_pairs``: eigenpairs found (default all n).
    """
    if averaging not in ("adaptive", "fixed"):
        raise ValueError(f"averaging must be 'adaptive' or 'fixed', got {averaging!r}")
    rng = np.random.default_rng(np.random.SeedSequence([seed, n]))
    a = random_symmetric(rng, (n_matrices, n, n), low=low, high=high)
    chip = trial_chip(prep, n_matrices, seed=seed + n)
    start = chip.counters.snapshot()
    schedule = Averaging(levels=averaging_levels(n_average)) if averaging == "adaptive" else None

    def make_operator(m):
        return PhotonicMatrix.program(
            chip,
            m,
            model=prep.model,
            p0_mA2=prep.init.p_mA2,
            t_range=t_range,
            n_average=n_average,
            scaling=scaling,
            method=method,
        )

    t0 = time.process_time()
    bank_errors = []  # per pair: the bank's true weight error per tile just before the Rayleigh product (twin only)

    def refresh(op):
        if correct_steps:
            op.correct(model=prep.model, max_steps=correct_steps)
        bank_errors.append([chip.true_weights(t.p_mA2) - t.target for t in op.tiles])

    dec = eigen_decompose(
        make_operator,
        a,
        rng=rng,
        tolerance=tolerance,
        max_iterations=max_iterations,
        before_rayleigh=refresh,
        n_pairs=n_pairs,
        averaging=schedule,
    )
    cpu = time.process_time() - t0
    pairs = dec.values.shape[-1]
    lam_hat, vec_hat = reference_eigh(a)
    ev = eigvec_error(dec.vectors, vec_hat[..., :pairs], axis=-2)  # (B, pairs)
    el = eigval_error(dec.values, lam_hat[..., :pairs])
    rec = dec.reconstruct()
    ed = decomposition_error(rec, a) if pairs == n else None
    v1 = dec.vectors[..., 0]
    lam1_exact = rayleigh_quotient(v1, np.einsum("bij,bj->bi", a, v1))
    cost = chip.counters.since(start)
    digital = eigen_decompose(
        _Digital,
        a,
        rng=np.random.default_rng(np.random.SeedSequence([seed, n])),
        tolerance=tolerance,
        max_iterations=max_iterations,
        n_pairs=n_pairs,
    )
    bits = [float(np.mean([t.result.bits for t in op.tiles])) for op in dec.operators]
    sign = np.sign(np.sum(v1[0] * vec_hat[0, :, 0])) or 1.0
    d_dec = decomposition_error(digital.reconstruct(), a) if pairs == n else None
    bank_part = [
        np.abs(_vEv(op, errs, dec.vectors[..., k]))
        for k, (op, errs) in enumerate(zip(dec.operators, bank_errors, strict=True))
    ]
    averaged = [s.averaged if schedule is not None else (s.iterations + 1) * n_average for s in dec.steps]
    return {
        "n": n,
        "n_matrices": n_matrices,
        "n_pairs": pairs,
        "tiles": len(dec.operators[0].tiles),
        "correct_steps": correct_steps,
        "scaling": scaling,
        "method": method,
        "averaging": averaging,
        "averaging_levels": None if schedule is None else list(schedule.levels),
        "eigvec_error_mean": float(np.mean(ev[:, 0])),
        "eigval_error_mean": float(np.mean(el[:, 0])),
        "eigval_relative_error_mean": float(np.mean(el[:, 0] / np.abs(lam_hat[:, 0]))),
        "lambda1_mean": float(np.mean(np.abs(lam_hat[:, 0]))),
        "decomposition_error_mean": None if ed is None else float(np.mean(ed)),
        "eigval_error_mean_exact_rayleigh": float(np.mean(eigval_error(lam1_exact, lam_hat[:, 0]))),
        # |v^T E v|, E = gain x (true - target transmissions) of every tile when the Rayleigh product starts:
        # the part of the eigenvalue error that the bank's state explains (the rest: that product's noise)
        "eigval_error_bank_part_mean": float(np.mean(bank_part[0])),
        "eigval_error_bank_part_per_pair_mean": [float(np.mean(b)) for b in bank_part],
        "eigvec_error_max": float(np.max(ev[:, 0])),
        "eigval_error_max": float(np.max(el[:, 0])),
        "eigvec_error_per_pair_mean": np.mean(ev, axis=0),
        "eigval_error_per_pair_mean": np.mean(el, axis=0),
        "eigvec_error_per_pair": ev,
        "eigval_error_per_pair": el,
        "decomposition_error": ed,
        "programmed_bits_per_pair": bits,
        "power_iterations_mean_per_pair": [float(np.mean(s.iterations)) for s in dec.steps],
        # readings averaged, summed over each pair's products (power iterations + Rayleigh), mean over matrices
        "averaged_readings_per_pair": [float(np.mean(x)) for x in averaged],
        "product_averaging_mean_per_pair": [
            float(np.mean(x / (s.iterations + 1))) for x, s in zip(averaged, dec.steps, strict=True)
        ],
        "converged_fraction_per_pair": [float(np.mean([st.name == "CONVERGED" for st in s.status])) for s in dec.steps],
        "example": {
            "matrix": a[0],
            "reconstructed": rec[0],
            "v1_chip": sign * v1[0],
            "v1_numpy": vec_hat[0, :, 0],
            "lambda1_chip": float(dec.values[0, 0]),
            "lambda1_numpy": float(lam_hat[0, 0]),
        },
        "digital_power_iteration": {  # the same algorithm with numpy products: the algorithm's own error
            "eigvec_error_mean": float(np.mean(eigvec_error(digital.vectors[..., 0], vec_hat[..., 0]))),
            "eigval_error_mean": float(np.mean(eigval_error(digital.values[..., 0], lam_hat[..., 0]))),
            "decomposition_error_mean": None if d_dec is None else float(np.mean(d_dec)),
        },
        "cost": cost.as_dict(),
        "cpu_time_s": cpu,
    }


def _vEv(op, errors, v) -> np.ndarray:
    """v^T E v per trial for a PhotonicMatrix ``op`` whose tiles have transmission errors ``errors``."""
    out = np.zeros(v.shape[:-1])
    for t, e in zip(op.tiles, errors, strict=True):
        nr, nc = t.rows.stop - t.rows.start, t.cols.stop - t.cols.start
        ev = np.einsum("...ij,...j->...i", t.gain[..., None, None] * e[..., :nr, :nc], v[..., t.cols])
        out = out + np.sum(v[..., t.rows] * ev, axis=-1)
    return out


def mvm_accuracy(
    prep,
    t_range,
    *,
    n_matrices: int,
    n_vectors: int,
    seed: int,
    n_average: int | None,
    program_average: int | None,
    n: int = 4,
    scaling: str = "fit",
    method: str = "chil",
) -> dict:
    """Error of the real-valued scheme against numpy: random A in [-1, 1]^(n x n), x in [-1, 1]^n.

    Errors are normalised by the full output scale n max|A| max|x| (the largest |A x| possible),
    so the bits of the product are comparable with the bank's weight precision (range 1).
    """
    from chil.metrics import bit_precision

    rng = np.random.default_rng(np.random.SeedSequence([seed, 404, n]))
    a = rng.uniform(-1, 1, (n_matrices, n, n))
    x = rng.uniform(-1, 1, (n_matrices, n, n_vectors))
    chip = trial_chip(prep, n_matrices, seed=seed + 404)
    pm = PhotonicMatrix.program(
        chip,
        a,
        model=prep.model,
        p0_mA2=prep.init.p_mA2,
        t_range=t_range,
        n_average=n_average,
        program_average=program_average,
        scaling=scaling,
        method=method,
    )
    start = chip.counters.snapshot()
    y = pm.matmat(x)
    y_dig = np.einsum("bmn,bnk->bmk", a, x)
    full = n * np.max(np.abs(a), axis=(1, 2))[:, None, None] * np.max(np.abs(x), axis=1)[:, None, :]
    e = np.abs(y - y_dig) / full
    tile = pm.tiles[0]
    return {
        "n": n,
        "n_matrices": n_matrices,
        "n_vectors": n_vectors,
        "n_average_products": n_average,
        "n_average_programming": program_average,
        "scaling": scaling,
        "method": method,
        "error_mean": float(np.mean(e)),
        "error_rms": float(np.sqrt(np.mean(e**2))),
        "error_max": float(np.max(e)),
        "relative_error_mean": float(np.mean(np.linalg.norm(y - y_dig, axis=1) / np.linalg.norm(y_dig, axis=1))),
        "output_bits": float(np.log2(2.0 / np.sqrt(np.mean(e**2)))),
        "programmed_bits_measured": float(tile.result.bits),
        "programmed_bits_true": float(bit_precision(chip.true_weights(tile.p_mA2), tile.target, axis=None)),
        "k": t_range.k,
        "readings_per_product": (chip.counters.since(start).readings) / n_vectors,
    }


def run_fig4(
    *,
    out: Path,
    quick: bool = False,
    seed: int = 0,
    params=None,
    n_average: int = 100,
    low: float = 0.0,
    high: float = 1.0,
    tolerance: float = 1e-7,
    max_iterations: int = 300,
    sizes: dict | None = None,
    command: str | None = None,
    correct_steps: int = 3,
    scaling: str = "fit",
    method: str = "chil",
    averaging: str = "adaptive",
    n_pairs: int | None = None,
) -> dict:
    """Run every size, write ``fig4.json`` and the panels ``fig4*.png`` into ``out``.

    ``sizes`` maps n to the number of matrices; ``n_pairs`` eigenpairs per matrix (default all).
    """
    from chil.twin import paper_4x4

    params = paper_4x4() if params is None else params
    sizes = (QUICK_SIZES if quick else FULL_SIZES) if sizes is None else sizes
    prep = prepare(make_twin(params, seed=seed), bringup="none", preparation="paper")
    t_range = measure_range(
        trial_chip(prep, 1, seed=seed + 1), prep.model, p0_mA2=prep.init.p_mA2, n_average=n_average, method=method
    )
    results = {}
    for n, count in sizes.items():
        results[str(n)] = solve_size(
            prep,
            t_range,
            n=n,
            n_matrices=count,
            seed=seed,
            n_average=n_average,
            low=low,
            high=high,
            tolerance=tolerance,
            max_iterations=max_iterations,
            correct_steps=correct_steps,
            scaling=scaling,
            method=method,
            averaging=averaging,
            n_pairs=None if n_pairs is None else min(n_pairs, n),
        )
    mvm = {
        name: mvm_accuracy(
            prep,
            t_range,
            n_matrices=20 if quick else 100,
            n_vectors=20,
            seed=seed,
            n_average=navg,
            program_average=pavg,
            scaling=scaling,
            method=method,
        )
        for name, navg, pavg in (
            ("no_averaging", None, None),
            ("averaged_programming", None, n_average),
            ("averaged", n_average, n_average),
        )
    }
    record = {
        "figure": "fig4",
        "command": command
        or (f"chil reproduce fig4 --out {out}" + (" --quick" if quick else "") + (f" --seed {seed}" if seed else "")),
        "chip": f"{params.rows} x {params.cols} twin, seed {seed}",
        "seed": seed,
        "quick": quick,
        "matrices": f"random symmetric, upper triangle uniform in [{low}, {high}]",
        "n_average": n_average,
        "tolerance": tolerance,
        "max_iterations": max_iterations,
        "correct_steps_before_rayleigh": correct_steps,
        "scaling": scaling,
        "method": method,
        "averaging": averaging,
        "n_pairs": n_pairs,
        "t_range": {
            "t_min": t_range.t_min,
            "t_max": t_range.t_max,
            "verified": t_range.verified,
            "worst_error": t_range.worst_error,
        },
        "calibration": prep.calibration.as_dict(),
        "paper": PAPER,
        "sizes": results,
        "mvm": mvm,
        "paper_reached_4x4": _reached(results.get("4")),
    }
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "fig4.json", record)
    from chil.experiments.figures.fig4_plots import fig4_figures

    fig4_figures(record, out)
    return record


def _reached(r4: dict | None) -> dict | None:
    """Per paper number (4 x 4 only): is the twin's mean error at or below the paper's?"""
    if r4 is None:
        return None
    return {k: (r4[k] is not None and r4[k] <= v) for k, v in PAPER.items()}
