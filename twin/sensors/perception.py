"""Building the camera perception pipeline for the twin: shipped weights, backends, ONNX export cache.

The pipeline itself (``perception.pipeline``) is pure; this module only finds files and picks the
backend. Shipped weights live in ``assets/weights`` (model cards in its README).
"""
from __future__ import annotations

import hashlib
from pathlib import Path

from perception.camera_model import PinholeCamera
from perception.offline import cache_dir
from perception.pipeline import PerceptionPipeline
from perception.tracking import TrackerConfig
from twin.scene.compose import ASSETS_DIR

WEIGHTS_DIR = ASSETS_DIR / "weights"
DEFAULT_DETECTOR = WEIGHTS_DIR / "yolov5n_person.pt"
"""Shipped YOLOv5n person detector (ultralytics checkpoint)."""
DEFAULT_BOX3D = WEIGHTS_DIR / "box3d_person.pt"
"""Shipped 3D-box network (dimensions + MultiBin orientation)."""
DEFAULT_IMGSZ = 416
"""Detector input size (long side), px: the size the shipped detector was trained at."""
BACKENDS = ("ultralytics", "onnx")


def onnx_for(pt_path: Path, imgsz: int) -> Path:
    """An ONNX export of an ultralytics ``.pt`` at ``imgsz``, cached by the file's hash."""
    from perception.detector import export_onnx
    pt_path = Path(pt_path)
    digest = hashlib.sha256(pt_path.read_bytes()).hexdigest()[:16]
    out = cache_dir() / "onnx" / f"{pt_path.stem}-{digest}-{imgsz}.onnx"
    if not out.is_file():
        out.parent.mkdir(parents=True, exist_ok=True)
        export_onnx(pt_path, out, imgsz)
    return out


def make_detector(weights: Path | None = None, backend: str = "ultralytics", imgsz: int = DEFAULT_IMGSZ,
                  conf: float = 0.25, iou: float = 0.45):
    """The person detector: ``weights`` (``.pt`` or ``.onnx``; default the shipped one) on ``backend``.

    ``backend="onnx"`` with a ``.pt`` file exports it to ONNX first (cached).
    """
    from perception.detector import load_detector
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}: allowed {list(BACKENDS)}")
    path = Path(weights) if weights is not None else DEFAULT_DETECTOR
    if backend == "onnx" and path.suffix == ".pt":
        load_detector(path, imgsz=imgsz, conf=conf, iou=iou)  # a clear WeightsError before exporting
        path = onnx_for(path, imgsz)
    if backend == "ultralytics" and path.suffix == ".onnx":
        raise ValueError(f"weights={path}: an .onnx file needs backend 'onnx'")
    return load_detector(path, imgsz=imgsz, conf=conf, iou=iou)


def make_box3d(weights: Path | None = None):
    """The 3D-box estimator from ``weights`` (default the shipped one)."""
    from perception.box3d import Box3DEstimator
    return Box3DEstimator.load(Path(weights) if weights is not None else DEFAULT_BOX3D)


def make_pipeline(camera: PinholeCamera, detector=None, box3d=None, tracker: bool = True,
                  tracker_config: TrackerConfig | None = None) -> PerceptionPipeline:
    """A :class:`PerceptionPipeline` with the shipped models unless others are given."""
    detector = detector if detector is not None else make_detector()
    box3d = box3d if box3d is not None else make_box3d()
    cfg = (tracker_config or TrackerConfig()) if tracker else None
    return PerceptionPipeline(detector=detector, camera=camera, box3d=box3d, tracker_config=cfg)
