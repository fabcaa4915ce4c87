import math

import numpy as np
import pytest

from controllers.bicycle import (BicycleParams, sideslip_velocity_for_yaw_rate, state_space, steady_state,
                                 steer_for_yaw_rate, yaw_rate_gain)
from controllers.lateral import LateralConfig, LateralController, LateralMeasurement, predict_measurement
from controllers.lateral_analysis import closed_loop_matrix, controller_gains, poles_at, step_response

MKZ = BicycleParams(mass_kg=1725.0, yaw_inertia_kg_m2=3000.0, lf_m=1.2254, lr_m=1.6244,
                    cf_n_per_rad=179_582.0, cr_n_per_rad=139_539.0)


def test_state_space_matches_the_paper_equations():
    v = 12.0
    a, b = state_space(MKZ, v)
    m, iz, lf, lr, cf, cr = 1725.0, 3000.0, 1.2254, 1.6244, 179_582.0, 139_539.0
    assert a[0, 0] == pytest.approx(-(cf + cr) / (m * v))
    assert a[0, 1] == pytest.approx((cr * lr - cf * lf) / (m * v) - v)
    assert a[1, 0] == pytest.approx((cr * lr - cf * lf) / (iz * v))
    assert a[1, 1] == pytest.approx(-(cf * lf ** 2 + cr * lr ** 2) / (iz * v))
    assert b == pytest.approx([cf / m, cf * lf / iz])


@pytest.mark.parametrize("v", [5.0, 15.0, 30.0])
def test_steady_state_gain_and_its_inverse(v):
    _, r = steady_state(MKZ, v, 0.01)
    assert r / 0.01 == pytest.approx(yaw_rate_gain(MKZ, v), rel=1e-9)
    assert steer_for_yaw_rate(MKZ, v, r) == pytest.approx(0.01, rel=1e-9)
    vy, _ = steady_state(MKZ, v, 0.01)
    assert sideslip_velocity_for_yaw_rate(MKZ, v, r) == pytest.approx(vy, rel=1e-6)


def test_understeer_gradient_sign_follows_the_axle_balance():
    assert MKZ.understeer_gradient_rad_s2_per_m > 0          # rear relatively stiffer: understeer
    over = BicycleParams(1725.0, 3000.0, 1.2254, 1.6244, 179_582.0, 80_000.0)
    assert over.understeer_gradient_rad_s2_per_m < 0
    assert over.characteristic_speed_mps == math.inf


def test_bad_parameters_name_the_field():
    with pytest.raises(ValueError, match="lf_m"):
        BicycleParams(1725.0, 3000.0, -1.0, 1.6, 1e5, 1e5)
    with pytest.raises(ValueError, match="speed_mps"):
        state_space(MKZ, 0.5)
    with pytest.raises(ValueError, match="kp"):
        LateralConfig(vehicle=MKZ, kp=-1.0)
    with pytest.raises(ValueError, match="max_steering_wheel_rate_rad_s"):
        LateralConfig(vehicle=MKZ, max_steering_wheel_rate_rad_s=20.0)


def test_law_on_a_hand_computed_case():
    cfg = LateralConfig(vehicle=MKZ, kp=0.1, kd=0.2, k_r=0.3, schedule=False, feedforward=False,
                        sideslip_compensation=False, max_steering_wheel_rate_rad_s=8.7)
    ctl = LateralController(cfg)
    out = ctl.update(LateralMeasurement(offset_m=-0.2, heading_rad=0.01), speed_mps=10.0, yaw_rate_rad_s=0.005)
    r_ref = 0.1 * 0.2 + 0.2 * -(10.0 * math.sin(0.01))
    assert out.reference_yaw_rate_rad_s == pytest.approx(r_ref)
    assert out.road_wheel_angle_rad == pytest.approx(0.3 * (r_ref - 0.005))
    assert out.steering_wheel_angle_rad == pytest.approx(14.8 * out.road_wheel_angle_rad)
    assert out.lateral_error_m == pytest.approx(0.2)


def test_feedforward_holds_a_curve_with_zero_error():
    cfg = LateralConfig(vehicle=MKZ)
    ctl = LateralController(cfg)
    v, k = 15.0, 1.0 / 150.0
    r = v * k
    vy = sideslip_velocity_for_yaw_rate(MKZ, v, r)
    ctl.reset(road_wheel_angle_rad=steer_for_yaw_rate(MKZ, v, r))     # already in the turn (rate limit)
    # in the steady turn the body heading relative to the lane is −v_y/v (sideslip)
    out = ctl.update(LateralMeasurement(0.0, -math.asin(vy / v), k), v, r)
    assert out.reference_yaw_rate_rad_s == pytest.approx(r, rel=1e-6)
    assert out.road_wheel_angle_rad == pytest.approx(steer_for_yaw_rate(MKZ, v, r), rel=1e-6)


