"""What a PyTorch checkpoint pickles, read without unpickling it (pure: no torch import).

:func:`pickle_globals` lists the ``(module, name)`` references (``GLOBAL`` / ``STACK_GLOBAL`` opcodes) of a
``torch.save`` file's pickle with :func:`pickletools.genops` — nothing is imported or called — and the
tables below tell the detector families apart by those names:

* the original ultralytics/yolov5 repository pickles its own classes ``models.yolo.*`` / ``models.common.*``
  (:func:`yolov5_kind`);
* the ``ultralytics`` package pickles ``ultralytics.nn.tasks.DetectionModel`` and its ``ultralytics.nn.modules``
  blocks (:func:`ultralytics_task`);
* a bare ``state_dict`` pickles only tensor rebuild helpers and ``collections.OrderedDict``.
"""
from __future__ import annotations

import _compat_pickle
import io
import os
import pickletools
import zipfile
from pathlib import Path

from perception.errors import WeightsError

# --- the YOLOv5 repository ----------------------------------------------------------------------------------

YOLOV5_BLOCKS = {"models.yolo": ("Model", "DetectionModel", "Detect"),
                 "models.common": ("Conv", "DWConv", "Bottleneck", "C3", "SPPF", "SPP", "Focus", "Concat")}
"""Repository classes the ``yolov5-repo`` loader runs."""
SUPPORTED_BLOCKS = ("Conv", "DWConv", "Bottleneck", "C3", "SPPF", "SPP", "Focus", "Concat", "Detect")
"""The same, as the messages list them."""
YOLOV5_MODEL_CLASSES = ("Model", "DetectionModel")
"""``models.yolo`` classes of a detection model (6.x and 7.0 names)."""
YOLOV5_TASK_CLASSES = {"SegmentationModel": "segmentation", "Segment": "segmentation", "Proto": "segmentation",
                       "ClassificationModel": "classification", "Classify": "classification"}
"""Repository classes that mark another task's checkpoint."""

TORCH_NN = {
    "torch.nn.modules.container": ("Sequential", "ModuleList"),
    "torch.nn.modules.conv": ("Conv2d",),
    "torch.nn.modules.batchnorm": ("BatchNorm2d",),
    "torch.nn.modules.activation": ("SiLU", "ReLU", "ReLU6", "LeakyReLU", "Hardswish", "Sigmoid", "Tanh"),
    "torch.nn.modules.linear": ("Identity",),
    "torch.nn.modules.pooling": ("MaxPool2d",),
    "torch.nn.modules.upsampling": ("Upsample",),
}
"""``torch.nn`` layers a YOLOv5-repository model may hold (unpickled as torch's own)."""
_TORCH_DTYPES = ("float16", "float32", "float64", "bfloat16", "half", "float", "double", "int8", "int16",
                 "int32", "int64", "uint8", "bool", "long", "int")
DATA_GLOBALS = {
    "torch._utils": ("_rebuild_tensor", "_rebuild_tensor_v2", "_rebuild_parameter", "_rebuild_parameter_with_state"),
    "torch._tensor": ("_rebuild_from_type_v2",),
    "torch": ("Size", "Tensor") + _TORCH_DTYPES,
    "collections": ("OrderedDict", "defaultdict"),
    "builtins": ("set", "frozenset", "slice", "complex", "object", "bytearray"),
    "copyreg": ("_reconstructor",),
    "_codecs": ("encode",),  # protocol 2 writes bytes (e.g. a numpy scalar's) as encode(str, "latin1")
    "numpy": ("dtype", "ndarray"),
    "numpy.core.multiarray": ("scalar", "_reconstruct"),
    "numpy._core.multiarray": ("scalar", "_reconstruct"),
    "argparse": ("Namespace",),
    "datetime": ("datetime", "date", "time", "timedelta", "timezone"),
    "pathlib": ("Path", "PurePath", "PosixPath", "PurePosixPath", "WindowsPath", "PureWindowsPath"),
}
"""Non-module globals a checkpoint may pickle: tensor / container rebuild helpers, numpy scalars and arrays,
the training options (``argparse.Namespace``, ``pathlib`` paths, dates)."""


