"""The paper's nested PD longitudinal (braking) controller — pure: measurement in, command out.

Outer loop (eq. 1): ``r_v = Kp·e1 + Kd·de1/dt`` with ``e1 = r − x`` the distance left to the stop
point ``r = pedestrian distance − safety distance``. Inner loop (eq. 2): ``u = K·(r_v − ẋ)``, a
longitudinal force in N. A braking force (u < 0) becomes a brake torque ``−u·R_wheel`` (the
Dataspeed twist controller's ``torque = −a·m·r``) and then a brake pedal position through
Dataspeed's pedal table.

Closed loop for the plant ``m·ẍ = u`` (see ``shared/reference/paper_notes.md``)::

    X/R = K(Kp + Kd·s) / (m·s² + K(1 + Kd)·s + K·Kp)

The paper prints the denominator as ``m·s² + K·Kd·s + K + K·Kp``; that drops the ``s`` of the inner
velocity feedback. :func:`closed_loop_tf` returns the derived form.

This module imports nothing from the simulator, so it runs unchanged on the car.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Literal, Optional

from controllers.dbw import (
    BRAKE_HOLD_TORQUE_NM,
    BRAKE_TORQUE_MAX_NM,
    CmdType,
    DbwCommand,
    PedalCommand,
    brake_pedal_from_torque,
)

_RELEASED = PedalCommand()
"""A released pedal (commands are immutable: one instance serves every tick)."""


@dataclass(frozen=True)
class RangeMeasurement:
    """Distance to the pedestrian along the road from the sensor mount, with its frame time.

    Parameters
    ----------
    distance_m : float
        Distance in metres.
    stamp_s : float
        Time (s) of the frame the distance was measured in.
    variance_m2 : float, optional
        Variance of ``distance_m`` (m²) when the source knows it.
    range_rate_mps : float, optional
        Rate of change of the distance (m/s) when a tracker provides it.
    """

    distance_m: float
    stamp_s: float
    variance_m2: Optional[float] = None
    range_rate_mps: Optional[float] = None

    def __init__(self, distance_m: float, stamp_s: float, variance_m2: Optional[float] = None,
                 range_rate_mps: Optional[float] = None) -> None:
        # what the frozen dataclass's generated __init__ does (one object.__setattr__ per field), at a third of
        # its cost: a range source builds one per control tick
        fields_ = self.__dict__
        fields_["distance_m"] = distance_m
        fields_["stamp_s"] = stamp_s
        fields_["variance_m2"] = variance_m2
        fields_["range_rate_mps"] = range_rate_mps


@dataclass(frozen=True)
class LongitudinalConfig:
    """Gains and options of :class:`LongitudinalPD` (defaults: the paper's).

    Parameters
    ----------
    kp : float
        Outer proportional gain Kp, 1/s (reference speed per metre of position error). Paper 0.8.
    kd : float
        Outer derivative gain Kd, dimensionless. Paper 0.1.
    k : float
        Inner gain K, N·s/m (force per m/s of speed error). Paper 10 000.
    stop_distance_m : float
        Safety distance kept from the pedestrian, m. Paper 5.
    wheel_radius_m : float
        Radius turning force into wheel torque, m (Dataspeed URDF 0.33).
    brake_only : bool
        Only ever brake (the paper's test: the driver held the speed). If False, positive forces
        become a throttle PERCENT command of ``u / max_drive_force_n``.
    derivative : {"ego_speed", "distance_rate"}
        Source of de1/dt: ``−ego speed`` (exact for a standing pedestrian) or a low-pass filtered
        difference of successive measured distances.
    distance_rate_tau_s : float
        Time constant of that low-pass filter, s.
    output : {"pedal", "torque"}
        Brake command type sent to the DBW: PEDAL through the table (the paper) or TORQUE.
    standstill_speed_mps : float
        Below this speed, with braking engaged, the brake holds at least ``hold_torque_nm``.
    hold_torque_nm : float
        Standstill hold torque, N·m (Dataspeed: ≥ 530).
    max_drive_force_n : float
        Drive force meaning 100 % throttle when ``brake_only`` is False, N (assumed).
    predict_with_rate : bool
        Predict a measurement that carries a range rate (a tracker's) forward to the tick's time
        (see :meth:`LongitudinalPD.update`). Measurements without a rate are held either way.
    """

    kp: float = 0.8
    kd: float = 0.1
    k: float = 10_000.0
    stop_distance_m: float = 5.0
    wheel_radius_m: float = 0.33
    brake_only: bool = True
    derivative: Literal["ego_speed", "distance_rate"] = "ego_speed"
    distance_rate_tau_s: float = 0.2
    output: Literal["pedal", "torque"] = "pedal"
    standstill_speed_mps: float = 0.05
    hold_torque_nm: float = BRAKE_HOLD_TORQUE_NM
    max_drive_force_n: float = 7500.0
    predict_with_rate: bool = True

    def __post_init__(self) -> None:
        positive = ("k", "wheel_radius_m", "distance_rate_tau_s", "max_drive_force_n")
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) or (isinstance(v, int) and not isinstance(v, bool)):
                if not math.isfinite(v) or v < 0 or (f.name in positive and v == 0):
                    bound = "> 0" if f.name in positive else ">= 0"
                    raise ValueError(f"{f.name}={v!r}: must be finite and {bound}")
        if self.derivative not in ("ego_speed", "distance_rate"):
            raise ValueError(f"derivative={self.derivative!r}: allowed 'ego_speed', 'distance_rate'")
        if self.output not in ("pedal", "torque"):
            raise ValueError(f"output={self.output!r}: allowed 'pedal', 'torque'")
        if self.hold_torque_nm > BRAKE_TORQUE_MAX_NM:
            raise ValueError(f"hold_torque_nm={self.hold_torque_nm}: allowed 0..{BRAKE_TORQUE_MAX_NM}")


@dataclass(frozen=True)
class LongitudinalOutput:
    """One control tick's result: the DBW command and the loop's internal signals (for logs)."""

    command: DbwCommand
    error_m: float
    reference_speed_mps: float
    force_n: float
    brake_torque_nm: float
    braking: bool

    def __init__(self, command: DbwCommand, error_m: float, reference_speed_mps: float, force_n: float,
                 brake_torque_nm: float, braking: bool) -> None:
        # the generated __init__'s work, cheaper (see RangeMeasurement.__init__): one per control tick
        fields_ = self.__dict__
        fields_["command"] = command
        fields_["error_m"] = error_m
        fields_["reference_speed_mps"] = reference_speed_mps
        fields_["force_n"] = force_n
        fields_["brake_torque_nm"] = brake_torque_nm
        fields_["braking"] = braking


@dataclass
class LongitudinalPD:
    """Nested PD braking controller; call :meth:`update` once per control tick.

    Examples
    --------
    >>> ctl = LongitudinalPD()
    >>> out = ctl.update(RangeMeasurement(distance_m=12.0, stamp_s=0.0), ego_speed_mps=8.0)
    >>> out.braking
    True
    """

    config: LongitudinalConfig = field(default_factory=LongitudinalConfig)
    _last_stamp_s: Optional[float] = field(default=None, init=False, repr=False)
    _last_distance_m: Optional[float] = field(default=None, init=False, repr=False)
    _rate_mps: Optional[float] = field(default=None, init=False, repr=False)
    _engaged: bool = field(default=False, init=False, repr=False)

    def reset(self) -> None:
        """Forget the measurement history and the engaged state."""
        self._last_stamp_s = self._last_distance_m = self._rate_mps = None
        self._engaged = False

    def _distance_rate(self, m: RangeMeasurement) -> Optional[float]:
        if m.range_rate_mps is not None:
            return m.range_rate_mps
        if self._last_stamp_s is not None and m.stamp_s > self._last_stamp_s:
            dt = m.stamp_s - self._last_stamp_s
            raw = (m.distance_m - self._last_distance_m) / dt
            a = dt / (self.config.distance_rate_tau_s + dt)
            self._rate_mps = raw if self._rate_mps is None else self._rate_mps + a * (raw - self._rate_mps)
        return self._rate_mps

    def update(self, measurement: Optional[RangeMeasurement], ego_speed_mps: float,
               time_s: Optional[float] = None) -> LongitudinalOutput:
        """Compute the command for this tick.

        Parameters
        ----------
        measurement : RangeMeasurement or None
            Latest pedestrian distance (None: nothing seen yet, or no valid estimate).
        ego_speed_mps : float
            Vehicle speed from the wheel speeds / DBW report, m/s.
        time_s : float, optional
            Time of this tick on the measurements' clock. When given and the measurement carries a
            range rate (a tracker's), the distance is predicted forward to ``time_s``:
            ``d + rate · (time_s − stamp_s)`` (latency compensation; ``predict_with_rate`` in the config).
            Without a range rate the latest distance is held, as in the paper.
        """
        cfg = self.config
        error = reference = force = torque = 0.0
        if measurement is not None:
            if self._last_stamp_s is None or measurement.stamp_s != self._last_stamp_s:
                rate = self._distance_rate(measurement)
                self._last_stamp_s, self._last_distance_m = measurement.stamp_s, measurement.distance_m
            else:
                rate = self._rate_mps if measurement.range_rate_mps is None else measurement.range_rate_mps
            distance = measurement.distance_m
            if (cfg.predict_with_rate and time_s is not None and measurement.range_rate_mps is not None
                    and time_s > measurement.stamp_s):
                distance += measurement.range_rate_mps * (time_s - measurement.stamp_s)
            error = distance - cfg.stop_distance_m
            if cfg.derivative == "ego_speed" or rate is None:
                error_rate = -ego_speed_mps
            else:
                error_rate = rate
            reference = cfg.kp * error + cfg.kd * error_rate
            force = cfg.k * (reference - ego_speed_mps)
            if force < 0.0:
                torque = min(-force * cfg.wheel_radius_m, BRAKE_TORQUE_MAX_NM)
                self._engaged = True
        if self._engaged and ego_speed_mps < cfg.standstill_speed_mps:
            torque = max(torque, cfg.hold_torque_nm)
        braking = torque > 0.0
        if not braking:
            brake = _RELEASED
        elif cfg.output == "torque":
            brake = PedalCommand(CmdType.TORQUE, torque)
        else:
            brake = PedalCommand(CmdType.PEDAL, brake_pedal_from_torque(torque))
        throttle = _RELEASED
        if not cfg.brake_only and force > 0.0:
            throttle = PedalCommand(CmdType.PERCENT, min(force / cfg.max_drive_force_n, 1.0))
        return LongitudinalOutput(DbwCommand(brake=brake, throttle=throttle), error, reference,
                                  force, torque, braking)


def closed_loop_tf(kp: float, kd: float, k: float, mass_kg: float):
    """Numerator and denominator (highest power first) of X/R for the plant ``m·ẍ = u``."""
    return [k * kd, k * kp], [mass_kg, k * (1.0 + kd), k * kp]
