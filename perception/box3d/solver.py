"""The 2D–3D box constraint of Mousavian et al. (2017): translation from a 2D box, dimensions and yaw.

Given the tight 2D box ``(x_min, y_min, x_max, y_max)`` of an object, its 3D dimensions ``(h, w, l)``
and global yaw ``rotation_y`` (KITTI convention, see :func:`perception.camera_model.box_corners`), the
box centre ``T`` in the camera frame is the one for which each side of the 2D box touches the projection
of one of the 8 corners ``X_k``. With ``P`` the 3×4 projection matrix and ``p_r`` its rows, a corner
``X_k`` touching the side ``u = x_min`` gives one equation linear in ``T``::

    (p_0 − x_min·p_2) · [R·X_k + T; 1] = 0
    ⇔ a · T = −(a · R·X_k + p_03 − x_min·p_23),   a = p_0[:3] − x_min·p_2[:3]

and likewise for ``x_max`` (row 0) and ``y_min``, ``y_max`` (row 1). Four sides, three unknowns: a 4×3
system solved by least squares. The matrix ``A`` depends only on the sides, not on which corner touches
them, so one pseudo-inverse serves every corner-to-side assignment and the whole enumeration is one
matrix product.

Assignments. In full (``exhaustive=True``) each side may take any of the 8 corners: 8⁴ = 4096
assignments. When the camera's y axis is the box's vertical axis (``P[0,1] = P[2,1] = 0`` and
``P[1,1] > 0``, true for ``K·[I | t]`` with zero skew) the count can be cut without losing the answer:
a corner and the one above it project to the same ``u`` (so ``x_min``/``x_max`` need only the 4
footprint corners), and the upper one always has the smaller ``v`` (so ``y_min`` is touched by a top
corner and ``y_max`` by a bottom one): 4⁴ = 256 assignments. This holds for every yaw, so no
orientation-specific table is needed.

Choice. The least-squares residual alone does not tell whether the assigned corners really are the
extreme ones; so every candidate ``T`` is scored by re-projecting all 8 corners and comparing their tight
box with the given one (RMS over the used sides, px). Candidates that put a corner behind the camera are
discarded. For an exact box the true assignment scores 0.

Sides touching the image border (truncated objects) are not constraints of the object's extent; pass
``sides_used`` to drop them (at least one horizontal and one vertical side, three in all, must remain).

Variant ``horizontal="center"`` (not in the paper): the two x sides are replaced by one constraint that
the box centre projects onto the 2D box's centre column. A pedestrian's silhouette is much narrower than
its 3D envelope box (median 0.71 of the projected box width in the twin's data set), which biases the
four-side solution outwards; the centre-column variant roughly halves that range error.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from itertools import product

import numpy as np

from controllers.common import wrap_angle
from perception.camera_model import box_corners

SIDE_NAMES = ("x_min", "y_min", "x_max", "y_max")
"""Order of the 2D box's sides (and of ``sides_used``)."""

_MIN_DEPTH_M = 1e-3


@dataclass(frozen=True)
class TranslationSolution:
    """Result of :func:`solve_translation`.

    Attributes
    ----------
    center_cam_m : numpy.ndarray, shape (3,)
        Box centre in the camera frame (x right, y down, z forward), m.
    residual_px : float
        RMS difference over the used sides (only ``y_min``, ``y_max`` with ``horizontal="center"``)
        between the given 2D box and the tight box of the projected corners at ``center_cam_m``, px
        (0 for an exact box; ``inf`` if no assignment put the box in front of the camera, in which case
        ``center_cam_m`` is the least-squares answer of the best algebraic fit).
    distance_m : float
        ``‖center_cam_m‖``, m.
    depth_m : float
        ``center_cam_m[2]``, m.
    corner_per_side : tuple of int
        Index (into :func:`perception.camera_model.box_corners`' order) of the corner touching each side
        in ``SIDE_NAMES`` order; −1 for an unused side.
    """

    center_cam_m: np.ndarray
    residual_px: float
    distance_m: float
    depth_m: float
    corner_per_side: tuple[int, int, int, int]

    @property
    def residual(self) -> float:
        """Alias of :attr:`residual_px`."""
        return self.residual_px


def _check_box(box_px) -> np.ndarray:
    b = np.asarray(box_px, dtype=float)
    if b.shape != (4,):
        raise ValueError(f"box_px: expected 4 values (x_min, y_min, x_max, y_max), got shape {b.shape}")
    if not np.all(np.isfinite(b)):
        raise ValueError(f"box_px={b.tolist()}: allowed finite values")
    if b[2] <= b[0]:
        raise ValueError(f"box_px: x_max ({b[2]}) must exceed x_min ({b[0]})")
    if b[3] <= b[1]:
        raise ValueError(f"box_px: y_max ({b[3]}) must exceed y_min ({b[1]})")
    return b


