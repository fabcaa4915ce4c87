"""Articulated pedestrians: a kinematic skeleton posed by a walking-gait model.

Each body segment (torso with head, upper arms, forearms, thighs, shins) is a MuJoCo *mocap* body
placed every frame by :func:`segment_poses` — forward kinematics of a hinge skeleton (hips, knees,
shoulders, elbows) driven by the gait phase. Mocap bodies never take part in the dynamics, so the car's
braking cannot slow a pedestrian and the physics step pays nothing for them; their geoms are visual only
(contype/conaffinity 0) and sit in geom group 5 so renders can isolate them.

Sizes: the adult is the ISO 19206-2 articulated target envelope, 1.80 m tall, 0.50 m wide, 0.60 m
deep; the child 1.154 m, 0.298 m, 0.711 m (``shared/reference/pedestrian_aeb_protocols.md``). Body
proportions are fractions of the height (assumed, after standard anthropometric segment tables:
hip 0.53·H, knee 0.285·H, shoulder 0.82·H). A height scale varies individuals.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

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


@dataclass(frozen=True)
class Appearance:
    """Colours (RGB, 0–1) of one pedestrian."""

    skin: tuple[float, float, float] = (0.80, 0.62, 0.50)
    hair: tuple[float, float, float] = (0.15, 0.10, 0.07)
    shirt: tuple[float, float, float] = (0.15, 0.30, 0.65)
    trousers: tuple[float, float, float] = (0.12, 0.12, 0.15)
    shoes: tuple[float, float, float] = (0.08, 0.08, 0.08)


SKIN_TONES = ((0.96, 0.80, 0.69), (0.87, 0.68, 0.55), (0.76, 0.57, 0.42), (0.58, 0.40, 0.27),
              (0.42, 0.28, 0.18), (0.30, 0.20, 0.13))
"""Skin colours sampled for variety (light to dark, assumed)."""


def random_appearance(rng: np.random.Generator) -> Appearance:
    """Appearance drawn from ``rng`` (skin from :data:`SKIN_TONES`, clothes any colour)."""
    skin = SKIN_TONES[int(rng.integers(len(SKIN_TONES)))]
    hair = tuple(float(v) for v in rng.uniform(0.02, 0.45) * np.array([1.0, 0.8, 0.6]))
    shirt = tuple(float(v) for v in rng.uniform(0.05, 0.95, 3))
    trousers = tuple(float(v) for v in rng.uniform(0.05, 0.7, 3))
    shoes = tuple(float(v) for v in rng.uniform(0.02, 0.5) * np.ones(3))
    return Appearance(skin, hair, shirt, trousers, shoes)


@dataclass(frozen=True)
class Proportions:
    """Segment lengths and radii for a pedestrian of height ``height_m`` and envelope width."""

    height_m: float
    width_m: float

    @property
    def hip_z(self) -> float:
        return 0.53 * self.height_m

    @property
    def shoulder_z(self) -> float:
        return 0.82 * self.height_m

    @property
    def thigh(self) -> float:
        return 0.245 * self.height_m

    @property
    def shin(self) -> float:
        return self.hip_z - self.thigh - self.foot_h

    @property
    def foot_h(self) -> float:
        return 0.04 * self.height_m

    @property
    def upper_arm(self) -> float:
        return 0.186 * self.height_m

    @property
    def forearm(self) -> float:
        return 0.146 * self.height_m

    @property
    def head_r(self) -> float:
        return 0.065 * self.height_m

    @property
    def limb_r(self) -> float:
        return 0.032 * self.height_m

    @property
    def hip_y(self) -> float:
        return 0.19 * self.width_m

    @property
    def shoulder_y(self) -> float:
        return 0.5 * self.width_m - 0.6 * self.limb_r


def add_pedestrian(worldbody, name: str, target: PedestrianTarget = ADULT,
                   appearance: Appearance = Appearance()) -> None:
    """Add one pedestrian's mocap segments (named ``{name}_{segment}``) to an MJCF worldbody."""
    p = Proportions(target.height_m, target.width_m)
    vis = dict(contype=0, conaffinity=0, group=PEDESTRIAN_GROUP, density=0)
    r = p.limb_r
    bodies = {s: worldbody.add("body", name=f"{name}_{s}", mocap=True, pos=[0, 0, -50.0]) for s in SEGMENTS}
    torso = bodies["torso"]
    torso_len = p.shoulder_z - p.hip_z
    torso.add("geom", name=f"{name}_pelvis", type="capsule", size=[1.15 * r * 1.6, p.hip_y],
              pos=[0, 0, 0.02 * p.height_m], euler=[math.pi / 2, 0, 0], rgba=(*appearance.trousers, 1), **vis)
    torso.add("geom", name=f"{name}_chest", type="box",
              size=[0.09 * p.height_m * target.depth_m / 0.60, p.shoulder_y - 0.2 * r, 0.5 * torso_len],
              pos=[0, 0, 0.5 * torso_len + 0.01 * p.height_m], rgba=(*appearance.shirt, 1), **vis)
    torso.add("geom", name=f"{name}_neck", type="capsule", size=[0.6 * r, 0.03 * p.height_m],
              pos=[0, 0, torso_len + 0.04 * p.height_m], rgba=(*appearance.skin, 1), **vis)
    head_z = p.height_m - p.hip_z - p.head_r
    torso.add("geom", name=f"{name}_head", type="ellipsoid", size=[0.95 * p.head_r, 0.85 * p.head_r, p.head_r],
              pos=[0, 0, head_z], rgba=(*appearance.skin, 1), **vis)
    torso.add("geom", name=f"{name}_hair", type="ellipsoid", size=[0.98 * p.head_r, 0.88 * p.head_r, 0.6 * p.head_r],
              pos=[-0.1 * p.head_r, 0, head_z + 0.42 * p.head_r], rgba=(*appearance.hair, 1), **vis)
    for side in ("left", "right"):
        bodies[f"upper_arm_{side}"].add("geom", name=f"{name}_upper_arm_{side}", type="capsule",
                                        fromto=[0, 0, 0, 0, 0, -p.upper_arm], size=[0.9 * r],
                                        rgba=(*appearance.shirt, 1), **vis)
        fa = bodies[f"forearm_{side}"]
        fa.add("geom", name=f"{name}_forearm_{side}", type="capsule", fromto=[0, 0, 0, 0, 0, -p.forearm],
               size=[0.75 * r], rgba=(*appearance.skin, 1), **vis)
        bodies[f"thigh_{side}"].add("geom", name=f"{name}_thigh_{side}", type="capsule",
                                    fromto=[0, 0, 0, 0, 0, -p.thigh], size=[1.2 * r],
                                    rgba=(*appearance.trousers, 1), **vis)
        shin = bodies[f"shin_{side}"]
        shin.add("geom", name=f"{name}_shin_{side}", type="capsule", fromto=[0, 0, 0, 0, 0, -p.shin],
                 size=[r], rgba=(*appearance.trousers, 1), **vis)
        shin.add("geom", name=f"{name}_foot_{side}", type="box",
                 size=[0.075 * p.height_m, 0.9 * r, 0.5 * p.foot_h],
                 pos=[0.035 * p.height_m, 0, -p.shin - 0.5 * p.foot_h], rgba=(*appearance.shoes, 1), **vis)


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


