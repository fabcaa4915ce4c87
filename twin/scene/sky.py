"""Procedural skybox: a sky gradient with clouds (day), a warm gradient (dusk) or a dark sky with an
urban glow (night), and a faint far skyline at the horizon, painted with numpy/cv2 from a seed.

The texture is a MuJoCo skybox in one image: 3 × 4 grid of square faces, layout ``.U..LFRB.D..``
(``gridsize="3 4"``). Each face pixel's world direction follows MuJoCo's skybox convention, checked
here by rendering a skybox whose colours encode their own direction (every view within 1° of the
camera ray): with ``a`` the column and ``b`` the row coordinate of a face, both in (−1, 1),

    R: (1, a, −b)   L: (−1, −a, −b)   B: (−a, 1, −b)   F: (a, −1, −b)   U: (a, −b, 1)   D: (a, b, −1).

The roof camera sees elevations of about −22° to +22°, so the detail is spent near the horizon: the
gradient changes most in the first 25° and clouds are drawn on a flat cloud layer seen in perspective
(thinning towards the horizon).
"""
from __future__ import annotations

import functools

import cv2
import numpy as np

from twin.scene.lighting import lighting

SKY_LAYOUT = ".U..LFRB.D.."
"""Grid layout of the skybox image (MuJoCo ``gridlayout``; ``gridsize`` is 3 × 4)."""
SKY_FACE_PX = 256
"""Side of one skybox face, px (90° across: 0.35° per pixel; the camera's pixels are 0.12°, but the sky
is smooth and filtered — assumed good enough, and a third of the painting time of 384 px)."""
CLOUD_LAYER_M = 1500.0
"""Height of the painted cloud layer above the camera, m (assumed: low cumulus)."""

# per preset (besides the zenith and horizon colours of twin.scene.lighting): below-horizon haze, cloud
# colour and shade, cover (0–1), far-skyline colour, share of lit skyline windows — 0–255 RGB, assumed
# to look like the named time of day
_SKY_STYLE = {
    "day": dict(ground=(150, 160, 160), cloud=(246, 246, 248), cloud_shade=(170, 178, 192), cover=0.45,
                skyline=(150, 165, 182), lights=0.0),
    "dusk": dict(ground=(110, 84, 78), cloud=(236, 150, 120), cloud_shade=(96, 76, 96), cover=0.35,
                 skyline=(70, 56, 70), lights=0.15),
    "night": dict(ground=(16, 15, 17), cloud=(30, 28, 32), cloud_shade=(10, 10, 16), cover=0.3,
                  skyline=(8, 8, 11), lights=0.5),
}


