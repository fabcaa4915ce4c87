"""Skinned human bodies for the pedestrians: the baked MakeHuman meshes and their skeleton.

``assets/humans/bodies.npz`` (made by :mod:`twin.scene.human_bake`) holds one shared topology — skin
vertices split at UV seams, triangles, UV coordinates, a per-texel triangle map — and for each body its
vertices in the pedestrian frame (x forward, y left, z up, m; soles at z = 0, origin between the
ankles), its joint centres and the weights binding each vertex to the twin's nine skeleton segments
(:data:`SEGMENT_BONES`). A :class:`Body` turns that into what the scene needs: segment lengths for the
gait's forward kinematics (:class:`Skeleton`), bind poses for MuJoCo's ``<skin>``, linear-blend
skinning in numpy (labels and tests), and the standing pose's 3D box.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HUMANS_DIR = Path(__file__).resolve().parents[2] / "assets" / "humans"
BODIES_NPZ = HUMANS_DIR / "bodies.npz"
"""The baked bodies (≈ a few MB; see ``assets/humans/README.md``)."""

TEXTURE_PX = 512
"""Side of each pedestrian's clothing texture, texels."""

SEGMENT_BONES = {
    "torso": ("Root", "pelvis", "spine", "neck", "head", "clavicle"),
    "upper_arm_left": ("upperarm_l",), "upper_arm_right": ("upperarm_r",),
    "forearm_left": ("lowerarm_l", "hand_l"),
    "forearm_right": ("lowerarm_r", "hand_r"),
    "thigh_left": ("thigh_l",), "thigh_right": ("thigh_r",),
    "shin_left": ("calf_l", "foot_l", "ball_l"), "shin_right": ("calf_r", "foot_r", "ball_r"),
}
"""Rig bones (name prefixes of MakeHuman's ``game_engine`` rig) merged into each twin segment, in
:data:`twin.scene.pedestrian.SEGMENTS` order. Finger bones (:data:`FINGER_BONES`, ending in ``_l`` or
``_r``) go to the forearm of their side."""

FINGER_BONES = ("thumb_", "index_", "middle_", "ring_", "pinky_")
"""Name prefixes of the rig's finger bones."""

JOINTS = {
    "pelvis": "joint-pelvis", "neck": "joint-neck", "head": "joint-head",
    "hip_left": "joint-l-upper-leg", "hip_right": "joint-r-upper-leg",
    "knee_left": "joint-l-knee", "knee_right": "joint-r-knee",
    "ankle_left": "joint-l-ankle", "ankle_right": "joint-r-ankle",
    "shoulder_left": "joint-l-shoulder", "shoulder_right": "joint-r-shoulder",
    "elbow_left": "joint-l-elbow", "elbow_right": "joint-r-elbow",
    "wrist_left": "joint-l-hand", "wrist_right": "joint-r-hand",
    "eye_left": "joint-l-eye", "eye_right": "joint-r-eye",
}
"""Skeleton joints read from MakeHuman's joint marker cubes."""


@dataclass(frozen=True)
class Skeleton:
    """Segment geometry of one body at unit height scale (all m, pedestrian frame).

    Parameters
    ----------
    hip_centre : ndarray
        Midpoint of the hip joints; the torso segment's origin.
    hip_offset : ndarray
        Left hip joint relative to ``hip_centre`` (the right one mirrors y).
    shoulder_offset : ndarray
        Left shoulder joint relative to ``hip_centre``.
    thigh_m, shin_m, upper_arm_m, forearm_m : float
        Joint-to-joint lengths (hip–knee, knee–ankle, shoulder–elbow, elbow–wrist).
    ankle_z_m : float
        Height of the ankle joints above the soles.
    """

    hip_centre: np.ndarray
    hip_offset: np.ndarray
    shoulder_offset: np.ndarray
    thigh_m: float
    shin_m: float
    upper_arm_m: float
    forearm_m: float
    ankle_z_m: float

    def scaled(self, s: float) -> "Skeleton":
        """The same skeleton scaled by ``s``."""
        return Skeleton(self.hip_centre * s, self.hip_offset * s, self.shoulder_offset * s, self.thigh_m * s,
                        self.shin_m * s, self.upper_arm_m * s, self.forearm_m * s, self.ankle_z_m * s)


