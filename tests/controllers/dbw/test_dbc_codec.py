"""The DBC against the reference, and the codec against frames computed by hand from the bit layouts."""
import math

import can
import pytest

from controllers.dbw import CmdType, DbwCommand, PedalCommand
from controllers.dbw.codec import (brake_from_signals, decode_frame, encode_command, encode_message,
                            steering_from_signals, throttle_from_signals)
from controllers.dbw.dbc import load_dbc
from controllers.dbw.errors import CanFrameError

COUNTS = {0x060: 0, 0x062: 0, 0x064: 0}


def _frame(fid, data):
    return can.Message(arbitration_id=fid, data=bytes(data), is_extended_id=False)


def test_every_message_of_the_reference_with_its_id_and_dlc():
    expected = {0x060: ("BrakeCmd", 8), 0x061: ("BrakeReport", 8), 0x062: ("ThrottleCmd", 8),
                0x063: ("ThrottleReport", 8), 0x064: ("SteeringCmd", 8), 0x065: ("SteeringReport", 8),
                0x066: ("GearCmd", 1), 0x067: ("GearReport", 2), 0x068: ("MiscCmd", 1), 0x069: ("MiscReport", 8),
                0x06A: ("WheelSpeedReport", 8), 0x06B: ("Accel", 6), 0x06C: ("Gyro", 4),
                0x070: ("WheelPositionReport", 8), 0x071: ("TirePressureReport", 8), 0x072: ("FuelLevelReport", 8),
                0x074: ("BrakeInfoReport", 8), 0x075: ("ThrottleInfoReport", 8), 0x07E: ("License", 8),
                0x07F: ("Version", 8)}
    db = load_dbc()
    assert {m.frame_id: (m.name, m.length) for m in db.messages} == expected
    assert all(not m.is_extended_frame for m in db.messages)


@pytest.mark.parametrize("message, layout", [
    ("BrakeCmd", {"PCMD": (0, 16, False, 1), "BCMD": (16, 1, False, 1), "ABOO": (17, 1, False, 1),
                  "CMD_TYPE": (20, 4, False, 1), "EN": (24, 1, False, 1), "CLEAR": (25, 1, False, 1),
                  "IGNORE": (26, 1, False, 1), "RES1": (31, 1, False, 1), "COUNT": (56, 8, False, 1)}),
    ("ThrottleCmd", {"PCMD": (0, 16, False, 1 / 65535), "CMD_TYPE": (20, 4, False, 1), "EN": (24, 1, False, 1),
                     "CLEAR": (25, 1, False, 1), "IGNORE": (26, 1, False, 1), "RES1": (31, 1, False, 1),
                     "COUNT": (56, 8, False, 1)}),
    ("SteeringCmd", {"SCMD": (0, 16, True, 0.1), "EN": (16, 1, False, 1), "CLEAR": (17, 1, False, 1),
                     "IGNORE": (18, 1, False, 1), "QUIET": (20, 1, False, 1), "CMD_TYPE": (23, 1, False, 1),
                     "SVEL": (24, 8, False, 2), "COUNT": (56, 8, False, 1)}),
    ("SteeringReport", {"ANGLE": (0, 16, True, 0.1), "CMD": (16, 15, True, 0.1), "TMODE": (31, 1, False, 1),
                        "SPEED": (32, 16, False, 0.01), "TORQUE": (48, 8, True, 0.0625),
                        "ENABLED": (56, 1, False, 1), "OVERRIDE": (57, 1, False, 1), "FLTPWR": (58, 1, False, 1),
                        "FLTWDC": (59, 1, False, 1), "FLTBUS1": (60, 1, False, 1), "FLTBUS2": (61, 1, False, 1),
                        "FLTCAL": (62, 1, False, 1), "TMOUT": (63, 1, False, 1)}),
    ("BrakeReport", {"PI": (0, 16, False, 1 / 65535), "PC": (16, 16, False, 1 / 65535),
                     "PO": (32, 16, False, 1 / 65535), "BTYPE": (48, 2, False, 1), "WDCBRK": (51, 1, False, 1),
                     "WDCSRC": (52, 4, False, 1), "ENABLED": (56, 1, False, 1), "OVERRIDE": (57, 1, False, 1),
                     "DRIVER": (58, 1, False, 1), "FLTWDC": (59, 1, False, 1), "FLT1": (60, 1, False, 1),
                     "FLT2": (61, 1, False, 1), "FLTPWR": (62, 1, False, 1), "TMOUT": (63, 1, False, 1)}),
    ("WheelSpeedReport", {w: (s, 16, True, 0.01) for w, s in (("FL", 0), ("FR", 16), ("RL", 32), ("RR", 48))}),
    ("GearReport", {"STATE": (0, 3, False, 1), "OVERRIDE": (3, 1, False, 1), "CMD": (4, 3, False, 1),
                    "FLTBUS": (7, 1, False, 1), "REJECT": (8, 3, False, 1)}),
    ("GearCmd", {"GCMD": (0, 3, False, 1), "CLEAR": (7, 1, False, 1)}),
    ("MiscCmd", {"TRNCMD": (0, 2, False, 1)}),
])
def test_signal_layouts_follow_the_reference(message, layout):
    m = load_dbc().get_message_by_name(message)
    got = {s.name: (s.start, s.length, s.is_signed, s.scale) for s in m.signals}
    assert set(got) == set(layout)
    for name, (start, length, signed, scale) in layout.items():
        assert got[name][:3] == (start, length, signed), name
        assert got[name][3] == pytest.approx(scale, rel=1e-9), name
    assert all(s.byte_order == "little_endian" for s in m.signals)


