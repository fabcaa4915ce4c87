"""Pre- and post-processing of YOLO person detectors (pure numpy + OpenCV, no torch).

The pipeline of an exported detector is::

    letterbox(rgb) -> network -> decode_yolov5 / decode_ultralytics -> nms -> scale_boxes_back

Two raw output layouts are understood (batch size 1):

``"yolov5"``
    The original YOLOv5 repository's export: ``[1, N, 5 + nc]``; per row ``cx, cy, w, h`` (input
    pixels), objectness, then ``nc`` class probabilities. The score of class *c* is ``obj * cls_c``.
``"ultralytics"``
    The ``ultralytics`` package's export (YOLOv5u, YOLOv8, YOLO11 ...): ``[1, 4 + nc, N]``; per column
    ``cx, cy, w, h`` (input pixels) then ``nc`` class scores, no objectness.

``N`` is the number of candidate boxes, large in practice (YOLOv5 at 640 px: 3 anchors × (80² + 40² + 20²)
= 25200; the anchor-free ultralytics head at 416 px: 52² + 26² + 13² = 3549). See :func:`detect_layout`
for how a shape is told apart.

Class rule (the same as ``ultralytics``' and the YOLOv5 repository's NMS with ``multi_label=False`` and
``classes=[person]``): every candidate takes its best class; only candidates whose best class is the person
class and whose score is strictly above ``conf`` go on.

Coordinates: pixels, x right, y down, ``x_min, y_min, x_max, y_max`` ("xyxy"), continuous.
"""
from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

LAYOUT_YOLOV5 = "yolov5"
"""``[1, N, 5 + nc]``: xywh, objectness, class probabilities (the YOLOv5 repository's export)."""
LAYOUT_ULTRALYTICS = "ultralytics"
"""``[1, 4 + nc, N]``: xywh, class scores (the ``ultralytics`` package's export)."""
LAYOUTS = (LAYOUT_YOLOV5, LAYOUT_ULTRALYTICS)

PAD_VALUE = 114
"""Grey level of the letterbox border (the value the YOLO family trains with)."""


class LetterboxParams(NamedTuple):
    """How an image was fitted into the network input by :func:`letterbox`.

    Attributes
    ----------
    scale : float
        Resize factor, network pixels per original pixel (the same on both axes before rounding).
    pad_x, pad_y : int
        Border added on the left and on the top, network pixels.
    """

    scale: float
    pad_x: int
    pad_y: int


def _shape_hw(new_shape, name: str = "new_shape") -> tuple[int, int]:
    """``int`` or ``(height, width)`` → ``(height, width)`` of positive ints."""
    if isinstance(new_shape, (int, np.integer)) and not isinstance(new_shape, bool):
        hw = (int(new_shape), int(new_shape))
    else:
        try:
            hw = tuple(int(v) for v in new_shape)
            ok = len(hw) == 2 and all(float(v) == int(v) for v in new_shape)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ValueError(f"{name}={new_shape!r}: expected an int or a (height, width) pair of ints")
    if not all(1 <= v <= 16384 for v in hw):
        raise ValueError(f"{name}={new_shape!r}: sides must lie in [1, 16384] px")
    return hw


def _check_image(img: np.ndarray, name: str = "rgb") -> None:
    if not isinstance(img, np.ndarray):
        raise TypeError(f"{name}: expected a numpy array, got {type(img).__name__}")
    if img.ndim != 3 or img.shape[2] != 3 or img.shape[0] < 1 or img.shape[1] < 1:
        raise ValueError(f"{name}.shape={img.shape}: expected (height >= 1, width >= 1, 3)")
    if img.dtype != np.uint8:
        raise ValueError(f"{name}.dtype={img.dtype}: expected uint8 (0..255)")


def _resized_size(orig_hw: tuple[int, int], scale: float) -> tuple[int, int]:
    """(height, width) of the resized image inside the letterbox (each side rounded, at least 1 px)."""
    return max(round(orig_hw[0] * scale), 1), max(round(orig_hw[1] * scale), 1)


