"""Monocular range cues for a pedestrian's 2D box, their error models, and their fusion (pure numpy).

Every cue gives the *horizontal range* from the camera's optical centre to the pedestrian's vertical
axis (m) along the azimuth of the box centre, with a variance from a stated error model:

``ground_plane``
    The ray through the box's bottom-centre pixel meets the flat road ``H`` below the camera (the
    camera's full pitch and roll from its calibrated rotation in the car are used). The lowest visible
    point is the near edge of the feet, not the body axis: ``contact_offset_m`` is added. First-order error:
    ``σ_r ≈ r² / (f·H) · sqrt(σ_v² + (f·σ_pitch)²)`` with ``σ_v`` the bottom-edge noise (px) and
    ``σ_pitch`` the unknown ego pitch (rad; braking dives the car). Invalid when the box touches the
    bottom of the image or the ray does not point below the horizon.
``height_prior``
    Depth ``z = f·H_ped / h_px`` with a prior standing height. Relative error
    ``sqrt((σ_H/H)² + (σ_h/h)²)`` — the human height spread (≈ 6 % for adults) plus the box-height noise.
    Invalid for boxes truncated at the top or bottom; biased for children (the fusion's consistency test
    drops it when it disagrees with the other cues).
``box3d``
    The Mousavian 2D–3D solution (the box centre from the solver; its dimensions come from the CNN).
    Relative error ``sqrt(σ_dim² + (σ_h/h)²)`` with ``σ_dim`` the CNN's height error (relative).
    Invalid when the box is truncated.

:func:`fuse` takes the inverse-variance weighted mean of the valid cues after dropping any cue whose
normalised disagreement with the weighted mean of the others exceeds ``gate_sigma``.

Box-edge noise of a detector box: ``σ_edge = hypot(edge_floor_px, edge_rel · h_px)`` per edge.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from perception.camera_model import PinholeCamera

CUES = ("ground_plane", "height_prior", "box3d")
"""Names of the range cues, in the order the fusion lists them."""


@dataclass(frozen=True)
class RangeErrorModel:
    """Error-model constants of the cues (see the module docstring for the formulas).

    Parameters
    ----------
    edge_floor_px : float
        Box-edge noise floor of the detector, px.
    edge_rel : float
        Box-edge noise as a share of the box height (loose/tight boxes), 1.
    pitch_std_rad : float
        Unknown ego pitch relative to the calibration (braking dive, road grade), rad.
    prior_height_m : float
        Prior standing height of a pedestrian (ISO 3411 adult 1.80 m), m.
    prior_height_rel_std : float
        Relative spread of that height, 1.
    dim_rel_std : float
        Relative error of the 3D-box network's height estimate, 1.
    gate_sigma : float
        A cue more than this many standard deviations from the others' fused value is dropped.
    bottom_margin_px : float
        Boxes whose bottom edge is closer than this to the image's bottom are truncated, px.
    contact_offset_m : float
        Distance from the near edge of the feet (the box's bottom edge) to the body axis, m. 0.20 m:
        measured in the twin with exact boxes of a standing adult at 5–25 m (the ground-plane range read
        0.20 m short at every range); a real person's toes sit about as far in front of the ankles.
    """

    edge_floor_px: float = 1.0
    edge_rel: float = 0.02
    pitch_std_rad: float = math.radians(0.3)
    prior_height_m: float = 1.80
    prior_height_rel_std: float = 0.06
    dim_rel_std: float = 0.05
    gate_sigma: float = 3.0
    bottom_margin_px: float = 2.0
    contact_offset_m: float = 0.20

    def __post_init__(self) -> None:
        for name in ("edge_floor_px", "edge_rel", "pitch_std_rad", "prior_height_m", "prior_height_rel_std",
                     "dim_rel_std", "gate_sigma", "bottom_margin_px", "contact_offset_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"range error model {name}={v!r}: must be finite and ≥ 0")
        if self.prior_height_m <= 0.0 or self.gate_sigma <= 0.0:
            raise ValueError("range error model prior_height_m and gate_sigma must be > 0")

    def edge_std_px(self, box_height_px: float) -> float:
        """Noise of one box edge, px."""
        return math.hypot(self.edge_floor_px, self.edge_rel * box_height_px)


@dataclass(frozen=True)
class RangeCue:
    """One range estimate: ``range_m`` (horizontal, camera to pedestrian axis), its variance, validity."""

    source: str
    range_m: float
    variance_m2: float
    valid: bool
    reason: str = ""

    @property
    def std_m(self) -> float:
        """Standard deviation, m."""
        return math.sqrt(self.variance_m2) if self.valid else math.inf


def _invalid(source: str, reason: str) -> RangeCue:
    return RangeCue(source, math.nan, math.inf, False, reason)


def _check_box(box) -> np.ndarray:
    b = np.asarray(box, dtype=float).reshape(-1)
    if b.shape != (4,) or not np.all(np.isfinite(b)):
        raise ValueError(f"box={box!r}: must be 4 finite numbers [x_min, y_min, x_max, y_max] px")
    if not (b[2] > b[0] and b[3] > b[1]):
        raise ValueError(f"box={box!r}: needs x_max > x_min and y_max > y_min")
    return b


def ray_car(camera: PinholeCamera, u_px: float, v_px: float) -> np.ndarray:
    """Direction (unnormalised, 3,) in the car frame of the pixel ray through (u, v)."""
    d_cam = np.array([(u_px - camera.cx_px) / camera.fx_px, (v_px - camera.cy_px) / camera.fy_px, 1.0])
    return np.asarray(camera.rotation_car_from_cam, dtype=float) @ d_cam


def azimuth_rad(camera: PinholeCamera, box) -> float:
    """Azimuth (car frame, left positive) of the box centre's ray, rad."""
    b = _check_box(box)
    d = ray_car(camera, 0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3]))
    return math.atan2(d[1], d[0])


