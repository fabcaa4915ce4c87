"""Checkpoints of the original ultralytics/yolov5 repository (releases 6.x–7.0), loaded without that repository.

A release checkpoint (``yolov5n.pt`` … ``yolov5x.pt``, or ``best.pt`` of a ``train.py`` run) is a
``torch.save`` of a dict whose ``model`` (or ``ema``) entry is the pickled network itself: a
``models.yolo.Model`` (6.x) / ``models.yolo.DetectionModel`` (7.0) whose ``model`` attribute is an
``nn.Sequential`` of the repository's blocks (``models.common.Conv``, ``C3``, ``SPPF``, ``Concat`` …) and the
anchor-based head ``models.yolo.Detect`` last. Unpickling it normally needs the repository's source on
``sys.path`` (or the ``yolov5`` PyPI package, which would pull in non-headless OpenCV and more).

This module unpickles such a file with a *restricted* unpickler (:func:`load_checkpoint`): the
repository's class names are mapped to this module's own minimal classes, which restore the pickled
``nn.Module`` state and supply ``forward``; ``torch.nn`` layers stay torch's; tensor / container rebuild
helpers, numpy scalars, ``pathlib`` paths and ``argparse.Namespace`` (the training options) are allowed;
any other name is refused with :class:`~perception.errors.WeightsError` before it is imported or called.

Supported blocks (:data:`SUPPORTED_BLOCKS`): ``Conv``, ``DWConv``, ``Bottleneck``, ``C3``, ``SPPF``, ``SPP``,
``Focus``, ``Concat`` and the ``Detect`` head — every block of the release detection models of 6.0–7.0
(n/s/m/l/x, and the four-level P6 ``*6.pt`` ones), plus the ``Focus`` stem and ``SPP`` of 5.x models.
Segmentation and classification checkpoints are refused as another task; forks that add blocks (YOLOv7's
``SPPCSPC``, ``RepConv``, ``IDetect`` …) are refused naming the block.

How the head decodes (verified against the repository's ``models/yolo.py``): each level ``i`` of stride
``s_i`` gives ``(bs, na·(5 + nc), ny, nx)``, viewed as ``(bs, na, 5 + nc, ny, nx)`` and permuted to
``(bs, na, ny, nx, 5 + nc)``; after a sigmoid, ``xy = (2·σ_xy − 0.5 + (x, y)) · s_i`` and
``wh = (2·σ_wh)² · anchor_i``, with ``anchor_i = anchors[i] · s_i`` (the ``anchors`` buffer is in grid units);
the levels are concatenated into ``[1, Σ na·ny·nx, 5 + nc]`` — the layout of the repository's ONNX export,
decoded by :func:`perception.detection.yolo_decode.decode_yolov5`.

:class:`Yolov5RepoDetector` runs such a model on the CPU with this package's letterbox, decode and NMS, as
:class:`~perception.detection.detector.OnnxDetector` runs the ONNX export of it. Pure: torch and numpy.
"""
from __future__ import annotations

import _compat_pickle
import os
import pickle
import types
from pathlib import Path, PurePosixPath, PureWindowsPath

import numpy as np

from perception.errors import WeightsError
from perception.detection.detector import (DEFAULT_IMGSZ, Box2D, PersonDetector, _boxes, _check_imgsz, _check_int,
                                           _parse_class_arg, existing_file, make_info, resolve_class)
from perception.detection.pickle_scan import SUPPORTED_BLOCKS, yolov5_kind, yolov5_refusal
from perception.detection.yolo_decode import LAYOUT_YOLOV5, decode, letterbox, nms, scale_boxes_back

try:  # torch is an optional dependency of the package (the "perception" extra)
    import torch
    from torch import nn
except ImportError:  # pragma: no cover - exercised only without torch
    torch = None
    nn = None

FAMILY = "yolov5-repo"
# pathlib: a checkpoint written on another OS holds that OS's concrete path class; the pure ones always load
_PATHS = {"PosixPath": PurePosixPath, "PurePosixPath": PurePosixPath, "WindowsPath": PureWindowsPath,
          "PureWindowsPath": PureWindowsPath, "Path": PurePosixPath if os.name != "nt" else PureWindowsPath,
          "PurePath": PurePosixPath if os.name != "nt" else PureWindowsPath}


