"""Lighting presets: day, dusk, night (night: the car's low-beam headlights light the road)."""
from __future__ import annotations

from dataclasses import dataclass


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
        Skybox gradient colours.
    headlights : bool
        Whether the car's low beams are on.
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
    "day": Lighting((0.75, 0.75, 0.72), (0.3, 0.2, -1.0), (0.42, 0.42, 0.42), (0.45, 0.62, 0.88), (0.90, 0.93, 0.98)),
    "dusk": Lighting((0.55, 0.34, 0.20), (0.9, 0.3, -0.18), (0.16, 0.14, 0.15), (0.16, 0.18, 0.32), (0.85, 0.52, 0.34),
                     headlights=True),
    "night": Lighting((0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.06, 0.06, 0.07), (0.01, 0.01, 0.03), (0.05, 0.05, 0.08),
                      headlights=True),
}
"""Presets by name."""


def lighting(name: str) -> Lighting:
    """The preset called ``name``; a clear error naming the allowed ones otherwise."""
    try:
        return LIGHTING[name]
    except KeyError:
        raise ValueError(f"lighting={name!r}: allowed {sorted(LIGHTING)}") from None
