"""How far the photonic convolution can move the network's logits: error bounds from the bank's measured state.

The photonic convolution of :mod:`chil.apps.pnn` computes, for patch q (pixels p_q in [0, 1]^4) and
kernel (bank row) r, the pre-activation z_rq = gain * sum_j T_rj p_qj + offset * sum_j p_qj + bias_r
(:mod:`chil.apps.mvm`, one tile). Its error against the exact digital convolution is

    dz_rq = gain * (sum_j dT_rj p_qj + nu_rq),

with dT the bank's weight error (transmission units) while the image was measured and nu the
reading noise of that product. This module bounds the change of every logit difference that dz can
cause, from what the chip has measured, and nothing else:

* **the bank's state** — identity readings before and after the block of products (the monitoring
  of :class:`chil.apps.pnn.PhotonicConv`) give e_s = T_measured - T_target for s = before, after,
  each with reading noise sigma_rj / sqrt(n_s). Assumption: between two readings the weight error
  moves from one state to the other along a straight line (drift slow and smooth against the block),
  so dT(t) = (1 - a) dT_before + a dT_after with a in [0, 1];
* **the reading noise** — sigma_rj, the standard deviation of one reading of ring (r, j) with its own
  input lit (measured by :func:`reading_noise`); a product averaged n times has
  var(nu_rq) = sum_j sigma_rj^2 p_qj^2 / n (each channel fluctuates independently);
* **the network head** — ReLU, W1 (100 x 676), ReLU, W2 (10 x 100), evaluated at the photonic values.

Propagation to the logits (for the predicted class c and every rival j; margin m = l_c - l_j):

1. conv ReLU: an output is *fixed* when z +- Dz_rq does not cross 0, with the interval
   Dz_rq = gain * (sum_j eps_rj p_qj + kappa * sd(nu_rq)), eps_rj = max_s |e_s,rj| + kappa sigma_rj / sqrt(n_s);
   otherwise it is *ambiguous* (slope anywhere in [0, 1], change at most Dz).
2. hidden ReLU: the change of hidden pre-activation k, sum_i W1_ki dz_i, is bounded like the margin in
   step 4 (linear part over fixed-active conv outputs, interval over ambiguous ones); a unit whose
   pre-activation cannot cross 0 is fixed, the others ambiguous with that bound Dh_k.
3. With both slopes fixed, m is linear in dz: dm = sum_i gamma_i dz_i over the active conv outputs,
   gamma = ((W2_c - W2_j) * [hidden active]) W1. Collecting the static part per ring,
   G_rj = sum_q gamma_rq p_qj, gives dm = gain * (sum_rj G_rj dT_rj + sum_i gamma_i nu_i).
4. Bound: |dm| <= max_s [ gain |G . e_s| + kappa * sqrt(gain^2 sum_rj G_rj^2 sigma_rj^2 / n_s + var(gamma . nu)) ]
   + sum over ambiguous conv outputs |gamma_i| Dz_i + sum over ambiguous hidden units |W2_ck - W2_jk| Dh_k.
   (The max over the two end states bounds every state on the line between them; the Gaussian part
   is exceeded with probability 2 Phi(-kappa) per state: 5.7e-7 at kappa = 5.)

An input is **certified** when m > bound for every rival j: then the exact digital network predicts
the same class (with the probability above, per rival and state). The top-two margin against its
bound is reported as ``margin`` and ``bound``. Units: conv outputs and logits are the network's own
(dimensionless); weights and sigma in normalised transmission.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chil.chip import Chip
from chil.control.weights import read_weights

__all__ = ["NetworkHead", "Certificate", "reading_noise", "logit_bounds", "predicted_slack", "patch_weights"]


@dataclass(frozen=True)
class NetworkHead:
    """The digital layers after the convolution: ReLU, w1 (H, D), b1 (H,), ReLU, w2 (C, H), b2 (C,)."""

    w1: np.ndarray
    b1: np.ndarray
    w2: np.ndarray
    b2: np.ndarray

    @classmethod
    def from_net(cls, net) -> NetworkHead:
        """From the Supplementary 9 ``torch.nn.Sequential`` (layers 3 and 5 are the linear ones)."""

        def arr(t):
            return t.detach().cpu().numpy().astype(float)

        return cls(arr(net[3].weight), arr(net[3].bias), arr(net[5].weight), arr(net[5].bias))

    def logits(self, conv_out) -> np.ndarray:
        """Logits (N, C) of conv outputs (N, R, Q) or (N, D), in float64."""
        a = np.maximum(np.asarray(conv_out, float).reshape(len(conv_out), -1), 0.0)
        return np.maximum(a @ self.w1.T + self.b1, 0.0) @ self.w2.T + self.b2


@dataclass(frozen=True)
class Certificate:
    """Per input (N,): the photonic prediction and whether the exact network must agree with it.

    margin : photonic top-two logit margin; bound : bound on its change (same rival);
    slack : min over rivals of (margin to that rival - its bound); certified : slack > 0.
    parts : for the worst rival, the bound's terms (``static`` gain |G . e|, ``gaussian``, ``conv_relu``,
        ``hidden_relu``) and the Gaussian variances (``var_state`` of the worse end state, ``var_products``).
    """

    predicted: np.ndarray
    margin: np.ndarray
    bound: np.ndarray
    slack: np.ndarray
    parts: dict

    @property
    def certified(self) -> np.ndarray:
        return self.slack > 0


def reading_noise(chip: Chip, *, repeats: int = 32, n_average: int | None = 1, confidence: float = 3.0) -> np.ndarray:
    """Standard deviation (rows, cols) of one reading of each ring, identity input, at the present controls.

    ``repeats`` identity readings (one per column each, averaged ``n_average`` times, scaled back to a
    single reading) give the sample standard deviation; it is raised by ``confidence`` standard errors
    (s * (1 + confidence / sqrt(2 (repeats - 1)))) so that the bound built on it is not optimistic.
    Costs ``repeats * cols`` readings. Normalised transmission units.
    """
    if repeats < 4:
        raise ValueError(f"repeats must be >= 4 to estimate a standard deviation, got {repeats}")
    reps = np.stack([read_weights(chip, n_average=n_average) for _ in range(repeats)])
    s = np.std(reps, axis=0, ddof=1) * np.sqrt(n_average or 1)
    return s * (1.0 + confidence / np.sqrt(2.0 * (repeats - 1)))


def _chunks(n: int, size: int):
    for s in range(0, n, size):
        yield slice(s, min(s + size, n))


def _linear_part(coef, p, states, var_s, sig2_out, gain, kappa):
    """max_s [gain |G . e_s| + kappa sqrt(gain^2 G^2 . sigma_s^2 + coef^2 . var(nu))] for coef (n, K, R, Q).

    Returns (total, static at the worst state, var_state at the worst state, var_products), each (n, K).
    """
    g = np.einsum("nkrq,nqj->nkrj", coef, p)
    static = gain * np.abs(np.einsum("nkrj,nsrj->nks", g, states))
    vs = gain**2 * np.einsum("nkrj,nsrj->nks", g**2, var_s)
    vp = np.einsum("nkrq,nrq->nk", coef**2, sig2_out)
    tot = static + kappa * np.sqrt(vs + vp[..., None])
    worst = np.argmax(tot, axis=-1)[..., None]
    pick = lambda a: np.take_along_axis(a, worst, -1)[..., 0]  # noqa: E731
    return pick(tot), pick(static), pick(vs), vp


def logit_bounds(
    head: NetworkHead,
    conv_out,
    patches,
    *,
    gain: float,
    states,
    state_average,
    sigma_ring,
    n_products,
    kappa: float = 5.0,
    chunk: int = 64,
) -> Certificate:
    """Certify N photonic inputs (see the module docstring for the propagation).

    conv_out : (N, R, Q) photonic pre-activations (bias included); patches : (N, Q, J) pixels in [0, 1];
    gain : the tile's gain (conv units per unit transmission); states : (N, S, R, J) measured weight
    errors of the bank before/after each input's products; state_average : (N, S) readings averaged in
    each; sigma_ring : (R, J) single-reading noise (:func:`reading_noise`); n_products : (N,) or (N, Q)
    readings averaged per product; kappa : Gaussian multiple of the bound.
    """
    z = np.asarray(conv_out, float)
    p = np.asarray(patches, float)
    n, r_, q_ = z.shape
    e = np.asarray(states, float)
    if e.ndim != 4 or e.shape[0] != n or e.shape[2:] != (r_, p.shape[-1]) or p.shape[:2] != (n, q_):
        raise ValueError(f"shapes do not match: conv_out {z.shape}, patches {p.shape}, states {e.shape}")
    n_s = np.broadcast_to(np.asarray(state_average, float), e.shape[:2])
    var_s = np.asarray(sigma_ring, float) ** 2 / n_s[..., None, None]  # (N, S, R, J)
    n_p = np.asarray(n_products, float)
    n_p = np.broadcast_to(n_p[:, None] if n_p.ndim == 1 else n_p, (n, q_))
    sig2_out = gain**2 * np.einsum("rj,nqj->nrq", np.asarray(sigma_ring, float) ** 2, p**2) / n_p[:, None, :]
    eps = np.max(np.abs(e) + kappa * np.sqrt(var_s), axis=1)  # (N, R, J) per-ring interval
    dz = gain * np.einsum("nrj,nqj->nrq", eps, p) + kappa * np.sqrt(sig2_out)
    active, ambiguous = z - dz > 0, (z + dz > 0) & ~(z - dz > 0)
    w1r = head.w1.reshape(-1, r_, q_)
    h = np.maximum(z, 0).reshape(n, -1) @ head.w1.T + head.b1
    dh = np.empty_like(h)
    amb_dz = np.where(ambiguous, dz, 0.0)
    for sl in _chunks(n, chunk):
        coef = w1r[None] * active[sl, None]
        dh[sl] = _linear_part(coef, p[sl], e[sl], var_s[sl], sig2_out[sl], gain, kappa)[0] + np.einsum(
            "hd,nd->nh", np.abs(head.w1), amb_dz[sl].reshape(len(coef), -1)
        )
    h_active, h_amb = h - dh > 0, (h + dh > 0) & ~(h - dh > 0)
    logits = np.maximum(h, 0) @ head.w2.T + head.b2
    c = np.argmax(logits, axis=1)
    n_cls = logits.shape[1]
    d = head.w2[c][:, None, :] - head.w2[None, :, :]  # (N, C, H)
    margins = logits[np.arange(n), c][:, None] - logits
    out = {k: np.zeros((n, n_cls)) for k in ("total", "static", "var_state", "var_products", "conv", "hidden")}
    for sl in _chunks(n, chunk):
        gam = np.einsum("nch,hd->ncd", d[sl] * h_active[sl, None, :], head.w1).reshape(-1, n_cls, r_, q_)
        out["conv"][sl] = np.einsum("ncrq,nrq->nc", np.abs(gam), amb_dz[sl])
        out["hidden"][sl] = np.einsum("nch,nh->nc", np.abs(d[sl]), np.where(h_amb[sl], dh[sl], 0.0))
        lin, st, vs, vp = _linear_part(gam * active[sl, None], p[sl], e[sl], var_s[sl], sig2_out[sl], gain, kappa)
        out["total"][sl], out["static"][sl], out["var_state"][sl], out["var_products"][sl] = lin, st, vs, vp
    bound = out["total"] + out["conv"] + out["hidden"]
    rival = np.arange(n_cls)[None, :] == c[:, None]
    slack_all = np.where(rival, np.inf, margins - bound)
    worst = np.argmin(slack_all, axis=1)[:, None]
    runner = np.argmax(np.where(rival, -np.inf, logits), axis=1)[:, None]
    pick = lambda a, at=worst: np.take_along_axis(a, at, 1)[:, 0]  # noqa: E731
    parts = {
        "static": pick(out["static"]),
        "gaussian": pick(out["total"] - out["static"]),
        "conv_relu": pick(out["conv"]),
        "hidden_relu": pick(out["hidden"]),
        "var_state": pick(out["var_state"]),
        "var_products": pick(out["var_products"]),
        "margin_worst": pick(margins),
        "rival": worst[:, 0],
        "kappa": kappa,
    }
    return Certificate(
        predicted=c, margin=pick(margins, runner), bound=pick(bound, runner), slack=pick(slack_all), parts=parts
    )


def predicted_slack(cert: Certificate, *, n_now, n_new, state_factor: float = 1.0) -> np.ndarray:
    """Slack of each input's worst rival if its products were averaged ``n_new`` instead of ``n_now`` times.

    The product-noise variance scales as n_now / n_new, the state variance by ``state_factor`` (ratio of
    the bracket readings' averaging, old / new); the ReLU terms shrink with the Gaussian part (they are
    dominated by it). A planning estimate for choosing the averaging of a re-measurement, not a bound.
    """
    pa = cert.parts
    k = pa["kappa"]
    g_old = k * np.sqrt(pa["var_state"] + pa["var_products"])
    g_new = k * np.sqrt(pa["var_state"] * state_factor + pa["var_products"] * np.asarray(n_now) / np.asarray(n_new))
    ratio = np.where(g_old > 0, g_new / np.where(g_old > 0, g_old, 1.0), 1.0)
    return pa["margin_worst"] - pa["static"] - g_new - (pa["conv_relu"] + pa["hidden_relu"]) * ratio


def patch_weights(head: NetworkHead, conv_out, patches, *, rival: int, sigma_ring, gain: float) -> np.ndarray:
    """How much each patch's reading noise moves one image's margin to ``rival``: (Q,), conv units.

    w_q = sqrt(sum_r gamma_rq^2 var(nu_rq)) for a single reading, gamma as in :func:`logit_bounds` at the
    photonic point (conv_out (R, Q), patches (Q, J)). Averaging patch q n_q times with n_q proportional to
    w_q minimises the margin's noise for a given number of integration periods.
    """
    z = np.asarray(conv_out, float)
    r_, q_ = z.shape
    h = np.maximum(z, 0).reshape(-1) @ head.w1.T + head.b1
    logits = np.maximum(h, 0) @ head.w2.T + head.b2
    c = int(np.argmax(logits))
    gam = (((head.w2[c] - head.w2[int(rival)]) * (h > 0)) @ head.w1).reshape(r_, q_) * (z > 0)
    var = gain**2 * np.einsum("rj,qj->rq", np.asarray(sigma_ring, float) ** 2, np.asarray(patches, float) ** 2)
    return np.sqrt(np.sum(gam**2 * var, axis=0))
