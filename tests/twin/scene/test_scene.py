import math

import numpy as np
import pytest

from twin.scene.compose import CameraRig, SceneSpec
from twin.scene.lighting import lighting
from twin.scene.props import PropSpec
from twin.scene.road import RoadSpec


def test_curved_road_geometry():
    road = RoadSpec(kind="curved", radius_m=150.0, lead_in_m=20.0)
    x, y, h = road.centre_pose(20.0 + 150.0 * math.pi / 2)
    assert (float(x), float(y), float(h)) == pytest.approx((road.start_x_m + 20.0 + 150.0, 150.0, math.pi / 2))
    for s, lat in ((5.0, 1.0), (60.0, -2.0), (200.0, 3.3)):
        px, py, _ = road.point(s, lat)
        assert road.to_road(float(px), float(py)) == pytest.approx((s, lat), abs=1e-9)
    right = RoadSpec(kind="curved", radius_m=-200.0, lead_in_m=0.0)
    assert right.centre_pose(50.0)[1] < 0


@pytest.mark.parametrize("kwargs,match", [
    ({"kind": "curved", "radius_m": -5.0}, "radius_m"), ({"kind": "curved", "radius_m": float("nan")}, "radius_m"),
    ({"lane_width_m": 3.0}, "lane_width_m"), ({"kind": "spiral"}, "kind"), ({"length_m": -1.0}, "length_m")])
def test_bad_road_parameters_give_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RoadSpec(**kwargs)


def test_unknown_lighting_and_bad_camera_and_props():
    with pytest.raises(ValueError, match=r"lighting='noon': allowed \['day', 'dusk', 'night'\]"):
        lighting("noon")
    with pytest.raises(ValueError, match="lighting"):
        SceneSpec(lighting="noon")
    with pytest.raises(ValueError, match="pitch_rad"):
        CameraRig(pitch_rad=2.0)
    with pytest.raises(ValueError, match="width_px"):
        CameraRig(width_px=10.5)
    with pytest.raises(ValueError, match="kind"):
        PropSpec("tree")


def test_camera_rig_axes_look_forward_and_pitch_down():
    rig = CameraRig(pitch_rad=0.1)
    x = np.array(rig.xyaxes[:3])
    y = np.array(rig.xyaxes[3:])
    forward = -np.cross(x, y)
    assert forward[0] > 0.99 and forward[2] == pytest.approx(-math.sin(0.1))
