"""Classical lane-marking detector: bird's-eye view, white-marking ridges, coupled window search,
robust quadratic boundaries in the vehicle frame (pure numpy/OpenCV).

The paper used YOLOP for the drivable area and lanes; its weights cannot be had offline here, so this
is a geometric pipeline that needs only the calibrated camera (:class:`~perception.camera_model.PinholeCamera`):

1. **Inverse perspective mapping.** A grid on the (flat) road, ``x`` forward from ``x_min_m`` to
   ``x_max_m`` and ``y`` left within ``±y_half_range_m`` of the vehicle origin, is projected into the
   image with the camera's pose (and, optionally, the car's pitch); ``cv2.remap`` samples the grey image
   there. Pixels outside the image or under ``ignore_mask`` (the car's own body) are invalid.
2. **Marking ridges.** Along each grid row the grey level is compared with the mean of a band on either
   side of it (``side_offset_m`` away, ``side_width_m`` wide). The ridge response is the smaller of the
   two differences: positive only for something brighter than the asphalt on *both* sides and narrower
   than the gap — a painted line, not a sidewalk or the sky. A pixel is a marking if its response exceeds
   ``min_contrast_dn`` and ``min_contrast_ratio`` × the local background, so the same thresholds work in
   daylight and at dusk.
3. **Coupled window search.** From the prior (the filter's estimate, or a centred straight lane), the
   two boundaries are followed outwards in ``chunk_m`` steps. Each step searches, per grid row, the
   strongest marking within a window around the prediction of a joint model (shared heading and
   curvature, one lateral offset per boundary, a soft prior on the lane width) refitted after every step;
   the window half-width is three standard deviations of that prediction (clipped). A dashed line's
   gaps are bridged by the model, which the solid line keeps in shape.
4. **Robust boundary fit.** Each boundary is a quadratic ``y = c0 + c1·x + c2·x²`` (vehicle frame, m);
   the two are fitted together (Huber-weighted least squares) sharing ``c1`` and ``c2`` — lane lines are
   parallel — with their own ``c0`` and a soft prior on the width. A point's weight falls with distance
   (``point_std_m · (1 + (x / point_std_range_m)²)``). A boundary takes part, and is *valid*, with
   ``min_points`` points over ``min_span_m`` and a weighted RMS residual within ``max_residual_m``; with
   one valid boundary the other is the valid one shifted by the prior (last, or nominal) lane width.
   The lane centre is the average of the two boundaries.

Why the look-ahead stops at 15 m by default: in the twin's renders the road texture is mip-mapped, so
beyond ~12 m a thin line is drawn where its coarse mip texel is, up to ~0.3 m from where it is painted
(measured: the dashed centre line at 19–24 m appears 0.15–0.27 m to the right). Near points are good
to ~2 cm.

Signs (vehicle frame x forward, y left): ``offset_m`` > 0 when the vehicle origin is left of the lane
centre, ``heading_rad`` > 0 when the car is yawed left of the lane tangent, ``curvature_1pm`` > 0 for a
lane turning left. All are evaluated at the vehicle origin (x = 0, mid-wheelbase).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from controllers.common import check_ranges
from perception.camera_model import PinholeCamera




@dataclass(frozen=True)
class LaneDetectorConfig:
    """Tuning of :class:`LaneDetector` (lengths in m, grey levels in digital numbers 0–255).

    Parameters
    ----------
    x_min_m, x_max_m : float
        Look-ahead range of the bird's-eye grid, from the vehicle origin, m.
    y_half_range_m : float
        The grid spans ``±y_half_range_m`` laterally, m (room for curves: x²/2R = 3 m at 30 m, R 150 m).
    bev_dx_m, bev_dy_m : float
        Grid spacing along and across the road, m.
    side_offset_m, side_width_m : float
        The ridge filter compares each pixel with the mean of bands ``side_offset_m`` to
        ``side_offset_m + side_width_m`` to its left and right, m.
    pre_blur_px : float
        Std of a Gaussian blur of the grey image before the mapping, px (0: none).
    ridge_scales : tuple[float, ...]
        The ridge filter runs with the side bands scaled by each of these factors (far markings are
        blurred wider than they are painted); the strongest relative response counts.
    min_contrast_dn : float
        Least ridge response of a marking pixel, DN.
    min_contrast_ratio : float
        Least ridge response relative to the brighter side band (the local asphalt).
    nominal_lane_width_m : float
        Lane width used when nothing better is known, m.
    lane_width_range_m : tuple[float, float]
        A measured width outside this range invalidates the observation, m.
    chunk_m : float
        Step of the outward window search, m.
    seed_margin_m : float
        Upper clip of the search window's half-width, m (also the first window with no prior).
    min_margin_m : float
        Lower clip of the search window's half-width, m.
    point_std_m : float
        Assumed lateral noise of one marking point near the car, m (weights of the fits).
    point_std_range_m : float
        The noise grows as ``point_std_m · (1 + (x / point_std_range_m)²)`` with the distance ``x``: a
        pixel's footprint along the road grows as x², and the far markings are blurred and less sure, m.
    min_points : int
        Points needed for a boundary to be valid.
    min_span_m : float
        Longitudinal extent of the points needed for a boundary to be valid, m.
    max_residual_m : float
        Largest RMS fit residual of a valid boundary (inliers, weighted like the fit), m.
    width_prior_std_m : float
        Std of the soft prior tying the two boundaries' distance to the prior (or nominal) width, m.
    huber_k : float
        Huber threshold of the robust fit, in point standard deviations.
    curvature_prior_std_1pm2 : float
        Std of the soft prior pulling each boundary's ``c2`` towards the prior's (regularises short
        spans), 1/m.
    """

    x_min_m: float = 4.0
    x_max_m: float = 15.0
    y_half_range_m: float = 7.0
    bev_dx_m: float = 0.2
    bev_dy_m: float = 0.04
    side_offset_m: float = 0.2
    side_width_m: float = 0.3
    pre_blur_px: float = 1.0
    ridge_scales: tuple[float, ...] = (1.0, 2.0, 4.0)
    min_contrast_dn: float = 4.0
    min_contrast_ratio: float = 0.12
    nominal_lane_width_m: float = 3.6
    lane_width_range_m: tuple[float, float] = (2.8, 4.4)
    chunk_m: float = 2.0
    seed_margin_m: float = 1.2
    min_margin_m: float = 0.25
    point_std_m: float = 0.02
    point_std_range_m: float = 6.0
    min_points: int = 8
    min_span_m: float = 2.5
    max_residual_m: float = 0.08
    width_prior_std_m: float = 0.15
    huber_k: float = 1.5
    curvature_prior_std_1pm2: float = 0.01

    def __post_init__(self) -> None:
        check_ranges("lane detector", self, {
            "x_min_m": (0.5, 50.0), "x_max_m": (2.0, 100.0), "y_half_range_m": (2.0, 20.0),
            "bev_dx_m": (0.02, 2.0), "pre_blur_px": (0.0, 10.0), "bev_dy_m": (0.005, 0.2), "side_offset_m": (0.05, 1.0),
            "side_width_m": (0.02, 1.0), "min_contrast_dn": (0.0, 255.0), "min_contrast_ratio": (0.0, 10.0),
            "nominal_lane_width_m": (2.0, 6.0), "chunk_m": (0.2, 20.0), "seed_margin_m": (0.1, 3.0),
            "min_margin_m": (0.02, 3.0), "point_std_m": (0.001, 1.0), "point_std_range_m": (1.0, 1000.0), "min_points": (3, 10_000),
            "min_span_m": (0.0, 100.0), "max_residual_m": (0.001, 2.0), "huber_k": (0.1, 10.0), "width_prior_std_m": (0.001, 5.0),
            "curvature_prior_std_1pm2": (1e-6, 10.0)})
        if self.x_max_m <= self.x_min_m + 1.0:
            raise ValueError(f"lane detector x_max_m={self.x_max_m!r}: allowed range (x_min_m + 1, 100] "
                             f"with x_min_m={self.x_min_m!r}")
        if self.min_margin_m > self.seed_margin_m:
            raise ValueError(f"lane detector min_margin_m={self.min_margin_m!r}: allowed range "
                             f"[0.02, seed_margin_m={self.seed_margin_m!r}]")
        if not (len(self.ridge_scales) >= 1 and all(isinstance(k, (int, float)) and math.isfinite(k)
                                                    and 0.5 <= k <= 10.0 for k in self.ridge_scales)):
            raise ValueError(f"lane detector ridge_scales={self.ridge_scales!r}: one or more factors, each in "
                             f"[0.5, 10]")
        if int(self.min_points) != self.min_points:
            raise ValueError(f"lane detector min_points={self.min_points!r}: must be an integer in [3, 10000]")
        lo, hi = self.lane_width_range_m
        if not (math.isfinite(lo) and math.isfinite(hi) and 1.0 <= lo < self.nominal_lane_width_m < hi <= 8.0):
            raise ValueError(f"lane detector lane_width_range_m={self.lane_width_range_m!r}: allowed "
                             f"1 ≤ lo < nominal_lane_width_m < hi ≤ 8 m")


@dataclass(frozen=True)
class BoundaryFit:
    """One lane boundary ``y = c0 + c1·x + c2·x²`` in the vehicle frame (m).

    Parameters
    ----------
    coeffs : tuple[float, float, float]
        ``(c0, c1, c2)``: lateral position at the vehicle origin (m), slope (—), half the curvature (1/m).
    valid : bool
        Fitted from its own markings (False: derived from the other boundary, or nothing found).
    n_points : int
        Marking points found for this boundary.
    span_m : float
        Longitudinal extent of those points, m.
    residual_m : float
        RMS residual of the inliers about the fit, m (nan with no fit).
    points_xy_m : np.ndarray
        The points (N×2, x and y in m), for overlays.
    """

    coeffs: tuple[float, float, float]
    valid: bool
    n_points: int
    span_m: float
    residual_m: float
    points_xy_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), repr=False, compare=False)

    def y_at(self, x_m) -> np.ndarray:
        """Lateral position (m) of the boundary at ``x_m``."""
        c0, c1, c2 = self.coeffs
        x = np.asarray(x_m, dtype=float)
        return c0 + c1 * x + c2 * x * x


@dataclass(frozen=True)
class LaneObservation:
    """What one frame says about the ego lane (vehicle frame; see the module docstring for signs).

    Parameters
    ----------
    valid : bool
        At least one boundary was found and the lane width is plausible.
    offset_m : float
        Lateral position of the vehicle origin relative to the lane centre, m (> 0: car left of centre).
    heading_rad : float
        Car heading relative to the lane tangent, rad (> 0: car yawed left).
    curvature_1pm : float
        Lane curvature, 1/m (> 0: lane turns left).
    lane_width_m : float
        Distance between the boundaries at the vehicle origin, m (nominal if only one was seen).
    left_valid, right_valid : bool
        Which boundaries were fitted from their own markings.
    left, right : BoundaryFit
        The boundary polynomials (derived ones included), point counts, residuals.
    offset_std_m, heading_std_rad, curvature_std_1pm : float
        1-σ uncertainty of the three lane values from the fits' covariance (measurement noise).
    x_range_m : tuple[float, float]
        Look-ahead range of the bird's-eye grid used, m.
    """

    valid: bool
    offset_m: float
    heading_rad: float
    curvature_1pm: float
    lane_width_m: float
    left_valid: bool
    right_valid: bool
    left: BoundaryFit
    right: BoundaryFit
    offset_std_m: float
    heading_std_rad: float
    curvature_std_1pm: float
    x_range_m: tuple[float, float]

    @property
    def left_n_points(self) -> int:
        """Points found on the left boundary."""
        return self.left.n_points

    @property
    def right_n_points(self) -> int:
        """Points found on the right boundary."""
        return self.right.n_points

    @property
    def left_residual_m(self) -> float:
        """RMS fit residual of the left boundary, m."""
        return self.left.residual_m

    @property
    def right_residual_m(self) -> float:
        """RMS fit residual of the right boundary, m."""
        return self.right.residual_m

    def centre_coeffs(self) -> tuple[float, float, float]:
        """Lane-centre polynomial ``(c0, c1, c2)``: the average of the two boundaries."""
        return tuple(0.5 * (a + b) for a, b in zip(self.left.coeffs, self.right.coeffs))


def lane_values_from_coeffs(c0: float, c1: float, c2: float) -> tuple[float, float, float]:
    """(offset_m, heading_rad, curvature_1pm) of a lane-centre polynomial ``y = c0 + c1·x + c2·x²``.

    The offset is the perpendicular distance from the vehicle origin to the centre line (> 0: the origin
    is left of it), the heading ``−atan(c1)``, the curvature ``2·c2 / (1 + c1²)^1.5``.
    """
    heading = -math.atan(c1)
    return -c0 * math.cos(heading), heading, 2.0 * c2 / (1.0 + c1 * c1) ** 1.5


def coeffs_from_lane_values(offset_m: float, heading_rad: float, curvature_1pm: float) -> tuple[float, float, float]:
    """Inverse of :func:`lane_values_from_coeffs` (to the same approximation)."""
    c1 = -math.tan(heading_rad)
    return -offset_m / math.cos(heading_rad), c1, 0.5 * curvature_1pm * (1.0 + c1 * c1) ** 1.5


def _wls(a: np.ndarray, y: np.ndarray, w: np.ndarray, prior_rows: np.ndarray | None = None,
         prior_vals: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Weighted least squares with optional pseudo-observations (already scaled by their 1/σ).

    Returns the solution and its covariance ``(AᵀWA + ΛᵀΛ)⁻¹`` (weights are 1/σ²)."""
    sw = np.sqrt(w)
    aa, yy = a * sw[:, None], y * sw
    if prior_rows is not None:
        aa = np.vstack([aa, prior_rows])
        yy = np.concatenate([yy, prior_vals])
    normal = aa.T @ aa
    cov = np.linalg.pinv(normal)
    return cov @ (aa.T @ yy), cov