def _need_torch() -> None:
    if torch is None:
        raise ImportError("loading a YOLOv5-repository checkpoint needs torch (pip install -e '.[perception]')")


# --- the repository's blocks: state comes from the pickle, forward from here -------------------------------------

_Module = nn.Module if nn is not None else object


class Conv(_Module):
    """``models.common.Conv``: ``act(bn(conv(x)))`` (``bn`` absent once fused)."""

    def forward(self, x):
        x = self.conv(x)
        bn = self._modules.get("bn")
        if bn is not None:
            x = bn(x)
        return self.act(x)


class DWConv(Conv):
    """``models.common.DWConv`` (a grouped :class:`Conv`, 6.x+)."""


class Bottleneck(_Module):
    """``models.common.Bottleneck``: ``cv2(cv1(x))``, plus ``x`` when ``add`` (shortcut with equal widths)."""

    def forward(self, x):
        y = self.cv2(self.cv1(x))
        return x + y if self.add else y


class C3(_Module):
    """``models.common.C3``: ``cv3([m(cv1(x)), cv2(x)])`` (channel concatenation)."""

    def forward(self, x):
        return self.cv3(torch.cat((self.m(self.cv1(x)), self.cv2(x)), 1))


class SPPF(_Module):
    """``models.common.SPPF``: ``cv1``, then the same max-pool ``m`` applied three times in a chain, ``cv2`` over all four."""

    def forward(self, x):
        feats = [self.cv1(x)]
        for _ in range(3):
            feats.append(self.m(feats[-1]))
        return self.cv2(torch.cat(feats, 1))


class SPP(_Module):
    """``models.common.SPP``: ``cv1``, parallel max-pools ``m[k]``, ``cv2`` over the input and each pool."""

    def forward(self, x):
        x = self.cv1(x)
        return self.cv2(torch.cat([x] + [pool(x) for pool in self.m], 1))


class Focus(_Module):
    """``models.common.Focus`` (5.x stem): space-to-depth by 2, then ``conv``."""

    def forward(self, x):
        return self.conv(torch.cat((x[..., ::2, ::2], x[..., 1::2, ::2], x[..., ::2, 1::2], x[..., 1::2, 1::2]), 1))


class Concat(_Module):
    """``models.common.Concat``: concatenation of a list of tensors along ``d``."""

    def forward(self, xs):
        return torch.cat(xs, self.d)


class Detect(_Module):
    """``models.yolo.Detect``: per level a 1×1 conv ``m[i]``, then the anchor decode (module docstring).

    Reads ``m`` (the output convolutions), the ``anchors`` buffer ``(nl, na, 2)`` in grid units, ``stride``
    ``(nl,)`` px and ``nc``; the pickled ``grid`` / ``anchor_grid`` caches are not used (they are rebuilt
    per input size, in float32).
    """

    def _level_grids(self, i: int, ny: int, nx: int, dtype, device):
        cache = self.__dict__.setdefault("_grid_cache", {})
        key = (i, ny, nx, dtype, device)
        if key not in cache:
            ys, xs = torch.meshgrid(torch.arange(ny, device=device, dtype=dtype),
                                    torch.arange(nx, device=device, dtype=dtype), indexing="ij")
            cell = torch.stack((xs, ys), -1).view(1, 1, ny, nx, 2) - 0.5  # the cell's top-left corner, cells
            stride = self._strides()[i]
            size_px = (self.anchors[i].to(dtype) * stride).view(1, -1, 1, 1, 2)  # anchor sizes, px
            cache[key] = (cell, size_px, stride)
        return cache[key]

    def _strides(self) -> list[float]:
        return [float(s) for s in torch.as_tensor(self.stride).reshape(-1)]

    def forward(self, xs):
        na = self.anchors.shape[1]
        no = int(self.nc) + 5
        outs = []
        for i, conv in enumerate(self.m):
            p = conv(xs[i])
            bs, _, ny, nx = p.shape
            p = p.view(bs, na, no, ny, nx).permute(0, 1, 3, 4, 2).sigmoid()
            cell, size_px, stride = self._level_grids(i, ny, nx, p.dtype, p.device)
            xy = (p[..., 0:2] * 2.0 + cell) * stride
            wh = (p[..., 2:4] * 2.0) ** 2 * size_px
            outs.append(torch.cat((xy, wh, p[..., 4:]), -1).reshape(bs, -1, no))
        return torch.cat(outs, 1)


