"""The AEB decision layer for moving pedestrians (controllers/aeb.py)."""
import math

import pytest

from controllers.aeb import AebConfig, Conflict, PathConflictPredictor, PedestrianEstimate, path_coordinates

HALF_M = 0.932
CFG = AebConfig(car_half_width_m=HALF_M, margin_m=0.3, horizon_s=4.0, n_sigma=2.0, front_from_mount_m=2.1,
                centre_y_from_mount_m=0.0, dt_s=0.05)


def _ped(x, y, vx=0.0, vy=0.0, **kw):
    return PedestrianEstimate(x, y, vx, vy, **kw)


def _nearest(peds, speed=8.0, yaw_rate=0.0, curvature=None, cfg=CFG):
    return PathConflictPredictor(cfg).nearest(peds, speed, yaw_rate, curvature)


def test_standing_pedestrian_ahead_conflicts_at_its_range():
    c = _nearest([_ped(25.0, 0.2)])
    assert isinstance(c, Conflict)
    assert c.distance_m == pytest.approx(25.0)
    assert c.time_s == 0.0 and c.index == 0 and c.lateral_m == pytest.approx(0.2)


def test_standing_pedestrian_stays_a_conflict_for_a_stopped_car():
    """The car never gets there within the horizon, but the pedestrian has not cleared the path."""
    assert _nearest([_ped(8.0, 0.0)], speed=0.0).distance_m == pytest.approx(8.0)


def test_centre_line_offset_of_the_mount():
    """The Lincoln's mount sits 1.40 m right of the centre line: a pedestrian in line with the mount is
    1.40 m from the course, outside a 1.232 m path and inside a 2.5 m one."""
    cfg = AebConfig(car_half_width_m=HALF_M, centre_y_from_mount_m=1.40)
    assert _nearest([_ped(20.0, 0.0)], cfg=cfg) is None
    wide = AebConfig(car_half_width_m=HALF_M, margin_m=2.5 - HALF_M, centre_y_from_mount_m=1.40)
    assert _nearest([_ped(20.0, 0.0)], cfg=wide).lateral_m == pytest.approx(-1.40)


def test_pedestrian_crossing_into_the_path_conflicts_at_the_crossing_point():
    """From 3 m right at 1.5 m/s: enters the 1.232 m path after ≈ 1.18 s; the car (8 m/s) gets to 20 m after
    ≈ 2.24 s, when the pedestrian is 0.36 m left of the centre line."""
    c = _nearest([_ped(20.0, -3.0, vy=1.5)])
    assert c is not None
    assert c.distance_m == pytest.approx(20.0)
    assert c.time_s == pytest.approx((3.0 - (HALF_M + 0.3)) / 1.5, abs=0.05)
    assert -HALF_M - 0.3 <= c.lateral_m <= -HALF_M - 0.3 + 0.1


def test_pedestrian_who_clears_the_path_first_is_silent():
    """In the path now, but 1.5 m/s takes it past the far edge (1.232 m) in 1.5 s; the car gets to 30 m
    after ≈ 3.5 s."""
    assert _nearest([_ped(30.0, -1.0, vy=1.5)]) is None
    # the same pedestrian walking twice as slowly is still in the path when the car arrives
    assert _nearest([_ped(30.0, -1.0, vy=0.5)]) is not None


def test_crossing_pedestrian_past_the_far_edge_is_silent():
    assert _nearest([_ped(15.0, 1.5, vy=1.4)]) is None


def test_walking_along_the_kerb_outside_the_margin_is_silent():
    peds = [_ped(10.0, 1.4, vx=1.2), _ped(20.0, -1.5, vx=-1.2)]
    assert _nearest(peds) is None


def test_pedestrians_behind_the_car_or_beside_its_front_are_silent():
    assert _nearest([_ped(-5.0, 0.0), _ped(-5.0, 0.0, vx=3.0), _ped(1.0, 0.0)]) is None


def test_nearest_conflict_wins_and_index_names_it():
    c = _nearest([_ped(30.0, 0.0), _ped(18.0, 0.5), _ped(25.0, 0.1)])
    assert c.index == 1 and c.distance_m == pytest.approx(18.0)


