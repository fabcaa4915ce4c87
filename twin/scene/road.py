"""Road arenas built with ``dm_control.mjcf``: ground, road surface, lane markings, sky, sun.

World frame: x along the road, y to the left, z up; the ego lane's centre line is y = 0.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from dm_control import mjcf


@dataclass(frozen=True)
class StraightRoad:
    """A straight two-lane road.

    Parameters
    ----------
    length_m : float
        Length of the drawn road, m (physics has an infinite ground plane; this is only visual).
    start_x_m : float
        World x where the road starts, m.
    lane_width_m : float
        Lane width, m (3.5–3.7 m on US/EU roads; 3.6 assumed).
    lanes : int
        Number of lanes; the ego lane is the rightmost.
    dash_length_m, dash_gap_m : float
        Centre-line dashes (US MUTCD: 10 ft dash, 30 ft gap).
    line_width_m : float
        Width of the painted lines, m (MUTCD 4–6 in).
    """

    length_m: float = 400.0
    start_x_m: float = -50.0
    lane_width_m: float = 3.6
    lanes: int = 2
    dash_length_m: float = 3.05
    dash_gap_m: float = 9.14
    line_width_m: float = 0.15

    def __post_init__(self) -> None:
        checks = (("length_m", self.length_m, 1.0, 20_000.0), ("lane_width_m", self.lane_width_m, 2.5, 5.0),
                  ("lanes", self.lanes, 1, 6), ("dash_length_m", self.dash_length_m, 0.1, 50.0),
                  ("dash_gap_m", self.dash_gap_m, 0.1, 100.0), ("line_width_m", self.line_width_m, 0.05, 0.5))
        for name, v, lo, hi in checks:
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"road {name}={v!r}: allowed range [{lo}, {hi}]")
        if not math.isfinite(self.start_x_m):
            raise ValueError(f"road start_x_m={self.start_x_m!r}: must be finite")


def build_arena(road: StraightRoad, timestep_s: float) -> mjcf.RootElement:
    """A scene root with options, sky, light, ground and the road drawn on it."""
    root = mjcf.RootElement(model="mkz_scene")
    root.option.timestep = timestep_s
    root.option.integrator = "Euler"
    root.visual.headlight.ambient = [0.35, 0.35, 0.35]
    root.visual.map.znear = 0.05
    root.visual.map.zfar = 600.0
    root.asset.add("texture", name="sky", type="skybox", builtin="gradient", rgb1=[0.55, 0.7, 0.9],
                   rgb2=[0.95, 0.97, 1.0], width=256, height=256)
    root.asset.add("texture", name="grass", type="2d", builtin="checker", rgb1=[0.26, 0.36, 0.17],
                   rgb2=[0.30, 0.40, 0.20], width=256, height=256, mark="random", random=0.2,
                   markrgb=[0.35, 0.33, 0.2])
    root.asset.add("material", name="grass", texture="grass", texrepeat=[400, 400])
    root.asset.add("material", name="asphalt", rgba=[0.22, 0.22, 0.23, 1], specular=0.1)
    root.asset.add("material", name="paint_white", rgba=[0.93, 0.93, 0.90, 1], specular=0.2)
    root.worldbody.add("light", name="sun", directional=True, pos=[0, 0, 50], dir=[0.3, 0.2, -1.0],
                       diffuse=[0.8, 0.8, 0.78], castshadow=False)
    # the only collision surface: an infinite plane the tires roll on
    root.worldbody.add("geom", name="ground", type="plane", size=[0, 0, 1], material="grass",
                       contype=1, conaffinity=1, condim=3, friction=[0.8, 0.005, 0.0001])
    road_body = root.worldbody.add("body", name="road")
    width = road.lanes * road.lane_width_m
    y_right = -0.5 * road.lane_width_m
    y_mid = y_right + 0.5 * width
    x_mid = road.start_x_m + 0.5 * road.length_m
    visual = dict(contype=0, conaffinity=0, group=1)
    road_body.add("geom", name="surface", type="box", material="asphalt",
                  pos=[x_mid, y_mid, 0.001], size=[0.5 * road.length_m, 0.5 * width + 0.3, 0.001], **visual)
    hw = 0.5 * road.line_width_m
    for side, y in (("right", y_right + hw), ("left", y_right + width - hw)):
        road_body.add("geom", name=f"edge_line_{side}", type="box", material="paint_white",
                      pos=[x_mid, y, 0.0025], size=[0.5 * road.length_m, hw, 0.0005], **visual)
    period = road.dash_length_m + road.dash_gap_m
    for lane in range(1, road.lanes):
        y = y_right + lane * road.lane_width_m
        n = int(road.length_m // period)
        for i in range(n):
            x = road.start_x_m + i * period + 0.5 * road.dash_length_m
            road_body.add("geom", name=f"dash_{lane}_{i}", type="box", material="paint_white",
                          pos=[x, y, 0.0025], size=[0.5 * road.dash_length_m, hw, 0.0005], **visual)
    return root