def _is_storage(module: str, name: str) -> bool:
    return module == "torch" and name.endswith("Storage")  # torch.HalfStorage …: resolved by torch.load itself


def is_data_global(module: str, name: str) -> bool:
    """A rebuild helper / container / scalar / path / options global (no network code)."""
    return name in DATA_GLOBALS.get(module, ()) or _is_storage(module, name)


def yolov5_kind(module: str, name: str) -> str:
    """What a pickled global of a YOLOv5-repository checkpoint is.

    Returns
    -------
    str
        ``"block"`` (a supported repository class), ``"torch.nn"``, ``"data"`` (:func:`is_data_global`),
        ``"task:segmentation"`` / ``"task:classification"`` (another task's model), ``"unsupported"`` (a
        repository class the loader does not run), or ``"foreign"`` (anything else).
    """
    if name in YOLOV5_BLOCKS.get(module, ()):
        return "block"
    if module in ("models.yolo", "models.common") and name in YOLOV5_TASK_CLASSES:
        return f"task:{YOLOV5_TASK_CLASSES[name]}"
    if module == "models" or module.startswith("models."):
        return "unsupported"
    if name in TORCH_NN.get(module, ()):
        return "torch.nn"
    if is_data_global(module, name):
        return "data"
    return "foreign"


def yolov5_refusal(path, module: str, name: str) -> str:
    """The one-line refusal of a global that no supported YOLOv5-repository checkpoint pickles."""
    kind = yolov5_kind(module, name)
    if kind.startswith("task:"):
        return (f"{path}: a YOLOv5-repository {kind[5:]} checkpoint ({module}.{name}), not a detection model; "
                "expected models.yolo.Model / DetectionModel with a Detect head")
    if kind == "unsupported":
        return (f"{path}: unsupported block {module}.{name} (supported: {', '.join(SUPPORTED_BLOCKS)}); "
                "export the model to ONNX with its own repository and pass the .onnx")
    return (f"{path}: refusing to unpickle {module}.{name}: not part of a YOLOv5-repository checkpoint "
            "(wrong family)")


# --- the ultralytics package ----------------------------------------------------------------------------------

ULTRALYTICS_TASKS = {"DetectionModel": "detect", "SegmentationModel": "segment", "PoseModel": "pose",
                     "ClassificationModel": "classify", "OBBModel": "obb", "RTDETRDetectionModel": "rtdetr",
                     "WorldModel": "world", "YOLOEModel": "yoloe", "YOLOESegModel": "yoloe-segment"}
"""``ultralytics.nn.tasks`` model classes → task; only ``DetectionModel`` is a ``ultralytics``-family detector."""
ULTRALYTICS_OTHER_HEADS = {"Segment": "segment", "Pose": "pose", "Classify": "classify", "OBB": "obb",
                           "RTDETRDecoder": "rtdetr", "WorldDetect": "world", "YOLOEDetect": "yoloe"}


def ultralytics_task(globs) -> str | None:
    """``"detect"`` for an ``ultralytics`` detection checkpoint, another task's name, or None if not ultralytics."""
    mods = {m for m, _ in globs}
    if not any(m == "ultralytics" or m.startswith("ultralytics.") for m in mods):
        return None
    tasks = {ULTRALYTICS_TASKS.get(n, n) for m, n in globs if m == "ultralytics.nn.tasks" and n.endswith("Model")}
    heads = {ULTRALYTICS_OTHER_HEADS[n] for m, n in globs
             if m.startswith("ultralytics.nn.modules") and n in ULTRALYTICS_OTHER_HEADS}
    others = sorted((tasks | heads) - {"detect"})
    if others:
        return others[0]
    return "detect" if "detect" in tasks else "unknown"


# --- reading the opcodes ------------------------------------------------------------------------------------

_STRING_OPS = {"SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8", "UNICODE", "SHORT_BINSTRING", "BINSTRING", "STRING"}


