"""2D person detectors: ``ultralytics`` PyTorch weights or ONNX models run by onnxruntime.

* :class:`UltralyticsDetector` — ``ultralytics.YOLO(weights).predict`` (``.pt``; it can also run ``.onnx``).
* :class:`OnnxDetector` — onnxruntime on the CPU with this package's own letterbox, decode and NMS
  (:mod:`perception.detection.yolo_decode`); reads both the ``ultralytics`` export ``[1, 4 + nc, N]`` and the original
  YOLOv5 repository's export ``[1, N, 5 + nc]``.
* :func:`load_detector` — picks one by the file's suffix; every unreadable / unsuitable file raises
  :class:`~perception.errors.WeightsError`.
* :func:`export_onnx` — an ``ultralytics`` ``.pt`` → a fixed-shape ONNX file.

Images are ``(H, W, 3)`` uint8 **RGB**; boxes are original-image pixels (x right, y down).
Only one class is reported: "person" by default, or the class ``detector_class`` names (:func:`resolve_class`).
Every detector carries a :class:`~perception.model_info.ModelInfo` as ``info`` (file, sha256, family, input
size, class). :func:`perception.detection.families.open_detector` opens any supported weights family.
"""
from __future__ import annotations

import abc
import ast
import inspect
import math
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from perception.errors import WeightsError
from perception.model_info import ModelInfo, file_sha256
from perception.threads import thread_budget
from perception.detection.yolo_decode import (LAYOUT_YOLOV5, _check_image, decode, detect_layout, letterbox, nms,
                                    scale_boxes_back)

PERSON = "person"
COCO_PERSON_INDEX = 0
"""Index of "person" among the 80 COCO classes."""
DEFAULT_IMGSZ = 416
BACKENDS = ("auto", "ultralytics", "onnxruntime")
_SUFFIX_BACKEND = {".pt": "ultralytics", ".onnx": "onnxruntime"}


