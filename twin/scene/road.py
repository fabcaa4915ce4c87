"""Roads: geometry (centre line, lanes) and their MJCF arena (textured road mesh, kerbs, sidewalks,
verge, sky), built with ``dm_control.mjcf``.

World frame: x along the road at its start, y to the left, z up. The road starts at ``start_x_m`` on
y = 0 heading +x; a curved road runs straight for ``lead_in_m`` and then turns left (radius > 0) or
right (radius < 0) on a constant-radius arc. Lateral offsets are measured to the left of the ego lane's
centre line, so the ego lane is ``[-lane/2, +lane/2]``, the oncoming lane above it and a parking strip
(beyond the solid edge line) below it. Markings follow US practice (MUTCD): 0.15 m lines, centre line
dashed 3.05 m on / 9.14 m off, solid edge lines.

A road may instead carry the lanes of a test road file (:class:`LaneStrip` left and right of a reference
line, each with the :class:`RoadMark` on its outer border, as ASAM OpenDRIVE places a lane's road mark; the
reference line's own mark on it): then the carriageway is exactly those lanes, painted only with the marks
given, and the kerbs and sidewalks stand beyond its outermost lanes (e.g. the Euro NCAP 56 m unmarked test
pad, :mod:`twin.scenarios.ncap.runner`).

The road surface and its markings are one mesh whose texture is drawn here (so any curve is painted
exactly, with one geom to render).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from dm_control import mjcf

from twin.scene.meshes import add_mesh_asset
from twin.validation import check_ranges

ROAD_GROUP = 1
"""Geom group of the road, kerbs, sidewalks and props."""

MAX_ARC_RAD = math.radians(330.0)
"""Largest angle a curved road may turn through, rad (so that its end stays clear of its lead-in)."""

ROAD_SURFACE_Z_M = 0.002
"""Height at which the road surface is drawn (above the ground plane, to avoid z-fighting), m."""

DASH_ON_M, DASH_OFF_M, LINE_WIDTH_M = 3.05, 9.14, 0.15
"""Markings of the twin's own road (US practice, MUTCD): broken line 3.05 m painted, 9.14 m gap; lines
0.15 m wide. A file's broken mark uses the same pattern (the NCAP road files give no dash lengths) and
its solid or broken mark this width where the file gives none."""
MARK_TYPES = ("none", "solid", "broken")
"""Road mark types a lane border may carry."""
LANE_WIDTH_RANGE_M = (0.1, 60.0)
"""Allowed width of one lane of a road file, m (the widest in the NCAP files: the 28 m test-pad lanes)."""
MARK_WIDTH_RANGE_M = (0.05, 0.6)
"""Allowed width of a painted road mark, m (the NCAP files' marks are 0.12 m)."""
MAX_LANES_PER_SIDE = 20
"""Most lanes one side of the reference line may have."""


@dataclass(frozen=True)
class RoadMark:
    """A painted line along a lane border.

    Parameters
    ----------
    type : {"none", "solid", "broken"}
        "none": no paint; "broken": :data:`DASH_ON_M` painted, :data:`DASH_OFF_M` gap.
    width_m : float
        Width of the line, m (:data:`MARK_WIDTH_RANGE_M`; ignored for "none").
    """

    type: Literal["none", "solid", "broken"] = "none"
    width_m: float = LINE_WIDTH_M

    def __post_init__(self) -> None:
        if self.type not in MARK_TYPES:
            raise ValueError(f"road mark type={self.type!r}: allowed {', '.join(MARK_TYPES)}")
        lo, hi = MARK_WIDTH_RANGE_M
        w = self.width_m
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not (math.isfinite(w) and lo <= w <= hi):
            raise ValueError(f"road mark width_m={w!r}: allowed range [{lo:g}, {hi:g}] m")


@dataclass(frozen=True)
class LaneStrip:
    """One lane of a road file, beside the reference line.

    Parameters
    ----------
    width_m : float
        Lane width, m (:data:`LANE_WIDTH_RANGE_M`).
    mark : RoadMark
        The mark on the lane's outer border (the one away from the reference line).
    driving : bool
        A lane cars drive in (worn by tyres where it is narrow enough to have wheel tracks); border and
        shoulder lanes are not.
    """

    width_m: float
    mark: RoadMark = RoadMark()
    driving: bool = True

    def __post_init__(self) -> None:
        lo, hi = LANE_WIDTH_RANGE_M
        w = self.width_m
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not (math.isfinite(w) and lo <= w <= hi):
            raise ValueError(f"road lane width_m={w!r}: allowed range [{lo:g}, {hi:g}] m")
        if not isinstance(self.mark, RoadMark):
            raise ValueError(f"road lane mark={self.mark!r}: must be a RoadMark")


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
        Lane width of the twin's own two-lane layout, m (3.5–3.7 m allowed; not used with ``left_lanes`` /
        ``right_lanes``).
    parking_width_m, sidewalk_width_m, kerb_height_m : float
        Parking strip (the twin's own layout only), sidewalk width and kerb height, m.
    asphalt_rgb : tuple
        Base asphalt colour (0–1); markings stay white.
    seed : int
        Seed of the asphalt texture's speckle.
    left_lanes, right_lanes : tuple of LaneStrip
        A road file's lanes left and right of its reference line, innermost first (empty, the default:
        the twin's own layout). With either given the carriageway is exactly these lanes.
    centre_mark : RoadMark
        The mark on the reference line (with file lanes).
    reference_lateral_m : float
        Lateral offset of the reference line from the ego lane's centre (left positive), m, with file
        lanes; lateral 0 (where the car drives) must lie on the carriageway.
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
    left_lanes: tuple[LaneStrip, ...] = ()
    right_lanes: tuple[LaneStrip, ...] = ()
    centre_mark: RoadMark = RoadMark()
    reference_lateral_m: float = 0.0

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
        for name in ("left_lanes", "right_lanes"):
            lanes = getattr(self, name)
            if not isinstance(lanes, tuple) or len(lanes) > MAX_LANES_PER_SIDE or not all(
                    isinstance(ln, LaneStrip) for ln in lanes):
                raise ValueError(f"road {name}={lanes!r}: allowed a tuple of at most {MAX_LANES_PER_SIDE} LaneStrip")
        if not isinstance(self.centre_mark, RoadMark):
            raise ValueError(f"road centre_mark={self.centre_mark!r}: must be a RoadMark")
        ref = self.reference_lateral_m
        if isinstance(ref, bool) or not isinstance(ref, (int, float)) or not math.isfinite(ref):
            raise ValueError(f"road reference_lateral_m={ref!r}: must be finite")
        if self.has_file_lanes:
            lo = ref - sum(ln.width_m for ln in self.right_lanes)
            hi = ref + sum(ln.width_m for ln in self.left_lanes)
            if not lo <= 0.0 <= hi:
                raise ValueError(f"road reference_lateral_m={ref!r}: the lanes span lateral [{lo:g}, {hi:g}] m, "
                                 f"which must contain the ego lane's centre (0 m)")
            if self.kind == "curved" and abs(self.radius_m) <= max(-lo, hi) + self.sidewalk_width_m:
                raise ValueError(f"road radius_m={self.radius_m!r}: allowed |radius| > "
                                 f"{max(-lo, hi) + self.sidewalk_width_m:g} m for these lanes")

    # ------------------------------------------------------------------ geometry
    @property
    def curvature_1pm(self) -> float:
        """Signed curvature of the curved part, 1/m (0 for straight roads)."""
        return 1.0 / self.radius_m if self.kind == "curved" else 0.0

    def curvature_at_1pm(self, s_m: float) -> float:
        """Curvature of the lane centre at arc length ``s_m``, 1/m: the curve's beyond the lead-in, else 0."""
        return self.curvature_1pm if (self.kind == "curved" and s_m > self.lead_in_m) else 0.0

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
    def has_file_lanes(self) -> bool:
        """Whether the road carries a file's lanes (``left_lanes`` / ``right_lanes``) instead of the twin's own."""
        return bool(self.left_lanes or self.right_lanes)

    @property
    def lane_bounds(self) -> tuple[tuple[float, float, LaneStrip | None], ...]:
        """Every lane as (right border, left border, lane), lateral m left of the ego-lane centre, right to
        left. The twin's own layout: parking strip, ego lane, oncoming lane (lane None: a :class:`LaneStrip`
        only describes file lanes); a file's lanes as given."""
        if not self.has_file_lanes:
            e = self.edges
            return ((e["right_kerb"], e["right_edge_line"], None), (e["right_edge_line"], e["centre_line"], None),
                    (e["centre_line"], e["left_edge_line"], None))
        out = []
        edge = self.reference_lateral_m
        for ln in self.right_lanes:
            out.append((edge - ln.width_m, edge, ln))
            edge -= ln.width_m
        out.reverse()
        edge = self.reference_lateral_m
        for ln in self.left_lanes:
            out.append((edge, edge + ln.width_m, ln))
            edge += ln.width_m
        return tuple(out)

    @property
    def marks(self) -> tuple[tuple[float, str, float], ...]:
        """The painted lines as (lateral m left of the ego-lane centre, type "solid" / "broken", width m);
        marks of type "none" are left out. The twin's own layout: the two solid edge lines and the broken
        centre line; file lanes: each lane's mark on its outer border and the centre mark on the reference
        line, right to left."""
        if not self.has_file_lanes:
            e = self.edges
            return ((e["right_edge_line"], "solid", LINE_WIDTH_M), (e["left_edge_line"], "solid", LINE_WIDTH_M),
                    (e["centre_line"], "broken", LINE_WIDTH_M))
        out = [(lo, ln.mark) for lo, _, ln in self.lane_bounds if lo < self.reference_lateral_m]
        out.append((self.reference_lateral_m, self.centre_mark))
        out += [(hi, ln.mark) for _, hi, ln in self.lane_bounds if hi > self.reference_lateral_m]
        return tuple((float(lat), m.type, float(m.width_m)) for lat, m in out if m.type != "none")

    @property
    def edges(self) -> dict[str, float]:
        """Lateral positions (m, left of the ego-lane centre) of the road's edges and lines.

        With file lanes: the kerbs are the outer borders of the outermost lanes, ``right_edge_line`` and
        ``centre_line`` the ego lane's (the one holding lateral 0) right and left borders, and
        ``left_edge_line`` the left border of the lane left of it (or the left kerb)."""
        if self.has_file_lanes:
            bounds = self.lane_bounds
            i = next(k for k, (lo, hi, _) in enumerate(bounds) if lo <= 0.0 <= hi)
            left = bounds[i + 1][1] if i + 1 < len(bounds) else bounds[-1][1]
            return {"right_kerb": bounds[0][0], "right_edge_line": bounds[i][0], "centre_line": bounds[i][1],
                    "left_edge_line": left, "left_kerb": bounds[-1][1]}
        half = 0.5 * self.lane_width_m
        return {"right_kerb": -half - self.parking_width_m, "right_edge_line": -half, "centre_line": half,
                "left_edge_line": half + self.lane_width_m, "left_kerb": half + self.lane_width_m + 0.5}


ROAD_TEXTURE_PERIODS = 4
"""Dash periods (4 × 12.19 m = 48.8 m of road) one copy of the road texture covers, so its wear does not
repeat every dash."""
ROAD_MESH_STEP_M = 1.0
"""Grid spacing of the carriageway and sidewalk meshes when spot lights are on (dusk, night), m.
MuJoCo lights with the fixed-function pipeline, i.e. per vertex: a street lamp's or a low beam's pool
of light shows only where the surface has vertices, so lit roads are a 1 m grid (≈ 22 triangles per
metre of road). In daylight (a directional sun only) a flat strip shades the same at any tessellation,
so the road stays one quad per 2 m there (cheaper to draw)."""


WEAR_LAYERS = ("blotches", "tracks", "gutter", "patches", "oil", "cracks")
"""Asphalt wear layers that are drawn (see :func:`_wear`)."""
WEAR_CALMED = ("patches", "oil", "cracks")
"""Wear layers kept away from the marking lines."""
BLOTCH_DN, BLOTCH_M = 4.0, 5.0
"""Weathering blotches: amplitude, DN, and feature size, m (measured with ``twin eval-lanes``: ±6 DN
blotches 3 m across, or a ±3 DN mottle 0.7 m across, made bumps the lane detector took for paint —
offset errors up to 0.07–0.15 m; these do not)."""
PATCH_LINE_GAP_M = 0.6
"""Least distance from a repair patch to a marking line, m."""
PATCH_MAX_ACROSS_M = 4.0
"""Widest repair patch across the road, m (assumed; the twin's own lanes never leave room for more)."""
TRACKED_LANE_MAX_M = 5.0
"""A file's driving lane at most this wide gets wheel tracks at its centre; the car's own lane always does
(a 28 m test-pad lane is driven only where the test car runs; assumed)."""
WEAR_CALM_M = (0.25, 0.6)
"""Calmed layers are absent within the first and full from the second distance off a line, m."""


def _blob_noise(rng: np.random.Generator, h_px: int, w_px: int, cell_px: float) -> np.ndarray:
    """Smooth noise in about [−1, 1] (h×w) with features about ``cell_px`` across (up-sampled random grid)."""
    gh, gw = max(2, int(h_px / cell_px) + 2), max(2, int(w_px / cell_px) + 2)
    grid = rng.normal(0.0, 1.0, (gh, gw)).astype(np.float32)
    return cv2.resize(grid, (w_px, h_px), interpolation=cv2.INTER_CUBIC)


def _wear(spec: RoadSpec, rng: np.random.Generator, h_px: int, w_px: int, px_per_m: float) -> np.ndarray:
    """Additive shading (h×w, DN) of asphalt wear: blotches, repair patches, tyre tracks, oil, cracks.

    Contrasts are kept low and edges soft (all assumed): the lane detector looks for narrow features
    brighter than the asphalt on both sides, so nothing here is bright and narrow — cracks and oil are
    dark, patches are metres across, the wheel tracks differ by ≈ 3 DN — and the wear fades out within
    0.6 m of each marking line.
    """
    e = spec.edges
    hi = e["left_kerb"]
    layers = {}
    if spec.has_file_lanes:    # a file's lanes: tracks and oil where cars drive, patches in any lane
        bounds = spec.lane_bounds
        track_centres = tuple(sorted({0.0} | {0.5 * (lo + up) for lo, up, ln in bounds
                                             if ln.driving and up - lo <= TRACKED_LANE_MAX_M}))
        cells = tuple((lo, up) for lo, up, _ in bounds)
        oil_lanes = track_centres
        park = (bounds[0][0], bounds[0][1])    # cracks may run along the outermost right lane
        calm_lines = tuple(lat for lat, _, _ in spec.marks)
    else:
        track_centres = (0.0, spec.lane_width_m)
        cells = ((-0.5 * spec.lane_width_m, 0.5 * spec.lane_width_m), (e["centre_line"], e["left_edge_line"]),
                 (e["right_kerb"], e["right_edge_line"]))
        oil_lanes = (0.0, spec.lane_width_m, e["right_kerb"] + 0.5 * spec.parking_width_m)
        park = (e["right_kerb"], e["right_edge_line"])
        calm_lines = (e["right_edge_line"], e["centre_line"], e["left_edge_line"])

    def row(lateral_m: float) -> float:
        return (hi - lateral_m) * px_per_m

    # weathering blotches, metres across
    layers["blotches"] = BLOTCH_DN * _blob_noise(rng, h_px, w_px, BLOTCH_M * px_per_m)
    # tyre-polished wheel tracks in each lane: ±0.85 m from its centre, 0.5 m wide, slightly darker
    rows = np.arange(h_px, dtype=np.float32)[:, None]
    tracks = np.zeros((h_px, w_px), np.float32)
    for lane_centre in track_centres:
        for side in (-0.85, 0.85):
            d = (rows - row(lane_centre + side)) / (0.25 * px_per_m)
            tracks -= 3.0 * np.exp(-0.5 * d ** 2) * (0.7 + 0.3 * _blob_noise(rng, 1, w_px, 2 * px_per_m))
    layers["tracks"] = tracks
    # gutter: dirt along the kerbs
    gutter = np.zeros((h_px, w_px), np.float32)
    for lateral, sign in ((e["right_kerb"], 1.0), (e["left_kerb"], -1.0)):
        d = np.clip(sign * (row(lateral) - rows) / (0.35 * px_per_m), 0.0, None)
        gutter -= 7.0 * np.exp(-d)
    layers["gutter"] = gutter
    # repair patches: rectangles of newer (darker) or older (lighter) asphalt, softened edges, each inside
    # one lane or the parking strip and at least PATCH_LINE_GAP_M from its lines
    patches = np.zeros((h_px, w_px), np.float32)
    for _ in range(int(rng.integers(3, 7))):
        lo_m, hi_m = cells[int(rng.integers(len(cells)))]
        lo_m, hi_m = lo_m + PATCH_LINE_GAP_M, hi_m - PATCH_LINE_GAP_M
        if hi_m - lo_m < 0.5:
            continue
        across = rng.uniform(0.5, min(hi_m - lo_m, PATCH_MAX_ACROSS_M))
        lat0 = rng.uniform(lo_m, hi_m - across)
        pw = rng.uniform(1.0, 4.5) * px_per_m
        x0 = rng.uniform(0, w_px - pw)
        shade = float(rng.choice([-10.0, -7.0, 6.0]))
        cv2.rectangle(patches, (int(x0), int(row(lat0 + across))), (int(x0 + pw), int(row(lat0))), shade, -1)
    layers["patches"] = cv2.GaussianBlur(patches, (0, 0), 3.0)
    # oil drips: dark blots along the lane centres and in the parking strip
    oil = np.zeros((h_px, w_px), np.float32)
    for _ in range(int(rng.integers(10, 18))):
        lat = float(rng.choice(oil_lanes)) + rng.normal(0.0, 0.25)
        c = (int(rng.uniform(0, w_px)), int(row(lat)))
        axes = (int(rng.uniform(0.15, 0.6) * px_per_m), int(rng.uniform(0.1, 0.35) * px_per_m))
        cv2.ellipse(oil, c, axes, float(rng.uniform(0, 180)), 0, 360, float(rng.uniform(-22.0, -10.0)), -1)
    layers["oil"] = cv2.GaussianBlur(oil, (0, 0), 2.0)
    # cracks: thin dark random walks, across the lanes, and along the road only in the parking strip
    # (a crack running beside a line makes a narrow bright strip there, which the lane detector takes
    # for paint; one across the road darkens a whole row of its search grid evenly)
    cracks = np.zeros((h_px, w_px), np.float32)
    park_rows = (row(park[1] - 0.8), row(park[0] + 0.2))
    for _ in range(int(rng.integers(5, 10))):
        along = rng.random() < 0.4 and park_rows[1] > park_rows[0]
        x = rng.uniform(0, w_px)
        y = rng.uniform(*park_rows) if along else rng.uniform(0, h_px)
        ang = (0.0 if along else 0.5 * math.pi) + rng.normal(0.0, 0.15 if along else 0.3)
        pts = []
        for _ in range(int(rng.integers(8, 30))):
            pts.append((x, y))
            ang += rng.normal(0.0, 0.12 if along else 0.35)
            step = rng.uniform(0.2, 0.5) * px_per_m
            x, y = x + step * math.cos(ang), y + step * math.sin(ang)
        cv2.polylines(cracks, [np.array(pts, np.int32)], False, float(rng.uniform(-30.0, -16.0)),
                      int(rng.integers(1, 3)), cv2.LINE_AA)
    layers["cracks"] = cracks
    calm = np.ones((h_px, 1), np.float32)
    for line in calm_lines:
        dist = np.abs(rows - row(line)) / px_per_m
        calm = np.minimum(calm, np.clip((dist - WEAR_CALM_M[0]) / (WEAR_CALM_M[1] - WEAR_CALM_M[0]), 0.0, 1.0))
    wear = np.zeros((h_px, w_px), np.float32)
    for name in WEAR_LAYERS:
        wear += layers[name] * (calm if name in WEAR_CALMED else 1.0)
    return wear


def _road_texture(spec: RoadSpec, px_per_m: float = 24.0) -> tuple[np.ndarray, float]:
    """RGB texture of :data:`ROAD_TEXTURE_PERIODS` dash periods of the carriageway (u along the road,
    v across; row 0 is the left edge) and its width (m).

    Asphalt speckle and wear (:func:`_wear`) first, then the markings (:attr:`RoadSpec.marks`) on top,
    crisp, solid lines first; every period starts with a dash of each broken line. Deterministic from
    ``spec.seed``.
    """
    e = spec.edges
    lo, hi = e["right_kerb"], e["left_kerb"]
    width_m = hi - lo
    period = DASH_ON_M + DASH_OFF_M
    period_px = int(round(period * px_per_m))
    h_px, w_px = int(round(width_m * px_per_m)), period_px * ROAD_TEXTURE_PERIODS
    rng = np.random.default_rng(spec.seed)
    base = np.array(spec.asphalt_rgb) * 255.0
    tex = base + rng.normal(0.0, 9.0, (h_px, w_px, 1)) + rng.normal(0.0, 3.0, (h_px, w_px, 3))
    tex += _wear(spec, rng, h_px, w_px, px_per_m)[:, :, None]
    def rows(lateral, half_line):
        c = (hi - lateral) * px_per_m  # row 0 is the left edge of the road
        return slice(max(0, int(round(c - half_line))), int(round(c + half_line)))

    paint = np.array([236.0, 236.0, 230.0])
    grain = rng.normal(0.0, 4.0, (h_px, w_px, 1))
    dash_px = int(round(DASH_ON_M * px_per_m))
    marks = spec.marks
    for lateral, kind, line_m in sorted(marks, key=lambda m: m[1] != "solid"):   # solid lines first
        r = rows(lateral, 0.5 * line_m * px_per_m)
        if kind == "solid":
            tex[r, :] = paint + grain[r, :]
        else:
            for k in range(ROAD_TEXTURE_PERIODS):
                cols = slice(k * period_px, k * period_px + dash_px)
                tex[r, cols] = paint + grain[r, cols]
    return np.clip(tex, 0, 255).astype(np.uint8), width_m


def _paving_texture(seed: int, width_m: float, length_m: float = 8.0, px_per_m: float = 32.0) -> np.ndarray:
    """Concrete sidewalk slabs (u along ``length_m`` of sidewalk, v across its ``width_m``): per-slab shade,
    dark joints, stains, and a kerb-stone band along both long edges (the kerb top on the road side)."""
    rng = np.random.default_rng([seed, 11])
    h_px, w_px = max(8, int(round(width_m * px_per_m))), int(round(length_m * px_per_m))
    tex = 176.0 + rng.normal(0.0, 6.0, (h_px, w_px, 1)) + rng.normal(0.0, 1.5, (h_px, w_px, 3))
    tex += 4.0 * _blob_noise(rng, h_px, w_px, 0.8 * px_per_m)[:, :, None]
    slab_along = 1.25
    n_across = max(1, int(round((width_m - 0.3) / 1.25)))
    kerb_px = int(round(0.15 * px_per_m))
    xs = np.arange(0, w_px + 1, slab_along * px_per_m)
    ys = np.linspace(kerb_px, h_px - kerb_px, n_across + 1)
    for i in range(len(xs) - 1):
        for j in range(n_across):
            tex[int(ys[j]):int(ys[j + 1]), int(xs[i]):int(xs[i + 1])] += rng.normal(0.0, 5.0)
    for _ in range(int(rng.integers(2, 6))):   # stains
        c = (int(rng.uniform(0, w_px)), int(rng.uniform(0, h_px)))
        stain = np.zeros((h_px, w_px), np.float32)
        cv2.circle(stain, c, int(rng.uniform(0.1, 0.4) * px_per_m), float(rng.uniform(-18, -8)), -1)
        tex += cv2.GaussianBlur(stain, (0, 0), 3.0)[:, :, None]
    joint = np.array([138.0, 138.0, 135.0])
    for x in xs:
        tex[:, int(x):int(x) + 1] = joint
    for y in ys:
        tex[int(y):int(y) + 1, :] = joint
    for band in (slice(0, kerb_px), slice(h_px - kerb_px, h_px)):   # kerb stones: lighter, 1 m joints
        tex[band] = 192.0 + rng.normal(0.0, 4.0, (tex[band].shape[0], w_px, 1))
        for x in np.arange(0, w_px, px_per_m):
            tex[band, int(x):int(x) + 1] = joint
    return np.clip(tex, 0, 255).astype(np.uint8)


def _kerb_texture(seed: int, length_m: float = 8.0, px_per_m: float = 32.0, height_px: int = 8) -> np.ndarray:
    """Kerb face (u along ``length_m``, v down its height): 1 m stones of slightly varied shade, dark joints,
    road grime towards the bottom."""
    rng = np.random.default_rng([seed, 12])
    w_px = int(round(length_m * px_per_m))
    tex = 170.0 + rng.normal(0.0, 5.0, (height_px, w_px, 1)) + rng.normal(0.0, 1.5, (height_px, w_px, 3))
    for x in range(0, w_px, int(px_per_m)):
        tex[:, x:x + int(px_per_m)] += rng.normal(0.0, 6.0)
        tex[:, x:x + 1] = 105.0
    tex -= np.linspace(0.0, 40.0, height_px)[:, None, None]
    return np.clip(tex, 0, 255).astype(np.uint8)


@functools.lru_cache(maxsize=8)
def grass_png(seed: int, size_px: int = 256) -> bytes:
    """PNG of a tileable-looking lawn texture (one tile ≈ 8 m of ground): greens at several scales, dry
    patches and dark tufts, seeded."""
    rng = np.random.default_rng([seed, 13])
    tex = np.empty((size_px, size_px, 3), np.float32)
    tex[:] = (66, 92, 44)
    for cell, amp in ((64, 10.0), (16, 8.0), (4, 8.0)):
        tex += amp * _blob_noise(rng, size_px, size_px, cell)[:, :, None]
    tex += rng.normal(0.0, 9.0, (size_px, size_px, 1)) + rng.normal(0.0, 3.0, (size_px, size_px, 3))
    dry = np.clip(_blob_noise(rng, size_px, size_px, 48) - 0.8, 0.0, 1.0)[:, :, None]
    tex = tex * (1 - 0.5 * dry) + np.array([120, 112, 70], np.float32) * 0.5 * dry
    # wrap the borders so the tile edges meet
    blend = np.linspace(0.0, 1.0, 16, dtype=np.float32)
    tex[:, :16] = tex[:, :16] * blend[None, :, None] + tex[:, -16:][:, ::-1] * (1 - blend[None, :, None])
    tex[:16] = tex[:16] * blend[:, None, None] + tex[-16:][::-1] * (1 - blend[:, None, None])
    return _png(np.clip(tex, 0, 255).astype(np.uint8))


def _png(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", rgb[:, :, ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise RuntimeError("PNG encoding of a generated texture failed")
    return buf.tobytes()


def _strip_mesh(spec: RoadSpec, lat_lo: float, lat_hi: float, z_lo: float, z_hi: float, u_period: float,
                step_m: float = 2.0, n_across: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, texcoords and faces of a surface strip between two lateral offsets (z may differ: a kerb
    face), a grid of ``step_m`` along and ``n_across`` cells across (v = 1 at ``lat_lo``, 0 at ``lat_hi``)."""
    n = max(2, int(math.ceil(spec.length_m / step_m)) + 1)
    s = np.linspace(0.0, spec.length_m, n)
    f = np.linspace(0.0, 1.0, n_across + 1)
    m = n_across + 1
    x, y, _ = spec.point(s[:, None], lat_lo + (lat_hi - lat_lo) * f[None, :])
    z = np.broadcast_to(z_lo + (z_hi - z_lo) * f[None, :], x.shape)
    v = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    t = np.stack([np.broadcast_to(s[:, None] / u_period, x.shape), np.broadcast_to(1.0 - f[None, :], x.shape)],
                 axis=-1).reshape(-1, 2)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n_across), indexing="ij")
    a = (i * m + j).ravel()
    b, c, d = a + 1, a + m, a + m + 1
    faces = np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, d], 1)])
    return v, t, faces


def _add_mesh(root, name, material, verts, tcs, faces, z_offset=0.0):
    add_mesh_asset(root, name, verts, None, tcs, faces)
    root.worldbody.add("geom", name=name, type="mesh", mesh=name, material=material, contype=0, conaffinity=0,
                       group=ROAD_GROUP, pos=[0, 0, z_offset])


def add_road(root: mjcf.RootElement, spec: RoadSpec, fine_mesh: bool = False) -> None:
    """Add the road surface, kerbs and sidewalks of ``spec`` to ``root`` (``fine_mesh``: a
    :data:`ROAD_MESH_STEP_M` grid for spot lights to show on; otherwise one quad per 2 m)."""
    tex, width_m = _road_texture(spec)
    root.asset.add("texture", name="road_surface", type="2d", file=mjcf.Asset(_png(tex), ".png"))
    root.asset.add("material", name="road_surface", texture="road_surface", specular=0.15, shininess=0.1)
    e = spec.edges
    period = (DASH_ON_M + DASH_OFF_M) * ROAD_TEXTURE_PERIODS
    step_m = ROAD_MESH_STEP_M if fine_mesh else 2.0

    def cells(width_m: float) -> int:
        return max(1, int(math.ceil(width_m / ROAD_MESH_STEP_M))) if fine_mesh else 1

    _add_mesh(root, "road_surface", "road_surface",
              *_strip_mesh(spec, e["right_kerb"], e["left_kerb"], ROAD_SURFACE_Z_M, ROAD_SURFACE_Z_M, period,
                           step_m=step_m, n_across=cells(e["left_kerb"] - e["right_kerb"])))
    paving_len_m = 8.0
    root.asset.add("texture", name="concrete", type="2d",
                   file=mjcf.Asset(_png(_paving_texture(spec.seed, max(spec.sidewalk_width_m, 0.5), paving_len_m)),
                                   ".png"))
    root.asset.add("material", name="sidewalk", texture="concrete", specular=0.05)
    root.asset.add("texture", name="kerb", type="2d",
                   file=mjcf.Asset(_png(_kerb_texture(spec.seed, paving_len_m)), ".png"))
    root.asset.add("material", name="kerb", texture="kerb", specular=0.05)
    hk = spec.kerb_height_m
    for side, lat, sign in (("right", e["right_kerb"], -1.0), ("left", e["left_kerb"], 1.0)):
        if hk > 0:
            _add_mesh(root, f"kerb_{side}", "kerb", *_strip_mesh(spec, lat, lat, 0.0, hk, paving_len_m))
        if spec.sidewalk_width_m > 0:
            a, b = sorted((lat, lat + sign * spec.sidewalk_width_m))
            _add_mesh(root, f"sidewalk_{side}", "sidewalk",
                      *_strip_mesh(spec, a, b, hk, hk, paving_len_m, step_m=step_m, n_across=cells(b - a)))


def sidewalk_centre_lateral_m(spec: RoadSpec, side: str) -> float:
    """Lateral offset (m) of the middle of the right or left sidewalk."""
    e = spec.edges
    if side == "right":
        return e["right_kerb"] - 0.5 * spec.sidewalk_width_m
    if side == "left":
        return e["left_kerb"] + 0.5 * spec.sidewalk_width_m
    raise ValueError(f"side={side!r}: allowed 'left', 'right'")
