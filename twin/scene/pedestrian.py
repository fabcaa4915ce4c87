"""Pedestrians: skinned human meshes on a kinematic skeleton posed by a walking-gait model.

Each body segment (torso with head, upper arms, forearms, thighs, shins) is a MuJoCo *mocap* body
placed every frame by :func:`segment_poses` — forward kinematics of a hinge skeleton (hips, knees,
shoulders, elbows) driven by the gait phase. A MuJoCo ``<skin>`` (a baked MakeHuman body,
:mod:`twin.scene.human_model`, dressed by :mod:`twin.scene.human_texture`) is bound to the segments and
deformed by them; it sits in skin group 5 so renders can isolate it. Mocap bodies never take part in
the dynamics, so the car's braking cannot slow a pedestrian and the physics step pays nothing for them.

Sizes: the ISO 19206-2 target heights — adult 1.80 m, child 1.154 m — with the target envelopes
(adult 0.50 m wide, 0.60 m deep; child 0.298 m, 0.711 m; ``shared/reference/pedestrian_aeb_protocols.md``)
kept as the braking runs' collision footprint. Segment lengths and joint offsets are the body's own
(its MakeHuman joints). A height scale varies individuals.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import cv2
import mujoco
import numpy as np
from dm_control import mjcf

from twin.scene.appearance import BOTTOMS, HAIR_STYLES, SLEEVES, TOP_PATTERNS, Appearance  # noqa: F401 (re-exported)
from twin.scene.human_model import Skeleton
from twin.scene.human_texture import paint
from twin.validation import check_ranges

PEDESTRIAN_GROUP = 5
"""Geom group of every pedestrian geom."""

SEGMENTS = ("torso", "upper_arm_left", "upper_arm_right", "forearm_left", "forearm_right",
            "thigh_left", "thigh_right", "shin_left", "shin_right")
"""Mocap segments of one pedestrian, in the order :func:`segment_poses` returns them."""


@dataclass(frozen=True)
class PedestrianTarget:
    """Envelope of a pedestrian target, m (ISO 19206-2 adult by default)."""

    height_m: float = 1.80
    width_m: float = 0.50
    depth_m: float = 0.60


ADULT = PedestrianTarget()
CHILD = PedestrianTarget(height_m=1.154, width_m=0.298, depth_m=0.711)
KINDS = {"adult": ADULT, "child": CHILD}


SKIN_TONES = ((0.96, 0.80, 0.69), (0.87, 0.68, 0.55), (0.76, 0.57, 0.42), (0.58, 0.40, 0.27),
              (0.42, 0.28, 0.18), (0.30, 0.20, 0.13))
"""Skin colours sampled for variety (light to dark, assumed)."""

CLOTH_COLOURS = ((0.08, 0.08, 0.09), (0.92, 0.92, 0.90), (0.55, 0.55, 0.57), (0.13, 0.20, 0.38),
                 (0.22, 0.35, 0.60), (0.55, 0.10, 0.12), (0.80, 0.25, 0.20), (0.20, 0.38, 0.22),
                 (0.40, 0.30, 0.20), (0.75, 0.65, 0.45), (0.85, 0.75, 0.20), (0.45, 0.25, 0.50),
                 (0.95, 0.55, 0.65), (0.30, 0.55, 0.60))
"""Common garment colours (black, white, greys, navy, denim, reds, greens, browns, beige, …; assumed)."""


def _cloth(rng: np.random.Generator) -> tuple[float, float, float]:
    """A garment colour: mostly a common one with a small jitter, sometimes anything."""
    if rng.random() < 0.25:
        return tuple(float(v) for v in rng.uniform(0.05, 0.95, 3))
    base = np.array(CLOTH_COLOURS[int(rng.integers(len(CLOTH_COLOURS)))])
    return tuple(float(v) for v in np.clip(base * rng.uniform(0.85, 1.15) + rng.normal(0, 0.03, 3), 0.02, 0.98))


def random_appearance(rng: np.random.Generator) -> Appearance:
    """Appearance drawn from ``rng``: body, skin tone, hair, top, bottom and shoes."""
    skin = SKIN_TONES[int(rng.integers(len(SKIN_TONES)))]
    hair = tuple(float(v) for v in rng.uniform(0.02, 0.45) * np.array([1.0, 0.8, 0.6]))
    if rng.random() < 0.12:  # grey or blond
        hair = tuple(float(v) for v in (rng.uniform(0.55, 0.8) * np.array([1.0, 0.95, 0.8])))
    shirt, trousers = _cloth(rng), _cloth(rng)
    if rng.random() < 0.35:  # jeans
        trousers = tuple(float(v) for v in np.array([0.16, 0.24, 0.42]) * rng.uniform(0.7, 1.3))
    shoes = tuple(float(v) for v in rng.uniform(0.02, 0.5) * np.ones(3))
    if rng.random() < 0.2:  # white trainers
        shoes = (0.88, 0.88, 0.86)
    body_pick = float(rng.random())
    bottom = str(rng.choice(BOTTOMS, p=[0.7, 0.12, 0.18]))
    return Appearance(skin, hair, shirt, trousers, shoes, body_pick=body_pick,
                      top_pattern=str(rng.choice(TOP_PATTERNS, p=[0.45, 0.18, 0.12, 0.15, 0.10])),
                      pattern_rgb=_cloth(rng), pattern_scale_m=float(rng.uniform(0.015, 0.06)),
                      sleeves=str(rng.choice(SLEEVES, p=[0.6, 0.32, 0.08])), bottom=bottom,
                      tights=bool(bottom == "skirt" and rng.random() < 0.4),
                      hair_style=str(rng.choice(HAIR_STYLES, p=[0.55, 0.38, 0.07])),
                      grain=float(rng.uniform(0.02, 0.07)), pattern_seed=int(rng.integers(2 ** 31)))


def add_pedestrian(worldbody, name: str, target: PedestrianTarget = ADULT,
                   appearance: Appearance = Appearance(), kind: str | None = None) -> None:
    """Add one pedestrian to an MJCF worldbody: its mocap segments (named ``{name}_{segment}``) and a
    skinned human mesh ``{name}_skin`` bound to them, dressed by a texture ``{name}_clothes``.

    The mesh is the baked body of ``appearance`` for ``kind`` (default: the kind whose height is
    nearest ``target.height_m``), scaled to ``target.height_m``.
    """
    root = worldbody.root
    kind = kind or nearest_kind(target.height_m)
    body = appearance.body_for(kind)
    scale = target.height_m / body.height_m
    for s in SEGMENTS:
        worldbody.add("body", name=f"{name}_{s}", mocap=True, pos=[0, 0, -50.0])
    tex = paint(body, appearance)
    root.asset.add("texture", name=f"{name}_clothes", type="2d", file=mjcf.Asset(_png(tex), ".png"))
    root.asset.add("material", name=f"{name}_clothes", texture=f"{name}_clothes", specular=0.08, shininess=0.1)
    lib = body.library
    skin = root.deformable.add("skin", name=f"{name}_skin", material=f"{name}_clothes", group=PEDESTRIAN_GROUP,
                               vertex=(body.vertices * scale).ravel().tolist(),
                               texcoord=lib.texcoord.ravel().tolist(), face=lib.faces.ravel().tolist())
    for b, s in enumerate(SEGMENTS):
        ids = np.flatnonzero(lib.weights[:, b] > 0)
        skin.add("bone", body=f"{name}_{s}", bindpos=(body.bind_pos[b] * scale).tolist(),
                 bindquat=body.bind_quat[b].tolist(), vertid=ids.tolist(), vertweight=lib.weights[ids, b].tolist())


def nearest_kind(height_m: float) -> str:
    """The pedestrian kind (``adult``/``child``) whose target height is nearest ``height_m``."""
    return min(KINDS, key=lambda k: abs(KINDS[k].height_m - height_m))


def _png(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[:, :, ::-1]))
    if not ok:
        raise RuntimeError("PNG encoding of a pedestrian texture failed")
    return buf.tobytes()


@dataclass(frozen=True)
class GaitState:
    """Where a pedestrian is and how it moves at one instant.

    Parameters
    ----------
    x_m, y_m : float
        Ground position of the pedestrian's centre (between the feet), world frame, m.
    heading_rad : float
        Direction the pedestrian faces (0 = world +x), rad.
    speed_mps : float
        Walking speed, m/s (0 = standing pose).
    phase_rad : float
        Gait phase (advances 2π per stride).
    """

    x_m: float
    y_m: float
    heading_rad: float = 0.0
    speed_mps: float = 0.0
    phase_rad: float = 0.0


def stride_length_m(height_m: float, speed_mps: float) -> float:
    """Stride (two steps) length, m: ≈ 0.83·H at 1.4 m/s, shortening at lower speed (assumed)."""
    return 0.83 * height_m * min(1.2, max(0.35, (speed_mps / 1.4) ** 0.5))


def joint_angles(speed_mps: float, phase_rad: float) -> dict[str, tuple[float, float]]:
    """(left, right) hip, knee, shoulder, elbow angles, rad; forward swing positive, knee/elbow flexion positive."""
    a = min(1.0, speed_mps / 1.4)
    s = math.sin(phase_rad)
    hip = 0.40 * a * s
    knee_l = a * (0.15 + 0.55 * max(0.0, math.sin(phase_rad - 1.2)))
    knee_r = a * (0.15 + 0.55 * max(0.0, math.sin(phase_rad + math.pi - 1.2)))
    shoulder = 0.35 * a * s
    elbow = 0.25 + 0.25 * a
    return {"hip": (hip, -hip), "knee": (knee_l, knee_r), "shoulder": (-shoulder, shoulder),
            "elbow": (elbow, elbow)}


ARM_ABDUCTION_RAD = 0.10
"""How far the arms are held out from the body's sides in every pose, rad (assumed; arms pressed to
the flanks read as a mannequin)."""


def _quat_yaw_roll_pitch(yaw: float, roll: float, pitch: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of R_z(yaw)·R_x(roll)·R_y(pitch)."""
    qz = np.array([math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)])
    qx = np.array([math.cos(0.5 * roll), math.sin(0.5 * roll), 0.0, 0.0])
    qy = np.array([math.cos(0.5 * pitch), 0.0, math.sin(0.5 * pitch), 0.0])
    qzx, out = np.zeros(4), np.zeros(4)
    mujoco.mju_mulQuat(qzx, qz, qx)
    mujoco.mju_mulQuat(out, qzx, qy)
    return out


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``v`` rotated by the unit quaternion ``q``."""
    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, np.asarray(v, float), q)
    return out


def default_skeleton(target: PedestrianTarget) -> Skeleton:
    """The skeleton of the default body of the kind nearest ``target``, scaled to its height."""
    body = Appearance().body_for(nearest_kind(target.height_m))
    return body.skeleton.scaled(target.height_m / body.height_m)


def segment_poses(target: PedestrianTarget, state: GaitState, height_scale: float = 1.0,
                  ground_z_m: float = 0.0, skeleton: Skeleton | None = None) -> tuple[np.ndarray, np.ndarray]:
    """World positions (9×3) and quaternions (9×4) of the :data:`SEGMENTS` for ``state``.

    A segment's frame sits at its proximal joint; a limb hangs along its frame's −z. The pelvis height
    is set so that the lower foot's sole touches the ground, which is at height ``ground_z_m``.
    ``skeleton`` (joint offsets and segment lengths of the body at ``target``'s height) defaults to
    that of the kind's default body.
    """
    sk = (skeleton or default_skeleton(target)).scaled(height_scale)
    ang = joint_angles(state.speed_mps, state.phase_rad)
    c, s = math.cos(state.heading_rad), math.sin(state.heading_rad)
    fwd, left, up = np.array([c, s, 0.0]), np.array([-s, c, 0.0]), np.array([0.0, 0.0, 1.0])
    legs = []
    for i in range(2):
        th, kn = ang["hip"][i], ang["knee"][i]
        legs.append(sk.thigh_m * math.cos(th) + sk.shin_m * math.cos(th - kn) + sk.ankle_z_m)
    hip_z = max(legs)
    pelvis = np.array([state.x_m, state.y_m, ground_z_m + hip_z])
    pos = np.zeros((len(SEGMENTS), 3))
    quat = np.zeros((len(SEGMENTS), 4))
    pos[0] = pelvis
    quat[0] = _quat_yaw_roll_pitch(state.heading_rad, 0.0, 0.0)
    so, ho = sk.shoulder_offset, sk.hip_offset
    for i, side_sign in enumerate((1.0, -1.0)):
        # arms: shoulder → elbow → wrist, held ARM_ABDUCTION_RAD out from the body
        sh = pelvis + so[0] * fwd + side_sign * so[1] * left + so[2] * up
        a_sh, a_el = ang["shoulder"][i], ang["elbow"][i]
        roll = side_sign * ARM_ABDUCTION_RAD
        pos[1 + i] = sh
        quat[1 + i] = _quat_yaw_roll_pitch(state.heading_rad, roll, -a_sh)
        upper_dir = _rotate(quat[1 + i], np.array([0.0, 0.0, -1.0]))
        pos[3 + i] = sh + sk.upper_arm_m * upper_dir
        quat[3 + i] = _quat_yaw_roll_pitch(state.heading_rad, roll, -(a_sh + a_el))
        # legs: hip → knee → ankle
        hp = pelvis + ho[0] * fwd + side_sign * ho[1] * left + ho[2] * up
        th, kn = ang["hip"][i], ang["knee"][i]
        pos[5 + i] = hp
        quat[5 + i] = _quat_yaw_roll_pitch(state.heading_rad, 0.0, -th)
        pos[7 + i] = hp + sk.thigh_m * (math.sin(th) * fwd - math.cos(th) * up)
        quat[7 + i] = _quat_yaw_roll_pitch(state.heading_rad, 0.0, -(th - kn))
    return pos, quat


@functools.lru_cache(maxsize=64)
def standing_box(body) -> tuple[np.ndarray, np.ndarray]:
    """(height, width, length) of ``body``'s mesh in the standing pose, m, and the box centre (forward,
    left) relative to the point between the feet, m."""
    target = PedestrianTarget(height_m=body.height_m)
    pos, quat = segment_poses(target, GaitState(0.0, 0.0), skeleton=body.skeleton)
    v = body.skin(pos, quat)
    lo, hi = v.min(axis=0), v.max(axis=0)
    return np.array([hi[2] - lo[2], hi[1] - lo[1], hi[0] - lo[0]]), 0.5 * (lo[:2] + hi[:2])


@dataclass(frozen=True)
class Motion:
    """A pedestrian's path as a function of time only (so the car can never slow it).

    The pedestrian stands at ``start`` until ``start_time_s``, accelerates uniformly over
    ``accel_distance_m`` to ``speed_mps``, then walks along the straight path to ``end`` at that speed
    and stands there. ``speed_mps = 0`` is a standing pedestrian facing ``heading_rad``.
    """

    start: tuple[float, float]
    end: tuple[float, float] | None = None
    speed_mps: float = 0.0
    start_time_s: float = 0.0
    accel_distance_m: float = 1.0
    heading_rad: float = 0.0
    phase0_rad: float = 0.0

    def __post_init__(self) -> None:
        check_ranges("pedestrian motion", self, {"speed_mps": (0.0, 10.0), "start_time_s": (0.0, 1e4),
                                                 "accel_distance_m": (0.0, 1e4)})
        if self.speed_mps > 0 and self.end is None:
            raise ValueError("pedestrian motion with speed_mps > 0 needs an end point")

    def distance_at(self, t_s: float) -> tuple[float, float]:
        """Distance walked (m) and current speed (m/s) at time ``t_s``."""
        if self.speed_mps <= 0.0 or self.end is None:
            return 0.0, 0.0
        total = math.dist(self.start, self.end)
        tau = max(0.0, t_s - self.start_time_s)
        a_d = self.accel_distance_m
        t_acc = 2.0 * a_d / self.speed_mps if a_d > 0 else 0.0
        if tau < t_acc:
            d, v = 0.5 * (self.speed_mps / t_acc) * tau ** 2, self.speed_mps * tau / t_acc
        else:
            d, v = a_d + self.speed_mps * (tau - t_acc), self.speed_mps
        if d >= total:
            return total, 0.0
        return d, v

    def state_at(self, t_s: float, height_m: float) -> GaitState:
        """Gait state at ``t_s`` for a pedestrian of height ``height_m``."""
        if self.end is None or self.speed_mps <= 0.0:
            return GaitState(self.start[0], self.start[1], self.heading_rad, 0.0, self.phase0_rad)
        d, v = self.distance_at(t_s)
        total = math.dist(self.start, self.end)
        ux, uy = ((self.end[0] - self.start[0]) / total, (self.end[1] - self.start[1]) / total) if total > 0 else (1, 0)
        phase = self.phase0_rad + 2.0 * math.pi * d / stride_length_m(height_m, max(v, self.speed_mps))
        return GaitState(self.start[0] + ux * d, self.start[1] + uy * d, math.atan2(uy, ux), v, phase)


@dataclass(frozen=True)
class PedestrianSpec:
    """One pedestrian in a scene: kind, looks, size and motion."""

    motion: Motion
    kind: str = "adult"
    appearance: Appearance = field(default_factory=Appearance)
    height_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"pedestrian kind={self.kind!r}: allowed {sorted(KINDS)}")
        if not (math.isfinite(self.height_scale) and 0.7 <= self.height_scale <= 1.3):
            raise ValueError(f"pedestrian height_scale={self.height_scale!r}: allowed range [0.7, 1.3]")

    @property
    def target(self) -> PedestrianTarget:
        return KINDS[self.kind]

    @property
    def height_m(self) -> float:
        return self.target.height_m * self.height_scale
