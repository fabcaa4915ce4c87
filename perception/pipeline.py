"""Camera frame → pedestrian ranges: 2D detector, 3D box, range cues and fusion, tracker (pure).

The same object runs in the twin and on the car: it takes an RGB frame, its time stamp and the car's
dead-reckoned pose, and returns the per-box observations (all cues), the confirmed tracks, and the time
each stage took. It never imports the simulator.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from perception.camera_model import PinholeCamera
from perception.tracking.ranging import (RangeCue, RangeErrorModel, box3d_range, fuse, ground_plane_range,
                                height_prior_range, position_car_m)
from perception.tracking.tracker import Detection, EgoPose, PedestrianTracker, TrackerConfig, TrackEstimate

STAGES = ("detector_ms", "box3d_ms", "ranging_ms", "tracker_ms")
"""Per-frame timing keys of :class:`FrameResult`."""


def usable_boxes(boxes: list) -> list:
    """The boxes with a positive width and height (px): any detector may return a box collapsed to a line
    where it clips at the image border, and such a box can be neither cropped nor ranged."""
    keep = []
    for b in boxes:
        x0, y0, x1, y1 = (float(v) for v in b.xyxy)
        if x1 > x0 and y1 > y0:
            keep.append(b)
    return keep


@dataclass(frozen=True)
class Observation:
    """One detected pedestrian in one frame.

    ``box`` is the detector's box (its ``xyxy`` in px and ``score``); ``box3d`` the 3D-box solution
    (``None`` without a 3D model); ``cues`` every range cue by name; ``fused`` their fusion;
    ``position_car_m`` / ``cov_car_m2`` the fused ground position in the car frame.
    """

    box: object
    box3d: object | None
    cues: dict[str, RangeCue]
    fused: RangeCue
    position_car_m: np.ndarray | None
    cov_car_m2: np.ndarray | None


@dataclass(frozen=True)
class FrameResult:
    """What :meth:`PerceptionPipeline.process` returns for one frame."""

    stamp_s: float
    observations: list[Observation]
    tracks: list[TrackEstimate]
    timings_ms: dict[str, float]

    @property
    def total_ms(self) -> float:
        """Sum of the stage times, ms."""
        return float(sum(self.timings_ms.values()))


@dataclass
class PerceptionPipeline:
    """Detector + optional 3D-box estimator + range fusion + optional tracker.

    Parameters
    ----------
    detector
        Object with ``detect(rgb) -> list[Box2D]`` (``perception.detection.detector``).
    camera : PinholeCamera
        Intrinsics and the camera's pose in the car.
    box3d
        Object with ``estimate(rgb, boxes_xyxy, camera) -> list[Box3D]`` (``perception.box3d.estimator``), or None.
    error_model : RangeErrorModel
        Constants of the cues' error models.
    tracker_config : TrackerConfig or None
        None disables tracking (observations only).
    self_mask : (H, W) bool array or None
        Pixels where the car's own body (hood, mirror) hides the scene. A box whose bottom edge meets it
        is treated as cut at the bottom: no ground-plane, height-prior or 3D-box range (its feet are
        hidden, so every cue would read too far).
    hidden_margin_frac : float
        "Meets" allows a gap of this share of the box's height (at least 2 px) between the box's bottom edge
        and the mask: a detector's box of a body cut by the hood can end a few pixels above the hood's edge.
    """

    detector: object
    camera: PinholeCamera
    box3d: object | None = None
    error_model: RangeErrorModel = field(default_factory=RangeErrorModel)
    tracker_config: TrackerConfig | None = field(default_factory=TrackerConfig)
    self_mask: np.ndarray | None = None
    hidden_margin_frac: float = 0.0

    def __post_init__(self) -> None:
        if not (0.0 <= self.hidden_margin_frac <= 0.5):
            raise ValueError(f"hidden_margin_frac={self.hidden_margin_frac!r}: allowed range [0, 0.5]")
        if self.self_mask is not None:
            self.self_mask = np.asarray(self.self_mask, dtype=bool)
            if self.self_mask.shape != (self.camera.height_px, self.camera.width_px):
                raise ValueError(f"self_mask: shape {self.self_mask.shape} is not the camera's "
                                 f"{(self.camera.height_px, self.camera.width_px)}")
        self.tracker = PedestrianTracker(self.tracker_config) if self.tracker_config is not None else None

    def reset(self) -> None:
        """Forget every track."""
        if self.tracker is not None:
            self.tracker.reset()

    def bottom_hidden(self, xyxy) -> bool:
        """Whether the box's bottom edge meets the car's own body (``self_mask``)."""
        if self.self_mask is None:
            return False
        h, w = self.self_mask.shape
        margin = max(2, int(round(self.hidden_margin_frac * (float(xyxy[3]) - float(xyxy[1])))))
        r0 = min(h - 1, int(xyxy[3]) + 2)
        r1 = min(h, int(xyxy[3]) + margin + 1)
        x1, x2 = max(0, int(xyxy[0])), min(w, int(np.ceil(xyxy[2])))
        return bool(self.self_mask[r0:max(r1, r0 + 1), x1:x2].any()) if x2 > x1 else False

    def observe(self, rgb: np.ndarray, boxes: list) -> tuple[list[Observation], float, float]:
        """Range the given detector boxes; returns observations and the 3D-box and ranging times (ms)."""
        t0 = time.perf_counter()
        solved = [None] * len(boxes)
        if self.box3d is not None and boxes:
            xyxy = np.array([b.xyxy for b in boxes], dtype=float)
            solved = self.box3d.estimate(rgb, xyxy, self.camera)
        t1 = time.perf_counter()
        obs = []
        for b, s in zip(boxes, solved):
            xyxy = b.xyxy
            if self.bottom_hidden(xyxy):
                hidden = RangeCue("", math.nan, math.inf, False, "bottom edge hidden by the car's own body")
                cues = {name: replace(hidden, source=name) for name in ("ground_plane", "height_prior", "box3d")}
                obs.append(Observation(b, s, cues, replace(hidden, source="fused"), None, None))
                continue
            cues = {"ground_plane": ground_plane_range(self.camera, xyxy, self.error_model),
                    "height_prior": height_prior_range(self.camera, xyxy, self.error_model)}
            if s is not None:
                cues["box3d"] = box3d_range(self.camera, xyxy, s.center_cam_m, s.truncated, self.error_model)
            fused = fuse(list(cues.values()), self.error_model)
            pos = cov = None
            if fused.valid:
                pos, cov = position_car_m(self.camera, xyxy, fused)
            obs.append(Observation(b, s, cues, fused, pos, cov))
        t2 = time.perf_counter()
        return obs, 1e3 * (t1 - t0), 1e3 * (t2 - t1)

    def process(self, rgb: np.ndarray, stamp_s: float, ego: EgoPose | None = None) -> FrameResult:
        """Run every stage on one frame taken at ``stamp_s`` (s) with the car at ``ego`` (odometry frame)."""
        if not (isinstance(rgb, np.ndarray) and rgb.ndim == 3 and rgb.shape[2] == 3):
            raise ValueError(f"rgb: expected an H×W×3 array, got shape {getattr(rgb, 'shape', None)}")
        if (rgb.shape[1], rgb.shape[0]) != (self.camera.width_px, self.camera.height_px):
            raise ValueError(f"rgb: frame is {rgb.shape[1]}×{rgb.shape[0]} px but the camera model is "
                             f"{self.camera.width_px}×{self.camera.height_px} px")
        if not math.isfinite(stamp_s):
            raise ValueError(f"stamp_s={stamp_s!r}: must be finite")
        ego = ego or EgoPose(0.0, 0.0, 0.0, 0.0)
        t0 = time.perf_counter()
        boxes = usable_boxes(self.detector.detect(rgb))
        t1 = time.perf_counter()
        obs, box3d_ms, ranging_ms = self.observe(rgb, boxes)
        t2 = time.perf_counter()
        tracks: list[TrackEstimate] = []
        if self.tracker is not None:
            dets = [Detection(float(o.position_car_m[0]), float(o.position_car_m[1]),
                              tuple(map(tuple, o.cov_car_m2))) for o in obs if o.position_car_m is not None]
            tracks = self.tracker.update(stamp_s, ego, dets)
        t3 = time.perf_counter()
        timings = {"detector_ms": 1e3 * (t1 - t0), "box3d_ms": box3d_ms, "ranging_ms": ranging_ms,
                   "tracker_ms": 1e3 * (t3 - t2)}
        return FrameResult(float(stamp_s), obs, tracks, timings)
