import math

import numpy as np
import pytest

from controllers.dbw import (
    BRAKE_PEDAL_TABLE,
    BRAKE_TORQUE_TABLE_NM,
    CmdType,
    DbwCommand,
    DbwInputError,
    PedalCommand,
    brake_pedal_from_torque,
    brake_torque_from_pedal,
    brake_torque_request_nm,
    throttle_fraction_from_pedal,
    throttle_fraction_request,
    throttle_pedal_from_fraction,
)


def test_brake_table_points_and_clamping():
    for p, t in zip(BRAKE_PEDAL_TABLE, BRAKE_TORQUE_TABLE_NM):
        assert brake_torque_from_pedal(p) == pytest.approx(t)
    assert brake_torque_from_pedal(0.0) == 0.0
    assert brake_torque_from_pedal(0.9) == 3412.0
    assert brake_torque_from_pedal(0.2095) == pytest.approx(108 + (519 - 108) * 0.5)


@pytest.mark.parametrize("torque", [1.0, 4.0, 50.0, 300.0, 519.5, 700.0, 1832.0, 2000.0, 3000.0, 3412.0])
def test_pedal_inverse_round_trips(torque):
    assert brake_torque_from_pedal(brake_pedal_from_torque(torque)) == pytest.approx(torque, abs=1e-6)


def test_pedal_inverse_ends():
    assert brake_pedal_from_torque(0.0) == pytest.approx(0.175)
    assert brake_pedal_from_torque(1e5) == pytest.approx(0.326)


def test_throttle_tables():
    assert throttle_fraction_from_pedal(0.15) == 0.0
    assert throttle_fraction_from_pedal(0.8) == 1.0
    assert throttle_fraction_from_pedal(0.483) == pytest.approx(0.02 + 0.98 * (0.483 - 0.166) / (0.8 - 0.166))
    for f in (0.0, 0.01, 0.3, 1.0):
        assert throttle_fraction_from_pedal(throttle_pedal_from_fraction(f)) == pytest.approx(f)


def test_command_types_give_torque():
    assert brake_torque_request_nm(PedalCommand()) == 0.0
    assert brake_torque_request_nm(PedalCommand(CmdType.TORQUE, 1200.0)) == 1200.0
    assert brake_torque_request_nm(PedalCommand(CmdType.PEDAL, 0.283)) == pytest.approx(1832.0)
    assert brake_torque_request_nm(PedalCommand(CmdType.PERCENT, 0.5)) == pytest.approx(1706.0)
    assert throttle_fraction_request(PedalCommand(CmdType.PERCENT, 0.25)) == 0.25


@pytest.mark.parametrize("kind,value", [(CmdType.TORQUE, 3413.0), (CmdType.TORQUE, -1.0), (CmdType.PEDAL, 1.5),
                                        (CmdType.PERCENT, math.nan), (CmdType.PEDAL, math.inf)])
def test_bad_commands_name_the_field_and_range(kind, value):
    with pytest.raises(DbwInputError, match=r"value .*allowed range"):
        PedalCommand(kind, value)


def test_throttle_torque_and_steering_limits_rejected():
    with pytest.raises(DbwInputError, match="throttle"):
        DbwCommand(throttle=PedalCommand(CmdType.TORQUE, 10.0))
    with pytest.raises(DbwInputError, match="steering_wheel_angle_rad"):
        DbwCommand(steering_wheel_angle_rad=12.0)
    assert np.isfinite(DbwCommand(steering_wheel_angle_rad=-9.6).steering_wheel_angle_rad)


def _init_matches_fields(cls) -> bool:
    import dataclasses
    import inspect
    params = [(p.name, p.default) for p in list(inspect.signature(cls.__init__).parameters.values())[1:]]
    fields = [(f.name, inspect.Parameter.empty if f.default is dataclasses.MISSING else f.default)
              for f in dataclasses.fields(cls)]
    return params == fields


def test_hand_written_inits_take_the_fields_in_order_with_their_defaults_and_still_validate():
    import dataclasses
    import pickle
    for cls in (PedalCommand, DbwCommand):
        assert _init_matches_fields(cls), cls
    cmd = DbwCommand(brake=PedalCommand(CmdType.PEDAL, 0.2), steering_wheel_angle_rad=0.5)
    assert cmd == pickle.loads(pickle.dumps(cmd)) and hash(cmd) == hash(dataclasses.replace(cmd))
    assert DbwCommand() == DbwCommand(PedalCommand(), PedalCommand(), 0.0, 0.0, True)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cmd.enable = False
    with pytest.raises(DbwInputError, match="steering_wheel_angle_rad"):
        dataclasses.replace(cmd, steering_wheel_angle_rad=12.0)
