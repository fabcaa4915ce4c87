"""The translation of skhadem/3D-BoundingBox (``library/Math.py`` ``calc_location``) against the project's solver.

The repository's method is re-implemented here independently, from its description:

* the box corners are ``(±l/2, ±h/2, ±w/2)`` in the object frame, rotated by ``rotation_y = alpha +
  theta_ray`` about the camera's y axis (the same convention as :func:`perception.camera_model.box_corners`);
* the *left* and *right* sides of the 2D box each get two candidate corners (one footprint corner, top or
  bottom), fixed by ``alpha``: the x sign is ``(−, +)`` for ``|alpha| < 90°``, ``(+, −)`` otherwise,
  ``(+, +)`` for ``alpha`` in (88°, 92°) and ``(−, −)`` in (−92°, −88°); the z sign is ``(−s, +s)`` with
  ``s = +1`` for ``alpha > 0`` else −1. The *top* side gets the 4 upper corners, the *bottom* side the 4
  lower ones: 2·4·2·4 = 64 assignments, those using one corner twice dropped;
* each assignment is a 4×3 linear system in the translation (rows of ``P·[R·X + T; 1]``), solved by least
  squares; the smallest (algebraic) residual wins;
* ``theta_ray = atan((u_centre − W/2) / P[0, 0])`` (the image centre, not ``cx``).

Findings (exact tight 2D boxes of an adult 1.76×0.66×0.84 m and a child 1.15×0.40×0.50 m box standing
on the road, KITTI's ``P2`` (1242×375) and the twin's 640×360 camera, ranges 5/10/20/40 m, lateral offsets
−3…3 m, yaw every 10°, only boxes wholly inside the image — for KITTI that drops 5 m, where the feet are
below the frame — both implementations in float64):

* the project's :func:`perception.box3d.solver.solve_translation` recovers every centre to rounding error
  (< 1e-6 m asserted; ≈ 4e-13 m seen): it tries all corners and scores by re-projection;
* the repository's method is exact too (< 1e-6 m) wherever its fixed left/right corners are the true
  extreme ones and its duplicate filter keeps the true assignment, and off by > 1 mm wherever not; no
  other difference shows up, so the least-squares geometry itself agrees;
* it misses 28 of 1080 cases (2.6 %) with KITTI's P2 and 64 of 1384 (4.6 %) with the twin's camera; max
  error 0.94 m / 0.86 m, median miss 0.18 m / 0.14 m, always too near (the far face gets fitted);
* every miss lies within 30° of ``alpha`` ∈ {0, ±90°, 180°} (views nearly square on to a face, where two
  *adjacent* corners of the near face bound the box instead of two diagonal ones), within 6° from 20 m
  on: the band narrows with range (in a 5° grid: ±26° at 5 m, ±12° at 10 m, ±4° at 20 m, ±2° at 40 m),
  while the repository's window at ±90° is a fixed ±2° and there is none at 0°/180°. About half of them
  (84 of 168 in that 5° grid with KITTI's P2) come from the duplicate filter: a corner that is both the
  leftmost (or rightmost) and the top/bottom one cannot serve both sides there;
* ``theta_ray`` through ``W/2`` instead of ``cx`` differs by ≈ 0.9° for KITTI's ``P2`` (cx = 609.6 px,
  W/2 = 621 px) and not at all for the twin's camera (cx = W/2).

Hence the project keeps its own solver for the repository's network too (``KittiBox3DEstimator``).
"""
import itertools
import math

import numpy as np
import pytest

from controllers.common import wrap_angle
from perception.box3d.estimator import solve_box
from perception.box3d.solver import solve_translation, theta_ray_rad
from perception.camera_model import PinholeCamera, box_corners

KITTI_P2 = np.array([[7.215377e+02, 0.0, 6.095593e+02, 4.485728e+01],
                     [0.0, 7.215377e+02, 1.728540e+02, 2.163791e-01],
                     [0.0, 0.0, 1.0, 2.745884e-03]])
KITTI_W_PX, KITTI_H_PX, KITTI_CAM_HEIGHT_M = 1242, 375, 1.65
ROT_CAR_FROM_CAM = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
TWIN_CAM = PinholeCamera.from_fovy(640, 360, 43.3, ROT_CAR_FROM_CAM, (0.3, -1.4, 1.226), 1.556)
CAMERAS = {"kitti": (KITTI_P2, KITTI_W_PX, KITTI_H_PX, KITTI_CAM_HEIGHT_M),
           "twin": (TWIN_CAM.P, TWIN_CAM.width_px, TWIN_CAM.height_px, TWIN_CAM.height_above_ground_m)}
