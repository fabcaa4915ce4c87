"""``twin bench render``: camera frames per second against a raw ``mujoco.Renderer`` loop."""
from __future__ import annotations

import os
import platform
import statistics
import time

import mujoco

from twin.scenarios.render_scenes import SceneOptions, build_script
from twin.sensors.camera import Camera
from twin.sim import Twin, TwinConfig

RENDER_TARGETS = {"fps": 20.0, "overhead_ratio": 1.2}


def _gpu_name() -> str | None:
    try:
        import subprocess
        out = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"], capture_output=True,
                             text=True, timeout=10)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def bench_render(frames: int = 60, repeats: int = 3, width_px: int = 640, height_px: int = 360) -> dict:
    """Full ``curve`` scene (road, kerbs, sidewalks, street dressing, 4 walking/standing pedestrians, props),
    day light.

    Ours per frame: pose the pedestrians, kinematics, camera lights, scene update, render, read pixels
    (:meth:`Camera.render_rgb`). Raw per frame: ``Renderer.update_scene`` + ``Renderer.render`` on the
    same model and camera. Repeats alternate the two; ``fps`` and ``overhead_ratio`` are medians.
    """
    opts = SceneOptions()
    script = build_script("curve", opts)
    twin = Twin(TwinConfig(scene=script.spec))
    twin.reset()
    cam = Camera(twin.model, twin.data, width_px, height_px, twin.pedestrians.geom_owner)
    raw = mujoco.Renderer(twin.model, height=height_px, width=width_px)
    cam.render_rgb()
    raw.update_scene(twin.data, camera=cam.cam_id, scene_option=cam.option)
    raw.render()
    ours_s, raw_s = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(frames):
            twin.pedestrians.update(k / 15.0)
            cam.render_rgb()
        ours_s.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for _ in range(frames):
            raw.update_scene(twin.data, camera=cam.cam_id, scene_option=cam.option)
            raw.render()
        raw_s.append(time.perf_counter() - t0)
    raw.close()
    cam.close()
    ours, base = statistics.median(ours_s), statistics.median(raw_s)
    fps = frames / ours
    ratio = statistics.median(o / r for o, r in zip(ours_s, raw_s))
    return {
        "scene": "curve", "width_px": width_px, "height_px": height_px, "frames": frames, "repeats": repeats,
        "geoms": int(twin.model.ngeom), "fps": fps, "raw_fps": frames / base, "overhead_ratio": ratio,
        "ours_s_all": ours_s, "raw_s_all": raw_s, "targets": RENDER_TARGETS,
        "meets_targets": bool(fps >= RENDER_TARGETS["fps"] and ratio <= RENDER_TARGETS["overhead_ratio"]),
        "mujoco_gl": os.environ.get("MUJOCO_GL"), "gpu": _gpu_name(),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "mujoco": mujoco.__version__},
    }
