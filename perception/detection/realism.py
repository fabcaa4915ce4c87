"""Does a detector trained on real photographs see a pedestrian where a render has one? The window method.

For one labelled pedestrian (its visible box ``[x_min, y_min, x_max, y_max]``, px) the detector runs on
a square window centred on the box, of side :data:`WINDOW_OVER_BOX_HEIGHT` × the box height, cut from
the image with reflected borders (``cv2.BORDER_REFLECT``: ``fedcba|abcdef|fedcba``) where it reaches past
them and resized (bilinear) to the detector's input side — 300 px for SSDLite. Cropping first takes the
detector's weakness on small objects out of the question asked: whether the thing *looks like a person*.
The pedestrian's score is the best score among the person boxes whose IoU with the label (in window
coordinates) is at least :data:`IOU_MIN`; 0 when none is. It is *found* when the score is at least
:data:`FOUND_SCORE_MIN`.

The method, thresholds and range bins are those of ``shared/realism/check_render.py`` (reimplemented
here), so figures from either compare. Which pedestrians count (:func:`eligible`): visible box at least
:data:`MIN_BOX_HEIGHT_PX` tall and at most :data:`MAX_OCCLUSION` hidden.

Any detector with ``detect(rgb) -> list[Box2D]`` works (:class:`perception.detection.ssdlite.SsdliteDetector`, the
YOLO detectors of :mod:`perception.detection.detector`); a ``window_px`` attribute, when present, is the side the
window is resized to. Pure: no simulator import.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, Sequence

import cv2
import numpy as np

from perception.detection.detector import Box2D
from perception.detection.yolo_decode import _check_image, box_iou

WINDOW_OVER_BOX_HEIGHT = 2.2
"""Side of the square window, in units of the labelled box's height."""
IOU_MIN = 0.5
"""Smallest IoU between a person box and the label for the box to count."""
FOUND_SCORE_MIN = 0.3
"""A pedestrian is found when its window score is at least this."""
MAX_OCCLUSION = 0.2
"""Largest hidden share of a pedestrian that is scored."""
MIN_BOX_HEIGHT_PX = 20.0
"""Smallest visible box height that is scored, px."""
RANGE_BINS_M = ((0.0, 7.5), (7.5, 12.5), (12.5, 17.5), (17.5, 22.5), (22.5, 27.5), (27.5, 45.0))
"""Range bins ``[lo, hi)`` of the camera-to-pedestrian distance, m (centred on 5, 10, … 25 m)."""
DEFAULT_WINDOW_PX = 300


class BoxDetector(Protocol):
    """What the window method needs of a detector."""

    def detect(self, rgb: np.ndarray) -> Sequence[Box2D]:
        """Person boxes in the pixels of ``rgb`` (uint8 RGB, any size)."""


@dataclass(frozen=True)
class Window:
    """A square window cut around a labelled box.

    Attributes
    ----------
    crop : (s, s, 3) uint8 array
        The window at the image's own scale (reflected where it passes the image border).
    label_px : (4,) float64 array
        The label box in ``crop``'s pixels.
    origin_px : (int, int)
        Image pixel ``(x, y)`` of the crop's top-left pixel (may be negative: outside the image).
    """

    crop: np.ndarray
    label_px: np.ndarray
    origin_px: tuple[int, int]

    @property
    def side_px(self) -> int:
        """Side of the crop, px."""
        return int(self.crop.shape[0])


@dataclass(frozen=True)
class WindowScore:
    """The result of :func:`window_score`.

    Attributes
    ----------
    score : float
        Best score of a person box with IoU ≥ ``iou_min`` against the label; 0 when none.
    iou : float
        That box's IoU with the label (0 when none).
    window : Window
        The window (at image scale).
    resized : (n, n, 3) uint8 array
        The window as the detector saw it.
    label_resized_px : (4,) float64 array
        The label in ``resized``'s pixels.
    boxes : list of Box2D
        Every person box the detector returned, in ``resized``'s pixels.
    """

    score: float
    iou: float
    window: Window
    resized: np.ndarray
    label_resized_px: np.ndarray
    boxes: list


def _check_box(box) -> np.ndarray:
    b = np.asarray(box, dtype=np.float64).reshape(-1)
    if b.shape != (4,) or not np.isfinite(b).all():
        raise ValueError(f"box={box!r}: expected four finite numbers [x_min, y_min, x_max, y_max]")
    if b[2] <= b[0] or b[3] <= b[1]:
        raise ValueError(f"box={box!r}: needs x_min < x_max and y_min < y_max")
    return b


