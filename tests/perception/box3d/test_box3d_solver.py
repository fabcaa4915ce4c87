import math

import numpy as np
import pytest

from perception.box3d.solver import (
    SIDE_NAMES,
    global_yaw_rad,
    is_truncated,
    solve_translation,
    theta_ray_rad,
    truncated_sides,
)
from perception.camera_model import PinholeCamera, box_corners


def _cam():
    rot = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    return PinholeCamera.from_fovy(640, 360, 43.3, rot, (0.3, -1.4, 1.226), 1.556)


def _tight_box(cam, center, dims, ry):
    uv = cam.project(box_corners(center, dims, ry))
    return np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])


def _cases(n, seed):
    rng = np.random.default_rng(seed)
    special = [0.0, math.pi / 2, -math.pi / 2, math.pi, -math.pi, 1e-9, math.pi / 4, -3 * math.pi / 4]
    for i in range(n):
        ry = special[i] if i < len(special) else rng.uniform(-math.pi, math.pi)
        dims = (rng.uniform(1.0, 2.0), rng.uniform(0.25, 0.6), rng.uniform(0.4, 0.8))
        z = rng.uniform(5.0, 30.0)
        center = np.array([rng.uniform(-0.35, 0.35) * z, rng.uniform(-0.3, 1.8), z])
        yield center, dims, ry


def test_recovers_exact_box_any_yaw():
    cam = _cam()
    for center, dims, ry in _cases(200, 1):
        box = _tight_box(cam, center, dims, ry)
        sol = solve_translation(box, dims, ry, cam.P)
        assert np.abs(sol.center_cam_m - center).max() < 1e-6, (center, dims, ry)
        assert sol.residual_px < 1e-6
        assert sol.distance_m == pytest.approx(np.linalg.norm(center), abs=1e-6)
        assert sol.depth_m == pytest.approx(center[2], abs=1e-6)
        assert all(0 <= k < 8 for k in sol.corner_per_side)


def test_pruned_and_exhaustive_agree_and_general_P():
    cam = _cam()
    # a KITTI-like P with a baseline term (still K·[I | t])
    P = cam.P.copy()
    P[:, 3] = [-40.0, 0.5, 0.002]
    for center, dims, ry in _cases(20, 2):
        hom = np.hstack([box_corners(center, dims, ry), np.ones((8, 1))]) @ P.T
        uv = hom[:, :2] / hom[:, 2:]
        box = np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])
        a = solve_translation(box, dims, ry, P, exhaustive=False)
        b = solve_translation(box, dims, ry, P, exhaustive=True)
        assert np.abs(a.center_cam_m - center).max() < 1e-6
        assert np.abs(b.center_cam_m - center).max() < 1e-6


def test_three_sides_when_one_is_cut():
    cam = _cam()
    for center, dims, ry in _cases(30, 3):
        box = _tight_box(cam, center, dims, ry)
        for drop in range(4):
            used = np.ones(4, dtype=bool)
            used[drop] = False
            sol = solve_translation(box, dims, ry, cam.P, sides_used=used)
            assert sol.corner_per_side[drop] == -1
            assert sol.residual_px < 1e-6
            # three equations fix T exactly; another assignment may also fit 3 sides, so compare loosely
            assert abs(sol.distance_m / np.linalg.norm(center) - 1) < 0.05


def test_center_column_variant_is_close():
    cam = _cam()
    for center, dims, ry in _cases(50, 4):
        box = _tight_box(cam, center, dims, ry)
        sol = solve_translation(box, dims, ry, cam.P, horizontal="center")
        assert sol.corner_per_side[0] == sol.corner_per_side[2] == -1
        assert abs(sol.distance_m / np.linalg.norm(center) - 1) < 0.02


def test_theta_ray_and_global_yaw():
    cam = _cam()
    K = cam.K
    assert theta_ray_rad(cam.cx_px, K) == 0.0
    assert theta_ray_rad(cam.cx_px + cam.fx_px, K) == pytest.approx(math.pi / 4)
    assert theta_ray_rad(cam.cx_px - cam.fx_px, K) == pytest.approx(-math.pi / 4)
    u = np.array([0.0, 320.0, 640.0])
    assert np.allclose(theta_ray_rad(u, K), np.arctan2(u - cam.cx_px, cam.fx_px))
    # the ray through a point's projection equals atan2(x, z)
    p = np.array([3.0, 1.0, 12.0])
    assert theta_ray_rad(cam.project(p)[0, 0], K) == pytest.approx(math.atan2(p[0], p[2]))
    assert global_yaw_rad(3.0, 0.5) == pytest.approx(3.5 - 2 * math.pi)
    with pytest.raises(ValueError, match="K"):
        theta_ray_rad(10.0, np.eye(2))


def test_truncation_flag():
    assert not is_truncated([100, 50, 140, 150], 640, 360)
    assert is_truncated([1.0, 50, 40, 150], 640, 360)
    assert is_truncated([600, 50, 639.0, 150], 640, 360)
    assert is_truncated([100, 0.0, 140, 150], 640, 360)
    assert is_truncated([100, 50, 140, 360], 640, 360)
    assert not is_truncated([3.0, 50, 40, 150], 640, 360, margin_px=2)
    assert is_truncated([3.0, 50, 40, 150], 640, 360, margin_px=5)
    assert truncated_sides([0, 0, 640, 100], 640, 360).tolist() == [True, True, True, False]
    assert len(SIDE_NAMES) == 4
    with pytest.raises(ValueError, match="margin_px"):
        is_truncated([3.0, 50, 40, 150], 640, 360, margin_px=-1)


@pytest.mark.parametrize("box, dims, P, field", [
    ([100, 50, 90, 150], (1.7, 0.5, 0.6), None, "x_max"),
    ([100, 50, 100, 150], (1.7, 0.5, 0.6), None, "x_max"),
    ([100, 150, 120, 150], (1.7, 0.5, 0.6), None, "y_max"),
    ([100, 50, 120], (1.7, 0.5, 0.6), None, "box_px"),
    ([100, np.nan, 120, 150], (1.7, 0.5, 0.6), None, "box_px"),
    ([100, 50, 120, 150], (1.7, 0.0, 0.6), None, "dims_hwl_m"),
    ([100, 50, 120, 150], (-1.7, 0.5, 0.6), None, "dims_hwl_m"),
    ([100, 50, 120, 150], (1.7, 0.5), None, "dims_hwl_m"),
    ([100, 50, 120, 150], (1.7, 0.5, 0.6), np.eye(3), "P"),
    ([100, 50, 120, 150], (1.7, 0.5, 0.6), np.ones((4, 3)), "P"),
])
def test_bad_inputs_name_the_field(box, dims, P, field):
    cam = _cam()
    with pytest.raises(ValueError, match=field):
        solve_translation(box, dims, 0.0, cam.P if P is None else P)


def test_bad_options():
    cam = _cam()
    box = [100, 50, 120, 150]
    with pytest.raises(ValueError, match="rotation_y_rad"):
        solve_translation(box, (1.7, 0.5, 0.6), float("inf"), cam.P)
    with pytest.raises(ValueError, match="sides_used"):
        solve_translation(box, (1.7, 0.5, 0.6), 0.0, cam.P, sides_used=[True, False, True, False])
    with pytest.raises(ValueError, match="sides_used"):
        solve_translation(box, (1.7, 0.5, 0.6), 0.0, cam.P, sides_used=[False, True, False, True])
    with pytest.raises(ValueError, match="horizontal"):
        solve_translation(box, (1.7, 0.5, 0.6), 0.0, cam.P, horizontal="middle")
