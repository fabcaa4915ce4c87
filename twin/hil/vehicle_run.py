"""``twin hil --mode vehicle`` glue: frames, pipeline, controller and bridge; outputs written atomically."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from twin.artifacts import atomic_output_dir, write_csv, write_json
from controllers.dbw.controller_node import BrakeTestController
from controllers.dbw.frame_log import FrameLog
from controllers.dbw.vehicle_mode import (FrameSource, VehicleConfig, VehicleLoop, camera_from_rig, latency_summary,
                                          run_vehicle_realtime)

PERCEPTION_COLUMNS = ("stamp_s", "detections", "tracks", "range_m", "detector_ms", "box3d_ms", "ranging_ms",
                      "tracker_ms", "capture_s", "result_s", "command_sent_s", "capture_to_command_ms")
"""Columns of ``perception.csv`` (one row per processed frame; the last four: the frame's latency budget on the
controller clock, see :mod:`controllers.dbw.vehicle_mode`)."""

NOMINAL_WHEEL_RADIUS_M = 0.33
"""Wheel radius used by the controller on the car, m (Dataspeed URDF)."""


def build_vehicle_loop(cfg, bridge, frames: FrameSource, rig_kwargs: dict, perception_deadline_s: float,
                       tracker: bool = True, models=None, synchronous: bool = False) -> VehicleLoop:
    """The loop of vehicle mode: camera model from the rig and the frames' size; ``models`` loaded models
    ``(detector, box3d)``, a :class:`~twin.sensors.models.ModelChoice` (loaded for the frames' size), or None
    (the shipped ones)."""
    from twin.scene.compose import CameraRig
    from twin.sensors.models import as_loaded
    from twin.sensors.perception import make_pipeline
    rig = CameraRig(**rig_kwargs, width_px=frames.width_px, height_px=frames.height_px)
    camera = camera_from_rig(rig, frames.width_px, frames.height_px)
    detector, box3d = as_loaded(models, frame_hw=(frames.height_px, frames.width_px))
    pipeline = make_pipeline(camera, detector=detector, box3d=box3d, tracker=tracker)
    node = BrakeTestController(cfg, NOMINAL_WHEEL_RADIUS_M, 0.0)
    return VehicleLoop(bridge, frames, pipeline, node, VehicleConfig(perception_deadline_s=perception_deadline_s),
                       synchronous=synchronous)


def write_vehicle_outputs(tmp: Path, loop: VehicleLoop, bridge) -> dict:
    """``perception.csv`` and ``hil.json`` of a vehicle run; returns the summary."""
    rows = np.array([[float(r.get(c, np.nan)) for c in PERCEPTION_COLUMNS] for r in loop.rows],
                    dtype=float).reshape(-1, len(PERCEPTION_COLUMNS))
    write_csv(tmp / "perception.csv", PERCEPTION_COLUMNS, rows)
    from twin.sensors.models import models_record
    pipe = loop.pipeline
    summary = {"mode": "vehicle", "frames": len(loop.rows), "brake_onset_time_s": loop.node.onset_s,
               "models": models_record(pipe.detector, pipe.box3d),
               "perception_error": loop.error, "hil": bridge.summary(),
               "capture_to_command_ms": latency_summary(rows[:, PERCEPTION_COLUMNS.index("capture_to_command_ms")])}
    write_json(tmp / "hil.json", summary)
    return summary


def attach_log(record, tmp: Path, cfg, bridge, log, channel: str, loop: VehicleLoop, video=None,
               camera_device=None):
    """The run log of a vehicle run (:func:`twin.record.hil.attach`), or None — then ``bridge.log = log``
    and nothing from :mod:`twin.record` (foxglove) is imported."""
    if record is None or not record.active:
        bridge.log = log
        return None
    from twin.record.hil import attach
    source = f"video {Path(video).name}" if video is not None else f"camera device {camera_device}"
    from twin.sensors.models import models_metadata
    return attach(record, tmp, "vehicle", cfg, bridge, log, channel, loop, NOMINAL_WHEEL_RADIUS_M, 0.0,
                  extra={"frame_source": source, "models": models_metadata(loop.pipeline)})


def run_vehicle_cli(cfg, bridge, out: Path, log_path: Optional[Path], bus_cfg, video, camera_device,
                    duration_s: float, rig_kwargs: dict, perception_deadline_s: float, tracker: bool = True,
                    record=None, models=None) -> dict:
    """The CLI's vehicle mode in real time; returns the summary written to ``OUT/hil.json``.

    ``record`` (:class:`~twin.record.recorder.LogOptions`, or None) adds ``OUT/run.mcap`` (written inside the
    atomic output folder) and/or the live view: every channel of docs/logs.md the car's side has, at the
    loop's clock.
    """
    frames = FrameSource(video, camera_device)
    try:
        loop = build_vehicle_loop(cfg, bridge, frames, rig_kwargs, perception_deadline_s, tracker, models)
        with atomic_output_dir(Path(out)) as tmp:
            log = FrameLog(Path(log_path) if log_path is not None else tmp / "frames.log", bus_cfg.channel)
            recorder = None
            try:
                recorder = attach_log(record, tmp, cfg, bridge, log, bus_cfg.channel, loop, video, camera_device)
                run_vehicle_realtime(loop, duration_s)
            finally:
                log.close()
                if recorder is not None:
                    recorder.close()
            return write_vehicle_outputs(tmp, loop, bridge)
    finally:
        frames.close()
