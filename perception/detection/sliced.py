"""Sliced inference: the COCO SSDLite on the whole frame plus zoomed tiles of the road band (pure).

The vendored SSDLite-MobileNetV2 (:mod:`perception.detection.ssdlite`) sees every image at 300 × 300 px and
misses people under ≈ 60 px of that input. In the twin's 640 × 360 camera (vertical field of view 43.3°,
focal length f = 180 / tan(21.65°) = 453 px, optical axis level, horizon on row 180) an adult of 1.75 m at
range r is ``453 · 1.75 / r`` px tall: 159 px at 5 m, 79 at 10, 53 at 15, 40 at 20 and 32 at 25 m
(measured in the twin's labels: 169, 82, 55, 41 and 33 px). Squeezed into 300 × 300 (× 0.83 vertically,
× 0.47 horizontally) the 20 and 25 m adults are 33 and 27 px: never found.

:class:`SlicedDetector` therefore runs the network several times per frame:

* **Near tier** — the whole frame as two overlapping 360 × 360 squares (× 0.83, no aspect change): people
  from where their feet leave the frame (``f · 1.556 m / 180 px`` ≈ 3.9 m; nearer, the box is cut by the
  frame as it is for any detector) to ≈ 15 m.
* **Band tiers** — rows of overlapping square tiles around the horizon, each tile resized to 300 × 300,
  i.e. zoomed. The horizon is where distant pedestrians stand: their feet are ``f · h_cam / r`` px below
  it (1.556 m camera: 28 px at 25 m, 47 px at 15 m, 71 px at 10 m), their heads a few px above. See
  :data:`DEFAULT_LAYOUT` for the tiers chosen and why.

Tile boxes are mapped back to frame pixels (add the tile's origin; tiles are cut at frame scale and the
inner detector resizes them itself, so the mapping is exact), thresholded, and merged
(:func:`merge_boxes`):

1. a box that touches an *interior* tile edge (one that is not a frame edge) is a fragment of a person the
   tile cut. It is dropped when an uncut box covers it (intersection over the fragment's area ≥
   ``cover_ios``): another tile, or the near tier, has the whole person. An uncovered fragment is kept
   when it is cut only at the left, right or top, and dropped when it is cut at the bottom: a box
   without its feet would make the ground-plane cue read far, and by the layout every pedestrian whose
   feet a band tile cuts is near enough for the near tier.
2. greedy clustering over what is left (one class: person), highest score first: a box joins the
   cluster of a higher-scored one when their IoU is above ``iou``, or when their intersection covers at
   least ``cover_ios`` of the smaller box and their heights are within :data:`SAME_HEIGHT_RATIO_MIN`
   (the coarse near tier and a zoomed tile box the same 15–25 m pedestrian a few px apart, IoU ≈ 0.45
   for a 15 px wide box). A cluster reports the box of its most zoomed pass (the finest input pixels:
   the tightest box, which the range cues need) with the cluster's best score.

Why not ``sahi``: it is the well-kept library for exactly this, but its wheel (0.12.8) requires
``opencv-python``, which installs a second ``cv2`` over the project's pinned ``opencv-python-headless`` (the
two distributions are not co-installable; the non-headless one also needs libGL), and it pulls in
``shapely``, ``fire``, ``requests`` and ``pillow`` for what is here ≈ 100 lines of numpy. Its model adapters
also do not cover a TensorFlow Object Detection API ONNX graph. So the slicing is ours; the merge follows
sahi's idea (IoS-based matching of partial boxes) with the tile-edge rule above.

Deterministic: tiles run one after another in a fixed order on an inner detector with fixed threads
(:class:`~perception.detection.ssdlite.SsdliteDetector`: sequential execution, deterministic compute).
Pure: no simulator import. Images are ``(H, W, 3)`` uint8 RGB; boxes are :class:`Box2D` in frame pixels.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from perception.detection.detector import Box2D
from perception.detection.ssdlite import COCO_PERSON_ID, INPUT_PX, SSDLITE_SHA256, SsdliteDetector
from perception.detection.yolo_decode import _check_image
from perception.model_info import ModelInfo

SHIPPED_SSDLITE = Path(__file__).resolve().parents[2] / "assets" / "weights" / "ssdlite_mobilenet_v2_coco.onnx"
"""The vendored SSDLite file (model card in ``assets/weights/README.md``)."""
FAMILY = "coco-ssdlite"
"""Detector family of :class:`SlicedDetector` in :class:`~perception.model_info.ModelInfo`."""
DEFAULT_MIN_SCORE = 0.3
"""Default score threshold of the merged boxes (see :class:`SlicedDetector`)."""
SAME_HEIGHT_RATIO_MIN = 0.7
"""Two boxes whose intersection covers ``cover_ios`` of the smaller are the same person only when their
heights differ by less than this ratio (a child in front of an adult is not merged into the adult)."""


def _check_number(name: str, v, lo: float, hi: float, integer: bool = False) -> float | int:
    ok_type = (int, np.integer) if integer else (int, float, np.integer, np.floating)
    if isinstance(v, bool) or not isinstance(v, ok_type) or not math.isfinite(float(v)) or not lo <= v <= hi:
        kind = "integer range" if integer else "range"
        raise ValueError(f"{name}={v!r}: allowed {kind} [{lo:g}, {hi:g}]")
    return int(v) if integer else float(v)


@dataclass(frozen=True)
class TileRow:
    """One row of square tiles, evenly spaced over ``[x_min_px, x_max_px)`` of the frame.

    Parameters
    ----------
    tile_px : int
        Side of each tile in frame pixels (the inner detector resizes it to its own input: a tile smaller
        than 300 px is a zoom).
    top_px : int
        Frame row of the tiles' top edge.
    x_min_px, x_max_px : int
        Columns the row covers, ``x_max_px - x_min_px >= tile_px``.
    min_overlap_px : int
        Least overlap of neighbouring tiles, px, in ``[0, tile_px // 2]``; the row uses the fewest tiles
        that give it, spread evenly (so the actual overlap can be larger).

    Notes
    -----
    Ranges against the frame size are checked by :class:`SliceLayout`.
    """

    tile_px: int
    top_px: int
    x_min_px: int
    x_max_px: int
    min_overlap_px: int

    def __post_init__(self) -> None:
        _check_number("tile_px", self.tile_px, 16, 4096, integer=True)
        _check_number("top_px", self.top_px, 0, 4096, integer=True)
        _check_number("x_min_px", self.x_min_px, 0, 4096, integer=True)
        _check_number("x_max_px", self.x_max_px, self.x_min_px + self.tile_px, 4096 + self.tile_px, integer=True)
        _check_number("min_overlap_px", self.min_overlap_px, 0, self.tile_px // 2, integer=True)

    def tiles(self) -> list[tuple[int, int, int, int]]:
        """The row's tiles as ``(x0, y0, x1, y1)`` frame pixels (end exclusive), left to right."""
        span = self.x_max_px - self.x_min_px
        stride_max = self.tile_px - self.min_overlap_px
        n = 1 if span <= self.tile_px else 1 + math.ceil((span - self.tile_px) / stride_max)
        xs = [self.x_min_px] if n == 1 else \
            [self.x_min_px + round(k * (span - self.tile_px) / (n - 1)) for k in range(n)]
        return [(x, self.top_px, x + self.tile_px, self.top_px + self.tile_px) for x in xs]


@dataclass(frozen=True)
class SliceLayout:
    """Where the inner detector runs on a frame: optionally the whole frame, then rows of tiles.

    Parameters
    ----------
    frame_hw_px : (int, int)
        Frame (height, width), px, each in [16, 4096].
    rows : tuple of TileRow
        Tile rows, run in order; each must lie inside the frame.
    whole_frame : bool
        Also run on the whole frame (resized, aspect not kept, to the inner input).

    Raises
    ------
    ValueError
        A field out of its range (the message names it and the range), or a layout with no pass at all.
    """

    frame_hw_px: tuple = (360, 640)
    rows: tuple = ()
    whole_frame: bool = False

    def __post_init__(self) -> None:
        hw = tuple(self.frame_hw_px)
        if len(hw) != 2:
            raise ValueError(f"frame_hw_px={self.frame_hw_px!r}: expected (height, width)")
        h, w = (_check_number("frame_hw_px", v, 16, 4096, integer=True) for v in hw)
        object.__setattr__(self, "frame_hw_px", (h, w))
        rows = tuple(self.rows)
        object.__setattr__(self, "rows", rows)
        if not isinstance(self.whole_frame, bool):
            raise ValueError(f"whole_frame={self.whole_frame!r}: expected True or False")
        for i, r in enumerate(rows):
            if not isinstance(r, TileRow):
                raise ValueError(f"rows[{i}]: expected a TileRow, got {type(r).__name__}")
            _check_number(f"rows[{i}].tile_px", r.tile_px, 16, min(h, w), integer=True)
            _check_number(f"rows[{i}].top_px", r.top_px, 0, h - r.tile_px, integer=True)
            _check_number(f"rows[{i}].x_max_px", r.x_max_px, r.x_min_px + r.tile_px, w, integer=True)
        if not rows and not self.whole_frame:
            raise ValueError("rows=() with whole_frame=False: the layout runs the detector nowhere")

    def tiles(self) -> list[tuple[int, int, int, int]]:
        """Every pass as ``(x0, y0, x1, y1)`` frame pixels (end exclusive), in run order (whole frame first)."""
        out = [(0, 0, self.frame_hw_px[1], self.frame_hw_px[0])] if self.whole_frame else []
        for r in self.rows:
            out.extend(r.tiles())
        return out


def road_band_layout(frame_hw_px: tuple = (360, 640)) -> SliceLayout:
    """The default layout for a level camera with the horizon on the frame's middle row.

    Near tier: squares of the frame height across the width (two 360 px squares for 640 × 360). Band
    tiers, sized for a 640 × 360 frame with f ≈ 453 px and scaled with the frame height for others:

    * 224 px tiles (× 1.34 zoom; a 15 m adult ≈ 71 px, a 25 m one ≈ 44 px of the input), top 90 px
      above the horizon (rows 90–314 at 360 px: the heads of adults from 1 m on, the feet of everyone
      beyond ≈ 5.3 m), four across the whole width (≥ 64 px overlap, 85 px in fact: a 10 m adult is 23 px
      wide, a 6 m one 38 px, so each lies whole in one tile);
    * 160 px tiles (× 1.88; a 20 m adult ≈ 75 px, a 25 m one ≈ 61 px), top 64 px above the horizon
      (rows 116–276: the feet of everyone beyond ≈ 7.3 m), three over the middle 400 px (120–520, 40 px
      overlap): at 20–25 m those columns are ±9–11 m either side of the optical axis, the road and both
      pavements; pedestrians farther out sideways are not in the car's path.

    Parameters
    ----------
    frame_hw_px : (int, int)
        Frame (height, width), px.

    Returns
    -------
    SliceLayout
        9 passes for 640 × 360 (2 + 4 + 3).
    """
    h, w = (int(v) for v in frame_hw_px)
    s = h / 360.0
    horizon = h // 2
    near = TileRow(h, 0, 0, w, 0) if w > h else None      # the fewest squares that cover the width
    rows = [] if near is None else [near]
    t1, t2 = round(224 * s), round(160 * s)
    rows.append(TileRow(t1, max(0, min(h - t1, horizon - round(90 * s))), 0, w, min(t1 // 2, round(64 * s))))
    x0, x1 = round(w / 2 - 200 * s), round(w / 2 + 200 * s)
    if x1 - x0 < t2:
        x0, x1 = 0, w
    rows.append(TileRow(t2, max(0, min(h - t2, horizon - round(64 * s))), max(0, x0), min(w, x1),
                        min(t2 // 2, round(40 * s))))
    return SliceLayout((h, w), tuple(rows), whole_frame=near is None)


DEFAULT_LAYOUT = road_band_layout((360, 640))
"""The layout :func:`open_ssdlite_loop_detector` uses for the twin's 640 × 360 camera."""


def merge_boxes(found: list[tuple[Box2D, tuple[int, int, int, int]]], frame_hw_px: tuple, iou: float = 0.5,
                cover_ios: float = 0.6, edge_margin_px: float = 2.0) -> list[Box2D]:
    """Merge boxes from overlapping tiles (module docstring): drop tile-cut fragments, then cluster.

    Parameters
    ----------
    found : list of (Box2D, tile)
        Each box in frame pixels with the ``(x0, y0, x1, y1)`` tile it came from.
    frame_hw_px : (int, int)
        Frame (height, width), px: a tile edge on the frame border cuts nothing.
    iou : float
        Boxes with an IoU above this are the same person, in [0, 1].
    cover_ios : float
        A fragment is covered by an uncut box when their intersection is at least this share of the
        fragment's area; two boxes of similar height are the same person when their intersection is at
        least this share of the smaller one. In [0, 1].
    edge_margin_px : float
        A box edge within this many px of an interior tile edge counts as cut by it, in [0, 64].

    Returns
    -------
    list of Box2D
        Highest score first.
    """
    iou = _check_number("iou", iou, 0.0, 1.0)
    cover_ios = _check_number("cover_ios", cover_ios, 0.0, 1.0)
    edge_margin_px = _check_number("edge_margin_px", edge_margin_px, 0.0, 64.0)
    if not found:
        return []
    h, w = frame_hw_px
    boxes = np.array([b.xyxy for b, _ in found], dtype=np.float64)
    tiles = np.array([t for _, t in found], dtype=np.float64)
    m = edge_margin_px
    cut_l = (tiles[:, 0] > 0) & (boxes[:, 0] <= tiles[:, 0] + m)
    cut_t = (tiles[:, 1] > 0) & (boxes[:, 1] <= tiles[:, 1] + m)
    cut_r = (tiles[:, 2] < w) & (boxes[:, 2] >= tiles[:, 2] - m)
    cut_b = (tiles[:, 3] < h) & (boxes[:, 3] >= tiles[:, 3] - m)
    cut = cut_l | cut_t | cut_r | cut_b
    whole = np.flatnonzero(~cut)
    items = [found[i] for i in whole]
    side_frags = []
    for i in np.flatnonzero(cut):
        area = max((boxes[i, 2] - boxes[i, 0]) * (boxes[i, 3] - boxes[i, 1]), 1e-9)
        if whole.size:
            iw = (np.minimum(boxes[i, 2], boxes[whole, 2]) - np.maximum(boxes[i, 0], boxes[whole, 0])).clip(0)
            ih = (np.minimum(boxes[i, 3], boxes[whole, 3]) - np.maximum(boxes[i, 1], boxes[whole, 1])).clip(0)
            if (iw * ih / area >= cover_ios).any():
                continue                      # another pass has the whole person
        if not cut_b[i]:                      # a box without its feet would range far: dropped
            side_frags.append(i)
    items.extend(_join_fragments([found[i] for i in side_frags], m))
    if not items:
        return []
    return _cluster(items, iou, cover_ios)


def _join_fragments(frags: list, margin_px: float) -> list:
    """Uncovered fragments of one person cut by tile edges, joined into their union.

    Two fragments from different tiles join when they touch or overlap horizontally (gap at most
    2 × ``margin_px``), neither lies within the other's columns, and they share at least half the smaller
    one's height. The joined box keeps the better score and the smaller of the two tiles.
    """
    out = list(frags)
    joined = True
    while joined:
        joined = False
        for a in range(len(out)):
            for b in range(a + 1, len(out)):
                (ba, ta), (bb, tb) = out[a], out[b]
                left, right = (ba, bb) if ba.x_min_px <= bb.x_min_px else (bb, ba)
                gap = right.x_min_px - left.x_max_px
                v = min(ba.y_max_px, bb.y_max_px) - max(ba.y_min_px, bb.y_min_px)
                if ta == tb or gap > 2 * margin_px or right.x_max_px <= left.x_max_px \
                        or v < 0.5 * min(ba.height_px, bb.height_px):
                    continue
                box = Box2D(min(ba.x_min_px, bb.x_min_px), min(ba.y_min_px, bb.y_min_px),
                            max(ba.x_max_px, bb.x_max_px), max(ba.y_max_px, bb.y_max_px), max(ba.score, bb.score))
                tile = ta if ta[2] - ta[0] <= tb[2] - tb[0] else tb
                out = [o for k, o in enumerate(out) if k not in (a, b)] + [(box, tile)]
                joined = True
                break
            if joined:
                break
    return out


def _cluster(items, iou: float, same_ios: float) -> list[Box2D]:
    """Greedy clusters of the same person, highest score first; each gives its most zoomed pass's box."""
    b = np.array([x[0].xyxy for x in items], dtype=np.float64)
    s = np.array([x[0].score for x in items], dtype=np.float64)
    t = np.array([x[1] for x in items], dtype=np.float64)
    side = np.maximum(t[:, 2] - t[:, 0], t[:, 3] - t[:, 1])
    x1, y1, x2, y2 = b.T
    area = (x2 - x1).clip(0) * (y2 - y1).clip(0)
    height = (y2 - y1).clip(0)
    order = np.argsort(-s, kind="stable")
    out: list[Box2D] = []
    while order.size:
        i, rest = order[0], order[1:]
        iw = (np.minimum(x2[i], x2[rest]) - np.maximum(x1[i], x1[rest])).clip(0)
        ih = (np.minimum(y2[i], y2[rest]) - np.maximum(y1[i], y1[rest])).clip(0)
        inter = iw * ih
        union = area[i] + area[rest] - inter
        u = np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)
        small = np.minimum(area[i], area[rest])
        ios = np.divide(inter, small, out=np.zeros_like(inter), where=small > 0)
        hr = np.divide(np.minimum(height[i], height[rest]), np.maximum(height[i], height[rest]),
                       out=np.zeros_like(inter), where=np.maximum(height[i], height[rest]) > 0)
        same = (u > iou) | ((ios >= same_ios) & (hr >= SAME_HEIGHT_RATIO_MIN))
        members = np.concatenate([[i], rest[same]])
        rep = members[np.lexsort((-s[members], side[members]))[0]]   # most zoomed, then best score
        r = items[int(rep)][0]
        out.append(Box2D(r.x_min_px, r.y_min_px, r.x_max_px, r.y_max_px, float(s[i])))
        order = rest[~same]
    return out


class SlicedDetector:
    """A person detector run on the passes of a :class:`SliceLayout`, boxes merged (module docstring).

    Parameters
    ----------
    inner
        Object with ``detect(rgb) -> list[Box2D]`` for an image of any size, boxes in that image's pixels
        (an :class:`~perception.detection.ssdlite.SsdliteDetector` with ``min_score`` at or below this
        one's). For :attr:`info` it must carry ``path`` and ``sha256`` unless ``info`` is given.
    layout : SliceLayout
        Passes; its ``frame_hw_px`` must be the size of the frames given to :meth:`detect`.
    min_score : float
        Boxes below this score are dropped before merging, in [0, 1]. Default :data:`DEFAULT_MIN_SCORE`
        (0.3, the realism check's "found" score). On the twin's static test (3 seeds × 5 ranges × 75
        frames per lighting) every day frame has exactly one box at 0.3, 0.4 and 0.5 alike (the
        pedestrian), and at 0.3 dusk and night have 2 false boxes in 2 250 frames; raising it to 0.5
        would cost 146 of the 954 dusk frames with a detection and 133 of the 1 105 night ones.
    iou, cover_ios, edge_margin_px : float
        Merge parameters (:func:`merge_boxes`): IoU above which boxes are the same person (0.5); share of a
        box that another must cover to be the same person or to stand for a cut fragment (0.6); px within
        which a box edge counts as cut by an interior tile edge (2).
    info : ModelInfo, optional
        Default: role "detector", the inner file's path and sha256, family :data:`FAMILY`, input 300 × 300,
        class "person" with its COCO id 1.

    Attributes
    ----------
    name : str
    info : ModelInfo
    layout : SliceLayout
    imgsz : (int, int)
        The inner network input (height, width), px.
    conf, iou : float
        Score and NMS thresholds (``conf`` is ``min_score``), as the YOLO detectors name them.
    passes : int
        Detector runs per frame.
    """

    def __init__(self, inner, layout: SliceLayout = DEFAULT_LAYOUT, min_score: float = DEFAULT_MIN_SCORE,
                 iou: float = 0.5, cover_ios: float = 0.6, edge_margin_px: float = 2.0,
                 info: ModelInfo | None = None) -> None:
        if not callable(getattr(inner, "detect", None)):
            raise TypeError(f"inner: expected an object with detect(rgb), got {type(inner).__name__}")
        if not isinstance(layout, SliceLayout):
            raise TypeError(f"layout: expected a SliceLayout, got {type(layout).__name__}")
        self.inner = inner
        self.layout = layout
        self.min_score = self.conf = _check_number("min_score", min_score, 0.0, 1.0)
        self.iou = _check_number("iou", iou, 0.0, 1.0)
        self.cover_ios = _check_number("cover_ios", cover_ios, 0.0, 1.0)
        self.edge_margin_px = _check_number("edge_margin_px", edge_margin_px, 0.0, 64.0)
        self._tiles = layout.tiles()
        self.passes = len(self._tiles)
        self.imgsz = (INPUT_PX, INPUT_PX)
        if info is None:
            path, sha = getattr(inner, "path", None), getattr(inner, "sha256", None)
            if path is None or sha is None:
                raise TypeError("inner: carries no path/sha256 for the ModelInfo; pass info=")
            info = ModelInfo(role="detector", path=str(Path(path).resolve()), sha256=str(sha), family=FAMILY,
                             input_hw_px=(INPUT_PX, INPUT_PX), class_name="person", class_index=COCO_PERSON_ID)
        if not isinstance(info, ModelInfo):
            raise TypeError(f"info: expected a ModelInfo, got {type(info).__name__}")
        self.info = info
        self.name = f"sliced[{self.passes}]:{getattr(inner, 'name', type(inner).__name__)}"

    def tiles(self) -> list[tuple[int, int, int, int]]:
        """The passes as ``(x0, y0, x1, y1)`` frame pixels (end exclusive), in run order."""
        return list(self._tiles)

    def detect_raw(self, rgb: np.ndarray) -> list[tuple[Box2D, tuple[int, int, int, int]]]:
        """Every pass's boxes at or above ``min_score``, in frame pixels, each with its tile (before merging)."""
        _check_image(rgb)
        if rgb.shape[:2] != self.layout.frame_hw_px:
            raise ValueError(f"rgb.shape={rgb.shape}: the layout is for frames of (height, width)="
                             f"{self.layout.frame_hw_px}")
        found = []
        for tile in self._tiles:
            x0, y0, x1, y1 = tile
            crop = rgb if (x0, y0, x1, y1) == (0, 0, rgb.shape[1], rgb.shape[0]) else rgb[y0:y1, x0:x1]
            for b in self.inner.detect(crop):
                if b.score < self.min_score:
                    continue
                found.append((Box2D(min(b.x_min_px + x0, x1), min(b.y_min_px + y0, y1), min(b.x_max_px + x0, x1),
                                    min(b.y_max_px + y0, y1), b.score), tile))
        return found

    def detect(self, rgb: np.ndarray) -> list[Box2D]:
        """Person boxes in ``rgb``, highest score first.

        Parameters
        ----------
        rgb : (H, W, 3) uint8 array
            RGB frame of the layout's size.

        Returns
        -------
        list of Box2D
            Frame pixels, scores ≥ ``min_score``, merged across passes.
        """
        return merge_boxes(self.detect_raw(rgb), self.layout.frame_hw_px, self.iou, self.cover_ios,
                           self.edge_margin_px)

    def __repr__(self) -> str:
        return (f"SlicedDetector(name={self.name!r}, passes={self.passes}, min_score={self.min_score}, "
                f"iou={self.iou})")


def open_ssdlite_loop_detector(frame_hw=(360, 640), threads: int = 2, min_score: float = DEFAULT_MIN_SCORE,
                               layout: SliceLayout | None = None, onnx_path=None) -> SlicedDetector:
    """The camera loop's ``--detector coco-ssdlite``: the vendored SSDLite, sliced over the road band.

    Parameters
    ----------
    frame_hw : (int, int)
        Camera frame (height, width), px.
    threads : int
        onnxruntime intra-op threads, in [1, 1024] (default 2).
    min_score : float
        Score threshold of the merged boxes, in [0, 1].
    layout : SliceLayout, optional
        Default :func:`road_band_layout` for ``frame_hw``.
    onnx_path : str or Path, optional
        Default the vendored file (:data:`SHIPPED_SSDLITE`), whose sha256 must be
        :data:`~perception.detection.ssdlite.SSDLITE_SHA256`; another file is taken as it is.

    Raises
    ------
    WeightsError
        Missing, corrupt or not the shipped file.
    ValueError
        Bad threads, threshold or layout (a layout for another frame size).
    """
    frame_hw = tuple(int(v) for v in frame_hw)
    layout = road_band_layout(frame_hw) if layout is None else layout
    if isinstance(layout, SliceLayout) and layout.frame_hw_px != frame_hw:
        raise ValueError(f"layout.frame_hw_px={layout.frame_hw_px}: differs from frame_hw={frame_hw}")
    path = SHIPPED_SSDLITE if onnx_path is None else onnx_path
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"onnx_path: expected str or os.PathLike, got {type(path).__name__}")
    expected = SSDLITE_SHA256 if onnx_path is None else None
    inner = SsdliteDetector(path, expected_sha256=expected, threads=threads, min_score=min_score)
    return SlicedDetector(inner, layout, min_score=min_score)


__all__ = ["DEFAULT_LAYOUT", "DEFAULT_MIN_SCORE", "FAMILY", "SHIPPED_SSDLITE", "SliceLayout", "SlicedDetector",
           "TileRow", "merge_boxes", "open_ssdlite_loop_detector", "road_band_layout"]
