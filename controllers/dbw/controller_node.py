"""The braking test's controller: the one place its longitudinal controller and driver are built.

:class:`BrakeTestController` is what every braking run drives with — the twin's
(:func:`twin.scenarios.braking.run_brake`), the bridge + ECU closed loop (:mod:`twin.hil.closed_loop`) and the
car's computer (vehicle mode): the driver model holds the test speed with the throttle until the nested PD
controller brakes (:class:`~controllers.longitudinal.LongitudinalPD`). Its inputs are the speed (the twin's
state or the DBW reports) and a range from a range source: the twin's truth / noisy / camera ranges,
:class:`OdometryRange` (the known start distance minus the distance travelled, integrated from the reported
speed) in the closed loop, the camera pipeline in vehicle mode.
"""
from __future__ import annotations

import math
from typing import Optional

from controllers.common import GRAVITY_MPS2
from controllers.dbw import DbwCommand
from controllers.longitudinal import LongitudinalConfig, LongitudinalOutput, RangeMeasurement
from controllers.plugin import make_longitudinal
from controllers.driver import SpeedHoldDriver


def _same_float(a: float, b: float) -> bool:
    return type(a) is float and type(b) is float and a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


def _is_command(cmd: DbwCommand, brake, throttle, steering_wheel_angle_rad: float) -> bool:
    """Whether ``cmd`` equals, field for field and bit for bit, ``DbwCommand(brake=brake, throttle=throttle,
    steering_wheel_angle_rad=steering_wheel_angle_rad)`` (so it can stand in for that new command)."""
    return (type(cmd) is DbwCommand and cmd.brake is brake and cmd.throttle is throttle and cmd.enable is True
            and _same_float(cmd.steering_wheel_angle_rad, steering_wheel_angle_rad)
            and _same_float(cmd.steering_rate_rad_s, 0.0))


class OdometryRange:
    """Pedestrian range = start distance − ∫ speed dt (trapezoidal, from the reported speed).

    Parameters
    ----------
    start_distance_m : float
        Distance from the sensor mount to the pedestrian when the run starts, m.
    """

    def __init__(self, start_distance_m: float) -> None:
        if not (math.isfinite(start_distance_m) and start_distance_m > 0.0):
            raise ValueError(f"start_distance_m={start_distance_m!r}: must be finite and > 0 m")
        self.start_distance_m = float(start_distance_m)
        self.travelled_m = 0.0
        self._last: Optional[tuple[float, float]] = None

    def update(self, time_s: float, speed_mps: float) -> Optional[RangeMeasurement]:
        """Integrate up to ``time_s`` and return the range then (None while the speed is unknown)."""
        if not math.isfinite(speed_mps):
            return None
        if self._last is not None:
            t0, v0 = self._last
            self.travelled_m += 0.5 * (v0 + speed_mps) * (time_s - t0)
        self._last = (time_s, speed_mps)
        return RangeMeasurement(self.start_distance_m - self.travelled_m, time_s)


def speed_hold_feedforward(speed_mps: float, mass_kg: float, wheel_radius_m: float, drag_coeff_n_s2_m2: float,
                           rolling_resistance: float, max_wheel_torque_nm: float, ideal: bool = False) -> float:
    """Throttle fraction that balances drag and rolling resistance at ``speed_mps`` (as ``run_brake``)."""
    resist_n = 0.0 if ideal else drag_coeff_n_s2_m2 * speed_mps ** 2 + rolling_resistance * mass_kg * GRAVITY_MPS2
    return resist_n * wheel_radius_m / max_wheel_torque_nm


class BrakeTestController:
    """Speed-holding driver, then the nested PD brake controller; one :meth:`update` per 50 Hz tick.

    Parameters
    ----------
    cfg : BrakeScenario
        Test speed, gains, stop distance, derivative source, output type (``ideal`` → TORQUE), control period
        (the driver's integration step), optionally ``controller`` (a ``module:factory`` of
        :mod:`controllers.plugin`; default the paper's nested PD); any object with those fields.
    wheel_radius_m : float
        Wheel radius turning force into brake torque, m.
    feedforward_fraction : float
        Initial throttle of the speed-holding driver (:func:`speed_hold_feedforward`).
    """

    def __init__(self, cfg, wheel_radius_m: float, feedforward_fraction: float = 0.0) -> None:
        self.cfg = cfg
        config = LongitudinalConfig(kp=cfg.kp, kd=cfg.kd, k=cfg.k, stop_distance_m=cfg.stop_distance_m,
                                    wheel_radius_m=wheel_radius_m, derivative=cfg.derivative,
                                    output="torque" if cfg.ideal else "pedal")
        self.ctl = make_longitudinal(config, getattr(cfg, "controller", None))
        self.driver = SpeedHoldDriver(cfg.speed_mps, feedforward_fraction=feedforward_fraction)
        self.onset_s: Optional[float] = None
        self.last: Optional[LongitudinalOutput] = None

    def update(self, time_s: float, speed_mps: float, measurement: Optional[RangeMeasurement],
               steering_wheel_angle_rad: float = 0.0) -> DbwCommand:
        """This tick's command.

        Parameters
        ----------
        time_s : float
            Controller clock, s.
        speed_mps : float
            Forward speed (the twin's or the reported one), m/s.
        measurement : RangeMeasurement or None
            The latest range to the pedestrian (None: none yet).
        steering_wheel_angle_rad : float
            Steering-wheel angle to send along (a lane keeper's), rad; the braking test itself does not steer.

        Returns
        -------
        DbwCommand
            Brake from the PD controller; throttle from the driver until the first brake, then the controller's.
            :attr:`last` keeps the controller's output (reference speed, force) of this tick.
        """
        out = self.ctl.update(measurement, speed_mps, time_s)
        self.last = out
        if out.braking:
            self.driver.release()
            if self.onset_s is None:
                self.onset_s = time_s
        cmd = out.command
        throttle = (self.driver.update(speed_mps, self.cfg.control_period_s) if self.driver.active
                    else cmd.throttle)
        if _is_command(cmd, cmd.brake, throttle, steering_wheel_angle_rad):
            return cmd                    # commands are immutable: the controller's own serves
        return DbwCommand(brake=cmd.brake, throttle=throttle, steering_wheel_angle_rad=steering_wheel_angle_rad)