@dataclass(frozen=True)
class Box2D:
    """An axis-aligned image box with its detection score.

    Parameters
    ----------
    x_min_px, y_min_px, x_max_px, y_max_px : float
        Corners, pixels (x right, y down); ``x_min <= x_max``, ``y_min <= y_max``.
    score : float
        Detection confidence in [0, 1].
    """

    x_min_px: float
    y_min_px: float
    x_max_px: float
    y_max_px: float
    score: float

    def __post_init__(self) -> None:
        for name in ("x_min_px", "y_min_px", "x_max_px", "y_max_px", "score"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(v):
                raise ValueError(f"{name}={v!r}: expected a finite number")
            object.__setattr__(self, name, float(v))
        if self.x_max_px < self.x_min_px:
            raise ValueError(f"x_max_px={self.x_max_px} < x_min_px={self.x_min_px}: need x_min_px <= x_max_px")
        if self.y_max_px < self.y_min_px:
            raise ValueError(f"y_max_px={self.y_max_px} < y_min_px={self.y_min_px}: need y_min_px <= y_max_px")
        if not (0.0 <= self.score <= 1.0):
            raise ValueError(f"score={self.score}: allowed range [0, 1]")

    @property
    def xyxy(self) -> np.ndarray:
        """``[x_min, y_min, x_max, y_max]`` as a float64 array."""
        return np.array([self.x_min_px, self.y_min_px, self.x_max_px, self.y_max_px], dtype=np.float64)

    @property
    def width_px(self) -> float:
        """``x_max - x_min``."""
        return self.x_max_px - self.x_min_px

    @property
    def height_px(self) -> float:
        """``y_max - y_min``."""
        return self.y_max_px - self.y_min_px

    @property
    def area_px2(self) -> float:
        """Width × height, px²."""
        return self.width_px * self.height_px

    def iou(self, other: Box2D) -> float:
        """Intersection over union with ``other`` (0 when both are empty)."""
        if not isinstance(other, Box2D):
            raise TypeError(f"other: expected a Box2D, got {type(other).__name__}")
        iw = max(0.0, min(self.x_max_px, other.x_max_px) - max(self.x_min_px, other.x_min_px))
        ih = max(0.0, min(self.y_max_px, other.y_max_px) - max(self.y_min_px, other.y_min_px))
        inter = iw * ih
        union = self.area_px2 + other.area_px2 - inter
        return inter / union if union > 0 else 0.0


def _boxes(xyxy: np.ndarray, scores: np.ndarray) -> list[Box2D]:
    return [Box2D(float(b[0]), float(b[1]), float(b[2]), float(b[3]), float(min(max(s, 0.0), 1.0)))
            for b, s in zip(np.asarray(xyxy, dtype=np.float64).reshape(-1, 4), np.asarray(scores).reshape(-1))]


def _check_unit(name: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not 0.0 <= v <= 1.0:
        raise ValueError(f"{name}={v!r}: allowed range [0, 1]")
    return float(v)


def _check_int(name: str, v, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
        raise ValueError(f"{name}={v!r}: allowed integer range [{lo}, {hi}]")
    return int(v)


def _check_imgsz(v) -> int | tuple[int, int]:
    """An int side or an (h, w) pair, each a multiple of 32 in [32, 4096]."""
    if isinstance(v, (tuple, list)):
        if len(v) != 2:
            raise ValueError(f"imgsz={v!r}: expected an int or a (height, width) pair")
        hw = tuple(_check_int("imgsz", s, 32, 4096) for s in v)
        sides = hw
    else:
        hw = sides = _check_int("imgsz", v, 32, 4096)
        sides = (hw,)
    if any(s % 32 for s in sides):
        raise ValueError(f"imgsz={v!r}: must be a multiple of 32 (the network's largest stride)")
    return hw


def _weights_path(path) -> Path:
    """``path`` (str or os.PathLike, else TypeError) made absolute, ``~`` expanded and links resolved."""
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"weights path: expected str or os.PathLike, got {type(path).__name__}")
    return Path(path).expanduser().resolve()


def _weights_file(path, suffixes: tuple[str, ...]) -> Path:
    """The absolute path of an existing, non-empty weights file with an allowed suffix, or WeightsError.

    The suffix is checked first (a wrong suffix is named even when the file is also missing), then
    :func:`existing_file`'s checks.
    """
    p = _weights_path(path)
    if p.suffix.lower() not in suffixes:
        raise WeightsError(f"{p}: unknown weights suffix {p.suffix!r}; allowed {list(suffixes)}")
    return existing_file(p)


def existing_file(path) -> Path:
    """The absolute path of an existing, non-empty regular file (any suffix), or WeightsError."""
    p = _weights_path(path)
    if not p.exists():
        raise WeightsError(f"{p}: weights file does not exist")
    if not p.is_file():
        raise WeightsError(f"{p}: not a regular file")
    if p.stat().st_size == 0:
        raise WeightsError(f"{p}: weights file is empty")
    return p


def _check_torch_file(p: Path) -> None:
    """Cheap structural check of a ``.pt`` before torch unpickles it (no torch import).

    Since torch 1.6 ``torch.save`` writes a zip archive holding ``<name>/data.pkl``; older files are a bare
    pickle (first byte 0x80). Anything else — random bytes, text, a truncated or damaged archive — is
    refused here with a clear message instead of a pickle/zip error from deep inside torch.
    """
    with open(p, "rb") as f:
        head = f.read(4)
    if head[:1] == b"\x80":
        return  # legacy pickle: torch will tell
    if head[:2] != b"PK":
        raise WeightsError(f"{p}: not a PyTorch checkpoint — neither a zip archive nor a pickle "
                           f"(first bytes {head!r}); the file is corrupt or of another format")
    try:
        with zipfile.ZipFile(p) as z:
            members = z.namelist()
            bad = z.testzip()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError) as e:
        raise WeightsError(f"{p}: damaged or truncated PyTorch checkpoint ({type(e).__name__}: {e})") from e
    if bad is not None:
        raise WeightsError(f"{p}: damaged PyTorch checkpoint (CRC error in member {bad!r})")
    if not any(m == "data.pkl" or m.endswith("/data.pkl") for m in members):
        raise WeightsError(f"{p}: a zip archive but not a PyTorch checkpoint (no data.pkl)")


def _short_names(names) -> str:
    s = repr(names)
    return s if len(s) <= 300 else f"{s[:300]}… ({len(names)} classes)"


def person_index_from_names(names, source) -> int:
    """Index whose class name is "person" (case and surrounding blanks ignored), or WeightsError.

    Parameters
    ----------
    names : dict[int, str] or list[str]
        Class names, as ``ultralytics`` and the YOLOv5 export keep them.
    source : str or Path
        The file they come from (for the message).
    """
    items = names.items() if isinstance(names, dict) else enumerate(names)
    hits = [int(k) for k, v in items if str(v).strip().lower() == PERSON]
    if not hits:
        raise WeightsError(f"{source}: not a person detector — its classes {_short_names(names)} have no 'person'")
    return min(hits)


def _names_dict(names) -> dict[int, str] | None:
    if names is None:
        return None
    items = names.items() if isinstance(names, dict) else enumerate(names)
    return {int(k): str(v) for k, v in items}


def _parse_class_arg(detector_class):
    """``None``, an int index, or a str: digits → index, else a name (stripped)."""
    if detector_class is None:
        return None
    if isinstance(detector_class, bool) or not isinstance(detector_class, (int, np.integer, str)):
        raise TypeError(f"detector_class={detector_class!r}: expected a class name (str) or index (int)")
    if isinstance(detector_class, str):
        text = detector_class.strip()
        if not text:
            raise ValueError(f"detector_class={detector_class!r}: empty class name")
        return int(text) if text.isdigit() else text
    return int(detector_class)


def resolve_class(names, nc: int, detector_class=None, source="model") -> tuple[int, str]:
    """The class a detector reports (the pedestrian class): ``(index, name)``.

    Parameters
    ----------
    names : dict[int, str] or list[str] or None
        The file's class names (``ultralytics`` metadata, ``model.names``, ONNX ``names`` metadata);
        None where the file has none.
    nc : int
        Number of classes of the network's output.
    detector_class : str or int, optional
        A class name (case and surrounding blanks ignored) or an index (an int, or a str of digits).
        Default: the class named "person"; else, for a one-class model, its single class; else, for a
        model without names and 80 outputs, COCO index 0 ("person").
    source : str or Path
        The file (for the messages).

    Returns
    -------
    index : int
        In ``[0, nc - 1]``.
    name : str
        Its name in the file; without names, "person" for COCO index 0 of an 80-class model, else the
        index as a string (as ``ultralytics`` names unnamed classes).

    Raises
    ------
    WeightsError
        No such class (the message lists the file's classes, shortened, or the allowed index range), or no
        default class (names without "person" and more than one class; no names and ``nc`` not 1 or 80).
    TypeError, ValueError
        ``detector_class`` is neither a name nor an index.
    """
    nmap = _names_dict(names)
    want = _parse_class_arg(detector_class)

    def unnamed(i: int) -> str:
        if nmap is not None and i in nmap:
            return nmap[i]
        return PERSON if (nmap is None and nc == 80 and i == COCO_PERSON_INDEX) else str(i)

    if want is None:
        if nmap is not None:
            hits = [k for k, v in nmap.items() if v.strip().lower() == PERSON]
            if hits:
                return min(hits), nmap[min(hits)]
            if nc == 1:
                return 0, unnamed(0)
            raise WeightsError(f"{source}: not a person detector — its classes {_short_names(nmap)} have no "
                               "'person'; choose the pedestrian class with detector_class (a name or an index)")
        if nc in (1, 80):
            return 0, unnamed(0)
        raise WeightsError(f"{source}: no class names and nc={nc} (not 1 or the 80 COCO classes); "
                           f"choose the pedestrian class with detector_class (an index in [0, {nc - 1}])")
    if isinstance(want, int):
        if not 0 <= want < nc:
            raise WeightsError(f"{source}: no class index {want}; the model has {nc} classes, allowed indices "
                               f"[0, {nc - 1}]" + (f": {_short_names(nmap)}" if nmap else ""))
        return want, unnamed(want)
    if nmap is None:
        raise WeightsError(f"{source}: has no class names, so detector_class={want!r} cannot be looked up; "
                           f"give an index in [0, {nc - 1}]")
    hits = [k for k, v in nmap.items() if v.strip().lower() == want.lower()]
    if not hits:
        raise WeightsError(f"{source}: no class named {want!r}; its classes are {_short_names(nmap)}")
    return min(hits), nmap[min(hits)]


def make_info(path, family: str, input_hw_px, class_name: str, class_index: int) -> ModelInfo:
    """The :class:`ModelInfo` of a detector file (role "detector"; sha256 of the file's bytes)."""
    p = Path(path).resolve()
    return ModelInfo(role="detector", path=str(p), sha256=file_sha256(p), family=family,
                     input_hw_px=tuple(input_hw_px), class_name=str(class_name), class_index=int(class_index))


def _square(imgsz) -> tuple[int, int]:
    return (imgsz, imgsz) if isinstance(imgsz, int) else tuple(imgsz)


class PersonDetector(abc.ABC):
    """A 2D person detector.

    Attributes
    ----------
    name : str
        Backend and file, for logs.
    imgsz : int or (int, int)
        Network input size: an int is the (long) side of a square, a pair is ``(height, width)``.
    conf : float
        Score threshold in [0, 1]; boxes need a score strictly above it.
    iou : float
        NMS IoU threshold in [0, 1].
    max_det : int
        At most this many boxes per image.
    info : ModelInfo
        The weights file as a run records it (set by each backend's constructor).
    """

    name: str
    imgsz: int | tuple[int, int]
    conf: float
    iou: float
    max_det: int

    def __init__(self, name: str, imgsz, conf: float, iou: float, max_det: int) -> None:
        self.name = str(name)
        self.imgsz = imgsz
        self.conf = _check_unit("conf", conf)
        self.iou = _check_unit("iou", iou)
        self.max_det = _check_int("max_det", max_det, 1, 100000)

    def detect(self, rgb: np.ndarray) -> list[Box2D]:
        """Person boxes in ``rgb``.

        Parameters
        ----------
        rgb : (H, W, 3) uint8 array
            RGB image.

        Returns
        -------
        list of Box2D
            Original-image pixels, clipped to the image, highest score first.
        """
        _check_image(rgb)
        return sorted(self._detect(rgb), key=lambda b: -b.score)

    @abc.abstractmethod
    def _detect(self, rgb: np.ndarray) -> list[Box2D]:
        """Backend work on a validated image."""

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(name={self.name!r}, imgsz={self.imgsz!r}, conf={self.conf}, "
                f"iou={self.iou}, max_det={self.max_det})")


class UltralyticsDetector(PersonDetector):
    """``ultralytics.YOLO(weights).predict`` restricted to one class (by default "person").

    Parameters
    ----------
    weights_path : str or Path
        An ``ultralytics`` detection checkpoint (``.pt``), or an ONNX file ``ultralytics`` exported.
    imgsz : int or None
        Long side of the network input, a multiple of 32 in [32, 4096]; ``predict`` letterboxes "rect"
        (smallest stride-multiple padding) for ``.pt`` weights and to the fixed shape for ONNX. None: the
        size the checkpoint was trained at (its ``train_args["imgsz"]``, when an int) else 416.
    conf, iou : float
        Score and NMS thresholds in [0, 1].
    device : str
        Torch device, e.g. ``"cpu"``, ``"cuda:0"``.
    max_det : int
        At most this many boxes per image.
    detector_class : str or int, optional
        The class to report (name or index, :func:`resolve_class`); default "person", or the single class
        of a one-class model.

    Attributes
    ----------
    person_index : int
        Index of the reported class (kept under this name for the callers that predate ``detector_class``).
    class_name : str
        Its name.
    train_imgsz : int or None
        ``train_args["imgsz"]`` of the checkpoint, where it has one.

    Raises
    ------
    WeightsError
        Missing, empty, corrupt or non-detection file, or no such class (without ``detector_class``: no
        "person" class and more than one class).
    """

    def __init__(self, weights_path, imgsz: int | None = DEFAULT_IMGSZ, conf: float = 0.25, iou: float = 0.45,
                 device: str = "cpu", max_det: int = 300, detector_class=None) -> None:
        path = _weights_file(weights_path, (".pt", ".onnx"))
        if isinstance(imgsz, (tuple, list)):
            raise TypeError(f"imgsz={imgsz!r}: UltralyticsDetector takes one int (the long side)")
        want_train_size = imgsz is None
        imgsz = DEFAULT_IMGSZ if imgsz is None else _check_imgsz(imgsz)
        _parse_class_arg(detector_class)  # argument errors before the file is read
        if not isinstance(device, str) or not device:
            raise ValueError(f"device={device!r}: expected a torch device string such as 'cpu' or 'cuda:0'")
        super().__init__(f"ultralytics:{path.name}", imgsz, conf, iou, max_det)
        self.path = path
        self.device = device
        if path.suffix.lower() == ".pt":
            _check_torch_file(path)
        from perception.offline import configure_ultralytics
        configure_ultralytics()
        from ultralytics import YOLO
        try:
            self.model = YOLO(str(path), task="detect")
            names = self.model.names
            task = getattr(self.model, "task", "detect")
        except Exception as e:  # torch / pickle / zip / protobuf errors of a bad file
            raise WeightsError(f"{path}: cannot load as ultralytics weights ({type(e).__name__}: {e})") from e
        if task != "detect":
            raise WeightsError(f"{path}: an ultralytics {task!r} model, not a detection model")
        if not names:
            raise WeightsError(f"{path}: the model carries no class names")
        self.names = dict(names)
        self.person_index, self.class_name = resolve_class(self.names, len(self.names), detector_class, path)
        train_args = (getattr(self.model, "ckpt", None) or {}).get("train_args") or {}
        size = train_args.get("imgsz") if isinstance(train_args, dict) else None
        self.train_imgsz = size if isinstance(size, int) and not isinstance(size, bool) and 32 <= size <= 4096 \
            and size % 32 == 0 else None
        if want_train_size and self.train_imgsz is not None:
            self.imgsz = self.train_imgsz
        if path.suffix.lower() == ".onnx":
            family, input_hw = "onnx-ultralytics", _onnx_input_hw(path) or _square(self.imgsz)
        else:
            family, input_hw = "ultralytics", _square(self.imgsz)
        self.info = make_info(path, family, input_hw, self.class_name, self.person_index)

    def _detect(self, rgb: np.ndarray) -> list[Box2D]:
        bgr = np.ascontiguousarray(rgb[..., ::-1])  # ultralytics reads numpy arrays as OpenCV BGR
        res = self.model.predict(bgr, imgsz=self.imgsz, conf=self.conf, iou=self.iou, classes=[self.person_index],
                                 device=self.device, max_det=self.max_det, verbose=False)
        boxes = res[0].boxes
        if boxes is None or len(boxes) == 0:
            return []
        return _boxes(boxes.xyxy.detach().cpu().numpy(), boxes.conf.detach().cpu().numpy())


def _onnx_input_hw(path: Path) -> tuple[int, int] | None:
    """Fixed (height, width) of an ONNX model's first input, or None when dynamic / unreadable."""
    try:
        import onnxruntime as ort
        opts = ort.SessionOptions()
        opts.log_severity_level = 3
        shape = ort.InferenceSession(str(path), sess_options=opts,
                                     providers=["CPUExecutionProvider"]).get_inputs()[0].shape
    except Exception:  # ultralytics loaded it already; this is only for the record
        return None
    if len(shape) == 4 and all(isinstance(v, int) and v > 0 for v in shape[2:]):
        return int(shape[2]), int(shape[3])
    return None


def _parse_names(text: str, path: Path):
    try:
        names = ast.literal_eval(text)
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError) as e:
        raise WeightsError(f"{path}: metadata 'names' is not a Python literal ({e}): {text[:200]!r}") from e
    if isinstance(names, (list, tuple)):
        names = dict(enumerate(names))
    if not isinstance(names, dict) or not names or not all(isinstance(k, int) for k in names):
        raise WeightsError(f"{path}: metadata 'names' must be a non-empty {{index: name}} dict or list, "
                           f"got {text[:200]!r}")
    return names