class LaneDetector:
    """Detect the ego lane's boundaries in RGB frames of one calibrated camera.

    Parameters
    ----------
    camera : PinholeCamera
        Intrinsics and pose in the vehicle frame (as in ``perception.camera_model``).
    config : LaneDetectorConfig
        Tuning (defaults suit the twin's 640×360 roof camera).
    ignore_mask : np.ndarray or None
        H×W boolean image of pixels to ignore (e.g. the car's own body in view).
    """

    def __init__(self, camera: PinholeCamera, config: LaneDetectorConfig = LaneDetectorConfig(),
                 ignore_mask: np.ndarray | None = None) -> None:
        self.camera, self.config = camera, config
        if ignore_mask is not None:
            ignore_mask = np.asarray(ignore_mask, dtype=bool)
            if ignore_mask.shape != (camera.height_px, camera.width_px):
                raise ValueError(f"ignore_mask shape {ignore_mask.shape}: must be "
                                 f"({camera.height_px}, {camera.width_px}) like the camera")
        self._keep = None if ignore_mask is None else (~ignore_mask).astype(np.uint8)
        c = config
        self.xs_m = np.arange(c.x_min_m, c.x_max_m + 1e-9, c.bev_dx_m)
        n_half = int(round(c.y_half_range_m / c.bev_dy_m))
        self.ys_m = np.arange(-n_half, n_half + 1) * c.bev_dy_m
        self._scales = [(max(1, int(round(k * c.side_offset_m / c.bev_dy_m))),
                         max(1, int(round(k * c.side_width_m / c.bev_dy_m)))) for k in c.ridge_scales]
        self._maps: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    # ------------------------------------------------------------------ geometry
    def ground_to_pixels(self, x_m, y_m, pitch_rad: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixel coordinates (u, v) of flat-road points at vehicle-frame (x, y) and whether each is in front.

        ``pitch_rad`` is the car's nose-down pitch relative to the road (rotation about the vehicle origin).
        """
        cam = self.camera
        x = np.asarray(x_m, dtype=float)
        y = np.broadcast_to(np.asarray(y_m, dtype=float), x.shape)
        pos = np.asarray(cam.position_in_car_m, dtype=float)
        z = np.full(x.shape, pos[2] - cam.height_above_ground_m)
        if pitch_rad:
            cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
            x, z = x * cp - z * sp, x * sp + z * cp
        rot = np.asarray(cam.rotation_car_from_cam, dtype=float)
        d = np.stack([x - pos[0], y - pos[1], z - pos[2]], axis=-1) @ rot  # camera frame
        zc = d[..., 2]
        front = zc > 0.05
        zs = np.where(front, zc, np.nan)
        return cam.fx_px * d[..., 0] / zs + cam.cx_px, cam.fy_px * d[..., 1] / zs + cam.cy_px, front

    def _bev_maps(self, pitch_rad: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        key = round(float(pitch_rad), 5)
        maps = self._maps.get(key)
        if maps is None:
            gx, gy = np.meshgrid(self.xs_m, self.ys_m, indexing="ij")
            u, v, front = self.ground_to_pixels(gx, gy, key)
            w, h = self.camera.width_px, self.camera.height_px
            inside = front & (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
            # pixel (i, j) covers [i, i+1): its centre, where remap samples, is at continuous i + 0.5
            mx = np.where(inside, u - 0.5, -10.0).astype(np.float32)
            my = np.where(inside, v - 0.5, -10.0).astype(np.float32)
            if self._keep is not None:
                keep = cv2.remap(self._keep, mx, my, cv2.INTER_NEAREST, borderValue=0) > 0
                inside &= keep
            if len(self._maps) > 64:
                self._maps.clear()
            maps = self._maps[key] = (mx, my, inside)
        return maps

    def birds_eye(self, rgb: np.ndarray, pitch_rad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Grey bird's-eye view (rows: ``xs_m``, columns: ``ys_m``, float32 DN) and its validity mask."""
        if rgb.ndim != 3 or rgb.shape[:2] != (self.camera.height_px, self.camera.width_px):
            raise ValueError(f"frame shape {rgb.shape}: must be ({self.camera.height_px}, "
                             f"{self.camera.width_px}, 3) like the camera")
        grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
        if self.config.pre_blur_px > 0:  # the near grid undersamples the image: average the pixel noise first
            grey = cv2.GaussianBlur(grey, (0, 0), self.config.pre_blur_px)
        mx, my, inside = self._bev_maps(pitch_rad)
        bev = cv2.remap(grey, mx, my, cv2.INTER_LINEAR, borderValue=0).astype(np.float32)
        return bev, inside

    def ridge_response(self, bev: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Relative ridge response (response / local background, the best over the scales) of every
        bird's-eye pixel and the boolean marking mask."""
        c = self.config
        img = np.where(valid, bev, 0.0).astype(np.float64)
        cnt = valid.astype(np.float64)
        n = img.shape[1]
        pad = max(o + s for o, s in self._scales) + 1
        ci = np.pad(np.cumsum(np.pad(img, ((0, 0), (1, 0))), axis=1), ((0, 0), (pad, pad)), mode="edge")
        cc = np.pad(np.cumsum(np.pad(cnt, ((0, 0), (1, 0))), axis=1), ((0, 0), (pad, pad)), mode="edge")
        j = np.arange(n) + pad  # index into the padded cumulative sums; cum[k] = sum of columns < k

        def band(lo, hi):  # mean over columns [j+lo, j+hi)
            si = ci[:, j + hi] - ci[:, j + lo]
            sc = cc[:, j + hi] - cc[:, j + lo]
            return si / np.maximum(sc, 1.0), sc >= 0.8 * (hi - lo)

        best = np.zeros_like(img)
        mark = np.zeros(img.shape, dtype=bool)
        for o, s in self._scales:
            left, lok = band(-o - s, -o)
            right, rok = band(o + 1, o + 1 + s)
            resp = np.minimum(img - left, img - right)
            ok = valid & lok & rok
            resp = np.where(ok, resp, 0.0)
            bg = np.maximum(np.maximum(left, right), 1.0)
            mark |= ok & (resp > c.min_contrast_dn) & (resp > c.min_contrast_ratio * bg)
            best = np.maximum(best, resp / bg)
        # a marking is at least ~3 grid cells wide: drop single-cell speckle of the asphalt texture
        mark = cv2.morphologyEx(mark.astype(np.uint8), cv2.MORPH_OPEN, np.ones((1, 3), np.uint8)) > 0
        return best.astype(np.float32), mark

    # ------------------------------------------------------------------ search and fit
    def point_std_m(self, x_m) -> np.ndarray:
        """Assumed lateral std (m) of a marking point found ``x_m`` ahead."""
        c = self.config
        x = np.asarray(x_m, dtype=float)
        return c.point_std_m * (1.0 + (x / c.point_std_range_m) ** 2)

    def _prior_model(self, prior) -> tuple[np.ndarray, np.ndarray, bool]:
        """Joint-model prior: mean ``[c0L, c0R, c1, c2]``, its stds and whether it came from a prior."""
        c = self.config
        width = c.nominal_lane_width_m
        if prior is None:
            mean = np.array([0.5 * width, -0.5 * width, 0.0, 0.0])
            std = np.array([0.5 * c.seed_margin_m, 0.5 * c.seed_margin_m, 0.06, 0.004])
            return mean, std, False
        w = getattr(prior, "lane_width_m", None)
        if w is not None and math.isfinite(w) and c.lane_width_range_m[0] <= w <= c.lane_width_range_m[1]:
            width = float(w)
        c0, c1, c2 = coeffs_from_lane_values(float(prior.offset_m), float(prior.heading_rad),
                                             float(prior.curvature_1pm))
        mean = np.array([c0 + 0.5 * width, c0 - 0.5 * width, c1, c2])
        std = np.array([0.25, 0.25, 0.03, 0.002])
        return mean, std, True

    def _joint_fit(self, pts: list[list[tuple[float, float]]], mean: np.ndarray, std: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
        """MAP fit of ``[c0L, c0R, c1, c2]`` to both boundaries' points with the prior and a width prior."""
        c = self.config
        rows, ys = [], []
        for b, side in enumerate(pts):
            for x, y in side:
                r = [0.0, 0.0, x, x * x]
                r[b] = 1.0
                rows.append(r)
                ys.append(y)
        a = np.array(rows, dtype=float).reshape(-1, 4)
        y = np.array(ys, dtype=float)
        w = 1.0 / self.point_std_m(a[:, 2]) ** 2
        width_std = 0.25 * (c.lane_width_range_m[1] - c.lane_width_range_m[0])
        prior_rows = np.vstack([np.diag(1.0 / std), np.array([[1.0, -1.0, 0.0, 0.0]]) / width_std])
        prior_vals = np.concatenate([mean / std, [(mean[0] - mean[1]) / width_std]])
        return _wls(a, y, w, prior_rows, prior_vals)

    def _search(self, bev: np.ndarray, resp: np.ndarray, mark: np.ndarray, prior
                ) -> tuple[list[list[tuple[float, float]]], np.ndarray]:
        c = self.config
        mean, std, _ = self._prior_model(prior)
        theta, cov = mean.copy(), np.diag(std ** 2)
        pts: list[list[tuple[float, float]]] = [[], []]
        xs, ys, dy = self.xs_m, self.ys_m, c.bev_dy_m
        y0 = ys[0]
        rows_per_chunk = max(1, int(round(c.chunk_m / c.bev_dx_m)))
        for start in range(0, len(xs), rows_per_chunk):
            found = False
            for i in range(start, min(start + rows_per_chunk, len(xs))):
                x = xs[i]
                row_r, row_m = resp[i], mark[i]
                if not row_m.any():
                    continue
                for b in (0, 1):
                    a = np.array([1.0 - b, float(b), x, x * x])
                    pred = float(a @ theta)
                    var = float(a @ cov @ a)
                    pt_var = float(self.point_std_m(x)) ** 2
                    margin = min(c.seed_margin_m, max(c.min_margin_m, 3.0 * math.sqrt(var + pt_var)))
                    j0 = max(0, int(math.floor((pred - margin - y0) / dy)))
                    j1 = min(len(ys), int(math.ceil((pred + margin - y0) / dy)) + 1)
                    if j1 - j0 < 3:
                        continue
                    win = np.where(row_m[j0:j1], row_r[j0:j1], 0.0)
                    k = int(np.argmax(win))
                    if win[k] <= 0.0:
                        continue
                    # the run of marking pixels around the strongest one; its intensity centroid
                    lo = hi = j0 + k
                    while lo > j0 and row_m[lo - 1]:
                        lo -= 1
                    while hi < j1 - 1 and row_m[hi + 1]:
                        hi += 1
                    prof = bev[i, lo:hi + 1].astype(np.float64)
                    wts = prof - prof.min() + 1e-3
                    y_pt = float(np.dot(wts, ys[lo:hi + 1]) / wts.sum())
                    pts[b].append((float(x), y_pt))
                    found = True
            if found:
                theta, cov = self._joint_fit(pts, mean, std)
        return pts, theta

    def _final_fit(self, pts: list[np.ndarray], use: tuple[bool, bool], width_m: float, c2_prior: float
                   ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
        """Huber-IRLS fit of ``[c0L, c0R, c1, c2]`` to the points of the boundaries in ``use``, with a soft
        prior on the width (``width_m``) and the curvature; returns the solution, its covariance and each
        boundary's residuals (m)."""
        c = self.config
        rows, ys = [], []
        for b, p in enumerate(pts):
            if use[b] and len(p):
                a = np.zeros((len(p), 4))
                a[:, b] = 1.0
                a[:, 2], a[:, 3] = p[:, 0], p[:, 0] ** 2
                rows.append(a)
                ys.append(p[:, 1])
        a = np.vstack(rows)
        y = np.concatenate(ys)
        sig = self.point_std_m(a[:, 2])
        prior_rows = np.array([[1.0 / c.width_prior_std_m, -1.0 / c.width_prior_std_m, 0.0, 0.0],
                               [0.0, 0.0, 1.0 / 0.5, 0.0],
                               [0.0, 0.0, 0.0, 1.0 / c.curvature_prior_std_1pm2]])
        prior_vals = np.array([width_m / c.width_prior_std_m, 0.0, c2_prior / c.curvature_prior_std_1pm2])
        w = 1.0 / sig ** 2
        for _ in range(6):
            theta, cov = _wls(a, y, w, prior_rows, prior_vals)
            r = np.abs(y - a @ theta) / sig
            w = np.where(r <= c.huber_k, 1.0, c.huber_k / np.maximum(r, 1e-12)) / sig ** 2
        resid = []
        for b, p in enumerate(pts):
            if len(p) == 0:
                resid.append(np.zeros(0))
                continue
            x = p[:, 0]
            resid.append(p[:, 1] - (theta[b] + theta[2] * x + theta[3] * x * x))
        return theta, cov, resid

    def _boundary_quality(self, p: np.ndarray, res: np.ndarray) -> tuple[int, float, float]:
        """(inliers, span m, weighted RMS residual m) of one boundary's points about a fit."""
        c = self.config
        if len(p) == 0:
            return 0, 0.0, math.nan
        sig = self.point_std_m(p[:, 0])
        inl = np.abs(res) <= 3.0 * c.huber_k * sig
        if not inl.any():
            return 0, 0.0, math.inf
        wi = 1.0 / sig[inl] ** 2
        rms = float(np.sqrt(np.sum(wi * res[inl] ** 2) / np.sum(wi)))
        return int(inl.sum()), float(np.ptp(p[inl, 0])), rms

    def detect(self, rgb: np.ndarray, pitch_rad: float = 0.0, prior=None) -> LaneObservation:
        """Find the ego lane in one RGB frame.

        Parameters
        ----------
        rgb : np.ndarray
            H×W×3 uint8 RGB frame of ``camera``.
        pitch_rad : float
            The car's nose-down pitch relative to the road, rad (0: as calibrated at rest).
        prior : object or None
            Anything with ``offset_m``, ``heading_rad``, ``curvature_1pm`` (and optionally
            ``lane_width_m``) — e.g. the lane filter's prediction for this frame — that seeds the search;
            None searches around a centred, straight lane.

        Returns
        -------
        LaneObservation
        """
        c = self.config
        bev, valid = self.birds_eye(rgb, pitch_rad)
        resp, mark = self.ridge_response(bev, valid)
        found, _ = self._search(bev, resp, mark, prior)
        pts = [np.array(p, dtype=float).reshape(-1, 2) for p in found]
        prior_mean, _, from_prior = self._prior_model(prior)
        c2_prior = float(prior_mean[3])
        lw = getattr(prior, "lane_width_m", None) if from_prior else None
        width_prior = float(lw) if lw is not None and math.isfinite(lw) and \
            c.lane_width_range_m[0] <= lw <= c.lane_width_range_m[1] else c.nominal_lane_width_m
        # a boundary takes part if it has enough points over enough length, and fits the joint model
        use = [len(p) >= c.min_points and float(np.ptp(p[:, 0])) >= c.min_span_m for p in pts]
        theta = cov = None
        quality = [(len(p), float(np.ptp(p[:, 0])) if len(p) else 0.0, math.nan) for p in pts]
        while any(use):
            theta, cov, res = self._final_fit(pts, tuple(use), width_prior, c2_prior)
            quality = [self._boundary_quality(p, r) for p, r in zip(pts, res)]
            bad = [b for b in (0, 1) if use[b] and not (quality[b][0] >= c.min_points and quality[b][1] >= c.min_span_m
                                                        and quality[b][2] <= c.max_residual_m)]
            if not bad:
                break
            worst = max(bad, key=lambda b: quality[b][2] if math.isfinite(quality[b][2]) else math.inf)
            use[worst] = False
            theta = cov = None
        fits = []
        for b in (0, 1):
            coeffs = (float(theta[b]), float(theta[2]), float(theta[3])) if theta is not None else (math.nan,) * 3
            fits.append(BoundaryFit(coeffs, bool(use[b]), len(pts[b]), quality[b][1], quality[b][2], pts[b]))
        left, right = fits
        if theta is not None:
            width = float(theta[0] - theta[1])
            offset, heading, curvature = lane_values_from_coeffs(0.5 * (theta[0] + theta[1]), theta[2], theta[3])
            j = np.array([0.5, 0.5, 0.0, 0.0])
            s_off = math.sqrt(float(j @ cov @ j))
            s_head, s_curv = math.sqrt(cov[2, 2]), 2.0 * math.sqrt(cov[3, 3])
            ok = c.lane_width_range_m[0] <= width <= c.lane_width_range_m[1]
        else:
            width, offset, heading, curvature = width_prior, math.nan, math.nan, math.nan
            s_off = s_head = s_curv = math.inf
            ok = False
        return LaneObservation(bool(ok), float(offset), float(heading), float(curvature), float(width),
                               left.valid, right.valid, left, right, float(s_off), float(s_head), float(s_curv),
                               (float(c.x_min_m), float(c.x_max_m)))


__all__ = ["LaneDetectorConfig", "BoundaryFit", "LaneObservation", "LaneDetector", "lane_values_from_coeffs",
           "coeffs_from_lane_values"]
