"""``twin bench perception``: per-frame latency of the perception stages on this CPU.

Frames: the paper's static scene (one adult at 5–25 m) rendered once up front, so the timing covers
perception only. Per frame we time the detector, the 3D-box network + solver, the range cues and the
tracker (``PerceptionPipeline.process``). The raw baseline, measured on the same frames in the same run,
is, for the shipped SSDLite person detector, its onnxruntime session alone on an input prepared up front
(``baseline_onnx_session_ms``); for an ultralytics ``.pt`` the ``predict`` call alone, with the ONNX backend
(onnxruntime) on the same weights and frames and both backends' boxes compared.

With ``coco_ssdlite=True`` the report also has a ``coco_ssdlite`` block (:func:`bench_coco_ssdlite`): the
sliced COCO SSDLite of ``--detector coco-ssdlite`` (:mod:`perception.detection.sliced`) against the plain
whole-frame SSDLite on the same frames, and the pipeline with it.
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


def bench_coco_ssdlite(images: list[np.ndarray], camera, box3d=None, warmup: int = 3, threads: int = 2) -> dict:
    """Per-frame latency of the sliced COCO SSDLite, of the plain whole-frame SSDLite and of the pipeline
    with the sliced one, on the same frames (the three alternate frame by frame).

    Parameters
    ----------
    images : list of (H, W, 3) uint8 arrays
        Frames, all of the camera's size.
    camera : PinholeCamera
        The frames' camera (for the pipeline).
    box3d
        3D-box estimator for the pipeline; None: the shipped one.
    warmup : int
        Untimed frames first (each method).
    threads : int
        onnxruntime intra-op threads of both SSDLite sessions.

    Returns
    -------
    dict
        ``passes`` and ``tiles_px`` (the layout), ``min_score``, ``detector`` (the ModelInfo),
        ``sliced_detect_ms`` / ``whole_frame_detect_ms`` (median) and their ``_p90``,
        ``sliced_over_whole_frame_ratio``, ``per_pass_ms`` (sliced median / passes),
        ``pipeline_median_ms`` (stages and total with the sliced detector), ``boxes_per_frame`` (mean,
        sliced and whole frame at the same threshold).
    """
    from perception.detection.sliced import SHIPPED_SSDLITE, open_ssdlite_loop_detector
    from perception.detection.ssdlite import SSDLITE_SHA256, SsdliteDetector
    from twin.sensors.perception import make_box3d, make_pipeline
    h, w = images[0].shape[:2]
    sliced = open_ssdlite_loop_detector((h, w), threads=threads)
    whole = SsdliteDetector(SHIPPED_SSDLITE, expected_sha256=SSDLITE_SHA256, threads=threads,
                            min_score=sliced.min_score)
    pipe = make_pipeline(camera, detector=sliced, box3d=box3d if box3d is not None else make_box3d())
    for img in images[:warmup]:
        pipe.process(img, 0.0)
        whole.detect(img)
    pipe.reset()
    sliced_ms, whole_ms, n_sliced, n_whole = [], [], [], []
    stage = {k: [] for k in ("detector_ms", "box3d_ms", "ranging_ms", "tracker_ms", "total_ms")}
    for k, img in enumerate(images):
        t0 = time.perf_counter()
        n_sliced.append(len(sliced.detect(img)))
        sliced_ms.append(1e3 * (time.perf_counter() - t0))
        t0 = time.perf_counter()
        n_whole.append(len(whole.detect(img)))
        whole_ms.append(1e3 * (time.perf_counter() - t0))
        res = pipe.process(img, k / 15.0)
        for key, v in res.timings_ms.items():
            stage[key].append(v)
        stage["total_ms"].append(res.total_ms)
    return {
        "passes": sliced.passes, "tiles_px": [list(t) for t in sliced.tiles()], "min_score": sliced.min_score,
        "threads": threads, "detector": sliced.info.as_dict(),
        "sliced_detect_ms": _median(sliced_ms), "sliced_detect_p90_ms": float(np.percentile(sliced_ms, 90)),
        "whole_frame_detect_ms": _median(whole_ms), "whole_frame_detect_p90_ms": float(np.percentile(whole_ms, 90)),
        "sliced_over_whole_frame_ratio": _median(sliced_ms) / _median(whole_ms),
        "per_pass_ms": _median(sliced_ms) / sliced.passes,
        "pipeline_median_ms": {k: _median(v) for k, v in stage.items()},
        "boxes_per_frame": {"sliced": float(np.mean(n_sliced)), "whole_frame": float(np.mean(n_whole))},
    }


def bench_perception(frames: int = 40, imgsz: int | None = None, detector_weights: Path | None = None,
                     box3d_weights: Path | None = None, warmup: int = 3, models=None,
                     coco_ssdlite: bool = False) -> dict:
    """Time every stage on ``frames`` frames; returns the JSON-ready report.

    ``models`` (a :class:`~twin.sensors.models.ModelChoice` or its dict) picks the detector and 3D-box network
    (``--detector``, ``--detector-class``, ``--box3d``); ``detector_weights`` / ``box3d_weights`` are the older
    way to name files. An ultralytics-family detector is also timed on onnxruntime (the backend comparison);
    other families report the pipeline alone. ``coco_ssdlite=True`` adds the ``coco_ssdlite`` block
    (:func:`bench_coco_ssdlite`) on the same frames: the sliced SSDLite against one whole-frame pass, with
    ``over_shipped_onnx_ratio`` / ``over_shipped_ultralytics_ratio`` when the backend comparison ran.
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
    session_run = None
    if info is not None and info.family == "ssd-person":   # raw baseline: the ONNX session on a prepared input
        from perception.detection.ssd_person import letterbox
        blobs = [np.ascontiguousarray((letterbox(img, det.input_hw)[0].astype(np.float32) / 127.5 - 1.0)
                                      .transpose(2, 0, 1)[None]) for img in images]
        session_run = lambda k: det.session.run(None, {"image": blobs[k % len(blobs)]})  # noqa: E731
    pipe = make_pipeline(camera, detector=ultra, box3d=box3d)
    for img in images[:warmup]:
        pipe.process(img, 0.0)
        if onnx is not None:
            onnx.detect(img)
    pipe.reset()
    stage = {k: [] for k in ("detector_ms", "box3d_ms", "ranging_ms", "tracker_ms", "total_ms")}
    raw_ms, onnx_ms, box_diffs, count_mismatch, session_ms = [], [], [], 0, []
    for k, img in enumerate(images):
        res = pipe.process(img, k / 15.0)
        for key, v in res.timings_ms.items():
            stage[key].append(v)
        stage["total_ms"].append(res.total_ms)
        if session_run is not None:
            t0 = time.perf_counter()
            session_run(k)
            session_ms.append(1e3 * (time.perf_counter() - t0))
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
    extra = {}
    if coco_ssdlite:
        block = bench_coco_ssdlite(images, camera, box3d, warmup)
        block["over_shipped_onnx_ratio"] = block["sliced_detect_ms"] / _median(onnx_ms) if onnx_ms else None
        block["over_shipped_ultralytics_ratio"] = block["sliced_detect_ms"] / _median(raw_ms) if raw_ms else None
        extra["coco_ssdlite"] = block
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
        "baseline_onnx_session_ms": _median(session_ms) if session_ms else None,
        "pipeline_over_onnx_session_ratio": medians["total_ms"] / _median(session_ms) if session_ms else None,
        "targets": PERCEPTION_TARGETS,
        "meets_targets": bool(medians["total_ms"] <= PERCEPTION_TARGETS["total_ms"]),
        "machine": {"cpus": os.cpu_count(), "torch_threads": torch.get_num_threads(),
                    "python": platform.python_version(), "torch": torch.__version__,
                    "ultralytics": ultralytics.__version__, "onnxruntime": onnxruntime.__version__},
        **extra,
    }
