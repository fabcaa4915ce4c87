"""Pinhole camera model shared by the twin and the perception code (pure numpy).

Camera frame: OpenCV/KITTI convention — x right, y down, z forward (optical axis), metres.
Pixel coordinates: u right, v down, continuous, with pixel (i, j) covering [i, i+1) × [j, j+1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics plus the camera's pose in the vehicle frame.

    Parameters
    ----------
    width_px, height_px : int
        Image size.
    fx_px, fy_px, cx_px, cy_px : float
        Focal lengths and principal point, pixels.
    rotation_car_from_cam : (3, 3) array
        Columns: the camera's x, y, z axes in the vehicle frame (x forward, y left, z up).
    position_in_car_m : (3,) array
        Optical centre in the vehicle frame, m (origin at mid-wheelbase, wheel-centre height).
    height_above_ground_m : float
        Optical centre above the road with the car at rest, m.
    """

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    rotation_car_from_cam: tuple
    position_in_car_m: tuple
    height_above_ground_m: float

    @classmethod
    def from_fovy(cls, width_px: int, height_px: int, fovy_deg: float, rotation_car_from_cam, position_in_car_m,
                  height_above_ground_m: float) -> "PinholeCamera":
        """Square pixels, principal point at the image centre, vertical field of view ``fovy_deg``."""
        if not (0.0 < fovy_deg < 180.0):
            raise ValueError(f"fovy_deg={fovy_deg!r}: allowed range (0, 180)")
        f = 0.5 * height_px / math.tan(math.radians(fovy_deg) / 2.0)
        return cls(int(width_px), int(height_px), f, f, 0.5 * width_px, 0.5 * height_px,
                   tuple(map(tuple, np.asarray(rotation_car_from_cam, dtype=float))),
                   tuple(np.asarray(position_in_car_m, dtype=float)), float(height_above_ground_m))

    @property
    def K(self) -> np.ndarray:
        """3×3 intrinsic matrix."""
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])

    @property
    def P(self) -> np.ndarray:
        """3×4 projection matrix from the camera frame (KITTI's ``P2`` with no baseline): K·[I | 0]."""
        return np.hstack([self.K, np.zeros((3, 1))])

    @property
    def pitch_rad(self) -> float:
        """Downward pitch of the optical axis relative to the vehicle's x–y plane, rad."""
        z_axis = np.asarray(self.rotation_car_from_cam)[:, 2]
        return float(math.asin(max(-1.0, min(1.0, -z_axis[2]))))

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N×2) of camera-frame points (N×3, z > 0)."""
        pts = np.atleast_2d(np.asarray(points_cam, dtype=float))
        uvw = pts @ self.K.T
        return uvw[:, :2] / uvw[:, 2:3]

    def to_dict(self) -> dict:
        """JSON-ready description (intrinsics, P, pose in the car)."""
        return {"width_px": self.width_px, "height_px": self.height_px, "fx_px": self.fx_px, "fy_px": self.fy_px,
                "cx_px": self.cx_px, "cy_px": self.cy_px, "P": self.P.tolist(),
                "rotation_car_from_cam": [list(r) for r in self.rotation_car_from_cam],
                "position_in_car_m": list(self.position_in_car_m),
                "height_above_ground_m": self.height_above_ground_m, "pitch_rad": self.pitch_rad}

    @classmethod
    def from_dict(cls, d: dict) -> "PinholeCamera":
        """Inverse of :meth:`to_dict` (unknown keys other than the derived ones are errors)."""
        derived = {"P", "pitch_rad"}
        fields = {"width_px", "height_px", "fx_px", "fy_px", "cx_px", "cy_px", "rotation_car_from_cam",
                  "position_in_car_m", "height_above_ground_m"}
        unknown = set(d) - fields - derived
        if unknown:
            raise ValueError(f"unknown camera keys {sorted(unknown)}; allowed {sorted(fields | derived)}")
        missing = fields - set(d)
        if missing:
            raise ValueError(f"camera description lacks {sorted(missing)}")
        return cls(int(d["width_px"]), int(d["height_px"]), float(d["fx_px"]), float(d["fy_px"]),
                   float(d["cx_px"]), float(d["cy_px"]), tuple(map(tuple, d["rotation_car_from_cam"])),
                   tuple(d["position_in_car_m"]), float(d["height_above_ground_m"]))


def box_corners(center: np.ndarray, dims_hwl: tuple[float, float, float], rotation_y: float) -> np.ndarray:
    """The 8 corners (8×3) of a KITTI-style 3D box in the camera frame.

    ``center`` is the box's geometric centre; ``dims_hwl`` (height, width, length); the length axis
    points along (cos ry, 0, −sin ry) in the camera frame (KITTI ``rotation_y``).
    """
    h, w, l = dims_hwl
    x = np.array([1, 1, 1, 1, -1, -1, -1, -1]) * l / 2
    y = np.array([1, -1, 1, -1, 1, -1, 1, -1]) * h / 2
    z = np.array([1, 1, -1, -1, 1, 1, -1, -1]) * w / 2
    c, s = math.cos(rotation_y), math.sin(rotation_y)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return (rot @ np.vstack([x, y, z])).T + np.asarray(center, dtype=float)