def ground_plane_range(camera: PinholeCamera, box, model: RangeErrorModel = RangeErrorModel()) -> RangeCue:
    """Range from the box's bottom-centre pixel meeting the road plane."""
    b = _check_box(box)
    if b[3] >= camera.height_px - model.bottom_margin_px:
        return _invalid("ground_plane", "box touches the image bottom (feet not visible)")
    d = ray_car(camera, 0.5 * (b[0] + b[2]), b[3])
    if d[2] >= -1e-6:
        return _invalid("ground_plane", "bottom edge at or above the horizon")
    h_cam = camera.height_above_ground_m
    t = h_cam / -d[2]
    r = t * math.hypot(d[0], d[1]) + model.contact_offset_m
    f = camera.fy_px
    sigma_v = model.edge_std_px(b[3] - b[1])
    std = r * r / (f * h_cam) * math.hypot(sigma_v, f * model.pitch_std_rad)
    return RangeCue("ground_plane", r, std * std, True)


def _horizontal_range_of_depth(camera: PinholeCamera, b: np.ndarray, depth_m: float) -> float:
    """Horizontal range of the box centre's ray point at camera depth ``depth_m``."""
    u, v = 0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3])
    p_cam = depth_m * np.array([(u - camera.cx_px) / camera.fx_px, (v - camera.cy_px) / camera.fy_px, 1.0])
    p_car = np.asarray(camera.rotation_car_from_cam, dtype=float) @ p_cam
    return float(math.hypot(p_car[0], p_car[1]))


def _vertically_truncated(camera: PinholeCamera, b: np.ndarray, margin_px: float) -> bool:
    return b[1] <= margin_px or b[3] >= camera.height_px - margin_px