def _quat_from_down(d: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) of the smallest rotation taking −z onto the unit vector ``d``."""
    a = np.array([0.0, 0.0, -1.0])
    d = d / np.linalg.norm(d)
    axis = np.cross(a, d)
    s = np.linalg.norm(axis)
    c = float(np.dot(a, d))
    if s < 1e-9:
        return np.array([1.0, 0.0, 0.0, 0.0]) if c > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    ang = math.atan2(s, c)
    return np.concatenate([[math.cos(0.5 * ang)], math.sin(0.5 * ang) * axis / s])


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (…×3×3) of unit quaternions (…×4, w first)."""
    q = np.asarray(q, float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


class Body:
    """One baked body: vertices, skeleton, bind poses (see the module docstring)."""

    def __init__(self, data: "BodyLibrary", index: int) -> None:
        self.library, self.index = data, index
        self.name = str(data.names[index])
        self.kind = str(data.kinds[index])
        self.height_m = float(data.heights_m[index])
        self.vertices = data.vertices[index].astype(np.float64)
        j = {n: data.joints[index, k].astype(np.float64) for k, n in enumerate(data.joint_names)}
        self.joints = j
        hc = 0.5 * (j["hip_left"] + j["hip_right"])
        hip_off = 0.5 * (j["hip_left"] - j["hip_right"])
        sh_off = 0.5 * (j["shoulder_left"] + j["shoulder_right"]) - hc
        sh_off[1] = 0.5 * (j["shoulder_left"][1] - j["shoulder_right"][1])
        lens = {side: (np.linalg.norm(j[f"hip_{side}"] - j[f"knee_{side}"]),
                       np.linalg.norm(j[f"knee_{side}"] - j[f"ankle_{side}"]),
                       np.linalg.norm(j[f"shoulder_{side}"] - j[f"elbow_{side}"]),
                       np.linalg.norm(j[f"elbow_{side}"] - j[f"wrist_{side}"])) for side in ("left", "right")}
        mean = np.mean([lens["left"], lens["right"]], axis=0)
        self.skeleton = Skeleton(hc, np.array([hip_off[0], abs(hip_off[1]), hip_off[2]]), sh_off,
                                 *map(float, mean), float(0.5 * (j["ankle_left"][2] + j["ankle_right"][2])))
        self.bind_pos, self.bind_quat = self._bind_pose()

    def _bind_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Pose (9×3, 9×4) of the segment frames in which the mesh was modelled (its rest pose)."""
        j = self.joints
        pos = np.zeros((9, 3))
        quat = np.zeros((9, 4))
        pos[0] = self.skeleton.hip_centre
        quat[0] = (1.0, 0.0, 0.0, 0.0)
        for i, side in enumerate(("left", "right")):
            pos[1 + i] = j[f"shoulder_{side}"]
            quat[1 + i] = _quat_from_down(j[f"elbow_{side}"] - j[f"shoulder_{side}"])
            pos[3 + i] = j[f"elbow_{side}"]
            quat[3 + i] = _quat_from_down(j[f"wrist_{side}"] - j[f"elbow_{side}"])
            pos[5 + i] = j[f"hip_{side}"]
            quat[5 + i] = _quat_from_down(j[f"knee_{side}"] - j[f"hip_{side}"])
            pos[7 + i] = j[f"knee_{side}"]
            quat[7 + i] = _quat_from_down(j[f"ankle_{side}"] - j[f"knee_{side}"])
        return pos, quat

    def skin(self, seg_pos: np.ndarray, seg_quat: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """Vertices (N×3, world) with the segments at ``seg_pos``/``seg_quat`` (linear blend skinning,
        the same sum MuJoCo's ``<skin>`` renders), for the body scaled by ``scale``."""
        rb = quat_to_mat(self.bind_quat)
        rt = quat_to_mat(np.asarray(seg_quat))
        v = self.vertices * scale
        out = np.zeros_like(v)
        w = self.library.weights
        for b in range(9):
            local = (v - self.bind_pos[b] * scale) @ rb[b]
            out += w[:, b:b + 1] * (local @ rt[b].T + seg_pos[b])
        return out


class BodyLibrary:
    """Every baked body, loaded once from ``bodies.npz``."""

    def __init__(self, path: Path = BODIES_NPZ) -> None:
        if not path.is_file():
            raise FileNotFoundError(f"human bodies file {path} is missing: run "
                                    "`python -m twin.scene.human_bake ANNY_DATA_DIR` (assets/humans/README.md)")
        with np.load(path) as z:
            for k in z.files:
                setattr(self, k, z[k])
        self.faces = self.faces.astype(np.int32)
        self.weights = self.weights.astype(np.float64)
        self._bodies = [Body(self, i) for i in range(len(self.names))]

    def body(self, name: str) -> Body:
        """The body called ``name``; a clear error naming the choices otherwise."""
        for b in self._bodies:
            if b.name == name:
                return b
        raise ValueError(f"pedestrian body={name!r}: allowed {[b.name for b in self._bodies]}")

    def of_kind(self, kind: str) -> list[Body]:
        """Bodies of one kind (``adult`` or ``child``), in baked order."""
        return [b for b in self._bodies if b.kind == kind]

    @property
    def bodies(self) -> list[Body]:
        return list(self._bodies)


@functools.lru_cache(maxsize=1)
def library() -> BodyLibrary:
    """The shared :class:`BodyLibrary` (loaded on first use)."""
    return BodyLibrary()