class OnnxDetector(PersonDetector):
    """An exported YOLO detector run by onnxruntime on the CPU.

    Parameters
    ----------
    onnx_path : str or Path
        ONNX file: input ``[1, 3, H, W]`` float (RGB, 0..1), first output in either layout of
        :mod:`perception.detection.yolo_decode`.
    imgsz : int or (height, width), optional
        Network input size. A fixed-shape model uses its own (``imgsz``, if given, must equal it); a model
        with dynamic height/width uses ``imgsz`` (default 416, a multiple of 32) and "rect" letterboxing
        (smallest stride-multiple padding), as ``ultralytics`` does with PyTorch weights.
    conf, iou : float
        Score and NMS thresholds in [0, 1].
    person_index : int, optional
        Index of the person class. Default: from the metadata ``names`` (both the ``ultralytics`` and the
        YOLOv5-repository export write it); without names, 0 for one class or for the 80 COCO classes.
        When given it wins over the names.
    threads : int, optional
        onnxruntime intra-op threads (default: the process's budget, :func:`perception.threads.thread_budget`).
    max_det : int
        At most this many boxes per image.
    detector_class : str or int, optional
        The class to report, by name or index (:func:`resolve_class`); the generalisation of
        ``person_index`` (give one of the two). Default rule: "person", else a one-class model's class,
        else COCO index 0 for an unnamed 80-class model.

    Attributes
    ----------
    person_index : int
        Index of the reported class (whatever its name).
    class_name : str
        Its name (the index as a string where the file has no names; "person" for an unnamed COCO model).
    layout : str
        :data:`~perception.detection.yolo_decode.LAYOUT_YOLOV5` or ``LAYOUT_ULTRALYTICS``.
    family : str
        ``"onnx-yolov5"`` or ``"onnx-ultralytics"`` (by the layout).

    Raises
    ------
    WeightsError
        Missing, empty or corrupt file; an input or output that is not a YOLO detector's; names without
        "person"; an unknown class count with no ``person_index``; an end-to-end (NMS-inside) export.

    Notes
    -----
    One inference on a grey image runs at construction: it settles the output layout and proves the model
    runs. The thread pool does not spin between runs (``session.intra_op.allow_spinning = 0``), so the
    cores are free for whatever runs between detections.
    """

    def __init__(self, onnx_path, imgsz=None, conf: float = 0.25, iou: float = 0.45, person_index: int | None = None,
                 threads: int | None = None, max_det: int = 300, detector_class=None) -> None:
        if person_index is not None and detector_class is not None:
            raise ValueError(f"person_index={person_index!r} and detector_class={detector_class!r}: give one")
        _parse_class_arg(detector_class)
        path = _weights_file(onnx_path, (".onnx",))
        threads = thread_budget() if threads is None else _check_int("threads", threads, 1, 1024)
        if imgsz is not None:
            imgsz = _check_imgsz(imgsz)
        super().__init__(f"onnxruntime:{path.name}", DEFAULT_IMGSZ if imgsz is None else imgsz, conf, iou, max_det)
        self.path = path
        import onnxruntime as ort
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        # no busy-waiting after a run: the pipeline runs torch (the 3D-box net) right after the detector,
        # and spinning pool threads would take its cores
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # InvalidProtobuf, Fail, InvalidGraph, ...
            raise WeightsError(f"{path}: cannot load as an ONNX model ({type(e).__name__}: {e})") from e
        meta = self.session.get_modelmeta().custom_metadata_map or {}
        if str(meta.get("end2end", "")).strip().lower() == "true":
            raise WeightsError(f"{path}: an end-to-end export (NMS inside the model) is not supported; "
                               "export with the raw head (ultralytics nms=False / end2end=False)")
        self.names = _parse_names(meta["names"], path) if "names" in meta else None

        inputs = self.session.get_inputs()
        if len(inputs) != 1 or len(inputs[0].shape) != 4:
            raise WeightsError(f"{path}: expected one image input [1, 3, H, W], got "
                               f"{[(i.name, i.shape) for i in inputs]}")
        inp = inputs[0]
        self._input_name = inp.name
        self._input_dtype = {"tensor(float)": np.float32, "tensor(float16)": np.float16}.get(inp.type)
        if self._input_dtype is None:
            raise WeightsError(f"{path}: input {inp.name!r} has type {inp.type}; expected float or float16")
        b, c, h, w = inp.shape
        if (isinstance(b, int) and b != 1) or (isinstance(c, int) and c != 3):
            raise WeightsError(f"{path}: input shape {inp.shape}: expected batch 1 and 3 channels [1, 3, H, W]")
        self.fixed_shape = isinstance(h, int) and isinstance(w, int) and h > 0 and w > 0
        if self.fixed_shape:
            model_hw = (h, w)
            if imgsz is not None and (imgsz, imgsz) != model_hw and imgsz != model_hw:
                raise ValueError(f"imgsz={imgsz!r}: this model has the fixed input size (height, width)={model_hw}; "
                                 "omit imgsz or pass that size")
            self.imgsz = h if h == w else model_hw
            self._input_hw = model_hw
        else:
            self._input_hw = (self.imgsz, self.imgsz) if isinstance(self.imgsz, int) else tuple(self.imgsz)
        try:
            self.stride = int(meta.get("stride", 32))
        except ValueError:
            raise WeightsError(f"{path}: metadata stride={meta.get('stride')!r} is not an int") from None

        # settle the layout and the person class with one run on a grey frame
        probe = np.full((1, 3) + tuple(self._input_hw), 114 / 255, dtype=self._input_dtype)
        try:
            shape = tuple(self._run(probe).shape)
        except WeightsError:
            raise
        except Exception as e:
            raise WeightsError(f"{path}: the model does not run on a {list(probe.shape)} input "
                               f"({type(e).__name__}: {e})") from e
        nc_names = None if self.names is None else max(self.names) + 1
        try:
            self.layout = detect_layout(shape, nc_names)
        except ValueError as e:
            raise WeightsError(f"{path}: output is not a YOLO detector's: {e}") from e
        self.nc = (shape[2] - 5) if self.layout == LAYOUT_YOLOV5 else (shape[1] - 4)
        self.family = "onnx-yolov5" if self.layout == LAYOUT_YOLOV5 else "onnx-ultralytics"
        if person_index is not None:
            self.person_index = _check_int("person_index", person_index, 0, self.nc - 1)
            self.person_index, self.class_name = resolve_class(self.names, self.nc, self.person_index, path)
        elif self.names is None and detector_class is None and self.nc not in (1, 80):
            raise WeightsError(f"{path}: no class names in the metadata and nc={self.nc} (not 1 or the 80 COCO "
                               "classes); pass person_index or detector_class")
        else:
            self.person_index, self.class_name = resolve_class(self.names, self.nc, detector_class, path)
        self.info = make_info(path, self.family, self._input_hw, self.class_name, self.person_index)

    def _run(self, blob: np.ndarray) -> np.ndarray:
        outs = self.session.run(None, {self._input_name: blob})
        out = np.asarray(outs[0])
        if out.ndim != 3:
            raise WeightsError(f"{self.path}: first output has shape {list(out.shape)}; expected 3-D (1, A, B)")
        return out.astype(np.float32, copy=False)

    def _detect(self, rgb: np.ndarray) -> list[Box2D]:
        img, params = letterbox(rgb, self._input_hw, stride=self.stride, auto=not self.fixed_shape)
        blob = (img.transpose(2, 0, 1)[None].astype(np.float32) / 255.0).astype(self._input_dtype, copy=False)
        out = self._run(np.ascontiguousarray(blob))
        boxes, scores = decode(out, self.conf, self.person_index, layout=self.layout)
        if len(scores) == 0:
            return []
        keep = nms(boxes, scores, self.iou, max_det=self.max_det)
        return _boxes(scale_boxes_back(boxes[keep], params, rgb.shape), scores[keep])


