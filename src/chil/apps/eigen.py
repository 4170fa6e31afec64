"""Eigenvectors and eigenvalues by power iteration and deflation on the chip (paper eqs. 4-8).

* power iteration (eq. 4): v_{k+1} = A v_k / ||A v_k||_2, every A v on the chip;
* Rayleigh quotient (eq. 5): lambda = v^T A v / v^T v, with A v on the chip;
* deflation: A <- A - lambda v v^T, the deflated matrix programmed again, for all n pairs;
* errors against ``numpy.linalg.eigh``: eq. 6 (1 - |cos|), eq. 7 (|lambda - lambda_hat|)
  and eq. 8 as the RMS of A_rec - A with A_rec = V Lambda V^T (the paper prints the
  formula without the square inside the root).

:class:`PowerIteration` is an init/step/done object driven by a plain loop, vectorised over
leading trial dimensions (one matrix per trial of a batched twin). ``matvec`` is any
callable (batch..., n) -> (batch..., n), e.g. :meth:`chil.apps.mvm.PhotonicMatrix.matvec`
or a numpy product for the digital reference.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "Status",
    "Averaging",
    "PowerState",
    "PowerResult",
    "PowerIteration",
    "power_iterate",
    "rayleigh_quotient",
    "Decomposition",
    "eigen_decompose",
    "reference_eigh",
    "eigvec_error",
    "eigval_error",
    "decomposition_error",
    "random_symmetric",
]


class Status(enum.Enum):
    """Why a power iteration ended."""

    CONVERGED = "successive iterates agree within the tolerance"
    MAX_ITERATIONS = "iteration limit reached before the tolerance"


@dataclass(frozen=True)
class Averaging:
    """Readings averaged per product, raised as the iteration converges.

    A trial starts at ``levels[0]`` and moves one level up whenever its change stops falling
    (change_k > ``plateau`` x change_(k-1)): the iterate has then reached the noise floor of the present
    averaging (the floor of 1 - |cos| falls as 1/n with n readings averaged), so only more averaging
    can take it further. Far from convergence the change is dominated by the other eigenvectors'
    components, and single readings are as good as averaged ones. Trials in lock-step on one
    batched chip share a reading, so a product uses the highest level among the active trials.
    The Rayleigh product after the iterations uses ``levels[-1]``.
    """

    levels: tuple = (1, 4, 16, 64)
    plateau: float = 0.7

    def __post_init__(self):
        if not self.levels or any(int(n) < 1 for n in self.levels) or list(self.levels) != sorted(self.levels):
            raise ValueError(f"levels must be increasing averaging counts >= 1, got {self.levels}")
        if not 0 < self.plateau < 1:
            raise ValueError(f"plateau must be in (0, 1), got {self.plateau}")


@dataclass(frozen=True)
class PowerState:
    """The power iteration's state after ``k`` products (per trial of a batch)."""

    k: int
    v: np.ndarray  # (batch..., n) unit vectors
    change: np.ndarray  # (batch...) 1 - |v_k . v_{k-1}|
    active: np.ndarray  # (batch...)
    iterations: np.ndarray  # (batch...)
    level: np.ndarray  # (batch...) index into Averaging.levels
    averaged: np.ndarray  # (batch...) sum over this trial's products of the readings averaged


@dataclass(frozen=True)
class PowerResult:
    """An eigenpair estimate from the power iteration: vector, Rayleigh quotient, iterations, status."""

    vector: np.ndarray  # (batch..., n) unit eigenvector estimate
    value: np.ndarray  # (batch...) Rayleigh quotient
    iterations: np.ndarray  # (batch...)
    status: tuple  # per trial Status
    change: np.ndarray  # final 1 - |cos| between the last two iterates
    averaged: np.ndarray  # (batch...) readings averaged, summed over the trial's products

    @property
    def converged(self) -> bool:
        return all(s is Status.CONVERGED for s in self.status)


def _unit(v):
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(norm > 0, norm, 1.0)


