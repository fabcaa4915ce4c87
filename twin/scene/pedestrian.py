"""Pedestrian targets as MJCF models (visual only: they never push the car).

The adult is the ISO 19206-2 articulated pedestrian target's envelope: 1.80 m tall, 0.50 m wide,
0.60 m deep (``shared/reference/pedestrian_aeb_protocols.md``). This standing figure is a simple
rigid stand-in; gait and appearance belong to the camera work.
"""
from __future__ import annotations

from dataclasses import dataclass

from dm_control import mjcf


@dataclass(frozen=True)
class PedestrianTarget:
    """Envelope of a pedestrian target, m (ISO 19206-2 adult by default)."""

    height_m: float = 1.80
    width_m: float = 0.50
    depth_m: float = 0.60


ADULT = PedestrianTarget()
CHILD = PedestrianTarget(height_m=1.154, width_m=0.298, depth_m=0.711)


def standing_figure(target: PedestrianTarget = ADULT, name: str = "pedestrian") -> mjcf.RootElement:
    """A standing person-shaped figure whose envelope matches ``target``; origin between the feet."""
    root = mjcf.RootElement(model=name)
    root.asset.add("material", name="skin", rgba=[0.80, 0.62, 0.50, 1])
    root.asset.add("material", name="shirt", rgba=[0.15, 0.30, 0.65, 1])
    root.asset.add("material", name="trousers", rgba=[0.12, 0.12, 0.15, 1])
    h, w = target.height_m, target.width_m
    vis = dict(contype=0, conaffinity=0, group=1)
    head_r = 0.065 * h
    leg_len = 0.47 * h
    torso_half = 0.15 * h
    torso_z = leg_len + torso_half
    root.worldbody.add("geom", name="head", type="sphere", size=[head_r], pos=[0, 0, h - head_r],
                       material="skin", **vis)
    root.worldbody.add("geom", name="torso", type="box", size=[0.11 * h * 0.6, 0.3 * w, torso_half],
                       pos=[0, 0, torso_z], material="shirt", **vis)
    for side, y in (("left", 0.13 * w), ("right", -0.13 * w)):
        root.worldbody.add("geom", name=f"leg_{side}", type="capsule", size=[0.05 * h * 0.6, 0.5 * leg_len - 0.03],
                           pos=[0, y, 0.5 * leg_len], material="trousers", **vis)
        root.worldbody.add("geom", name=f"arm_{side}", type="capsule", size=[0.025 * h, 0.13 * h],
                           pos=[0, 1.0 * y / 0.13 * 0.42, torso_z + 0.02 * h], material="shirt", **vis)
    root.worldbody.add("site", name="centre", pos=[0, 0, 0.5 * h], size=[0.02])
    return root
