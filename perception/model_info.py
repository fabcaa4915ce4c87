"""What a run records about the model files it used: path, sha256, family, input size and class (pure).

Every detector and 3D-box estimator that the loaders of :mod:`perception.detection.families` and
:mod:`perception.box3d.loading` return carries one :class:`ModelInfo` as its ``info`` attribute. The twin
writes :meth:`ModelInfo.as_dict` into ``metrics.json``, ``verdict.json``, ``results.csv`` and the MCAP
metadata, and a sweep's identity includes it, so a resume with other weights is refused.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass

DETECTOR_FAMILIES = ("yolov5-repo", "ultralytics", "onnx-yolov5", "onnx-ultralytics", "coco-ssdlite", "ssd-person")
"""Detector families:

* ``yolov5-repo`` — a checkpoint of the original ultralytics/yolov5 repository (releases 6.x–7.0: a pickled
  ``models.yolo.Model`` under the key ``model``), anchor-based;
* ``ultralytics`` — an ``ultralytics`` ``.pt`` (YOLOv5u, YOLOv8, YOLO11; the shipped twin detector too);
* ``onnx-yolov5`` — an ONNX export with the YOLOv5 repository's output ``[1, N, 5 + nc]``;
* ``onnx-ultralytics`` — an ONNX export with the ``ultralytics`` output ``[1, 4 + nc, N]``;
* ``coco-ssdlite`` — the vendored COCO SSDLite-MobileNetV2 (TensorFlow Object Detection API), sliced.
* ``ssd-person`` — the shipped SSDLite person detector: the COCO SSDLite fine-tuned on twin renders and real
  video frames (:mod:`perception.detection.ssd_person`), one whole-frame pass.
"""
BOX3D_FAMILIES = ("twin-box3d", "3d-boundingbox")
"""3D-box families: the project's own network (``mkz-box3d/1``) and skhadem/3D-BoundingBox's VGG19-bn layout."""


def file_sha256(path) -> str:
    """Hex sha256 of a file's bytes (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass(frozen=True)
class ModelInfo:
    """A model file as a run records it.

    Attributes
    ----------
    role : {"detector", "box3d"}
    path : str
        Absolute path of the file.
    sha256 : str
        Hex sha256 of the file's bytes.
    family : str
        One of :data:`DETECTOR_FAMILIES` or :data:`BOX3D_FAMILIES`.
    input_hw_px : (int, int)
        Network input (height, width), px.
    class_name : str
        The class treated as pedestrian (detector) or estimated (3D box).
    class_index : int
        Its index among the model's classes (-1 where the model has no class list).
    """

    role: str
    path: str
    sha256: str
    family: str
    input_hw_px: tuple
    class_name: str
    class_index: int

    def __post_init__(self) -> None:
        if self.role not in ("detector", "box3d"):
            raise ValueError(f"role={self.role!r}: allowed 'detector' or 'box3d'")
        families = DETECTOR_FAMILIES if self.role == "detector" else BOX3D_FAMILIES
        if self.family not in families:
            raise ValueError(f"family={self.family!r}: allowed {list(families)} for a {self.role}")
        hw = tuple(int(v) for v in self.input_hw_px)
        if len(hw) != 2 or min(hw) < 1:
            raise ValueError(f"input_hw_px={self.input_hw_px!r}: expected (height, width), each >= 1 px")
        object.__setattr__(self, "input_hw_px", hw)
        object.__setattr__(self, "class_index", int(self.class_index))

    def as_dict(self) -> dict:
        """JSON-ready: ``path``, ``sha256``, ``family``, ``input_hw_px`` ([h, w]), ``class``, ``class_index``."""
        return {"path": self.path, "sha256": self.sha256, "family": self.family,
                "input_hw_px": list(self.input_hw_px), "class": self.class_name, "class_index": self.class_index}

    def as_columns(self) -> dict:
        """Flat ``results.csv`` columns, prefixed with the role (``detector_path``, ``detector_sha256``, …)."""
        r = self.role
        return {f"{r}_path": self.path, f"{r}_sha256": self.sha256, f"{r}_family": self.family,
                f"{r}_input_hw_px": f"{self.input_hw_px[0]}x{self.input_hw_px[1]}", f"{r}_class": self.class_name}


__all__ = ["DETECTOR_FAMILIES", "BOX3D_FAMILIES", "ModelInfo", "file_sha256"]