def test_value_tables():
    db = load_dbc()
    brake = db.get_message_by_name("BrakeCmd").get_signal_by_name("CMD_TYPE").choices
    assert {k: str(v) for k, v in brake.items()} == {0: "NONE", 1: "PEDAL", 2: "PERCENT", 3: "TORQUE",
                                                     4: "TORQUE_RQ", 6: "DECEL"}
    gear = db.get_message_by_name("GearCmd").get_signal_by_name("GCMD").choices
    assert [str(gear[i]) for i in range(6)] == ["NONE", "PARK", "REVERSE", "NEUTRAL", "DRIVE", "LOW"]
    wdc = db.get_message_by_name("BrakeReport").get_signal_by_name("WDCSRC").choices
    assert str(wdc[4]) == "BRAKE_COUNTER" and str(wdc[10]) == "THROTTLE_COMMAND_TIMEOUT"
    speed = db.get_message_by_name("SteeringReport").get_signal_by_name("SPEED").choices
    assert str(speed[0xFFFF]) == "INVALID"


def test_brake_torque_frame_by_hand():
    # PCMD 1500 N·m = 0x05DC LSB first; CMD_TYPE 3 in bits 20–23 → byte 2 = 0x30; EN bit 24 → byte 3 = 0x01;
    # COUNT 0x2A in byte 7
    enc = encode_command(DbwCommand(brake=PedalCommand(CmdType.TORQUE, 1500.0)), True,
                         {0x060: 0x2A, 0x062: 0, 0x064: 0})
    brake = enc.frames[0]
    assert brake.arbitration_id == 0x060 and not brake.is_extended_id
    assert bytes(brake.data) == bytes([0xDC, 0x05, 0x30, 0x01, 0x00, 0x00, 0x00, 0x2A])
    assert enc.clamped == ()


def test_pedal_throttle_and_steering_frames_by_hand():
    cmd = DbwCommand(brake=PedalCommand(CmdType.PEDAL, 0.25), throttle=PedalCommand(CmdType.PERCENT, 0.5),
                     steering_wheel_angle_rad=-math.radians(90.0), steering_rate_rad_s=math.radians(100.0))
    enc = encode_command(cmd, False, {0x060: 255, 0x062: 1, 0x064: 2}, clear=True)
    b, t, s = (bytes(f.data) for f in enc.frames)
    # 0.25 × 65535 = 16383.75 → 16384 = 0x4000; CMD_TYPE 1 → 0x10; EN 0, CLEAR bit 25 → byte 3 = 0x02
    assert b == bytes([0x00, 0x40, 0x10, 0x02, 0, 0, 0, 0xFF])
    # 0.5 × 65535 = 32767.5 → 32768 (round half to even) = 0x8000; CMD_TYPE 2 → 0x20
    assert t == bytes([0x00, 0x80, 0x20, 0x02, 0, 0, 0, 0x01])
    # −90.0° / 0.1 = −900 = 0xFC7C; CLEAR bit 17 → byte 2 = 0x02; SVEL 100 °/s / 2 = 50 = 0x32
    assert s == bytes([0x7C, 0xFC, 0x02, 0x32, 0, 0, 0, 0x02])


