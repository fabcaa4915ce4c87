"""The paper's 3D-box network in the layout of skhadem/3D-BoundingBox (VGG19-bn, KITTI-trained), run time only.

A user may bring a checkpoint trained with that repository (``torch_lib/Model.py``) instead of the
project's own :class:`perception.box3d.net.Box3DNet`. This module rebuilds that network, reads such a
checkpoint, refuses one that does not fit, and wraps the network in :class:`KittiBox3DEstimator`, which
has the interface of :class:`perception.box3d.estimator.Box3DEstimator`.

Network (:class:`KittiVggNet`; parameter names are those of the repository, so its ``state_dict`` loads
as is):

* ``features`` — torchvision's ``vgg19_bn(weights=None).features`` (16 conv + BatchNorm + ReLU, 5 max
  pools): a 224×224 crop becomes a 512×7×7 map, flattened to 25 088 values;
* ``orientation`` — ``Linear(25088, 256)``, ReLU, Dropout, ``Linear(256, 256)``, ReLU, Dropout,
  ``Linear(256, 2·bins)``: per bin ``(cos, sin)``, L2-normalised per bin;
* ``confidence`` — the same with ``Linear(256, bins)`` last: bin logits;
* ``dimension`` — the same with 512 hidden units and ``Linear(512, 3)`` last: ``(h, w, l)`` residual from
  the class average, m.

Only ``bins = 2`` is accepted (the repository's run-time script hard-codes two bins; centres π/2 and
3π/2 in local-angle space ``alpha + π``, as :class:`perception.box3d.multibin.MultiBin` ``(2, 0.1)``).

Checkpoint: ``torch.save`` of a dict holding ``model_state_dict`` (the repository also stores ``epoch``
and ``optimizer_state_dict``, which are ignored). It is read with ``weights_only=True``; every key and
shape is checked against :func:`expected_state_shapes` before anything is loaded.

Input, replicating the repository's ``torch_lib/Dataset.py`` (``DetectedObject.format_img``) on a frame
that it read with ``cv2.imread``, i.e. in **BGR** order:

1. the box's corners are rounded to whole pixels and the crop is ``img[y1 : y2 + 1, x1 : x2 + 1]`` (both
   ends included, as the repository slices its integer boxes; here additionally clipped to the image,
   where the repository would wrap a negative index);
2. the uint8 BGR crop is resized to 224×224 with ``cv2.INTER_CUBIC`` (result saturated to uint8);
3. divided by 255 and normalised with torchvision's ImageNet statistics *in the order they are written*,
   mean ``(0.485, 0.456, 0.406)``, std ``(0.229, 0.224, 0.225)``, applied to channels 0, 1, 2 — which are
   B, G, R. The repository therefore feeds BGR with the RGB statistics; a checkpoint trained there expects
   exactly that, so it is replicated, not "fixed".

Output decoding, as the repository's ``Run.py``: the most confident bin's ``atan2(sin, cos)`` plus its
centre minus π is ``alpha`` (here wrapped to [−π, π), which changes no yaw); the dimensions are the
residual plus the KITTI ``pedestrian`` average of ``torch_lib/class_averages.txt``
(:data:`PEDESTRIAN_MEAN_DIMS_HWL_M`), floored at 5 cm so that the solver always gets a valid box.

Translation: not the repository's ``calc_location`` but the project's
:func:`perception.box3d.estimator.solve_box` (the path :meth:`Box3DEstimator.solve` uses): it tries every
corner-to-side assignment and scores each by re-projection, where ``calc_location`` fixes the left and
right corners from ``alpha`` and misses the true ones near ``alpha`` ∈ {0, ±π/2, π}
(``tests/perception/box3d/test_kitti_geometry.py`` measures it). The ray angle uses the principal point
``cx`` (the repository uses the image centre ``W / 2``; equal for the twin's camera, 0.9° apart for
KITTI's ``P2``) and is refined through the solved centre.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from perception.box3d.estimator import Box3DInference, check_mean_dims
from perception.box3d.multibin import MultiBin
from perception.errors import WeightsError
from perception.model_info import ModelInfo, file_sha256

FAMILY = "3d-boundingbox"
""":class:`perception.model_info.ModelInfo` family of these checkpoints."""

CLASS_NAME = "pedestrian"
"""The repository's name for the class (its YOLO maps COCO ``person`` to it)."""

