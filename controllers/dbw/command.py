"""Dataspeed drive-by-wire command type and pedal tables (pure; shared by the twin and the CAN bridge).

The tables are the piecewise-linear characterisation published in Dataspeed's ``dbw_mkz_ros`` driver
(``pedal_lut.h``), reproduced as facts in ``shared/reference/dataspeed_dbw_can.md``.
"""
from __future__ import annotations

import bisect
import enum
import math
from dataclasses import dataclass

import numpy as np

BRAKE_TORQUE_MAX_NM = 3412.0
"""Largest brake torque the DBW firmware accepts (BrakeCmd TORQUE_MAX), N·m, whole car."""

BRAKE_TORQUE_BOO_NM = 520.0
"""Brake torque above which the firmware lights the brake lamps (TORQUE_BOO), N·m."""

BRAKE_HOLD_TORQUE_NM = 530.0
"""Torque Dataspeed's twist controller holds at standstill, N·m (``Controller.cfg``)."""

BRAKE_PEDAL_TABLE = np.array(
    [0.150, 0.175, 0.184, 0.208, 0.211, 0.234, 0.246, 0.283, 0.305, 0.323, 0.326, 0.330])
"""Brake pedal fraction (0–1) breakpoints of the pedal→torque table."""

BRAKE_TORQUE_TABLE_NM = np.array(
    [0.0, 0.0, 4.0, 108.0, 519.0, 521.0, 816.0, 1832.0, 2612.0, 3316.0, 3412.0, 3412.0])
"""Brake torque at each pedal breakpoint, N·m (whole car)."""

THROTTLE_PEDAL_TABLE = np.array([0.150, 0.165, 0.166, 0.800])
"""Throttle pedal fraction breakpoints of the pedal→fraction table."""

THROTTLE_FRACTION_TABLE = np.array([0.000, 0.001, 0.020, 1.000])
"""Throttle (drive demand) fraction 0–1 at each pedal breakpoint."""

BRAKE_PEDAL_RANGE = (0.15, 0.50)
"""Usable brake PEDAL command range (fraction)."""

THROTTLE_PEDAL_RANGE = (0.15, 0.80)
"""Usable throttle PEDAL command range (fraction)."""


class CmdType(enum.IntEnum):
    """BrakeCmd / ThrottleCmd CMD_TYPE values (Dataspeed ``dispatch.h``)."""

    NONE = 0
    PEDAL = 1
    PERCENT = 2
    TORQUE = 3


class DbwInputError(ValueError):
    """A drive-by-wire command value is out of its allowed range."""


def _interp(x: float, xs: tuple, ys: tuple) -> float:
    """Piecewise-linear interpolation clamped at both ends (scalar, cheap: called every control tick)."""
    if x <= xs[0]:
        return ys[0]
    if x >= xs[-1]:
        return ys[-1]
    i = bisect.bisect_right(xs, x)
    x0, x1, y0, y1 = xs[i - 1], xs[i], ys[i - 1], ys[i]
    return y0 + (y1 - y0) * (x - x0) / (x1 - x0)


_BRAKE_P = tuple(BRAKE_PEDAL_TABLE.tolist())
_BRAKE_T = tuple(BRAKE_TORQUE_TABLE_NM.tolist())
_THROTTLE_P = tuple(THROTTLE_PEDAL_TABLE.tolist())
_THROTTLE_F = tuple(THROTTLE_FRACTION_TABLE.tolist())


def brake_torque_from_pedal(pedal: float) -> float:
    """Brake torque (N·m, whole car) for a pedal fraction, clamped at the table ends."""
    return _interp(float(pedal), _BRAKE_P, _BRAKE_T)


def brake_pedal_from_torque(torque_nm: float) -> float:
    """Pedal fraction giving ``torque_nm`` through the table (inverse of the strictly rising part).

    Zero torque maps to the end of the zero-torque dead band (0.175) so that any positive torque
    request is a continuous step away from it; torques above the table end clamp to its first
    maximum (0.326).
    """
    # rising part: from the last zero point (index 1) to the first maximum (index 10)
    return _interp(float(torque_nm), _BRAKE_T[1:11], _BRAKE_P[1:11])


def throttle_fraction_from_pedal(pedal: float) -> float:
    """Drive-demand fraction (0–1) for a throttle pedal fraction, clamped at the table ends."""
    return _interp(float(pedal), _THROTTLE_P, _THROTTLE_F)


def throttle_pedal_from_fraction(fraction: float) -> float:
    """Throttle pedal fraction for a drive-demand fraction (inverse table); 0 maps to 0.150."""
    return _interp(float(fraction), _THROTTLE_F, _THROTTLE_P)


