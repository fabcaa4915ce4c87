"""Run a braking scenario and write its artefact set into an output folder, atomically."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from twin import __version__
from twin.artifacts import atomic_output_dir, write_csv, write_json
from twin.metrics import brake_metrics
from twin.scenarios.braking import TRACE_COLUMNS, BrakeScenario, run_brake


def run_and_write(cfg: BrakeScenario, out: Path, plots: bool = True, video: bool = True, models=None,
                  log=None, pipelined=None) -> dict:
    """Run ``cfg``; write ``metrics.json``, ``trace.csv`` and (optionally) PNG plots to ``out``.

    Camera runs (``perception="camera"``) also write ``video.mp4`` (annotated camera frames, unless
    ``video`` is False), ``perception.csv`` (one row per frame) and ``timing.json`` (wall-clock stage
    times, kept out of ``metrics.json`` so that a fixed-latency run's metrics depend on its seed only —
    apart from the wall-clock keys ``wall_time_s`` and ``real_time_factor``).

    ``log`` (:class:`~twin.record.recorder.LogOptions`, or None) adds ``run.mcap`` (``log.mcap``) and/or the
    live view; the other outputs are the same with or without it. ``pipelined``: the camera loop's mode
    (:func:`~twin.scenarios.braking.run_brake`; the outputs are the same either way).
    """
    with atomic_output_dir(Path(out)) as tmp:
        camera = cfg.perception == "camera"
        recorder = None
        if log is not None and log.active:
            from twin.record.recorder import recorder_for
            recorder = recorder_for(log, tmp, "brake", cfg.model_dump(mode="json"))
        try:
            run = run_brake(cfg, models=models, video_path=tmp / "video.mp4" if camera and video else None,
                            recorder=recorder, pipelined=pipelined)
        finally:
            if recorder is not None:
                recorder.close()
        metrics = brake_metrics(run)
        if run.false_activation is not None:
            metrics["false_activation"] = run.false_activation
        if run.camera is not None:
            block = run.camera.metrics(metrics["measured_range_rmse_m"])
            stage = block.pop("median_stage_ms")
            metrics["perception"] = block
            write_json(tmp / "timing.json", {"median_stage_ms": stage, "wall_time_s": metrics["wall_time_s"],
                                             "real_time_factor": metrics["real_time_factor"]})
            cols = ("stamp_s", "true_gap_m", "gt_visible", "detected", "n_detections", "raw_range_m", "measured_m")
            write_csv(tmp / "perception.csv", cols,
                      np.array([[float(r[c]) for c in cols] for r in run.camera.rows]).reshape(-1, len(cols)))
        write_csv(tmp / "trace.csv", TRACE_COLUMNS, run.trace)
        if plots:
            from twin.plots import write_brake_plots   # matplotlib only when plots are asked for
            write_brake_plots(run, tmp)
        write_json(tmp / "metrics.json", {**metrics, "config": cfg.model_dump(), "twin_version": __version__,
                                          "vehicle_mass_kg": run.mass_kg})
    return metrics