def test_limits_angle_rate_and_lateral_accel():
    cfg = LateralConfig(vehicle=MKZ, max_steering_wheel_rate_rad_s=2.0, max_lateral_accel_mps2=3.0)
    ctl = LateralController(cfg)
    out = ctl.update(LateralMeasurement(-5.0, 0.0), 10.0, 0.0)
    assert out.saturated
    assert abs(out.reference_yaw_rate_rad_s) <= 3.0 / 10.0 + 1e-12
    assert out.steering_wheel_rate_rad_s == pytest.approx(2.0)
    for _ in range(500):
        out = ctl.update(LateralMeasurement(-50.0, 0.0), 2.0, -1.0)
    assert abs(out.steering_wheel_angle_rad) <= 8.2 + 1e-9
    assert abs(out.road_wheel_angle_rad) <= 0.6


def test_scheduled_gains_scale_with_inverse_speed():
    cfg = LateralConfig(vehicle=MKZ, kp=0.12, kd=0.15, reference_speed_mps=15.0)
    assert cfg.gains_at(30.0) == pytest.approx((0.06, 0.075))
    assert LateralConfig(vehicle=MKZ, schedule=False).gains_at(30.0) == pytest.approx((0.13, 0.16))


def test_prediction_moves_the_measurement_to_now():
    m = LateralMeasurement(0.1, 0.02, 0.0, stamp_s=1.0)
    p = predict_measurement(m, 0.1, 10.0, 0.0)
    assert p.offset_m == pytest.approx(0.1 + 10.0 * math.sin(0.02) * 0.1)
    assert p.stamp_s == pytest.approx(1.1)
    ctl = LateralController(LateralConfig(vehicle=MKZ))
    now = ctl.update(m, 10.0, 0.0, time_s=1.1)
    ctl.reset()
    ahead = ctl.update(p, 10.0, 0.0, time_s=1.1)
    assert now.road_wheel_angle_rad == pytest.approx(ahead.road_wheel_angle_rad)


def test_closed_loop_matrix_matches_the_controller_law():
    cfg = LateralConfig(vehicle=MKZ)
    v = 15.0
    f = controller_gains(cfg, v)
    ctl = LateralController(LateralConfig(vehicle=MKZ, max_steering_wheel_rate_rad_s=8.7, max_lateral_accel_mps2=12))
    y, psi, r = 0.05, 0.002, 0.001
    out = ctl.update(LateralMeasurement(y, psi), v, r)
    assert f @ [y, psi, r] == pytest.approx(out.road_wheel_angle_rad, rel=1e-4)
    m, names = closed_loop_matrix(cfg, v, steer_lag_s=0.05, delay_s=0.1)
    assert names == ("y", "psi", "v_y", "r", "delta", "y_delay", "psi_delay")
    assert m.shape == (7, 7)


def test_default_controller_is_stable_from_5_to_30_mps_with_lag_and_delay():
    cfg = LateralConfig(vehicle=MKZ)
    for v in np.arange(5.0, 30.5, 2.5):
        for lag, delay in ((0.0, 0.0), (0.05, 0.143)):
            s = poles_at(cfg, v, lag, delay)
            assert s.stable, (v, lag, delay, s.poles)
            assert s.min_damping > 0.3


def test_stability_analysis_can_fail():
    # no feedforward, a high inner gain and a long delay: the yaw loop goes unstable at speed
    cfg = LateralConfig(vehicle=MKZ, k_r=3.0, feedforward=False, schedule=False, kp=1.0, kd=1.0)
    assert not poles_at(cfg, 30.0, 0.05, 0.3).stable


def test_linear_step_response_meets_the_lane_change_targets():
    cfg = LateralConfig(vehicle=MKZ)
    for v in (10.0, 15.0, 20.0):
        t, y = step_response(cfg, v, 3.5, 10.0, 0.005)
        assert y[0] == pytest.approx(0.0)
        assert y.max() - 3.5 <= 0.3
        outside = np.nonzero(np.abs(y - 3.5) > 0.1)[0]
        assert t[outside[-1] + 1] <= 5.0
