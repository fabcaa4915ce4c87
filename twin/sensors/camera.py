"""The roof-rack camera: off-screen rendering (EGL by default), segmentation, camera geometry.

The renderer is MuJoCo's ``mujoco.Renderer``; ``MUJOCO_GL`` picks the OpenGL back end (the package sets
``egl`` unless the user set something else). Mesa's software EGL (llvmpipe) works with no GPU.
"""
from __future__ import annotations

import os

import mujoco
import numpy as np

from perception.camera_model import PinholeCamera
from twin import GL_HELP
from twin.scene.compose import CAR_PREFIX, CHASSIS_ORIGIN_HEIGHT_M
from twin.scene.pedestrian import PEDESTRIAN_GROUP

HIDDEN_GROUP = 4
"""Geom group no render shows (used to isolate one pedestrian)."""

# OpenCV camera axes (x right, y down, z forward) from MuJoCo's (x right, y up, z backward)
_CV_FROM_MJ = np.diag([1.0, -1.0, -1.0])


def add_sensor_noise(rgb: np.ndarray, rng: np.random.Generator, std_dn: float) -> np.ndarray:
    """A copy of a uint8 frame with zero-mean Gaussian noise of ``std_dn`` digital numbers (0–255 scale)."""
    if std_dn <= 0:
        return rgb
    noisy = rgb.astype(np.float32) + rng.normal(0.0, std_dn, rgb.shape).astype(np.float32)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


class RenderError(RuntimeError):
    """Off-screen rendering could not start."""


def make_renderer(model: mujoco.MjModel, height_px: int, width_px: int) -> mujoco.Renderer:
    """A ``mujoco.Renderer``, or a :class:`RenderError` that says how to fix the OpenGL back end."""
    backend = os.environ.get("MUJOCO_GL", "(unset)")
    try:
        return mujoco.Renderer(model, height=height_px, width=width_px)
    except Exception as err:  # the back ends raise a variety of types
        raise RenderError(f"off-screen rendering failed to start with MUJOCO_GL={backend}: {err}. {GL_HELP}") from err


class Camera:
    """Renders the car's ``front_camera`` and knows its geometry."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, width_px: int, height_px: int,
                 owner_of_geom: np.ndarray | None = None) -> None:
        self.model, self.data = model, data
        self.width_px, self.height_px = int(width_px), int(height_px)
        self.cam_id = model.camera(f"{CAR_PREFIX}front_camera").id
        self._chassis = model.body(f"{CAR_PREFIX}chassis").id
        self.renderer = make_renderer(model, self.height_px, self.width_px)
        self.option = mujoco.MjvOption()
        self.option.geomgroup[:] = [1, 1, 1, 0, 0, 1]
        self.option.skingroup[:] = [1, 1, 1, 0, 0, 1]
        self._isolate = mujoco.MjvOption()
        self._isolate.geomgroup[:] = [0, 0, 0, 0, 0, 1]
        self._isolate.skingroup[:] = [0, 0, 0, 0, 0, 1]
        self.owner_of_geom = owner_of_geom

    def close(self) -> None:
        """Free the OpenGL context."""
        self.renderer.close()

    # --------------------------------------------------------------------------- geometry
    def model_in_car(self) -> PinholeCamera:
        """Intrinsics and pose in the chassis frame, from the model (as built, car at rest)."""
        m = self.model
        quat = m.cam_quat[self.cam_id]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, quat)
        r_car_from_cv = rot.reshape(3, 3) @ _CV_FROM_MJ
        pos = m.cam_pos[self.cam_id].copy()
        return PinholeCamera.from_fovy(self.width_px, self.height_px, float(m.cam_fovy[self.cam_id]), r_car_from_cv,
                                       pos, float(pos[2] + CHASSIS_ORIGIN_HEIGHT_M))

    def pose_world(self) -> tuple[np.ndarray, np.ndarray]:
        """(position, rotation world-from-camera) of the camera now, OpenCV axes."""
        d = self.data
        return d.cam_xpos[self.cam_id].copy(), d.cam_xmat[self.cam_id].reshape(3, 3) @ _CV_FROM_MJ

    def world_to_camera(self, points_world: np.ndarray) -> np.ndarray:
        """World points (N×3) in the current camera frame (OpenCV axes)."""
        pos, rot = self.pose_world()
        return (np.atleast_2d(points_world) - pos) @ rot

    # --------------------------------------------------------------------------- rendering
    def _update(self, option: mujoco.MjvOption) -> None:
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        self.renderer.update_scene(self.data, camera=self.cam_id, scene_option=option)

    def render_rgb(self) -> np.ndarray:
        """H×W×3 uint8 RGB frame of the current state."""
        self._update(self.option)
        return self.renderer.render()

    def upload_texture(self, texture_id: int) -> None:
        """Send texture ``texture_id`` to the renderer again after its pixels changed in the model."""
        mujoco.mjr_uploadTexture(self.model, self.renderer._mjr_context, int(texture_id))

    def _geom_ids(self, option: mujoco.MjvOption) -> np.ndarray:
        """H×W segmentation ids of a render with ``option``: a geom's id, ``ngeom + skin id`` for a skin
        (skinned pedestrians), −1 for nothing."""
        self.renderer.enable_segmentation_rendering()
        try:
            self._update(option)
            seg = self.renderer.render()
        finally:
            self.renderer.disable_segmentation_rendering()
        ids = seg[:, :, 0].astype(np.int64)
        kind = seg[:, :, 1]
        skin = kind == int(mujoco.mjtObj.mjOBJ_SKIN)
        ids[skin] += self.model.ngeom
        ids[(kind != int(mujoco.mjtObj.mjOBJ_GEOM)) & ~skin] = -1
        return ids

    def render_segmentation(self) -> np.ndarray:
        """H×W segmentation ids of the current state: geom id, ``ngeom + skin id``, or −1."""
        return self._geom_ids(self.option)

    def self_mask(self) -> np.ndarray:
        """H×W boolean mask of the pixels where the car's own body is seen (the camera's blind region).

        Fixed for a rigidly mounted camera; on the car it is a calibration image of the hood.
        """
        ids = self.render_segmentation()
        ids[ids >= self.model.ngeom] = -1
        car_root = self.model.body(f"{CAR_PREFIX}chassis").rootid
        body_root = self.model.body_rootid[self.model.geom_bodyid[np.maximum(ids, 0)]]
        return (ids >= 0) & (body_root == car_root)

    def render_isolated(self, owner: int) -> np.ndarray:
        """H×W boolean mask of pedestrian ``owner`` drawn alone (no occluders): its full silhouette."""
        if self.owner_of_geom is None:
            raise ValueError("render_isolated needs owner_of_geom")
        ng = self.model.ngeom
        groups, skin_groups = self.model.geom_group, self.model.skin_group
        others = (self.owner_of_geom >= 0) & (self.owner_of_geom != owner)
        groups[others[:ng]] = HIDDEN_GROUP
        skin_groups[others[ng:]] = HIDDEN_GROUP
        try:
            ids = self._geom_ids(self._isolate)
        finally:
            groups[others[:ng]] = PEDESTRIAN_GROUP
            skin_groups[others[ng:]] = PEDESTRIAN_GROUP
        return (ids >= 0) & (self.owner_of_geom[np.maximum(ids, 0)] == owner)