def test_commands_are_clamped_to_the_dbw_ranges_and_say_so():
    cmd = DbwCommand(brake=PedalCommand(CmdType.PEDAL, 0.9), throttle=PedalCommand(CmdType.PEDAL, 0.05),
                     steering_wheel_angle_rad=9.5)
    enc = encode_command(cmd, True, COUNTS)
    sig = [decode_frame(f).signals for f in enc.frames]
    assert sig[0]["PCMD"] == round(0.50 * 65535)          # brake pedal usable range 0.15–0.50
    assert sig[1]["PCMD"] == pytest.approx(0.15, abs=1e-5)  # throttle pedal 0.15–0.80
    assert sig[2]["SCMD"] == pytest.approx(math.degrees(8.2), abs=0.05)
    assert len(enc.clamped) == 3 and any("brake pedal" in c for c in enc.clamped)


def test_decoded_commands_round_trip_to_the_same_command():
    cmd = DbwCommand(brake=PedalCommand(CmdType.PEDAL, 0.2345), throttle=PedalCommand(CmdType.PEDAL, 0.3),
                     steering_wheel_angle_rad=1.234, steering_rate_rad_s=2.0)
    sig = [decode_frame(f).signals for f in encode_command(cmd, True, COUNTS).frames]
    assert brake_from_signals(sig[0]).value == pytest.approx(0.2345, abs=1 / 65535)
    assert throttle_from_signals(sig[1]).cmd_type == CmdType.PEDAL
    angle, rate = steering_from_signals(sig[2])
    assert angle == pytest.approx(1.234, abs=math.radians(0.05)) and rate == pytest.approx(2.0, abs=0.02)
    torque = [decode_frame(f).signals for f in encode_command(
        DbwCommand(brake=PedalCommand(CmdType.TORQUE, 812.4)), True, COUNTS).frames]
    assert brake_from_signals(torque[0]) == PedalCommand(CmdType.TORQUE, 812.0)


def test_reports_decode_from_hand_made_bytes():
    # SPEED 29.27 km/h = 2927 = 0x0B6F at bits 32–47; ANGLE −12.3° = −123 = 0xFF85; ENABLED and TMOUT bits
    d = decode_frame(_frame(0x065, [0x85, 0xFF, 0, 0, 0x6F, 0x0B, 0, 0x81]))
    assert d.name == "SteeringReport"
    assert d.signals["SPEED"] == pytest.approx(29.27) and d.signals["ANGLE"] == pytest.approx(-12.3)
    assert d.signals["ENABLED"] == 1 and d.signals["TMOUT"] == 1 and d.signals["OVERRIDE"] == 0
    w = decode_frame(_frame(0x06A, [0x10, 0x27, 0xF0, 0xD8, 0, 0x80, 1, 0]))
    assert w.signals["FL"] == pytest.approx(100.0) and w.signals["FR"] == pytest.approx(-100.0)
    assert w.signals["RL"] == pytest.approx(-327.68) and w.signals["RR"] == pytest.approx(0.01)
    enc = encode_message("BrakeReport", {"PI": 0.2, "ENABLED": 1, "OVERRIDE": 1, "WDCSRC": 6})
    assert bytes(enc.data) == bytes([0x33, 0x33, 0, 0, 0, 0, 0x60, 0x03])


@pytest.mark.parametrize("fid, data, kind", [
    (0x060, [0] * 7, "dlc"),
    (0x065, [0] * 4, "dlc"),
    (0x123, [0] * 8, "unknown_id"),
    (0x060, [0, 0, 0x50, 1, 0, 0, 0, 0], "out_of_range"),       # CMD_TYPE 5 is not in the table
    (0x060, [0xFF, 0xFF, 0x30, 1, 0, 0, 0, 0], "out_of_range"),  # 65535 N·m > 3412
    (0x062, [0, 0, 0x30, 1, 0, 0, 0, 0], "out_of_range"),       # throttle CMD_TYPE 3
    (0x064, [0xFF, 0x7F, 0, 1, 0, 0, 0, 0], "out_of_range"),    # 3276.7° > 550°
    (0x066, [0x07], "out_of_range"),                            # GCMD 7
])
def test_malformed_frames_are_typed_errors(fid, data, kind):
    with pytest.raises(CanFrameError) as exc:
        decode_frame(_frame(fid, data))
    assert exc.value.kind == kind


def test_unsupported_modes_on_the_hybrid_are_refused():
    decel = decode_frame(_frame(0x060, [0xB8, 0x0B, 0x60, 1, 0, 0, 0, 0])).signals  # DECEL 3.0 m/s²
    with pytest.raises(CanFrameError, match="DECEL"):
        brake_from_signals(decel)
    torque_mode = decode_frame(_frame(0x064, [0, 0, 0x80, 0, 0, 0, 0, 0])).signals
    with pytest.raises(CanFrameError, match="torque mode"):
        steering_from_signals(torque_mode)