class Model(_Module):
    """``models.yolo.Model`` / ``DetectionModel``: ``model`` (an ``nn.Sequential``) run by its routing.

    Each layer carries ``f`` ("from": -1 for the previous layer's output, an index, or a list of them, -1
    meaning the previous one) and ``i`` (its own index); ``save`` lists the indices whose outputs later
    layers read.
    """

    def forward(self, x):
        keep = set(int(j) for j in self.save)
        saved: dict[int, object] = {}
        for layer in self.model:
            f = layer.f
            if isinstance(f, int):
                if f != -1:
                    x = saved[f % len(self.model)] if f < 0 else saved[f]
            else:
                x = [x if j == -1 else saved[j] for j in f]
            x = layer(x)
            if layer.i in keep:
                saved[layer.i] = x
        return x


_REPO_CLASSES = {("models.yolo", "Model"): Model, ("models.yolo", "DetectionModel"): Model,
                 ("models.yolo", "Detect"): Detect, ("models.common", "Conv"): Conv,
                 ("models.common", "DWConv"): DWConv, ("models.common", "Bottleneck"): Bottleneck,
                 ("models.common", "C3"): C3, ("models.common", "SPPF"): SPPF, ("models.common", "SPP"): SPP,
                 ("models.common", "Focus"): Focus, ("models.common", "Concat"): Concat}


def _pickle_module(path) -> types.ModuleType:
    """A module-like object for ``torch.load(pickle_module=...)`` whose Unpickler is restricted."""

    class RestrictedUnpickler(pickle.Unpickler):
        def find_class(self, module, name):
            if (module, name) in _compat_pickle.NAME_MAPPING:  # protocol-2 (Python 2) names, as pickle maps them
                module, name = _compat_pickle.NAME_MAPPING[(module, name)]
            module = _compat_pickle.IMPORT_MAPPING.get(module, module)
            kind = yolov5_kind(module, name)
            if kind == "block":
                return _REPO_CLASSES[(module, name)]
            if kind in ("torch.nn", "data"):
                if module == "pathlib":
                    return _PATHS[name]
                return super().find_class(module, name)
            raise WeightsError(yolov5_refusal(path, module, name))

    mod = types.ModuleType("perception_yolov5_repo_pickle")
    mod.Unpickler = RestrictedUnpickler
    mod.load = lambda f, **kw: RestrictedUnpickler(f, **kw).load()
    mod.loads = lambda b, **kw: RestrictedUnpickler(__import__("io").BytesIO(b), **kw).load()
    return mod


def _fuse_conv_bn(conv, bn):
    """A ``Conv2d`` with bias equal to ``bn(conv(x))`` in eval mode."""
    fused = nn.Conv2d(conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride, conv.padding,
                      conv.dilation, conv.groups, bias=True, padding_mode=conv.padding_mode)
    with torch.no_grad():
        scale = torch.rsqrt(bn.running_var + bn.eps)
        if bn.weight is not None:
            scale = scale * bn.weight
        shift = -bn.running_mean * scale + (bn.bias if bn.bias is not None else 0.0)
        bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
        fused.weight.copy_(conv.weight * scale.view(-1, 1, 1, 1))
        fused.bias.copy_(bias * scale + shift)
    return fused.requires_grad_(False)


