"""AEB for moving pedestrians: which pedestrian is in the car's path, and where the car meets them.

Pure (runs on the car): numpy only. The nested PD (:mod:`controllers.longitudinal`) stops ``stop_distance``
short of the distance it is given; this module decides *which* distance that is when pedestrians move.

Frames and units
----------------
Everything is in the car frame at the moment of the call: origin the roof-rack sensor mount, x forward,
y left (m). Pedestrian velocities are over ground, expressed in that frame (m/s). The car's centre line
runs through ``(0, centre_y_from_mount_m)`` along +x (the Lincoln's mount sits 1.40 m right of it, so
``+1.40`` here).

The rule
--------
Over the horizon ``horizon_s``, sampled every ``dt_s`` (times ``t_k = k·dt_s``, ``k = 0 … K``):

1. **The car's course** is an arc of constant curvature ``κ`` through the centre line at the mount,
   tangent to the heading: the lane's curvature when given (``curvature_1pm``), otherwise
   ``yaw_rate / speed`` (0 below ``yaw_rate_min_speed_mps``), clipped to ``±max_curvature_1pm``. The
   car runs along it at constant speed ``v``, so its front is at arc length
   ``s_f(t) = front_from_mount_m + v·t``.
2. **Each pedestrian** moves at constant velocity, ``p(t) = p₀ + v_p·t``, with a position variance that
   grows with time, ``σ²(t) = var_pos + t²·var_vel``. Its position is written in path coordinates:
   arc length ``s(t)`` of its foot point on the course (from the mount) and signed offset ``d(t)``
   from the course's centre line (> 0 left).
3. **In the swept path** at ``t_k`` means ``|d(t_k)| ≤ car_half_width_m + margin_m + n_sigma·σ(t_k)``.
4. **Ahead** means the front has not reached it yet, ``g(t_k) = s(t_k) − s_f(t_k) > 0``. A pedestrian
   with ``g(0) ≤ 0`` (beside or behind the front) is ignored: braking cannot help.
5. **The car gets there** at the first sample ``k_a`` with ``g ≤ 0``. The pedestrian is a conflict when
   it is in the swept path at ``k_a`` or at ``k_a − 1`` (the two samples around the meeting). When the
   car does not get there within the horizon (slow or stopped car, or a far pedestrian), it is a
   conflict when it is still in the swept path at the horizon's end ``t_K``: it has not cleared the path.
   A pedestrian who leaves the swept path before the car gets there (a crossing pedestrian who clears
   it, one past the far edge walking away, one walking along the kerb outside the margin) is no conflict.
6. **The conflict point** is the start of that stretch in the swept path: the first sample of the
   unbroken run of in-path samples that ends at the meeting (or at ``t_K``). Its arc length is
   :attr:`Conflict.distance_m`: given as ``RangeMeasurement(distance_m=conflict.distance_m)``, the nested
   PD stops ``stop_distance`` before it. For a standing pedestrian in the path this is its range along the
   course; for one crossing into the path it is the crossing point.
7. Of several conflicts the nearest (smallest ``distance_m``) wins.

Parameters (:class:`AebConfig`): ``car_half_width_m`` half the car's width; ``margin_m`` added to it each
side; ``horizon_s`` prediction horizon; ``n_sigma`` how many position standard deviations widen the
test; ``front_from_mount_m`` the front bumper ahead of the mount along x (this car: 2.4249 − 0.30 m);
``centre_y_from_mount_m`` the centre line's y in the mount frame (this car: 1.40 m); ``dt_s`` the
sample step; ``yaw_rate_min_speed_mps`` below which the yaw rate gives no curvature;
``max_curvature_1pm`` the largest curvature used.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from controllers.common import check_ranges

LINCOLN_FRONT_FROM_MOUNT_M = 2.4249 - 0.30
"""The MKZ's front bumper ahead of the roof-rack sensor mount, m (model card: bumper x 2.4249, mount x 0.30)."""
LINCOLN_CENTRE_Y_FROM_MOUNT_M = 1.40
"""The MKZ's centre line, y in the mount frame, m (the mount is 1.40 m right of the centre line)."""
STRAIGHT_CURVATURE_1PM = 1e-6
"""Below this |curvature| the course is treated as a straight line, 1/m."""