ADULT_HWL_M = (1.76, 0.66, 0.84)
CHILD_HWL_M = (1.15, 0.40, 0.50)
RANGES_M = (5.0, 10.0, 20.0, 40.0)
LATERAL_M = (-3.0, -1.0, 0.0, 1.0, 3.0)
YAWS_DEG = tuple(range(-180, 180, 10))
EXACT_M = 1e-6          # float64 least squares on an exact box: rounding is ~1e-12 m; 1e-6 m leaves margin
MISS_M = 1e-3           # a wrong corner moves the centre by a sizeable fraction of the box (≥ cm)


def _rot_y(angle_rad):
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _project(P, points):
    hom = points @ P[:, :3].T + P[:, 3]
    return hom[:, :2] / hom[:, 2:3]


def _tight_box(P, center, dims, ry):
    uv = _project(P, box_corners(center, dims, ry))
    return np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])


def _repo_left_right_signs(alpha):
    """(x sign, z sign) of the footprint corner the repository assigns to the left and to the right side."""
    if math.radians(88) < alpha < math.radians(92):
        x_left, x_right = 1, 1
    elif math.radians(-92) < alpha < math.radians(-88):
        x_left, x_right = -1, -1
    elif -math.pi / 2 < alpha < math.pi / 2:
        x_left, x_right = -1, 1
    else:
        x_left, x_right = 1, -1
    s = 1 if alpha > 0 else -1
    return (x_left, -s), (x_right, s)


def repo_calc_location(dims_hwl, P, box, alpha, theta_ray):
    """The repository's translation: fixed left/right corners from ``alpha``, 64 assignments, least squares."""
    h, w, l = dims_hwl
    half = np.array([l / 2, h / 2, w / 2])                    # object x (length), y (height), z (width)
    R = _rot_y(alpha + theta_ray)
    (xl, zl), (xr, zr) = _repo_left_right_signs(alpha)
    left = [(xl, sy, zl) for sy in (-1, 1)]
    right = [(xr, sy, zr) for sy in (-1, 1)]
    top = [(sx, -1, sz) for sx in (-1, 1) for sz in (-1, 1)]
    bottom = [(sx, 1, sz) for sx in (-1, 1) for sz in (-1, 1)]
    best_t, best_res = None, math.inf
    for assignment in itertools.product(left, top, right, bottom):
        if len(set(assignment)) < 4:
            continue
        A, b = np.zeros((4, 3)), np.zeros(4)
        for k, (signs, value, row) in enumerate(zip(assignment, box, (0, 1, 0, 1))):
            rx = R @ (np.array(signs) * half)
            A[k] = P[row, :3] - value * P[2, :3]
            b[k] = value * (P[2, :3] @ rx + P[2, 3]) - (P[row, :3] @ rx + P[row, 3])
        t, res, _, _ = np.linalg.lstsq(A, b, rcond=None)
        if res.size and res[0] < best_res:
            best_t, best_res = t, float(res[0])
    return best_t


def repo_theta_ray(box, width_px, fx_px):
    """The repository's ray angle: through the image centre column ``W/2``, via the horizontal field of view."""
    fovx = 2.0 * math.atan(width_px / (2.0 * fx_px))
    dx = 0.5 * (box[0] + box[2]) - width_px / 2.0
    return math.copysign(math.atan(2.0 * abs(dx) * math.tan(fovx / 2.0) / width_px), dx)


