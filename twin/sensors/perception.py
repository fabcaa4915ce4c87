"""Building the camera perception pipeline for the twin: shipped weights, backends, ONNX export cache.

The pipeline itself (``perception.pipeline``) is pure; this module only finds files and picks the
backend. Shipped weights live in ``assets/weights`` (model cards in its README).
"""
from __future__ import annotations

import hashlib
import math
from pathlib import Path

from perception.camera_model import PinholeCamera
from perception.offline import cache_dir
from perception.pipeline import PerceptionPipeline
from perception.tracking.tracker import TrackerConfig
from twin.scene.compose import ASSETS_DIR

WEIGHTS_DIR = ASSETS_DIR / "weights"
DEFAULT_DETECTOR = WEIGHTS_DIR / "ssdlite_person.onnx"
"""Shipped person detector: the COCO SSDLite fine-tuned on twin renders and real video
(:mod:`perception.detection.ssd_person`; model card in ``assets/weights/README.md``)."""
PREVIOUS_DETECTOR = WEIGHTS_DIR / "yolov5n_person.pt"
"""The YOLOv5n person detector trained on twin renders only (the default before the SSDLite; still shipped,
``--detector assets/weights/yolov5n_person.pt``)."""
DEFAULT_BOX3D = WEIGHTS_DIR / "box3d_person.pt"
"""Shipped 3D-box network (dimensions + MultiBin orientation)."""
DEFAULT_IMGSZ = 416
"""YOLO detectors' input size (long side), px: the size the previous release's YOLOv5n was trained at (the
shipped SSDLite person detector has its own fixed 352 × 640 input)."""
HIDDEN_MARGIN_FRAC = 0.08
"""A box whose bottom edge comes within this share of its height of the car's own body is cut by it
(``PerceptionPipeline.hidden_margin_frac``): the SSDLite's box of a pedestrian whose legs the hood hides ends a few
pixels above the hood's edge."""
BACKENDS = ("auto", "ultralytics", "onnx")
"""Detector runtimes: ``auto`` picks ultralytics for ``.pt`` and onnxruntime for ``.onnx``."""


def letterbox_shape(frame_hw: tuple[int, int], imgsz: int, stride: int = 32) -> tuple[int, int]:
    """Network input (h, w) that ultralytics' predict uses for frames of ``frame_hw`` at ``imgsz``.

    The long side is scaled to ``imgsz`` and the short side padded up to a multiple of ``stride``
    (640×360 at 416 → 256×416), so an ONNX export of that shape sees exactly the same input.
    """
    h, w = frame_hw
    r = imgsz / max(h, w)
    hh, ww = round(h * r), round(w * r)
    return (math.ceil(hh / stride) * stride, math.ceil(ww / stride) * stride)


def onnx_for(pt_path: Path, shape_hw: tuple[int, int]) -> Path:
    """An ONNX export of an ultralytics ``.pt`` with input ``shape_hw``, cached by the file's hash."""
    from perception.detection.detector import export_onnx
    pt_path = Path(pt_path)
    digest = hashlib.sha256(pt_path.read_bytes()).hexdigest()[:16]
    out = cache_dir() / "onnx" / f"{pt_path.stem}-{digest}-{shape_hw[0]}x{shape_hw[1]}.onnx"
    if not out.is_file():
        out.parent.mkdir(parents=True, exist_ok=True)
        export_onnx(pt_path, out, imgsz=tuple(shape_hw))
    return out


def make_detector(weights: Path | None = None, backend: str = "auto", imgsz: int = DEFAULT_IMGSZ,
                  conf: float = 0.25, iou: float = 0.45, frame_hw: tuple[int, int] = (360, 640)):
    """The person detector: ``weights`` (``.pt`` or ``.onnx``; default the shipped one) on ``backend``.

    ``backend="onnx"`` with a ``.pt`` file exports it to ONNX first (cached), with the fixed input shape
    that ultralytics' predict would use for frames of ``frame_hw`` (so both backends see the same input).
    """
    from perception.detection.detector import load_detector
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}: allowed {list(BACKENDS)}")
    path = Path(weights) if weights is not None else DEFAULT_DETECTOR
    if path.suffix.lower() == ".onnx":
        from perception.detection.ssd_person import SsdPersonDetector, is_ssd_person_onnx
        if path.is_file() and is_ssd_person_onnx(path):
            return SsdPersonDetector(path, conf=conf, iou=iou)
    if backend == "auto":
        backend = "onnx" if path.suffix.lower() == ".onnx" else "ultralytics"
    if backend == "onnx" and path.suffix == ".pt":
        load_detector(path, imgsz=imgsz, conf=conf, iou=iou)  # a clear WeightsError before exporting
        path = onnx_for(path, letterbox_shape(frame_hw, imgsz))
        return load_detector(path, conf=conf, iou=iou)
    if backend == "ultralytics" and path.suffix == ".onnx":
        raise ValueError(f"weights={path}: an .onnx file needs backend 'onnx'")
    return load_detector(path, imgsz=imgsz, conf=conf, iou=iou)


def make_box3d(weights: Path | None = None):
    """The 3D-box estimator from ``weights`` (default the shipped one)."""
    from perception.box3d.estimator import Box3DEstimator
    return Box3DEstimator.load(Path(weights) if weights is not None else DEFAULT_BOX3D)


def make_pipeline(camera: PinholeCamera, detector=None, box3d=None, tracker: bool = True,
                  tracker_config: TrackerConfig | None = None, self_mask=None) -> PerceptionPipeline:
    """A :class:`PerceptionPipeline` with the shipped models unless others are given."""
    detector = detector if detector is not None else make_detector()
    box3d = box3d if box3d is not None else make_box3d()
    cfg = (tracker_config or TrackerConfig()) if tracker else None
    return PerceptionPipeline(detector=detector, camera=camera, box3d=box3d, tracker_config=cfg, self_mask=self_mask,
                              hidden_margin_frac=HIDDEN_MARGIN_FRAC if self_mask is not None else 0.0)
