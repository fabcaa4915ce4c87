"""Frames ⇄ values with the DBC: controller commands → BrakeCmd / ThrottleCmd / SteeringCmd, received
frames → checked signal dictionaries, and back from command frames to a :class:`DbwCommand` (the ECU).

Every command is clamped to the DBW's ranges before it is encoded (the clamped fields are reported, so the
bridge can log them); every received frame is checked against the DBC (ID, DLC, each signal's range, the
value tables of enumerations) and refused with a :class:`~controllers.dbw.errors.CanFrameError` when malformed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import can

from controllers.dbw import (
    BRAKE_PEDAL_RANGE,
    BRAKE_TORQUE_MAX_NM,
    THROTTLE_PEDAL_RANGE,
    CmdType,
    DbwCommand,
    PedalCommand,
)
from controllers.dbw.dbc import BRAKE_CMD, STEERING_CMD, THROTTLE_CMD, load_dbc
from controllers.dbw.errors import CanFrameError

PEDAL_FULL_SCALE = 65535
"""Raw value of a pedal / percent fraction of 1.0 (fraction × 65535)."""

BRAKE_CMD_TYPE = {"NONE": 0, "PEDAL": 1, "PERCENT": 2, "TORQUE": 3, "TORQUE_RQ": 4, "DECEL": 6}
"""BrakeCmd CMD_TYPE values (DBC value table)."""

DECEL_MAX_MPS2 = 10.0
"""Largest BrakeCmd DECEL request, m/s² (0.001 m/s² per LSB)."""

STEERING_ANGLE_LIMIT_RAD = 8.2
"""Default steering-wheel angle clamp, rad (the msg files' ±8.2 rad; newer firmware allows ±9.6)."""

STEERING_ANGLE_DBC_LIMIT_RAD = math.radians(550.0)
"""The DBC's SCMD range, ±550° (≈ ±9.6 rad, the newer firmware's limit)."""

STEERING_RATE_MAX_RAD_S = 8.7
"""Largest steering-wheel rate limit, rad/s."""

SVEL_DEG_S_PER_LSB = 2.0
"""SteeringCmd SVEL scale, °/s per LSB (0 means the maximum)."""

ENUM_SIGNALS = {
    ("BrakeCmd", "CMD_TYPE"), ("ThrottleCmd", "CMD_TYPE"), ("SteeringCmd", "CMD_TYPE"), ("GearCmd", "GCMD"),
    ("MiscCmd", "TRNCMD"), ("GearReport", "STATE"), ("GearReport", "CMD"),
}
"""Signals whose value table lists every legal value (anything else is out of range)."""


@dataclass(frozen=True)
class EncodedCommand:
    """The three command frames of one control tick and the fields that had to be clamped."""

    frames: tuple[can.Message, ...]
    clamped: tuple[str, ...]


@dataclass(frozen=True)
class DecodedFrame:
    """A received frame that passed every check: message name and physical signal values (DBC units)."""

    name: str
    frame_id: int
    signals: dict


def _clamp(name: str, value: float, lo: float, hi: float, clamped: list) -> float:
    if value < lo or value > hi:
        clamped.append(f"{name}={value:g} clamped to [{lo:g}, {hi:g}]")
        return min(max(value, lo), hi)
    return value


def _fraction_raw(fraction: float) -> int:
    return int(round(fraction * PEDAL_FULL_SCALE))


def encode_message(name: str, signals: dict, timestamp_s: float = 0.0, scaling: bool = True) -> can.Message:
    """Encode any DBC message from physical values (``scaling=False``: raw integers); missing signals are
    0, out-of-range values are an error."""
    msg = load_dbc().get_message_by_name(name)
    full = {s.name: 0 for s in msg.signals}
    full.update(signals)
    data = msg.encode(full, scaling=scaling, strict=True)
    return can.Message(arbitration_id=msg.frame_id, data=data, is_extended_id=False, timestamp=timestamp_s,
                       dlc=msg.length)


def brake_signals(cmd: PedalCommand, clamped: list) -> dict:
    """Raw PCMD and CMD_TYPE of a brake command, clamped to the DBW's ranges."""
    if cmd.cmd_type == CmdType.NONE:
        return {"PCMD": 0, "CMD_TYPE": BRAKE_CMD_TYPE["NONE"]}
    if cmd.cmd_type == CmdType.PEDAL:
        v = _clamp("brake pedal", cmd.value, *BRAKE_PEDAL_RANGE, clamped)
        return {"PCMD": _fraction_raw(v), "CMD_TYPE": BRAKE_CMD_TYPE["PEDAL"]}
    if cmd.cmd_type == CmdType.PERCENT:
        v = _clamp("brake percent", cmd.value, 0.0, 1.0, clamped)
        return {"PCMD": _fraction_raw(v), "CMD_TYPE": BRAKE_CMD_TYPE["PERCENT"]}
    v = _clamp("brake torque_nm", cmd.value, 0.0, BRAKE_TORQUE_MAX_NM, clamped)
    return {"PCMD": int(round(v)), "CMD_TYPE": BRAKE_CMD_TYPE["TORQUE"]}


def throttle_signals(cmd: PedalCommand, clamped: list) -> dict:
    """Raw PCMD and CMD_TYPE of a throttle command (PEDAL or PERCENT), clamped."""
    if cmd.cmd_type == CmdType.NONE:
        return {"PCMD": 0, "CMD_TYPE": 0}
    if cmd.cmd_type == CmdType.PEDAL:
        return {"PCMD": _fraction_raw(_clamp("throttle pedal", cmd.value, *THROTTLE_PEDAL_RANGE, clamped)),
                "CMD_TYPE": 1}
    if cmd.cmd_type == CmdType.PERCENT:
        return {"PCMD": _fraction_raw(_clamp("throttle percent", cmd.value, 0.0, 1.0, clamped)), "CMD_TYPE": 2}
    raise ValueError(f"throttle cmd_type={cmd.cmd_type.name}: allowed NONE, PEDAL, PERCENT")


def steering_signals(angle_rad: float, rate_rad_s: float, clamped: list,
                     limit_rad: float = STEERING_ANGLE_LIMIT_RAD) -> dict:
    """Raw SCMD (0.1° steps) and SVEL (2 °/s steps, 0 = maximum) of a steering-wheel angle command."""
    limit = min(limit_rad, STEERING_ANGLE_DBC_LIMIT_RAD)
    a = _clamp("steering_wheel_angle_rad", angle_rad, -limit, limit, clamped)
    raw = int(round(math.degrees(a) * 10.0))
    raw = max(-5500, min(5500, raw))
    r = _clamp("steering_rate_rad_s", rate_rad_s, 0.0, STEERING_RATE_MAX_RAD_S, clamped)
    svel = 0 if r == 0.0 else max(1, min(254, int(round(math.degrees(r) / SVEL_DEG_S_PER_LSB))))
    return {"SCMD": raw, "SVEL": svel, "CMD_TYPE": 0}


def encode_command(cmd: DbwCommand, enable: bool, counts: dict, clear: bool = False, timestamp_s: float = 0.0,
                   steering_limit_rad: float = STEERING_ANGLE_LIMIT_RAD) -> EncodedCommand:
    """BrakeCmd, ThrottleCmd and SteeringCmd frames for one tick.

    Parameters
    ----------
    cmd : DbwCommand
        The controller's command (brake, throttle, steering-wheel angle in rad, rate limit in rad/s).
    enable : bool
        Set EN in the three frames (only while the bridge's system is enabled).
    counts : dict
        COUNT of each message ID for these frames (0–255).
    clear : bool
        Set CLEAR (clear a latched driver override: the explicit re-enable).
    timestamp_s : float
        Time stamp given to the frames, s.
    steering_limit_rad : float
        Steering-wheel angle clamp, rad.
    """
    clamped: list[str] = []
    flags = {"EN": int(bool(enable)), "CLEAR": int(bool(clear))}
    b = {**brake_signals(cmd.brake, clamped), **flags, "COUNT": counts[BRAKE_CMD] & 0xFF}
    t = {**throttle_signals(cmd.throttle, clamped), **flags, "COUNT": counts[THROTTLE_CMD] & 0xFF}
    s = {**steering_signals(cmd.steering_wheel_angle_rad, cmd.steering_rate_rad_s, clamped, steering_limit_rad),
         **flags, "COUNT": counts[STEERING_CMD] & 0xFF}
    frames = (encode_message("BrakeCmd", b, timestamp_s, scaling=False),
              encode_message("ThrottleCmd", t, timestamp_s, scaling=False),
              encode_message("SteeringCmd", s, timestamp_s, scaling=False))
    return EncodedCommand(frames, tuple(clamped))


def decode_frame(msg: can.Message) -> DecodedFrame:
    """Check and decode one received frame.

    Raises
    ------
    CanFrameError
        ``format`` (extended, remote or error frame), ``unknown_id`` (not in the DBC), ``dlc`` (length is not
        the DBC's), ``out_of_range`` (a signal outside its DBC range or value table; a BrakeCmd torque above
        3412 N·m or a deceleration above 10 m/s²).
    """
    if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
        kind = "error" if msg.is_error_frame else "remote" if msg.is_remote_frame else "extended-ID"
        raise CanFrameError("format", f"{kind} frame 0x{msg.arbitration_id:X}")
    db = load_dbc()
    try:
        m = db.get_message_by_frame_id(msg.arbitration_id)
    except KeyError:
        raise CanFrameError("unknown_id", f"ID 0x{msg.arbitration_id:03X} is not in the DBC") from None
    if len(msg.data) != m.length:
        raise CanFrameError("dlc", f"{m.name} (0x{m.frame_id:03X}) has DLC {len(msg.data)}, expected {m.length}")
    raw = m.decode(bytes(msg.data), decode_choices=False, scaling=False)
    signals = {}
    for s in m.signals:
        r = raw[s.name]
        if (m.name, s.name) in ENUM_SIGNALS and r not in (s.choices or {}):
            raise CanFrameError("out_of_range", f"{m.name}.{s.name}={r} is not one of "
                                f"{sorted((s.choices or {}).items())}")
        v = s.conversion.raw_to_scaled(r, decode_choices=False)
        if s.choices and r in s.choices:   # a marker such as INVALID: outside the range by design
            signals[s.name] = v
            continue
        tol = 0.5 * abs(s.scale)
        if (s.minimum is not None and v < s.minimum - tol) or (s.maximum is not None and v > s.maximum + tol):
            raise CanFrameError("out_of_range", f"{m.name}.{s.name}={v:g} is outside [{s.minimum:g}, {s.maximum:g}]")
        signals[s.name] = v
    if m.name == "BrakeCmd":
        ct = signals["CMD_TYPE"]
        if ct in (3, 4) and signals["PCMD"] > BRAKE_TORQUE_MAX_NM:
            raise CanFrameError("out_of_range", f"BrakeCmd.PCMD={signals['PCMD']:g} N·m is outside "
                                f"[0, {BRAKE_TORQUE_MAX_NM:g}] for CMD_TYPE {ct}")
        if ct == 6 and signals["PCMD"] > DECEL_MAX_MPS2 * 1000:
            raise CanFrameError("out_of_range", f"BrakeCmd.PCMD={signals['PCMD']:g} mm/s² is outside "
                                f"[0, {DECEL_MAX_MPS2 * 1000:g}] for CMD_TYPE DECEL")
    return DecodedFrame(m.name, m.frame_id, signals)


def brake_from_signals(sig: dict) -> PedalCommand:
    """The brake :class:`PedalCommand` a decoded BrakeCmd asks for (the ECU's view).

    TORQUE_RQ is applied as TORQUE (the twin's brake is one torque loop). DECEL is for non-hybrid cars
    and is refused (``unsupported``) on this MKZ Hybrid.
    """
    ct, raw = int(sig["CMD_TYPE"]), int(sig["PCMD"])
    if ct == 0:
        return PedalCommand()
    if ct == 1:
        return PedalCommand(CmdType.PEDAL, raw / PEDAL_FULL_SCALE)
    if ct == 2:
        return PedalCommand(CmdType.PERCENT, raw / PEDAL_FULL_SCALE)
    if ct in (3, 4):
        return PedalCommand(CmdType.TORQUE, float(raw))
    raise CanFrameError("unsupported", f"BrakeCmd.CMD_TYPE={ct} (DECEL) is for non-hybrid cars only")


def throttle_from_signals(sig: dict) -> PedalCommand:
    """The throttle :class:`PedalCommand` of a decoded ThrottleCmd."""
    ct = int(sig["CMD_TYPE"])
    if ct == 0:
        return PedalCommand()
    return PedalCommand(CmdType.PEDAL if ct == 1 else CmdType.PERCENT, float(sig["PCMD"]))


def steering_from_signals(sig: dict) -> tuple[float, float]:
    """Steering-wheel angle (rad) and rate limit (rad/s, 0 = maximum) of a decoded SteeringCmd."""
    if int(sig["CMD_TYPE"]) == 1:
        raise CanFrameError("unsupported", "SteeringCmd.CMD_TYPE=1 (torque mode) is not modelled by the twin")
    angle = math.radians(sig["SCMD"])
    rate = min(math.radians(sig["SVEL"]), STEERING_RATE_MAX_RAD_S)
    return angle, rate


def describe(frame: can.Message) -> str:
    """One line for ``--dry-run``: ID, data hex and the decoded signals."""
    try:
        d = decode_frame(frame)
        sig = " ".join(f"{k}={v:g}" for k, v in d.signals.items())
        return f"{frame.arbitration_id:03X} [{len(frame.data)}] {bytes(frame.data).hex(' ').upper()}  {d.name} {sig}"
    except CanFrameError as err:
        return f"{frame.arbitration_id:03X} [{len(frame.data)}] {bytes(frame.data).hex(' ').upper()}  ({err})"