def cut_window(rgb: np.ndarray, box, side_over_height: float = WINDOW_OVER_BOX_HEIGHT) -> Window:
    """The square window of side ``side_over_height`` × the box's height, centred on ``box``.

    Parameters
    ----------
    rgb : (H, W, 3) uint8 array
        The image.
    box : sequence of 4 floats
        ``[x_min, y_min, x_max, y_max]``, px (pixel edges as bounds), inside the image.
    side_over_height : float
        Window side over box height (> 0).

    Returns
    -------
    Window
        Side ``int(side_over_height · h)`` px (at least 1); top-left at
        ``int(centre − side / 2)`` on each axis (``int``: truncation toward zero, as the reference
        script does), image borders reflected (``cv2.BORDER_REFLECT``) where the window passes them.
    """
    _check_image(rgb)
    b = _check_box(box)
    if not (math.isfinite(side_over_height) and side_over_height > 0):
        raise ValueError(f"side_over_height={side_over_height!r}: allowed range (0, inf)")
    side = side_over_height * (b[3] - b[1])
    s = max(1, int(side))
    pad = int(side) + 2
    big = cv2.copyMakeBorder(rgb, pad, pad, pad, pad, cv2.BORDER_REFLECT)
    x_org = int(0.5 * (b[0] + b[2]) - 0.5 * side)
    y_org = int(0.5 * (b[1] + b[3]) - 0.5 * side)
    x_big, y_big = x_org + pad, y_org + pad
    if x_big < 0 or y_big < 0 or x_big + s > big.shape[1] or y_big + s > big.shape[0]:
        raise ValueError(f"box={box!r}: centre lies too far outside the {rgb.shape[1]}×{rgb.shape[0]} image")
    crop = np.ascontiguousarray(big[y_big:y_big + s, x_big:x_big + s])
    label = b - np.array([x_org, y_org, x_org, y_org], dtype=np.float64)
    return Window(crop, label, (x_org, y_org))


def window_score(detector: BoxDetector, rgb: np.ndarray, box, window_px: int | None = None,
                 iou_min: float = IOU_MIN, side_over_height: float = WINDOW_OVER_BOX_HEIGHT) -> WindowScore:
    """Score of the pedestrian labelled ``box`` in ``rgb`` by the window method (module docstring).

    Parameters
    ----------
    detector : BoxDetector
        Returns person boxes (with scores) for an RGB image.
    rgb : (H, W, 3) uint8 array
        The rendered frame.
    box : sequence of 4 floats
        The pedestrian's visible box ``[x_min, y_min, x_max, y_max]``, px.
    window_px : int, optional
        Side the window is resized to before detection; default the detector's ``window_px`` attribute,
        else 300.
    iou_min : float
        Smallest IoU with the label for a person box to count, in (0, 1].
    side_over_height : float
        Window side over the label's height.

    Returns
    -------
    WindowScore
    """
    if window_px is None:
        window_px = int(getattr(detector, "window_px", DEFAULT_WINDOW_PX))
    if isinstance(window_px, bool) or not isinstance(window_px, (int, np.integer)) or not 16 <= window_px <= 4096:
        raise ValueError(f"window_px={window_px!r}: allowed integer range [16, 4096]")
    if not 0.0 < iou_min <= 1.0:
        raise ValueError(f"iou_min={iou_min!r}: allowed range (0, 1]")
    win = cut_window(rgb, box, side_over_height)
    scale = window_px / win.side_px
    resized = cv2.resize(win.crop, (int(window_px), int(window_px)), interpolation=cv2.INTER_LINEAR)
    label = win.label_px * scale
    boxes = list(detector.detect(resized))
    best, best_iou = 0.0, 0.0
    if boxes:
        ious = box_iou(np.array([b.xyxy for b in boxes]), label)[:, 0]
        for b, iou in zip(boxes, ious):
            if iou >= iou_min and b.score > best:
                best, best_iou = float(b.score), float(iou)
    return WindowScore(best, best_iou, win, resized, label, boxes)


def eligible(label: dict, max_occlusion: float = MAX_OCCLUSION, min_height_px: float = MIN_BOX_HEIGHT_PX) -> bool:
    """Whether a ground-truth label (``twin.sensors.ground_truth`` keys ``bbox_visible``, ``occlusion``) is
    scored: a visible box at least ``min_height_px`` tall, at most ``max_occlusion`` hidden (unknown
    occlusion: not scored)."""
    b = label.get("bbox_visible")
    occ = label.get("occlusion")
    return b is not None and occ is not None and occ <= max_occlusion and b[3] - b[1] >= min_height_px


def range_bin(distance_m: float, bins=RANGE_BINS_M) -> int | None:
    """Index of the bin ``[lo, hi)`` holding ``distance_m``; None outside every bin."""
    for k, (lo, hi) in enumerate(bins):
        if lo <= distance_m < hi:
            return k
    return None


def summarise_scores(scores: Sequence[float], found_min: float = FOUND_SCORE_MIN) -> dict:
    """``pedestrians``, ``share_found`` (score ≥ ``found_min``) and ``median_score`` of a set of scores
    (``share_found`` and ``median_score`` are None for an empty set)."""
    s = np.asarray(list(scores), dtype=np.float64)
    if s.size == 0:
        return {"pedestrians": 0, "share_found": None, "median_score": None}
    return {"pedestrians": int(s.size), "share_found": float(np.mean(s >= found_min)),
            "median_score": float(np.median(s))}


__all__ = ["WINDOW_OVER_BOX_HEIGHT", "IOU_MIN", "FOUND_SCORE_MIN", "MAX_OCCLUSION", "MIN_BOX_HEIGHT_PX",
           "RANGE_BINS_M", "BoxDetector", "Window", "WindowScore", "cut_window", "window_score", "eligible",
           "range_bin", "summarise_scores"]