def load_checkpoint(path, fuse: bool = True):
    """Unpickle a YOLOv5-repository checkpoint with the restricted unpickler.

    Parameters
    ----------
    path : str or Path
        The ``.pt`` file (zip-format ``torch.save``, torch >= 1.6; legacy pickles load too).
    fuse : bool
        Fold each ``Conv``'s batch norm into its convolution (inference only; faster on the CPU).

    Returns
    -------
    model : Model
        The detection network, float32, eval mode, gradients off.
    ckpt : dict
        The checkpoint's other entries (``epoch``, ``opt``, ``date`` …), ``model`` / ``ema`` removed.

    Raises
    ------
    WeightsError
        A name outside the allowed set (another family, another task, an unsupported block), a file torch
        cannot read, or a dict without a detection model under ``model`` / ``ema``.
    """
    _need_torch()
    p = Path(path)
    try:
        ckpt = torch.load(str(p), map_location="cpu", pickle_module=_pickle_module(p), weights_only=False)
    except WeightsError:
        raise
    except Exception as e:  # zip / pickle / storage errors of a damaged file
        raise WeightsError(f"{p}: cannot read as a YOLOv5-repository checkpoint ({type(e).__name__}: {e})") from e
    if isinstance(ckpt, Model):
        ckpt = {"model": ckpt}
    if not isinstance(ckpt, dict):
        raise WeightsError(f"{p}: holds a {type(ckpt).__name__}; expected a checkpoint dict with a 'model' entry")
    model = ckpt.get("ema") or ckpt.get("model")
    if not isinstance(model, Model):
        raise WeightsError(f"{p}: no YOLOv5 detection model under 'model' / 'ema' (found "
                           f"{type(model).__name__}); keys {sorted(map(str, ckpt))[:12]}")
    layers = getattr(model, "_modules", {}).get("model")
    if not isinstance(layers, nn.Sequential) or len(layers) == 0 or not isinstance(layers[-1], Detect):
        raise WeightsError(f"{p}: the model's layer list does not end in a Detect head")
    for k, layer in enumerate(layers):
        if not (hasattr(layer, "f") and hasattr(layer, "i")):
            raise WeightsError(f"{p}: layer {k} ({type(layer).__name__}) has no routing attributes 'f' / 'i'")
    if not hasattr(model, "save"):
        model.save = sorted({int(j) % len(layers) for layer in layers
                             for j in ([layer.f] if isinstance(layer.f, int) else layer.f) if j != -1})
    head = layers[-1]
    stride = getattr(head, "stride", None)
    stride = getattr(model, "stride", None) if stride is None else stride
    if stride is None or not hasattr(head, "anchors") or not hasattr(head, "m") or not hasattr(head, "nc"):
        raise WeightsError(f"{p}: the Detect head lacks stride / anchors / m / nc")
    head.stride = torch.as_tensor(stride).float().reshape(-1)
    model.float().eval().requires_grad_(False)
    for m in model.modules():
        if isinstance(m, nn.Upsample) and not hasattr(m, "recompute_scale_factor"):
            m.recompute_scale_factor = None  # checkpoints pickled by torch < 1.11
        if fuse and isinstance(m, Conv) and isinstance(m._modules.get("bn"), nn.BatchNorm2d):
            m.conv = _fuse_conv_bn(m.conv, m.bn)
            del m.bn
    rest = {k: v for k, v in ckpt.items() if k not in ("model", "ema")}
    return model, rest


def _names(model, nc: int, path) -> dict[int, str] | None:
    names = getattr(model, "names", None)
    if names is None:
        return None
    if isinstance(names, (list, tuple)):
        names = dict(enumerate(names))
    if not isinstance(names, dict):
        raise WeightsError(f"{path}: model.names is a {type(names).__name__}; expected a list or dict")
    names = {int(k): str(v) for k, v in names.items()}
    if sorted(names) != list(range(nc)):
        raise WeightsError(f"{path}: model.names has {len(names)} entries but the Detect head has nc={nc}")
    return names


def _train_imgsz(ckpt: dict) -> int | None:
    """The training image size recorded in ``ckpt["opt"]`` (``imgsz``, or 5.x's ``img_size``), if valid."""
    opt = ckpt.get("opt")
    if opt is not None and not isinstance(opt, dict):
        opt = vars(opt) if hasattr(opt, "__dict__") else None
    if not opt:
        return None
    v = opt.get("imgsz", opt.get("img_size"))
    if isinstance(v, (list, tuple)) and v:
        v = v[0]
    if isinstance(v, int) and not isinstance(v, bool) and 32 <= v <= 4096 and v % 32 == 0:
        return v
    return None


