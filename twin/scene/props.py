"""Scene props: parked cars (occluders), poles and signs (distractors). All visual only, each one a
mocap body so a scene can move or hide it without being rebuilt."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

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


PROP_SIZES = {"small_car": (4.2, 1.75, 1.45), "large_car": (4.5, 1.8, 1.50), "pole": (0.2, 0.2, 5.0),
              "sign": (0.06, 0.75, 2.9)}
"""Length, width, height of each prop kind, m."""


def add_prop(worldbody, name: str, spec: PropSpec) -> None:
    """Add prop ``spec`` as the mocap body ``name``."""
    vis = dict(contype=0, conaffinity=0, group=ROAD_GROUP)
    body = worldbody.add("body", name=name, mocap=True, pos=[spec.x_m, spec.y_m, 0.0],
                         euler=[0, 0, spec.yaw_rad])
    length, width, height = PROP_SIZES[spec.kind]
    if spec.kind.endswith("car"):
        rgba = (*spec.rgb, 1)
        body.add("geom", name=f"{name}_body", type="box", size=[length / 2, width / 2, 0.36], pos=[0, 0, 0.55],
                 rgba=rgba, **vis)
        body.add("geom", name=f"{name}_cabin", type="box", size=[0.26 * length, 0.45 * width, 0.27],
                 pos=[-0.05 * length, 0, 1.18], rgba=(0.12, 0.14, 0.17, 1), **vis)
        for i, (dx, dy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
            body.add("geom", name=f"{name}_wheel_{i}", type="cylinder", size=[0.31, 0.1],
                     pos=[dx * 0.32 * length, dy * (width / 2 - 0.1), 0.31], euler=[math.pi / 2, 0, 0],
                     rgba=(0.05, 0.05, 0.05, 1), **vis)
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
