import numpy as np
import pytest

from controllers.dbw import CmdType, brake_torque_from_pedal
from controllers.longitudinal import (
    LongitudinalConfig,
    LongitudinalPD,
    RangeMeasurement,
    closed_loop_tf,
)


def test_no_brake_when_far_and_brake_when_close():
    ctl = LongitudinalPD()
    far = ctl.update(RangeMeasurement(40.0, 0.0), ego_speed_mps=8.13)
    assert not far.braking and far.command.brake.cmd_type == CmdType.NONE
    near = ctl.update(RangeMeasurement(12.0, 0.02), ego_speed_mps=8.13)
    # r_v = 0.8·7 − 0.1·8.13 = 4.787; u = 10000·(4.787 − 8.13) = −33430 N → torque capped at 3412
    assert near.reference_speed_mps == pytest.approx(0.8 * 7.0 - 0.1 * 8.13)
    assert near.force_n == pytest.approx(10_000 * (0.8 * 7.0 - 0.1 * 8.13 - 8.13))
    assert near.braking and near.brake_torque_nm == pytest.approx(3412.0)
    assert near.command.brake.cmd_type == CmdType.PEDAL


def test_force_to_torque_to_pedal():
    ctl = LongitudinalPD()
    out = ctl.update(RangeMeasurement(15.0, 0.0), ego_speed_mps=7.4)
    expected_force = 10_000 * (0.8 * 10.0 - 0.1 * 7.4 - 7.4)  # −1400 N
    assert out.force_n == pytest.approx(expected_force)
    assert out.brake_torque_nm == pytest.approx(-expected_force * 0.33)
    assert brake_torque_from_pedal(out.command.brake.value) == pytest.approx(out.brake_torque_nm)


def test_no_measurement_no_brake_and_standstill_hold():
    ctl = LongitudinalPD()
    assert not ctl.update(None, ego_speed_mps=5.0).braking
    ctl.update(RangeMeasurement(6.0, 0.0), ego_speed_mps=3.0)
    held = ctl.update(RangeMeasurement(5.0, 0.1), ego_speed_mps=0.0)
    assert held.brake_torque_nm >= 530.0


def test_distance_rate_derivative_uses_filtered_difference():
    ctl = LongitudinalPD(LongitudinalConfig(derivative="distance_rate", distance_rate_tau_s=1e-9))
    ctl.update(RangeMeasurement(20.0, 0.0), ego_speed_mps=5.0)
    out = ctl.update(RangeMeasurement(19.0, 0.1), ego_speed_mps=5.0)  # 10 m/s closing
    assert out.reference_speed_mps == pytest.approx(0.8 * 14.0 + 0.1 * (-10.0), rel=1e-6)


def test_throttle_only_when_not_brake_only():
    ctl = LongitudinalPD(LongitudinalConfig(brake_only=False))
    out = ctl.update(RangeMeasurement(40.0, 0.0), ego_speed_mps=2.0)
    assert out.command.throttle.cmd_type == CmdType.PERCENT and out.command.throttle.value > 0
    assert LongitudinalPD().update(RangeMeasurement(40.0, 0.0), 2.0).command.throttle.cmd_type == CmdType.NONE


@pytest.mark.parametrize("kwargs,match", [({"kp": -1.0}, "kp"), ({"k": 0.0}, "k="), ({"kd": float("nan")}, "kd"),
                                          ({"derivative": "x"}, "derivative"), ({"output": "volts"}, "output")])
def test_bad_config_names_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LongitudinalConfig(**kwargs)


def test_closed_loop_is_the_derived_one_not_the_printed_one():
    num, den = closed_loop_tf(0.8, 0.1, 10_000.0, 1725.0)
    assert den == [1725.0, 11_000.0, 8_000.0]
    assert num == [1_000.0, 8_000.0]
    printed = [1725.0, 10_000.0 * 0.1, 10_000.0 + 10_000.0 * 0.8]
    assert not np.allclose(np.roots(den), np.roots(printed))
    assert np.all(np.real(np.roots(den)) < 0)


def test_tracked_range_is_predicted_forward_with_its_rate_and_raw_range_is_held():
    from controllers.longitudinal import LongitudinalConfig, LongitudinalPD, RangeMeasurement
    tracked = RangeMeasurement(12.0, stamp_s=1.0, variance_m2=0.01, range_rate_mps=-8.0)
    raw = RangeMeasurement(12.0, stamp_s=1.0, variance_m2=0.01)
    at_frame = LongitudinalPD().update(tracked, 8.0, time_s=1.0).error_m
    later = LongitudinalPD().update(tracked, 8.0, time_s=1.1).error_m
    assert later == pytest.approx(at_frame - 0.8)
    assert LongitudinalPD().update(raw, 8.0, time_s=1.1).error_m == pytest.approx(at_frame)
    off = LongitudinalPD(LongitudinalConfig(predict_with_rate=False))
    assert off.update(tracked, 8.0, time_s=1.1).error_m == pytest.approx(at_frame)


def test_hand_written_inits_take_the_fields_in_order_with_their_defaults():
    import dataclasses
    import inspect

    from controllers.longitudinal import LongitudinalOutput
    for cls in (RangeMeasurement, LongitudinalOutput):
        params = [(p.name, p.default) for p in list(inspect.signature(cls.__init__).parameters.values())[1:]]
        fields = [(f.name, inspect.Parameter.empty if f.default is dataclasses.MISSING else f.default)
                  for f in dataclasses.fields(cls)]
        assert params == fields, cls
    m = RangeMeasurement(3.0, 1.0)
    assert (m.variance_m2, m.range_rate_mps) == (None, None) and m == RangeMeasurement(3.0, 1.0, None, None)
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.distance_m = 2.0
