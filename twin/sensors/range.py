"""Simulated pedestrian-range sources for runs without a rendered camera.

``truth``: the exact distance, every time it is polled, with no delay.

``noisy``: a stand-in for monocular camera ranging. Frames come at ``rate_hz`` (the C920 at 15 Hz);
each frame's range is the true one plus Gaussian noise of std ``sigma0_m + sigma_rel·d`` (the error of
monocular range grows with distance: ≈ 4–5 % of the range for a height prior,
``perception_notes.md``); a frame is lost with probability ``dropout``; a measurement reaches the
controller ``latency_s`` after its frame (capture + inference). Every draw comes from one
``numpy.random.Generator`` seeded by the run's seed, so a seed fixes the whole noise sequence.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Optional

import numpy as np

from controllers.longitudinal import RangeMeasurement


@dataclass(frozen=True)
class NoisyRangeParams:
    """Noise model of the ``noisy`` range source (all assumed; see the module docstring).

    Parameters
    ----------
    rate_hz : float
        Frame rate, Hz.
    sigma0_m : float
        Noise std at zero range, m.
    sigma_rel : float
        Growth of the noise std per metre of range (fraction of the range).
    dropout : float
        Probability that a frame gives no measurement.
    latency_s : float
        Delay from frame to measurement delivery, s.
    """

    rate_hz: float = 15.0
    sigma0_m: float = 0.10
    sigma_rel: float = 0.03
    dropout: float = 0.05
    latency_s: float = 0.10

    def sigma_m(self, distance_m: float) -> float:
        """Noise std at ``distance_m``, m."""
        return self.sigma0_m + self.sigma_rel * abs(distance_m)


class TruthRange:
    """Exact range, delivered when polled."""

    def poll(self, time_s: float, true_distance_m: float) -> Optional[RangeMeasurement]:
        """Measurement available to the controller at ``time_s``."""
        return RangeMeasurement(true_distance_m, time_s, 0.0)


class NoisyRange:
    """Noisy, dropping, delayed range at a camera frame rate (see :class:`NoisyRangeParams`)."""

    def __init__(self, params: NoisyRangeParams = NoisyRangeParams(), seed: int = 0) -> None:
        self.params = params
        self._rng = np.random.default_rng(seed)
        self._period = 1.0 / params.rate_hz
        self._next_frame_s = 0.0
        self._in_flight: deque[tuple[float, RangeMeasurement]] = deque()
        self._latest: Optional[RangeMeasurement] = None

    def observe(self, time_s: float, true_distance_m: float) -> None:
        """Offer the true range at ``time_s``; takes a frame when one is due."""
        if time_s + 1e-9 < self._next_frame_s:
            return
        self._next_frame_s += self._period * max(1, math.floor((time_s - self._next_frame_s) / self._period) + 1)
        p = self.params
        noise = self._rng.normal(0.0, p.sigma_m(true_distance_m))
        lost = self._rng.random() < p.dropout
        if not lost:
            m = RangeMeasurement(true_distance_m + noise, time_s, p.sigma_m(true_distance_m) ** 2)
            self._in_flight.append((time_s + p.latency_s, m))

    def poll(self, time_s: float, true_distance_m: float) -> Optional[RangeMeasurement]:
        """Latest measurement delivered by ``time_s`` (None before the first)."""
        self.observe(time_s, true_distance_m)
        q = self._in_flight
        while q and q[0][0] <= time_s + 1e-9:
            self._latest = q.popleft()[1]
        return self._latest
