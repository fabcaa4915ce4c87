"""``twin bench loop``: real-time factor of the camera-in-the-loop braking run, per-stage breakdown.

The paper's scenario with ``--perception camera`` at each camera rate (default 10 and 15 Hz, 640×360),
no video and no ground-truth segmentation (they are outputs, not part of the loop). Stages: physics
(``Twin.step``), render, detect, 3D box, ranging + tracking, control (the controller's update) and
other (sensor noise, state reads, frame scheduling). The raw baseline, measured in the same run, is the same scenario with exact
ranging (no camera): its real-time factor shows what the camera costs.
"""
from __future__ import annotations

import os
import platform

import mujoco

LOOP_TARGETS = {"real_time_factor_10hz_cpu": 1.0, "real_time_factor_30hz_gpu": 3.0}


def _stage_seconds(run) -> dict:
    loop = run.camera
    rows = loop.rows
    ms = lambda key: sum(r[key] for r in rows) / 1e3  # noqa: E731
    render = sum(loop.render_ms) / 1e3
    perception = ms("detector_ms") + ms("box3d_ms") + ms("ranging_ms") + ms("tracker_ms")
    st = run.stage_wall_s
    return {"physics_s": st["physics_s"], "render_s": render, "detect_s": ms("detector_ms"), "box3d_s": ms("box3d_ms"),
            "track_s": ms("ranging_ms") + ms("tracker_ms"),
            "control_s": st["control_s"],
            "other_s": max(0.0, st["sensor_s"] - render - perception)}


def bench_loop(rates_hz=(10.0, 15.0), models=None) -> dict:
    """Run the paper scenario once per camera rate (plus the exact-ranging baseline); JSON-ready report.

    ``models``: a :class:`~twin.sensors.models.ModelChoice` (or its dict) for the camera; default the shipped ones.
    """
    from twin.scenarios.braking import BrakeScenario, run_brake
    from twin.sensors.models import as_loaded, models_record
    models = as_loaded(models)
    base = run_brake(BrakeScenario())
    base_rtf = base.trace[-1, 0] / base.wall_time_s
    runs = {}
    for hz in rates_hz:
        run = run_brake(BrakeScenario(perception="camera", camera_hz=hz), models=models, ground_truth=False)
        sim_s = float(run.trace[-1, 0])
        stages = _stage_seconds(run)
        runs[f"{hz:g}"] = {
            "camera_hz": hz, "sim_time_s": sim_s, "wall_time_s": run.wall_time_s,
            "real_time_factor": sim_s / run.wall_time_s, "frames": len(run.camera.rows),
            "stage_s": stages, "stage_share": {k: v / run.wall_time_s for k, v in stages.items()},
            "final_gap_m": float(run.column("gap_m")[-1]), "collision": run.collision,
        }
    gpu = None
    try:
        import torch
        gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    except Exception:  # noqa: BLE001 - reporting only
        gpu = None
    rtf10 = runs.get("10", {}).get("real_time_factor")
    return {
        "runs": runs, "baseline_truth_ranging": {"real_time_factor": base_rtf, "wall_time_s": base.wall_time_s},
        "camera_over_truth_wall_ratio": {k: v["wall_time_s"] / base.wall_time_s for k, v in runs.items()},
        "targets": LOOP_TARGETS, "gpu": gpu, "models": models_record(*models),
        "meets_targets": None if rtf10 is None else bool(rtf10 >= LOOP_TARGETS["real_time_factor_10hz_cpu"]),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "mujoco": mujoco.__version__,
                    "mujoco_gl": os.environ.get("MUJOCO_GL")},
    }