def _face_dirs(face: str, n: int) -> np.ndarray:
    """Unit world directions (n×n×3) of the pixels of skybox face ``face``."""
    a = (2.0 * (np.arange(n) + 0.5) / n - 1.0).astype(np.float32)
    A, B = np.meshgrid(a, a)   # A: column coordinate, B: row coordinate
    one = np.ones_like(A)
    comps = {"R": (one, A, -B), "L": (-one, -A, -B), "B": (-A, one, -B), "F": (A, -one, -B),
             "U": (A, -B, one), "D": (A, B, -one)}[face]
    d = np.stack(comps, axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _value_noise(rng: np.random.Generator, size_px: int, octaves: int = 5, base_cells: int = 4) -> np.ndarray:
    """Tileable-looking fractal value noise in [0, 1] (size_px²), from up-sampled random grids."""
    out = np.zeros((size_px, size_px), np.float32)
    amp, total = 1.0, 0.0
    cells = base_cells
    for _ in range(octaves):
        grid = rng.random((cells + 1, cells + 1)).astype(np.float32)
        out += amp * cv2.resize(grid, (size_px, size_px), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= 0.5
        cells *= 2
    return np.clip(out / total, 0.0, 1.0)


def paint_sky(preset: str, seed: int, face_px: int = SKY_FACE_PX) -> np.ndarray:
    """The skybox image (3·face_px × 4·face_px × 3, uint8 RGB) for lighting ``preset``, seeded."""
    if preset not in _SKY_STYLE:
        raise ValueError(f"sky preset={preset!r}: allowed {sorted(_SKY_STYLE)}")
    st = {k: np.array(v, np.float32) if isinstance(v, tuple) else v for k, v in _SKY_STYLE[preset].items()}
    preset_light = lighting(preset)
    st["zenith"] = np.array(preset_light.sky_top, np.float32) * 255.0
    st["horizon"] = np.array(preset_light.sky_horizon, np.float32) * 255.0
    rng = np.random.default_rng([seed, 7])
    cloud_px = 1024
    clouds = _value_noise(rng, cloud_px, octaves=6, base_cells=4)
    clouds = (clouds - clouds.mean()) / max(float(clouds.std()), 1e-6)   # z-scores
    cover = float(st["cover"]) * float(rng.uniform(0.6, 1.4))
    threshold = 2.2 * (0.5 - cover)   # ≈ the (1 − cover) quantile of a normal z-score
    # skyline: heights (rad) of far buildings and tree lines around the horizon, by azimuth
    n_az = 2048
    az_grid = np.linspace(-np.pi, np.pi, n_az, endpoint=False)
    skyline = np.zeros(n_az, np.float32)
    pos = 0
    while pos < n_az:
        w = int(rng.integers(6, 40))
        kind = rng.random()
        h = np.radians(rng.uniform(0.3, 1.2) if kind < 0.45 else rng.uniform(0.8, 3.2))
        if kind < 0.45:   # trees: rounded bumps
            bump = np.sin(np.linspace(0, np.pi, w)) ** 0.6 * h
        else:             # buildings: flat tops
            bump = np.full(w, h)
        skyline[pos:pos + w] = np.maximum(skyline[pos:pos + w], bump[: n_az - pos])
        pos += w + int(rng.integers(0, 12))
    window_seed = rng.random((n_az, 64)) < (0.06 * float(st["lights"]) * 4.0)
    img = np.zeros((3 * face_px, 4 * face_px, 3), np.uint8)
    for k, face in enumerate(SKY_LAYOUT):
        if face == ".":
            continue
        r0, c0 = divmod(k, 4)
        if face == "D":   # straight down: hidden by the ground, plain haze
            img[r0 * face_px:(r0 + 1) * face_px, c0 * face_px:(c0 + 1) * face_px] = st["ground"].astype(np.uint8)
            continue
        d = _face_dirs(face, face_px).astype(np.float32)
        elev = np.arcsin(np.clip(d[..., 2], -1.0, 1.0))
        az = np.arctan2(d[..., 1], d[..., 0])
        # gradient: horizon → zenith, fastest over the first ~25°
        t = np.clip(elev / np.radians(35.0), 0.0, 1.0) ** 0.6
        col = st["horizon"][None, None] * (1.0 - t[..., None]) + st["zenith"][None, None] * t[..., None]
        # clouds on a flat layer: coordinates where the ray meets it (only for rays going up)
        up = np.maximum(d[..., 2], 0.02)
        u = d[..., 0] / up * CLOUD_LAYER_M
        v = d[..., 1] / up * CLOUD_LAYER_M
        span = 16_000.0
        iu = ((u / span + 0.5) % 1.0) * (cloud_px - 1)
        iv = ((v / span + 0.5) % 1.0) * (cloud_px - 1)
        density = cv2.remap(clouds, iu.astype(np.float32), iv.astype(np.float32), cv2.INTER_LINEAR)
        density = np.clip((density - threshold) / 0.9, 0.0, 1.0)
        fade = np.clip((elev - np.radians(1.0)) / np.radians(10.0), 0.0, 1.0)   # hazy near the horizon
        density *= fade
        shade = np.clip((density - 0.3) / 0.7, 0.0, 1.0)[..., None]   # thick parts darker underneath
        cloud_col = st["cloud"][None, None] * (1.0 - 0.55 * shade) + st["cloud_shade"][None, None] * 0.55 * shade
        col = col * (1.0 - density[..., None] * 0.92) + cloud_col * density[..., None] * 0.92
        # far skyline and below-horizon haze
        ai = ((az + np.pi) / (2.0 * np.pi) * n_az).astype(np.int64) % n_az
        below = elev < skyline[ai]
        col[below] = st["skyline"]
        if st["lights"] > 0:
            ei = np.clip((elev / np.radians(3.2) * 63).astype(np.int64), 0, 63)
            lit = below & window_seed[ai, ei] & (elev > np.radians(0.1))
            col[lit] = np.array([200, 170, 110], np.float32) * float(st["lights"]) + col[lit] * 0.5
        col[elev < 0.0] = st["ground"]
        col += rng.normal(0.0, 1.2, col.shape[:2])[..., None]   # breaks up 8-bit banding
        img[r0 * face_px:(r0 + 1) * face_px, c0 * face_px:(c0 + 1) * face_px] = np.clip(col, 0, 255).astype(np.uint8)
    return img


@functools.lru_cache(maxsize=16)
def sky_png(preset: str, seed: int) -> bytes:
    """:func:`paint_sky` as PNG bytes (cached per preset and seed: painting takes ≈ 0.1–0.2 s)."""
    ok, buf = cv2.imencode(".png", paint_sky(preset, seed)[:, :, ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise RuntimeError("PNG encoding of the skybox failed")
    return buf.tobytes()


__all__ = ["SKY_LAYOUT", "SKY_FACE_PX", "paint_sky", "sky_png"]
