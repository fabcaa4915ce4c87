import math
from dataclasses import dataclass

import numpy as np
import pytest

from perception.lanes.filter import LaneFilterConfig, LaneKalman, transition


@dataclass
class Obs:
    """Stand-in for a LaneObservation (the fields the filter reads)."""

    offset_m: float
    heading_rad: float
    curvature_1pm: float
    offset_std_m: float = 0.05
    heading_std_rad: float = 0.01
    curvature_std_1pm: float = 1e-3
    valid: bool = True
    left_valid: bool = True
    right_valid: bool = True
    lane_width_m: float = 3.6


def test_prediction_kinematics():
    # heading 0.02 rad at 10 m/s on a straight lane: drifts left 0.2 m/s
    f, b = transition(0.5, 10.0, 0.0)
    x = f @ np.array([0.0, 0.02, 0.0]) + b
    assert x == pytest.approx([0.1, 0.02, 0.0])
    # following a left curve exactly (yaw rate = v·κ): nothing changes
    k = 1.0 / 150.0
    f, b = transition(0.5, 10.0, 10.0 * k)
    assert f @ np.array([0.2, 0.0, k]) + b == pytest.approx([0.2, 0.0, k])
    # not turning on a left curve: the lane turns away → heading right of it, drifting right of centre
    f, b = transition(1.0, 10.0, 0.0)
    x = f @ np.array([0.0, 0.0, k]) + b
    assert x == pytest.approx([-0.5 * 100.0 * k, -10.0 * k, k])


def test_predict_moves_the_state_and_grows_the_covariance():
    kf = LaneKalman()
    kf.predict(0.0, 10.0, 0.0)
    kf.update(Obs(0.0, 0.02, 0.0))
    p0 = kf.P.copy()
    kf.predict(0.5, 10.0, 0.0)
    est = kf.estimate()
    assert est.stamp_s == 0.5
    assert est.offset_m == pytest.approx(0.1)
    assert np.all(np.diag(kf.P) > np.diag(p0))


def test_converges_on_a_moving_truth():
    rng = np.random.default_rng(3)
    kf = LaneKalman()
    v, k, dt = 12.0, 1.0 / 300.0, 1.0 / 15.0
    truth = np.array([0.4, -0.01, k])
    errs = []
    for i in range(60):
        t = i * dt
        yaw_rate = v * k + 0.02 * math.sin(t)  # the car weaves a little
        if i:
            f, b = transition(dt, v, yaw_rate)
            truth = f @ truth + b
        z = truth + rng.normal(0, [0.05, 0.01, 1e-3])
        est = kf.step(Obs(*z), t, v, yaw_rate)
        errs.append((est.offset_m - truth[0], est.heading_rad - truth[1]))
    e = np.array(errs[30:])
    assert est.valid and est.accepted
    assert np.sqrt(np.mean(e[:, 0] ** 2)) < 0.03  # better than one 0.05 m observation
    assert np.sqrt(np.mean(e[:, 1] ** 2)) < 0.006
    assert est.offset_std_m < 0.05 and est.heading_std_rad < 0.01
    assert est.curvature_1pm == pytest.approx(k, abs=1e-3)


def test_gate_rejects_an_outlier_then_restarts_after_a_lane_change():
    kf = LaneKalman(LaneFilterConfig(reset_after_rejections=3))
    for i in range(10):
        kf.step(Obs(0.2, 0.0, 0.0), 0.1 * i, 0.0, 0.0)
    est = kf.step(Obs(1.8, 0.0, 0.0), 1.0, 0.0, 0.0)  # one wild frame
    assert not est.accepted and est.offset_m == pytest.approx(0.2, abs=0.01)
    # the car moved into the next lane: the offset jumps by a lane width and stays there
    for i in range(2):
        assert not kf.step(Obs(0.2 - 3.6, 0.0, 0.0), 1.1 + 0.1 * i, 0.0, 0.0).accepted
    est = kf.step(Obs(0.2 - 3.6, 0.0, 0.0), 1.3, 0.0, 0.0)  # 4th rejection in a row → restart
    assert est.accepted and est.offset_m == pytest.approx(-3.4)


def test_invalid_observations_are_skipped_and_the_estimate_times_out():
    kf = LaneKalman(LaneFilterConfig(max_coast_s=0.5))
    assert not kf.estimate().valid
    assert not kf.step(Obs(0.1, 0.0, 0.0, valid=False), 0.0, 5.0, 0.0).valid  # never started
    assert not kf.initialised
    kf.step(Obs(0.1, 0.0, 0.0), 0.1, 5.0, 0.0)
    est = kf.step(Obs(math.nan, 0.0, 0.0, valid=False), 0.4, 5.0, 0.0)
    assert est.valid and not est.accepted
    assert not kf.step(None, 0.7, 5.0, 0.0).valid


def test_width_is_smoothed_from_two_boundary_frames_only():
    kf = LaneKalman(LaneFilterConfig(width_smoothing=0.5))
    kf.step(Obs(0.0, 0.0, 0.0, lane_width_m=3.4), 0.0, 0.0, 0.0)
    assert kf.estimate().lane_width_m == pytest.approx(3.5)
    kf.step(Obs(0.0, 0.0, 0.0, lane_width_m=3.0, left_valid=False), 0.1, 0.0, 0.0)
    assert kf.estimate().lane_width_m == pytest.approx(3.5)


@pytest.mark.parametrize("field,value", [("gate_chi2", 0.0), ("max_coast_s", -1.0), ("width_smoothing", 1.5),
                                         ("reset_after_rejections", 0), ("yaw_rate_noise_rad_s", math.inf),
                                         ("initial_std", (0.1, 0.0, 0.01))])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        LaneFilterConfig(**{field: value})