@dataclass(frozen=True)
class AebConfig:
    """Parameters of :class:`PathConflictPredictor` (see the module docstring for the rule).

    Parameters
    ----------
    car_half_width_m : float
        Half the car's width, m (0.01–5).
    margin_m : float
        Clearance added to the half-width on each side, m (0–10).
    horizon_s : float
        Prediction horizon, s (0.1–20; at least ``dt_s``).
    n_sigma : float
        Standard deviations of the pedestrian's predicted position that widen the path test (0–10).
    front_from_mount_m : float
        Front bumper ahead of the sensor mount along x, m (−10–10; this car's by default).
    dt_s : float
        Sample step of the prediction, s (0.001–1).
    centre_y_from_mount_m : float
        The car's centre line, y in the mount frame, m (−5–5; this car's by default).
    yaw_rate_min_speed_mps : float
        Below this speed the yaw rate gives no curvature (the course is straight), m/s (0–10).
    max_curvature_1pm : float
        Largest |curvature| of the course, 1/m (0–1).
    """

    car_half_width_m: float
    margin_m: float = 0.3
    horizon_s: float = 4.0
    n_sigma: float = 2.0
    front_from_mount_m: float = LINCOLN_FRONT_FROM_MOUNT_M
    dt_s: float = 0.05
    centre_y_from_mount_m: float = LINCOLN_CENTRE_Y_FROM_MOUNT_M
    yaw_rate_min_speed_mps: float = 0.5
    max_curvature_1pm: float = 0.2

    def __post_init__(self) -> None:
        check_ranges("aeb", self, {
            "car_half_width_m": (0.01, 5.0), "margin_m": (0.0, 10.0), "horizon_s": (0.1, 20.0),
            "n_sigma": (0.0, 10.0), "front_from_mount_m": (-10.0, 10.0), "dt_s": (0.001, 1.0),
            "centre_y_from_mount_m": (-5.0, 5.0), "yaw_rate_min_speed_mps": (0.0, 10.0),
            "max_curvature_1pm": (0.0, 1.0)})
        if self.dt_s > self.horizon_s:
            raise ValueError(f"aeb dt_s={self.dt_s!r}: must not exceed horizon_s={self.horizon_s!r}")

    @property
    def path_half_width_m(self) -> float:
        """Half-width of the swept path before any uncertainty, m: ``car_half_width_m + margin_m``."""
        return self.car_half_width_m + self.margin_m


@dataclass(frozen=True)
class PedestrianEstimate:
    """One pedestrian in the car frame (origin the sensor mount, x forward, y left).

    Parameters
    ----------
    x_m, y_m : float
        Position, m.
    vx_mps, vy_mps : float
        Velocity over ground, expressed in the car frame, m/s.
    var_pos_m2 : float
        Variance of the position (each axis; use the larger when they differ), m².
    var_vel_m2s2 : float
        Variance of the velocity (each axis), (m/s)².
    """

    x_m: float
    y_m: float
    vx_mps: float
    vy_mps: float
    var_pos_m2: float = 0.0
    var_vel_m2s2: float = 0.0

    def __post_init__(self) -> None:
        check_ranges("pedestrian", self, {"x_m": (-1e4, 1e4), "y_m": (-1e4, 1e4), "vx_mps": (-100.0, 100.0),
                                          "vy_mps": (-100.0, 100.0), "var_pos_m2": (0.0, 1e6),
                                          "var_vel_m2s2": (0.0, 1e6)})


@dataclass(frozen=True)
class Conflict:
    """Where the car's course meets a pedestrian.

    Parameters
    ----------
    distance_m : float
        Arc length along the course from the sensor mount to the conflict point, m (the nested PD's input).
    time_s : float
        When the pedestrian is first in the swept path on the way to the meeting, s from now.
    index : int
        Position of the pedestrian in the list given to :meth:`PathConflictPredictor.nearest`.
    lateral_m : float
        The pedestrian's offset from the course's centre line there, m (> 0 left).
    """

    distance_m: float
    time_s: float
    index: int
    lateral_m: float


def path_coordinates(x_m: np.ndarray, y_m: np.ndarray, curvature_1pm: float) -> tuple[np.ndarray, np.ndarray]:
    """Arc length and signed offset of points relative to an arc from the origin along +x.

    Parameters
    ----------
    x_m, y_m : ndarray
        Points, m, in a frame whose origin is on the arc and whose x axis is its tangent there.
    curvature_1pm : float
        The arc's curvature, 1/m (> 0 turning left).

    Returns
    -------
    s_m, d_m : ndarray
        Arc length of each point's foot on the arc (from the origin, within ±π/|κ|) and its offset from the
        arc (> 0 left), m.
    """
    x, y = np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float)
    k = float(curvature_1pm)
    if abs(k) < STRAIGHT_CURVATURE_1PM:
        return x.copy(), y.copy()
    # the centre of the circle is at (0, 1/κ); angle travelled φ and radius ratio |p − c|·|κ|
    phi = np.arctan2(k * x, 1.0 - k * y)
    rho = np.hypot(k * x, 1.0 - k * y)
    return phi / k, (1.0 - rho) / k