def letterbox(rgb: np.ndarray, new_shape=416, stride: int = 32, auto: bool = False
              ) -> tuple[np.ndarray, LetterboxParams]:
    """Resize keeping the aspect ratio, then pad to the network input with grey (114).

    Parameters
    ----------
    rgb : (H, W, 3) uint8 array
        Image (channel order is kept; RGB by this package's convention).
    new_shape : int or (height, width)
        Network input size; an int is a square.
    stride : int
        The network's largest stride; used only with ``auto``.
    auto : bool
        False: the output is exactly ``new_shape`` (fixed-shape networks). True: the smallest padding
        that makes each side a multiple of ``stride`` ("rect" inference, as ``ultralytics`` predicts with
        PyTorch weights); the output is then at most ``new_shape``.

    Returns
    -------
    padded : (h, w, 3) uint8 array
        The network input image (contiguous).
    params : LetterboxParams
        ``(scale, pad_x, pad_y)``; pass it with the original shape to :func:`scale_boxes_back`.

    Notes
    -----
    The resized image is ``round(W * scale) × round(H * scale)`` with ``scale = min(h/H, w/W)``
    (bilinear, enlarging allowed); an odd padding puts the extra pixel on the right/bottom.
    """
    _check_image(rgb)
    hw = _shape_hw(new_shape)
    if not (isinstance(stride, (int, np.integer)) and 1 <= stride <= 1024):
        raise ValueError(f"stride={stride!r}: allowed integer range [1, 1024]")
    h0, w0 = rgb.shape[:2]
    scale = min(hw[0] / h0, hw[1] / w0)
    new_h, new_w = _resized_size((h0, w0), scale)
    dh, dw = hw[0] - new_h, hw[1] - new_w
    if auto:
        dh, dw = dh % stride, dw % stride
    img = rgb if (new_h, new_w) == (h0, w0) else cv2.resize(rgb, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
    top, left = dh // 2, dw // 2
    if dh or dw:
        img = cv2.copyMakeBorder(img, top, dh - top, left, dw - left, cv2.BORDER_CONSTANT,
                                 value=(PAD_VALUE, PAD_VALUE, PAD_VALUE))
    return np.ascontiguousarray(img), LetterboxParams(float(scale), int(left), int(top))


def scale_boxes_back(boxes_xyxy: np.ndarray, params: LetterboxParams, orig_shape) -> np.ndarray:
    """Map boxes from network-input pixels back to the original image and clip them to it.

    Parameters
    ----------
    boxes_xyxy : (K, 4) array
        Boxes in letterboxed-image pixels.
    params : LetterboxParams
        What :func:`letterbox` returned for this image.
    orig_shape : tuple
        The original image's shape, ``(H, W)`` or ``(H, W, 3)``.

    Returns
    -------
    (K, 4) float64 array
        Boxes in original pixels, ``0 <= x <= W``, ``0 <= y <= H``.

    Notes
    -----
    Uses the per-axis gain of the *rounded* resized size (``round(W·scale) / W``), which is exact where the
    uniform ``scale`` is off by the rounding.
    """
    b = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4).copy()
    scale, pad_x, pad_y = params
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"params.scale={scale!r}: allowed range (0, inf)")
    try:
        h0, w0 = int(orig_shape[0]), int(orig_shape[1])
    except (TypeError, ValueError, IndexError):
        raise ValueError(f"orig_shape={orig_shape!r}: expected (height, width[, channels])") from None
    if h0 < 1 or w0 < 1:
        raise ValueError(f"orig_shape={orig_shape!r}: height and width must be >= 1")
    new_h, new_w = _resized_size((h0, w0), scale)
    gx, gy = new_w / w0, new_h / h0
    b[:, [0, 2]] = (b[:, [0, 2]] - pad_x) / gx
    b[:, [1, 3]] = (b[:, [1, 3]] - pad_y) / gy
    b[:, [0, 2]] = b[:, [0, 2]].clip(0.0, w0)
    b[:, [1, 3]] = b[:, [1, 3]].clip(0.0, h0)
    return b


def xywh_to_xyxy(xywh: np.ndarray) -> np.ndarray:
    """Centre-size boxes ``(cx, cy, w, h)`` → corner boxes ``(x_min, y_min, x_max, y_max)``."""
    a = np.asarray(xywh, dtype=np.float64).reshape(-1, 4)
    half = a[:, 2:4] / 2.0
    return np.concatenate([a[:, 0:2] - half, a[:, 0:2] + half], axis=1)