class Yolov5RepoDetector(PersonDetector):
    """A YOLOv5-repository checkpoint run by torch on the CPU (no ``yolov5`` package, no repository source).

    Parameters
    ----------
    weights_path : str or Path
        The checkpoint (any suffix).
    imgsz : int or (height, width), optional
        Largest network input, multiples of 32 in [32, 4096]. Frames are letterboxed "rect" (the smallest
        stride-multiple padding, as the repository's ``detect.py`` does for PyTorch weights), so a 640×360
        frame at 416 runs at 416×256. Default: the size the checkpoint was trained at (``opt["imgsz"]``)
        when recorded, else 416.
    conf, iou : float
        Score (``obj · cls``) and NMS thresholds in [0, 1].
    detector_class : str or int, optional
        The class to report, by name or index (:func:`~perception.detection.detector.resolve_class`).
        Default "person", else a one-class model's class, else COCO index 0 for an unnamed 80-class model.
    threads : int, optional
        If given, ``torch.set_num_threads(threads)`` (process-wide). Default: torch's setting unchanged.
    max_det : int
        At most this many boxes per image.
    fuse : bool
        Fold batch norms into the convolutions at load.

    Attributes
    ----------
    names : dict[int, str] or None
        The checkpoint's class names (``model.names``).
    nc : int
        Number of classes.
    person_index : int
        Index of the reported class; ``class_name`` its name.
    stride : int
        The network's largest stride, px.
    train_imgsz : int or None
        The training size recorded in the checkpoint.
    info : ModelInfo
        Family ``"yolov5-repo"``, ``input_hw_px`` the largest input ``(imgsz, imgsz)``.

    Raises
    ------
    WeightsError
        Missing, empty or damaged file, another family or task, an unsupported block, or no such class.
    """

    def __init__(self, weights_path, imgsz=None, conf: float = 0.25, iou: float = 0.45, detector_class=None,
                 threads: int | None = None, max_det: int = 300, fuse: bool = True) -> None:
        _need_torch()
        path = existing_file(weights_path)
        if imgsz is not None:
            imgsz = _check_imgsz(imgsz)
        _parse_class_arg(detector_class)
        if threads is not None:
            torch.set_num_threads(_check_int("threads", threads, 1, 1024))
        super().__init__(f"yolov5-repo:{path.name}", DEFAULT_IMGSZ if imgsz is None else imgsz, conf, iou, max_det)
        self.path = path
        self.model, ckpt = load_checkpoint(path, fuse=bool(fuse))
        head = self.model.model[-1]
        self.nc = int(head.nc)
        self.train_imgsz = _train_imgsz(ckpt)
        if imgsz is None and self.train_imgsz is not None:
            self.imgsz = self.train_imgsz
        self.stride = max(int(round(s)) for s in head._strides())
        self._input_hw = (self.imgsz, self.imgsz) if isinstance(self.imgsz, int) else tuple(self.imgsz)
        self.names = _names(self.model, self.nc, path)
        probe = np.full((1, 3) + self._input_hw, 114 / 255, dtype=np.float32)
        try:
            shape = tuple(self._run(probe).shape)
        except Exception as e:
            raise WeightsError(f"{path}: the model does not run on a {list(probe.shape)} input "
                               f"({type(e).__name__}: {e})") from e
        if len(shape) != 3 or shape[0] != 1 or shape[2] != 5 + self.nc:
            raise WeightsError(f"{path}: output shape {list(shape)}; expected [1, N, {5 + self.nc}]")
        self.person_index, self.class_name = resolve_class(self.names, self.nc, detector_class, path)
        self.info = make_info(path, FAMILY, self._input_hw, self.class_name, self.person_index)

    def _run(self, blob: np.ndarray) -> np.ndarray:
        """Raw output ``[1, N, 5 + nc]`` for a ``[1, 3, H, W]`` float32 RGB blob in 0..1."""
        with torch.inference_mode():
            out = self.model(torch.from_numpy(np.ascontiguousarray(blob, dtype=np.float32)))
        return out.numpy()

    def _detect(self, rgb: np.ndarray) -> list[Box2D]:
        img, params = letterbox(rgb, self._input_hw, stride=self.stride, auto=True)
        blob = img.transpose(2, 0, 1)[None].astype(np.float32) / 255.0
        out = self._run(blob)
        boxes, scores = decode(out, self.conf, self.person_index, layout=LAYOUT_YOLOV5)
        if len(scores) == 0:
            return []
        keep = nms(boxes, scores, self.iou, max_det=self.max_det)
        return _boxes(scale_boxes_back(boxes[keep], params, rgb.shape), scores[keep])


__all__ = ["FAMILY", "SUPPORTED_BLOCKS", "Yolov5RepoDetector", "load_checkpoint"]
