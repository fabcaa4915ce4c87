"""Compact CNN of the Mousavian et al. (2017) 3D box method, trained from scratch (torch).

Input: the RGB crop of a 2D box warped to a fixed ``crop_hw_px`` (default 96×48, H×W, for upright
pedestrians) and normalised by :func:`normalise_crops`. A small VGG-like trunk (3×3 conv + BatchNorm +
ReLU, max-pool between stages) ends at 1/16 resolution; its flattened map feeds one shared
fully connected layer and three heads, as in the paper:

* ``orientation`` — per bin ``(cos, sin)`` of the offset from the bin centre, L2-normalised;
* ``confidence`` — per bin logit;
* ``dimensions`` — residual ``(h, w, l)`` from the class-average dimensions, m.

:func:`box3d_loss` is the paper's multi-task loss
``w_dim·MSE(dims) + CE(conf) + w_orient·L_loc`` with ``L_loc = 1 − mean cos(Δθ)`` over the bins that
cover the true angle (the paper's ``−cos`` plus a constant, so the loss stays ≥ 0), ``w_dim = 0.6``,
``w_orient = 0.4``.

:func:`crop_boxes` cuts and resizes the crops of a frame (OpenCV, area interpolation when shrinking) —
the run-time path, also used for validation.
"""
from __future__ import annotations

import math

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

DEFAULT_CROP_HW_PX = (96, 48)
DEFAULT_WIDTHS = (16, 32, 64, 128)
DEFAULT_FC = 256

_MEAN = np.array([0.45, 0.45, 0.45], dtype=np.float32)
_STD = np.array([0.25, 0.25, 0.25], dtype=np.float32)


def _block(c_in: int, c_out: int) -> list[nn.Module]:
    return [nn.Conv2d(c_in, c_out, 3, padding=1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True)]