CROP_HW_PX = (224, 224)
"""Network input (height, width), px."""

N_BINS = 2
OVERLAP_RAD = 0.1
"""MultiBin layout of the repository (two bins, 0.1 rad overlap)."""

N_FLAT = 512 * 7 * 7
"""Flattened size of the VGG19-bn feature map of a 224×224 crop."""

_PEDESTRIAN_COUNT = 4487
_PEDESTRIAN_TOTAL_HWL_M = (7900.29, 2962.27, 3779.33)
PEDESTRIAN_MEAN_DIMS_HWL_M = tuple(t / _PEDESTRIAN_COUNT for t in _PEDESTRIAN_TOTAL_HWL_M)
"""KITTI pedestrian average (h, w, l), m — the ``pedestrian`` entry (``total / count``, 4487 boxes) of the
repository's ``torch_lib/class_averages.txt``: ≈ (1.7607, 0.6602, 0.8423)."""

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
"""torchvision's ImageNet statistics, applied to channels 0, 1, 2 of the **BGR** crop (see the module notes)."""


def _head(hidden: int, n_out: int) -> nn.Sequential:
    """One regression head of the repository: two hidden layers with ReLU and dropout (indices 0, 3, 6 are Linear)."""
    return nn.Sequential(nn.Linear(N_FLAT, hidden), nn.ReLU(True), nn.Dropout(),
                         nn.Linear(hidden, hidden), nn.ReLU(True), nn.Dropout(),
                         nn.Linear(hidden, n_out))


