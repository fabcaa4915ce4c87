"""Runtime handles on a built scene's pedestrians and props (mocap bodies found by name)."""
from __future__ import annotations

from dataclasses import replace
from typing import Callable

import mujoco
import numpy as np

from twin.scene.human_model import Body, Skeleton
from twin.scene.human_texture import paint
from twin.scene.pedestrian import (PEDESTRIAN_GROUP, SEGMENTS, Appearance, Motion, PedestrianSpec, segment_poses,
                                   standing_box)
from twin.scene.props import HIDDEN_Z_M, PropSpec


class Pedestrians:
    """Poses every pedestrian of a scene from its :class:`~twin.scene.pedestrian.Motion` at a given time.

    Each pedestrian is nine mocap segments and a skinned mesh (``pedestrian_{i}_skin``) bound to them.
    ``geom_owner`` maps a segmentation id — a geom id, or ``model.ngeom + skin id`` for a skin (see
    :meth:`twin.sensors.camera.Camera.render_segmentation`) — to the pedestrian it belongs to (−1: none).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, specs: tuple[PedestrianSpec, ...],
                 ground_height: Callable[[float, float], float] = lambda x, y: 0.0) -> None:
        self.model, self.data = model, data
        self.ground_height = ground_height
        self.specs = list(specs)
        self.visible = [True] * len(specs)
        self._mocap = [np.array([model.body(f"pedestrian_{i}_{s}").mocapid[0] for s in SEGMENTS])
                       for i in range(len(specs))]
        self.skin_ids = [model.skin(f"pedestrian_{i}_skin").id for i in range(len(specs))]
        self.texture_ids = [model.texture(f"pedestrian_{i}_clothes").id for i in range(len(specs))]
        self.geom_owner = np.full(model.ngeom + model.nskin, -1, dtype=np.int64)
        for i, ids in enumerate(self._mocap):
            bodies = {model.body(f"pedestrian_{i}_{s}").id for s in SEGMENTS}
            for g in range(model.ngeom):
                if model.geom_bodyid[g] in bodies:
                    self.geom_owner[g] = i
            self.geom_owner[model.ngeom + self.skin_ids[i]] = i
        self._bodies = [sp.appearance.body_for(sp.kind) for sp in self.specs]
        self._scale = [1.0] * len(specs)
        assert np.all(model.geom_group[self.geom_owner[:model.ngeom] >= 0] == PEDESTRIAN_GROUP)

    def __len__(self) -> int:
        return len(self.specs)

    def set_motion(self, i: int, motion: Motion) -> None:
        """Give pedestrian ``i`` a new motion."""
        self.specs[i] = replace(self.specs[i], motion=motion)

    def body(self, i: int) -> Body:
        """The baked body pedestrian ``i`` wears now."""
        return self._bodies[i]

    def _mesh_scale(self, i: int) -> float:
        spec = self.specs[i]
        return spec.height_m * self._scale[i] / self._bodies[i].height_m

    def _write_skin(self, i: int) -> None:
        """Copy pedestrian ``i``'s body, at its scale, into the model's skin arrays."""
        m, k, body = self.model, self.skin_ids[i], self._bodies[i]
        s = self._mesh_scale(i)
        adr, n = m.skin_vertadr[k], m.skin_vertnum[k]
        m.skin_vert[adr:adr + n] = body.vertices * s
        b0 = m.skin_boneadr[k]
        m.skin_bonebindpos[b0:b0 + len(SEGMENTS)] = body.bind_pos * s
        m.skin_bonebindquat[b0:b0 + len(SEGMENTS)] = body.bind_quat

    def set_scale(self, i: int, scale: float) -> None:
        """Resize pedestrian ``i`` to ``scale`` × its built size (height variety without a rebuild)."""
        self._scale[i] = scale
        self._write_skin(i)

    def set_appearance(self, i: int, appearance: Appearance) -> int:
        """Re-dress pedestrian ``i`` (body shape and texture) without a rebuild.

        Returns the texture id whose pixels changed: a renderer must upload it again
        (:meth:`twin.sensors.camera.Camera.upload_texture`).
        """
        spec = replace(self.specs[i], appearance=appearance)
        self.specs[i] = spec
        self._bodies[i] = appearance.body_for(spec.kind)
        self._write_skin(i)
        m, t = self.model, self.texture_ids[i]
        tex = paint(self._bodies[i], appearance)
        adr = m.tex_adr[t]
        h, w, c = m.tex_height[t], m.tex_width[t], m.tex_nchannel[t]
        if c == 4:
            tex = np.concatenate([tex, np.full(tex.shape[:2] + (1,), 255, np.uint8)], axis=2)
        m.tex_data[adr:adr + h * w * c] = tex.reshape(-1)  # rows as in the image file
        return t

    def height_m(self, i: int) -> float:
        """Current height of pedestrian ``i``, m."""
        return self.specs[i].height_m * self._scale[i]

    def target_dims(self, i: int) -> tuple[float, float, float]:
        """(height, width, depth) of pedestrian ``i``'s ISO 19206-2 target envelope, m (the collision
        footprint of the braking runs)."""
        s = self.specs[i].height_scale * self._scale[i]
        t = self.specs[i].target
        return t.height_m * s, t.width_m * s, t.depth_m * s

    def box_dims(self, i: int) -> tuple[tuple[float, float, float], tuple[float, float]]:
        """(height, width, length) of pedestrian ``i``'s mesh in its standing pose, m, and the centre of
        that box in the pedestrian's frame (forward, left), m — the 3D box its labels use."""
        dims, centre = standing_box(self._bodies[i])
        s = self._mesh_scale(i)
        return tuple(float(d * s) for d in dims), (float(centre[0] * s), float(centre[1] * s))

    def skeleton(self, i: int) -> Skeleton:
        """Pedestrian ``i``'s skeleton at its kind's target height (``height_scale`` 1)."""
        b = self._bodies[i]
        return b.skeleton.scaled(self.specs[i].target.height_m / b.height_m)

    def segment_poses(self, i: int, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """World positions (9×3) and quaternions (9×4) of pedestrian ``i``'s segments at ``t_s``."""
        spec, st = self.specs[i], self.state(i, t_s)
        return segment_poses(spec.target, st, height_scale=spec.height_scale * self._scale[i],
                             ground_z_m=self.ground_height(st.x_m, st.y_m), skeleton=self.skeleton(i))

    def vertices(self, i: int, t_s: float) -> np.ndarray:
        """World positions (N×3) of pedestrian ``i``'s mesh vertices at ``t_s`` (as rendered)."""
        pos, quat = self.segment_poses(i, t_s)
        return self._bodies[i].skin(pos, quat, self._mesh_scale(i))

    def state(self, i: int, t_s: float):
        """Gait state of pedestrian ``i`` at ``t_s``."""
        return self.specs[i].motion.state_at(t_s, self.height_m(i))

    def update(self, t_s: float) -> None:
        """Write every pedestrian's segment poses for time ``t_s`` (hidden ones go below the ground)."""
        for i in range(len(self.specs)):
            ids = self._mocap[i]
            if not self.visible[i]:
                self.data.mocap_pos[ids] = (0.0, 0.0, HIDDEN_Z_M)
                continue
            pos, quat = self.segment_poses(i, t_s)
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
