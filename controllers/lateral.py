"""The paper's nested lateral controller (pure: measurement in, steering command out).

Outer loop: a PD law on the lateral-position error gives a reference yaw rate,

    r_ref = v·kappa + kp·e_y + kd·de_y/dt,      e_y = target_offset − offset,

where ``v·kappa`` is the yaw rate that follows the path's curvature (feedforward) and the error rate
comes from the measured heading instead of a numerical derivative: de_y/dt = −(v·sin(psi) + v_y), with
v_y the steady-state lateral velocity at the current yaw rate (single-track model). The reference is
limited to ``max_lateral_accel_mps2 / v``.

Inner loop: a proportional law on the yaw-rate error plus the steady-state inverse of the plant,

    delta_f = r_ref / G(v) + k_r·(r_ref − r),      G(v) = v / (L + K v²),

then clipped to the DBW's steering-wheel angle and rate limits (ratio 14.8).

With ``schedule`` the outer gains are scaled by ``reference_speed_mps / v``. Since ÿ ≈ v·r, the outer
loop's natural frequency sqrt(v·kp) and damping then stay those of the reference speed at every speed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from controllers.common import check_ranges
from controllers.bicycle import MIN_SPEED_MPS, BicycleParams, sideslip_velocity_for_yaw_rate, steer_for_yaw_rate

STEERING_WHEEL_ANGLE_MAX_RAD = 8.2
"""Steering-wheel angle limit of the DBW firmware, rad (``SteeringCmd`` message file; newer ±9.6)."""

STEERING_WHEEL_RATE_MAX_RAD_S = 8.7
"""Largest steering-wheel rate the firmware accepts (SVEL), rad/s."""

ROAD_WHEEL_ANGLE_MAX_RAD = 0.6
"""Road-wheel steering limit, rad (Dataspeed URDF)."""




@dataclass(frozen=True)
class LateralMeasurement:
    """Where the car is relative to the path it should follow (a lane centre or a planned path).

    Parameters
    ----------
    offset_m : float
        Lateral offset of the vehicle reference point (mid-wheelbase) from the path, m, positive left.
    heading_rad : float
        Car heading relative to the path tangent, rad, positive left.
    curvature_1pm : float
        Path curvature at the car, 1/m, positive turning left.
    stamp_s : float, optional
        Time the measurement refers to (frame time), s.
    """

    offset_m: float
    heading_rad: float
    curvature_1pm: float = 0.0
    stamp_s: Optional[float] = None


@dataclass(frozen=True)
class LateralConfig:
    """Gains and limits of :class:`LateralController`.

    Parameters
    ----------
    vehicle : BicycleParams
        Model used for the feedforward and the sideslip estimate.
    kp : float
        Outer proportional gain, (rad/s) per m of lateral error (at ``reference_speed_mps`` if scheduled).
    kd : float
        Outer derivative gain, (rad/s) per m/s of lateral-error rate (idem).
    k_r : float
        Inner gain, rad of road-wheel angle per rad/s of yaw-rate error.
    schedule : bool
        Scale kp and kd by ``reference_speed_mps / v`` (speed-scheduled gains).
    reference_speed_mps : float
        Speed at which the scheduled gains equal kp and kd, m/s.
    feedforward : bool
        Add the curvature yaw rate v·kappa and the plant's steady-state inverse 1/G(v).
    sideslip_compensation : bool
        Add the steady-state lateral velocity to the error rate (otherwise v·sin(psi) alone).
    max_lateral_accel_mps2 : float
        Limit of the reference yaw rate, |r_ref| ≤ a / v, m/s².
    max_steering_wheel_angle_rad, max_steering_wheel_rate_rad_s : float
        Steering-wheel angle and rate limits, rad and rad/s (DBW: 8.2 and 8.7).
    control_period_s : float
        Time between updates, s (the rate limit is applied per update).
    predict_to_now : bool
        When an update carries ``time_s`` and the measurement a ``stamp_s``, move the measurement
        forward to ``time_s`` with the speed and yaw rate (dead reckoning over the latency).
    max_prediction_s : float
        Longest such prediction, s (older measurements are predicted this far only).
    """

    vehicle: BicycleParams
    kp: float = 0.13
    kd: float = 0.16
    k_r: float = 0.10
    schedule: bool = True
    reference_speed_mps: float = 15.0
    feedforward: bool = True
    sideslip_compensation: bool = True
    max_lateral_accel_mps2: float = 4.0
    max_steering_wheel_angle_rad: float = STEERING_WHEEL_ANGLE_MAX_RAD
    max_steering_wheel_rate_rad_s: float = 6.0
    control_period_s: float = 0.02
    predict_to_now: bool = True
    max_prediction_s: float = 0.5

    def __post_init__(self) -> None:
        if not isinstance(self.vehicle, BicycleParams):
            raise ValueError(f"lateral vehicle={self.vehicle!r}: must be a BicycleParams")
        check_ranges("lateral", self, {"kp": (0.0, 10.0), "kd": (0.0, 10.0), "k_r": (0.0, 10.0),
                                 "reference_speed_mps": (MIN_SPEED_MPS, 60.0),
                                 "max_lateral_accel_mps2": (0.1, 12.0),
                                 "max_steering_wheel_angle_rad": (0.01, STEERING_WHEEL_ANGLE_MAX_RAD),
                                 "max_steering_wheel_rate_rad_s": (0.01, STEERING_WHEEL_RATE_MAX_RAD_S),
                                 "control_period_s": (1e-4, 1.0), "max_prediction_s": (0.0, 5.0)})

    def gains_at(self, speed_mps: float) -> tuple[float, float]:
        """Outer ``(kp, kd)`` in effect at ``speed_mps``."""
        if not self.schedule:
            return self.kp, self.kd
        scale = self.reference_speed_mps / max(float(speed_mps), MIN_SPEED_MPS)
        return self.kp * scale, self.kd * scale

    @property
    def max_road_wheel_angle_rad(self) -> float:
        """Road-wheel angle limit: the steering-wheel limit over the ratio, capped at the URDF's 0.6 rad."""
        return min(self.max_steering_wheel_angle_rad / self.vehicle.steering_ratio, ROAD_WHEEL_ANGLE_MAX_RAD)


