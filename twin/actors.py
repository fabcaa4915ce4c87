"""Runtime handles on a built scene's pedestrians and props (mocap bodies found by name)."""
from __future__ import annotations

from dataclasses import replace
from typing import Callable

import mujoco
import numpy as np

from twin.scene.pedestrian import PEDESTRIAN_GROUP, SEGMENTS, Motion, PedestrianSpec, segment_poses
from twin.scene.props import HIDDEN_Z_M, PropSpec


class Pedestrians:
    """Poses every pedestrian of a scene from its :class:`~twin.scene.pedestrian.Motion` at a given time."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, specs: tuple[PedestrianSpec, ...],
                 ground_height: Callable[[float, float], float] = lambda x, y: 0.0) -> None:
        self.model, self.data = model, data
        self.ground_height = ground_height
        self.specs = list(specs)
        self.visible = [True] * len(specs)
        self._mocap = [np.array([model.body(f"pedestrian_{i}_{s}").mocapid[0] for s in SEGMENTS])
                       for i in range(len(specs))]
        # geoms of each pedestrian (for segmentation masks and isolated renders)
        self.geom_owner = np.full(model.ngeom, -1, dtype=np.int64)
        for i, ids in enumerate(self._mocap):
            bodies = {model.body(f"pedestrian_{i}_{s}").id for s in SEGMENTS}
            for g in range(model.ngeom):
                if model.geom_bodyid[g] in bodies:
                    self.geom_owner[g] = i
        self._nominal_size = model.geom_size.copy()
        self._nominal_pos = model.geom_pos.copy()
        self._scale = [1.0] * len(specs)
        assert np.all(model.geom_group[self.geom_owner >= 0] == PEDESTRIAN_GROUP)

    def __len__(self) -> int:
        return len(self.specs)

    def set_motion(self, i: int, motion: Motion) -> None:
        """Give pedestrian ``i`` a new motion."""
        self.specs[i] = replace(self.specs[i], motion=motion)

    def set_scale(self, i: int, scale: float) -> None:
        """Resize pedestrian ``i`` to ``scale`` × its built size (height variety without a rebuild)."""
        geoms = self.geom_owner == i
        self.model.geom_size[geoms] = self._nominal_size[geoms] * scale
        self.model.geom_pos[geoms] = self._nominal_pos[geoms] * scale
        self._scale[i] = scale

    def set_colours(self, i: int, rgba_by_geom_suffix: dict[str, tuple]) -> None:
        """Recolour pedestrian ``i``'s geoms whose names end with the given suffixes."""
        for g in np.flatnonzero(self.geom_owner == i):
            name = self.model.geom(g).name
            for suffix, rgba in rgba_by_geom_suffix.items():
                if name.endswith(suffix):
                    self.model.geom_rgba[g] = rgba

    def height_m(self, i: int) -> float:
        """Current height of pedestrian ``i``, m."""
        return self.specs[i].height_m * self._scale[i]

    def target_dims(self, i: int) -> tuple[float, float, float]:
        """(height, width, depth) of pedestrian ``i``'s envelope, m."""
        s = self.specs[i].height_scale * self._scale[i]
        t = self.specs[i].target
        return t.height_m * s, t.width_m * s, t.depth_m * s

    def state(self, i: int, t_s: float):
        """Gait state of pedestrian ``i`` at ``t_s``."""
        return self.specs[i].motion.state_at(t_s, self.height_m(i))

    def update(self, t_s: float) -> None:
        """Write every pedestrian's segment poses for time ``t_s`` (hidden ones go below the ground)."""
        for i, spec in enumerate(self.specs):
            ids = self._mocap[i]
            if not self.visible[i]:
                self.data.mocap_pos[ids] = (0.0, 0.0, HIDDEN_Z_M)
                continue
            st = self.state(i, t_s)
            pos, quat = segment_poses(spec.target, st, height_scale=spec.height_scale * self._scale[i],
                                      ground_z_m=self.ground_height(st.x_m, st.y_m))
            self.data.mocap_pos[ids] = pos
            self.data.mocap_quat[ids] = quat


class Props:
    """Moves, shows and hides a scene's props."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, specs: tuple[PropSpec, ...]) -> None:
        self.model, self.data = model, data
        self.specs = list(specs)
        self._mocap = [model.body(f"prop_{i}").mocapid[0] for i in range(len(specs))]

    def __len__(self) -> int:
        return len(self.specs)

    def place(self, i: int, x_m: float, y_m: float, yaw_rad: float = 0.0) -> None:
        """Put prop ``i`` at world (x, y) with heading ``yaw_rad``."""
        m = self._mocap[i]
        self.data.mocap_pos[m] = (x_m, y_m, 0.0)
        self.data.mocap_quat[m] = (np.cos(0.5 * yaw_rad), 0.0, 0.0, np.sin(0.5 * yaw_rad))

    def hide(self, i: int) -> None:
        """Move prop ``i`` out of sight."""
        self.data.mocap_pos[self._mocap[i]] = (0.0, 0.0, HIDDEN_Z_M)
