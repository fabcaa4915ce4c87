import math

import numpy as np
import pytest

from perception.camera_model import PinholeCamera, box_corners


def _cam():
    rot = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # car from cam (x right, y down, z fwd)
    return PinholeCamera.from_fovy(640, 360, 43.3, rot, (0.3, -1.4, 1.226), 1.556)


def test_c920_intrinsics():
    cam = _cam()
    assert cam.fy_px == pytest.approx(180.0 / math.tan(math.radians(43.3 / 2)))
    assert cam.fx_px == cam.fy_px and (cam.cx_px, cam.cy_px) == (320.0, 180.0)
    assert cam.P.shape == (3, 4) and np.allclose(cam.P[:, 3], 0.0)
    assert cam.pitch_rad == pytest.approx(0.0)
    assert np.allclose(cam.project([[0.0, 0.0, 10.0]]), [[320.0, 180.0]])


def test_round_trip_dict_and_unknown_keys():
    cam = _cam()
    assert PinholeCamera.from_dict(cam.to_dict()) == cam
    with pytest.raises(ValueError, match="unknown camera keys"):
        PinholeCamera.from_dict({**cam.to_dict(), "focal": 3})


def test_box_corners_follow_rotation_y():
    c = box_corners(np.array([0.0, 0.0, 10.0]), (1.8, 0.5, 0.6), 0.0)
    assert np.ptp(c[:, 0]) == pytest.approx(0.6) and np.ptp(c[:, 2]) == pytest.approx(0.5)
    c90 = box_corners(np.array([0.0, 0.0, 10.0]), (1.8, 0.5, 0.6), math.pi / 2)
    assert np.ptp(c90[:, 0]) == pytest.approx(0.5) and np.ptp(c90[:, 2]) == pytest.approx(0.6)