def detect_layout(shape, nc: int | None = None) -> str:
    """Tell which raw layout a network output of ``shape`` has.

    Parameters
    ----------
    shape : tuple of int
        The output's shape; must be ``(1, A, B)``.
    nc : int, optional
        Number of classes, when known (e.g. from the model's ``names`` metadata).

    Returns
    -------
    str
        :data:`LAYOUT_YOLOV5` (``B`` is the channel axis, ``B = 5 + nc``) or :data:`LAYOUT_ULTRALYTICS`
        (``A`` is the channel axis, ``A = 4 + nc``).

    Raises
    ------
    ValueError
        Not a 3-D batch-1 shape, a shape no layout fits (with ``nc``: neither ``B == 5 + nc`` nor
        ``A == 4 + nc``), or the undecidable ``A == B`` with ``nc`` unknown.

    Notes
    -----
    Rule, in order:

    1. With ``nc`` known, the axis whose length is the layout's channel count decides: ``B == 5 + nc`` →
       yolov5, ``A == 4 + nc`` → ultralytics.
    2. If both match (only when ``{A, B} = {4 + nc, 5 + nc}``, i.e. a network with about as many candidates
       as channels) or ``nc`` is unknown, the *smaller* axis is the channel axis: real networks have
       ``N`` ≥ 21 candidates (32 px input) and usually thousands, while ``nc`` is small. ``A < B`` →
       ultralytics, ``A > B`` → yolov5, ``A == B`` → error.
    3. The channel axis must be long enough for one class: ≥ 6 for yolov5, ≥ 5 for ultralytics.
    """
    try:
        shp = tuple(int(v) for v in shape)
    except (TypeError, ValueError):
        raise ValueError(f"shape={shape!r}: expected a tuple of ints (1, A, B)") from None
    if len(shp) != 3 or shp[0] != 1:
        raise ValueError(f"shape={shp}: expected a batch-1 3-D output (1, A, B)")
    a, b = shp[1], shp[2]
    if nc is not None:
        if not (isinstance(nc, (int, np.integer)) and nc >= 1):
            raise ValueError(f"nc={nc!r}: allowed integer range [1, inf)")
        v5, ul = b == 5 + nc, a == 4 + nc
        if v5 != ul:
            return LAYOUT_YOLOV5 if v5 else LAYOUT_ULTRALYTICS
        if not v5:
            raise ValueError(f"shape={shp}: fits neither layout for nc={nc} "
                             f"(yolov5 needs (1, N, {5 + nc}), ultralytics needs (1, {4 + nc}, N))")
    if a == b:
        raise ValueError(f"shape={shp}: ambiguous layout (both axes have length {a}); give nc")
    if a < b:
        if a < 5:
            raise ValueError(f"shape={shp}: ultralytics layout needs at least 5 channels (4 + nc), got {a}")
        return LAYOUT_ULTRALYTICS
    if b < 6:
        raise ValueError(f"shape={shp}: yolov5 layout needs at least 6 channels (5 + nc), got {b}")
    return LAYOUT_YOLOV5


def _check_conf_index(conf: float, person_index: int, nc: int) -> None:
    if not (isinstance(conf, (int, float, np.floating)) and 0.0 <= float(conf) <= 1.0):
        raise ValueError(f"conf={conf!r}: allowed range [0, 1]")
    if not (isinstance(person_index, (int, np.integer)) and not isinstance(person_index, bool)
            and 0 <= person_index < nc):
        raise ValueError(f"person_index={person_index!r}: allowed integer range [0, {nc - 1}] (nc={nc})")


def _as_3d(output, name: str) -> np.ndarray:
    out = np.asarray(output)
    if out.ndim == 2:
        out = out[None]
    if out.ndim != 3 or out.shape[0] != 1:
        raise ValueError(f"{name}.shape={out.shape}: expected a batch-1 output (1, A, B)")
    return out.astype(np.float32, copy=False)


def _select(xywh: np.ndarray, cls: np.ndarray, conf: float, person_index: int) -> tuple[np.ndarray, np.ndarray]:
    """Keep rows whose best class is the person class with score > conf; (xyxy, score)."""
    best = cls.argmax(axis=1)
    score = cls[np.arange(cls.shape[0]), best]
    keep = (best == person_index) & (score > conf) & np.isfinite(score)
    boxes = xywh_to_xyxy(xywh[keep])
    ok = np.isfinite(boxes).all(axis=1)
    return boxes[ok], score[keep][ok].astype(np.float64)


def decode_yolov5(output, conf: float, person_index: int) -> tuple[np.ndarray, np.ndarray]:
    """Person candidates of a YOLOv5-repository output ``[1, N, 5 + nc]``.

    Parameters
    ----------
    output : array (1, N, 5 + nc) or (N, 5 + nc)
        Rows ``cx, cy, w, h`` (input pixels), objectness, ``nc`` class probabilities.
    conf : float
        Score threshold in [0, 1]; a candidate needs ``obj * cls > conf``.
    person_index : int
        The person class, ``0 <= person_index < nc``.

    Returns
    -------
    boxes_xyxy : (K, 4) float64 array
        Candidates in input pixels (before NMS), in the output's order.
    scores : (K,) float64 array
        ``obj * cls_person``.
    """
    out = _as_3d(output, "output")[0]
    if out.shape[1] < 6:
        raise ValueError(f"output.shape[-1]={out.shape[1]}: yolov5 layout needs 5 + nc >= 6 channels")
    nc = out.shape[1] - 5
    _check_conf_index(conf, person_index, nc)
    cand = out[out[:, 4] > conf]  # obj > conf is implied by obj * cls > conf; prunes early
    return _select(cand[:, :4], cand[:, 5:] * cand[:, 4:5], float(conf), int(person_index))