def height_prior_range(camera: PinholeCamera, box, model: RangeErrorModel = RangeErrorModel()) -> RangeCue:
    """Range from the box height and a prior pedestrian height."""
    b = _check_box(box)
    if _vertically_truncated(camera, b, model.bottom_margin_px):
        return _invalid("height_prior", "box truncated at the top or bottom of the image")
    h_px = b[3] - b[1]
    depth = camera.fy_px * model.prior_height_m / h_px
    r = _horizontal_range_of_depth(camera, b, depth)
    rel = math.hypot(model.prior_height_rel_std, model.edge_std_px(h_px) * math.sqrt(2.0) / h_px)
    return RangeCue("height_prior", r, (rel * r) ** 2, True)


def box3d_range(camera: PinholeCamera, box, center_cam_m, truncated: bool,
                model: RangeErrorModel = RangeErrorModel()) -> RangeCue:
    """Range of a 3D-box solution (centre in the camera frame)."""
    b = _check_box(box)
    if truncated or _vertically_truncated(camera, b, model.bottom_margin_px):
        return _invalid("box3d", "box truncated")
    c = np.asarray(center_cam_m, dtype=float).reshape(3)
    if not np.all(np.isfinite(c)) or c[2] <= 0.0:
        return _invalid("box3d", "solver gave no point in front of the camera")
    p_car = np.asarray(camera.rotation_car_from_cam, dtype=float) @ c
    r = float(math.hypot(p_car[0], p_car[1]))
    h_px = b[3] - b[1]
    rel = math.hypot(model.dim_rel_std, model.edge_std_px(h_px) * math.sqrt(2.0) / h_px)
    return RangeCue("box3d", r, (rel * r) ** 2, True)


def fuse(cues: list[RangeCue], model: RangeErrorModel = RangeErrorModel()) -> RangeCue:
    """Inverse-variance fusion of the valid cues with a leave-one-out consistency gate.

    With three or more valid cues, the cue with the largest normalised disagreement from the fusion of
    the others is dropped if it exceeds ``gate_sigma`` (once). With two cues that disagree, the one with
    the smaller variance is kept.
    """
    valid = [c for c in cues if c.valid and math.isfinite(c.range_m) and c.variance_m2 > 0]
    if not valid:
        return _invalid("fused", "no valid cue")

    def combine(cs: list[RangeCue]) -> tuple[float, float]:
        w = np.array([1.0 / c.variance_m2 for c in cs])
        return float(np.dot(w, [c.range_m for c in cs]) / w.sum()), float(1.0 / w.sum())

    if len(valid) >= 2:
        worst, worst_z = None, model.gate_sigma
        for i, c in enumerate(valid):
            others = valid[:i] + valid[i + 1:]
            r_o, v_o = combine(others)
            z = abs(c.range_m - r_o) / math.sqrt(c.variance_m2 + v_o)
            if z > worst_z:
                worst, worst_z = i, z
        if worst is not None:
            if len(valid) == 2:
                valid = [min(valid, key=lambda c: c.variance_m2)]
            else:
                valid = valid[:worst] + valid[worst + 1:]
    r, var = combine(valid)
    return RangeCue("fused", r, var, True, "+".join(c.source for c in valid))


def position_car_m(camera: PinholeCamera, box, cue: RangeCue, azimuth_std_rad: float | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Car-frame ground position (x forward, y left; m) of a ranged box and its 2×2 covariance (m²)."""
    b = _check_box(box)
    if not cue.valid:
        raise ValueError(f"cue {cue.source!r} is not valid: {cue.reason}")
    az = azimuth_rad(camera, b)
    if azimuth_std_rad is None:
        azimuth_std_rad = RangeErrorModel().edge_std_px(b[3] - b[1]) / camera.fx_px
    cam_xy = np.asarray(camera.position_in_car_m, dtype=float)[:2]
    u = np.array([math.cos(az), math.sin(az)])
    n = np.array([-u[1], u[0]])
    pos = cam_xy + cue.range_m * u
    cov = cue.variance_m2 * np.outer(u, u) + (cue.range_m * azimuth_std_rad) ** 2 * np.outer(n, n)
    return pos, cov