class PowerIteration:
    """Power iteration (eq. 4) with per-trial stopping.

    tolerance : stop a trial when 1 - |v_{k+1} . v_k| falls below this (noise floor of the chip
        sets how small it can usefully be); max_iterations : products per trial at most.
    averaging : an :class:`Averaging` schedule, or None (``matvec(v)`` with its own averaging);
        with a schedule the products are ``matvec(v, n_average=n)``.
    """

    def __init__(
        self,
        matvec: Callable[..., np.ndarray],
        *,
        tolerance: float = 1e-7,
        max_iterations: int = 200,
        min_iterations: int = 3,
        averaging: Averaging | None = None,
    ):
        if not tolerance > 0:
            raise ValueError(f"tolerance must be > 0, got {tolerance}")
        if max_iterations < 1:
            raise ValueError(f"max_iterations must be >= 1, got {max_iterations}")
        self.matvec = matvec
        self.tolerance = float(tolerance)
        self.max_iterations = int(max_iterations)
        self.min_iterations = int(min_iterations)
        self.averaging = averaging

    def init(self, v0) -> PowerState:
        v0 = np.asarray(v0, dtype=float)
        if v0.ndim < 1 or not np.all(np.isfinite(v0)) or np.any(np.linalg.norm(v0, axis=-1) == 0):
            raise ValueError("start vector must be finite and non-zero, shape (..., n)")
        trials = v0.shape[:-1]
        return PowerState(
            0,
            _unit(v0),
            np.full(trials, np.inf),
            np.ones(trials, bool),
            np.zeros(trials, int),
            np.zeros(trials, int),
            np.zeros(trials, int),
        )

    def done(self, s: PowerState) -> bool:
        return not np.any(s.active)

    def n_average(self, s: PowerState) -> int | None:
        """Readings averaged in the next product (None without a schedule)."""
        if self.averaging is None:
            return None
        return int(self.averaging.levels[int(np.max(np.where(s.active, s.level, 0)))])

    def product(self, v, n_average: int | None) -> np.ndarray:
        return self.matvec(v) if n_average is None else self.matvec(v, n_average=n_average)

    def step(self, s: PowerState) -> PowerState:
        n_avg = self.n_average(s)
        v_new = _unit(self.product(s.v, n_avg))
        change = 1.0 - np.abs(np.sum(v_new * s.v, axis=-1))
        k = s.k + 1
        stop = (k >= self.min_iterations) & (change < self.tolerance) | (k >= self.max_iterations)
        level: np.ndarray = s.level
        if self.averaging is not None:
            stalled = (k >= 2) & (change > self.averaging.plateau * s.change)
            level = np.where(s.active & stalled, np.minimum(s.level + 1, len(self.averaging.levels) - 1), s.level)
        act = s.active[..., None]
        return PowerState(
            k=k,
            v=np.where(act, v_new, s.v),
            change=np.where(s.active, change, s.change),
            active=s.active & ~stop,
            iterations=np.where(s.active, k, s.iterations),
            level=level,
            averaged=s.averaged + np.where(s.active, n_avg or 1, 0),
        )

    def result(self, s: PowerState, *, value: np.ndarray, rayleigh_average: int = 0) -> PowerResult:
        status = tuple(Status.CONVERGED if c < self.tolerance else Status.MAX_ITERATIONS for c in np.ravel(s.change))
        return PowerResult(
            vector=s.v,
            value=value,
            iterations=s.iterations,
            status=status,
            change=s.change,
            averaged=s.averaged + rayleigh_average,
        )


def rayleigh_quotient(v, av) -> np.ndarray:
    """Eq. 5: lambda = v^T (A v) / v^T v, from v and the product A v."""
    v = np.asarray(v, dtype=float)
    return np.sum(v * np.asarray(av, dtype=float), axis=-1) / np.sum(v * v, axis=-1)


def power_iterate(matvec, v0, *, before_rayleigh: Callable[[], None] | None = None, **options) -> PowerResult:
    """Run :class:`PowerIteration` to the end; the eigenvalue is the Rayleigh quotient (one more product,
    averaged ``averaging.levels[-1]`` times with a schedule).

    ``before_rayleigh()`` is called between the last iteration and that product, e.g. to
    correct a drifting bank (:meth:`chil.apps.mvm.PhotonicMatrix.correct`).
    """
    it = PowerIteration(matvec, **options)
    s = it.init(v0)
    while not it.done(s):
        s = it.step(s)
    if before_rayleigh is not None:
        before_rayleigh()
    n_last = None if it.averaging is None else int(it.averaging.levels[-1])
    return it.result(s, value=rayleigh_quotient(s.v, it.product(s.v, n_last)), rayleigh_average=n_last or 1)


# ---------------------------------------------------------------------------------------------- deflation
@dataclass(frozen=True)
class Decomposition:
    """All eigenpairs in the order found (descending |lambda|).

    values (batch..., n); vectors (batch..., n, n), one eigenvector per column."""

    values: np.ndarray
    vectors: np.ndarray
    steps: tuple  # PowerResult per pair
    operators: tuple  # whatever ``make_operator`` returned per pair (e.g. PhotonicMatrix)

    def reconstruct(self) -> np.ndarray:
        """A_rec = V Lambda V^T."""
        return np.einsum("...ik,...k,...jk->...ij", self.vectors, self.values, self.vectors)


