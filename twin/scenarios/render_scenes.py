"""Scripted camera scenes for ``twin render``: frames plus exact labels, written atomically.

Scenes (all on the twin's roads; the car's physics runs, pedestrians follow their own clocks):

- ``paper_static`` — the paper's detection test: car at rest, one adult standing in line with the
  camera at 5, 10, 15, 20 and 25 m, an equal share of the duration at each.
- ``crossing`` — Euro NCAP CPNA-like: the car rolls at 30 km/h, an adult walks in from the right
  sidewalk at 5 km/h and crosses the road.
- ``occluded_child`` — CPNCO-like: a child runs out at 5 km/h from behind two parked cars; car at 20 km/h.
- ``curve`` — car at rest before a curve of radius ``--radius``; pedestrians on the curve and its
  sidewalks, a parked car, poles and a sign.

The car is not braked by anything here (no controller): these are perception scenes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import cv2
import numpy as np

from controllers.dbw import CmdType, DbwCommand, PedalCommand
from controllers.driver import SpeedHoldDriver
from twin.artifacts import atomic_output_dir, write_json
from twin.loop import Rates, Task, run_loop
from twin.scene.compose import CameraRig, SceneSpec
from twin.scene.pedestrian import Motion, PedestrianSpec, random_appearance
from twin.scene.props import PropSpec
from twin.scene.road import RoadSpec, sidewalk_centre_lateral_m
from twin.sensors.camera import Camera
from twin.sensors.ground_truth import pedestrian_labels
from twin.sim import Twin, TwinConfig
from twin.vehicle.state import VehicleState


@dataclass(frozen=True)
class SceneOptions:
    """Options common to every scripted scene."""

    duration_s: float | None = None
    fps: float = 15.0
    lighting: str = "day"
    radius_m: float = 150.0
    seed: int = 0
    camera: CameraRig = CameraRig()

    def __post_init__(self) -> None:
        if self.duration_s is not None and not (math.isfinite(self.duration_s) and 0.0 < self.duration_s <= 120.0):
            raise ValueError(f"duration_s={self.duration_s!r}: allowed range (0, 120] s")
        if not (math.isfinite(self.fps) and 1.0 <= self.fps <= 60.0):
            raise ValueError(f"fps={self.fps!r}: allowed range [1, 60] Hz")
        if self.duration_s is not None and math.floor(self.duration_s * self.fps + 1e-9) < 1:
            raise ValueError(f"duration_s={self.duration_s!r} at fps={self.fps!r}: shorter than one frame; allowed "
                             f"duration_s ≥ 1/fps")


@dataclass(frozen=True)
class Script:
    """A built scripted scene: its spec, the car's speed and a per-frame hook."""

    spec: SceneSpec
    speed_mps: float
    duration_s: float
    on_frame: Callable[[Twin, float], None] | None = None


def _paper_static(o: SceneOptions, rng) -> Script:
    duration = o.duration_s or 10.0
    road = RoadSpec(length_m=120.0, seed=o.seed)
    mount_x = o.camera.x_m  # chassis origin at x = 0
    ranges = (5.0, 10.0, 15.0, 20.0, 25.0)
    ped = PedestrianSpec(Motion(start=(mount_x + ranges[0], o.camera.lateral_m), heading_rad=math.pi),
                         appearance=random_appearance(rng))

    def hook(twin: Twin, t: float) -> None:
        i = min(len(ranges) - 1, int(t / (duration / len(ranges))))
        twin.pedestrians.set_motion(0, Motion(start=(mount_x + ranges[i], o.camera.lateral_m), heading_rad=math.pi))

    spec = SceneSpec(road=road, pedestrians=(ped,), lighting=o.lighting, camera=o.camera)
    return Script(spec, 0.0, duration, hook)


def _crossing(o: SceneOptions, rng) -> Script:
    road = RoadSpec(length_m=150.0, seed=o.seed)
    y0 = sidewalk_centre_lateral_m(road, "right")
    ped = PedestrianSpec(Motion(start=(40.0, y0), end=(40.0, 9.0), speed_mps=1.39, accel_distance_m=1.0),
                         appearance=random_appearance(rng))
    spec = SceneSpec(road=road, pedestrians=(ped,), props=(PropSpec("pole", 46.0, y0 - 0.8),),
                     lighting=o.lighting, camera=o.camera)
    return Script(spec, 30.0 / 3.6, o.duration_s or 4.0)