def decode_ultralytics(output, conf: float, person_index: int) -> tuple[np.ndarray, np.ndarray]:
    """Person candidates of an ``ultralytics`` output ``[1, 4 + nc, N]``.

    Parameters
    ----------
    output : array (1, 4 + nc, N) or (4 + nc, N)
        Columns ``cx, cy, w, h`` (input pixels) then ``nc`` class scores.
    conf : float
        Score threshold in [0, 1]; a candidate needs ``cls > conf``.
    person_index : int
        The person class, ``0 <= person_index < nc``.

    Returns
    -------
    boxes_xyxy : (K, 4) float64 array
        Candidates in input pixels (before NMS), in the output's order.
    scores : (K,) float64 array
        The person class score.
    """
    out = _as_3d(output, "output")[0]
    if out.shape[0] < 5:
        raise ValueError(f"output.shape[1]={out.shape[0]}: ultralytics layout needs 4 + nc >= 5 channels")
    nc = out.shape[0] - 4
    _check_conf_index(conf, person_index, nc)
    cand = out[:, out[4:].max(axis=0) > conf].T
    return _select(cand[:, :4], cand[:, 4:], float(conf), int(person_index))


def decode(output, conf: float, person_index: int, layout: str | None = None, nc: int | None = None
           ) -> tuple[np.ndarray, np.ndarray]:
    """Decode either layout (``layout=None``: :func:`detect_layout` with ``nc``)."""
    out = _as_3d(output, "output")
    layout = detect_layout(out.shape, nc) if layout is None else layout
    if layout == LAYOUT_YOLOV5:
        return decode_yolov5(out, conf, person_index)
    if layout == LAYOUT_ULTRALYTICS:
        return decode_ultralytics(out, conf, person_index)
    raise ValueError(f"layout={layout!r}: allowed {list(LAYOUTS)}")


def box_iou(a_xyxy: np.ndarray, b_xyxy: np.ndarray) -> np.ndarray:
    """Pairwise IoU, (K, 4) × (M, 4) → (K, M); 0 where the union is empty."""
    a = np.asarray(a_xyxy, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b_xyxy, dtype=np.float64).reshape(-1, 4)
    area_a = (a[:, 2] - a[:, 0]).clip(0) * (a[:, 3] - a[:, 1]).clip(0)
    area_b = (b[:, 2] - b[:, 0]).clip(0) * (b[:, 3] - b[:, 1]).clip(0)
    iw = (np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])).clip(0)
    ih = (np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])).clip(0)
    inter = iw * ih
    union = area_a[:, None] + area_b[None, :] - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def nms(boxes_xyxy: np.ndarray, scores: np.ndarray, iou_threshold: float, max_det: int | None = None
        ) -> np.ndarray:
    """Greedy non-maximum suppression.

    Parameters
    ----------
    boxes_xyxy : (K, 4) array
        Candidate boxes.
    scores : (K,) array
        Their scores.
    iou_threshold : float
        In [0, 1]; a box is dropped when its IoU with a kept, higher-scored box is *above* this.
    max_det : int, optional
        Keep at most this many (the best).

    Returns
    -------
    (k,) int64 array
        Indices of the kept boxes, highest score first (ties: lower index first).
    """
    b = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    if s.shape[0] != b.shape[0]:
        raise ValueError(f"scores has {s.shape[0]} entries, boxes_xyxy has {b.shape[0]} rows: must match")
    if not (isinstance(iou_threshold, (int, float, np.floating)) and 0.0 <= float(iou_threshold) <= 1.0):
        raise ValueError(f"iou_threshold={iou_threshold!r}: allowed range [0, 1]")
    if max_det is not None and not (isinstance(max_det, (int, np.integer)) and max_det >= 1):
        raise ValueError(f"max_det={max_det!r}: allowed integer range [1, inf)")
    order = np.argsort(-s, kind="stable")
    x1, y1, x2, y2 = b.T
    area = (x2 - x1).clip(0) * (y2 - y1).clip(0)
    keep: list[int] = []
    while order.size and (max_det is None or len(keep) < max_det):
        i = order[0]
        keep.append(int(i))
        rest = order[1:]
        iw = (np.minimum(x2[i], x2[rest]) - np.maximum(x1[i], x1[rest])).clip(0)
        ih = (np.minimum(y2[i], y2[rest]) - np.maximum(y1[i], y1[rest])).clip(0)
        inter = iw * ih
        union = area[i] + area[rest] - inter
        iou = np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)
        order = rest[iou <= iou_threshold]
    return np.asarray(keep, dtype=np.int64)