class Box3DNet(nn.Module):
    """Trunk plus orientation / confidence / dimension heads.

    Parameters
    ----------
    n_bins : int
        MultiBin bins (≥ 2).
    crop_hw_px : tuple of int
        Input crop height and width, px; each a multiple of 16 (four 2× pools).
    widths : tuple of int
        Channels of the four stages (stages 3 and 4 have two conv layers).
    fc : int
        Width of the shared fully connected layer and of each head's hidden layer.
    """

    def __init__(self, n_bins: int = 2, crop_hw_px: tuple[int, int] = DEFAULT_CROP_HW_PX,
                 widths: tuple[int, ...] = DEFAULT_WIDTHS, fc: int = DEFAULT_FC):
        super().__init__()
        if not isinstance(n_bins, int) or n_bins < 2:
            raise ValueError(f"n_bins={n_bins!r}: allowed integers ≥ 2")
        h, w = (int(v) for v in crop_hw_px)
        if h < 16 or w < 16 or h % 16 or w % 16:
            raise ValueError(f"crop_hw_px={tuple(crop_hw_px)!r}: allowed multiples of 16, each ≥ 16")
        if len(widths) != 4 or any(int(c) < 1 for c in widths):
            raise ValueError(f"widths={tuple(widths)!r}: allowed 4 positive channel counts")
        if int(fc) < 1:
            raise ValueError(f"fc={fc!r}: allowed range ≥ 1")
        self.n_bins, self.crop_hw_px = n_bins, (h, w)
        self.widths, self.fc = tuple(int(c) for c in widths), int(fc)
        c1, c2, c3, c4 = self.widths
        self.trunk = nn.Sequential(
            *_block(3, c1), nn.MaxPool2d(2),
            *_block(c1, c2), nn.MaxPool2d(2),
            *_block(c2, c3), *_block(c3, c3), nn.MaxPool2d(2),
            *_block(c3, c4), *_block(c4, c4), nn.MaxPool2d(2),
        )
        n_flat = c4 * (h // 16) * (w // 16)
        self.shared = nn.Sequential(nn.Flatten(), nn.Linear(n_flat, self.fc), nn.ReLU(inplace=True), nn.Dropout(0.2))
        half = max(1, self.fc // 2)
        self.orientation = nn.Sequential(nn.Linear(self.fc, half), nn.ReLU(inplace=True), nn.Linear(half, 2 * n_bins))
        self.confidence = nn.Sequential(nn.Linear(self.fc, half), nn.ReLU(inplace=True), nn.Linear(half, n_bins))
        self.dimensions = nn.Sequential(nn.Linear(self.fc, half), nn.ReLU(inplace=True), nn.Linear(half, 3))
        nn.init.zeros_(self.dimensions[-1].weight)
        nn.init.zeros_(self.dimensions[-1].bias)

    def config(self) -> dict:
        """Constructor arguments (stored in weights files)."""
        return {"n_bins": self.n_bins, "crop_hw_px": list(self.crop_hw_px), "widths": list(self.widths),
                "fc": self.fc}

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Heads of a batch of normalised crops.

        Parameters
        ----------
        x : torch.Tensor, shape (B, 3, H, W)

        Returns
        -------
        orientation : torch.Tensor, shape (B, n_bins, 2)
            Unit ``(cos, sin)`` per bin.
        confidence : torch.Tensor, shape (B, n_bins)
            Bin logits.
        dims_residual : torch.Tensor, shape (B, 3)
            ``(h, w, l)`` minus the class mean, m.
        """
        if x.ndim != 4 or x.shape[1] != 3 or tuple(x.shape[2:]) != self.crop_hw_px:
            raise ValueError(f"input: expected shape (B, 3, {self.crop_hw_px[0]}, {self.crop_hw_px[1]}), "
                             f"got {tuple(x.shape)}")
        f = self.shared(self.trunk(x))
        o = self.orientation(f).view(-1, self.n_bins, 2)
        o = F.normalize(o, dim=2, eps=1e-6)
        return o, self.confidence(f), self.dimensions(f)


def count_parameters(net: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in net.parameters() if p.requires_grad)


def box3d_loss(orientation: torch.Tensor, confidence: torch.Tensor, dims_residual: torch.Tensor,
               target_cos_sin: torch.Tensor, target_conf: torch.Tensor, target_mask: torch.Tensor,
               target_dims_residual: torch.Tensor, w_dim: float = 0.6, w_orient: float = 0.4
               ) -> tuple[torch.Tensor, dict]:
    """Multi-task loss of the paper.

    Parameters
    ----------
    orientation, confidence, dims_residual : torch.Tensor
        Network outputs, shapes (B, n_bins, 2), (B, n_bins), (B, 3).
    target_cos_sin : torch.Tensor, shape (B, n_bins, 2)
        ``(cos, sin)`` of the true offset from each bin centre (:meth:`perception.box3d.multibin.MultiBin.encode`).
    target_conf : torch.Tensor, shape (B, n_bins)
        One-hot bin target.
    target_mask : torch.Tensor of bool, shape (B, n_bins)
        Bins covering the true angle.
    target_dims_residual : torch.Tensor, shape (B, 3)
        True dimensions minus the class mean, m.
    w_dim, w_orient : float
        Weights of the dimension and orientation terms (paper: 0.6, 0.4).

    Returns
    -------
    loss : torch.Tensor
        Scalar total.
    parts : dict
        Float values of ``dims``, ``conf``, ``orient`` (the unweighted terms).
    """
    l_dim = F.mse_loss(dims_residual, target_dims_residual)
    l_conf = F.cross_entropy(confidence, target_conf.argmax(dim=1))
    cos_d = (orientation * target_cos_sin).sum(dim=2)                         # cos(θ_pred − θ_true) per bin
    m = target_mask.to(cos_d.dtype)
    l_orient = (((1.0 - cos_d) * m).sum(dim=1) / m.sum(dim=1).clamp_min(1.0)).mean()
    total = w_dim * l_dim + l_conf + w_orient * l_orient
    return total, {"dims": float(l_dim.detach()), "conf": float(l_conf.detach()), "orient": float(l_orient.detach())}


def crop_boxes(rgb: np.ndarray, boxes_px: np.ndarray, crop_hw_px: tuple[int, int]) -> np.ndarray:
    """Crops of the boxes, each warped to ``crop_hw_px`` (run-time and validation path).

    Parameters
    ----------
    rgb : numpy.ndarray, shape (H, W, 3), uint8
        Frame.
    boxes_px : numpy.ndarray, shape (N, 4)
        ``(x_min, y_min, x_max, y_max)``, px, pixel edges as bounds; clipped to the image and widened to
        at least one pixel.
    crop_hw_px : tuple of int
        Output crop height, width.

    Returns
    -------
    numpy.ndarray, shape (N, h, w, 3), uint8
    """
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"rgb: expected an H×W×3 uint8 image, got shape {img.shape} dtype {img.dtype}")
    b = np.asarray(boxes_px, dtype=float).reshape(-1, 4) if np.size(boxes_px) else np.zeros((0, 4))
    if not np.all(np.isfinite(b)):
        raise ValueError("boxes_px: allowed finite values")
    H, W = img.shape[:2]
    ch, cw = crop_hw_px
    out = np.empty((len(b), ch, cw, 3), dtype=np.uint8)
    for i, (x1, y1, x2, y2) in enumerate(b):
        xa = int(min(max(math.floor(x1), 0), W - 1))
        ya = int(min(max(math.floor(y1), 0), H - 1))
        xb = int(min(max(math.ceil(x2), xa + 1), W))
        yb = int(min(max(math.ceil(y2), ya + 1), H))
        patch = img[ya:yb, xa:xb]
        shrink = patch.shape[0] > ch or patch.shape[1] > cw
        out[i] = cv2.resize(patch, (cw, ch), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    return out


def normalise_crops(crops_uint8) -> torch.Tensor:
    """uint8 crops (N, h, w, 3) RGB, numpy or torch, → float tensor (N, 3, h, w), per-channel normalised."""
    t = torch.as_tensor(np.ascontiguousarray(crops_uint8) if isinstance(crops_uint8, np.ndarray) else crops_uint8)
    if t.ndim != 4 or t.shape[3] != 3:
        raise ValueError(f"crops: expected shape (N, h, w, 3), got {tuple(t.shape)}")
    x = t.permute(0, 3, 1, 2).float().div_(255.0)
    mean = torch.from_numpy(_MEAN).view(1, 3, 1, 1)
    std = torch.from_numpy(_STD).view(1, 3, 1, 1)
    return (x - mean) / std