def _occluded_child(o: SceneOptions, rng) -> Script:
    road = RoadSpec(length_m=120.0, seed=o.seed)
    y_park = road.edges["right_kerb"] + 1.0
    props = (PropSpec("small_car", 27.0, y_park, rgb=tuple(rng.uniform(0.1, 0.9, 3))),
             PropSpec("large_car", 32.5, y_park, rgb=tuple(rng.uniform(0.1, 0.9, 3))))
    child = PedestrianSpec(Motion(start=(29.9, y_park - 0.6), end=(29.9, 6.0), speed_mps=1.39, start_time_s=0.5),
                           kind="child", appearance=random_appearance(rng))
    spec = SceneSpec(road=road, pedestrians=(child,), props=props, lighting=o.lighting, camera=o.camera)
    return Script(spec, 20.0 / 3.6, o.duration_s or 3.5)


def _curve(o: SceneOptions, rng) -> Script:
    # the car (chassis at x = 0) sits 10 m into the road, 30 m before the curve
    road = RoadSpec(kind="curved", radius_m=o.radius_m, lead_in_m=40.0, length_m=200.0, start_x_m=-10.0, seed=o.seed)
    peds = []
    for s, lat, speed in ((45.0, 0.3, 0.0), (60.0, sidewalk_centre_lateral_m(road, "right"), 1.3),
                          (75.0, sidewalk_centre_lateral_m(road, "left"), 1.1), (30.0, -1.4, 0.0)):
        x, y, h = road.point(s, lat)
        if speed:
            x2, y2, _ = road.point(s + 20.0, lat)
            motion = Motion(start=(float(x), float(y)), end=(float(x2), float(y2)), speed_mps=speed)
        else:
            motion = Motion(start=(float(x), float(y)), heading_rad=float(h) + math.pi)
        peds.append(PedestrianSpec(motion, kind="adult" if s != 75.0 else "child", appearance=random_appearance(rng),
                                   height_scale=float(rng.uniform(0.92, 1.08))))
    props = []
    for s, lat, kind in ((55.0, road.edges["right_kerb"] + 1.0, "small_car"),
                         (50.0, road.edges["right_kerb"] - 0.4, "pole"),
                         (80.0, road.edges["right_kerb"] - 0.4, "pole"),
                         (65.0, road.edges["left_kerb"] + 0.4, "sign")):
        x, y, h = road.point(s, lat)
        props.append(PropSpec(kind, float(x), float(y), float(h), rgb=tuple(rng.uniform(0.1, 0.9, 3))))
    spec = SceneSpec(road=road, pedestrians=tuple(peds), props=tuple(props), lighting=o.lighting, camera=o.camera)
    return Script(spec, 0.0, o.duration_s or 3.0)


SCENES: dict[str, Callable[[SceneOptions, np.random.Generator], Script]] = {
    "paper_static": _paper_static, "crossing": _crossing, "occluded_child": _occluded_child, "curve": _curve,
}
"""Scripted scenes by name."""


def build_script(name: str, options: SceneOptions) -> Script:
    """The scripted scene ``name``; a clear error naming the allowed ones otherwise."""
    if name not in SCENES:
        raise ValueError(f"scene={name!r}: allowed {sorted(SCENES)}")
    return SCENES[name](options, np.random.default_rng(options.seed))


CONTROL_PERIOD_S = 0.02
"""The car's control (and trace) period in a scripted scene, s: frames are taken at these ticks."""