@pytest.mark.parametrize("how", ["yaw_rate", "curvature"])
def test_on_a_curve_the_conflict_follows_the_arc(how):
    """R = 50 m to the left at 10 m/s: a pedestrian 30 m straight ahead is 9.4 m right of the arc."""
    radius, speed = 50.0, 10.0
    kw = {"yaw_rate": speed / radius} if how == "yaw_rate" else {"curvature": 1.0 / radius}
    s = 30.0
    on_arc = _ped(radius * math.sin(s / radius), radius * (1.0 - math.cos(s / radius)))
    straight_ahead = _ped(30.0, 0.0)
    assert _nearest([straight_ahead], speed=speed, **kw) is None
    c = _nearest([straight_ahead, on_arc], speed=speed, **kw)
    assert c.index == 1
    assert c.distance_m == pytest.approx(s, abs=1e-6)  # arc length, not the chord (29.6 m)
    assert c.lateral_m == pytest.approx(0.0, abs=1e-9)
    # and the same pedestrian on the arc is no conflict for a car going straight
    assert _nearest([on_arc], speed=speed) is None


def test_lane_curvature_overrides_the_yaw_rate():
    radius = -60.0  # turning right
    s = 25.0
    on_arc = _ped(abs(radius) * math.sin(s / abs(radius)), -abs(radius) * (1.0 - math.cos(s / abs(radius))))
    assert _nearest([on_arc], yaw_rate=0.0, curvature=1.0 / radius).distance_m == pytest.approx(s)
    assert _nearest([on_arc], yaw_rate=0.3, curvature=1.0 / radius) is not None
    assert _nearest([on_arc], yaw_rate=8.0 / radius) is not None
    assert _nearest([on_arc], yaw_rate=-8.0 / radius) is None


def test_path_coordinates_round_trip():
    k = 1.0 / 40.0
    for s, d in ((10.0, 0.0), (20.0, 1.5), (35.0, -2.0)):
        r = 1.0 / k - d
        x, y = r * math.sin(k * s), 1.0 / k - r * math.cos(k * s)
        ss, dd = path_coordinates([x], [y], k)
        assert ss[0] == pytest.approx(s) and dd[0] == pytest.approx(d)


def test_larger_position_variance_widens_the_path():
    """1.4 m from the centre line: outside 1.232 m, inside once 2σ = 2·0.3 m is added."""
    assert _nearest([_ped(20.0, 1.4)]) is None
    assert _nearest([_ped(20.0, 1.4, var_pos_m2=0.09)]) is not None


def test_larger_velocity_variance_makes_the_conflict_earlier():
    slow = _nearest([_ped(20.0, -3.0, vy=1.5)])
    unsure = _nearest([_ped(20.0, -3.0, vy=1.5, var_vel_m2s2=0.25)])
    assert unsure is not None and unsure.time_s < slow.time_s - 0.1
    assert abs(unsure.lateral_m) > abs(slow.lateral_m)
    # no inflation without n_sigma
    flat = AebConfig(car_half_width_m=HALF_M, centre_y_from_mount_m=0.0, front_from_mount_m=2.1, n_sigma=0.0)
    assert _nearest([_ped(20.0, -3.0, vy=1.5, var_vel_m2s2=0.25)], cfg=flat).time_s == pytest.approx(slow.time_s)


@pytest.mark.parametrize("kw, field", [
    ({"car_half_width_m": 0.0}, "car_half_width_m"), ({"car_half_width_m": math.nan}, "car_half_width_m"),
    ({"margin_m": -0.1}, "margin_m"), ({"horizon_s": 0.0}, "horizon_s"), ({"horizon_s": math.inf}, "horizon_s"),
    ({"n_sigma": -1.0}, "n_sigma"), ({"dt_s": 0.0}, "dt_s"), ({"dt_s": 0.5, "horizon_s": 0.2}, "dt_s"),
    ({"front_from_mount_m": 50.0}, "front_from_mount_m"), ({"margin_m": True}, "margin_m"),
    ({"max_curvature_1pm": 2.0}, "max_curvature_1pm"),
])
def test_bad_config_values_are_refused(kw, field):
    args = {"car_half_width_m": HALF_M, **kw}
    with pytest.raises(ValueError, match=field):
        AebConfig(**args)


def test_unknown_config_keywords_and_bad_estimates_are_refused():
    with pytest.raises(TypeError):
        AebConfig(car_half_width_m=HALF_M, width_m=2.0)
    with pytest.raises(ValueError, match="var_pos_m2"):
        PedestrianEstimate(10.0, 0.0, 0.0, 0.0, var_pos_m2=-1.0)
    with pytest.raises(ValueError, match="x_m"):
        PedestrianEstimate(math.nan, 0.0, 0.0, 0.0)
    with pytest.raises(TypeError):
        PathConflictPredictor({"car_half_width_m": HALF_M})
