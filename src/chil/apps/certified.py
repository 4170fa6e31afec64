"""Photonic inference whose predictions equal the digital network's by construction.

1. The bank's reading noise is measured once (:func:`chil.apps.bounds.reading_noise`).
2. Every image goes through the photonic convolution (:class:`chil.apps.pnn.PhotonicConv`), in
   blocks bracketed by identity readings of the bank (the paper's monitoring).
3. Each image's logits get a bound on how far the bank's error can have moved them
   (:func:`chil.apps.bounds.logit_bounds`, propagation in that module's docstring). An image is
   certified when its margin to every rival class exceeds the bound: the exact digital network must
   then predict the same class.
4. Every image that is not certified is measured again, with more averaging (the smallest rung of
   ``ladder`` that the bound's terms predict will certify it; the averaging is spread over the patches
   in proportion to how much each moves the margin, for the same margin noise in fewer integration
   periods), bracketed by identity readings averaged
   max(``reference_average``, 4 x that rung) times; the bank is corrected first when it has drifted below the
   monitoring threshold, and always before a second or later round (a ChiL correction shrinks the
   static part of the bound, which averaging cannot). Repeat for at most ``max_rounds`` rounds.

What remains uncertified after the last round is reported (``uncertified``), never hidden. The extra
readings and lab time of steps 1 and 4 are reported against the plain photonic pass of step 2.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from chil.apps.bounds import Certificate, NetworkHead, logit_bounds, patch_weights, predicted_slack, reading_noise
from chil.apps.pnn import ConvRun, PhotonicConv, patches
from chil.chip import Counters

__all__ = ["Round", "CertifiedRun", "certified_inference"]


def _histogram(values) -> dict:
    keys, counts = np.unique(np.asarray(values), return_counts=True)
    return {str(int(k)): int(c) for k, c in zip(keys, counts, strict=True)}


@dataclass(frozen=True)
class Round:
    """One re-measurement round: which images, at which averaging, what it cost, how many it certified."""

    images: np.ndarray
    n_average: np.ndarray
    corrected: int
    cost: Counters
    certified: int

    def as_dict(self) -> dict:
        return {
            "images": len(self.images),
            "certified_after": self.certified,
            "bank_corrections": self.corrected,
            "n_average_histogram": _histogram(self.n_average),
            "cost": self.cost.as_dict(),
        }


@dataclass(frozen=True)
class CertifiedRun:
    """Result of :func:`certified_inference`; ``outputs`` (N, 4, 13, 13) are the conv outputs finally used."""

    outputs: np.ndarray
    certificate: Certificate
    first_pass: Certificate
    base: ConvRun
    noise_cost: Counters
    sigma_ring: np.ndarray
    remeasured: np.ndarray  # (N,) times each image was measured again
    n_average: np.ndarray  # (N,) highest ladder rung each image was measured at (1: first pass)
    rung_cap: np.ndarray  # (N,) highest rung allowed by the drift
    drift_rate: float = 0.0  # measured drift of the bank, transmission rms per second
    rounds: list = field(default_factory=list)

    @property
    def predictions(self) -> np.ndarray:
        return self.certificate.predicted

    @property
    def extra_cost(self) -> Counters:
        c = self.noise_cost.snapshot()
        for r in self.rounds:
            c = c + r.cost
        return c

    def summary(self) -> dict:
        """Counts and costs for a record (JSON-ready)."""
        base, extra = self.base.counters, self.extra_cost
        return {
            "kappa": float(self.certificate.parts["kappa"]),
            "certified_first_pass": int(np.sum(self.first_pass.certified)),
            "certified": int(np.sum(self.certificate.certified)),
            "uncertified": int(np.sum(~self.certificate.certified)),
            "remeasured_images": int(np.sum(self.remeasured > 0)),
            "remeasurements": int(np.sum(self.remeasured)),
            "rounds": [r.as_dict() for r in self.rounds],
            "base_cost": base.as_dict(),
            "extra_cost": extra.as_dict(),
            "noise_calibration_cost": self.noise_cost.as_dict(),
            "extra_readings_fraction": extra.readings / max(base.readings, 1),
            "extra_lab_time_fraction": extra.lab_time_s / max(base.lab_time_s, 1e-12),
            "sigma_ring_mean": float(np.mean(self.sigma_ring)),
            "drift_rate_per_s": self.drift_rate,
            "rung_cap_histogram": _histogram(self.rung_cap),
            "bound_quantiles": {q: float(np.quantile(self.first_pass.bound, float(q))) for q in ("0.5", "0.99")},
        }


def _certify(conv: PhotonicConv, head: NetworkHead, z, p, states, s_avg, sigma, n_avg, kappa) -> Certificate:
    return logit_bounds(
        head,
        z.reshape(len(z), z.shape[1], -1),
        p,
        gain=conv.gain,
        states=states,
        state_average=s_avg,
        sigma_ring=sigma,
        n_products=n_avg,
        kappa=kappa,
    )


def _merge(cert: Certificate, sub: Certificate, idx) -> Certificate:
    def put(a, b):
        a = np.array(a, copy=True)
        a[idx] = b
        return a

    parts = {k: (v if np.ndim(v) == 0 else put(v, sub.parts[k])) for k, v in cert.parts.items()}
    return Certificate(
        put(cert.predicted, sub.predicted),
        put(cert.margin, sub.margin),
        put(cert.bound, sub.bound),
        put(cert.slack, sub.slack),
        parts,
    )


def _subset(cert: Certificate, sel) -> Certificate:
    return Certificate(
        cert.predicted[sel],
        cert.margin[sel],
        cert.bound[sel],
        cert.slack[sel],
        {k: (v if np.ndim(v) == 0 else v[sel]) for k, v in cert.parts.items()},
    )


def _plan(cert: Certificate, idx, n_now, state_avg, *, ladder, reference_average, plan_margin) -> np.ndarray:
    """Averaging for each image to re-measure: the smallest rung above its present one predicted to certify."""
    sub = _subset(cert, idx)
    choice = np.full(len(idx), ladder[-1])
    decided = np.zeros(len(idx), bool)
    for rung in ladder:
        ok = (rung > n_now[idx]) & ~decided
        slack = predicted_slack(
            sub,
            n_now=n_now[idx],
            n_new=rung,
            state_factor=np.min(state_avg[idx], axis=1) / _bracket_average(rung, reference_average),
        )
        take = ok & (slack > plan_margin * np.abs(sub.parts["margin_worst"]))
        choice, decided = np.where(take, rung, choice), decided | take
    return choice


def _bracket_average(n_products, reference_average: int) -> int:
    """Averaging of the identity readings around a product averaged ``n_products`` times: the state's
    term of the bound sums over all the image's patches, so it needs ~4x the products' averaging
    (4 readings of it cost ~6 % of the ~70 product readings of an image)."""
    return int(max(reference_average, 4 * int(n_products)))


def _allocate(conv: PhotonicConv, head: NetworkHead, z_i, p_i, *, rival: int, sigma, rung: int) -> np.ndarray:
    """Readings averaged per patch (Q,): as much margin noise as ``rung`` on every patch, fewer periods.

    n_q = ceil(S w_q / sum w) with S = rung (sum w)^2 / sum w^2 over the lit patches gives the margin
    the variance that averaging every patch ``rung`` times would (w: :func:`chil.apps.bounds.patch_weights`).
    """
    w = patch_weights(head, z_i.reshape(z_i.shape[0], -1), p_i, rival=rival, sigma_ring=sigma, gain=conv.gain)
    lit = np.any(p_i > 0, axis=1)
    if not np.any(w[lit] > 0):
        return np.full(len(p_i), int(rung))
    budget = rung * np.sum(w[lit]) ** 2 / np.sum(w[lit] ** 2)
    return np.where(lit, np.maximum(1, np.ceil(budget * w / np.sum(w[lit]))), 1).astype(int)


def drift_rate(base: ConvRun, sigma) -> float:
    """The bank's measured drift (rms over rings, transmission per second) from the first pass's brackets.

    For each block, the rms change between its two identity readings, less what their own noise
    explains (sigma^2 (1/n_before + 1/n_after)), over the time between them; the median over blocks.
    """
    de2 = np.mean((base.states[:, 1] - base.states[:, 0]) ** 2, axis=(-2, -1))
    noise = np.mean(np.asarray(sigma) ** 2) * np.sum(1.0 / base.state_average, axis=1)
    dt = np.diff(base.state_time, axis=1)[:, 0]
    ok = dt > 0
    if not np.any(ok):
        return 0.0
    return float(np.median(np.sqrt(np.maximum(de2[ok] - noise[ok], 0.0)) / dt[ok]))


def _rung_cap(rate: float, t_sample_s: float, lit, *, ladder, reference_average: int, max_drift: float):
    """Largest rung per image whose re-measurement (products + one bracket) drifts the bank < max_drift."""
    cap = np.full(len(lit), ladder[0])
    for rung in ladder[1:]:
        dur = t_sample_s * (rung * lit + 4 * _bracket_average(rung, reference_average))
        cap = np.where(rate * dur <= max_drift, rung, cap)
    return cap


def certified_inference(
    conv: PhotonicConv,
    images14,
    head: NetworkHead,
    *,
    kappa: float = 5.0,
    ladder=(4, 16, 64),
    max_rounds: int = 3,
    reference_average: int = 32,
    noise_repeats: int = 32,
    plan_margin: float = 0.0,
    max_drift: float | None = None,
) -> CertifiedRun:
    """Run the photonic network on ``images14`` (N, 14, 14) and re-measure until every prediction is certified.

    kappa : Gaussian multiple of the bound (:func:`chil.apps.bounds.logit_bounds`).
    ladder : readings averaged per product on re-measurement, tried in order (each image moves up).
    max_rounds : re-measurement rounds at most. reference_average : readings averaged in the identity
    readings that bracket each re-measured image. noise_repeats : identity readings for the noise.
    plan_margin : a rung is chosen when it is predicted to leave this fraction of the margin as slack.
    max_drift : largest drift (transmission, rms) allowed during one re-measurement, from the drift rate
    measured in the first pass (:func:`drift_rate`); default 2^-(min_bits + 1). Under a temperature ramp
    this keeps re-measurements short, where averaging would only let the bank drift further.
    A re-measurement replaces an image's earlier one where it certifies, or, neither certifying, where
    its bound is tighter (a longer measurement under drift can be worse than a short one). An image that
    no measurement certifies is predicted from the mean of all its measurements weighted by 1 / bound^2
    (its margin and bound stay those of its best single measurement).
    """
    if not ladder or any(int(r) < 1 for r in ladder) or list(ladder) != sorted(ladder):
        raise ValueError(f"ladder must be increasing averaging counts >= 1, got {ladder}")
    chip = conv.matrix.chip
    start = chip.counters.snapshot()
    sigma = reading_noise(chip, repeats=noise_repeats)
    noise_cost = chip.counters.since(start)
    t_sample = noise_cost.lab_time_s / max(noise_cost.readings, 1)  # one single reading (s)
    max_drift = 2.0 ** -(conv.min_bits + 1) if max_drift is None else float(max_drift)
    p = patches(images14)
    lit = np.sum(np.any(p > 0, axis=2), axis=1)
    base = conv(images14)
    rate = drift_rate(base, sigma)
    z, states, s_avg = base.outputs.copy(), base.states.copy(), base.state_average.copy()
    n_avg = np.repeat(base.n_average.astype(int)[:, None], p.shape[1], axis=1)  # per image and patch
    rung = base.n_average.astype(int).copy()  # the ladder rung each image was last measured at
    first = cert = _certify(conv, head, z, p, states, s_avg, sigma, n_avg, kappa)
    cap = _rung_cap(rate, t_sample, lit, ladder=ladder, reference_average=reference_average, max_drift=max_drift)
    remeasured = np.zeros(len(p), int)
    # every measurement of a re-measured image, weighted by 1 / bound^2 (for images that stay uncertified)
    z_sum, w_sum = z / first.bound[:, None, None, None] ** 2, 1.0 / first.bound**2
    rounds = []
    for k in range(max_rounds):
        idx = np.flatnonzero(~cert.certified & (rung < cap))
        if not len(idx):
            break
        r0 = chip.counters.snapshot()
        plan = np.minimum(
            _plan(cert, idx, rung, s_avg, ladder=ladder, reference_average=reference_average, plan_margin=plan_margin),
            cap[idx],
        )
        order = np.argsort(plan, kind="stable")  # ascending averaging: one bracket serves two neighbours
        idx, plan = idx[order], plan[order]
        # open the round: correct when drifted (always from the second round on), then the first bracket
        _, _, _, _, corr = conv.read_state(
            n_average=reference_average, correct_below=conv.min_bits if k == 0 else np.inf
        )
        corrections = int(corr)
        z_new, st_new, sa_new, n_new = z[idx].copy(), states[idx].copy(), s_avg[idx].copy(), n_avg[idx].copy()
        for m, (i, n_i) in enumerate(zip(idx, plan, strict=True)):
            n_ref = _bracket_average(n_i, reference_average)
            if conv.state[1] < n_ref:  # the state before this image, read as precisely as after it
                corrections += int(conv.read_state(n_average=n_ref, correct_below=conv.min_bits)[4])
            before, n_before, _ = conv.state
            n_q = _allocate(conv, head, z[i], p[i], rival=int(cert.parts["rival"][i]), sigma=sigma, rung=int(n_i))
            z_new[m] = conv.measure_image(p[i], n_average=n_q).reshape(z.shape[1:])
            end, _, n_end, _, corr = conv.read_state(n_average=n_ref, correct_below=conv.min_bits)
            corrections += int(corr)
            st_new[m], sa_new[m], n_new[m] = np.stack([before, end]), (n_before, n_end), n_q
            remeasured[i] += 1
        rung[idx] = plan
        sub = _certify(conv, head, z_new, p[idx], st_new, sa_new, sigma, n_new, kappa)
        z_sum[idx] += z_new / sub.bound[:, None, None, None] ** 2
        w_sum[idx] += 1.0 / sub.bound**2
        # keep the new measurement where it certifies, or (neither certifying) where its bound is tighter
        better = sub.certified | (sub.bound < cert.bound[idx])
        keep = idx[better]
        z[keep], states[keep], s_avg[keep], n_avg[keep] = z_new[better], st_new[better], sa_new[better], n_new[better]
        cert = _merge(cert, _subset(sub, better), keep)
        rounds.append(Round(idx, plan, corrections, chip.counters.since(r0), int(np.sum(sub.certified))))
    # an image no measurement could certify is predicted from all its measurements, weighted by 1 / bound^2
    left = np.flatnonzero(~cert.certified & (remeasured > 0))
    if len(left):
        z[left] = z_sum[left] / w_sum[left][:, None, None, None]
        pred = np.array(cert.predicted, copy=True)
        pred[left] = np.argmax(head.logits(z[left]), axis=1)
        cert = Certificate(pred, cert.margin, cert.bound, cert.slack, cert.parts)
    return CertifiedRun(
        outputs=z,
        certificate=cert,
        first_pass=first,
        base=base,
        noise_cost=noise_cost,
        sigma_ring=sigma,
        rounds=rounds,
        remeasured=remeasured,
        n_average=rung,
        drift_rate=rate,
        rung_cap=cap,
    )
