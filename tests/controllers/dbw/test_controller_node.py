"""The braking test's controller (speed-holding driver, then the nested PD brake) and the odometry range."""
from types import SimpleNamespace

import pytest

from controllers.common import GRAVITY_MPS2
from controllers.dbw import CmdType
from controllers.dbw.controller_node import BrakeTestController, OdometryRange, speed_hold_feedforward
from controllers.longitudinal import RangeMeasurement

CFG = SimpleNamespace(speed_mps=8.0, kp=0.8, kd=0.1, k=10_000.0, stop_distance_m=5.0, derivative="ego_speed",
                      ideal=False, control_period_s=0.02)


def test_the_driver_holds_the_speed_until_the_first_brake_then_lets_go_for_good():
    node = BrakeTestController(CFG, 0.33, feedforward_fraction=0.1)
    far = node.update(0.0, 7.5, RangeMeasurement(60.0, 0.0))
    assert far.throttle.cmd_type == CmdType.PEDAL and far.throttle.value > 0.0   # below the test speed
    assert far.brake.value == 0.0 and node.onset_s is None and node.driver.active
    near = node.update(0.02, 8.0, RangeMeasurement(10.0, 0.02))
    assert near.brake.value > 0.0 and node.onset_s == 0.02 and not node.driver.active
    assert node.last.braking and node.last.force_n < 0.0
    again = node.update(0.04, 8.0, RangeMeasurement(60.0, 0.04))        # the range jumps back: no throttle
    assert node.onset_s == 0.02 and not node.driver.active
    assert again.throttle.value == 0.0


def test_no_range_yet_is_no_brake_and_the_steering_angle_passes_through():
    node = BrakeTestController(CFG, 0.33)
    cmd = node.update(0.0, 8.0, None, steering_wheel_angle_rad=0.25)
    assert cmd.brake.value == 0.0 and node.onset_s is None
    assert cmd.steering_wheel_angle_rad == 0.25
    assert node.update(0.02, 8.0, None).steering_wheel_angle_rad == 0.0


def test_ideal_scenario_brakes_with_torque_commands():
    node = BrakeTestController(SimpleNamespace(**{**vars(CFG), "ideal": True}), 0.33)
    assert node.update(0.0, 8.0, RangeMeasurement(10.0, 0.0)).brake.cmd_type == CmdType.TORQUE


def test_feedforward_balances_drag_and_rolling_resistance():
    ff = speed_hold_feedforward(10.0, 1800.0, 0.33, 0.4, 0.012, 3000.0)
    assert ff == pytest.approx((0.4 * 100.0 + 0.012 * 1800.0 * GRAVITY_MPS2) * 0.33 / 3000.0)
    assert speed_hold_feedforward(10.0, 1800.0, 0.33, 0.4, 0.012, 3000.0, ideal=True) == 0.0


def test_odometry_range_integrates_the_speed_trapezoidally():
    odo = OdometryRange(30.0)
    assert odo.update(0.0, float("nan")) is None
    assert odo.update(0.0, 8.0).distance_m == 30.0
    m = odo.update(0.5, 6.0)
    assert m.distance_m == pytest.approx(30.0 - 0.5 * (8.0 + 6.0) * 0.5) and m.stamp_s == 0.5
    with pytest.raises(ValueError, match="start_distance_m"):
        OdometryRange(-1.0)
