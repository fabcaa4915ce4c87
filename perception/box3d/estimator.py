"""Monocular 3D boxes of detected pedestrians (Mousavian et al. 2017): CNN + 2D–3D constraint.

Per 2D box (from a detector): the crop goes through :class:`perception.box3d.net.Box3DNet`, which gives
the dimensions (class mean + residual) and the observation angle ``alpha`` (MultiBin); the global yaw is
``alpha + theta_ray`` with ``theta_ray`` the ray angle of the box; then
:func:`perception.box3d.solver.solve_translation` places the box so that its projection fits the 2D box.
``theta_ray`` is first taken through the 2D box's centre column and then (``refine_iters`` times)
through the solved 3D centre, which is how ``alpha`` is defined in the labels.

Boxes touching the image border (``truncated``) are solved with the four-side constraint over the sides
that are not cut, when three remain; otherwise with all four (the answer is then unreliable, and the
flag says so).

Weights file (``torch.save`` of a plain dict, loaded with ``weights_only=True``)::

    format           "mkz-box3d/1"
    class_name       "person"
    net_config       Box3DNet constructor arguments (n_bins, crop_hw_px, widths, fc)
    state_dict       the network's parameters and buffers
    overlap_rad      MultiBin overlap
    mean_dims_hwl_m  class-average (h, w, l), m
    runtime          default run-time options (horizontal, refine_iters, truncation_margin_px)
    metadata         training settings and metrics (JSON-like)
"""
from __future__ import annotations

import copy
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from perception.box3d.net import Box3DNet, crop_boxes, normalise_crops
from perception.box3d.solver import (
    global_yaw_rad,
    solve_translation,
    theta_ray_rad,
    truncated_sides,
)
from perception.camera_model import PinholeCamera
from perception.errors import WeightsError
from perception.box3d.multibin import MultiBin
from perception.model_info import ModelInfo, file_sha256

FORMAT_TAG = "mkz-box3d/1"
"""Format tag of :class:`Box3DEstimator` weights files."""

DEFAULT_MEAN_DIMS_HWL_M = (1.60, 0.44, 0.64)
"""Fallback class-average person dimensions, m (mean of the twin's training labels, adults and children)."""

_MIN_DIM_M = 0.05


@dataclass(frozen=True)
class Box3D:
    """One estimated 3D box (OpenCV camera frame: x right, y down, z forward; KITTI angles).

    Attributes
    ----------
    box_px : numpy.ndarray, shape (4,)
        The 2D box it was estimated from, ``(x_min, y_min, x_max, y_max)``, px.
    dims_hwl_m : numpy.ndarray, shape (3,)
        Height, width, length, m.
    alpha_rad : float
        Observation angle, rad, [−π, π).
    rotation_y_rad : float
        Global yaw about the camera's y axis, rad, [−π, π).
    center_cam_m : numpy.ndarray, shape (3,)
        Box centre, m.
    distance_m : float
        ``‖center_cam_m‖``, m.
    depth_m : float
        ``center_cam_m[2]``, m.
    truncated : bool
        The 2D box touches the image border.
    residual_px : float
        Fit of the solved box's projection to the 2D box (RMS over the used sides), px.
    bin_confidence : float
        Softmax probability of the chosen orientation bin.
    """

    box_px: np.ndarray
    dims_hwl_m: np.ndarray
    alpha_rad: float
    rotation_y_rad: float
    center_cam_m: np.ndarray
    distance_m: float
    depth_m: float
    truncated: bool
    residual_px: float
    bin_confidence: float

    @property
    def residual(self) -> float:
        """Alias of :attr:`residual_px`."""
        return self.residual_px


