"""Compose simulation scenes from parts with ``dm_control.mjcf``: road arena + MKZ (with its camera
rig) + pedestrians + props, under a lighting preset."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from dm_control import mjcf

from twin.scene.lighting import Lighting, lighting
from twin.scene.pedestrian import Motion, PedestrianSpec, PedestrianTarget, add_pedestrian
from twin.scene.props import PropSpec, add_prop
from twin.scene.road import RoadSpec, add_road, grass_png
from twin.scene.sky import SKY_LAYOUT, sky_png
from twin.scene.street import StreetSpec, add_street
from twin.scene.street_textures import texture_seed
from twin.validation import check_ranges

ASSETS_DIR = Path(__file__).resolve().parents[2] / "assets"
MKZ_XML = ASSETS_DIR / "mjcf" / "lincoln_mkz" / "mkz.xml"
CAR_PREFIX = "lincoln_mkz/"
"""Name prefix of every car element in a composed scene."""
CHASSIS_ORIGIN_HEIGHT_M = 0.33
"""Height of the chassis frame above the ground in the home pose (wheel-centre height), m."""


@dataclass(frozen=True)
class CameraRig:
    """Where the roof-rack camera sits and how it is set up (defaults: the paper's rig, assumed).

    Parameters
    ----------
    x_m : float
        Forward position of the camera in the chassis frame (from mid-wheelbase), m.
    lateral_m : float
        Lateral position, m; negative is the passenger (right) side. Default −1.40: 0.47 m beyond the
        body side, on the bar slid out.
    height_m : float
        Height of the optical centre above the ground with the car at rest, m (roof 1.476 + rack).
    pitch_rad : float
        Downward pitch of the optical axis, rad (0 = level).
    fovy_deg : float
        Vertical field of view, degrees (Logitech C920: 43.3 at 16:9).
    width_px, height_px : int
        Render resolution (16:9 by default).
    """

    x_m: float = 0.30
    lateral_m: float = -1.40
    height_m: float = 1.556
    pitch_rad: float = 0.0
    fovy_deg: float = 43.3
    width_px: int = 640
    height_px: int = 360

    def __post_init__(self) -> None:
        check_ranges("camera", self, {"x_m": (-2.5, 2.5), "lateral_m": (-2.5, 2.5), "height_m": (0.3, 3.0),
                                      "pitch_rad": (-0.5, 0.5), "fovy_deg": (10.0, 120.0), "width_px": (16, 4096),
                                      "height_px": (16, 4096)})
        for name in ("width_px", "height_px"):
            if int(getattr(self, name)) != getattr(self, name):
                raise ValueError(f"camera {name}={getattr(self, name)!r}: must be an integer")

    @property
    def pos_in_chassis(self) -> list[float]:
        """Optical centre in the chassis frame, m."""
        return [self.x_m, self.lateral_m, self.height_m - CHASSIS_ORIGIN_HEIGHT_M]

    @property
    def xyaxes(self) -> list[float]:
        """MuJoCo camera x (image right) and y (image up) axes in the chassis frame."""
        p = self.pitch_rad
        return [0.0, -1.0, 0.0, math.sin(p), 0.0, math.cos(p)]


@dataclass(frozen=True)
class PedestrianPlacement:
    """Shorthand for a pedestrian standing at world (x, y), m, facing ``yaw_rad``."""

    x_m: float
    y_m: float
    yaw_rad: float = 0.0
    kind: str = "adult"

    def spec(self) -> PedestrianSpec:
        return PedestrianSpec(Motion(start=(self.x_m, self.y_m), heading_rad=self.yaw_rad), kind=self.kind)


@dataclass(frozen=True)
class SceneSpec:
    """What goes into a scene.

    ``street`` dresses the roadside (buildings, trees, fences, furniture, street lights; on by default,
    seeded from the road's seed); ``sun_dir`` overrides the lighting preset's sun direction (the
    direction the light travels, z < 0; e.g. from :func:`twin.scene.lighting.lighting_variant`).
    """

    road: RoadSpec = field(default_factory=RoadSpec)
    pedestrians: tuple = ()
    props: tuple[PropSpec, ...] = ()
    lighting: str = "day"
    camera: CameraRig = field(default_factory=CameraRig)
    timestep_s: float = 0.002
    street: StreetSpec = field(default_factory=StreetSpec)
    sun_dir: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        lighting(self.lighting)
        if not (math.isfinite(self.timestep_s) and 1e-4 <= self.timestep_s <= 0.01):
            raise ValueError(f"timestep_s={self.timestep_s!r}: allowed range [0.0001, 0.01]")
        if not isinstance(self.street, StreetSpec):
            raise ValueError(f"street={self.street!r}: must be a StreetSpec")
        if self.sun_dir is not None:
            d = np.asarray(self.sun_dir, dtype=float)
            if d.shape != (3,) or not np.all(np.isfinite(d)) or d[2] >= -1e-6 * np.linalg.norm(d):
                raise ValueError(f"sun_dir={self.sun_dir!r}: allowed a finite 3-vector pointing down (z < 0)")

    def pedestrian_specs(self) -> tuple[PedestrianSpec, ...]:
        """Every pedestrian as a :class:`PedestrianSpec` (placements expanded)."""
        return tuple(p.spec() if isinstance(p, PedestrianPlacement) else p for p in self.pedestrians)


def load_car(rig: CameraRig = CameraRig(), headlights: bool = False) -> mjcf.RootElement:
    """``mkz.xml`` ready to attach: free joint and keyframe removed, camera rig and headlights set."""
    car = mjcf.from_path(str(MKZ_XML))
    car.find("joint", "root").remove()
    for key in list(car.keyframe.key):
        key.remove()
    cam = car.find("camera", "front_camera")
    cam.pos = rig.pos_in_chassis
    cam.xyaxes = rig.xyaxes
    cam.fovy = rig.fovy_deg
    car.find("site", "sensor_mount").pos = rig.pos_in_chassis
    housing = car.find("geom", "camera_housing")
    housing.pos = [rig.x_m - 0.03, rig.lateral_m, rig.height_m - CHASSIS_ORIGIN_HEIGHT_M]
    bar = car.find("geom", "rack_bar_front")
    inner = 0.66
    bar.pos = [rig.x_m, 0.5 * (inner + rig.lateral_m) if rig.lateral_m < 0 else 0.5 * (rig.lateral_m - inner),
               bar.pos[2]]
    bar.size = [bar.size[0], 0.5 * abs(rig.lateral_m) + 0.5 * inner + 0.02, bar.size[2]]
    for name in ("low_beam_left", "low_beam_right"):
        car.find("light", name).active = headlights
    return car


def home_qpos() -> np.ndarray:
    """The ``home`` keyframe of ``mkz.xml`` (same joint layout as a composed scene's car)."""
    return np.array(mjcf.from_path(str(MKZ_XML)).keyframe.key[0].qpos, dtype=float)


def build_arena(spec: SceneSpec) -> mjcf.RootElement:
    """Scene root with options, sky, sun, ground plane, road and street dressing.

    Shadows stay off. Measured with ``twin bench render`` (the full ``curve`` scene with the street
    dressing and the skinned pedestrians, 640×360, Mesa llvmpipe on this 2-core machine, no GPU; two
    runs each): without shadows 30.0 and 30.0 fps; with the sun casting shadows
    (``castshadow=True``) and ``visual.quality.shadowsize`` 1024: 15.8 and 13.5 fps; 2048: 11.5 and
    11.5 fps. Shadows cost half the frame rate or more, and the render budget is ≥ 20 fps, so the sun
    casts none and ``shadowsize`` is 0; parked cars carry a dark contact patch instead
    (:mod:`twin.scene.props`).
    """
    light: Lighting = lighting(spec.lighting)
    root = mjcf.RootElement(model="mkz_scene")
    root.option.timestep = spec.timestep_s
    root.option.integrator = "Euler"
    root.visual.headlight.ambient = light.ambient
    root.visual.headlight.diffuse = [0.0, 0.0, 0.0]
    root.visual.headlight.specular = [0.0, 0.0, 0.0]
    # MuJoCo scales the clip planes by the model extent: fix the extent so they mean 5 cm and 400 m
    root.statistic.extent = 100.0
    root.visual.map.znear = 0.05 / 100.0
    root.visual.map.zfar = 400.0 / 100.0
    root.visual.quality.shadowsize = 0
    root.visual.quality.offsamples = 0  # no MSAA: software rendering pays per sample
    getattr(root.visual, "global").offwidth = max(640, spec.camera.width_px)
    getattr(root.visual, "global").offheight = max(480, spec.camera.height_px)
    if light.fog_rgba is not None:
        root.visual.rgba.fog = light.fog_rgba
    tex_seed = texture_seed(spec.street.resolved_seed(spec.road))
    root.asset.add("texture", name="sky", type="skybox", file=mjcf.Asset(sky_png(spec.lighting, tex_seed), ".png"),
                   gridsize=[3, 4], gridlayout=SKY_LAYOUT)
    root.asset.add("texture", name="grass", type="2d", file=mjcf.Asset(grass_png(tex_seed), ".png"))
    root.asset.add("material", name="grass", texture="grass", texrepeat=[150, 150], specular=0.02)
    sun_on = any(light.sun_diffuse)
    sun_dir = light.sun_dir if spec.sun_dir is None else tuple(float(c) for c in spec.sun_dir)
    root.worldbody.add("light", name="sun", directional=True, pos=[0, 0, 100], dir=sun_dir,
                       diffuse=light.sun_diffuse, specular=[0.1, 0.1, 0.1], castshadow=False, active=sun_on)
    # the only collision surface: a plane the tires roll on (drawn 600 m across)
    root.worldbody.add("geom", name="ground", type="plane", size=[600, 600, 1], material="grass",
                       contype=1, conaffinity=1, condim=3, friction=[0.8, 0.005, 0.0001], group=1)
    add_road(root, spec.road, fine_mesh=light.headlights)
    car_s_m, _ = spec.road.to_road(0.0, 0.0)   # the car's home pose is at the world origin
    add_street(root, spec.road, spec.street, lights_on=light.headlights, from_s_m=car_s_m, night=not sun_on)
    return root


def build_scene(spec: SceneSpec) -> mjcf.RootElement:
    """The scene's MJCF root: arena, the car on a free joint at its home pose, pedestrians, props."""
    root = build_arena(spec)
    car = load_car(spec.camera, headlights=lighting(spec.lighting).headlights)
    chassis = car.find("body", "chassis")
    frame = root.attach(car)
    frame.pos = chassis.pos
    chassis.pos = [0, 0, 0]
    frame.add("freejoint", name="car_root")
    for i, ped in enumerate(spec.pedestrian_specs()):
        target = PedestrianTarget(ped.height_m, ped.target.width_m * ped.height_scale,
                                  ped.target.depth_m * ped.height_scale)
        add_pedestrian(root.worldbody, f"pedestrian_{i}", target, ped.appearance, kind=ped.kind)
    for i, prop in enumerate(spec.props):
        add_prop(root.worldbody, f"prop_{i}", prop)
    root.keyframe.add("key", name="home", qpos=home_qpos())
    return root


__all__ = ["ASSETS_DIR", "MKZ_XML", "CAR_PREFIX", "CameraRig", "PedestrianPlacement", "SceneSpec", "load_car",
           "home_qpos", "build_arena", "build_scene"]
