"""Lighting presets: day, dusk, night (dusk and night: the car's low-beam headlights and the street
lights are on), and seeded variations of the sun's direction (:func:`lighting_variant`)."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class Lighting:
    """One lighting preset (colours 0–1; all values assumed to look like the named time of day).

    Parameters
    ----------
    sun_diffuse : tuple
        Colour/intensity of the directional sun (zeros: no sun).
    sun_dir : tuple
        Direction the sunlight travels (world frame).
    ambient : tuple
        Ambient light of MuJoCo's headlight (light everywhere, no direction).
    sky_top, sky_horizon : tuple
        Sky colours above ~35° elevation and at the horizon (the painted skybox,
        :mod:`twin.scene.sky`, grades between them).
    headlights : bool
        Whether the car's low beams (and the street lights) are on.
    fog_rgba : tuple | None
        Haze colour (with distance fog) or None.
    """

    sun_diffuse: tuple[float, float, float]
    sun_dir: tuple[float, float, float]
    ambient: tuple[float, float, float]
    sky_top: tuple[float, float, float]
    sky_horizon: tuple[float, float, float]
    headlights: bool = False
    fog_rgba: tuple[float, float, float, float] | None = None


LIGHTING: dict[str, Lighting] = {
    "day": Lighting((0.75, 0.75, 0.72), (0.3, 0.2, -1.0), (0.42, 0.42, 0.42), (0.27, 0.48, 0.78), (0.77, 0.84, 0.91)),
    "dusk": Lighting((0.55, 0.34, 0.20), (0.9, 0.3, -0.18), (0.16, 0.14, 0.15), (0.16, 0.19, 0.36), (0.91, 0.58, 0.38),
                     headlights=True),
    "night": Lighting((0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.06, 0.06, 0.07), (0.012, 0.016, 0.04), (0.13, 0.12, 0.13),
                      headlights=True),
}
"""Presets by name."""


def lighting(name: str) -> Lighting:
    """The preset called ``name``; a clear error naming the allowed ones otherwise."""
    try:
        return LIGHTING[name]
    except KeyError:
        raise ValueError(f"lighting={name!r}: allowed {sorted(LIGHTING)}") from None


SUN_ELEVATION_RANGE_RAD: dict[str, tuple[float, float]] = {
    "day": (math.radians(25.0), math.radians(70.0)),
    "dusk": (math.radians(3.0), math.radians(12.0)),
}
"""Range of the sun's elevation above the horizon that :func:`lighting_variant` draws from, rad, per
preset with a sun (assumed: mid-latitude daytime, and the last hour before sunset)."""


def sun_direction(azimuth_rad: float, elevation_rad: float) -> tuple[float, float, float]:
    """Unit direction the sunlight travels (world frame) for a sun at ``azimuth_rad`` (from +x towards
    +y) and ``elevation_rad`` above the horizon (in (0, π/2])."""
    if not (math.isfinite(azimuth_rad) and math.isfinite(elevation_rad) and 0.0 < elevation_rad <= 0.5 * math.pi):
        raise ValueError(f"sun elevation_rad={elevation_rad!r}: allowed range (0, {0.5 * math.pi:.4f}] "
                         f"(azimuth_rad={azimuth_rad!r} must be finite)")
    ce = math.cos(elevation_rad)
    return (-ce * math.cos(azimuth_rad), -ce * math.sin(azimuth_rad), -math.sin(elevation_rad))


def sun_angles(direction) -> tuple[float, float]:
    """(azimuth_rad, elevation_rad) of the sun whose light travels along ``direction``."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    return math.atan2(-d[1], -d[0]), math.asin(-d[2])


def lighting_variant(name: str, rng: np.random.Generator) -> Lighting:
    """Preset ``name`` with the sun moved to a random azimuth (uniform) and an elevation drawn from
    :data:`SUN_ELEVATION_RANGE_RAD` (presets without a sun come back unchanged). Always draws two
    numbers from ``rng``, so what is drawn after it does not depend on the preset."""
    preset = lighting(name)
    azimuth, fraction = float(rng.uniform(-math.pi, math.pi)), float(rng.random())
    if name not in SUN_ELEVATION_RANGE_RAD:
        return preset
    lo, hi = SUN_ELEVATION_RANGE_RAD[name]
    return replace(preset, sun_dir=sun_direction(azimuth, lo + fraction * (hi - lo)))