class PathConflictPredictor:
    """Predicts pedestrians and the car's course over the horizon; reports the nearest conflict.

    Parameters
    ----------
    config : AebConfig
        The rule's parameters.
    """

    def __init__(self, config: AebConfig) -> None:
        if not isinstance(config, AebConfig):
            raise TypeError(f"config must be an AebConfig, not {type(config).__name__}")
        self.config = config
        n = int(math.ceil(config.horizon_s / config.dt_s - 1e-9))
        self.times_s = np.arange(n + 1) * config.dt_s
        """Sample times of the prediction, s."""

    def course_curvature_1pm(self, speed_mps: float, yaw_rate_rad_s: float,
                             curvature_1pm: Optional[float] = None) -> float:
        """Curvature of the car's course, 1/m: the lane's when given, else yaw rate / speed (clipped)."""
        cfg = self.config
        if curvature_1pm is not None and math.isfinite(curvature_1pm):
            k = float(curvature_1pm)
        elif speed_mps >= max(cfg.yaw_rate_min_speed_mps, 1e-3) and math.isfinite(yaw_rate_rad_s):
            k = float(yaw_rate_rad_s) / float(speed_mps)
        else:
            k = 0.0
        return max(-cfg.max_curvature_1pm, min(cfg.max_curvature_1pm, k))

    def conflict(self, ped: PedestrianEstimate, index: int, speed_mps: float, curvature_1pm: float
                 ) -> Optional[Conflict]:
        """The conflict with one pedestrian on a course of ``curvature_1pm`` at ``speed_mps``, or None."""
        cfg, t = self.config, self.times_s
        px = ped.x_m + ped.vx_mps * t
        py = ped.y_m + ped.vy_mps * t - cfg.centre_y_from_mount_m
        s, d = path_coordinates(px, py, curvature_1pm)
        sigma = np.sqrt(ped.var_pos_m2 + t * t * ped.var_vel_m2s2)
        inside = np.abs(d) <= cfg.path_half_width_m + cfg.n_sigma * sigma
        gap = s - (cfg.front_from_mount_m + max(0.0, speed_mps) * t)
        if gap[0] <= 0.0:
            return None  # beside or behind the front
        reached = np.flatnonzero(gap <= 0.0)
        if reached.size:
            k_a = int(reached[0])
            end = k_a if inside[k_a] else (k_a - 1 if inside[k_a - 1] else None)
        else:
            end = len(t) - 1 if inside[-1] else None
        if end is None:
            return None
        start = end
        while start > 0 and inside[start - 1]:
            start -= 1
        return Conflict(float(s[start]), float(t[start]), int(index), float(d[start]))

    def conflicts(self, peds: Sequence[PedestrianEstimate], speed_mps: float, yaw_rate_rad_s: float,
                  curvature_1pm: Optional[float] = None) -> list[Conflict]:
        """Every pedestrian's conflict (see the module docstring), in the order of ``peds``."""
        k = self.course_curvature_1pm(speed_mps, yaw_rate_rad_s, curvature_1pm)
        out = []
        for i, ped in enumerate(peds):
            c = self.conflict(ped, i, speed_mps, k)
            if c is not None:
                out.append(c)
        return out

    def nearest(self, peds: Sequence[PedestrianEstimate], speed_mps: float, yaw_rate_rad_s: float,
                curvature_1pm: Optional[float] = None) -> Optional[Conflict]:
        """The nearest conflict (smallest ``distance_m``), or None when no pedestrian is in the car's path.

        Parameters
        ----------
        peds : sequence of PedestrianEstimate
            Pedestrians in the car frame (origin the sensor mount).
        speed_mps : float
            The car's speed, m/s (negative values are taken as 0).
        yaw_rate_rad_s : float
            The car's yaw rate, rad/s (> 0 turning left); gives the course's curvature when
            ``curvature_1pm`` is None.
        curvature_1pm : float or None
            The lane's curvature, 1/m (> 0 turning left), used for the course when given.

        Returns
        -------
        Conflict or None
        """
        found = self.conflicts(peds, speed_mps, yaw_rate_rad_s, curvature_1pm)
        return min(found, key=lambda c: c.distance_m) if found else None


__all__ = ["AebConfig", "PedestrianEstimate", "Conflict", "PathConflictPredictor", "path_coordinates",
           "LINCOLN_FRONT_FROM_MOUNT_M", "LINCOLN_CENTRE_Y_FROM_MOUNT_M"]