def _one_pickle_globals(stream, out: set) -> None:
    """Add the globals of the pickle at ``stream``'s position (reads through its STOP)."""
    memo: dict[int, object] = {}
    stack: list[object] = []  # only the recent string pushes matter for STACK_GLOBAL
    for op, arg, _ in pickletools.genops(stream):
        name = op.name
        if name == "GLOBAL":
            module, _, attr = str(arg).partition(" ")
            out.add(_fix(module, attr))
            stack.append(None)
        elif name in _STRING_OPS:
            stack.append(arg if isinstance(arg, str) else arg.decode("latin-1") if isinstance(arg, bytes) else arg)
        elif name in ("BINPUT", "LONG_BINPUT", "PUT"):
            memo[int(arg)] = stack[-1] if stack else None
        elif name == "MEMOIZE":
            memo[len(memo)] = stack[-1] if stack else None
        elif name in ("BINGET", "LONG_BINGET", "GET"):
            stack.append(memo.get(int(arg)))
        elif name == "STACK_GLOBAL":
            module, attr = (stack[-2], stack[-1]) if len(stack) >= 2 else (None, None)
            if not (isinstance(module, str) and isinstance(attr, str)):
                raise ValueError("STACK_GLOBAL without two string operands")
            out.add(_fix(module, attr))
            stack.append(None)
        else:
            stack.append(None)
        if len(stack) > 64:
            del stack[:-8]


def _fix(module: str, name: str) -> tuple[str, str]:
    """Protocol-2 (Python 2) names as pickle maps them (``__builtin__.set`` → ``builtins.set``)."""
    if (module, name) in _compat_pickle.NAME_MAPPING:
        return _compat_pickle.NAME_MAPPING[(module, name)]
    return _compat_pickle.IMPORT_MAPPING.get(module, module), name


def data_pickle_name(members) -> str | None:
    """The ``data.pkl`` member of a ``torch.save`` zip archive (``<folder>/data.pkl``), or None."""
    hits = [m for m in members if m == "data.pkl" or (m.endswith("/data.pkl") and m.count("/") == 1)]
    return hits[0] if hits else None


def pickle_globals(path) -> set[tuple[str, str]]:
    """The ``(module, name)`` globals a ``torch.save`` file pickles, without unpickling it.

    Parameters
    ----------
    path : str or Path
        A zip-format checkpoint (torch >= 1.6: its ``*/data.pkl``) or a legacy one (a sequence of pickles,
        the object being the fourth).

    Returns
    -------
    set of (str, str)
        Module and attribute names, Python-2 names mapped to Python 3's as the unpickler would.

    Raises
    ------
    WeightsError
        Not a zip archive / pickle, no ``data.pkl``, or a truncated / malformed pickle.
    """
    p = Path(path)
    out: set[tuple[str, str]] = set()
    with open(p, "rb") as f:
        head = f.read(2)
    try:
        if head == b"PK":
            with zipfile.ZipFile(p) as z:
                member = data_pickle_name(z.namelist())
                if member is None:
                    raise WeightsError(f"{p}: a zip archive but not a PyTorch checkpoint (no data.pkl)")
                data = z.read(member)
            _one_pickle_globals(io.BytesIO(data), out)
        elif head[:1] == b"\x80":
            with open(p, "rb") as f:
                for _ in range(4):  # magic number, protocol version, system info, the object
                    _one_pickle_globals(f, out)
        else:
            raise WeightsError(f"{p}: not a PyTorch checkpoint (neither a zip archive nor a pickle)")
    except WeightsError:
        raise
    except (ValueError, EOFError, zipfile.BadZipFile, OSError, KeyError, IndexError, TypeError) as e:
        raise WeightsError(f"{p}: corrupt or truncated checkpoint pickle ({type(e).__name__}: "
                           f"{' '.join(str(e).split())[:200]})") from e
    return out


def is_torchscript(path) -> bool:
    """True for a TorchScript archive (``torch.jit.save``: it holds ``constants.pkl``)."""
    try:
        with zipfile.ZipFile(path) as z:
            return any(os.path.basename(m) == "constants.pkl" for m in z.namelist())
    except (zipfile.BadZipFile, OSError):
        return False


__all__ = ["DATA_GLOBALS", "SUPPORTED_BLOCKS", "TORCH_NN", "ULTRALYTICS_TASKS", "YOLOV5_BLOCKS",
           "data_pickle_name", "is_data_global", "is_torchscript", "pickle_globals", "ultralytics_task",
           "yolov5_kind", "yolov5_refusal"]
