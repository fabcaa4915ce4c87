"""What the DBW reports say about the car: speed, wheel speeds, enabled, override, fault and timeout state.

:class:`FeedbackTracker` is fed every decoded report; :meth:`FeedbackTracker.snapshot` gives the latest
:class:`VehicleFeedback` (SI units) to the controllers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

KPH_PER_MPS = 3.6

SUBSYSTEM_REPORTS = {"BrakeReport": "brake", "ThrottleReport": "throttle", "SteeringReport": "steering"}
"""Report message → subsystem name."""

FAULT_BITS = {"BrakeReport": ("FLTWDC", "FLT1", "FLT2", "FLTPWR"),
              "ThrottleReport": ("FLTWDC", "FLT1", "FLT2", "FLTPWR"),
              "SteeringReport": ("FLTWDC", "FLTBUS1", "FLTBUS2", "FLTCAL", "FLTPWR")}
"""Fault bits of each subsystem report (any one set is a fault)."""


@dataclass(frozen=True)
class VehicleFeedback:
    """The car's state as the reports give it.

    Parameters
    ----------
    speed_mps : float
        Vehicle speed, m/s, signed by the wheel speeds (NaN before the first SteeringReport or when invalid).
    wheel_speeds_rad_s : tuple
        FL, FR, RL, RR wheel spin rates, rad/s (NaN before the first WheelSpeedReport or when invalid).
    steering_wheel_angle_rad : float
        Measured steering-wheel angle, rad (NaN when unknown).
    enabled, override, fault, timeout : dict
        Per subsystem (brake, throttle, steering): ENABLED, OVERRIDE, any fault bit, TMOUT.
    driver : dict
        DRIVER bit of the brake and throttle reports (the driver's foot is on the pedal).
    watchdog_source : int
        Latest non-zero WDCSRC of the brake or throttle report (0: none).
    last_report_s : dict
        Time each report message was last received, s.
    """

    speed_mps: float = math.nan
    wheel_speeds_rad_s: tuple = (math.nan,) * 4
    steering_wheel_angle_rad: float = math.nan
    enabled: dict = field(default_factory=dict)
    override: dict = field(default_factory=dict)
    fault: dict = field(default_factory=dict)
    timeout: dict = field(default_factory=dict)
    driver: dict = field(default_factory=dict)
    watchdog_source: int = 0
    last_report_s: dict = field(default_factory=dict)

    @property
    def any_enabled(self) -> bool:
        """Some subsystem reports ENABLED."""
        return any(self.enabled.values())

    @property
    def all_enabled(self) -> bool:
        """Brake, throttle and steering all report ENABLED."""
        return len(self.enabled) == 3 and all(self.enabled.values())

    @property
    def any_override(self) -> bool:
        """Some subsystem reports OVERRIDE (the driver took over)."""
        return any(self.override.values())

    @property
    def any_fault(self) -> bool:
        """Some subsystem reports a fault bit."""
        return any(self.fault.values())

    @property
    def any_timeout(self) -> bool:
        """Some subsystem reports TMOUT (it saw no command for 100 ms)."""
        return any(self.timeout.values())

    def age_s(self, now_s: float, message: str = "SteeringReport") -> float:
        """Seconds since ``message`` was last received (inf if never)."""
        t = self.last_report_s.get(message)
        return math.inf if t is None else now_s - t


class FeedbackTracker:
    """Accumulates decoded reports into the latest :class:`VehicleFeedback`."""

    def __init__(self) -> None:
        self._speed_abs = math.nan
        self._wheels = (math.nan,) * 4
        self._angle = math.nan
        self._enabled: dict = {}
        self._override: dict = {}
        self._fault: dict = {}
        self._timeout: dict = {}
        self._driver: dict = {}
        self._wdc = 0
        self._last: dict = {}

    def update(self, name: str, signals: dict, now_s: float) -> None:
        """Take one decoded report (physical values, DBC units) received at ``now_s``."""
        self._last[name] = now_s
        sub = SUBSYSTEM_REPORTS.get(name)
        if sub is not None:
            self._enabled[sub] = bool(signals["ENABLED"])
            self._override[sub] = bool(signals["OVERRIDE"])
            self._timeout[sub] = bool(signals["TMOUT"])
            self._fault[sub] = any(bool(signals[b]) for b in FAULT_BITS[name])
            if "DRIVER" in signals:
                self._driver[sub] = bool(signals["DRIVER"])
            if signals.get("WDCSRC"):
                self._wdc = int(signals["WDCSRC"])
        if name == "SteeringReport":
            spd = signals["SPEED"]
            self._speed_abs = math.nan if spd >= 655.35 - 1e-6 else spd / KPH_PER_MPS
            ang = signals["ANGLE"]
            self._angle = math.nan if ang <= -3276.8 + 1e-6 else math.radians(ang)
        elif name == "WheelSpeedReport":
            self._wheels = tuple(math.nan if signals[w] <= -327.68 + 1e-9 else signals[w]
                                 for w in ("FL", "FR", "RL", "RR"))

    def snapshot(self) -> VehicleFeedback:
        """The latest state (speed signed by the mean finite wheel speed)."""
        finite = [w for w in self._wheels if math.isfinite(w)]
        sign = -1.0 if finite and sum(finite) / len(finite) < 0.0 else 1.0
        return VehicleFeedback(sign * self._speed_abs, self._wheels, self._angle, dict(self._enabled),
                               dict(self._override), dict(self._fault), dict(self._timeout), dict(self._driver),
                               self._wdc, dict(self._last))