def _jsonable(obj):
    """A JSON round trip (plain lists / dicts / numbers / strings only, as ``weights_only`` loading needs)."""
    return json.loads(json.dumps(obj, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


class Box3DInference:
    """What every 3D-box estimator shares: run-time option checks, the network pass of its crops,
    :meth:`solve` and :meth:`estimate`.

    A subclass (a dataclass) provides ``net`` (returning orientation, bin logits and dimension residual),
    ``multibin``, ``mean_dims_hwl_m``, ``horizontal``, ``refine_iters``, ``truncation_margin_px``,
    :attr:`crop_hw_px`, ``predict_crops`` and the crop hook :meth:`_crop`.
    """

    def _check_runtime_options(self) -> None:
        """ValueError unless ``horizontal``, ``refine_iters`` and ``truncation_margin_px`` are allowed values."""
        if self.horizontal not in ("sides", "center"):
            raise ValueError(f"horizontal={self.horizontal!r}: allowed 'sides' or 'center'")
        if not isinstance(self.refine_iters, int) or self.refine_iters < 0:
            raise ValueError(f"refine_iters={self.refine_iters!r}: allowed integers ≥ 0")
        if not (math.isfinite(self.truncation_margin_px) and self.truncation_margin_px >= 0):
            raise ValueError(f"truncation_margin_px={self.truncation_margin_px!r}: allowed range [0, inf) px")

    def _crop(self, img: np.ndarray, boxes_px: np.ndarray) -> np.ndarray:
        """The network's uint8 crops ``(N, H, W, 3)`` of validated boxes in a validated frame (per class)."""
        raise NotImplementedError

    def _predict_normalised(self, crops_uint8, arg_name: str, normalise) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``predict_crops``'s body: check the crops (``arg_name`` names them in the message), run the net on
        ``normalise(crops)`` and decode (:func:`decode_head_outputs`)."""
        crops = np.asarray(crops_uint8)
        hw = self.crop_hw_px
        if crops.ndim != 4 or tuple(crops.shape[1:]) != (*hw, 3) or crops.dtype != np.uint8:
            raise ValueError(f"{arg_name}: expected (N, {hw[0]}, {hw[1]}, 3) uint8, "
                             f"got {crops.shape} {crops.dtype}")
        if len(crops) == 0:
            return np.zeros((0, 3)), np.zeros(0), np.zeros(0)
        self.net.eval()
        with torch.inference_mode():
            orient, conf, dres = self.net(normalise(crops))
        return decode_head_outputs(orient, conf, dres, self.mean_dims_hwl_m, self.multibin)

    def solve(self, box_px, dims_hwl_m, alpha_rad: float, camera: PinholeCamera) -> tuple:
        """Place one box given its dimensions and observation angle (:func:`solve_box` with this estimator's
        run-time options).

        Returns
        -------
        tuple
            ``(TranslationSolution, rotation_y_rad, truncated)``.
        """
        return solve_box(box_px, dims_hwl_m, alpha_rad, camera, horizontal=self.horizontal,
                         refine_iters=self.refine_iters, truncation_margin_px=self.truncation_margin_px)

    def estimate(self, rgb: np.ndarray, boxes: np.ndarray, camera: PinholeCamera) -> list[Box3D]:
        """3D boxes of the 2D boxes in one frame.

        Parameters
        ----------
        rgb : numpy.ndarray, shape (H, W, 3), uint8
            The frame (RGB), of the camera's size.
        boxes : numpy.ndarray, shape (N, 4)
            2D boxes ``(x_min, y_min, x_max, y_max)``, px (pixel edges as bounds).
        camera : PinholeCamera
            Intrinsics of the frame.

        Returns
        -------
        list of Box3D
            One per box, in order.
        """
        img, b = check_frame_and_boxes(rgb, boxes, camera)
        if len(b) == 0:
            return []
        dims, alpha, prob = self.predict_crops(self._crop(img, b))
        out = []
        for i in range(len(b)):
            solved = self.solve(b[i], dims[i], float(alpha[i]), camera)
            out.append(box3d_from_prediction(b[i], dims[i], float(alpha[i]), float(prob[i]), *solved))
        return out


@dataclass
class Box3DEstimator(Box3DInference):
    """Dimensions, orientation and position of pedestrians from their 2D boxes.

    Parameters
    ----------
    net : Box3DNet
        The network (put in eval mode here).
    mean_dims_hwl_m : tuple of float
        Class-average (h, w, l), m, each > 0.
    overlap_rad : float
        MultiBin overlap the net was trained with, rad.
    class_name : str
        Object class (``"person"``).
    metadata : dict
        Training settings and metrics (saved with the weights).
    horizontal : {"sides", "center"}
        Solver variant for untruncated boxes (see :func:`perception.box3d.solver.solve_translation`).
    refine_iters : int
        Re-solves with the ray through the solved centre (≥ 0).
    truncation_margin_px : float
        Distance from the image border below which a box side counts as cut, px.
    info : ModelInfo or None
        The weights file it was read from (set by :meth:`load`; ``None`` for an estimator built in memory).
    """

    net: Box3DNet
    mean_dims_hwl_m: tuple = DEFAULT_MEAN_DIMS_HWL_M
    overlap_rad: float = 0.1
    class_name: str = "person"
    metadata: dict = field(default_factory=dict)
    horizontal: str = "sides"
    refine_iters: int = 1
    truncation_margin_px: float = 2.0
    info: ModelInfo | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        if not isinstance(self.net, Box3DNet):
            raise TypeError(f"net: expected a Box3DNet, got {type(self.net).__name__}")
        self.mean_dims_hwl_m = check_mean_dims(self.mean_dims_hwl_m)
        self.multibin = MultiBin(self.net.n_bins, float(self.overlap_rad))
        self._check_runtime_options()
        self.net.eval()

    # ---------------------------------------------------------------- construction and files
    @classmethod
    def untrained(cls, seed: int = 0, n_bins: int = 2, crop_hw_px: tuple[int, int] = (64, 32),
                  widths: tuple[int, ...] = (16, 32, 64, 128), fc: int = 256, overlap_rad: float = 0.1,
                  mean_dims_hwl_m: tuple = DEFAULT_MEAN_DIMS_HWL_M, **kwargs) -> Box3DEstimator:
        """An estimator around a freshly initialised network (``torch.manual_seed(seed)``), for tests."""
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            net = Box3DNet(n_bins=n_bins, crop_hw_px=crop_hw_px, widths=widths, fc=fc)
        return cls(net, mean_dims_hwl_m=mean_dims_hwl_m, overlap_rad=overlap_rad, **kwargs)

    @property
    def crop_hw_px(self) -> tuple[int, int]:
        """Input crop size (H, W) of the network, px."""
        return self.net.crop_hw_px

    def save(self, path) -> Path:
        """Write the weights file (see the module notes); returns its path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        blob = {"format": FORMAT_TAG, "class_name": self.class_name, "net_config": self.net.config(),
                "state_dict": {k: v.detach().cpu().clone() for k, v in self.net.state_dict().items()},
                "overlap_rad": float(self.overlap_rad), "mean_dims_hwl_m": list(self.mean_dims_hwl_m),
                "runtime": {"horizontal": self.horizontal, "refine_iters": int(self.refine_iters),
                            "truncation_margin_px": float(self.truncation_margin_px)},
                "metadata": _jsonable(self.metadata)}
        tmp = path.with_name(path.name + ".tmp")
        torch.save(blob, tmp)
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path, expected_class: str = "person", **kwargs) -> Box3DEstimator:
        """Read a weights file written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
        expected_class : str
            The class the file must be for.
        **kwargs
            Run-time options (``horizontal``, ``refine_iters``, ``truncation_margin_px``); default: the
            ones stored in the file.

        Raises
        ------
        WeightsError
            Missing, unreadable or corrupt file, wrong format tag or class, or parameters that do not fit
            the stored network configuration; the message names the file.
        """
        path = Path(path)
        if not path.is_file():
            raise WeightsError(f"3D box weights {path}: file not found")
        try:
            blob = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:
            raise WeightsError(f"3D box weights {path}: not a readable torch file ({type(exc).__name__}: "
                               f"{str(exc)[:200]})") from exc
        if not isinstance(blob, dict):
            raise WeightsError(f"3D box weights {path}: expected a dict with format {FORMAT_TAG!r}, "
                               f"got {type(blob).__name__}")
        if blob.get("format") != FORMAT_TAG:
            raise WeightsError(f"3D box weights {path}: format tag {blob.get('format')!r}, expected {FORMAT_TAG!r}")
        if blob.get("class_name") != expected_class:
            raise WeightsError(f"3D box weights {path}: class {blob.get('class_name')!r}, "
                               f"expected {expected_class!r}")
        missing = {"net_config", "state_dict", "overlap_rad", "mean_dims_hwl_m"} - set(blob)
        if missing:
            raise WeightsError(f"3D box weights {path}: lacks {sorted(missing)}")
        try:
            cfg = dict(blob["net_config"])
            cfg["crop_hw_px"] = tuple(cfg["crop_hw_px"])
            cfg["widths"] = tuple(cfg["widths"])
            net = Box3DNet(**cfg)
            net.load_state_dict(blob["state_dict"])
            runtime = {k: v for k, v in dict(blob.get("runtime") or {}).items()
                       if k in ("horizontal", "refine_iters", "truncation_margin_px")}
            runtime.update(kwargs)
            est = cls(net, mean_dims_hwl_m=tuple(blob["mean_dims_hwl_m"]), overlap_rad=float(blob["overlap_rad"]),
                      class_name=blob["class_name"], metadata=dict(blob.get("metadata") or {}), **runtime)
        except (TypeError, ValueError, KeyError, RuntimeError) as exc:
            raise WeightsError(f"3D box weights {path}: does not describe a valid network "
                               f"({type(exc).__name__}: {str(exc)[:300]})") from exc
        est.info = ModelInfo(role="box3d", path=str(path.resolve()), sha256=file_sha256(path), family="twin-box3d",
                             input_hw_px=est.crop_hw_px, class_name=est.class_name, class_index=-1)
        return est

    def copy(self) -> Box3DEstimator:
        """An independent copy (network included)."""
        return copy.deepcopy(self)

    # ---------------------------------------------------------------- inference
    def predict_crops(self, crops_uint8: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Network outputs for crops already cut to :attr:`crop_hw_px`.

        Parameters
        ----------
        crops_uint8 : numpy.ndarray, shape (N, H, W, 3), uint8

        Returns
        -------
        dims_hwl_m : numpy.ndarray, shape (N, 3)
        alpha_rad : numpy.ndarray, shape (N,)
        bin_confidence : numpy.ndarray, shape (N,)
            Softmax probability of the chosen bin.
        """
        return self._predict_normalised(crops_uint8, "crops_uint8", normalise_crops)

    def _crop(self, img: np.ndarray, boxes_px: np.ndarray) -> np.ndarray:
        """:func:`perception.box3d.net.crop_boxes` at :attr:`crop_hw_px`."""
        return crop_boxes(img, boxes_px, self.crop_hw_px)


# ---------------------------------------------------------------- shared by every 3D-box estimator
def check_mean_dims(mean_dims_hwl_m) -> tuple[float, float, float]:
    """Class-average ``(h, w, l)`` as a tuple of floats; ValueError unless 3 finite values > 0 m."""
    d = np.asarray(mean_dims_hwl_m, dtype=float)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise ValueError(f"mean_dims_hwl_m={mean_dims_hwl_m!r}: allowed 3 values in (0, inf) m")
    return tuple(float(v) for v in d)


def decode_head_outputs(orient, conf, dres, mean_dims_hwl_m, multibin: MultiBin
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A Mousavian-style network's outputs → dimensions, observation angle and bin confidence (float64).

    Parameters
    ----------
    orient : torch.Tensor, shape (N, bins, 2)
        Unit ``(cos, sin)`` per bin.
    conf : torch.Tensor, shape (N, bins)
        Bin logits.
    dres : torch.Tensor, shape (N, 3)
        ``(h, w, l)`` residual from the class average, m.
    mean_dims_hwl_m : sequence of float
        The class average, m.
    multibin : MultiBin
        The bin layout the network was trained with.

    Returns
    -------
    dims_hwl_m : numpy.ndarray, shape (N, 3)
        Class average plus residual, each ≥ 0.05 m.
    alpha_rad : numpy.ndarray, shape (N,)
        :meth:`perception.box3d.multibin.MultiBin.decode` of the most confident bin.
    bin_confidence : numpy.ndarray, shape (N,)
        Softmax probability of the chosen bin.
    """
    orient, conf, dres = orient.double().numpy(), conf.double().numpy(), dres.double().numpy()
    dims = np.maximum(np.asarray(mean_dims_hwl_m)[None, :] + dres, _MIN_DIM_M)
    alpha = np.atleast_1d(multibin.decode(conf, orient))
    e = np.exp(conf - conf.max(axis=1, keepdims=True))
    prob = (e / e.sum(axis=1, keepdims=True)).max(axis=1)
    return dims, alpha, prob


def check_frame_and_boxes(rgb, boxes, camera: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
    """Validate one frame and its 2D boxes (the input of every estimator's ``estimate``).

    Parameters
    ----------
    rgb : numpy.ndarray, shape (H, W, 3), uint8
        The frame, of the camera's size.
    boxes : array_like, shape (N, 4)
        ``(x_min, y_min, x_max, y_max)``, px.
    camera : PinholeCamera

    Returns
    -------
    img : numpy.ndarray, shape (H, W, 3), uint8
    boxes_px : numpy.ndarray, shape (N, 4), float
        ``(0, 4)`` when there are no boxes.

    Raises
    ------
    ValueError
        Wrong image shape or dtype, image size other than the camera's, malformed or empty-area boxes.
    """
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"rgb: expected an H×W×3 uint8 image, got shape {img.shape} dtype {img.dtype}")
    if img.shape[:2] != (camera.height_px, camera.width_px):
        raise ValueError(f"rgb: size {img.shape[1]}×{img.shape[0]} px does not match the camera's "
                         f"{camera.width_px}×{camera.height_px} px")
    b = np.asarray(boxes, dtype=float)
    if b.size == 0:
        return img, np.zeros((0, 4))
    if b.ndim != 2 or b.shape[1] != 4:
        raise ValueError(f"boxes: expected shape (N, 4) xyxy px, got {b.shape}")
    if not np.all(np.isfinite(b)) or np.any(b[:, 2] <= b[:, 0]) or np.any(b[:, 3] <= b[:, 1]):
        raise ValueError("boxes: allowed finite xyxy boxes with x_max > x_min and y_max > y_min")
    return img, b


def solve_box(box_px, dims_hwl_m, alpha_rad: float, camera: PinholeCamera, horizontal: str = "sides",
              refine_iters: int = 1, truncation_margin_px: float = 2.0) -> tuple:
    """Place one box from its 2D box, dimensions and observation angle (the path every estimator uses).

    The global yaw is ``alpha + theta_ray`` with ``theta_ray`` first through the 2D box's centre column
    (:func:`perception.box3d.solver.theta_ray_rad`, principal point ``cx``), then ``refine_iters`` times
    through the solved centre; each time :func:`perception.box3d.solver.solve_translation` places the box.
    Sides within ``truncation_margin_px`` of the image border are dropped when three usable sides remain.

    Parameters
    ----------
    box_px : array_like, shape (4,)
        ``(x_min, y_min, x_max, y_max)``, px.
    dims_hwl_m : array_like, shape (3,)
        Height, width, length, m.
    alpha_rad : float
        Observation angle, rad.
    camera : PinholeCamera
    horizontal : {"sides", "center"}
        Solver variant for untruncated boxes.
    refine_iters : int
        Re-solves with the ray through the solved centre.
    truncation_margin_px : float
        Distance from the image border below which a side counts as cut, px.

    Returns
    -------
    tuple
        ``(TranslationSolution, rotation_y_rad, truncated)``.
    """
    box = np.asarray(box_px, dtype=float)
    cut = truncated_sides(box, camera.width_px, camera.height_px, truncation_margin_px)
    K, P = camera.K, camera.P
    if cut.any():
        keep = ~cut
        ok = keep.sum() >= 3 and (keep[0] or keep[2]) and (keep[1] or keep[3])
        kw = {"sides_used": keep if ok else None, "horizontal": "sides"}
    else:
        kw = {"horizontal": horizontal}
    ray = theta_ray_rad(0.5 * (box[0] + box[2]), K)
    ry = global_yaw_rad(alpha_rad, ray)
    sol = solve_translation(box, dims_hwl_m, ry, P, **kw)
    for _ in range(refine_iters):
        if not math.isfinite(sol.residual_px) or sol.center_cam_m[2] <= 0:
            break
        ray = math.atan2(sol.center_cam_m[0], sol.center_cam_m[2])
        ry = global_yaw_rad(alpha_rad, ray)
        sol = solve_translation(box, dims_hwl_m, ry, P, **kw)
    return sol, ry, bool(cut.any())


def box3d_from_prediction(box_px, dims_hwl_m, alpha_rad: float, bin_confidence: float, solution,
                          rotation_y_rad: float, truncated: bool) -> Box3D:
    """A :class:`Box3D` from a network's prediction and :func:`solve_box`'s answer ``(solution, ry, cut)``."""
    return Box3D(np.array(box_px, dtype=float), np.array(dims_hwl_m, dtype=float), float(alpha_rad),
                 float(rotation_y_rad), solution.center_cam_m, solution.distance_m, solution.depth_m,
                 bool(truncated), solution.residual_px, float(bin_confidence))
