"""Bring your own lateral controller: ``--lateral-controller module:factory``.

A factory is any callable reachable as ``module:name`` (:func:`controllers.plugin.load_factory`). It is called
once per run with the run's :class:`~controllers.lateral.LateralConfig` (the car's single-track parameters,
the control period, the DBW's steering limits, the project controller's gains for reference) and returns a
controller with one method::

    controller.update(inp: LateralInput) -> SteeringCommand | DbwCommand | float

called every control tick (50 Hz). :class:`LateralInput` holds what a lane keeper on the car has: the lateral
and heading error to the path, the path's curvature at the car and a short preview of it ahead, the speed,
the yaw rate, the measured steering-wheel angle and the time. The return value is the steering-wheel angle
to command (rad, positive left), as a :class:`SteeringCommand` with an optional rate limit, as a
:class:`~controllers.dbw.DbwCommand` (its steering fields are used; a rate of 0 means none given), or as a
bare number. Without a rate the DBW's maximum applies (:data:`~controllers.lateral.STEERING_WHEEL_RATE_MAX_RAD_S`).
Whatever is asked, the car's side of steering (the DBW's angle and rate limits) is applied by the twin.

The default (no factory) is the paper's nested controller, :class:`~controllers.lateral.LateralController`,
run exactly as before. Pure: nothing here imports the simulator.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from controllers.dbw import DbwCommand
from controllers.lateral import (STEERING_WHEEL_ANGLE_MAX_RAD, STEERING_WHEEL_RATE_MAX_RAD_S, LateralConfig,
                                 LateralController, LateralMeasurement, LateralOutput)
from controllers.plugin import ControllerSpecError, load_factory

PREVIEW_DISTANCES_M = (0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
"""Distances ahead along the path at which :attr:`LateralInput.preview_curvature_1pm` is given, m."""


@dataclass(frozen=True)
class LateralInput:
    """What a lateral controller gets each control tick (SI units; angles and offsets positive to the left).

    Parameters
    ----------
    time_s : float
        Time now, s.
    lateral_error_m : float
        Target offset minus the car's offset from the path, m (positive: steer left to reduce it).
    offset_m : float
        The car's reference point (mid-wheelbase) offset from the path, m.
    heading_error_rad : float
        Car heading minus the path's heading, rad.
    curvature_1pm : float
        Path curvature at the car, 1/m (positive turning left).
    preview_distances_m : tuple of float
        Distances ahead along the path, m (:data:`PREVIEW_DISTANCES_M`).
    preview_curvature_1pm : tuple of float
        Path curvature at each preview distance, 1/m (from the camera: its constant-curvature estimate).
    speed_mps : float
        Forward speed, m/s.
    yaw_rate_rad_s : float
        Yaw rate (gyro), rad/s.
    steering_wheel_angle_rad : float
        Measured steering-wheel angle, rad.
    target_offset_m : float
        Offset from the path to hold, m (a lane-change step is a step in it).
    measurement_stamp_s : float or None
        Time the lateral measurement refers to (the camera frame's time), s.
    """

    time_s: float
    lateral_error_m: float
    offset_m: float
    heading_error_rad: float
    curvature_1pm: float
    preview_distances_m: tuple
    preview_curvature_1pm: tuple
    speed_mps: float
    yaw_rate_rad_s: float
    steering_wheel_angle_rad: float
    target_offset_m: float = 0.0
    measurement_stamp_s: Optional[float] = None


@dataclass(frozen=True)
class SteeringCommand:
    """A steering-wheel angle command, rad (positive left), with an optional rate limit, rad/s (None: the DBW's)."""

    steering_wheel_angle_rad: float
    steering_rate_rad_s: Optional[float] = None

    def __post_init__(self) -> None:
        if not isinstance(self.steering_wheel_angle_rad, (int, float)) or not math.isfinite(self.steering_wheel_angle_rad):
            raise ValueError(f"steering_wheel_angle_rad={self.steering_wheel_angle_rad!r}: a finite number, rad")
        r = self.steering_rate_rad_s
        if r is not None and (not isinstance(r, (int, float)) or not math.isfinite(r) or r < 0.0):
            raise ValueError(f"steering_rate_rad_s={r!r}: None or a finite number ≥ 0 rad/s")


class ProjectLateral:
    """The paper's nested controller behind the plugin interface (the default; same outputs as before)."""

    def __init__(self, config: LateralConfig) -> None:
        self.config = config
        self.inner = LateralController(config)
        self.rate_limit_rad_s = config.max_steering_wheel_rate_rad_s
        """The rate put in the DBW command, rad/s (the project controller's own limit)."""

    def step(self, measurement: LateralMeasurement, inp: LateralInput) -> LateralOutput:
        """One update: the controller's :class:`~controllers.lateral.LateralOutput`."""
        return self.inner.update(measurement, inp.speed_mps, inp.yaw_rate_rad_s, inp.target_offset_m,
                                 time_s=inp.time_s)


class PluginLateral:
    """A user's controller (``module:factory``) adapted to the run: its command becomes a
    :class:`~controllers.lateral.LateralOutput` (reference yaw rate NaN) and a rate for the DBW command."""

    def __init__(self, config: LateralConfig, spec: str) -> None:
        self.config, self.spec = config, spec
        self.inner = load_factory(spec)(config)
        if not callable(getattr(self.inner, "update", None)):
            raise ControllerSpecError(f"{spec!r}: the factory returned {type(self.inner).__name__}, which has no "
                                      f"update()")
        self.rate_limit_rad_s = STEERING_WHEEL_RATE_MAX_RAD_S
        self._last_swa: Optional[float] = None

    def step(self, measurement: LateralMeasurement, inp: LateralInput) -> LateralOutput:
        """One update of the user's controller."""
        out = self.inner.update(inp)
        if isinstance(out, DbwCommand):
            rate = out.steering_rate_rad_s if out.steering_rate_rad_s > 0.0 else None
            out = SteeringCommand(float(out.steering_wheel_angle_rad), rate)
        elif isinstance(out, (int, float)) and not isinstance(out, bool):
            out = SteeringCommand(float(out))
        elif not isinstance(out, SteeringCommand):
            raise TypeError(f"{self.spec}: update returned {type(out).__name__}; expected SteeringCommand, "
                            f"DbwCommand or a number (steering-wheel angle, rad)")
        limit = STEERING_WHEEL_RATE_MAX_RAD_S if out.steering_rate_rad_s is None else \
            min(float(out.steering_rate_rad_s), STEERING_WHEEL_RATE_MAX_RAD_S)
        self.rate_limit_rad_s = limit
        swa = max(-STEERING_WHEEL_ANGLE_MAX_RAD, min(STEERING_WHEEL_ANGLE_MAX_RAD, out.steering_wheel_angle_rad))
        ratio = self.config.vehicle.steering_ratio
        prev = inp.steering_wheel_angle_rad if self._last_swa is None else self._last_swa
        self._last_swa = swa
        rate = abs(swa - prev) / self.config.control_period_s
        return LateralOutput(swa / ratio, swa, rate, math.nan, inp.lateral_error_m,
                             swa != out.steering_wheel_angle_rad)


def make_lateral(config: LateralConfig, spec: Optional[str] = None):
    """The run's lateral controller: :class:`ProjectLateral`, or :class:`PluginLateral` for ``spec``."""
    if spec is None:
        return ProjectLateral(config)
    return PluginLateral(config, spec)


def lateral_input(measurement: LateralMeasurement, time_s: float, speed_mps: float, yaw_rate_rad_s: float,
                  steering_wheel_angle_rad: float, target_offset_m: float = 0.0,
                  preview_curvature_1pm: Optional[tuple] = None,
                  preview_distances_m: tuple = PREVIEW_DISTANCES_M) -> LateralInput:
    """The :class:`LateralInput` of one tick from a lateral measurement (preview default: the measurement's
    curvature at every distance)."""
    k = float(measurement.curvature_1pm)
    preview = tuple(float(c) for c in preview_curvature_1pm) if preview_curvature_1pm is not None else \
        tuple(k for _ in preview_distances_m)
    return LateralInput(float(time_s), float(target_offset_m) - float(measurement.offset_m), float(measurement.offset_m),
                        float(measurement.heading_rad), k, tuple(preview_distances_m), preview, float(speed_mps),
                        float(yaw_rate_rad_s), float(steering_wheel_angle_rad), float(target_offset_m),
                        measurement.stamp_s)


__all__ = ["PREVIEW_DISTANCES_M", "LateralInput", "SteeringCommand", "ProjectLateral", "PluginLateral",
           "make_lateral", "lateral_input"]
