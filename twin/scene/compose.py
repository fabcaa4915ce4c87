"""Compose simulation scenes from parts with ``dm_control.mjcf``: road arena + MKZ + pedestrians."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from dm_control import mjcf

from twin.scene.pedestrian import ADULT, PedestrianTarget, standing_figure
from twin.scene.road import StraightRoad, build_arena

ASSETS_DIR = Path(__file__).resolve().parents[2] / "assets"
MKZ_XML = ASSETS_DIR / "mjcf" / "lincoln_mkz" / "mkz.xml"
CAR_PREFIX = "lincoln_mkz/"
"""Name prefix of every car element in a composed scene."""


@dataclass(frozen=True)
class PedestrianPlacement:
    """A pedestrian standing at world (x, y), m, facing ``yaw_rad`` (0 faces the road's +x)."""

    x_m: float
    y_m: float
    yaw_rad: float = 0.0
    target: PedestrianTarget = ADULT


@dataclass(frozen=True)
class SceneSpec:
    """What goes into a scene."""

    road: StraightRoad = field(default_factory=StraightRoad)
    pedestrians: tuple[PedestrianPlacement, ...] = ()
    timestep_s: float = 0.002


def load_car() -> mjcf.RootElement:
    """``mkz.xml`` ready to attach: its free joint and keyframe move to the attachment frame/scene."""
    car = mjcf.from_path(str(MKZ_XML))
    car.find("joint", "root").remove()
    for key in list(car.keyframe.key):
        key.remove()
    return car


def home_qpos() -> np.ndarray:
    """The ``home`` keyframe of ``mkz.xml`` (same joint layout as a composed scene's car)."""
    return np.array(mjcf.from_path(str(MKZ_XML)).keyframe.key[0].qpos, dtype=float)


def build_scene(spec: SceneSpec) -> mjcf.RootElement:
    """The scene's MJCF root: arena, the car on a free joint at its home pose, the pedestrians."""
    root = build_arena(spec.road, spec.timestep_s)
    car = load_car()
    chassis = car.find("body", "chassis")
    frame = root.attach(car)
    frame.pos = chassis.pos
    chassis.pos = [0, 0, 0]
    frame.add("freejoint", name="car_root")
    for i, ped in enumerate(spec.pedestrians):
        fig = standing_figure(ped.target, name=f"pedestrian_{i}")
        pframe = root.attach(fig)
        pframe.pos = [ped.x_m, ped.y_m, 0.0]
        pframe.euler = [0.0, 0.0, ped.yaw_rad]
        pframe.mocap = True
    root.keyframe.add("key", name="home", qpos=home_qpos())
    return root
