"""MultiBin orientation encoding of Mousavian et al. (2017), pure numpy.

The observation angle ``alpha`` (KITTI, [−π, π)) is shifted to the *local angle*
``theta_local = alpha + π`` in [0, 2π), as in the paper's reference implementation. The circle is cut
into ``n_bins`` equal sectors of width ``2π / n_bins``; bin ``i`` is centred at
``(i + ½)·2π / n_bins`` (π/2 and 3π/2 for two bins) and *covers* its sector widened by ``overlap_rad``
on each side, so neighbouring bins share ``2·overlap_rad`` of angle.

Encoding an angle gives

* ``conf`` — one-hot target of the bin whose (un-widened) sector holds the angle (the classification
  target of the bin-confidence head),
* ``cos_sin`` — per bin, ``(cos, sin)`` of the offset of the angle from that bin's centre,
* ``mask`` — which bins cover the angle (only these train the orientation head).

Decoding takes the most confident bin, adds ``atan2`` of its (normalised) ``(cos, sin)`` to its centre
and shifts back to ``alpha`` in [−π, π).

A horizontal image flip maps ``alpha`` to ``π − alpha`` (mirror x → −x: ``rotation_y → π − rotation_y``,
ray angle → −ray angle). In local-angle space that is ``theta_local → π − theta_local``, which maps the
two-bin centres π/2 and 3π/2 onto themselves and negates the offset: a flipped sample keeps its bin.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.common import wrap_angle

TWO_PI = 2.0 * math.pi


def _wrap(a) -> np.ndarray:
    """Angles wrapped to [−π, π), as an array."""
    return wrap_angle(np.asarray(a, dtype=float))


def flip_alpha(alpha_rad):
    """Observation angle after a horizontal image flip: ``wrap(π − alpha)``.

    Parameters
    ----------
    alpha_rad : float or array_like
        Observation angle(s), rad.

    Returns
    -------
    float or numpy.ndarray
        Flipped angle(s) in [−π, π), rad.
    """
    out = _wrap(math.pi - np.asarray(alpha_rad, dtype=float))
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class MultiBin:
    """Bin layout of the MultiBin orientation encoding.

    Parameters
    ----------
    n_bins : int
        Number of bins (≥ 2).
    overlap_rad : float
        Extension of each bin beyond its sector on each side, rad, in [0, π / n_bins).
    """

    n_bins: int = 2
    overlap_rad: float = 0.1

    def __post_init__(self):
        if not isinstance(self.n_bins, (int, np.integer)) or isinstance(self.n_bins, bool) or self.n_bins < 2:
            raise ValueError(f"n_bins={self.n_bins!r}: allowed integers ≥ 2")
        limit = math.pi / self.n_bins
        if not (math.isfinite(self.overlap_rad) and 0.0 <= self.overlap_rad < limit):
            raise ValueError(f"overlap_rad={self.overlap_rad!r}: allowed range [0, {limit:.4f}) (π / n_bins)")

    @property
    def sector_rad(self) -> float:
        """Width of one bin's sector (without overlap), rad."""
        return TWO_PI / self.n_bins

    @property
    def centers_rad(self) -> np.ndarray:
        """Bin centres in local-angle space ``alpha + π``, rad (π/2, 3π/2 for two bins)."""
        return (np.arange(self.n_bins) + 0.5) * self.sector_rad

    def encode(self, alpha_rad) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Training targets of observation angle(s).

        Parameters
        ----------
        alpha_rad : float or array_like, shape (N,)
            Observation angle(s), rad (any real value; wrapped internally).

        Returns
        -------
        conf : numpy.ndarray, shape (N, n_bins)
            One-hot target of the bin whose sector holds the angle.
        cos_sin : numpy.ndarray, shape (N, n_bins, 2)
            ``(cos, sin)`` of the angle's offset from each bin centre.
        mask : numpy.ndarray of bool, shape (N, n_bins)
            Bins covering the angle (sector ± ``overlap_rad``); always includes the ``conf`` bin.

        A scalar input gives the same arrays without the leading axis.
        """
        a = np.asarray(alpha_rad, dtype=float)
        if not np.all(np.isfinite(a)):
            raise ValueError("alpha_rad: allowed finite angles (got NaN or inf)")
        scalar = a.ndim == 0
        a = np.atleast_1d(a).ravel()
        local = np.mod(a + math.pi, TWO_PI)                                     # [0, 2π)
        offset = _wrap(local[:, None] - self.centers_rad[None, :])             # (N, n_bins)
        idx = np.minimum((local / self.sector_rad).astype(int), self.n_bins - 1)
        conf = np.zeros((len(a), self.n_bins))
        conf[np.arange(len(a)), idx] = 1.0
        mask = np.abs(offset) <= 0.5 * self.sector_rad + self.overlap_rad + 1e-12
        mask[np.arange(len(a)), idx] = True
        cos_sin = np.stack([np.cos(offset), np.sin(offset)], axis=-1)
        if scalar:
            return conf[0], cos_sin[0], mask[0]
        return conf, cos_sin, mask

    def decode(self, conf, cos_sin):
        """Observation angle(s) from bin scores and per-bin ``(cos, sin)``.

        Parameters
        ----------
        conf : array_like, shape (N, n_bins) or (n_bins,)
            Bin scores (logits or probabilities; only the argmax matters).
        cos_sin : array_like, shape (N, n_bins, 2) or (n_bins, 2)
            Per-bin offset as ``(cos, sin)``; need not be normalised.

        Returns
        -------
        float or numpy.ndarray, shape (N,)
            ``alpha`` in [−π, π), rad.
        """
        c = np.asarray(conf, dtype=float)
        cs = np.asarray(cos_sin, dtype=float)
        scalar = c.ndim == 1
        if scalar:
            c, cs = c[None], cs[None]
        if c.shape[1] != self.n_bins or cs.shape != (c.shape[0], self.n_bins, 2):
            raise ValueError(f"conf {np.shape(conf)} / cos_sin {np.shape(cos_sin)}: expected (N, {self.n_bins}) "
                             f"and (N, {self.n_bins}, 2)")
        idx = np.argmax(c, axis=1)
        sel = cs[np.arange(len(idx)), idx]                                      # (N, 2)
        if np.any(np.hypot(sel[:, 0], sel[:, 1]) == 0.0):
            raise ValueError("cos_sin: the chosen bin has a zero (cos, sin) vector; cannot decode an angle")
        local = self.centers_rad[idx] + np.arctan2(sel[:, 1], sel[:, 0])
        alpha = _wrap(local - math.pi)
        return float(alpha[0]) if scalar else alpha
