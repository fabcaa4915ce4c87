"""Which perception models a camera run uses: the shipped ones, the vendored COCO SSDLite, or the user's files.

A :class:`ModelChoice` is what the command line gives (``--detector PATH|coco-ssdlite``, ``--detector-class
NAME|INDEX``, ``--box3d PATH``): plain data, so a sweep can hand it to worker processes and Ray tasks,
which load the models themselves (:func:`load_models`, cached per process). Every loaded model carries a
:class:`~perception.model_info.ModelInfo` (``.info``); :func:`models_record` is what runs write into
``metrics.json``, ``verdict.json``, ``results.csv`` and the MCAP metadata.

Families (``docs/perception.md``, "Your own weights"): original ultralytics/yolov5 checkpoints, ultralytics
``.pt`` (YOLOv5u, YOLOv8, YOLO11), ONNX exports of either, the vendored COCO SSDLite (sliced over the road),
and for the 3D box the project's own network or a skhadem/3D-BoundingBox checkpoint.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from perception.errors import WeightsError
from perception.model_info import ModelInfo, file_sha256

COCO_SSDLITE = "coco-ssdlite"
"""``--detector`` name of the vendored COCO SSDLite-MobileNetV2, run sliced over the road band."""
FRAME_HW_PX = (360, 640)
"""Frame size (height, width) of the roof camera, px."""


class ModelOptionError(ValueError):
    """A model option that cannot be used: ``option`` is the option's name (``--detector``, …)."""

    def __init__(self, option: str, value, message: str) -> None:
        self.option, self.value = option, value
        super().__init__(f"{option} {value}: {' '.join(str(message).split())}")


@dataclass(frozen=True)
class ModelChoice:
    """The detector and 3D-box network of a camera run.

    Parameters
    ----------
    detector : str, optional
        None: the shipped twin-trained YOLOv5n; :data:`COCO_SSDLITE`; or a weights file (``.pt``/``.onnx``).
    detector_class : str, optional
        Class treated as pedestrian, a name or an index (default: ``person``, or a one-class model's class).
    box3d : str, optional
        None: the shipped 3D-box network; or a weights file (the project's format or 3D-BoundingBox's).
    """

    detector: str | None = None
    detector_class: str | None = None
    box3d: str | None = None

    def __post_init__(self) -> None:
        for name in ("detector", "detector_class", "box3d"):
            v = getattr(self, name)
            if v is not None and not isinstance(v, str):
                object.__setattr__(self, name, str(v))
        if self.detector is not None and self.detector != COCO_SSDLITE:
            object.__setattr__(self, "detector", str(Path(self.detector).expanduser().resolve()))
        if self.box3d is not None:
            object.__setattr__(self, "box3d", str(Path(self.box3d).expanduser().resolve()))

    @property
    def is_default(self) -> bool:
        """Whether this is the shipped detector and 3D-box network with the default class."""
        return self.detector is None and self.detector_class is None and self.box3d is None

    def as_dict(self) -> dict:
        """``detector``, ``detector_class``, ``box3d`` (JSON data; :meth:`from_dict` reads it back)."""
        return {"detector": self.detector, "detector_class": self.detector_class, "box3d": self.box3d}

    @classmethod
    def from_dict(cls, d) -> ModelChoice:
        """The choice :meth:`as_dict` wrote (unknown keys are refused); None or a ModelChoice pass through."""
        if d is None:
            return cls()
        if isinstance(d, ModelChoice):
            return d
        unknown = sorted(set(d) - {"detector", "detector_class", "box3d", "detector_sha256", "box3d_sha256"})
        if unknown:
            raise ValueError(f"models: unknown keys {unknown}; allowed detector, detector_class, box3d")
        return cls(d.get("detector"), d.get("detector_class"), d.get("box3d"))


def _shipped_detector_info(det) -> ModelInfo:
    from twin.sensors.perception import DEFAULT_DETECTOR, DEFAULT_IMGSZ, letterbox_shape
    return ModelInfo("detector", str(DEFAULT_DETECTOR.resolve()), file_sha256(DEFAULT_DETECTOR), "ultralytics",
                     letterbox_shape(FRAME_HW_PX, DEFAULT_IMGSZ), "person", int(getattr(det, "person_index", 0)))