@dataclass(frozen=True)
class LateralOutput:
    """One update of :class:`LateralController` (angles positive to the left)."""

    road_wheel_angle_rad: float
    steering_wheel_angle_rad: float
    steering_wheel_rate_rad_s: float
    """Rate the command moved at since the last update, rad/s (what the DBW's SVEL is set to)."""
    reference_yaw_rate_rad_s: float
    lateral_error_m: float
    """target − offset, m."""
    saturated: bool
    """Whether the angle, rate or lateral-acceleration limit was active."""


def predict_measurement(m: LateralMeasurement, dt_s: float, speed_mps: float,
                        yaw_rate_rad_s: float) -> LateralMeasurement:
    """``m`` moved forward by ``dt_s`` at constant speed and yaw rate along a constant-curvature path."""
    heading = m.heading_rad + (yaw_rate_rad_s - speed_mps * m.curvature_1pm) * dt_s
    offset = m.offset_m + speed_mps * math.sin(0.5 * (m.heading_rad + heading)) * dt_s
    stamp = None if m.stamp_s is None else m.stamp_s + dt_s
    return LateralMeasurement(offset, heading, m.curvature_1pm, stamp)


class LateralController:
    """Nested lateral controller: PD on lateral position → yaw-rate reference → P(+feedforward) → steering."""

    def __init__(self, config: LateralConfig) -> None:
        self.config = config
        self.reset()

    def reset(self, road_wheel_angle_rad: float = 0.0) -> None:
        """Forget the last command (the rate limit starts from ``road_wheel_angle_rad``)."""
        self._last_delta = float(road_wheel_angle_rad)

    def update(self, measurement: LateralMeasurement, speed_mps: float, yaw_rate_rad_s: float,
               target_offset_m: float = 0.0, time_s: Optional[float] = None) -> LateralOutput:
        """One control step.

        Parameters
        ----------
        measurement : LateralMeasurement
            Offset, heading and curvature relative to the path.
        speed_mps : float
            Forward speed, m/s.
        yaw_rate_rad_s : float
            Measured yaw rate, rad/s (gyro).
        target_offset_m : float
            Offset from the path to hold, m, positive left (a lane change is a step in it).
        time_s : float, optional
            Time now, s (see ``predict_to_now``).
        """
        c, p = self.config, self.config.vehicle
        v = max(float(speed_mps), MIN_SPEED_MPS)
        if c.predict_to_now and time_s is not None and measurement.stamp_s is not None:
            age = min(max(float(time_s) - measurement.stamp_s, 0.0), c.max_prediction_s)
            if age > 0.0:
                measurement = predict_measurement(measurement, age, float(speed_mps), float(yaw_rate_rad_s))
        kp, kd = c.gains_at(v)
        error = float(target_offset_m) - measurement.offset_m
        v_y = sideslip_velocity_for_yaw_rate(p, v, yaw_rate_rad_s) if c.sideslip_compensation else 0.0
        error_rate = -(v * math.sin(measurement.heading_rad) + v_y)
        r_ff = v * measurement.curvature_1pm if c.feedforward else 0.0
        r_ref = r_ff + kp * error + kd * error_rate
        r_lim = c.max_lateral_accel_mps2 / v
        saturated = abs(r_ref) > r_lim
        r_ref = max(-r_lim, min(r_lim, r_ref))
        delta = c.k_r * (r_ref - yaw_rate_rad_s)
        if c.feedforward:
            delta += steer_for_yaw_rate(p, v, r_ref)
        d_max = c.max_road_wheel_angle_rad
        if abs(delta) > d_max:
            saturated = True
            delta = math.copysign(d_max, delta)
        step_max = c.max_steering_wheel_rate_rad_s / p.steering_ratio * c.control_period_s
        change = delta - self._last_delta
        if abs(change) > step_max:
            saturated = True
            delta = self._last_delta + math.copysign(step_max, change)
        rate = abs(delta - self._last_delta) * p.steering_ratio / c.control_period_s
        self._last_delta = delta
        return LateralOutput(delta, delta * p.steering_ratio, rate, r_ref, error, saturated)
