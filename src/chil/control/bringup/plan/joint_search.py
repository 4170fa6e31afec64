"""Channel wavelengths as an arrangement on the FSR circle: the search of the channel plan and the physics limit.

A ring's response repeats every FSR, so what matters for column j's channel is where it sits against its
rings' resonances modulo their FSR, and against the other columns' channels (a row's dips throw tails onto
each other's channels). The search:

1. :func:`column_windows` -- per column, candidate positions over one FSR at which every ring of the column
   could reach the lowest and the highest target on its own (its dip and heater; the crosstalk heat bounded),
   and every ring's heat margin there at both targets;
2. :func:`beam` -- the columns placed one by one on the circle, an arrangement scored by its rings' margins
   once the tails of their rows' dips at the channels placed so far are paid for (:func:`_soft`: a shortfall
   costs five times what a margin earns); the best arrangements kept, then ordered round robin over the columns' cyclic
   orders (:func:`diverse`) and moved by whole FSRs into increasing absolute wavelengths (:func:`unwrap`);
3. :func:`evaluate` -- every ring of every row at every configuration of targets with its row's others at
   theirs (:func:`chil.control.bringup.plan.reach.solve_targets`), per row the better of two branch heuristics
   or every branch assignment;
4. :func:`search` -- those candidates and the design's channels moved together by every offset over one FSR,
   then, from the best, every column's channel tried over a window one column at a time (the column whose
   rings fare worst first): the arrangement whose rings fail least, with the widest weakest margin.

The channel plan runs it on the identified rings (:mod:`.make_plan`), the physics limit of the yield sweeps
with more effort on the true ones (:mod:`chil.experiments.physics_limit`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from chil.control.bringup.plan.arrange import RingModel, beam, column_windows, diverse, unwrap
from chil.control.bringup.plan.reach import Reach, solve_targets, target_corners

__all__ = [
    "RingModel",
    "Effort",
    "Found",
    "alone_configs",
    "column_windows",
    "beam",
    "diverse",
    "unwrap",
    "evaluate",
    "search",
]


@dataclass(frozen=True)
class Effort:
    """How hard :func:`search` looks: beam width, candidate positions per column, candidates evaluated,
    local-search starts and rounds, whether every branch assignment of a failing row is tried, and the largest
    number of rows the beam scores (the most constrained ones; large dies)."""

    beam: int = 300
    per_column: int = 60
    checked: int = 60
    starts: int = 3
    rounds: int = 6
    exhaustive: bool = False
    beam_rows: int = 64


@dataclass(frozen=True)
class Found:
    """The best arrangement: channels (cols,), its :class:`~chil.control.bringup.plan.reach.Reach` (leading axis
    1), per ring whether it reaches its target in every configuration, and how many candidates were evaluated."""

    channels_nm: np.ndarray
    reach: Reach
    reachable: np.ndarray
    evaluated: int

    @property
    def failing(self) -> int:
        """Rings that miss their target in some configuration."""
        return int(np.sum(~self.reachable))

    @property
    def margin_nm(self) -> float:
        """The weakest reachable ring's heat margin over every configuration (nm; -inf if none)."""
        m = np.min(self.reach.margin_nm[0], axis=0)
        return float(np.min(m[self.reachable])) if np.any(self.reachable) else -np.inf


def _branch_combos(cols: int) -> np.ndarray:
    """(2^cols, cols) every assignment of the left (-1) and right (+1) branch to a row's rings."""
    bits = np.arange(2**cols)[:, None] >> np.arange(cols)[None, :] & 1
    return np.where(bits == 1, 1.0, -1.0)


def evaluate(
    model: RingModel, channels, configs, *, exhaustive: bool = False, natural: bool = False, iterations: int = 6
) -> Reach:
    """Every ring at every configuration (step 3) for channel sets ``channels`` (K, cols).

    ``natural``: the branch a controller that starts every ring on its laser takes -- the left one unless its
    heater cannot hold it there (:func:`~chil.control.bringup.plan.reach.solve_targets` ``prefer="left"``). Else
    per row the branches of whichever heuristic (``prefer="away"`` / ``"left"``) puts every ring of the row at
    its target, or with ``exhaustive`` (rows of at most 8 rings) every branch assignment of the rows neither
    does, then one consistent solve with those branches (what physics allows)."""
    r, lam = model.rings, np.atleast_2d(np.asarray(channels, dtype=float))
    kw: dict[str, Any] = dict(heater_ohm=model.heater_ohm, iterations=iterations)
    if natural:
        return solve_targets(r, model.heater, lam, configs, prefer="left", **kw)
    sols = [solve_targets(r, model.heater, lam, configs, prefer=p, **kw) for p in ("away", "left")]
    rows_ok = [np.all(s.ok | ~r.present, axis=-1) for s in sols]  # (K, C, rows)
    branch = np.where((~rows_ok[0] & rows_ok[1])[..., None], sols[1].branch, sols[0].branch)
    if exhaustive and r.shape[1] <= 8:
        combos = _branch_combos(r.shape[1])
        for k in np.flatnonzero(np.any(~(rows_ok[0] | rows_ok[1]), axis=(1, 2))):
            trial = np.broadcast_to(combos[:, None, None, :], (len(combos), len(configs)) + r.shape)
            s = solve_targets(r, model.heater, np.repeat(lam[k : k + 1], len(combos), axis=0), configs, branch=trial)
            good = np.all(s.ok | ~r.present, axis=-1)  # (combos, C, rows)
            best = np.argmax(np.where(good, np.min(s.margin_nm, axis=-1), -np.inf), axis=0)  # (C, rows)
            found = np.any(good, axis=0) & ~(rows_ok[0][k] | rows_ok[1][k])
            branch[k] = np.where(found[..., None], combos[best], branch[k])
    return solve_targets(r, model.heater, lam, configs, branch=branch, **kw)


