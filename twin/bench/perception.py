"""``twin bench perception``: per-frame latency of the perception stages on this CPU.

Frames: the paper's static scene (one adult at 5–25 m) rendered once up front, so the timing covers
perception only. Per frame we time the detector, the 3D-box network + solver, the range cues and the
tracker (``PerceptionPipeline.process``). The raw baseline, measured on the same frames in the same run,
is the ultralytics ``predict`` call alone; the ONNX backend (onnxruntime) runs the same weights on the
same frames, and both backends' boxes are compared.
"""
from __future__ import annotations

import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np


PERCEPTION_TARGETS = {"total_ms": 50.0}
"""Issue target: detector + 3D + tracker per frame, ms."""


def _render_frames(n: int) -> tuple[list[np.ndarray], object]:
    from twin.scenarios.render_scenes import SceneOptions, build_script
    from twin.sensors.camera import Camera
    from twin.sim import Twin, TwinConfig
    opts = SceneOptions()
    script = build_script("paper_static", opts)
    twin = Twin(TwinConfig(scene=script.spec))
    twin.reset()
    cam = Camera(twin.model, twin.data, opts.camera.width_px, opts.camera.height_px, twin.pedestrians.geom_owner)
    frames = []
    for k in range(n):
        t = k * script.duration_s / n
        script.on_frame(twin, t)
        twin.pedestrians.update(t)
        frames.append(cam.render_rgb().copy())
    model = cam.model_in_car()
    cam.close()
    return frames, model


def _median(xs) -> float:
    return float(statistics.median(xs))


def bench_perception(frames: int = 40, imgsz: int | None = None, detector_weights: Path | None = None,
                     box3d_weights: Path | None = None, warmup: int = 3, models=None) -> dict:
    """Time every stage on ``frames`` frames; returns the JSON-ready report.

    ``models`` (a :class:`~twin.sensors.models.ModelChoice` or its dict) picks the detector and 3D-box network
    (``--detector``, ``--detector-class``, ``--box3d``); ``detector_weights`` / ``box3d_weights`` are the older
    way to name files. An ultralytics-family detector is also timed on onnxruntime (the backend comparison);
    other families report the pipeline alone.
    """
    from twin.sensors.models import ModelChoice, load_models, models_record
    from twin.sensors.perception import DEFAULT_IMGSZ, make_detector, make_pipeline
    choice = ModelChoice.from_dict(models)
    if detector_weights is not None or box3d_weights is not None:
        choice = ModelChoice(str(detector_weights) if detector_weights is not None else choice.detector,
                             choice.detector_class, str(box3d_weights) if box3d_weights is not None else choice.box3d)
    imgsz = imgsz or DEFAULT_IMGSZ
    images, camera = _render_frames(frames)
    det, box3d = load_models(choice)
    info = getattr(det, "info", None)
    compare = info is not None and info.family == "ultralytics" and choice.detector_class is None
    onnx = None
    ultra = det
    if compare:
        path = None if choice.detector is None else Path(choice.detector)
        ultra = make_detector(path, backend="ultralytics", imgsz=imgsz)
        onnx = make_detector(path, backend="onnx", imgsz=imgsz)
        ultra.info = info
    pipe = make_pipeline(camera, detector=ultra, box3d=box3d)
    for img in images[:warmup]:
        pipe.process(img, 0.0)
        if onnx is not None:
            onnx.detect(img)
    pipe.reset()
    stage = {k: [] for k in ("detector_ms", "box3d_ms", "ranging_ms", "tracker_ms", "total_ms")}
    raw_ms, onnx_ms, box_diffs, count_mismatch = [], [], [], 0
    for k, img in enumerate(images):
        res = pipe.process(img, k / 15.0)
        for key, v in res.timings_ms.items():
            stage[key].append(v)
        stage["total_ms"].append(res.total_ms)
        if onnx is None:
            continue
        t0 = time.perf_counter()
        a = ultra.detect(img)
        raw_ms.append(1e3 * (time.perf_counter() - t0))
        t0 = time.perf_counter()
        b = onnx.detect(img)
        onnx_ms.append(1e3 * (time.perf_counter() - t0))
        if len(a) != len(b):
            count_mismatch += 1
        for box_a in a:
            if b:
                box_diffs.append(min(float(np.abs(box_a.xyxy - box_b.xyxy).max()) for box_b in b))
    record = models_record(ultra, box3d)
    medians = {k: _median(v) for k, v in stage.items()}
    p90 = {k: float(np.percentile(v, 90)) for k, v in stage.items()}
    import onnxruntime
    import torch
    import ultralytics
    return {
        "frames": frames, "imgsz": imgsz, "frame_size_px": [camera.width_px, camera.height_px],
        "detector_weights": (record["detector"] or {}).get("path", choice.detector),
        "models": record,
        "median_ms": medians, "p90_ms": p90,
        "baseline_ultralytics_predict_ms": _median(raw_ms) if raw_ms else None,
        "onnx_detect_ms": _median(onnx_ms) if onnx_ms else None,
        "onnx_over_ultralytics_ratio": _median(onnx_ms) / _median(raw_ms) if raw_ms else None,
        "pipeline_over_raw_predict_ratio": medians["total_ms"] / _median(raw_ms) if raw_ms else None,
        "backend_agreement": {"frames_with_different_box_count": count_mismatch if raw_ms else None,
                              "max_box_difference_px": max(box_diffs) if box_diffs else None},
        "targets": PERCEPTION_TARGETS,
        "meets_targets": bool(medians["total_ms"] <= PERCEPTION_TARGETS["total_ms"]),
        "machine": {"cpus": os.cpu_count(), "torch_threads": torch.get_num_threads(),
                    "python": platform.python_version(), "torch": torch.__version__,
                    "ultralytics": ultralytics.__version__, "onnxruntime": onnxruntime.__version__},
    }