def _repo_choice_is_right(P, center, dims, ry, alpha):
    """Whether the repository's fixed corners include the true extreme ones and survive its duplicate filter."""
    h, w, l = dims
    signs = [(sx, sy, sz) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    pts = np.array([[sx * l / 2, sy * h / 2, sz * w / 2] for sx, sy, sz in signs]) @ _rot_y(ry).T + center
    uv = _project(P, pts)

    def at(values, extreme):
        return {signs[i] for i in range(8) if abs(values[i] - extreme) < 1e-9}

    left, right = at(uv[:, 0], uv[:, 0].min()), at(uv[:, 0], uv[:, 0].max())
    top, bottom = at(uv[:, 1], uv[:, 1].min()), at(uv[:, 1], uv[:, 1].max())
    (xl, zl), (xr, zr) = _repo_left_right_signs(alpha)
    cand_left = [c for c in ((xl, -1, zl), (xl, 1, zl)) if c in left]
    cand_right = [c for c in ((xr, -1, zr), (xr, 1, zr)) if c in right]
    return any(len({a, t, c, b}) == 4 for a in cand_left for t in top for c in cand_right for b in bottom)


def _grid(camera):
    """Every case of the grid whose 2D box lies inside the image (the others would be truncated)."""
    P, width_px, height_px, cam_height_m = CAMERAS[camera]
    for dims in (ADULT_HWL_M, CHILD_HWL_M):
        for z, x, ry_deg in itertools.product(RANGES_M, LATERAL_M, YAWS_DEG):
            center = np.array([x, cam_height_m - dims[0] / 2, z])   # standing on the road, zero pitch
            ry = math.radians(ry_deg)
            box = _tight_box(P, center, dims, ry)
            if box[0] < 0 or box[1] < 0 or box[2] > width_px or box[3] > height_px:
                continue
            theta = repo_theta_ray(box, width_px, P[0, 0])
            yield P, dims, center, ry, box, theta, wrap_angle(ry - theta)


@pytest.mark.parametrize("camera", sorted(CAMERAS))
def test_both_methods_against_the_true_centre(camera):
    n = misses = 0
    miss_err = []
    for P, dims, center, ry, box, theta, alpha in _grid(camera):
        ours = solve_translation(box, dims, ry, P).center_cam_m
        assert np.linalg.norm(ours - center) < EXACT_M, (dims, center, math.degrees(ry))
        repo = repo_calc_location(dims, P, box, alpha, ry - alpha)   # ry − alpha: orientation = the true yaw
        err = float(np.linalg.norm(repo - center))
        right = _repo_choice_is_right(P, center, dims, ry, alpha)
        n += 1
        if right:
            assert err < EXACT_M, (dims, center, math.degrees(ry), math.degrees(alpha), err)
        else:
            assert err > MISS_M, (dims, center, math.degrees(ry), math.degrees(alpha), err)
            misses += 1
            miss_err.append(err)
            off = min(abs(wrap_angle(alpha - k * math.pi / 2)) for k in range(4))
            assert math.degrees(off) < 30.0, (center, math.degrees(alpha))
            if center[2] >= 20.0:
                assert math.degrees(off) < 6.0, (center, math.degrees(alpha))
            assert repo[2] < center[2], "a missed corner always puts the box too near"
    # The grid's numbers as the module notes report them.
    print(f"{camera}: {n} cases, repository misses {misses} ({misses / n:.1%}), max error {max(miss_err):.3f} m, "
          f"median miss {np.median(miss_err):.3f} m")
    assert n > 1000
    assert 0.01 < misses / n < 0.10, misses / n
    assert 0.5 < max(miss_err) < 1.0, max(miss_err)


def test_theta_ray_through_image_centre_versus_principal_point():
    box = np.array([600.0, 150.0, 640.0, 250.0])
    ours_kitti = theta_ray_rad(0.5 * (box[0] + box[2]), KITTI_P2[:, :3])
    repo_kitti = repo_theta_ray(box, KITTI_W_PX, KITTI_P2[0, 0])
    assert math.degrees(repo_kitti - ours_kitti) == pytest.approx(-0.904, abs=0.01)   # (609.56 − 621) / 721.5 rad
    for u in (10.0, 320.0, 500.0):
        b = np.array([u - 5.0, 100.0, u + 5.0, 200.0])
        assert repo_theta_ray(b, TWIN_CAM.width_px, TWIN_CAM.fx_px) == pytest.approx(
            theta_ray_rad(u, TWIN_CAM.K), abs=1e-12)


@pytest.mark.parametrize("dims", [ADULT_HWL_M, CHILD_HWL_M])
def test_estimator_path_recovers_centre_from_alpha(dims):
    """``solve_box`` (the path both estimators use) from KITTI's ``alpha = ry − atan2(x, z)``: the refined
    ray converges to the true one, so the centre comes back to < 1 mm after three refinements."""
    for z, x, ry_deg in itertools.product(RANGES_M, (-2.0, 0.0, 1.5), (-150, -90, -20, 0, 45, 90, 170)):
        center = np.array([x, TWIN_CAM.height_above_ground_m - dims[0] / 2, z])
        ry = math.radians(ry_deg)
        box = _tight_box(TWIN_CAM.P, center, dims, ry)
        if box[0] < 3 or box[1] < 3 or box[2] > TWIN_CAM.width_px - 3 or box[3] > TWIN_CAM.height_px - 3:
            continue                                       # truncated: another code path (sides dropped)
        alpha = wrap_angle(ry - math.atan2(x, z))
        sol, ry_solved, cut = solve_box(box, dims, alpha, TWIN_CAM, refine_iters=3)
        assert not cut
        assert abs(wrap_angle(ry_solved - ry)) < 1e-4
        assert np.linalg.norm(sol.center_cam_m - center) < 1e-3, (z, x, ry_deg, sol.center_cam_m - center)