def alone_configs(cfg, low: float, high: float) -> np.ndarray:
    """(C, cols): configuration c tests ring j on its own -- every other ring of its row at the lowest target (on
    its laser); where the configurations hold no such test of the highest target, every configuration counts."""
    cfg = np.asarray(cfg, dtype=float)
    cols = cfg.shape[1]
    others_low = np.array([[np.all(np.delete(c, j) == low) for j in range(cols)] for c in cfg])
    high_tested = np.any(others_low & (cfg == high), axis=0)
    return np.where(high_tested[None, :], others_low, True)


def _score(model: RingModel, sol: Reach, lam, cap_nm: float, alone=None, margin_nm: float = 0.0):
    """Sort keys per candidate, best first under ``np.lexsort`` of the returned tuple's reverse: rings without
    ``margin_nm`` of heat margin at some target (of the configurations ``alone`` (C, cols) marks, default all),
    failing (ring, configuration) pairs, rings on the right branch somewhere, the weakest reachable ring's margin
    (capped), the total heater power's peak over the budget, the channels' span."""
    present = model.rings.present
    ok = (sol.ok & (sol.margin_nm >= margin_nm)) | ~present
    ring_ok = np.all(ok if alone is None else ok | ~alone[None, :, None, :], axis=1)  # (K, rows, cols)
    failing = np.sum(~ring_ok & present, axis=(1, 2))
    pairs = np.sum(~(sol.ok | ~present), axis=(1, 2, 3))
    right = np.sum(np.any((sol.branch > 0) & sol.ok & present, axis=1), axis=(1, 2))
    margin = np.min(np.where(sol.ok & present, sol.margin_nm, np.inf), axis=(1, 2, 3))
    peak = np.sum(model.heater_ohm * np.max(np.clip(sol.p_mA2, 0, None), axis=1), axis=(-2, -1)) * 1e-3
    inside = np.all((lam >= model.laser_range_nm[0]) & (lam <= model.laser_range_nm[1]), axis=1)
    over = np.where(inside, np.maximum(peak - model.budget_mW, 0.0), np.inf)
    return failing, pairs, right, -np.minimum(margin, cap_nm), over, lam[:, -1] - lam[:, 0]


def search(
    model: RingModel,
    target_range,
    *,
    effort: Effort = Effort(),
    configs=None,
    step_nm: float,
    cap_nm: float = np.inf,
    natural: bool = False,
    nominal_nm=None,
    margin_nm: float = 0.0,
) -> Found | None:
    """The best arrangement (steps 1-4) of ``model`` for ``target_range``; None when some column has no position
    at which its rings could reach the targets at all. ``cap_nm``: margins beyond it are not preferred further
    (then the budget, then a short span); ``natural``: rings are judged on the branch a controller that starts
    every ring on its laser takes (:func:`evaluate`), a ring judged on its own (its row's others on their lasers,
    :func:`alone_configs`), fewer rings on the right branch first. ``nominal_nm``: the design's channels; the
    candidates then include them moved together by every offset over one FSR. ``margin_nm``: a ring with less heat
    margin than this counts as failing."""
    r = model.rings
    cfg = target_corners(r.shape[1], *target_range) if configs is None else np.asarray(configs, dtype=float)
    windows = column_windows(model, target_range, step_nm=step_nm, left=natural)
    if not all(w[0].size for w in windows):
        return None
    rows = None
    if r.shape[0] > effort.beam_rows:  # the most constrained rows: smallest best margin in any column
        tight = np.min([np.max(np.minimum(lo, hi), axis=1) for _, lo, hi, _ in windows], axis=0)
        rows = np.sort(np.argsort(tight)[: effort.beam_rows])
    period = float(np.median(r.fsr_nm[r.present])) if np.any(r.present) else 1.0
    states = [
        beam(model, windows, target_range, width=effort.beam, per_column=effort.per_column, rows=rows, left=side)
        for side in (False, True)
    ]
    cands = unwrap(model, diverse(np.concatenate(states), period)[: effort.checked])
    if nominal_nm is not None:  # the design's spacing, moved as a whole
        offsets = np.arange(-period / 2, period / 2, 2 * step_nm)
        cands = np.concatenate([cands, np.asarray(nominal_nm, dtype=float)[None, :] + offsets[:, None]])
    inside = np.all((cands >= model.laser_range_nm[0]) & (cands <= model.laser_range_nm[1]), axis=1)
    cands = cands[inside] if np.any(inside) else cands
    done = _Best(model, cfg, cap_nm, natural, alone_configs(cfg, *target_range) if natural else None, margin_nm)
    for a in range(0, len(cands), 48):  # stop at the first group where every ring passes with the margin wanted
        done.consider(cands[a : a + 48])
        if done.good:
            break
    for start in [] if done.good else done.starts(effort.starts):  # refine, one column's channel at a time
        here = start
        for _ in range(effort.rounds):
            moved = False
            for j in np.argsort(done.column_trouble(here))[::-1]:
                trial = np.repeat(here[None], 2 * REFINE_POINTS + 1, axis=0)
                trial[:, j] += np.arange(-REFINE_POINTS, REFINE_POINTS + 1) * 2 * step_nm
                trial = trial[np.all(np.diff(trial, axis=1) > 0, axis=1)]
                k = done.consider(trial, exhaustive=effort.exhaustive and not natural)
                moved |= not np.allclose(trial[k], here)
                here = trial[k]
            if not moved or done.good:
                break
        if done.good:
            break
    return done.found()


