"""Lane detector on synthetic frames: a flat road ray-cast through a known camera, lines painted where
the lane boundaries are (fast: no renderer)."""
import math

import numpy as np
import pytest

from perception.camera_model import PinholeCamera
from perception.lanes.detector import (LaneDetector, LaneDetectorConfig, coeffs_from_lane_values,
                              lane_values_from_coeffs)

WIDTH_M = 3.6
LINE_M = 0.15


def roof_camera(pitch_rad: float = 0.0) -> PinholeCamera:
    """The twin's default rig: 640×360, fovy 43.3°, 1.40 m right of the centre line, 1.556 m high."""
    c, s = math.cos(pitch_rad), math.sin(pitch_rad)
    # columns: camera x (right), y (down), z (forward, pitched down by pitch_rad) in the car frame
    rot = np.array([[0.0, -s, c], [-1.0, 0.0, 0.0], [0.0, -c, -s]])
    return PinholeCamera.from_fovy(640, 360, 43.3, rot, (0.30, -1.40, 1.226), 1.556)


def synthetic_frame(offset_m=0.0, heading_rad=0.0, curvature_1pm=0.0, left=True, right=True, dash_phase_m=0.0,
                    gain=1.0, seed=0, car_pitch_rad=0.0) -> np.ndarray:
    """RGB frame of a lane seen by :func:`roof_camera` on a car pitched ``car_pitch_rad`` nose-down: grey
    asphalt with speckle, a solid right line and a dashed (3.05 on / 9.14 off) left line, 0.15 m wide."""
    cam = roof_camera()
    h, w = cam.height_px, cam.width_px
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    d_cam = np.stack([(u - cam.cx_px) / cam.fx_px, (v - cam.cy_px) / cam.fy_px, np.ones_like(u)], axis=-1)
    d = d_cam @ np.asarray(cam.rotation_car_from_cam).T  # car frame (pitched)
    pos = np.asarray(cam.position_in_car_m)
    # the road is level; the car (and so its frame) is pitched about the origin: undo it
    cp, sp = math.cos(car_pitch_rad), math.sin(car_pitch_rad)
    lev = lambda a: np.stack([a[..., 0] * cp + a[..., 2] * sp, a[..., 1], -a[..., 0] * sp + a[..., 2] * cp], -1)  # noqa: E731
    d, p0 = lev(d), lev(pos)
    ground_z = pos[2] - cam.height_above_ground_m
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ground_z - p0[2]) / d[..., 2]
    road = (d[..., 2] < 0) & (t > 0) & (t < 200)
    x = p0[0] + t * d[..., 0]
    y = p0[1] + t * d[..., 1]
    c0, c1, c2 = coeffs_from_lane_values(offset_m, heading_rad, curvature_1pm)
    centre = c0 + c1 * x + c2 * x * x
    rng = np.random.default_rng(seed)
    img = np.where(road, 60.0 + rng.normal(0, 6, (h, w)), 170.0)  # asphalt / sky
    grass = road & (np.abs(y - centre) > 8.0)
    img = np.where(grass, 90.0, img)
    if right:
        img = np.where(road & (np.abs(y - (centre - WIDTH_M / 2)) < LINE_M / 2), 235.0, img)
    if left:
        on = np.mod(x + dash_phase_m, 12.19) < 3.05
        img = np.where(road & on & (np.abs(y - (centre + WIDTH_M / 2)) < LINE_M / 2), 235.0, img)
    img = np.clip(img * gain + rng.normal(0, 2, (h, w)), 0, 255).astype(np.uint8)
    return np.repeat(img[:, :, None], 3, axis=2)


@pytest.fixture(scope="module")
def detector():
    return LaneDetector(roof_camera())


@pytest.mark.parametrize("offset_m,heading_deg", [(0.0, 0.0), (0.5, 0.0), (-0.5, 1.5), (0.3, -2.0)])
def test_straight_lane_offset_heading_and_signs(detector, offset_m, heading_deg):
    h = math.radians(heading_deg)
    obs = detector.detect(synthetic_frame(offset_m, h, dash_phase_m=2.0))
    assert obs.valid and obs.left_valid and obs.right_valid
    # aliased hard-edged synthetic lines with speckle are noisier than the twin's renders
    assert obs.offset_m == pytest.approx(offset_m, abs=0.05)
    assert obs.heading_rad == pytest.approx(h, abs=0.012)
    assert abs(obs.curvature_1pm) < 1.5e-3
    assert obs.lane_width_m == pytest.approx(WIDTH_M, abs=0.06)
    assert obs.offset_std_m > 0 and obs.heading_std_rad > 0
    # the boundary polynomials straddle the car's origin at ± half a lane (shifted by the offset)
    assert obs.left.y_at(0.0) == pytest.approx(WIDTH_M / 2 - offset_m, abs=0.05)
    assert obs.right.y_at(0.0) == pytest.approx(-WIDTH_M / 2 - offset_m, abs=0.05)


@pytest.mark.parametrize("radius_m", [150.0, -150.0])
def test_curved_lane_curvature_sign(detector, radius_m):
    k = 1.0 / radius_m
    obs = detector.detect(synthetic_frame(0.2, 0.01, k, dash_phase_m=5.0))
    assert obs.valid
    assert obs.curvature_1pm == pytest.approx(k, abs=1.5e-3)
    assert obs.offset_m == pytest.approx(0.2, abs=0.05)
    assert obs.heading_rad == pytest.approx(0.01, abs=0.012)


