"""Kalman filter of the ego lane: offset, heading and curvature, predicted with the car's own motion
(pure numpy).

State ``[offset_m, heading_rad, curvature_1pm]`` with the signs of :mod:`perception.lanes.detector` (offset > 0:
car left of the lane centre; heading > 0: car yawed left of the lane; curvature > 0: lane turns left).
Between frames the car's speed ``v`` and yaw rate ``ω`` (wheel odometry and the gyro on the car; the
twin's state in simulation) drive the small-angle kinematics

    d offset / dt = v · heading
    d heading / dt = ω − v · curvature
    d curvature / dt = 0  (+ noise: the road's curvature changes along it)

integrated exactly for constant ``v`` and ``ω`` over the step. Process noise: white lateral velocity
(``lateral_speed_noise_mps``, tire slip and model error), white yaw-rate error
(``yaw_rate_noise_rad_s``) and a curvature random walk per metre travelled
(``curvature_noise_1pm_per_sqrt_m``). Each valid :class:`~perception.lanes.detector.LaneObservation` is a direct
measurement of the three states with the detector's own 1-σ (floored at ``min_*_std``); an
observation whose Mahalanobis distance exceeds ``gate_chi2`` (χ², 3 dof) is rejected, and after
``reset_after_rejections`` rejections in a row the filter restarts from the observation (the car
changed lanes, or the filter lost the lane).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

CHI2_3DOF_997 = 14.16
"""χ² threshold for 3 degrees of freedom at 99.7 % (gate)."""


@dataclass(frozen=True)
class LaneFilterConfig:
    """Tuning of :class:`LaneKalman`.

    Parameters
    ----------
    lateral_speed_noise_mps : float
        Std of the white lateral-velocity error, m/s (offset random walk: σ²·dt).
    yaw_rate_noise_rad_s : float
        Std of the white yaw-rate error, rad/s (heading random walk).
    curvature_noise_1pm_per_sqrt_m : float
        Curvature random walk per metre travelled, 1/m per √m.
    initial_std : tuple[float, float, float]
        Floors on the 1-σ of the first observation when the filter starts (offset m, heading rad,
        curvature 1/m).
    min_offset_std_m, min_heading_std_rad, min_curvature_std_1pm : float
        Floors on an observation's 1-σ (the detector's own can be optimistic).
    gate_chi2 : float
        Mahalanobis gate of an observation (χ², 3 dof).
    reset_after_rejections : int
        Gated-out observations in a row after which the filter restarts from the next one.
    max_coast_s : float
        An estimate is ``valid`` for this long after the last accepted observation, s.
    width_smoothing : float
        Weight of a new two-boundary width in the smoothed lane width (0–1).
    nominal_lane_width_m : float
        Lane width before any is measured, m.
    """

    lateral_speed_noise_mps: float = 0.15
    yaw_rate_noise_rad_s: float = 0.01
    curvature_noise_1pm_per_sqrt_m: float = 2e-4
    initial_std: tuple[float, float, float] = (0.1, 0.02, 0.002)
    min_offset_std_m: float = 0.02
    min_heading_std_rad: float = 0.004
    min_curvature_std_1pm: float = 5e-4
    gate_chi2: float = CHI2_3DOF_997
    reset_after_rejections: int = 3
    max_coast_s: float = 1.0
    width_smoothing: float = 0.2
    nominal_lane_width_m: float = 3.6

    def __post_init__(self) -> None:
        limits = {"lateral_speed_noise_mps": (1e-6, 10.0), "yaw_rate_noise_rad_s": (1e-7, 1.0),
                  "curvature_noise_1pm_per_sqrt_m": (1e-9, 0.1), "min_offset_std_m": (1e-4, 5.0),
                  "min_heading_std_rad": (1e-5, 1.0), "min_curvature_std_1pm": (1e-7, 0.1),
                  "gate_chi2": (0.1, 1e6), "reset_after_rejections": (1, 1000), "max_coast_s": (0.0, 60.0),
                  "width_smoothing": (0.0, 1.0), "nominal_lane_width_m": (2.0, 6.0)}
        for name, (lo, hi) in limits.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
                raise ValueError(f"lane filter {name}={v!r}: allowed range [{lo:g}, {hi:g}]")
        if int(self.reset_after_rejections) != self.reset_after_rejections:
            raise ValueError(f"lane filter reset_after_rejections={self.reset_after_rejections!r}: "
                             f"must be an integer in [1, 1000]")
        if len(self.initial_std) != 3 or not all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0
                                                 for v in self.initial_std):
            raise ValueError(f"lane filter initial_std={self.initial_std!r}: three finite values > 0")


@dataclass(frozen=True)
class LaneEstimate:
    """The filtered lane at ``stamp_s`` (signs as in :mod:`perception.lanes.detector`).

    Parameters
    ----------
    stamp_s : float
        Time the estimate refers to (the frame's capture time), s.
    valid : bool
        Initialised and updated within ``max_coast_s``.
    offset_m, heading_rad, curvature_1pm : float
        Lateral offset of the vehicle origin from the lane centre (m), heading relative to the lane
        (rad), lane curvature (1/m).
    offset_std_m, heading_std_rad, curvature_std_1pm : float
        Their 1-σ from the filter covariance.
    lane_width_m : float
        Smoothed lane width, m.
    accepted : bool
        Whether the observation of this step (if any) passed the gate.
    """

    stamp_s: float
    valid: bool
    offset_m: float
    heading_rad: float
    curvature_1pm: float
    offset_std_m: float
    heading_std_rad: float
    curvature_std_1pm: float
    lane_width_m: float
    accepted: bool = False


def transition(dt_s: float, speed_mps: float, yaw_rate_rad_s: float) -> tuple[np.ndarray, np.ndarray]:
    """State transition ``F`` and input term ``b`` (x ← F·x + b) of the lane kinematics over ``dt_s``."""
    v, t = speed_mps, dt_s
    f = np.array([[1.0, v * t, -0.5 * v * v * t * t], [0.0, 1.0, -v * t], [0.0, 0.0, 1.0]])
    b = np.array([0.5 * v * yaw_rate_rad_s * t * t, yaw_rate_rad_s * t, 0.0])
    return f, b


@dataclass
class LaneKalman:
    """Lane filter; call :meth:`predict` to a frame's time, then :meth:`update` with its observation
    (or :meth:`step` for both)."""

    config: LaneFilterConfig = field(default_factory=LaneFilterConfig)
    x: np.ndarray | None = field(default=None, init=False)
    P: np.ndarray | None = field(default=None, init=False)
    stamp_s: float = field(default=math.nan, init=False)
    lane_width_m: float = field(default=math.nan, init=False)
    _last_accept_s: float = field(default=-math.inf, init=False)
    _rejections: int = field(default=0, init=False)
    _accepted: bool = field(default=False, init=False)

    def __post_init__(self) -> None:
        self.lane_width_m = self.config.nominal_lane_width_m

    @property
    def initialised(self) -> bool:
        """Whether an observation has started the filter."""
        return self.x is not None

    def reset(self) -> None:
        """Forget the lane."""
        self.x = self.P = None
        self.stamp_s = math.nan
        self.lane_width_m = self.config.nominal_lane_width_m
        self._last_accept_s, self._rejections, self._accepted = -math.inf, 0, False

    def predict(self, t_s: float, speed_mps: float, yaw_rate_rad_s: float) -> None:
        """Propagate the state to ``t_s`` with the car's speed (m/s) and yaw rate (rad/s) over the step."""
        if self.x is None:
            self.stamp_s = float(t_s)
            return
        dt = float(t_s) - self.stamp_s
        if dt <= 0.0:
            return
        c = self.config
        f, b = transition(dt, speed_mps, yaw_rate_rad_s)
        q = np.diag([c.lateral_speed_noise_mps ** 2 * dt, c.yaw_rate_noise_rad_s ** 2 * dt,
                     c.curvature_noise_1pm_per_sqrt_m ** 2 * (abs(speed_mps) + 1.0) * dt])
        self.x = f @ self.x + b
        self.P = f @ self.P @ f.T + q
        self.stamp_s = float(t_s)

    def _measurement(self, obs) -> tuple[np.ndarray, np.ndarray]:
        c = self.config
        z = np.array([obs.offset_m, obs.heading_rad, obs.curvature_1pm], dtype=float)
        std = np.array([max(c.min_offset_std_m, obs.offset_std_m), max(c.min_heading_std_rad, obs.heading_std_rad),
                        max(c.min_curvature_std_1pm, obs.curvature_std_1pm)])
        return z, np.diag(std ** 2)

    def _start(self, z: np.ndarray, r: np.ndarray) -> None:
        floor = np.asarray(self.config.initial_std, dtype=float) ** 2
        self.x = z.copy()
        self.P = np.diag(np.maximum(np.diag(r), floor))
        self._rejections = 0

    def update(self, obs) -> LaneEstimate:
        """Fold in a :class:`~perception.lanes.detector.LaneObservation` taken at the filter's current time.

        Invalid observations (``obs.valid`` False, or None) are skipped; gated-out ones are counted.
        """
        self._accepted = False
        usable = obs is not None and obs.valid and all(
            math.isfinite(v) for v in (obs.offset_m, obs.heading_rad, obs.curvature_1pm))
        if usable:
            z, r = self._measurement(obs)
            if self.x is None or self._rejections >= self.config.reset_after_rejections:
                self._start(z, r)
                self._accepted = True
            else:
                s = self.P + r
                innov = z - self.x
                d2 = float(innov @ np.linalg.solve(s, innov))
                if d2 <= self.config.gate_chi2:
                    k = self.P @ np.linalg.inv(s)
                    self.x = self.x + k @ innov
                    ikh = np.eye(3) - k
                    self.P = ikh @ self.P @ ikh.T + k @ r @ k.T  # Joseph form
                    self._rejections = 0
                    self._accepted = True
                else:
                    self._rejections += 1
            if self._accepted:
                self._last_accept_s = self.stamp_s
                if obs.left_valid and obs.right_valid and math.isfinite(obs.lane_width_m):
                    a = self.config.width_smoothing
                    self.lane_width_m += a * (float(obs.lane_width_m) - self.lane_width_m)
        return self.estimate()

    def step(self, obs, t_s: float, speed_mps: float, yaw_rate_rad_s: float) -> LaneEstimate:
        """:meth:`predict` to ``t_s``, then :meth:`update` with ``obs``."""
        self.predict(t_s, speed_mps, yaw_rate_rad_s)
        return self.update(obs)

    def estimate(self) -> LaneEstimate:
        """The current estimate (``valid`` False before the first observation or after coasting too long)."""
        if self.x is None:
            nan = math.nan
            return LaneEstimate(self.stamp_s, False, nan, nan, nan, math.inf, math.inf, math.inf,
                                self.lane_width_m, False)
        sd = np.sqrt(np.maximum(np.diag(self.P), 0.0))
        valid = self.stamp_s - self._last_accept_s <= self.config.max_coast_s + 1e-9
        return LaneEstimate(self.stamp_s, bool(valid), float(self.x[0]), float(self.x[1]), float(self.x[2]),
                            float(sd[0]), float(sd[1]), float(sd[2]), float(self.lane_width_m), self._accepted)


__all__ = ["CHI2_3DOF_997", "LaneFilterConfig", "LaneEstimate", "LaneKalman", "transition"]