#: Positions on each side of a channel that one refinement step tries (2 search steps apart).
REFINE_POINTS = 12


class _Best:
    """The best candidate seen by :func:`search` (and every candidate's sort keys)."""

    def __init__(self, model: RingModel, cfg, cap_nm: float, natural: bool, alone=None, margin_nm: float = 0.0):
        self.model, self.cfg, self.cap, self.natural, self.alone = model, cfg, cap_nm, natural, alone
        self.margin = margin_nm
        self.key: tuple | None = None
        self.lam: np.ndarray | None = None
        self.sol: Reach | None = None
        self.evaluated = 0
        self.pool: list = []

    def consider(self, lam, *, exhaustive: bool = False) -> int:
        """Evaluate ``lam`` (K, cols); returns the index of the best of them (kept if it beats the best so far)."""
        sol = evaluate(self.model, lam, self.cfg, exhaustive=exhaustive, natural=self.natural)
        keys = _score(self.model, sol, lam, self.cap, self.alone, self.margin)
        self.evaluated += len(lam)
        order = np.lexsort(keys[::-1])
        k = int(order[0])
        key = tuple(float(v[k]) for v in keys)
        self.pool += [(tuple(float(v[i]) for v in keys), lam[i]) for i in order[:3]]
        if self.key is None or key < self.key:
            self.key, self.lam = key, lam[k].copy()
            self.sol = Reach(*(a[k : k + 1] for a in _fields(sol)))
        return k

    @property
    def perfect(self) -> bool:
        """Every ring reaches every target of every configuration within the budget (on its natural branch)."""
        return self.key is not None and self.key[0] == 0 and self.key[1] == 0 and self.key[2] == 0 and self.key[4] == 0

    @property
    def good(self) -> bool:
        """Perfect, and every ring's margin at least the cap (no margin gained by looking further)."""
        return self.perfect and self.key is not None and (not np.isfinite(self.cap) or self.key[3] <= -self.cap + 1e-12)

    def starts(self, n: int) -> list:
        """The ``n`` best distinct candidates seen so far."""
        out: list = []
        for _, lam in sorted(self.pool, key=lambda e: e[0]):
            if all(not np.allclose(lam, o) for o in out):
                out.append(lam)
            if len(out) >= n:
                break
        return out

    def column_trouble(self, lam) -> np.ndarray:
        """(cols,) how badly each column's rings fare at ``lam`` (failing pairs, then low margins): refined first."""
        sol = evaluate(self.model, lam[None], self.cfg, natural=self.natural)
        ok = sol.ok[0] | ~self.model.rings.present
        margin = np.where(ok, np.minimum(sol.margin_nm[0], 1.0), -1.0)
        return np.sum(~ok, axis=(0, 1)) - np.min(margin, axis=(0, 1))

    def found(self) -> Found:
        """The best candidate as a :class:`Found`."""
        if self.lam is None or self.sol is None:
            raise RuntimeError("no candidate was evaluated")
        r = self.model.rings
        ok = self.sol.ok[0] | ~r.present
        reachable = np.all(ok if self.alone is None else ok | ~self.alone[:, None, :], axis=0) & r.present
        return Found(self.lam, self.sol, reachable, self.evaluated)


def _fields(sol: Reach) -> tuple:
    return (sol.resonance_nm, sol.p_mA2, sol.branch, sol.ok, sol.margin_nm, sol.power_mW)
