"""Scene props: parked cars (occluders), poles and signs (distractors). All visual only, each one a
mocap body so a scene can move or hide it without being rebuilt.

The cars are shaped like cars, from four small generated meshes per kind (shared by every car of that
kind): the painted body (a side profile with bonnet, boot and wheel arches, extruded across the width,
plus the roof and B-pillars; coloured by the prop's ``rgb``), dark reflective glass (windscreen, rear
glass and side windows of a tapered cabin), four wheels (tyres with a painted rim on the outer face)
and trim (bumpers, grille, head and tail lights, number plates, a dark contact patch on the road
beneath it in place of a shadow). Each car fits inside its
:data:`PROP_SIZES` box (origin at the footprint centre on the ground, x forward), like the boxes before.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from dm_control import mjcf

from twin.scene.meshes import MeshBuilder, UVRect, ear_clip
from twin.scene.road import ROAD_GROUP

HIDDEN_Z_M = -50.0
"""Height at which an unused prop is parked out of sight, m."""


@dataclass(frozen=True)
class PropSpec:
    """A prop placed at world (x, y) with heading ``yaw_rad``.

    ``kind``: ``small_car`` (≈ 4.2 × 1.75 m, Euro NCAP CPNCO's small car), ``large_car`` (≈ 4.5 × 1.8 m),
    ``pole`` (street-light pole, 5 m), ``sign`` (a sign on a 2.2 m post).
    """

    kind: Literal["small_car", "large_car", "pole", "sign"]
    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0
    rgb: tuple[float, float, float] = (0.6, 0.6, 0.62)

    def __post_init__(self) -> None:
        if self.kind not in PROP_SIZES:
            raise ValueError(f"prop kind={self.kind!r}: allowed {sorted(PROP_SIZES)}")
        for name in ("x_m", "y_m", "yaw_rad"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"prop {name}={getattr(self, name)!r}: must be finite")


CAR_PAINTS = ((0.92, 0.92, 0.90), (0.06, 0.06, 0.07), (0.62, 0.63, 0.65), (0.35, 0.36, 0.38), (0.10, 0.18, 0.42),
              (0.55, 0.06, 0.06), (0.75, 0.70, 0.60), (0.12, 0.28, 0.18), (0.80, 0.45, 0.10), (0.30, 0.45, 0.65))
"""Car body colours (white, black, silver, grey, blue, red, beige, green, orange, light blue; assumed
after the usual shares of car paint: the first four are drawn most often)."""
CAR_PAINT_WEIGHTS = (0.22, 0.18, 0.16, 0.14, 0.08, 0.08, 0.04, 0.04, 0.03, 0.03)


def random_car_rgb(rng) -> tuple[float, float, float]:
    """A car body colour from :data:`CAR_PAINTS` (weighted), slightly varied."""
    base = np.array(CAR_PAINTS[int(rng.choice(len(CAR_PAINTS), p=CAR_PAINT_WEIGHTS))])
    return tuple(float(c) for c in np.clip(base * rng.uniform(0.9, 1.1), 0.0, 1.0))


PROP_SIZES = {"small_car": (4.2, 1.75, 1.45), "large_car": (4.5, 1.8, 1.50), "pole": (0.2, 0.2, 5.0),
              "sign": (0.06, 0.75, 2.9)}
"""Length, width, height of each prop kind, m."""


@dataclass(frozen=True)
class _CarShape:
    """Proportions of a car kind, m (assumed: an ordinary hatchback-sedan and a larger sedan)."""

    wheelbase_m: float
    front_overhang_m: float
    wheel_radius_m: float
    belt_m: float            # beltline height (bottom of the side windows)
    bonnet_front_m: float    # height of the bonnet's front edge
    boot_m: float            # height of the boot lid
    windscreen_base_m: float   # x of the windscreen's base, from the front
    roof_front_m: float      # x of the roof's front edge, from the front
    roof_rear_m: float       # x of the roof's rear edge, from the front
    rear_glass_base_m: float   # x of the rear glass's base, from the front


CAR_SHAPES = {
    "small_car": _CarShape(2.55, 0.82, 0.31, 0.92, 0.72, 0.90, 1.55, 2.30, 3.35, 3.80),
    "large_car": _CarShape(2.75, 0.88, 0.32, 0.95, 0.74, 0.93, 1.70, 2.50, 3.55, 4.00),
}
"""Side-profile proportions of each car kind (x measured back from the front bumper)."""

_TRIM_REGIONS = {"tyre": (0, 0, 32, 32), "rim": (32, 0, 96, 64), "headlight": (96, 0, 128, 16),
                 "taillight": (96, 16, 128, 32), "indicator": (96, 32, 128, 48), "plate": (128, 0, 192, 16),
                 "grille": (128, 16, 192, 48), "bumper": (192, 0, 224, 32), "glass": (224, 0, 256, 64),
                 "sill": (0, 32, 32, 64), "shadow": (192, 32, 224, 64)}
"""Regions (x0, y0, x1, y1 px) of the 256×64 car trim texture."""


@functools.lru_cache(maxsize=1)
def _trim_png() -> bytes:
    """The car trim texture (fixed: seed 0): rubber, alloy rim, lamps, plate, grille, plastic, glass."""
    rng = np.random.default_rng(5)
    img = np.zeros((64, 256, 3), np.float32)

    def fill(name, col, noise=4.0):
        x0, y0, x1, y1 = _TRIM_REGIONS[name]
        img[y0:y1, x0:x1] = np.array(col, np.float32) + rng.normal(0.0, noise, (y1 - y0, x1 - x0, 1))
        return img[y0:y1, x0:x1]

    fill("tyre", (24, 24, 26), 3.0)
    fill("sill", (30, 31, 33), 3.0)
    rim = fill("rim", (22, 22, 24), 3.0)   # tyre wall, then the alloy
    c = 32
    cv2.circle(rim, (c, c), 22, (175, 178, 182), -1)
    cv2.circle(rim, (c, c), 20, (120, 122, 126), -1)
    for k in range(5):
        a = k * 2 * math.pi / 5
        cv2.line(rim, (c, c), (int(c + 19 * math.cos(a)), int(c + 19 * math.sin(a))), (195, 198, 202), 5)
    cv2.circle(rim, (c, c), 5, (90, 92, 96), -1)
    hl = fill("headlight", (215, 220, 225), 6.0)
    hl[3:-3, 3:12] = (250, 250, 245)
    hl[3:-3, 18:28] = (250, 250, 245)
    tl = fill("taillight", (150, 18, 20), 6.0)
    tl[4:-4, 20:28] = (230, 230, 225)
    fill("indicator", (220, 130, 20), 6.0)
    plate = fill("plate", (232, 232, 226), 2.0)
    for x in range(6, 58, 7):
        plate[5:12, x:x + 5] = (30, 30, 40)
    grille = fill("grille", (18, 18, 20), 2.0)
    grille[::4] = (60, 62, 66)
    grille[:, ::6] = (60, 62, 66)
    fill("bumper", (38, 39, 42), 3.0)
    fill("shadow", (12, 12, 13), 1.0)
    glass = fill("glass", (30, 36, 44), 2.0)
    glass += np.linspace(50, -8, 64)[:, None, None]   # the sky's reflection in the top of the glass
    ok, buf = cv2.imencode(".png", np.clip(img, 0, 255).astype(np.uint8)[:, :, ::-1])
    if not ok:
        raise RuntimeError("PNG encoding of the car trim texture failed")
    return buf.tobytes()


def _trim_uv(name: str) -> UVRect:
    x0, y0, x1, y1 = _TRIM_REGIONS[name]
    return UVRect((x0 + 0.5) / 256, (y0 + 0.5) / 64, (x1 - 0.5) / 256, (y1 - 0.5) / 64)


def _side_profile(kind: str) -> np.ndarray:
    """Counter-clockwise (x forward, z up) outline of the lower body, wheel arches cut out, m."""
    length, _, _ = PROP_SIZES[kind]
    c = CAR_SHAPES[kind]
    front, rear = 0.5 * length - 0.04, -0.5 * length + 0.04
    xf = 0.5 * length - c.front_overhang_m
    xr = xf - c.wheelbase_m
    ra, zc, sill = c.wheel_radius_m + 0.06, c.wheel_radius_m, 0.30
    pts = [(front, 0.34)]
    for x_axle in (xf, xr):   # front arch, then rear arch (walking rearwards along the bottom)
        pts.append((x_axle + ra, sill))
        for th in np.linspace(0.0, math.pi, 9)[1:-1]:
            pts.append((x_axle + ra * math.cos(th), zc + ra * math.sin(th)))
        pts.append((x_axle - ra, sill))
    pts += [(rear, 0.34), (rear, 0.62), (rear + 0.04, c.boot_m - 0.06), (rear + 0.30, c.boot_m),
            (0.5 * length - c.rear_glass_base_m, c.belt_m + 0.02), (0.5 * length - c.windscreen_base_m, c.belt_m),
            (front - 0.28, c.bonnet_front_m + 0.05), (front - 0.04, c.bonnet_front_m - 0.04), (front, 0.56)]
    poly = np.array(pts)
    area = 0.5 * np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    return poly if area > 0 else poly[::-1]


@functools.lru_cache(maxsize=4)
def _car_meshes(kind: str) -> dict[str, MeshBuilder]:
    """The body, glass, wheels and trim meshes of a car kind, in its frame (x forward, z up, origin on
    the ground at the footprint centre)."""
    length, width, height = PROP_SIZES[kind]
    c = CAR_SHAPES[kind]
    body, glass, wheels, trim = MeshBuilder(), MeshBuilder(), MeshBuilder(), MeshBuilder()
    plain = UVRect(0, 0, 1, 1)
    # lower body: the profile extruded across the width (side panels + rim quads)
    prof = _side_profile(kind)
    hw = 0.5 * width - 0.01
    tris = ear_clip(prof)
    for y in (hw, -hw):
        # a triangle counter-clockwise in (x, z) faces −y, so the +y panel takes them reversed
        v = np.column_stack([prof[:, 0], np.full(len(prof), y), prof[:, 1]])
        body.add(v, np.tile([0.0, math.copysign(1.0, y), 0.0], (len(v), 1)), np.zeros((len(v), 2)),
                 tris[:, ::-1] if y > 0 else tris)
    n = len(prof)
    for k in range(n):
        (x0, z0), (x1, z1) = prof[k], prof[(k + 1) % n]
        body.quad((x0, hw, z0), (x1, hw, z1), (x1, -hw, z1), (x0, -hw, z0), plain)
    # cabin: tapered greenhouse; glass all round, painted roof and B-pillars
    x_ws, x_rf = 0.5 * length - c.windscreen_base_m, 0.5 * length - c.roof_front_m
    x_rr, x_rg = 0.5 * length - c.roof_rear_m, 0.5 * length - c.rear_glass_base_m
    zb, zt = c.belt_m, height
    wb, wt = 0.46 * width, 0.39 * width
    g = _trim_uv("glass")
    glass.quad((x_ws, -wb, zb), (x_ws, wb, zb), (x_rf, wt, zt), (x_rf, -wt, zt), g)       # windscreen
    glass.quad((x_rg, wb, zb), (x_rg, -wb, zb), (x_rr, -wt, zt), (x_rr, wt, zt), g)       # rear glass
    xb = 0.5 * (x_rf + x_rr) - 0.1                                                         # B-pillar
    for s in (1.0, -1.0):
        def side(x_lo, x_hi, xt_lo, xt_hi, mesh, uv):
            a, b = (x_lo, s * wb, zb), (x_hi, s * wb, zb)
            cc, d = (xt_hi, s * wt, zt), (xt_lo, s * wt, zt)
            if s > 0:
                mesh.quad(b, a, d, cc, uv)
            else:
                mesh.quad(a, b, cc, d, uv)
        side(x_rg, xb - 0.06, x_rr, xb - 0.06, glass, g)
        side(xb + 0.06, x_ws, xb + 0.06, x_rf, glass, g)
        side(xb - 0.06, xb + 0.06, xb - 0.06, xb + 0.06, body, plain)
    body.quad((x_rr, -wt, zt), (x_rf, -wt, zt), (x_rf, wt, zt), (x_rr, wt, zt), plain)     # roof
    # wheels: tyres with the rim painted on the outer face
    xf = 0.5 * length - c.front_overhang_m
    r = c.wheel_radius_m
    for x_axle in (xf, xf - c.wheelbase_m):
        for s in (1.0, -1.0):
            base = (x_axle, s * (0.5 * width - 0.01), r)
            wheels.frustum(base, r, r, 0.21, 12, axis=(0.0, -s, 0.0), uv=_trim_uv("tyre"), cap_uv=_trim_uv("rim"),
                           caps="bottom")
    # trim: bumpers, grille, lamps, plates (all inside the footprint)
    fx, rx = 0.5 * length, -0.5 * length
    tb = _trim_uv("bumper")
    trim.box((fx - 0.112, 0.0, 0.42), (0.1, 0.48 * width, 0.12), None, tb, faces="xXyYZz")
    trim.box((rx + 0.112, 0.0, 0.44), (0.1, 0.48 * width, 0.12), None, tb, faces="xXyYZz")
    trim.box((fx - 0.06, 0.0, 0.62), (0.03, 0.18 * width, 0.06), None, _trim_uv("grille"), faces="XyYZ")
    trim.box((fx - 0.006, 0.0, 0.42), (0.006, 0.15, 0.055), None, _trim_uv("plate"), faces="XyYZ")
    trim.box((rx + 0.006, 0.0, 0.45), (0.006, 0.15, 0.055), None, _trim_uv("plate"), faces="xyYZ")
    for s in (1.0, -1.0):
        trim.box((fx - 0.1, s * 0.36 * width, c.bonnet_front_m - 0.1), (0.07, 0.11 * width, 0.05), None,
                 _trim_uv("headlight"), faces="XyYZ")
        trim.box((rx + 0.05, s * 0.38 * width, c.boot_m - 0.17), (0.02, 0.09 * width, 0.06), None,
                 _trim_uv("taillight"), faces="xyYZ")
        ra = r + 0.06                                              # dark sill between the arches
        trim.box((xf - 0.5 * c.wheelbase_m, s * (hw + 0.004), 0.335), (0.5 * c.wheelbase_m - ra, 0.004, 0.035),
                 None, _trim_uv("sill"), faces="Y" if s > 0 else "y")
    # contact shadow: shadows are off (see twin.scene.compose.build_arena), so a dark patch on the road
    # under the car stands in for the one a real car casts (seen between the wheels)
    sx, sy = 0.5 * length - 0.15, 0.5 * width - 0.12
    trim.quad((-sx, -sy, 0.006), (sx, -sy, 0.006), (sx, sy, 0.006), (-sx, sy, 0.006), _trim_uv("shadow"))
    return {"body": body, "glass": glass, "wheels": wheels, "trim": trim}


def _ensure_car_assets(root: mjcf.RootElement, kind: str) -> None:
    """Add the shared materials and ``kind``'s meshes to ``root`` once."""
    if root.find("material", "car_paint") is None:
        root.asset.add("texture", name="car_trim", type="2d", file=mjcf.Asset(_trim_png(), ".png"))
        root.asset.add("material", name="car_paint", rgba=[0.6, 0.6, 0.62, 1], specular=0.6, shininess=0.7)
        root.asset.add("material", name="car_glass", texture="car_trim", specular=0.9, shininess=0.95)
        root.asset.add("material", name="car_trim", texture="car_trim", specular=0.3, shininess=0.4)
    if root.find("mesh", f"{kind}_body") is None:
        for part, mb in _car_meshes(kind).items():
            mb.add_asset(root, f"{kind}_{part}")


def add_prop(worldbody, name: str, spec: PropSpec) -> None:
    """Add prop ``spec`` as the mocap body ``name``."""
    vis = dict(contype=0, conaffinity=0, group=ROAD_GROUP)
    body = worldbody.add("body", name=name, mocap=True, pos=[spec.x_m, spec.y_m, 0.0],
                         euler=[0, 0, spec.yaw_rad])
    length, width, height = PROP_SIZES[spec.kind]
    if spec.kind.endswith("car"):
        _ensure_car_assets(worldbody.root, spec.kind)
        for part, material in (("body", "car_paint"), ("glass", "car_glass"), ("wheels", "car_trim"),
                               ("trim", "car_trim")):
            attrs = dict(rgba=(*spec.rgb, 1)) if part == "body" else {}
            body.add("geom", name=f"{name}_{part}", type="mesh", mesh=f"{spec.kind}_{part}", material=material,
                     **attrs, **vis)
    elif spec.kind == "pole":
        body.add("geom", name=f"{name}_post", type="cylinder", size=[0.08, height / 2], pos=[0, 0, height / 2],
                 rgba=(0.45, 0.46, 0.48, 1), **vis)
        body.add("geom", name=f"{name}_arm", type="box", size=[0.6, 0.05, 0.04], pos=[0.0, 0.6, height - 0.1],
                 euler=[0, 0, math.pi / 2], rgba=(0.45, 0.46, 0.48, 1), **vis)
    else:
        body.add("geom", name=f"{name}_post", type="cylinder", size=[0.035, 1.1], pos=[0, 0, 1.1],
                 rgba=(0.5, 0.5, 0.52, 1), **vis)
        body.add("geom", name=f"{name}_plate", type="box", size=[0.01, 0.375, 0.375], pos=[0, 0, 2.5],
                 rgba=(*spec.rgb, 1), **vis)
