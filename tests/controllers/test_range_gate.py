"""The braking range from a perception result through the path-conflict predictor (controllers/range_gate.py)."""
import math

import pytest

from controllers.aeb import PathConflictPredictor
from controllers.range_gate import aeb_config_for_corridor, conflict_range, nearest_in_path_range, pedestrian_estimates
from perception.pipeline import FrameResult
from perception.tracking.tracker import Detection, EgoPose, PedestrianTracker

MOUNT = (0.30, -1.40)


def _track(lon, lat, vx=0.0, vy=0.0, var_pos=0.04, var_vel=0.01):
    from perception.tracking.tracker import TrackEstimate
    return TrackEstimate(0, 0.0, lon, lat, math.hypot(lon, lat), vx - 8.0, vx - 8.0, 0.04, 0.1, 0.04, 0.1,
                         vx, vy, var_pos, var_vel)


def _predictor(corridor=2.5):
    return PathConflictPredictor(aeb_config_for_corridor(0.932, corridor, 2.4249, *MOUNT))


def _range(tracks, speed=8.0):
    res = FrameResult(0.0, [], tracks, {})
    return conflict_range(res, 0.0, *MOUNT, _predictor(), speed, 0.0, None, True)


def test_standing_track_in_line_with_the_mount_gives_the_old_gates_range():
    tr = _track(20.0, -1.4)
    res = FrameResult(0.0, [], [tr], {})
    old = nearest_in_path_range(res, 0.0, MOUNT[0], 2.5, True)
    new = _range([tr])
    assert new.distance_m == pytest.approx(old.distance_m) == pytest.approx(19.7)
    assert new.range_rate_mps == old.range_rate_mps and new.variance_m2 == old.variance_m2


def test_track_that_walks_out_of_the_path_is_ignored_but_one_walking_in_is_not():
    assert _range([_track(28.0, -1.0, vy=-1.5)]) is None     # out past the right edge (−2.5 m) before the car
    assert _range([_track(20.0, 4.0, vy=-1.5)]).distance_m == pytest.approx(19.7)  # into the path from the left
    assert nearest_in_path_range(FrameResult(0.0, [], [_track(20.0, 4.0, vy=-1.5)], {}), 0.0, 0.3, 2.5, True) is None


def test_estimates_are_in_the_mount_frame():
    (est,), (src,) = pedestrian_estimates(FrameResult(0.0, [], [_track(20.0, -1.4, 0.5, 1.0)], {}), *MOUNT, True)
    assert (est.x_m, est.y_m, est.vx_mps, est.vy_mps) == pytest.approx((19.7, 0.0, 0.5, 1.0))
    assert est.var_pos_m2 == 0.04 and est.var_vel_m2s2 == 0.01 and src.lateral_m == -1.4


def test_tracker_reports_ground_velocity_in_the_car_frame():
    """A pedestrian crossing right-to-left at 1.5 m/s, seen from a car at 8 m/s heading +90° in the odometry
    frame: over ground it moves along the car's +y."""
    trk = PedestrianTracker()
    cov = ((0.01, 0.0), (0.0, 0.01))
    for k in range(16):
        t = k / 15.0
        ego = EgoPose(0.0, 8.0 * t, math.pi / 2, 8.0)                  # driving along world +y
        ped_world = (-(-2.0 + 1.5 * t), 25.0)                         # car-frame y = −2 + 1.5 t
        dx, dy = ped_world[0] - ego.x_m, ped_world[1] - ego.y_m
        lon, lat = dy, -dx
        out = trk.update(t, ego, [Detection(lon, lat, cov)])
    (tr,) = out
    assert tr.velocity_y_mps == pytest.approx(1.5, abs=0.15)
    assert tr.velocity_x_mps == pytest.approx(0.0, abs=0.15)
    assert 0.0 < tr.var_position_m2 < 0.05 and tr.var_velocity_m2s2 > 0.0
