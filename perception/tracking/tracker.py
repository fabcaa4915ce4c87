"""Multi-pedestrian tracking: constant-velocity Kalman filters in an odometry frame (pure numpy/scipy).

Why an odometry frame: the car's own motion is known (wheel speeds, yaw rate) and can be far from
constant velocity while it brakes; pedestrians walk at nearly constant velocity. So each track's state is
the pedestrian's ground position and velocity ``[x, y, vx, vy]`` in a frame fixed to the ground (the
caller's dead-reckoned pose), and ranges are formed relative to the car only on output.

Per update: predict every track to the frame time (white-acceleration process noise), gate each
detection by Mahalanobis distance (χ², 2 dof), associate by global nearest neighbour
(``scipy.optimize.linear_sum_assignment``), update, start a tentative track for each unmatched
detection, confirm it after ``confirm_hits`` hits, and delete a track unseen for ``max_coast_s``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

CHI2_2DOF_997 = 11.83
"""χ² threshold for 2 degrees of freedom at 99.7 % (gate)."""


@dataclass(frozen=True)
class EgoPose:
    """The car's pose and velocity in the odometry frame (x, y m; yaw rad; speed m/s along the heading)."""

    x_m: float
    y_m: float
    yaw_rad: float
    speed_mps: float


@dataclass(frozen=True)
class Detection:
    """One pedestrian measured in the car frame (x forward, y left, m) with its 2×2 covariance (m²)."""

    x_m: float
    y_m: float
    cov_m2: tuple[tuple[float, float], tuple[float, float]]


@dataclass(frozen=True)
class TrackEstimate:
    """A confirmed track relative to the car at ``stamp_s``.

    ``longitudinal_m`` is the distance ahead along the car's heading (what the braking controller
    uses), ``range_m`` the straight-line distance; ``*_rate_mps`` their time derivatives; ``var_*``
    their variances (m², (m/s)²) from the filter covariance. ``velocity_x_mps``, ``velocity_y_mps`` are the
    pedestrian's velocity over ground expressed in the car frame; ``var_position_m2`` and
    ``var_velocity_m2s2`` the largest eigenvalues of the position and velocity covariances (for the AEB
    predictor, :mod:`controllers.aeb`).
    """

    track_id: int
    stamp_s: float
    longitudinal_m: float
    lateral_m: float
    range_m: float
    longitudinal_rate_mps: float
    range_rate_mps: float
    var_longitudinal_m2: float
    var_longitudinal_rate_m2s2: float
    var_range_m2: float
    var_range_rate_m2s2: float
    velocity_x_mps: float = 0.0
    velocity_y_mps: float = 0.0
    var_position_m2: float = 0.0
    var_velocity_m2s2: float = 0.0


@dataclass(frozen=True)
class TrackerConfig:
    """Tracker tuning.

    Parameters
    ----------
    accel_noise_mps2 : float
        Std of the pedestrian's unmodelled acceleration (white-acceleration model), m/s².
    initial_speed_std_mps : float
        Std of a new track's velocity, m/s (pedestrians: walking ≤ 2–3 m/s).
    gate_chi2 : float
        Mahalanobis gate (χ², 2 dof).
    confirm_hits : int
        Hits needed before a track is reported.
    max_coast_s : float
        A track unseen this long is deleted, s.
    """

    accel_noise_mps2: float = 0.5
    initial_speed_std_mps: float = 1.5
    gate_chi2: float = CHI2_2DOF_997
    confirm_hits: int = 2
    max_coast_s: float = 1.0

    def __post_init__(self) -> None:
        for name, lo in (("accel_noise_mps2", 0.0), ("initial_speed_std_mps", 0.0), ("gate_chi2", 0.0),
                         ("max_coast_s", 0.0)):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > lo):
                raise ValueError(f"tracker {name}={v!r}: must be finite and > {lo}")
        if not (isinstance(self.confirm_hits, int) and self.confirm_hits >= 1):
            raise ValueError(f"tracker confirm_hits={self.confirm_hits!r}: must be an integer ≥ 1")


@dataclass
class _Track:
    track_id: int
    x: np.ndarray
    P: np.ndarray
    stamp_s: float
    last_hit_s: float
    hits: int = 1


