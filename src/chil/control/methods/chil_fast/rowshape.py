"""A row of rings as the controller sees it: each ring's own dip times the tails of the row's others.

Channel j of row i passes every ring of the row, so the weight the bench reads is

    w_ij = T(delta_ij; A_ij) * prod_{k != j} T(lambda_j - lambda_k + delta_ik; A_ik),

with T the one-ring model's Lorentzian dip (:class:`chil.control.model.lineshape.LineShape`) of depth
A and width FWHM, delta_ik = lambda_k - resonance_ik the signed detuning of ring k from its own
channel (nm), and lambda the channel wavelengths. The tails of the neighbours (a few per cent
at one channel spacing) change as they are tuned; dividing them out of every reading makes
the detuning a ring's own reading gives linear in its heat, and puts the target where the
neighbours really are. Without channel wavelengths the tails are ignored.

Depth per ring: a ring that starts at the bottom of its dip (after the initialisation's
W = 0 alignment) shows its own depth, 1 - w; the others use the model's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chil.control.model.lineshape import LineShape

__all__ = ["RowShape", "BLOCKED_WEIGHT"]

#: Own-dip weight beyond which :meth:`chil.control.model.lineshape.LineShape.detuning_nm` clips (its far tail):
#: a target that needs more with the others' tails is not reachable with them where they are.
BLOCKED_WEIGHT = 0.995


@dataclass(frozen=True)
class RowShape:
    """Per-ring Lorentzian dips of one width, depths ``depth`` (…, rows, cols), channels ``channels_nm``."""

    fwhm_nm: float
    depth: np.ndarray
    channels_nm: np.ndarray | None = None

    @classmethod
    def of(cls, shape: LineShape, depth, channels_nm=None) -> RowShape:
        return cls(
            fwhm_nm=float(shape.fwhm_nm),
            depth=np.asarray(depth, dtype=float),
            channels_nm=None if channels_nm is None else np.asarray(channels_nm, dtype=float),
        )

    def _dip(self, depth) -> LineShape:
        return LineShape(depth=depth, fwhm_nm=self.fwhm_nm, gamma_nm_per_mA2=1.0)  # depth per ring: an array

    def own_weight(self, d_signed) -> np.ndarray:
        """Each ring's own dip at signed detuning ``d_signed`` (nm)."""
        return self._dip(self.depth).weight(d_signed)

    def tails(self, d_signed) -> np.ndarray:
        """Transmission of the row's other rings at each channel (…, rows, cols); 1 without channels."""
        d = np.asarray(d_signed, dtype=float)
        if self.channels_nm is None:
            return np.ones(d.shape)
        lam = self.channels_nm
        scale = 2.0 / self.fwhm_nm
        offset = scale * (lam[None, :] - lam[:, None])  # [k, j]: channel j seen from ring k
        shifted, depth = scale * d, np.broadcast_to(self.depth, d.shape)
        # one ring k at a time over the whole bank, (…, rows, j) each: the product over k in the same
        # order as a reduction over a (…, rows, j, k) array, with arrays of the bank's size only
        out, u = np.ones(d.shape), np.empty(d.shape)
        for k in range(lam.size):
            np.add(offset[k], shifted[..., k : k + 1], out=u)
            np.square(u, out=u)
            u += 1.0
            np.divide(depth[..., k : k + 1], u, out=u)
            np.subtract(1.0, u, out=u)
            u[..., k] = 1.0  # a ring's own dip is not a tail
            out *= u
        return out

    def weight(self, d_signed) -> np.ndarray:
        """The weights the bench would read at signed detunings ``d_signed`` (nm)."""
        return self.own_weight(d_signed) * self.tails(d_signed)

    def detuning_nm(self, w, sign, *, with_tails: bool = False):
        """|detuning| (nm) of each ring's own dip from its reading ``w``, tails divided out (``sign``: branch).

        ``with_tails``: also return the tails used (for :meth:`target_detuning_nm` at the same detunings).
        """
        dip = self._dip(self.depth)
        d = dip.detuning_nm(w)
        tails = np.ones(np.shape(d))
        if self.channels_nm is not None:
            for _ in range(2):  # the tails depend weakly on the detunings: a few fixed-point passes
                tails = self.tails(sign * d)
                d = dip.detuning_nm(w / tails)
        return (d, tails) if with_tails else d

    def target_detuning_nm(self, target, d_signed, *, tails=None, aim=None) -> np.ndarray:
        """|detuning| (nm) that gives every ring its ``target`` with the row's other rings at ``d_signed``
        (or with the given ``tails``).

        ``aim`` (branch signs, as ``d_signed``): a ring whose target the tails where the others are now do not
        let through at all (target / tails beyond the dip's inverse, whose detuning would be the far tail's)
        is given its detuning with the others at their own targets instead -- where the step sends them (a
        neighbour that crosses this ring's channel on its way to its target)."""
        dip = self._dip(self.depth)
        target = np.asarray(target, dtype=float)
        tails = self.tails(d_signed) if tails is None else tails
        out = dip.detuning_nm(target / tails)
        blocked = target / tails >= BLOCKED_WEIGHT
        if aim is None or not np.any(blocked):
            return out
        for _ in range(2):  # the others at their targets; the blocked rings' own targets follow them
            out = np.where(blocked, dip.detuning_nm(target / self.tails(aim * out)), out)
        return out

    def slope_per_nm(self, d_signed) -> np.ndarray:
        """|dw/d delta| (1/nm) of each ring's own dip at ``d_signed``."""
        u = 2.0 * np.abs(np.asarray(d_signed, dtype=float)) / self.fwhm_nm
        return self.depth * (2.0 / self.fwhm_nm) * 2.0 * u / (1.0 + u**2) ** 2