def load_detector(path, backend: str = "auto", **kw) -> PersonDetector:
    """Open a person detector.

    Parameters
    ----------
    path : str or Path
        ``.pt`` (``ultralytics`` checkpoint) or ``.onnx``.
    backend : {"auto", "ultralytics", "onnxruntime"}
        ``"auto"``: ``.pt`` → :class:`UltralyticsDetector`, ``.onnx`` → :class:`OnnxDetector`.
        ``"ultralytics"`` also accepts ``.onnx``; ``"onnxruntime"`` needs ``.onnx``.
    **kw
        Keyword arguments of the chosen class (e.g. ``imgsz``, ``conf``, ``iou``).

    Raises
    ------
    ValueError
        Unknown ``backend``.
    TypeError
        A keyword the chosen class does not take.
    WeightsError
        Missing / empty / corrupt file, unknown suffix, or not a person detector.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}: allowed {list(BACKENDS)}")
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path: expected str or os.PathLike, got {type(path).__name__}")
    p = Path(path)
    if backend == "auto":
        backend = _SUFFIX_BACKEND.get(p.suffix.lower())
        if backend is None:
            raise WeightsError(f"{p}: unknown weights suffix {p.suffix!r}; allowed {list(_SUFFIX_BACKEND)}")
    cls = UltralyticsDetector if backend == "ultralytics" else OnnxDetector
    params = list(inspect.signature(cls).parameters)[1:]  # without the path
    unknown = sorted(set(kw) - set(params))
    if unknown:
        raise TypeError(f"load_detector: unknown keyword argument(s) {unknown} for backend {backend!r}; "
                        f"allowed {params}")
    return cls(p, **kw)


def export_onnx(pt_path, out_path, imgsz: int | tuple[int, int] = DEFAULT_IMGSZ, opset: int = 17) -> Path:
    """Export an ``ultralytics`` ``.pt`` detector to a fixed-shape ONNX file.

    Parameters
    ----------
    pt_path : str or Path
        The checkpoint.
    out_path : str or Path
        Where the ``.onnx`` goes (folders are made; an existing file is replaced).
    imgsz : int or (height, width)
        Fixed input size, each side a multiple of 32 in [32, 4096]; an int is a square. A ``(h, w)``
        matching the "rect" shape ``ultralytics`` predicts a given frame size at (e.g. ``(256, 416)`` for
        640×360 frames at 416) gives the ONNX backend the very same network input as the ``.pt``.
    opset : int
        ONNX opset, in [11, 20].

    Returns
    -------
    Path
        ``out_path``, absolute.

    Notes
    -----
    The export runs on a copy in a temporary folder, so nothing beside ``pt_path`` is written. The file
    carries ``ultralytics``' metadata (``names``, ``stride``, ``imgsz``...). No graph simplification
    (``onnxslim`` is not needed).
    """
    imgsz = _check_imgsz(imgsz)
    opset = _check_int("opset", opset, 11, 20)
    if not isinstance(out_path, (str, os.PathLike)):
        raise TypeError(f"out_path: expected str or os.PathLike, got {type(out_path).__name__}")
    out = Path(out_path).expanduser().resolve()
    if out.suffix.lower() != ".onnx":
        raise ValueError(f"out_path={str(out_path)!r}: must end in .onnx")
    src = _weights_file(pt_path, (".pt",))
    _check_torch_file(src)
    from perception.offline import configure_ultralytics
    configure_ultralytics()
    from ultralytics import YOLO
    with tempfile.TemporaryDirectory(prefix="export_onnx_") as tmp:
        copy = Path(tmp) / src.name
        shutil.copyfile(src, copy)
        try:
            model = YOLO(str(copy), task="detect")
        except Exception as e:
            raise WeightsError(f"{src}: cannot load as ultralytics weights ({type(e).__name__}: {e})") from e
        size = list(imgsz) if isinstance(imgsz, tuple) else imgsz
        made = model.export(format="onnx", imgsz=size, dynamic=False, simplify=False, opset=opset, device="cpu",
                            half=False, batch=1, verbose=False)
        if not made or not Path(made).is_file():
            raise RuntimeError(f"{src}: ultralytics export returned {made!r}, no ONNX file")
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(made), str(out))
    return out