def eigen_decompose(
    make_operator: Callable[[np.ndarray], Any],
    matrix,
    *,
    rng: np.random.Generator,
    n_pairs: int | None = None,
    rayleigh: str = "chip",
    before_rayleigh: Callable[[Any], None] | None = None,
    **options,
) -> Decomposition:
    """All eigenpairs by power iteration and deflation A <- A - lambda v v^T.

    ``make_operator(A)`` returns an object with ``matvec`` (e.g. programs A on the chip and
    returns a :class:`chil.apps.mvm.PhotonicMatrix`); it is called once per pair with the
    deflated matrix. Start vectors are standard-normal draws from ``rng``.
    ``rayleigh``: "chip" computes A v of eq. 5 with the operator (every product on the chip);
    "exact" uses the known (deflated) matrix digitally for that one product.
    ``before_rayleigh(op)`` is called with each pair's operator before its Rayleigh product
    (e.g. ``lambda op: op.correct(model=model)``: a few ChiL steps against the drift that
    the power iterations' lab time let accumulate).
    """
    if rayleigh not in ("chip", "exact"):
        raise ValueError(f"rayleigh must be 'chip' or 'exact', got {rayleigh!r}")
    a = np.asarray(matrix, dtype=float)
    n = a.shape[-1]
    if a.ndim < 2 or a.shape[-2] != n:
        raise ValueError(f"matrix must be square (..., n, n), got shape {a.shape}")
    if not np.allclose(a, np.swapaxes(a, -1, -2)):
        raise ValueError("matrix must be symmetric (deflation A - lambda v v^T assumes orthogonal eigenvectors)")
    n_pairs = n if n_pairs is None else int(n_pairs)
    values, vectors, steps, ops = [], [], [], []
    current = a.copy()
    for _ in range(n_pairs):
        op = make_operator(current)
        hook = None if before_rayleigh is None else (lambda op=op: before_rayleigh(op))
        res = power_iterate(op.matvec, rng.standard_normal(a.shape[:-1]), before_rayleigh=hook, **options)
        if rayleigh == "exact":
            av = np.einsum("...ij,...j->...i", current, res.vector)
            res = dataclasses.replace(res, value=rayleigh_quotient(res.vector, av))
        values.append(res.value)
        vectors.append(res.vector)
        steps.append(res)
        ops.append(op)
        current = current - res.value[..., None, None] * res.vector[..., :, None] * res.vector[..., None, :]
        current = 0.5 * (current + np.swapaxes(current, -1, -2))
    return Decomposition(np.stack(values, axis=-1), np.stack(vectors, axis=-1), tuple(steps), tuple(ops))


# ---------------------------------------------------------------------------------------------- errors
def reference_eigh(matrix) -> tuple[np.ndarray, np.ndarray]:
    """numpy.linalg.eigh sorted by descending |lambda| (the order power iteration finds them)."""
    lam, vec = np.linalg.eigh(np.asarray(matrix, dtype=float))
    order = np.argsort(-np.abs(lam), axis=-1, kind="stable")
    return np.take_along_axis(lam, order, axis=-1), np.take_along_axis(vec, order[..., None, :], axis=-1)


def eigvec_error(v_exp, v_hat, *, axis=-1) -> np.ndarray:
    """Eq. 6: 1 - |v_exp . v_hat| / (||v_exp|| ||v_hat||) (sign-blind)."""
    v_exp, v_hat = np.asarray(v_exp, float), np.asarray(v_hat, float)
    norms = np.linalg.norm(v_exp, axis=axis) * np.linalg.norm(v_hat, axis=axis)
    cos = np.abs(np.sum(v_exp * v_hat, axis=axis)) / norms
    return 1.0 - np.minimum(cos, 1.0)


def eigval_error(lam_exp, lam_hat) -> np.ndarray:
    """Eq. 7: |lambda_exp - lambda_hat|."""
    return np.abs(np.asarray(lam_exp, float) - np.asarray(lam_hat, float))


def decomposition_error(a_rec, a) -> np.ndarray:
    """Eq. 8 as an RMS: sqrt(mean over i, j of (a_rec_ij - a_ij)^2)."""
    d = np.asarray(a_rec, float) - np.asarray(a, float)
    return np.sqrt(np.mean(d**2, axis=(-2, -1)))


def random_symmetric(rng: np.random.Generator, shape, *, low: float = -1.0, high: float = 1.0) -> np.ndarray:
    """Random symmetric matrices (..., n, n): the upper triangle uniform in [low, high], mirrored."""
    *lead, n, n2 = tuple(shape)
    if n != n2:
        raise ValueError(f"shape must end in (n, n), got {tuple(shape)}")
    u = rng.uniform(low, high, size=tuple(shape))
    upper = np.triu(u)
    return upper + np.swapaxes(np.triu(u, 1), -1, -2)
