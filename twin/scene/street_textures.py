"""The street dressing's texture atlas: building facades, roofs, foliage, bark, fences, furniture paint,
painted procedurally with numpy/cv2 from a seed (one image, so all the dressing shares one material).

Facades are drawn to scale (:data:`FACADE_PX_PER_M`) from the ground up: a building uses the bottom-left
part of its design that matches its width and height, so windows keep their size on any building.
Designs are either *blocks* (shops or flats on the ground floor, 1–7 floors above) or *houses* (two
floors, a gable roof added by the geometry). Every value of style (colours, floor heights, window
sizes) is assumed, chosen to look like an ordinary North-American/European street.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from twin.scene.meshes import UVRect

FACADE_PX_PER_M = 12.0
"""Facade texture resolution, px per m (a 1.4 m window is 17 px; at 10 m a texel is ≈ 4 image px)."""
BLOCK_DESIGN_M = (30.0, 24.0)
"""Width and height of a block facade design, m (the largest block the street builds)."""
HOUSE_DESIGN_M = (13.0, 6.0)
"""Width and wall height of a house facade design, m."""
N_BLOCK_DESIGNS, N_HOUSE_DESIGNS = 10, 8
NIGHT_WALL_GAIN = 0.15
"""Brightness of the night atlas' facades relative to the day's (it is drawn self-lit, as emission)."""
NIGHT_LIT_SHARE = {"flat": 0.3, "shop": 0.6}
"""Share of windows lit at night, of flats and of shop fronts (assumed)."""
TEXTURE_VARIANTS = 4
"""Distinct atlases (and skies): a scene seed ``s`` uses texture seed ``s % TEXTURE_VARIANTS``, so a
dataset's many scene variants share a few cached atlases (painting one takes ≈ 0.3 s) while every
seed still gets its own layout."""
ATLAS_WIDTH_PX = 2048
_PAD_PX = 3

_WALLS = [(150, 72, 56), (118, 62, 50), (200, 186, 152), (224, 214, 190), (172, 172, 166), (226, 224, 218),
          (198, 160, 96), (160, 178, 192), (170, 188, 160), (122, 98, 78), (150, 150, 144), (188, 120, 92)]
_SIGNS = [(180, 30, 30), (30, 70, 150), (20, 110, 60), (220, 180, 40), (40, 40, 40), (200, 90, 30), (120, 40, 110)]


@dataclass(frozen=True)
class FacadeDesign:
    """Metadata of one painted facade (sizes in m; ``rect`` is its place in the atlas)."""

    kind: str                   # "block" or "house"
    width_m: float
    height_m: float
    ground_floor_m: float
    floor_m: float
    bay_m: float
    roof: str                   # atlas region of its roof
    rect: UVRect = UVRect(0, 0, 1, 1)

    def part(self, width_m: float, height_m: float) -> UVRect:
        """Atlas rect of the bottom-left ``width_m`` × ``height_m`` of this facade (clipped to the design)."""
        fu = min(1.0, width_m / self.width_m)
        fv = min(1.0, height_m / self.height_m)
        return self.rect.sub(0.0, 1.0 - fv, fu, 1.0)


@dataclass(frozen=True)
class Atlas:
    """The painted atlas: PNG bytes (by day, and the night version: walls dimmed to
    :data:`NIGHT_WALL_GAIN`, about a third of the windows lit), its size, named regions and the
    facade designs."""

    png: bytes
    night_png: bytes
    width_px: int
    height_px: int
    regions: dict
    designs: tuple


def facade_designs(seed: int) -> tuple[FacadeDesign, ...]:
    """The facade designs of texture seed ``seed`` (metadata only; cheap and deterministic)."""
    rng = np.random.default_rng([seed, 21])
    out = []
    for _ in range(N_BLOCK_DESIGNS):
        out.append(FacadeDesign("block", *BLOCK_DESIGN_M, ground_floor_m=float(rng.uniform(3.6, 4.6)),
                                floor_m=float(rng.uniform(2.9, 3.4)), bay_m=float(rng.uniform(2.6, 3.8)),
                                roof="roof_flat"))
    for _ in range(N_HOUSE_DESIGNS):
        out.append(FacadeDesign("house", *HOUSE_DESIGN_M, ground_floor_m=float(rng.uniform(2.8, 3.1)),
                                floor_m=float(rng.uniform(2.6, 2.9)), bay_m=float(rng.uniform(2.4, 3.2)),
                                roof=str(rng.choice(["roof_tiles_red", "roof_tiles_grey", "roof_tiles_brown"]))))
    return tuple(out)


# ----------------------------------------------------------------------------------------- painting helpers
def _noise(rng, h, w, amp, cell=None):
    if cell is None:
        return rng.normal(0.0, amp, (h, w, 1)).astype(np.float32)
    g = rng.normal(0.0, 1.0, (max(2, int(h / cell) + 2), max(2, int(w / cell) + 2))).astype(np.float32)
    return amp * cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC)[:, :, None]


def _rect(img, x0, y0, x1, y1, col):
    """Fill pixel rect [x0, x1) × [y0, y1) (floats rounded) with colour ``col`` (or an array)."""
    h, w = img.shape[:2]
    a, b = int(round(max(0, min(x0, x1)))), int(round(min(w, max(x0, x1))))
    c, d = int(round(max(0, min(y0, y1)))), int(round(min(h, max(y0, y1))))
    if a < b and c < d:
        img[c:d, a:b] = col
    return slice(c, d), slice(a, b)


def _window(img, rng, panes, x0, y0, x1, y1, frame, curtain_p=0.3, shop=False):
    """A framed window (pixel rect, y down) with sky-reflecting glass and sometimes curtains; its glass
    rect goes to ``panes`` (with ``shop``) for the night atlas."""
    _rect(img, x0 - 1, y0 - 1, x1 + 1, y1 + 1, frame)
    rows, cols = _rect(img, x0, y0, x1, y1, 0)
    hh = rows.stop - rows.start
    if hh <= 0 or cols.stop <= cols.start:
        return
    panes.append((rows, cols, shop))
    t = np.linspace(0.0, 1.0, hh)[:, None, None]
    top = np.array([120, 138, 156], np.float32) * rng.uniform(0.8, 1.15)
    bottom = np.array([38, 46, 56], np.float32) * rng.uniform(0.8, 1.2)
    glass = top * (1 - t) + bottom * t
    if rng.random() < curtain_p:
        glass = glass * 0.5 + np.array([150, 138, 118], np.float32) * 0.5 * rng.uniform(0.7, 1.1)
    img[rows, cols] = glass
    if cols.stop - cols.start >= 12:   # mullion
        mid = (cols.start + cols.stop) // 2
        img[rows, mid:mid + 1] = frame
    _rect(img, x0 - 2, y1 + 1, x1 + 2, y1 + 2.5, np.array(frame, np.float32) * 0.8)   # sill


def _wall(rng, h, w, base, brick: bool, siding: bool, ppm):
    img = np.empty((h, w, 3), np.float32)
    img[:] = np.array(base, np.float32)
    img += _noise(rng, h, w, 5.0) + _noise(rng, h, w, 7.0, cell=2.5 * ppm)
    if brick:
        for y in np.arange(h - 1, 0, -0.3 * ppm):
            img[int(y):int(y) + 1] *= 1.12
    if siding:
        for y in np.arange(h - 1, 0, -0.2 * ppm):
            img[int(y):int(y) + 1] *= 0.85
    img *= np.linspace(0.97, 1.0, h)[:, None, None]   # a little weathering from the ground up
    img[-int(0.35 * ppm):] *= 0.75                     # plinth
    return img


def _paint_block(d: FacadeDesign, rng, ppm, panes: list) -> np.ndarray:
    w, h = int(round(d.width_m * ppm)), int(round(d.height_m * ppm))
    base = _WALLS[int(rng.integers(len(_WALLS)))]
    brick = base in _WALLS[:2] or base == _WALLS[-1]
    img = _wall(rng, h, w, base, brick, False, ppm)

    def y_of(z):  # image row of height z above the ground
        return h - z * ppm

    frame = [(236, 236, 232), (60, 60, 62), (120, 86, 60), (200, 200, 196)][int(rng.integers(4))]
    win_w = d.bay_m * float(rng.uniform(0.42, 0.62))
    win_h = float(rng.uniform(1.3, 1.9))
    sill = float(rng.uniform(0.8, 1.0))
    n_bays = int(d.width_m / d.bay_m)
    # upper floors
    z = d.ground_floor_m
    band = rng.random() < 0.5
    while z + sill + win_h < d.height_m:
        if band:
            _rect(img, 0, y_of(z) - 1, w, y_of(z) + 1, np.array(base, np.float32) * 0.82)
        for i in range(n_bays):
            cx = (i + 0.5) * d.bay_m * ppm
            _window(img, rng, panes, cx - 0.5 * win_w * ppm, y_of(z + sill + win_h), cx + 0.5 * win_w * ppm,
                    y_of(z + sill), frame)
        z += d.floor_m
    # ground floor: shops (glass, sign band, door) or flats (door and windows)
    g = d.ground_floor_m
    if rng.random() < 0.6:
        sign = _SIGNS[int(rng.integers(len(_SIGNS)))]
        _rect(img, 0, y_of(g - 0.25), w, y_of(g - 0.95), sign)
        for k in range(int(rng.integers(3, 9))):   # lettering blocks on the sign band
            x = rng.uniform(0.05, 0.9) * w
            _rect(img, x, y_of(g - 0.4), x + rng.uniform(0.3, 1.2) * ppm, y_of(g - 0.8),
                  (240, 240, 235) if sum(sign) < 400 else (30, 30, 30))
        shop_frame = (50, 52, 56) if rng.random() < 0.6 else frame
        door_bay = int(rng.integers(max(1, n_bays)))
        for i in range(n_bays):
            x0, x1 = i * d.bay_m * ppm + 0.25 * ppm, (i + 1) * d.bay_m * ppm - 0.25 * ppm
            if i == door_bay:
                _rect(img, x0 + 0.6 * ppm, y_of(2.3), x1 - 0.6 * ppm, y_of(0.0), (40, 36, 34))
                _window(img, rng, panes, x0 + 0.7 * ppm, y_of(2.2), x1 - 0.7 * ppm, y_of(0.05), shop_frame,
                        curtain_p=0.0, shop=True)
            else:
                _window(img, rng, panes, x0, y_of(g - 1.15), x1, y_of(0.45), shop_frame, curtain_p=0.15, shop=True)
    else:
        door_bay = int(rng.integers(max(1, n_bays)))
        door = [(90, 50, 30), (40, 50, 70), (30, 30, 30), (120, 30, 30)][int(rng.integers(4))]
        for i in range(n_bays):
            cx = (i + 0.5) * d.bay_m * ppm
            if i == door_bay:
                _rect(img, cx - 0.55 * ppm - 2, y_of(2.35), cx + 0.55 * ppm + 2, y_of(0.0), frame)
                _rect(img, cx - 0.55 * ppm, y_of(2.25), cx + 0.55 * ppm, y_of(0.0), door)
            else:
                _window(img, rng, panes, cx - 0.5 * win_w * ppm, y_of(1.0 + win_h), cx + 0.5 * win_w * ppm,
                        y_of(1.0), frame)
    return img


def _paint_house(d: FacadeDesign, rng, ppm, panes: list) -> np.ndarray:
    w, h = int(round(d.width_m * ppm)), int(round(d.height_m * ppm))
    base = [(232, 228, 214), (200, 210, 214), (214, 196, 160), (150, 72, 56), (176, 190, 170), (240, 240, 236),
            (190, 170, 140), (120, 130, 140)][int(rng.integers(8))]
    siding = rng.random() < 0.55
    img = _wall(rng, h, w, base, not siding and base == (150, 72, 56), siding, ppm)

    def y_of(z):
        return h - z * ppm

    frame = (240, 240, 236) if rng.random() < 0.7 else (70, 60, 50)
    shutters = rng.random() < 0.4
    shutter = [(40, 70, 50), (40, 50, 80), (30, 30, 30), (120, 40, 40)][int(rng.integers(4))]
    n_bays = int(d.width_m / d.bay_m)
    door_bay = int(rng.integers(max(1, min(n_bays, 4))))
    garage = rng.random() < 0.35 and n_bays >= 3
    for floor, z in enumerate((0.0, d.ground_floor_m)):
        for i in range(n_bays):
            cx = (i + 0.5) * d.bay_m * ppm
            if floor == 0 and i == door_bay:
                _rect(img, cx - 0.5 * ppm - 2, y_of(2.25), cx + 0.5 * ppm + 2, y_of(0.0), frame)
                _rect(img, cx - 0.5 * ppm, y_of(2.15), cx + 0.5 * ppm, y_of(0.0),
                      [(90, 50, 30), (40, 50, 70), (160, 40, 40), (250, 250, 250)][int(rng.integers(4))])
                continue
            if floor == 0 and garage and i == n_bays - 1:
                _rect(img, cx - 1.2 * ppm, y_of(2.2), cx + 1.2 * ppm, y_of(0.0), (200, 200, 196))
                for y in np.arange(y_of(2.2), y_of(0.0), 0.45 * ppm):
                    _rect(img, cx - 1.2 * ppm, y, cx + 1.2 * ppm, y + 1, (150, 150, 146))
                continue
            x0, x1 = cx - 0.55 * ppm, cx + 0.55 * ppm
            y0, y1 = y_of(z + 2.2), y_of(z + 0.9)
            _window(img, rng, panes, x0, y0, x1, y1, frame, curtain_p=0.5)
            if shutters:
                _rect(img, x0 - 0.45 * ppm, y0, x0 - 1, y1, shutter)
                _rect(img, x1 + 1, y0, x1 + 0.45 * ppm, y1, shutter)
    _rect(img, 0, 0, w, 0.25 * ppm, np.array(base, np.float32) * 0.7)   # eaves shadow
    return img


def _swatch(name: str, rng, w: int, h: int) -> np.ndarray:
    """A small material texture by name."""
    img = np.zeros((h, w, 3), np.float32)
    if name.startswith("leaves") or name in ("conifer", "hedge"):
        base = {"leaves_0": (52, 86, 36), "leaves_1": (72, 102, 42), "leaves_2": (96, 112, 46),
                "conifer": (34, 62, 38), "hedge": (50, 82, 38)}[name]
        img[:] = base
        img += _noise(rng, h, w, 14.0, cell=10) + _noise(rng, h, w, 12.0, cell=3) + _noise(rng, h, w, 10.0)
        dark = (_noise(rng, h, w, 1.0, cell=5)[:, :, 0] > 1.1)
        img[dark] *= 0.45
        light = (_noise(rng, h, w, 1.0, cell=2)[:, :, 0] > 1.6)
        img[light] *= 1.35
    elif name == "bark":
        img[:] = (82, 68, 54)
        img += _noise(rng, h, w, 6.0) + cv2.resize(rng.normal(0, 14, (2, w)).astype(np.float32), (w, h))[:, :, None]
    elif name.startswith("roof_tiles"):
        base = {"roof_tiles_red": (140, 64, 48), "roof_tiles_grey": (70, 72, 78),
                "roof_tiles_brown": (100, 76, 60)}[name]
        img[:] = base
        img += _noise(rng, h, w, 6.0)
        for y in range(0, h, 6):
            img[y:y + 1] *= 0.6
            off = 0 if (y // 6) % 2 else 4
            for x in range(off, w, 8):
                img[y:y + 6, x:x + 1] *= 0.8
    elif name == "roof_flat":
        img[:] = (120, 118, 114)
        img += _noise(rng, h, w, 10.0)
    elif name == "cornice":
        img[:] = (200, 196, 186)
        img += _noise(rng, h, w, 5.0)
        img[h // 2:] *= 0.8
    elif name == "picket":
        img[:] = (48, 70, 40)   # garden behind
        img += _noise(rng, h, w, 10.0, cell=4)
        for x in range(0, w, 8):
            img[4:, x:x + 5] = (226, 224, 216)
            img[2:4, x + 1:x + 4] = (226, 224, 216)
        img[int(0.3 * h):int(0.3 * h) + 3] = (210, 208, 200)
        img[int(0.75 * h):int(0.75 * h) + 3] = (210, 208, 200)
    elif name == "railing":
        img[:] = (92, 108, 80)
        img += _noise(rng, h, w, 10.0, cell=4)
        for x in range(0, w, 6):
            img[:, x:x + 2] = (34, 36, 38)
        img[:3] = (34, 36, 38)
        img[int(0.85 * h):int(0.85 * h) + 2] = (34, 36, 38)
    elif name in ("brick_wall", "stone_wall"):
        img[:] = (146, 70, 54) if name == "brick_wall" else (150, 146, 136)
        img += _noise(rng, h, w, 8.0)
        step = 5 if name == "brick_wall" else 9
        for y in range(0, h, step):
            img[y:y + 1] = (180, 176, 166)
            off = 0 if (y // step) % 2 else step
            for x in range(off, w, 2 * step):
                img[y:y + step, x:x + 1] = (180, 176, 166)
        img[:4] = (170, 168, 160)   # coping
    elif name == "wood":
        img[:] = (138, 94, 56)
        img += _noise(rng, h, w, 6.0)
        for y in range(0, h, 8):
            img[y:y + 1] *= 0.55
    elif name == "bollard":
        img[:] = (52, 54, 58)
        img += _noise(rng, h, w, 4.0)
        img[int(0.12 * h):int(0.24 * h)] = (225, 225, 220)
    elif name == "shelter_glass":
        img[:] = (70, 86, 96)
        img += np.linspace(30, -10, h)[:, None, None]
        img[:, :3] = img[:, -3:] = img[:3] = img[-3:] = (60, 62, 66)
    elif name.startswith("poster"):
        c1, c2 = rng.uniform(40, 240, 3), rng.uniform(40, 240, 3)
        t = np.linspace(0, 1, h)[:, None, None]
        img[:] = c1 * (1 - t) + c2 * t
        for _ in range(4):
            x, y = rng.uniform(0, w), rng.uniform(0, h)
            colour = tuple(float(c) for c in rng.uniform(0, 255, 3))
            cv2.circle(img, (int(x), int(y)), int(rng.uniform(4, w / 3)), colour, -1)
        _rect(img, 0.1 * w, 0.75 * h, 0.9 * w, 0.85 * h, (250, 250, 250))
        img[:, :3] = img[:, -3:] = img[:3] = img[-3:] = (60, 62, 66)
    else:
        base = {"metal_dark": (44, 47, 52), "metal_grey": (128, 133, 138), "lamp_metal": (88, 98, 94),
                "bin_green": (38, 74, 50), "hydrant_red": (178, 34, 28), "hydrant_yellow": (210, 168, 38),
                "concrete_block": (168, 166, 160), "lens": (230, 228, 220)}[name]
        img[:] = base
        img += _noise(rng, h, w, 5.0) + _noise(rng, h, w, 4.0, cell=6)
    return img


SWATCHES = {
    "leaves_0": (256, 128), "leaves_1": (256, 128), "leaves_2": (256, 128), "conifer": (256, 128), "hedge": (256, 64),
    "bark": (64, 64), "roof_tiles_red": (128, 128), "roof_tiles_grey": (128, 128), "roof_tiles_brown": (128, 128),
    "roof_flat": (64, 64), "cornice": (64, 16), "picket": (128, 24), "railing": (128, 24), "brick_wall": (128, 24),
    "stone_wall": (128, 24), "wood": (64, 32), "bollard": (32, 64), "shelter_glass": (64, 64), "poster_0": (48, 64),
    "poster_1": (48, 64), "metal_dark": (32, 32), "metal_grey": (32, 32), "lamp_metal": (32, 32), "bin_green": (32, 32),
    "hydrant_red": (32, 32), "hydrant_yellow": (32, 32), "concrete_block": (32, 32), "lens": (16, 16),
}
"""Named material regions of the atlas and their size in pixels (width, height)."""


def _pack(sizes: list[tuple[str, int, int]], width_px: int) -> tuple[dict, int]:
    """Shelf packing: {name: (x, y)} and the total height (multiple of 16 px)."""
    x = y = shelf = 0
    out = {}
    for name, w, h in sizes:
        w2, h2 = w + 2 * _PAD_PX, h + 2 * _PAD_PX
        if x + w2 > width_px:
            x, y, shelf = 0, y + shelf, 0
        out[name] = (x + _PAD_PX, y + _PAD_PX)
        x += w2
        shelf = max(shelf, h2)
    return out, int(np.ceil((y + shelf) / 16.0) * 16)


@functools.lru_cache(maxsize=8)
def street_atlas(seed: int) -> Atlas:
    """The atlas of texture seed ``seed`` (cached: painting and encoding take ≈ 0.2 s)."""
    ppm = FACADE_PX_PER_M
    designs = facade_designs(seed)
    rng = np.random.default_rng([seed, 22])
    items = [(f"facade_{i}", int(round(d.width_m * ppm)), int(round(d.height_m * ppm))) for i, d in enumerate(designs)]
    items += [(n, w, h) for n, (w, h) in SWATCHES.items()]
    places, height_px = _pack(items, ATLAS_WIDTH_PX)
    atlas = np.full((height_px, ATLAS_WIDTH_PX, 3), 128.0, np.float32)
    regions = {}
    new_designs = []
    lit = []   # (rows, cols, shop) of every window pane, in atlas pixels
    for name, w, h in items:
        x, y = places[name]
        if name.startswith("facade_"):
            d = designs[int(name.split("_")[1])]
            panes: list = []
            img = (_paint_block if d.kind == "block" else _paint_house)(d, rng, ppm, panes)
            lit += [(slice(r.start + y, r.stop + y), slice(c.start + x, c.stop + x), shop) for r, c, shop in panes]
        else:
            img = _swatch(name, rng, w, h)
        # pad by repeating the edge pixels so mip-maps do not bleed neighbours in
        atlas[y - _PAD_PX:y + h + _PAD_PX, x - _PAD_PX:x + w + _PAD_PX] = cv2.copyMakeBorder(
            img, _PAD_PX, _PAD_PX, _PAD_PX, _PAD_PX, cv2.BORDER_REPLICATE)
        rect = UVRect((x + 0.5) / ATLAS_WIDTH_PX, (y + 0.5) / height_px, (x + w - 0.5) / ATLAS_WIDTH_PX,
                      (y + h - 0.5) / height_px)
        regions[name] = rect
        if name.startswith("facade_"):
            new_designs.append(FacadeDesign(**{**d.__dict__, "rect": rect}))
    night = atlas * NIGHT_WALL_GAIN
    for rows, cols, shop in lit:
        if rng.random() < NIGHT_LIT_SHARE["shop" if shop else "flat"]:
            warm = np.array([235.0, 196.0, 128.0]) * rng.uniform(0.55, 1.0)
            hh = rows.stop - rows.start
            night[rows, cols] = warm * np.linspace(0.8, 1.0, hh)[:, None, None]   # ceiling light: brighter below
    return Atlas(_encode(atlas), _encode(night), ATLAS_WIDTH_PX, height_px, regions, tuple(new_designs))


def _encode(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", np.clip(img, 0, 255).astype(np.uint8)[:, :, ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise RuntimeError("PNG encoding of the street atlas failed")
    return buf.tobytes()


def texture_seed(seed: int) -> int:
    """The texture seed of scene seed ``seed`` (see :data:`TEXTURE_VARIANTS`)."""
    return int(seed) % TEXTURE_VARIANTS


__all__ = ["FACADE_PX_PER_M", "FacadeDesign", "Atlas", "facade_designs", "street_atlas", "SWATCHES",
           "TEXTURE_VARIANTS", "texture_seed"]
