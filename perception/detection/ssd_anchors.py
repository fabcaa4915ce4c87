"""Anchors and box coder of the SSDLite person detector, at any input size.

The COCO SSDLite was trained at 300 × 300 with the Object Detection API's ``ssd_anchor_generator``
(6 layers, scales 0.2 … 0.95, aspect ratios 1, 2, 1/2, 3, 1/3 plus one interpolated scale; 3 anchors
in the lowest layer) and the Faster R-CNN box coder with scale factors 10, 10, 5, 5. Here the anchors
keep the **pixel** sizes they had at 300 px, so on a larger input the network looks at people of the
same pixel size as in its training, over a larger field (the convolutions do not care about the
image's extent). At a 300 × 300 input this reproduces the graph's own anchor constant exactly
(checked in ``tests/perception/detection/test_ssd_net.py``).

Boxes are ``[x0, y0, x1, y1]`` pixels of the network input. Pure numpy.
"""
from __future__ import annotations

import math

import numpy as np

TRAIN_SIDE_PX = 300
"""Input side the COCO model (and its anchor sizes) was trained at, px."""
MIN_SCALE, MAX_SCALE = 0.2, 0.95
"""Smallest and largest anchor scale, as fractions of :data:`TRAIN_SIDE_PX`."""
ASPECT_RATIOS = (1.0, 2.0, 0.5, 3.0, 1.0 / 3.0)
"""Width / height ratios of each cell's anchors (layers 1–5), plus one interpolated-scale square."""
N_LAYERS = 6
BOX_SCALE = (10.0, 10.0, 5.0, 5.0)
"""Faster R-CNN coder scale factors for (y, x, h, w)."""
LAYER0_STRIDES = 4
"""Stride-2 stages before feature map 0 (stride 16); each further map halves again."""


def layer_scales() -> list[float]:
    """The anchor scale of each layer (fractions of :data:`TRAIN_SIDE_PX`), plus 1.0 after the last."""
    s = [MIN_SCALE + (MAX_SCALE - MIN_SCALE) * k / (N_LAYERS - 1) for k in range(N_LAYERS)]
    return s + [1.0]


def cell_anchor_shapes() -> list[list[tuple[float, float]]]:
    """Per layer, the (scale, aspect ratio) of each anchor in a cell, in the graph's channel order."""
    s = layer_scales()
    out = []
    for k in range(N_LAYERS):
        if k == 0:
            out.append([(0.1, 1.0), (s[0], 2.0), (s[0], 0.5)])
        else:
            out.append([(s[k], ar) for ar in ASPECT_RATIOS] + [(math.sqrt(s[k] * s[k + 1]), 1.0)])
    return out


def feature_shapes(input_hw: tuple[int, int]) -> list[tuple[int, int]]:
    """(rows, cols) of each feature map for an input of ``input_hw`` px (TensorFlow ``SAME`` strides)."""
    h, w = int(input_hw[0]), int(input_hw[1])
    for _ in range(LAYER0_STRIDES):
        h, w = math.ceil(h / 2), math.ceil(w / 2)
    shapes = [(h, w)]
    for _ in range(N_LAYERS - 1):
        h, w = math.ceil(h / 2), math.ceil(w / 2)
        shapes.append((h, w))
    return shapes


def anchors(input_hw: tuple[int, int], pixel_sizes: bool = True) -> np.ndarray:
    """All anchors ``(A, 4)`` as ``[cx, cy, w, h]`` in input pixels: layer, then cell row-major, then anchor.

    Parameters
    ----------
    input_hw : (int, int)
        Network input (rows, cols), px.
    pixel_sizes : bool
        True: anchor sizes in pixels as at :data:`TRAIN_SIDE_PX` (the detector's choice); False: as
        fractions of the input's sides, as the Object Detection API does.
    """
    H, W = float(input_hw[0]), float(input_hw[1])
    out = []
    for (fh, fw), shapes in zip(feature_shapes(input_hw), cell_anchor_shapes()):
        cy = (np.arange(fh) + 0.5) * (H / fh)
        cx = (np.arange(fw) + 0.5) * (W / fw)
        gy, gx = np.meshgrid(cy, cx, indexing="ij")
        wh = []
        for scale, ar in shapes:
            if pixel_sizes:
                wh.append((scale * math.sqrt(ar) * TRAIN_SIDE_PX, scale / math.sqrt(ar) * TRAIN_SIDE_PX))
            else:
                wh.append((scale * math.sqrt(ar) * W, scale / math.sqrt(ar) * H))
        wh = np.array(wh)
        a = np.empty((fh, fw, len(shapes), 4))
        a[..., 0] = gx[..., None]
        a[..., 1] = gy[..., None]
        a[..., 2] = wh[:, 0]
        a[..., 3] = wh[:, 1]
        out.append(a.reshape(-1, 4))
    return np.concatenate(out, 0)


def decode(enc: np.ndarray, anc: np.ndarray) -> np.ndarray:
    """Box encodings ``(…, 4)`` as ``[ty, tx, th, tw]`` on anchors ``[cx, cy, w, h]`` → ``[x0, y0, x1, y1]``."""
    ty, tx, th, tw = (enc[..., i] / BOX_SCALE[i] for i in range(4))
    cx = tx * anc[..., 2] + anc[..., 0]
    cy = ty * anc[..., 3] + anc[..., 1]
    w = np.exp(np.clip(tw, -10.0, 10.0)) * anc[..., 2]
    h = np.exp(np.clip(th, -10.0, 10.0)) * anc[..., 3]
    return np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], -1)


def encode(boxes_xyxy: np.ndarray, anc: np.ndarray) -> np.ndarray:
    """Inverse of :func:`decode`: ``[x0, y0, x1, y1]`` boxes on anchors → ``[ty, tx, th, tw]``."""
    w = np.maximum(boxes_xyxy[..., 2] - boxes_xyxy[..., 0], 1e-3)
    h = np.maximum(boxes_xyxy[..., 3] - boxes_xyxy[..., 1], 1e-3)
    cx = boxes_xyxy[..., 0] + w / 2
    cy = boxes_xyxy[..., 1] + h / 2
    return np.stack([(cy - anc[..., 1]) / anc[..., 3] * BOX_SCALE[0], (cx - anc[..., 0]) / anc[..., 2] * BOX_SCALE[1],
                     np.log(h / anc[..., 3]) * BOX_SCALE[2], np.log(w / anc[..., 2]) * BOX_SCALE[3]], -1)


def to_xyxy(anc: np.ndarray) -> np.ndarray:
    """Anchors ``[cx, cy, w, h]`` → ``[x0, y0, x1, y1]``."""
    return np.stack([anc[:, 0] - anc[:, 2] / 2, anc[:, 1] - anc[:, 3] / 2,
                     anc[:, 0] + anc[:, 2] / 2, anc[:, 1] + anc[:, 3] / 2], 1)
