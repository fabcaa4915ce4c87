"""Driver model: holds the test speed with the throttle until the braking controller acts.

In the paper's test a person drove the car to ≈ 8.13 m/s with a joystick and the controller only
braked. This driver is a PI speed loop on the throttle pedal; it lets go for good the first time the
controller brakes (a driver does not press the throttle against an emergency brake).
"""
from __future__ import annotations

from dataclasses import dataclass

from controllers.dbw import CmdType, PedalCommand, throttle_pedal_from_fraction

_RELEASED = PedalCommand()
"""A released pedal (commands are immutable: one instance serves every tick)."""


@dataclass(frozen=True)
class DriverParams:
    """PI gains of the speed-holding driver (assumed; tuned for a calm hold within ±0.05 m/s).

    Parameters
    ----------
    kp_per_mps : float
        Throttle fraction per m/s of speed error.
    ki_per_m : float
        Throttle fraction per metre of integrated speed error.
    """

    kp_per_mps: float = 0.10
    ki_per_m: float = 0.05


class SpeedHoldDriver:
    """PI throttle driver; :meth:`update` once per control tick."""

    def __init__(self, target_speed_mps: float, feedforward_fraction: float = 0.0,
                 params: DriverParams = DriverParams()) -> None:
        self.target = target_speed_mps
        self.params = params
        self._integral = feedforward_fraction
        self.active = True

    def release(self) -> None:
        """Take the foot off the throttle for the rest of the run."""
        self.active = False

    def update(self, speed_mps: float, dt_s: float) -> PedalCommand:
        """Throttle PEDAL command for this tick."""
        if not self.active:
            return _RELEASED
        err = self.target - speed_mps
        p = self.params
        self._integral = min(max(self._integral + p.ki_per_m * err * dt_s, 0.0), 1.0)
        fraction = min(max(p.kp_per_mps * err + self._integral, 0.0), 1.0)
        return PedalCommand(CmdType.PEDAL, throttle_pedal_from_fraction(fraction))