def _rotation(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


@dataclass
class PedestrianTracker:
    """Tracks several pedestrians; call :meth:`update` once per frame (with or without detections)."""

    config: TrackerConfig = field(default_factory=TrackerConfig)
    _tracks: list[_Track] = field(default_factory=list, init=False)
    _next_id: int = field(default=0, init=False)

    def reset(self) -> None:
        """Drop every track."""
        self._tracks.clear()
        self._next_id = 0

    def _predict(self, tr: _Track, t: float) -> None:
        dt = t - tr.stamp_s
        if dt <= 0.0:
            return
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        q = self.config.accel_noise_mps2 ** 2
        g = np.array([[dt ** 4 / 4, dt ** 3 / 2], [dt ** 3 / 2, dt ** 2]]) * q
        qm = np.zeros((4, 4))
        qm[np.ix_([0, 2], [0, 2])] = g
        qm[np.ix_([1, 3], [1, 3])] = g
        tr.x = f @ tr.x
        tr.P = f @ tr.P @ f.T + qm
        tr.stamp_s = t

    def update(self, stamp_s: float, ego: EgoPose, detections: list[Detection]) -> list[TrackEstimate]:
        """Fold in the detections of the frame taken at ``stamp_s`` (car pose ``ego``); return confirmed tracks."""
        rot = _rotation(ego.yaw_rad)
        origin = np.array([ego.x_m, ego.y_m])
        zs = [origin + rot @ np.array([d.x_m, d.y_m]) for d in detections]
        rs = [rot @ np.asarray(d.cov_m2, dtype=float) @ rot.T for d in detections]
        for tr in self._tracks:
            self._predict(tr, stamp_s)
        h = np.zeros((2, 4))
        h[0, 0] = h[1, 1] = 1.0
        cost = np.full((len(self._tracks), len(zs)), 1e6)
        for i, tr in enumerate(self._tracks):
            for j, (z, r) in enumerate(zip(zs, rs)):
                s = tr.P[:2, :2] + r
                y = z - tr.x[:2]
                d2 = float(y @ np.linalg.solve(s, y))
                if d2 <= self.config.gate_chi2:
                    cost[i, j] = d2
        matched = set()
        if cost.size:
            for i, j in zip(*linear_sum_assignment(cost)):
                if cost[i, j] < 1e6:
                    tr = self._tracks[i]
                    s = tr.P[:2, :2] + rs[j]
                    k = tr.P @ h.T @ np.linalg.inv(s)
                    tr.x = tr.x + k @ (zs[j] - tr.x[:2])
                    tr.P = (np.eye(4) - k @ h) @ tr.P
                    tr.P = 0.5 * (tr.P + tr.P.T)
                    tr.hits += 1
                    tr.last_hit_s = stamp_s
                    matched.add(j)
        self._tracks = [tr for tr in self._tracks if stamp_s - tr.last_hit_s <= self.config.max_coast_s]
        v0 = self.config.initial_speed_std_mps ** 2
        for j, (z, r) in enumerate(zip(zs, rs)):
            if j in matched:
                continue
            p = np.zeros((4, 4))
            p[:2, :2] = r
            p[2, 2] = p[3, 3] = v0
            self._tracks.append(_Track(self._next_id, np.array([z[0], z[1], 0.0, 0.0]), p, stamp_s, stamp_s))
            self._next_id += 1
        return [self._estimate(tr, ego) for tr in self._tracks if tr.hits >= self.config.confirm_hits]

    def _estimate(self, tr: _Track, ego: EgoPose) -> TrackEstimate:
        c, s = math.cos(ego.yaw_rad), math.sin(ego.yaw_rad)
        dx, dy = tr.x[0] - ego.x_m, tr.x[1] - ego.y_m
        lon, lat = c * dx + s * dy, -s * dx + c * dy
        rng = math.hypot(lon, lat)
        v_rel = np.array([tr.x[2] - ego.speed_mps * c, tr.x[3] - ego.speed_mps * s])
        lon_rate = c * v_rel[0] + s * v_rel[1]
        u = np.array([dx, dy]) / rng if rng > 1e-9 else np.array([c, s])
        rng_rate = float(u @ v_rel)
        j_lon = np.array([c, s, 0.0, 0.0])
        j_lon_rate = np.array([0.0, 0.0, c, s])
        j_rng = np.array([u[0], u[1], 0.0, 0.0])
        j_rng_rate = np.array([0.0, 0.0, u[0], u[1]])
        var = lambda j: float(j @ tr.P @ j)  # noqa: E731
        vx, vy = c * tr.x[2] + s * tr.x[3], -s * tr.x[2] + c * tr.x[3]
        var_pos = float(np.linalg.eigvalsh(tr.P[:2, :2])[-1])
        var_vel = float(np.linalg.eigvalsh(tr.P[2:, 2:])[-1])
        return TrackEstimate(tr.track_id, tr.stamp_s, float(lon), float(lat), float(rng), float(lon_rate), rng_rate,
                             var(j_lon), var(j_lon_rate), var(j_rng), var(j_rng_rate), float(vx), float(vy),
                             var_pos, var_vel)
