"""Roads: geometry (centre line, lanes) and their MJCF arena (textured road mesh, kerbs, sidewalks,
verge, sky), built with ``dm_control.mjcf``.

World frame: x along the road at its start, y to the left, z up. The road starts at ``start_x_m`` on
y = 0 heading +x; a curved road runs straight for ``lead_in_m`` and then turns left (radius > 0) or
right (radius < 0) on a constant-radius arc. Lateral offsets are measured to the left of the ego lane's
centre line, so the ego lane is ``[-lane/2, +lane/2]``, the oncoming lane above it and a parking strip
(beyond the solid edge line) below it. Markings follow US practice (MUTCD): 0.15 m lines, centre line
dashed 3.05 m on / 9.14 m off, solid edge lines.

The road surface and its markings are one mesh whose texture is drawn here (so any curve is painted
exactly, with one geom to render).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from dm_control import mjcf

from twin.validation import check_ranges

ROAD_GROUP = 1
"""Geom group of the road, kerbs, sidewalks and props."""

MAX_ARC_RAD = math.radians(330.0)
"""Largest angle a curved road may turn through, rad (so that its end stays clear of its lead-in)."""

ROAD_SURFACE_Z_M = 0.002
"""Height at which the road surface is drawn (above the ground plane, to avoid z-fighting), m."""


@dataclass(frozen=True)
class RoadSpec:
    """A two-lane road with a parking strip, kerbs and sidewalks on both sides.

    Parameters
    ----------
    kind : {"straight", "curved"}
    radius_m : float
        Curve radius, m (curved roads; > 0 turns left, < 0 right; |R| ≥ 20).
    length_m : float
        Road length along the centre line, m.
    lead_in_m : float
        Straight part before the curve starts, m.
    start_x_m : float
        World x of the road's start, m.
    lane_width_m : float
        Lane width, m (3.5–3.7 m allowed).
    parking_width_m, sidewalk_width_m, kerb_height_m : float
        Parking strip, sidewalk width and kerb height, m.
    asphalt_rgb : tuple
        Base asphalt colour (0–1); markings stay white.
    seed : int
        Seed of the asphalt texture's speckle.
    """

    kind: Literal["straight", "curved"] = "straight"
    radius_m: float = 300.0
    length_m: float = 300.0
    lead_in_m: float = 60.0
    start_x_m: float = -50.0
    lane_width_m: float = 3.6
    parking_width_m: float = 2.4
    sidewalk_width_m: float = 2.5
    kerb_height_m: float = 0.15
    asphalt_rgb: tuple[float, float, float] = (0.23, 0.23, 0.24)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.kind not in ("straight", "curved"):
            raise ValueError(f"road kind={self.kind!r}: allowed 'straight', 'curved'")
        check_ranges("road", self, {"length_m": (10.0, 5000.0), "lane_width_m": (3.5, 3.7),
                                    "lead_in_m": (0.0, 5000.0), "parking_width_m": (0.0, 5.0),
                                    "sidewalk_width_m": (0.0, 10.0), "kerb_height_m": (0.0, 0.4)})
        if not math.isfinite(self.start_x_m):
            raise ValueError(f"road start_x_m={self.start_x_m!r}: must be finite")
        if self.kind == "curved" and not (math.isfinite(self.radius_m) and abs(self.radius_m) >= 20.0):
            raise ValueError(f"road radius_m={self.radius_m!r}: allowed |radius| ≥ 20 m (sign: left > 0, right < 0)")
        if self.kind == "curved" and self.length_m - self.lead_in_m > MAX_ARC_RAD * abs(self.radius_m):
            raise ValueError(f"road length_m={self.length_m!r}: the curve may turn at most "
                             f"{math.degrees(MAX_ARC_RAD):.0f}°, so length_m ≤ lead_in_m + "
                             f"{MAX_ARC_RAD * abs(self.radius_m):.1f} m at radius {self.radius_m} m")
        for c in self.asphalt_rgb:
            if not 0.0 <= c <= 1.0:
                raise ValueError(f"road asphalt_rgb={self.asphalt_rgb!r}: each channel in [0, 1]")

    # ------------------------------------------------------------------ geometry
    @property
    def curvature_1pm(self) -> float:
        """Signed curvature of the curved part, 1/m (0 for straight roads)."""
        return 1.0 / self.radius_m if self.kind == "curved" else 0.0

    def centre_pose(self, s_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World (x, y, heading) of the ego-lane centre line at arc length ``s_m`` (array or scalar)."""
        s = np.asarray(s_m, dtype=float)
        k = self.curvature_1pm
        straight = np.minimum(s, self.lead_in_m) if k else s
        x = self.start_x_m + straight
        y = np.zeros_like(s)
        h = np.zeros_like(s)
        if k:
            arc = np.maximum(s - self.lead_in_m, 0.0)
            h = arc * k
            x = x + np.sin(h) / k
            y = (1.0 - np.cos(h)) / k
        return x, y, h

    def point(self, s_m, lateral_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World (x, y, heading) of the point ``lateral_m`` left of the ego-lane centre at ``s_m``."""
        x, y, h = self.centre_pose(s_m)
        lat = np.asarray(lateral_m, dtype=float)
        return x - np.sin(h) * lat, y + np.cos(h) * lat, h

    def to_road(self, x_m: float, y_m: float, s_hint_m: float | None = None) -> tuple[float, float]:
        """(s, lateral) road coordinates of a world point near the road (inverse of :meth:`point`).

        On a curved road both the lead-in and the arc are candidates. With ``s_hint_m`` (e.g. the last
        known arc length of a moving car) the candidate nearer that arc length wins; otherwise the one
        the point lies closer to (smaller |lateral|), so an arc that turns past 180° back over the
        lead-in's x range is still read right.
        """
        k = self.curvature_1pm
        s_lead = x_m - self.start_x_m
        if not k:
            return float(s_lead), float(y_m)
        sign = math.copysign(1.0, k)
        cx, cy = self.start_x_m + self.lead_in_m, 1.0 / k
        ang = math.atan2(x_m - cx, sign * (cy - y_m)) % (2.0 * math.pi)
        arc_end = (self.length_m - self.lead_in_m) * abs(k)
        if ang > 0.5 * (arc_end + 2.0 * math.pi):
            ang -= 2.0 * math.pi                        # just before the curve's start: a negative angle
        dist = math.hypot(x_m - cx, y_m - cy)
        arc = (self.lead_in_m + ang / abs(k), (abs(1.0 / k) - dist) * sign)
        if s_lead <= self.lead_in_m:
            if ang <= 0.0:
                straight_wins = True                   # before the curve's start
            elif s_hint_m is not None:
                straight_wins = abs(s_lead - s_hint_m) <= abs(arc[0] - s_hint_m)
            else:
                straight_wins = abs(y_m) <= abs(arc[1])
            if straight_wins:
                return float(s_lead), float(y_m)
        return float(arc[0]), float(arc[1])

    def surface_height_m(self, x_m: float, y_m: float) -> float:
        """Height of the walkable surface at world (x, y): road top, sidewalk top, or the verge (0), m."""
        s, lat = self.to_road(x_m, y_m)
        if not (0.0 <= s <= self.length_m):
            return 0.0
        e = self.edges
        if e["right_kerb"] <= lat <= e["left_kerb"]:
            return ROAD_SURFACE_Z_M
        if e["right_kerb"] - self.sidewalk_width_m <= lat <= e["left_kerb"] + self.sidewalk_width_m:
            return self.kerb_height_m
        return 0.0

    @property
    def edges(self) -> dict[str, float]:
        """Lateral positions (m, left of the ego-lane centre) of the road's edges and lines."""
        half = 0.5 * self.lane_width_m
        return {"right_kerb": -half - self.parking_width_m, "right_edge_line": -half, "centre_line": half,
                "left_edge_line": half + self.lane_width_m, "left_kerb": half + self.lane_width_m + 0.5}


DASH_ON_M, DASH_OFF_M, LINE_WIDTH_M = 3.05, 9.14, 0.15


def _road_texture(spec: RoadSpec, px_per_m: float = 24.0) -> tuple[np.ndarray, float]:
    """RGB texture of one dash period of the carriageway (u along the road, v across) and its width (m)."""
    e = spec.edges
    lo, hi = e["right_kerb"], e["left_kerb"]
    width_m = hi - lo
    period = DASH_ON_M + DASH_OFF_M
    h_px, w_px = int(round(width_m * px_per_m)), int(round(period * px_per_m))
    rng = np.random.default_rng(spec.seed)
    base = np.array(spec.asphalt_rgb) * 255.0
    tex = base + rng.normal(0.0, 9.0, (h_px, w_px, 1)) + rng.normal(0.0, 3.0, (h_px, w_px, 3))
    half_line = 0.5 * LINE_WIDTH_M * px_per_m

    def rows(lateral):
        c = (hi - lateral) * px_per_m  # row 0 is the left edge of the road
        return slice(int(round(c - half_line)), int(round(c + half_line)))

    paint = np.array([236.0, 236.0, 230.0])
    tex[rows(e["right_edge_line"]), :] = paint
    tex[rows(e["left_edge_line"]), :] = paint
    tex[rows(e["centre_line"]), : int(round(DASH_ON_M * px_per_m))] = paint
    return np.clip(tex, 0, 255).astype(np.uint8), width_m


def _png(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", rgb[:, :, ::-1])
    if not ok:
        raise RuntimeError("PNG encoding of a generated texture failed")
    return buf.tobytes()


def _strip_mesh(spec: RoadSpec, lat_lo: float, lat_hi: float, z_lo: float, z_hi: float, u_period: float,
                step_m: float = 2.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, texcoords and faces of a surface strip between two lateral offsets (z may differ: a kerb face)."""
    n = max(2, int(math.ceil(spec.length_m / step_m)) + 1)
    s = np.linspace(0.0, spec.length_m, n)
    verts, tcs = [], []
    for lat, z, v in ((lat_lo, z_lo, 1.0), (lat_hi, z_hi, 0.0)):
        x, y, _ = spec.point(s, lat)
        verts.append(np.stack([x, y, np.full_like(s, z)], axis=1))
        tcs.append(np.stack([s / u_period, np.full_like(s, v)], axis=1))
    v = np.empty((2 * n, 3))
    t = np.empty((2 * n, 2))
    v[0::2], v[1::2] = verts
    t[0::2], t[1::2] = tcs
    i = np.arange(n - 1)
    a, b, c, d = 2 * i, 2 * i + 1, 2 * i + 2, 2 * i + 3
    faces = np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, d], 1)])
    return v, t, faces


def _add_mesh(root, name, material, verts, tcs, faces, z_offset=0.0):
    root.asset.add("mesh", name=name, vertex=verts.ravel(), texcoord=tcs.ravel(), face=faces.ravel(),
                   inertia="shell")
    root.worldbody.add("geom", name=name, type="mesh", mesh=name, material=material, contype=0, conaffinity=0,
                       group=ROAD_GROUP, pos=[0, 0, z_offset])


def add_road(root: mjcf.RootElement, spec: RoadSpec) -> None:
    """Add the road surface, kerbs and sidewalks of ``spec`` to ``root``."""
    tex, width_m = _road_texture(spec)
    root.asset.add("texture", name="road_surface", type="2d", file=mjcf.Asset(_png(tex), ".png"))
    root.asset.add("material", name="road_surface", texture="road_surface", specular=0.15, shininess=0.1)
    e = spec.edges
    period = DASH_ON_M + DASH_OFF_M
    _add_mesh(root, "road_surface", "road_surface", *_strip_mesh(spec, e["right_kerb"], e["left_kerb"], ROAD_SURFACE_Z_M, ROAD_SURFACE_Z_M,
                                                                 period))
    rng = np.random.default_rng(spec.seed + 1)
    concrete = np.clip(178 + rng.normal(0, 7, (64, 64, 1)) + rng.normal(0, 2, (64, 64, 3)), 0, 255).astype(np.uint8)
    root.asset.add("texture", name="concrete", type="2d", file=mjcf.Asset(_png(concrete), ".png"))
    root.asset.add("material", name="sidewalk", texture="concrete", specular=0.05)
    root.asset.add("material", name="kerb", rgba=[0.62, 0.62, 0.60, 1], specular=0.05)
    hk = spec.kerb_height_m
    for side, lat, sign in (("right", e["right_kerb"], -1.0), ("left", e["left_kerb"], 1.0)):
        if hk > 0:
            _add_mesh(root, f"kerb_{side}", "kerb", *_strip_mesh(spec, lat, lat, 0.0, hk, 1.0))
        if spec.sidewalk_width_m > 0:
            a, b = sorted((lat, lat + sign * spec.sidewalk_width_m))
            _add_mesh(root, f"sidewalk_{side}", "sidewalk", *_strip_mesh(spec, a, b, hk, hk, 2.0))


def sidewalk_centre_lateral_m(spec: RoadSpec, side: str) -> float:
    """Lateral offset (m) of the middle of the right or left sidewalk."""
    e = spec.edges
    if side == "right":
        return e["right_kerb"] - 0.5 * spec.sidewalk_width_m
    if side == "left":
        return e["left_kerb"] + 0.5 * spec.sidewalk_width_m
    raise ValueError(f"side={side!r}: allowed 'left', 'right'")
