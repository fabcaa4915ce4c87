"""``twin bench loop``: real-time factor of the camera-in-the-loop braking run, per-stage breakdown.

The paper's scenario with ``--perception camera`` at each camera rate (default 10 and 15 Hz, 640×360),
no video and no ground-truth segmentation (they are outputs, not part of the loop). Stages: physics
(``Twin.step``), render, detect, 3D box, ranging + tracking, control (the controller's update) and
other (sensor noise, state reads, frame scheduling). The raw baseline, measured in the same run, is the same scenario with exact
ranging (no camera): its real-time factor shows what the camera costs.

Each rate runs twice, with the sequential loop (render, detect, step, one after the other: ``runs``) and with
the pipelined loop (frame k detected on a background thread while frame k+1 is rendered: ``pipelined``),
in alternating order from one rate to the next so that a drift of the machine's load does not favour one.
``pipelined_over_sequential`` is the ratio of their real-time factors and ``identical_outputs`` whether the
two gave the same trace and per-frame rows (every column but the wall-clock ones), as they must. In the
pipelined run the stages overlap, so their shares of the wall time add up to more than 1.
"""
from __future__ import annotations

import os
import platform

import mujoco

LOOP_TARGETS = {"real_time_factor_10hz_cpu": 1.0, "real_time_factor_30hz_gpu": 3.0,
                "pipelined_real_time_factor_15hz_cpu": 1.5}
TIMING_COLUMNS = ("wall_s", "detector_ms", "box3d_ms", "ranging_ms", "tracker_ms")
"""Per-frame row keys that are wall-clock timings (left out of the outputs' comparison)."""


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


def _summary(run, hz: float) -> dict:
    sim_s = float(run.trace[-1, 0])
    stages = _stage_seconds(run)
    return {
        "camera_hz": hz, "sim_time_s": sim_s, "wall_time_s": run.wall_time_s,
        "real_time_factor": sim_s / run.wall_time_s, "frames": len(run.camera.rows),
        "stage_s": stages, "stage_share": {k: v / run.wall_time_s for k, v in stages.items()},
        "final_gap_m": float(run.column("gap_m")[-1]), "collision": run.collision,
    }


def _same_outputs(a, b) -> bool:
    """Whether two runs gave the same trace (bit for bit, NaN equal to NaN) and the same per-frame rows."""
    import numpy as np
    rows = lambda run: [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in run.camera.rows]  # noqa: E731
    return bool(np.array_equal(a.trace, b.trace, equal_nan=True)) and repr(rows(a)) == repr(rows(b))


def bench_loop(rates_hz=(10.0, 15.0), models=None) -> dict:
    """Run the paper scenario per camera rate with both loops (plus the exact-ranging baseline); JSON report.

    ``models``: a :class:`~twin.sensors.models.ModelChoice` (or its dict) for the camera; default the shipped ones.
    """
    from perception.threads import thread_budget
    from twin.scenarios.braking import BrakeScenario, run_brake
    from twin.sensors.models import as_loaded, models_record
    models = as_loaded(models)
    base = run_brake(BrakeScenario())
    base_rtf = base.trace[-1, 0] / base.wall_time_s
    runs, piped, ratio, same = {}, {}, {}, {}
    for i, hz in enumerate(rates_hz):
        cfg = BrakeScenario(perception="camera", camera_hz=hz)
        done = {}
        for mode in ((False, True) if i % 2 == 0 else (True, False)):
            done[mode] = run_brake(cfg, models=models, ground_truth=False, pipelined=mode)
        key = f"{hz:g}"
        runs[key], piped[key] = _summary(done[False], hz), _summary(done[True], hz)
        ratio[key] = piped[key]["real_time_factor"] / runs[key]["real_time_factor"]
        same[key] = _same_outputs(done[False], done[True])
    gpu = None
    try:
        import torch
        gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    except Exception:  # noqa: BLE001 - reporting only
        gpu = None
    rtf10 = runs.get("10", {}).get("real_time_factor")
    rtf15 = piped.get("15", {}).get("real_time_factor")
    meets = None
    if rtf10 is not None or rtf15 is not None:
        meets = bool((rtf10 is None or rtf10 >= LOOP_TARGETS["real_time_factor_10hz_cpu"])
                     and (rtf15 is None or rtf15 >= LOOP_TARGETS["pipelined_real_time_factor_15hz_cpu"]))
    return {
        "runs": runs, "pipelined": piped, "pipelined_over_sequential": ratio, "identical_outputs": same,
        "baseline_truth_ranging": {"real_time_factor": base_rtf, "wall_time_s": base.wall_time_s},
        "camera_over_truth_wall_ratio": {k: v["wall_time_s"] / base.wall_time_s for k, v in runs.items()},
        "targets": LOOP_TARGETS, "gpu": gpu, "models": models_record(*models),
        "meets_targets": meets,
        "machine": {"cpus": os.cpu_count(), "threads": thread_budget(), "load_avg_1min": os.getloadavg()[0],
                    "python": platform.python_version(), "mujoco": mujoco.__version__,
                    "mujoco_gl": os.environ.get("MUJOCO_GL")},
    }