def _check_dims(dims_hwl_m) -> np.ndarray:
    d = np.asarray(dims_hwl_m, dtype=float)
    if d.shape != (3,):
        raise ValueError(f"dims_hwl_m: expected 3 values (h, w, l), got shape {d.shape}")
    if not np.all(np.isfinite(d)) or np.any(d <= 0.0):
        raise ValueError(f"dims_hwl_m={d.tolist()}: allowed range (0, inf) m for each of h, w, l")
    return d


def _check_P(P) -> np.ndarray:
    p = np.asarray(P, dtype=float)
    if p.shape != (3, 4):
        raise ValueError(f"P: expected a 3×4 projection matrix, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("P: allowed finite entries")
    return p


@lru_cache(maxsize=32)
def _assignments(sizes: tuple[int, ...]) -> np.ndarray:
    """All index combinations (M, len(sizes)) for groups of the given sizes."""
    return np.array(list(product(*(range(n) for n in sizes))), dtype=int).reshape(-1, len(sizes))


def solve_translation(box_px, dims_hwl_m, rotation_y_rad: float, P, sides_used=None,
                      exhaustive: bool | None = None, horizontal: str = "sides") -> TranslationSolution:
    """Box centre from its tight 2D box, dimensions and global yaw (the 2D–3D constraint).

    Parameters
    ----------
    box_px : array_like, shape (4,)
        ``(x_min, y_min, x_max, y_max)``, px, with ``x_max > x_min`` and ``y_max > y_min``.
    dims_hwl_m : array_like, shape (3,)
        Height, width, length, m, each > 0.
    rotation_y_rad : float
        Global yaw (KITTI ``rotation_y``), rad.
    P : array_like, shape (3, 4)
        Projection matrix from the camera frame to pixels.
    sides_used : array_like of bool, shape (4,), optional
        Which sides (``SIDE_NAMES`` order) constrain the box; default all four. At least three, including
        one of ``x_min``/``x_max`` and one of ``y_min``/``y_max``. Only with ``horizontal="sides"``.
    exhaustive : bool, optional
        ``True``: try every corner on every side (8⁴ = 4096 assignments); ``False``: only the corners
        that can be extreme when the camera's y axis is vertical (4⁴ = 256, see the module notes);
        default: ``False`` when ``P`` allows it.
    horizontal : {"sides", "center"}
        ``"sides"`` (the paper): ``x_min`` and ``x_max`` each touch a corner. ``"center"``: instead the
        box centre projects onto the 2D box's centre column (with ``y_min``/``y_max`` touching a top and
        a bottom corner: a 3×3 system). For non-rigid objects whose silhouette is narrower than their
        3D box (pedestrians' swinging limbs inside the ISO envelope) this is the more robust variant.

    Returns
    -------
    TranslationSolution

    Raises
    ------
    ValueError
        For a malformed box, dimensions, yaw, ``P``, ``sides_used`` or ``horizontal``.
    """
    box = _check_box(box_px)
    dims = _check_dims(dims_hwl_m)
    Pm = _check_P(P)
    if not math.isfinite(rotation_y_rad):
        raise ValueError(f"rotation_y_rad={rotation_y_rad!r}: allowed finite angles")
    if horizontal not in ("sides", "center"):
        raise ValueError(f"horizontal={horizontal!r}: allowed 'sides' or 'center'")
    if sides_used is None:
        used = np.ones(4, dtype=bool)
    else:
        used = np.asarray(sides_used, dtype=bool)
        if used.shape != (4,):
            raise ValueError(f"sides_used: expected 4 booleans in order {SIDE_NAMES}, got shape {used.shape}")
        if used.sum() < 3 or not (used[0] or used[2]) or not (used[1] or used[3]):
            raise ValueError(f"sides_used={used.tolist()}: need ≥ 3 sides ({SIDE_NAMES}) including one "
                             "horizontal and one vertical bound")
        if horizontal == "center" and not used.all():
            raise ValueError("sides_used: only with horizontal='sides' (the centre column needs both x sides)")
    vertical_y = Pm[0, 1] == 0.0 and Pm[2, 1] == 0.0 and Pm[1, 1] > 0.0
    if exhaustive is None:
        exhaustive = not vertical_y

    corners = box_corners(np.zeros(3), tuple(dims), rotation_y_rad)              # (8, 3), R·X_k
    points = np.vstack([corners, np.zeros((1, 3))])                              # index 8: the centre
    order = np.argsort(corners[:, 1], kind="stable")                            # y down: top first
    every, top, bottom = np.arange(8), order[:4], order[4:]
    if exhaustive:
        top = bottom = footprint = every
    else:
        footprint = bottom
    # Constraints: (projection row, pixel value, candidate points, side index or -1).
    if horizontal == "sides":
        spec = [(0, box[0], footprint, 0), (1, box[1], top, 1), (0, box[2], footprint, 2), (1, box[3], bottom, 3)]
        spec = [c for c in spec if used[c[3]]]
    else:
        spec = [(0, 0.5 * (box[0] + box[2]), np.array([8]), -1), (1, box[1], top, 1), (1, box[3], bottom, 3)]
    cand = _assignments(tuple(len(c[2]) for c in spec))                         # (M, n_c)
    point_idx = np.stack([c[2][cand[:, j]] for j, c in enumerate(spec)], axis=1)  # (M, n_c)

    # A·T = b: one row per constraint, A independent of the corners.
    a_full = np.stack([Pm[r] - v * Pm[2] for r, v, _, _ in spec])               # (n_c, 4)
    A = a_full[:, :3]
    pinv = np.linalg.solve(A.T @ A, A.T)                                         # (3, n_c): normal equations
    proj_pts = points @ A.T                                                      # (9, n_c): a_j · R·X_k
    b = -(proj_pts[point_idx, np.arange(len(spec))[None, :]] + a_full[:, 3][None, :])   # (M, n_c)
    T = b @ pinv.T                                                               # (M, 3)

    # Score every candidate by the tight box of its projected corners.
    scored = np.array([c[3] for c in spec if c[3] >= 0])
    pts = corners[None, :, :] + T[:, None, :]                                    # (M, 8, 3)
    hom = pts @ Pm[:, :3].T + Pm[:, 3]                                           # (M, 8, 3)
    w = hom[..., 2]
    valid = np.all(w > _MIN_DEPTH_M, axis=1) & np.all(pts[..., 2] > _MIN_DEPTH_M, axis=1)
    if np.any(valid):
        with np.errstate(divide="ignore", invalid="ignore"):
            u = hom[..., 0] / w
            v = hom[..., 1] / w
        ext = {0: lambda: u.min(1), 1: lambda: v.min(1), 2: lambda: u.max(1), 3: lambda: v.max(1)}
        sq = sum((ext[int(j)]() - box[j]) ** 2 for j in scored)
        score = np.sqrt(sq / len(scored))
        score[~valid] = np.inf
        k = int(np.argmin(score))
        residual = float(score[k])
    else:
        alg = np.sum((b - T @ A.T) ** 2, axis=1)
        k = int(np.argmin(alg))
        residual = math.inf
    center = T[k].copy()
    cps = [-1, -1, -1, -1]
    for j, c in enumerate(spec):
        if c[3] >= 0:
            cps[c[3]] = int(point_idx[k, j])
    return TranslationSolution(center, residual, float(np.linalg.norm(center)), float(center[2]), tuple(cps))


def theta_ray_rad(u_center_px, K) -> float | np.ndarray:
    """Angle of the viewing ray through image column ``u`` about the camera's y axis: ``atan2(u − cx, fx)``.

    Parameters
    ----------
    u_center_px : float or array_like
        Column(s) of the ray, px (typically the 2D box's centre).
    K : array_like, shape (3, 3)
        Intrinsic matrix (zero skew assumed).

    Returns
    -------
    float or numpy.ndarray
        Ray angle(s), rad, positive to the right (same sense as ``atan2(x, z)``).
    """
    Km = np.asarray(K, dtype=float)
    if Km.shape != (3, 3) or not np.all(np.isfinite(Km)):
        raise ValueError(f"K: expected a finite 3×3 intrinsic matrix, got shape {Km.shape}")
    if Km[0, 0] <= 0.0:
        raise ValueError(f"K[0, 0] (fx)={Km[0, 0]}: allowed range (0, inf) px")
    u = np.asarray(u_center_px, dtype=float)
    out = np.arctan2(u - Km[0, 2], Km[0, 0])
    return float(out) if out.ndim == 0 else out


def global_yaw_rad(alpha_rad: float, theta_ray: float) -> float:
    """Global yaw ``rotation_y = wrap(alpha + theta_ray)``, rad, in [−π, π)."""
    return wrap_angle(float(alpha_rad) + float(theta_ray))


def truncated_sides(box_px, width_px: int, height_px: int, margin_px: float = 2.0) -> np.ndarray:
    """Which sides of a 2D box lie within ``margin_px`` of the image border.

    Parameters
    ----------
    box_px : array_like, shape (4,)
        ``(x_min, y_min, x_max, y_max)``, px.
    width_px, height_px : int
        Image size, px (> 0).
    margin_px : float
        Distance from the border below which a side counts as cut, px (≥ 0).

    Returns
    -------
    numpy.ndarray of bool, shape (4,)
        Per side in ``SIDE_NAMES`` order.
    """
    b = _check_box(box_px)
    if not (width_px > 0 and height_px > 0):
        raise ValueError(f"width_px={width_px!r}, height_px={height_px!r}: allowed range (0, inf)")
    if not (math.isfinite(margin_px) and margin_px >= 0.0):
        raise ValueError(f"margin_px={margin_px!r}: allowed range [0, inf) px")
    return np.array([b[0] <= margin_px, b[1] <= margin_px,
                     b[2] >= width_px - margin_px, b[3] >= height_px - margin_px])


def is_truncated(box_px, width_px: int, height_px: int, margin_px: float = 2.0) -> bool:
    """Whether any side of the 2D box is within ``margin_px`` of the image border (see :func:`truncated_sides`)."""
    return bool(np.any(truncated_sides(box_px, width_px, height_px, margin_px)))