def _check(name: str, value: float, lo: float, hi: float) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value)) or not lo <= value <= hi:
        raise DbwInputError(f"{name}={value!r} is outside the allowed range [{lo}, {hi}]")
    return float(value)


@dataclass(frozen=True)
class PedalCommand:
    """One brake or throttle command as the DBW firmware receives it.

    Parameters
    ----------
    cmd_type : CmdType
        NONE (released), PEDAL (fraction), PERCENT (fraction of the maximum) or TORQUE (N·m; brake only).
    value : float
        Pedal fraction 0–1, percent fraction 0–1, or torque in N·m (0–3412).
    """

    cmd_type: CmdType = CmdType.NONE
    value: float = 0.0

    def __init__(self, cmd_type: CmdType = CmdType.NONE, value: float = 0.0) -> None:
        # what the frozen dataclass's generated __init__ does (one object.__setattr__ per field), at a third of
        # its cost: commands are built every control tick
        fields_ = self.__dict__
        fields_["cmd_type"] = cmd_type
        fields_["value"] = value
        self.__post_init__()

    def __post_init__(self) -> None:
        if not isinstance(self.cmd_type, CmdType):
            raise DbwInputError(f"cmd_type={self.cmd_type!r} is not one of {[c.name for c in CmdType]}")
        if self.cmd_type == CmdType.TORQUE:
            _check("value (torque_nm)", self.value, 0.0, BRAKE_TORQUE_MAX_NM)
        else:
            _check("value (fraction)", self.value, 0.0, 1.0)


_RELEASED = PedalCommand()


@dataclass(frozen=True)
class DbwCommand:
    """Everything a controller asks of the drive-by-wire kit in one control tick.

    Consumed by the twin's actuator model and, in HIL mode, by the CAN encoder.

    Parameters
    ----------
    brake, throttle : PedalCommand
        Brake (PEDAL, PERCENT or TORQUE) and throttle (PEDAL or PERCENT) commands.
    steering_wheel_angle_rad : float
        Steering-wheel angle (road-wheel angle × 14.8), rad, positive to the left.
    steering_rate_rad_s : float
        Steering-wheel rate limit, rad/s; 0 means the firmware maximum.
    enable : bool
        Request the DBW system to be enabled.
    """

    brake: PedalCommand = _RELEASED
    throttle: PedalCommand = _RELEASED
    steering_wheel_angle_rad: float = 0.0
    steering_rate_rad_s: float = 0.0
    enable: bool = True

    def __init__(self, brake: PedalCommand = _RELEASED, throttle: PedalCommand = _RELEASED,
                 steering_wheel_angle_rad: float = 0.0, steering_rate_rad_s: float = 0.0, enable: bool = True) -> None:
        # the generated __init__'s work, cheaper (see PedalCommand.__init__); the defaults are the fields'
        fields_ = self.__dict__
        fields_["brake"] = brake
        fields_["throttle"] = throttle
        fields_["steering_wheel_angle_rad"] = steering_wheel_angle_rad
        fields_["steering_rate_rad_s"] = steering_rate_rad_s
        fields_["enable"] = enable
        self.__post_init__()

    def __post_init__(self) -> None:
        if self.throttle.cmd_type == CmdType.TORQUE:
            raise DbwInputError("throttle.cmd_type=TORQUE is not allowed (PEDAL or PERCENT only)")
        _check("steering_wheel_angle_rad", self.steering_wheel_angle_rad, -9.6, 9.6)
        _check("steering_rate_rad_s", self.steering_rate_rad_s, 0.0, 8.7)


def brake_torque_request_nm(cmd: PedalCommand) -> float:
    """Brake torque (N·m, whole car) the firmware requests for a brake command."""
    if cmd.cmd_type == CmdType.NONE:
        return 0.0
    if cmd.cmd_type == CmdType.PEDAL:
        return brake_torque_from_pedal(cmd.value)
    if cmd.cmd_type == CmdType.PERCENT:
        # the firmware turns percent into a pedal position through the same table
        return brake_torque_from_pedal(brake_pedal_from_torque(cmd.value * BRAKE_TORQUE_MAX_NM))
    return min(cmd.value, BRAKE_TORQUE_MAX_NM)


def throttle_fraction_request(cmd: PedalCommand) -> float:
    """Drive-demand fraction (0–1) the firmware requests for a throttle command."""
    if cmd.cmd_type == CmdType.NONE:
        return 0.0
    if cmd.cmd_type == CmdType.PEDAL:
        return throttle_fraction_from_pedal(cmd.value)
    if cmd.cmd_type == CmdType.PERCENT:
        return cmd.value
    raise DbwInputError("throttle.cmd_type=TORQUE is not allowed (PEDAL or PERCENT only)")
