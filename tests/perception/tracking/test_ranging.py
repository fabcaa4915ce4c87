import math

import numpy as np
import pytest

from perception.camera_model import PinholeCamera
from perception.tracking.ranging import (RangeCue, RangeErrorModel, azimuth_rad, box3d_range, fuse, ground_plane_range,
                                height_prior_range, position_car_m)

# camera axes in the car frame (x fwd, y left, z up): cam x = −y_car, cam y = −z_car, cam z = x_car
_R_LEVEL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _camera(pitch_rad: float = 0.0, height_m: float = 1.556) -> PinholeCamera:
    c, s = math.cos(pitch_rad), math.sin(pitch_rad)
    pitch_down = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # about car y: nose down for s > 0
    rot = pitch_down @ _R_LEVEL
    return PinholeCamera.from_fovy(640, 360, 43.3, rot, (0.30, -1.40, height_m - 0.33), height_m)


def _project_car(cam: PinholeCamera, p_rel_cam_car: np.ndarray) -> np.ndarray:
    """Pixel of a point given relative to the optical centre in car axes."""
    p_cam = np.asarray(cam.rotation_car_from_cam).T @ p_rel_cam_car
    return cam.project(p_cam)[0]


@pytest.mark.parametrize("pitch", [0.0, 0.04, -0.02])
@pytest.mark.parametrize("r, az", [(5.0, 0.0), (12.0, 0.1), (25.0, -0.05)])
def test_ground_plane_recovers_the_contact_point_exactly(pitch, r, az):
    cam = _camera(pitch)
    foot = np.array([r * math.cos(az), r * math.sin(az), -cam.height_above_ground_m])
    u, v = _project_car(cam, foot)
    box = [u - 5.0, v - 80.0, u + 5.0, v]
    cue = ground_plane_range(cam, box, RangeErrorModel(contact_offset_m=0.0))
    assert cue.valid and cue.range_m == pytest.approx(r, rel=1e-9)
    assert ground_plane_range(cam, box).range_m == pytest.approx(r + RangeErrorModel().contact_offset_m, rel=1e-9)
    # error model: grows like r²; at 25 m well above the 5 m one
    assert cue.std_m > 0


def test_ground_plane_std_grows_with_square_of_range():
    cam = _camera()
    stds = []
    for r in (5.0, 20.0):
        u, v = _project_car(cam, np.array([r, 0.0, -cam.height_above_ground_m]))
        stds.append(ground_plane_range(cam, [u - 3, v - 40, u + 3, v]).std_m)
    assert stds[1] / stds[0] > 10.0


def test_ground_plane_invalid_at_image_bottom_or_above_horizon():
    cam = _camera()
    assert not ground_plane_range(cam, [300, 200, 320, 359.5]).valid
    assert not ground_plane_range(cam, [300, 100, 320, 150]).valid  # bottom above the principal row


def test_height_prior_exact_for_a_prior_height_pedestrian_ahead():
    cam = _camera()
    model = RangeErrorModel()
    r = 15.0
    head = _project_car(cam, np.array([r, 0.0, model.prior_height_m - cam.height_above_ground_m]))
    foot = _project_car(cam, np.array([r, 0.0, -cam.height_above_ground_m]))
    cue = height_prior_range(cam, [head[0] - 4, head[1], head[0] + 4, foot[1]], model)
    assert cue.valid and cue.range_m == pytest.approx(r, rel=1e-9)
    assert cue.std_m / r == pytest.approx(math.hypot(0.06, model.edge_std_px(foot[1] - head[1]) * math.sqrt(2)
                                                     / (foot[1] - head[1])), rel=1e-9)


def test_height_prior_and_box3d_refuse_truncated_boxes():
    cam = _camera()
    assert not height_prior_range(cam, [10, 0.0, 30, 100]).valid
    assert not box3d_range(cam, [10, 50, 30, 100], [0, 0, 10], truncated=True).valid
    assert not box3d_range(cam, [10, 50, 30, 100], [0, 0, -1], truncated=False).valid


def test_box3d_range_is_horizontal_distance_of_the_centre():
    cam = _camera()
    cue = box3d_range(cam, [300, 150, 320, 250], [1.0, 0.5, 10.0], truncated=False)
    p = np.asarray(cam.rotation_car_from_cam) @ np.array([1.0, 0.5, 10.0])
    assert cue.range_m == pytest.approx(math.hypot(p[0], p[1]))


def test_fusion_is_inverse_variance_weighted():
    a = RangeCue("ground_plane", 10.0, 0.04, True)
    b = RangeCue("height_prior", 10.3, 0.16, True)
    f = fuse([a, b])
    assert f.range_m == pytest.approx((10.0 / 0.04 + 10.3 / 0.16) / (1 / 0.04 + 1 / 0.16))
    assert f.variance_m2 == pytest.approx(1.0 / (1 / 0.04 + 1 / 0.16))
    assert f.variance_m2 < min(a.variance_m2, b.variance_m2)


def test_fusion_drops_the_inconsistent_cue_child_case():
    gp = RangeCue("ground_plane", 10.0, 0.09, True)
    b3 = RangeCue("box3d", 10.1, 0.25, True)
    hp = RangeCue("height_prior", 15.6, 0.8, True)  # a child read with an adult's height prior
    f = fuse([gp, hp, b3])
    assert "height_prior" not in f.reason and 10.0 <= f.range_m <= 10.1
    assert not fuse([RangeCue("box3d", math.nan, math.inf, False)]).valid
    two = fuse([gp, hp])
    assert two.range_m == pytest.approx(10.0)


def test_position_in_car_frame_lies_on_the_ray():
    cam = _camera(0.02)
    box = [400, 150, 420, 220]
    pos, cov = position_car_m(cam, box, RangeCue("fused", 12.0, 0.25, True))
    cam_xy = np.asarray(cam.position_in_car_m)[:2]
    assert math.hypot(*(pos - cam_xy)) == pytest.approx(12.0)
    assert math.atan2(*(pos - cam_xy)[::-1]) == pytest.approx(azimuth_rad(cam, box))
    assert np.all(np.linalg.eigvalsh(cov) > 0)


@pytest.mark.parametrize("box", [[10, 10, 5, 20], [0, 0, 1], [0, 0, math.nan, 3]])
def test_bad_boxes_are_refused(box):
    with pytest.raises(ValueError, match="box"):
        ground_plane_range(_camera(), box)


def test_error_model_rejects_negative_constants():
    with pytest.raises(ValueError, match="edge_rel"):
        RangeErrorModel(edge_rel=-0.1)