class KittiVggNet(nn.Module):
    """VGG19-bn features and the orientation / confidence / dimension heads of skhadem/3D-BoundingBox.

    Parameters
    ----------
    bins : int
        MultiBin bins (the loader accepts only 2).

    Notes
    -----
    The trunk is ``torchvision.models.vgg19_bn(weights=None).features``: nothing is downloaded, and the
    parameters are random until a checkpoint is loaded. Built under ``torch.device("meta")`` it allocates
    nothing (how :func:`load_3dbbox_checkpoint` builds it before assigning the checkpoint's tensors).
    """

    def __init__(self, bins: int = N_BINS):
        super().__init__()
        from torchvision.models import vgg19_bn   # torchvision is only needed for this family

        if not isinstance(bins, int) or bins < 2:
            raise ValueError(f"bins={bins!r}: allowed integers ≥ 2")
        self.bins = bins
        self.features = vgg19_bn(weights=None).features
        self.orientation = _head(256, 2 * bins)
        self.confidence = _head(256, bins)
        self.dimension = _head(512, 3)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Heads of a batch of normalised crops.

        Parameters
        ----------
        x : torch.Tensor, shape (B, 3, 224, 224)
            Crops as :func:`normalise_bgr_crops` makes them.

        Returns
        -------
        orientation : torch.Tensor, shape (B, bins, 2)
            Unit ``(cos, sin)`` per bin.
        confidence : torch.Tensor, shape (B, bins)
            Bin logits.
        dims_residual : torch.Tensor, shape (B, 3)
            ``(h, w, l)`` minus the class average, m.
        """
        if x.ndim != 4 or tuple(x.shape[1:]) != (3, *CROP_HW_PX):
            raise ValueError(f"input: expected shape (B, 3, {CROP_HW_PX[0]}, {CROP_HW_PX[1]}), got {tuple(x.shape)}")
        f = self.features(x).reshape(x.shape[0], N_FLAT)
        o = F.normalize(self.orientation(f).view(-1, self.bins, 2), dim=2)
        return o, self.confidence(f), self.dimension(f)


@lru_cache(maxsize=4)
def expected_state_shapes(bins: int = N_BINS) -> dict[str, tuple[int, ...]]:
    """Every ``state_dict`` key of :class:`KittiVggNet` and its shape (built on the meta device: no memory, no init).

    Parameters
    ----------
    bins : int

    Returns
    -------
    dict
        ``{key: shape}`` in the network's order (``features.*`` with BatchNorm buffers, then the heads).
    """
    with torch.device("meta"):
        net = KittiVggNet(bins)
    return {k: tuple(v.shape) for k, v in net.state_dict().items()}


def _fmt(keys, n: int = 3) -> str:
    keys = list(keys)
    more = f" (+{len(keys) - n} more)" if len(keys) > n else ""
    return ", ".join(keys[:n]) + more


def read_torch_file(path, what: str = "3D box weights"):
    """``torch.load(path, map_location="cpu", weights_only=True)`` with one-line :class:`WeightsError` s.

    Parameters
    ----------
    path : str or Path
    what : str
        How the message names the file.

    Raises
    ------
    WeightsError
        The file is missing, not a file, empty, or not a readable torch file (corrupt, truncated, or
        holding objects other than tensors and plain containers).
    """
    path = Path(path)
    if not path.exists():
        raise WeightsError(f"{what} {path}: file not found")
    if not path.is_file():
        raise WeightsError(f"{what} {path}: not a file")
    if path.stat().st_size == 0:
        raise WeightsError(f"{what} {path}: empty file")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        msg = " ".join(str(exc).split())[:200]
        raise WeightsError(f"{what} {path}: not a readable torch file ({type(exc).__name__}: {msg})") from exc


def check_3dbbox_state_dict(state: dict, path) -> None:
    """Refuse a ``model_state_dict`` that does not fit :class:`KittiVggNet` with two bins.

    Parameters
    ----------
    state : dict
        ``{key: tensor}``.
    path : str or Path
        Named in the message.

    Raises
    ------
    WeightsError
        One line naming the file and the first offending keys: non-tensor values, a bin count other than
        2, missing keys, unexpected keys, or shapes that differ from :func:`expected_state_shapes`.
    """
    where = f"3D-BoundingBox checkpoint {path}"
    not_tensors = [k for k, v in state.items() if not isinstance(v, torch.Tensor)]
    if not_tensors:
        raise WeightsError(f"{where}: model_state_dict values must be tensors; not for {_fmt(not_tensors)}")
    conf = state.get("confidence.6.weight")
    orient = state.get("orientation.6.weight")
    if conf is not None and conf.ndim == 2 and conf.shape[0] != N_BINS:
        raise WeightsError(f"{where}: bins={conf.shape[0]} (confidence.6.weight {tuple(conf.shape)}); "
                           f"only {N_BINS} bins are supported")
    if orient is not None and orient.ndim == 2 and orient.shape[0] != 2 * N_BINS:
        raise WeightsError(f"{where}: bins={orient.shape[0] / 2:g} (orientation.6.weight {tuple(orient.shape)}); "
                           f"only {N_BINS} bins are supported")
    expected = expected_state_shapes(N_BINS)
    missing = [k for k in expected if k not in state]
    unexpected = [k for k in state if k not in expected]
    wrong = [f"{k} {tuple(state[k].shape)} (expected {expected[k]})" for k in expected
             if k in state and tuple(state[k].shape) != expected[k]]
    problems = []
    if missing:
        problems.append(f"missing keys {_fmt(missing)}")
    if unexpected:
        problems.append(f"unexpected keys {_fmt(unexpected)}")
    if wrong:
        problems.append(f"shape mismatch {_fmt(wrong, 2)}")
    if problems:
        hint = ""
        if unexpected and all(k.startswith("module.") for k in unexpected):
            hint = " (saved from nn.DataParallel: strip the 'module.' prefix)"
        raise WeightsError(f"{where}: does not fit the repository's VGG19-bn Model with {N_BINS} bins: "
                           + "; ".join(problems) + hint)


def _all_finite(t: torch.Tensor) -> bool:
    """Whether every value is finite: a finite sum proves it (NaN or ±inf would propagate); only when the sum
    is not finite (NaN, inf, or an overflow of finite values) is each value checked (``isfinite`` is ~15×
    slower than a sum on this CPU)."""
    return bool(torch.isfinite(t.sum())) or bool(torch.isfinite(t).all())


def net_from_checkpoint(blob, path) -> KittiVggNet:
    """The network of an already read checkpoint (see :func:`load_3dbbox_checkpoint`)."""
    where = f"3D-BoundingBox checkpoint {path}"
    if not isinstance(blob, dict):
        raise WeightsError(f"{where}: expected a dict with 'model_state_dict', got {type(blob).__name__}")
    if "model_state_dict" not in blob:
        raise WeightsError(f"{where}: the dict has no 'model_state_dict' (keys: {_fmt(map(str, blob), 5)})")
    state = blob["model_state_dict"]
    if not isinstance(state, dict):
        raise WeightsError(f"{where}: model_state_dict is a {type(state).__name__}, expected a dict of tensors")
    check_3dbbox_state_dict(state, path)
    with torch.device("meta"):
        net = KittiVggNet(N_BINS)
    tensors = {k: (v.float() if v.is_floating_point() else v).contiguous() for k, v in state.items()}
    net.load_state_dict(tensors, strict=True, assign=True)
    bad = [k for k, v in tensors.items() if v.is_floating_point() and not _all_finite(v)]
    if bad:
        raise WeightsError(f"{where}: non-finite values in {_fmt(bad)}")
    return net.eval()


def load_3dbbox_checkpoint(path) -> KittiVggNet:
    """Read a skhadem/3D-BoundingBox checkpoint into :class:`KittiVggNet` (eval mode, float32, CPU).

    Parameters
    ----------
    path : str or Path
        ``torch.save`` of a dict with ``model_state_dict`` (other entries are ignored).

    Returns
    -------
    KittiVggNet

    Raises
    ------
    WeightsError
        One line naming the file: missing, empty or unreadable file; not a dict; no ``model_state_dict``;
        bins ≠ 2; missing or unexpected keys; shape mismatches (the first few of each are named);
        non-finite parameters.
    """
    return net_from_checkpoint(read_torch_file(path, "3D-BoundingBox checkpoint"), path)


# ---------------------------------------------------------------------------------------- input
def crop_boxes_bgr(rgb: np.ndarray, boxes_px: np.ndarray) -> np.ndarray:
    """224×224 BGR crops of the boxes, cut and resized as the repository does (see the module notes).

    Parameters
    ----------
    rgb : numpy.ndarray, shape (H, W, 3), uint8
        Frame, RGB (the project's order; converted to the repository's BGR here).
    boxes_px : numpy.ndarray, shape (N, 4)
        ``(x_min, y_min, x_max, y_max)``, px. Rounded to whole pixels; the crop includes both end rows and
        columns, clipped to the image (at least one pixel).

    Returns
    -------
    numpy.ndarray, shape (N, 224, 224, 3), uint8, BGR
    """
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"rgb: expected an H×W×3 uint8 image, got shape {img.shape} dtype {img.dtype}")
    b = np.asarray(boxes_px, dtype=float).reshape(-1, 4)
    H, W = img.shape[:2]
    out = np.zeros((len(b), *CROP_HW_PX, 3), dtype=np.uint8)
    for i, (x1, y1, x2, y2) in enumerate(b):
        xa = min(max(int(round(x1)), 0), W - 1)
        ya = min(max(int(round(y1)), 0), H - 1)
        xb = min(max(int(round(x2)), xa), W - 1)
        yb = min(max(int(round(y2)), ya), H - 1)
        patch = np.ascontiguousarray(img[ya:yb + 1, xa:xb + 1, ::-1])          # RGB → BGR
        out[i] = cv2.resize(patch, (CROP_HW_PX[1], CROP_HW_PX[0]), interpolation=cv2.INTER_CUBIC)
    return out


def normalise_bgr_crops(crops_bgr_uint8) -> torch.Tensor:
    """uint8 BGR crops (N, 224, 224, 3) → float tensor (N, 3, 224, 224): ``(x / 255 − mean[c]) / std[c]``
    with :data:`IMAGENET_MEAN` / :data:`IMAGENET_STD` on channels 0, 1, 2 (B, G, R) — as the repository."""
    t = torch.as_tensor(np.ascontiguousarray(crops_bgr_uint8))
    if t.ndim != 4 or t.shape[3] != 3:
        raise ValueError(f"crops: expected shape (N, h, w, 3), got {tuple(t.shape)}")
    x = t.permute(0, 3, 1, 2).float().div_(255.0)
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    return (x - mean) / std


# ---------------------------------------------------------------------------------------- estimator
@dataclass
class KittiBox3DEstimator(Box3DInference):
    """3D boxes of pedestrians with a skhadem/3D-BoundingBox network (interface of ``Box3DEstimator``).

    Parameters
    ----------
    net : KittiVggNet
        The network (put in eval mode here); two bins.
    mean_dims_hwl_m : tuple of float
        Class average added to the dimension residual, m (default: KITTI pedestrian).
    class_name : str
        ``"pedestrian"``.
    horizontal : {"sides", "center"}
        Solver variant for untruncated boxes; default ``"sides"``, the paper's four-side constraint.
    refine_iters : int
        Re-solves with the ray through the solved centre (≥ 0).
    truncation_margin_px : float
        Distance from the image border below which a box side counts as cut, px.
    info : ModelInfo or None
        The checkpoint it was read from (set by :meth:`load` and :func:`perception.box3d.loading.open_box3d`).
    """

    net: KittiVggNet
    mean_dims_hwl_m: tuple = PEDESTRIAN_MEAN_DIMS_HWL_M
    class_name: str = CLASS_NAME
    horizontal: str = "sides"
    refine_iters: int = 1
    truncation_margin_px: float = 2.0
    info: ModelInfo | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        if not isinstance(self.net, KittiVggNet):
            raise TypeError(f"net: expected a KittiVggNet, got {type(self.net).__name__}")
        if self.net.bins != N_BINS:
            raise ValueError(f"net.bins={self.net.bins}: only {N_BINS} bins are supported")
        self.mean_dims_hwl_m = check_mean_dims(self.mean_dims_hwl_m)
        self._check_runtime_options()
        self.multibin = MultiBin(N_BINS, OVERLAP_RAD)
        self.net.eval()

    @classmethod
    def from_checkpoint(cls, blob, path, **kwargs) -> KittiBox3DEstimator:
        """An estimator around an already read checkpoint ``blob`` of the file ``path`` (``.info`` set)."""
        path = Path(path)
        est = cls(net_from_checkpoint(blob, path), **kwargs)
        est.info = ModelInfo(role="box3d", path=str(path.resolve()), sha256=file_sha256(path), family=FAMILY,
                             input_hw_px=CROP_HW_PX, class_name=est.class_name, class_index=-1)
        return est

    @classmethod
    def load(cls, path, **kwargs) -> KittiBox3DEstimator:
        """Read a checkpoint (:func:`load_3dbbox_checkpoint`'s checks); ``kwargs`` are run-time options.

        Raises
        ------
        WeightsError
            See :func:`load_3dbbox_checkpoint`.
        """
        return cls.from_checkpoint(read_torch_file(path, "3D-BoundingBox checkpoint"), path, **kwargs)

    @classmethod
    def untrained(cls, seed: int = 0, **kwargs) -> KittiBox3DEstimator:
        """An estimator around a randomly initialised network (``torch.manual_seed(seed)``), for tests."""
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            net = KittiVggNet(N_BINS)
        return cls(net, **kwargs)

    @property
    def crop_hw_px(self) -> tuple[int, int]:
        """Input crop size (H, W) of the network, px: (224, 224)."""
        return CROP_HW_PX

    def copy(self) -> KittiBox3DEstimator:
        """An independent copy (network included)."""
        return copy.deepcopy(self)

    def predict_crops(self, crops_bgr_uint8: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Network outputs for BGR crops already cut to 224×224 (:func:`crop_boxes_bgr`).

        Parameters
        ----------
        crops_bgr_uint8 : numpy.ndarray, shape (N, 224, 224, 3), uint8, BGR

        Returns
        -------
        dims_hwl_m : numpy.ndarray, shape (N, 3)
            Class average plus residual, each ≥ 0.05 m.
        alpha_rad : numpy.ndarray, shape (N,)
            In [−π, π).
        bin_confidence : numpy.ndarray, shape (N,)
            Softmax probability of the chosen bin.
        """
        return self._predict_normalised(crops_bgr_uint8, "crops_bgr_uint8", normalise_bgr_crops)

    def _crop(self, img: np.ndarray, boxes_px: np.ndarray) -> np.ndarray:
        """:func:`crop_boxes_bgr` (BGR, as the repository)."""
        return crop_boxes_bgr(img, boxes_px)


__all__ = ["KittiVggNet", "KittiBox3DEstimator", "load_3dbbox_checkpoint", "expected_state_shapes",
           "check_3dbbox_state_dict", "crop_boxes_bgr", "normalise_bgr_crops", "read_torch_file",
           "PEDESTRIAN_MEAN_DIMS_HWL_M", "CROP_HW_PX", "FAMILY", "CLASS_NAME"]