def _quat_yaw_pitch(yaw: float, pitch: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of R_z(yaw)·R_y(pitch)."""
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    return np.array([cy * cp, -sy * sp, cy * sp, sy * cp])


def segment_poses(target: PedestrianTarget, state: GaitState, height_scale: float = 1.0,
                  ground_z_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """World positions (9×3) and quaternions (9×4) of the :data:`SEGMENTS` for ``state``.

    A segment's frame sits at its proximal joint; a limb hangs along its frame's −z. The pelvis height
    is set so that the lower foot touches the ground, which is at height ``ground_z_m``.
    """
    p = Proportions(target.height_m * height_scale, target.width_m * height_scale)
    ang = joint_angles(state.speed_mps, state.phase_rad)
    c, s = math.cos(state.heading_rad), math.sin(state.heading_rad)
    fwd, left = np.array([c, s, 0.0]), np.array([-s, c, 0.0])
    legs = []
    for i in range(2):
        th, kn = ang["hip"][i], ang["knee"][i]
        drop = p.thigh * math.cos(th) + p.shin * math.cos(th - kn) + p.foot_h
        legs.append(drop)
    hip_z = max(legs)
    root = np.array([state.x_m, state.y_m, ground_z_m])
    pelvis = root + np.array([0.0, 0.0, hip_z])
    pos = np.zeros((len(SEGMENTS), 3))
    quat = np.zeros((len(SEGMENTS), 4))
    pos[0] = pelvis
    quat[0] = _quat_yaw_pitch(state.heading_rad, 0.0)
    shoulder_h = p.shoulder_z - p.hip_z
    for i, side_sign in enumerate((1.0, -1.0)):
        # arms: shoulder → elbow → wrist
        sh = pelvis + np.array([0, 0, shoulder_h]) + side_sign * p.shoulder_y * left
        a_sh, a_el = ang["shoulder"][i], ang["elbow"][i]
        pos[1 + i] = sh
        quat[1 + i] = _quat_yaw_pitch(state.heading_rad, -a_sh)
        elbow = sh + p.upper_arm * (math.sin(a_sh) * fwd - math.cos(a_sh) * np.array([0, 0, 1.0]))
        pos[3 + i] = elbow
        quat[3 + i] = _quat_yaw_pitch(state.heading_rad, -(a_sh + a_el))
        # legs: hip → knee → ankle
        hp = pelvis + side_sign * p.hip_y * left
        th, kn = ang["hip"][i], ang["knee"][i]
        pos[5 + i] = hp
        quat[5 + i] = _quat_yaw_pitch(state.heading_rad, -th)
        knee = hp + p.thigh * (math.sin(th) * fwd - math.cos(th) * np.array([0, 0, 1.0]))
        pos[7 + i] = knee
        quat[7 + i] = _quat_yaw_pitch(state.heading_rad, -(th - kn))
    return pos, quat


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