def _load_detector(choice: ModelChoice, frame_hw):
    if choice.detector is None:
        if choice.detector_class is not None and choice.detector_class.strip().lower() not in ("person", "0"):
            raise ModelOptionError("--detector-class", choice.detector_class,
                                   "the shipped detector has the one class 'person' (index 0); give your own "
                                   "--detector to pick another class")
        from twin.sensors.perception import make_detector
        det = make_detector(frame_hw=tuple(frame_hw))
        if getattr(det, "family", None) != "ssd-person":   # a YOLO default: its letterboxed input (416×256)
            det.info = _shipped_detector_info(det)
        return det
    if choice.detector == COCO_SSDLITE:
        if choice.detector_class is not None and choice.detector_class.strip().lower() not in ("person", "1"):
            raise ModelOptionError("--detector-class", choice.detector_class,
                                   "--detector coco-ssdlite is used for its 'person' class (COCO id 1) only")
        from perception.detection.sliced import open_ssdlite_loop_detector
        try:
            from perception.threads import thread_budget
            return open_ssdlite_loop_detector(frame_hw=tuple(frame_hw), threads=thread_budget())
        except WeightsError as err:
            raise ModelOptionError("--detector", choice.detector, str(err)) from None
    from perception.detection.families import open_detector
    cls = choice.detector_class
    try:
        return open_detector(choice.detector, detector_class=cls)
    except WeightsError as err:
        msg = str(err).replace("detector_class", "--detector-class")
        about_class = cls is not None and ("no class" in msg or "--detector-class" in msg)
        raise ModelOptionError("--detector-class" if about_class else "--detector",
                               cls if about_class else choice.detector, msg) from None
    except (TypeError, ValueError) as err:     # a class argument that is neither a name nor an index
        raise ModelOptionError("--detector-class", cls, str(err)) from None


def _load_box3d(choice: ModelChoice):
    if choice.box3d is None:
        from twin.sensors.perception import make_box3d
        return make_box3d()                      # Box3DEstimator.load records its ModelInfo
    from perception.box3d.loading import open_box3d
    try:
        return open_box3d(choice.box3d)
    except WeightsError as err:
        raise ModelOptionError("--box3d", choice.box3d, str(err)) from None


_CACHE: dict = {}


def load_models(choice: ModelChoice | dict | None = None, frame_hw=FRAME_HW_PX, cache: bool = True):
    """``(detector, box3d)`` of ``choice``, each with ``.info``; loaded once per process and file content.

    Raises
    ------
    ModelOptionError
        A file that is missing, empty, corrupt, of no known family or layout, or without the class asked for;
        the message names the option.
    """
    choice = ModelChoice.from_dict(choice)
    key = (choice, tuple(frame_hw), _stamp(choice.detector), _stamp(choice.box3d))
    if cache and key in _CACHE:
        return _CACHE[key]
    models = (_load_detector(choice, frame_hw), _load_box3d(choice))
    if cache:
        _CACHE.clear()            # one set of models per process: sweeps change models only between sweeps
        _CACHE[key] = models
    return models


def as_loaded(models, frame_hw=FRAME_HW_PX):
    """``(detector, box3d)``: ``models`` itself when already loaded (a tuple), else :func:`load_models` of the
    :class:`ModelChoice` (or its dict, or None: the shipped ones) for frames of ``frame_hw``."""
    if isinstance(models, tuple):
        return models
    return load_models(ModelChoice.from_dict(models), frame_hw=frame_hw)


def _stamp(path: str | None):
    """(size, mtime) of a file, so a changed file is loaded again; None for the shipped/named models."""
    if path is None or path == COCO_SSDLITE:
        return None
    try:
        st = Path(path).stat()
        return (st.st_size, st.st_mtime_ns)
    except OSError:
        return None


def info_of(model) -> dict | None:
    """``model.info.as_dict()``, or None for a model without a :class:`ModelInfo` (a test double)."""
    info = getattr(model, "info", None)
    return info.as_dict() if isinstance(info, ModelInfo) else None


def models_record(detector, box3d) -> dict:
    """``{"detector": {...}, "box3d": {...}}``: path, sha256, family, input size and class of each model."""
    return {"detector": info_of(detector), "box3d": info_of(box3d)}


def models_metadata(pipeline) -> str:
    """The ``models`` key of a camera run's MCAP metadata (``twin.run``): :func:`models_record` as JSON text."""
    import json
    return json.dumps(models_record(pipeline.detector, pipeline.box3d), sort_keys=True)


__all__ = ["models_metadata", "COCO_SSDLITE", "ModelChoice", "ModelOptionError", "load_models", "as_loaded", "models_record", "info_of"]