def test_one_boundary_uses_the_nominal_width(detector):
    obs = detector.detect(synthetic_frame(0.25, 0.0, left=False))
    assert obs.valid and obs.right_valid and not obs.left_valid
    assert obs.lane_width_m == pytest.approx(detector.config.nominal_lane_width_m, abs=0.02)
    assert obs.offset_m == pytest.approx(0.25, abs=0.05)
    assert obs.left.coeffs[0] == pytest.approx(obs.right.coeffs[0] + obs.lane_width_m)
    # a prior's width is used instead of the nominal one
    class Prior:
        offset_m, heading_rad, curvature_1pm, lane_width_m = 0.25, 0.0, 0.0, 3.5
    obs2 = detector.detect(synthetic_frame(0.25, 0.0, left=False), prior=Prior())
    assert obs2.lane_width_m == pytest.approx(3.5, abs=0.02)


def test_no_markings_is_invalid(detector):
    obs = detector.detect(synthetic_frame(left=False, right=False))
    assert not obs.valid and not obs.left_valid and not obs.right_valid
    assert math.isnan(obs.offset_m)


def test_dark_frame_relative_threshold(detector):
    obs = detector.detect(synthetic_frame(-0.3, 0.0, gain=0.25, dash_phase_m=1.0))
    assert obs.valid and obs.right_valid
    assert obs.offset_m == pytest.approx(-0.3, abs=0.04)


def test_prior_far_off_does_not_lock_on_the_wrong_line(detector):
    class Prior:  # a prior half a lane off still finds the true lane (search window clipped)
        offset_m, heading_rad, curvature_1pm = 0.6, 0.0, 0.0
    obs = detector.detect(synthetic_frame(0.0, 0.0, dash_phase_m=2.0), prior=Prior())
    assert obs.valid and obs.offset_m == pytest.approx(0.0, abs=0.05)


def test_pitch_argument():
    pitch = 0.02  # nose down (braking)
    frame = synthetic_frame(0.3, 0.0, dash_phase_m=2.0, car_pitch_rad=pitch)
    det = LaneDetector(roof_camera())
    with_pitch = det.detect(frame, pitch_rad=pitch)
    without = det.detect(frame)
    assert with_pitch.valid
    assert with_pitch.offset_m == pytest.approx(0.3, abs=0.05)
    assert with_pitch.lane_width_m == pytest.approx(WIDTH_M, abs=0.06)
    assert abs(with_pitch.lane_width_m - WIDTH_M) < abs(without.lane_width_m - WIDTH_M)


def test_ignore_mask_and_frame_shape(detector):
    frame = synthetic_frame(0.0)
    mask = np.zeros((360, 640), bool)
    mask[300:, 300:] = True  # hides the right line nearer than ~6 m
    obs = LaneDetector(roof_camera(), ignore_mask=mask).detect(frame)
    assert obs.right.n_points > 0
    near = obs.right.points_xy_m[:, 0]
    u, v, _ = detector.ground_to_pixels(near, obs.right.y_at(near))
    assert not np.any((v >= 300) & (u >= 300))
    with pytest.raises(ValueError, match="frame shape"):
        detector.detect(frame[:100])
    with pytest.raises(ValueError, match="ignore_mask"):
        LaneDetector(roof_camera(), ignore_mask=np.zeros((10, 10), bool))


def test_ground_projection_matches_pinhole(detector):
    cam = detector.camera
    u, v, front = detector.ground_to_pixels(np.array([10.0]), np.array([-1.4]))  # straight ahead of the camera
    assert front[0]
    assert u[0] == pytest.approx(cam.cx_px, abs=1e-6)
    assert v[0] == pytest.approx(cam.cy_px + cam.fy_px * 1.556 / 9.7, rel=1e-9)


def test_coefficient_round_trip():
    for vals in ((0.3, 0.02, 0.004), (-0.7, -0.05, -0.01)):
        back = lane_values_from_coeffs(*coeffs_from_lane_values(*vals))
        assert back == pytest.approx(vals, rel=1e-9, abs=1e-12)
    # a centre line right of the origin (c0 < 0) means the car is left of centre
    assert lane_values_from_coeffs(-0.4, 0.0, 0.0)[0] == pytest.approx(0.4)


@pytest.mark.parametrize("field,value", [("x_min_m", -1.0), ("x_max_m", 4.5), ("bev_dy_m", 0.0),
                                         ("min_points", 2), ("ridge_scales", ()), ("min_contrast_ratio", math.nan),
                                         ("lane_width_range_m", (3.8, 4.4))])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        LaneDetectorConfig(**{field: value})


def test_detect_keeps_no_state_between_frames(detector):
    frame = synthetic_frame(0.2, 0.01, dash_phase_m=2.0)
    first = detector.detect(frame)
    assert first.valid
    detector.detect(synthetic_frame(-0.4, -0.02, dash_phase_m=0.5))
    detector.detect(synthetic_frame(left=False, right=False))
    assert detector.detect(frame) == first  # every field but the overlay points, exactly