class _SceneTask(Task):
    """The hooks of a scripted scene: every control tick, each frame due by then (frame ``k`` at the first
    tick at or after ``k / fps``) is rendered and labelled; then the speed-hold driver's throttle (or the
    brake held at rest) until the last frame is written."""

    def __init__(self, script: Script, options: SceneOptions, twin: Twin, cam: Camera, driver, n_frames: int,
                 write_frame: Callable[[int, float, np.ndarray, list], None]) -> None:
        self.script, self.twin, self.cam, self.driver = script, twin, cam, driver
        self.n_frames, self.write_frame = n_frames, write_frame
        self.frame_period_s = 1.0 / options.fps
        self.k = 0
        self.detected = 0

    def sense(self, time_s: float, state: VehicleState) -> None:
        """Render every frame due at this tick."""
        while self.k < self.n_frames and time_s + 1e-9 >= self.k * self.frame_period_s:
            if self.script.on_frame is not None:
                self.script.on_frame(self.twin, time_s)
            self.twin.pedestrians.update(time_s)
            rgb = self.cam.render_rgb()
            labels = pedestrian_labels(self.cam, self.twin.pedestrians, time_s)
            self.detected += sum(1 for lab in labels if lab["bbox_visible"] is not None)
            self.write_frame(self.k, time_s, rgb, labels)
            self.k += 1

    def act(self, time_s: float, state: VehicleState) -> None:
        """Throttle to hold the scene's speed, or the brake held at rest (none after the last frame)."""
        if self.k >= self.n_frames:
            return
        if self.driver is not None:
            # the speed read now, after the frames: rendering re-runs the kinematics, so it differs from the
            # tick's state (the poses are those after the last step's integration)
            self.twin.command(DbwCommand(throttle=self.driver.update(self.twin.speed_mps, CONTROL_PERIOD_S)))
        else:
            self.twin.command(DbwCommand(brake=PedalCommand(CmdType.TORQUE, 600.0)))

    def end(self, time_s: float, state: VehicleState) -> Optional[str]:
        """``"done"`` once every frame is written."""
        return "done" if self.k >= self.n_frames else None


def render_script(name: str, options: SceneOptions, out: Path, video: bool = True, progress: bool = False) -> dict:
    """Simulate and render scripted scene ``name`` into ``out``; returns a summary."""
    script = build_script(name, options)
    twin = Twin(TwinConfig(scene=script.spec))
    rig = options.camera
    cam = Camera(twin.model, twin.data, rig.width_px, rig.height_px, twin.pedestrians.geom_owner)
    twin.reset(speed_mps=script.speed_mps)
    driver = SpeedHoldDriver(script.speed_mps) if script.speed_mps > 0 else None
    rates = Rates(twin.dt, CONTROL_PERIOD_S, CONTROL_PERIOD_S)
    n_frames = int(math.floor(script.duration_s * options.fps + 1e-9))
    frame_period = 1.0 / options.fps
    summary = {"scene": name, "frames": n_frames, "fps": options.fps, "lighting": options.lighting,
               "seed": options.seed, "duration_s": script.duration_s, "car_speed_mps": script.speed_mps,
               "camera": cam.model_in_car().to_dict()}
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n_frames, desc=f"render {name}", unit="frame")
    with atomic_output_dir(out) as tmp:
        (tmp / "frames").mkdir()
        (tmp / "labels").mkdir()
        writer = None
        if video:
            writer = cv2.VideoWriter(str(tmp / "video.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), options.fps,
                                     (rig.width_px, rig.height_px))

        def write_frame(k: int, t: float, rgb: np.ndarray, labels: list) -> None:
            pos, rot = cam.pose_world()
            cv2.imwrite(str(tmp / "frames" / f"{k:06d}.png"), rgb[:, :, ::-1])
            write_json(tmp / "labels" / f"{k:06d}.json",
                       {"frame": k, "time_s": t, "car_speed_mps": twin.speed_mps, "camera_position_world_m": pos.tolist(),
                        "camera_rotation_world_from_cam": rot.tolist(), "objects": labels})
            if writer is not None:
                writer.write(rgb[:, :, ::-1])
            if bar is not None:
                bar.update(1)

        task = _SceneTask(script, options, twin, cam, driver, n_frames, write_frame)
        # the last frame is due by the first control tick at or after its time
        res = run_loop(twin, rates, task, max(0, n_frames - 1) * frame_period + 2 * CONTROL_PERIOD_S)
        if res.end_reason != "done":
            raise RuntimeError(f"render {name}: {task.k} of {n_frames} frames by t={twin.time_s:.3f} s")
        if bar is not None:
            bar.close()
        if writer is not None:
            writer.release()
        summary["visible_pedestrian_labels"] = task.detected
        write_json(tmp / "camera.json", summary["camera"])
        write_json(tmp / "scene.json", {k: v for k, v in summary.items() if k != "camera"})
    cam.close()
    return summary


__all__ = ["SceneOptions", "SCENES", "build_script", "render_script"]
