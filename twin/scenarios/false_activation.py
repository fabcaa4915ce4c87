"""False activations: did the car brake for something other than the test's pedestrian?

A run's AEB (the shipped nested PD behind :class:`~controllers.aeb.PathConflictPredictor`, or a user's
``--controller``) is *falsely activated* when it brakes for something that is not the pedestrian. The
:class:`FalseActivationMonitor` watches one run (an NCAP run of :mod:`twin.scenarios.ncap.runner` or a braking
run of :mod:`twin.scenarios.braking`) and judges its **brake onset**: the first control tick whose brake demand
exceeds the driver's hold.

Definitions (``docs/ncap.md``, "False activations"):

- **Brake demand** is the brake torque the DBW firmware requests for the tick's command
  (:func:`controllers.dbw.brake_torque_request_nm`). **The driver's hold** is what the speed-holding driver
  (:class:`controllers.driver.SpeedHoldDriver`) demands of the brake: nothing (it holds the speed with the
  throttle alone), so the threshold :data:`DRIVER_HOLD_BRAKE_NM` is 0 N·m and the onset is the first tick with
  any brake torque requested (for the shipped controller: ``brake_onset_time_s``).
- **The pedestrian is visible to the camera** at a time when (1) the roof camera has a line of sight to it
  past the scenario's parked cars (:func:`twin.scenarios.ncap.occlusion.visible`, the runner's own check) and
  (2) its 3D box (footprint × height), projected through the roof camera's intrinsics and pose at that
  moment and clipped to the image, is at least :data:`MIN_VISIBLE_HEIGHT_PX` tall — the smallest box the
  project's detector scoring counts (:data:`perception.detection.realism.MIN_BOX_HEIGHT_PX`); a pedestrian
  of a few pixels is in the image but nothing a detector can be asked to see. Checked every control tick
  (50 Hz). In camera runs a frame whose rendered segmentation gives the pedestrian a visible box at least
  that tall also counts (the earlier of the two wins: the benefit of the doubt goes to the system).
  ``pedestrian_visible_from_s`` is the first such time (None: never).
- **Causes**, in the order :attr:`cause` reports them (``causes`` lists every one that holds):

  ``no_vru``
      A run with the pedestrian removed (``--no-vru``): any brake demand above the hold.
  ``before_visible``
      The onset comes before ``pedestrian_visible_from_s`` (or the pedestrian is never visible). No slack
      for latency: a perception latency only delays a correct system's brake past the first sight, so a
      brake before it cannot be for the pedestrian.
  ``unmatched_detections``
      Camera runs: the conflict the controller acted on at the onset came from a track that the true
      pedestrian did not feed. Attribution: the onset's range is the conflict of one camera frame (its
      stamp); in that frame the path-conflict predictor is asked again, on the same tracks, speed, yaw rate
      and course, which track gave the conflict; the detections that fed that track are the frame
      observations nearest to it in each frame the tracker updated it, from its birth (within
      :data:`ASSOCIATION_GATE_M`);
      a detection *matches the pedestrian* when its box has IoU ≥ :data:`ATTRIBUTION_IOU` with a true
      pedestrian box of its frame (the segmentation's visible box; no true box: no match), or when it holds
      at least :data:`ATTRIBUTION_CONTAINED` of that visible box and is at most :data:`ATTRIBUTION_MAX_AREA_RATIO`
      times its area (a detector that boxes a partly hidden pedestrian whole, as the COCO SSDLite does with
      the child stepping out behind the parked cars). The track is the
      pedestrian's when at least :data:`MIN_MATCHED_SHARE` of the detections that fed it up to that frame
      match; otherwise the brake was driven by unmatched detections.

Nothing here changes the run: the monitor only reads, and the impact speeds the calculator grades stay as
they are.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from controllers.dbw.command import brake_torque_request_nm
from perception.detection.realism import MIN_BOX_HEIGHT_PX

DRIVER_HOLD_BRAKE_NM = 0.0
"""Brake torque the speed-holding driver holds, N·m: none (it holds the speed with the throttle)."""
MIN_VISIBLE_HEIGHT_PX = float(MIN_BOX_HEIGHT_PX)
"""Smallest projected (clipped) box height of a pedestrian in view, px (the detector scoring's 20 px)."""
ATTRIBUTION_IOU = 0.3
"""IoU with a true pedestrian box from which a detection counts as the pedestrian's (for attribution)."""
ATTRIBUTION_CONTAINED = 0.5
"""Share of a true (visible) pedestrian box inside a detection from which the detection also counts as the
pedestrian's: the pedestrian boxed whole while partly hidden."""
ATTRIBUTION_MAX_AREA_RATIO = 6.0
"""Largest detection area, in true visible box areas, for the containment rule (a box on a whole parked car
that holds a sliver of the pedestrian is no match)."""
MIN_MATCHED_SHARE = 0.5
"""Share of a track's detections that must match the pedestrian for the track to be the pedestrian's."""
ASSOCIATION_GATE_M = 3.0
"""Largest distance from a track to the frame observation taken as the detection that fed it, m."""
CAUSES = ("no_vru", "before_visible", "unmatched_detections")
"""The causes, in the order :attr:`FalseActivationMonitor.cause` picks the reported one."""

_CV_FROM_MJ = np.diag([1.0, -1.0, -1.0])


def _r(x: Optional[float], nd: int = 4) -> Optional[float]:
    return None if x is None else round(float(x), nd)


# ============================================================================================ visibility
class CameraView:
    """Whether a pedestrian box projects into the roof camera's image at least :data:`MIN_VISIBLE_HEIGHT_PX`
    tall, from the twin's camera pose now (cheap: eight corners, no rendering).

    Parameters
    ----------
    twin : twin.sim.Twin
        The twin (its model has the car's ``front_camera``; the rig gives the image size).
    """

    def __init__(self, twin) -> None:
        from twin.scene.compose import CAR_PREFIX
        self.twin = twin
        m = twin.model
        self.cam_id = m.camera(f"{CAR_PREFIX}front_camera").id
        rig = twin.config.scene.camera
        self.width_px, self.height_px = int(rig.width_px), int(rig.height_px)
        self.f_px = 0.5 * self.height_px / math.tan(math.radians(float(m.cam_fovy[self.cam_id])) / 2.0)

    def eye(self) -> np.ndarray:
        """The camera's optical centre now, world m."""
        return np.array(self.twin.data.cam_xpos[self.cam_id], dtype=float)

    def box_px(self, x_m: float, y_m: float, heading_rad: float, length_m: float, width_m: float,
               height_m: float, ground_m: float = 0.0) -> Optional[tuple]:
        """The box's projection clipped to the image ``(u0, v0, u1, v1)``, px; None when any corner is behind
        (or within 0.1 m of) the image plane or nothing of it is in the image."""
        d = self.twin.data
        pos = np.array(d.cam_xpos[self.cam_id], dtype=float)
        rot = np.array(d.cam_xmat[self.cam_id], dtype=float).reshape(3, 3) @ _CV_FROM_MJ
        c, s = math.cos(heading_rad), math.sin(heading_rad)
        corners = []
        for a in (-0.5, 0.5):
            for b in (-0.5, 0.5):
                cx = x_m + a * length_m * c - b * width_m * s
                cy = y_m + a * length_m * s + b * width_m * c
                corners.append((cx, cy, ground_m))
                corners.append((cx, cy, ground_m + height_m))
        cam = (np.asarray(corners) - pos) @ rot
        if np.any(cam[:, 2] <= 0.1):
            return None
        u = self.f_px * cam[:, 0] / cam[:, 2] + 0.5 * self.width_px
        v = self.f_px * cam[:, 1] / cam[:, 2] + 0.5 * self.height_px
        u0, u1 = max(0.0, float(u.min())), min(float(self.width_px), float(u.max()))
        v0, v1 = max(0.0, float(v.min())), min(float(self.height_px), float(v.max()))
        if u1 <= u0 or v1 <= v0:
            return None
        return u0, v0, u1, v1

    def in_image(self, *box, **kw) -> bool:
        """Whether :meth:`box_px` is at least :data:`MIN_VISIBLE_HEIGHT_PX` tall."""
        b = self.box_px(*box, **kw)
        return b is not None and b[3] - b[1] >= MIN_VISIBLE_HEIGHT_PX


# ============================================================================================ attribution
@dataclass
class _Fed:
    stamp_s: float
    iou: float
    score: float
    range_m: float
    matched: bool = False


def matches_truth(box_xyxy, truth_boxes) -> tuple[float, bool]:
    """(best IoU, whether the detection box matches a true pedestrian box) under the attribution rule:
    IoU ≥ :data:`ATTRIBUTION_IOU`, or holding ≥ :data:`ATTRIBUTION_CONTAINED` of a true box while at most
    :data:`ATTRIBUTION_MAX_AREA_RATIO` times its area."""
    b = np.asarray(box_xyxy, dtype=float)
    area_b = max(0.0, b[2] - b[0]) * max(0.0, b[3] - b[1])
    best_iou, matched = 0.0, False
    for t in truth_boxes:
        t = np.asarray(t, dtype=float)
        area_t = max(0.0, t[2] - t[0]) * max(0.0, t[3] - t[1])
        iw = max(0.0, min(b[2], t[2]) - max(b[0], t[0]))
        ih = max(0.0, min(b[3], t[3]) - max(b[1], t[1]))
        inter = iw * ih
        union = area_b + area_t - inter
        iou = inter / union if union > 0 else 0.0
        best_iou = max(best_iou, iou)
        held = area_t > 0 and inter / area_t >= ATTRIBUTION_CONTAINED and area_b <= ATTRIBUTION_MAX_AREA_RATIO * area_t
        matched = matched or iou >= ATTRIBUTION_IOU or held
    return best_iou, matched


class CameraAttribution:
    """Per camera frame: the true pedestrian boxes, the detections that fed each track, and which track gave
    the frame's conflict (a listener of :class:`~twin.scenarios.camera_loop.CameraLoop`).

    Parameters
    ----------
    loop : twin.scenarios.camera_loop.CameraLoop
        The run's camera loop; :meth:`on_frame` is added to its ``frame_listeners``.
    """

    def __init__(self, loop) -> None:
        self.loop = loop
        self.truth_visible_from_s: Optional[float] = None
        """First frame whose segmentation gives a pedestrian a visible box ≥ :data:`MIN_VISIBLE_HEIGHT_PX` tall."""
        self.detected_from_s: Optional[float] = None
        """First frame with a detection that matches a true pedestrian box (the attribution rule): the camera
        saw the pedestrian then, however small it was (a sliced detector finds people under the 20 px rule)."""
        self.fed: dict[int, list[_Fed]] = {}
        """Detections that fed each track id, in frame order."""
        self.conflict_source: dict[float, tuple] = {}
        """Frame stamp → ``("track", id)`` or ``("observation", _Fed)`` of the frame's conflict."""
        self.ground_truth = bool(getattr(loop, "ground_truth", True))
        loop.frame_listeners.append(self.on_frame)

    def on_frame(self, rec, labels) -> None:
        """Record one frame (``rec``: :class:`~twin.sensors.camera_range.FrameRecord`; ``labels``: the
        frame's :func:`~twin.sensors.ground_truth.pedestrian_labels`, None without ground truth)."""
        from controllers.range_gate import pedestrian_estimates
        loop, stamp = self.loop, float(rec.stamp_s)
        truth = [lb["bbox_visible"] for lb in (labels or []) if lb.get("bbox_visible") is not None]
        if self.truth_visible_from_s is None and any(b[3] - b[1] >= MIN_VISIBLE_HEIGHT_PX for b in truth):
            self.truth_visible_from_s = stamp
        obs = [o for o in rec.result.observations if o.position_car_m is not None]
        fed_obs = []
        for o in obs:
            iou, matched = matches_truth(o.box.xyxy, truth)
            rng = float(o.position_car_m[0]) - loop.mount_x_m
            fed_obs.append(_Fed(stamp, iou, float(getattr(o.box, "score", math.nan)), rng, matched))
            if matched and self.detected_from_s is None:
                self.detected_from_s = stamp
        tracker = loop.pipeline.tracker
        for track_id, lon, lat in self._updated_tracks(tracker, rec, stamp):
            best, best_d = None, ASSOCIATION_GATE_M
            for o, f in zip(obs, fed_obs):
                dist = math.hypot(float(o.position_car_m[0]) - lon, float(o.position_car_m[1]) - lat)
                if dist <= best_d:
                    best, best_d = f, dist
            if best is not None:
                self.fed.setdefault(track_id, []).append(best)
        if rec.measurement is None:
            return
        use_tracks = tracker is not None
        ests, srcs = pedestrian_estimates(rec.result, loop.mount_x_m, loop.mount_y_m, use_tracks)
        pose = rec.ego if rec.ego is not None else loop._pose()          # the car when the frame was taken
        c = loop.sensor.predictor.nearest(ests, pose.speed_mps, float(rec.yaw_rate_rad_s), rec.curvature_1pm)
        if c is None:
            return
        src = srcs[c.index]
        if use_tracks:
            self.conflict_source[stamp] = ("track", int(src.track_id))
        else:
            j = next((k for k, o in enumerate(obs) if o is src), None)
            if j is not None:
                self.conflict_source[stamp] = ("observation", fed_obs[j])

    def _updated_tracks(self, tracker, rec, stamp: float) -> list[tuple[int, float, float]]:
        """``(track id, x, y in the car frame)`` of every track a detection of this frame fed, tentative ones
        included (the tracker's own list: a track's first detections come before it is confirmed); without
        that list, the frame's confirmed tracks."""
        if tracker is None:
            return []
        tracks = getattr(tracker, "_tracks", None)
        if tracks is None:
            return [(t.track_id, t.longitudinal_m, t.lateral_m) for t in rec.result.tracks]
        pose = rec.ego if getattr(rec, "ego", None) is not None else self.loop._pose()   # the car at the frame
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        out = []
        for t in tracks:
            if abs(t.last_hit_s - stamp) < 1e-9:       # updated (or born) by this frame's detections
                dx, dy = float(t.x[0]) - pose.x_m, float(t.x[1]) - pose.y_m
                out.append((int(t.track_id), c * dx + s * dy, -s * dx + c * dy))
        return out

    def judge(self, frame_stamp_s: Optional[float]) -> dict:
        """Attribution of the conflict of the frame stamped ``frame_stamp_s``: ``{"source", "track_id",
        "detections", "matched", "unmatched" (bool or None: not decidable), "text"}``."""
        out = {"source": None, "track_id": None, "detections": 0, "matched": 0, "unmatched": None, "text": ""}
        if not self.ground_truth:
            out["text"] = "no ground truth rendered: attribution not possible"
            return out
        if frame_stamp_s is None:
            out["text"] = "no camera conflict reached the controller at the onset"
            return out
        key = next((k for k in self.conflict_source if abs(k - frame_stamp_s) < 1e-9), None)
        if key is None:
            out["text"] = f"the frame at {frame_stamp_s:.2f} s has no recorded conflict source"
            return out
        kind, ref = self.conflict_source[key]
        if kind == "track":
            fed = [f for f in self.fed.get(ref, []) if f.stamp_s <= key + 1e-9]
            out.update(source="track", track_id=ref)
            what = f"track {ref} (frame {key:.2f} s)"
        else:
            fed = [ref]
            out["source"] = "observation"
            what = f"a detection of the frame at {key:.2f} s"
        n = len(fed)
        k = sum(1 for f in fed if f.matched)
        out.update(detections=n, matched=k)
        if n == 0:
            out["text"] = f"{what}: no detection recorded as feeding it"
            return out
        out["unmatched"] = k < MIN_MATCHED_SHARE * n
        scores = [f.score for f in fed if math.isfinite(f.score)]
        rngs = [f.range_m for f in fed]
        out["text"] = (f"{what}: {k} of {n} detections that fed it match a true pedestrian box "
                       f"(IoU >= {ATTRIBUTION_IOU:g}, or holding >= {ATTRIBUTION_CONTAINED:g} of it)"
                       + (f", scores {min(scores):.2f}-{max(scores):.2f}" if scores else "")
                       + f", ranges {min(rngs):.1f}-{max(rngs):.1f} m")
        return out


# ============================================================================================ the monitor
@dataclass
class FalseActivationMonitor:
    """Watches one run; :meth:`control` once per control tick, :meth:`result` at the end.

    Parameters
    ----------
    view : CameraView or None
        The roof camera's projection (None: the image test is skipped, line of sight alone decides).
    vru : bool
        Whether the scene has the test's pedestrian (False: ``--no-vru``).
    attribution : CameraAttribution or None
        The camera run's frame attribution.
    """

    view: Optional[CameraView] = None
    vru: bool = True
    attribution: Optional[CameraAttribution] = None
    geometry_visible_from_s: Optional[float] = None
    onset_s: Optional[float] = None
    onset_demand_nm: float = 0.0
    onset_frame_s: Optional[float] = None
    onset_attribution: Optional[dict] = None
    peak_demand_nm: float = 0.0
    _extra: dict = field(default_factory=dict)

    def pedestrian(self, time_s: float, x_m: float, y_m: float, heading_rad: float, length_m: float, width_m: float,
                   height_m: float, in_sight=True, ground_m: float = 0.0) -> bool:
        """Test the pedestrian's visibility at ``time_s``; ``in_sight``: the line of sight past the parked cars
        (a bool, or a callable evaluated only when the box is in the image)."""
        if not self.vru or self.geometry_visible_from_s is not None:
            return self.geometry_visible_from_s is not None
        ok = self.view is None or self.view.in_image(x_m, y_m, heading_rad, length_m, width_m, height_m,
                                                     ground_m=ground_m)
        ok = ok and bool(in_sight() if callable(in_sight) else in_sight)
        if ok:
            self.geometry_visible_from_s = float(time_s)
        return ok

    def control(self, time_s: float, command, conflict_frame_s: Optional[float] = None) -> None:
        """One control tick's command (a :class:`~controllers.dbw.DbwCommand`); ``conflict_frame_s``: the stamp of
        the camera frame whose conflict the controller got this tick (None: none, or not a camera run)."""
        demand = float(brake_torque_request_nm(command.brake))
        self.peak_demand_nm = max(self.peak_demand_nm, demand)
        if self.onset_s is None and demand > DRIVER_HOLD_BRAKE_NM:
            self.onset_s, self.onset_demand_nm, self.onset_frame_s = float(time_s), demand, conflict_frame_s
            if self.attribution is not None:
                self.onset_attribution = self.attribution.judge(conflict_frame_s)

    @property
    def visible_from_s(self) -> Optional[float]:
        """``pedestrian_visible_from_s``: the earliest of the geometric test, a camera frame's truth box and a
        camera frame's detection that matches the truth (the camera demonstrably saw the pedestrian)."""
        if not self.vru:
            return None
        att = self.attribution
        times = [t for t in (self.geometry_visible_from_s,
                             att.truth_visible_from_s if att is not None else None,
                             att.detected_from_s if att is not None else None)
                 if t is not None]
        return min(times) if times else None

    def causes(self) -> list[str]:
        """Every cause that holds (see the module docstring), in :data:`CAUSES` order."""
        if self.onset_s is None:
            return []
        if not self.vru:
            return ["no_vru"]
        out = []
        vis = self.visible_from_s
        if vis is None or self.onset_s < vis - 1e-9:
            out.append("before_visible")
        if self.onset_attribution is not None and self.onset_attribution.get("unmatched"):
            out.append("unmatched_detections")
        return out

    def result(self) -> dict:
        """The run's flat metrics: ``pedestrian_visible_from_s``, ``brake_demand_onset_s``, ``false_activation``
        (bool), ``false_activation_time_s``, ``false_activation_cause``, ``false_activation_causes`` (``;``-joined),
        ``false_activation_detail``, ``vru``; camera runs also ``camera_truth_visible_from_s`` and
        ``false_activation_track_id``."""
        causes = self.causes()
        vis = self.visible_from_s
        parts = []
        if self.onset_s is None:
            parts.append(f"no brake demand above the driver's hold ({DRIVER_HOLD_BRAKE_NM:g} N·m)")
        else:
            parts.append(f"brake demand {self.onset_demand_nm:.0f} N·m from {self.onset_s:.2f} s")
            if not self.vru:
                parts.append("no pedestrian in the scene (--no-vru)")
            elif vis is None:
                parts.append("the pedestrian was never visible to the camera")
            else:
                parts.append(f"pedestrian visible to the camera from {vis:.2f} s")
            if self.onset_attribution is not None and self.onset_attribution.get("text"):
                parts.append("acted on " + self.onset_attribution["text"])
        out = {
            "vru": bool(self.vru),
            "pedestrian_visible_from_s": _r(vis),
            "brake_demand_onset_s": _r(self.onset_s),
            "false_activation": bool(causes),
            "false_activation_time_s": _r(self.onset_s) if causes else None,
            "false_activation_cause": causes[0] if causes else None,
            "false_activation_causes": ";".join(causes),
            "false_activation_detail": "; ".join(parts),
        }
        if self.attribution is not None:
            out["camera_truth_visible_from_s"] = _r(self.attribution.truth_visible_from_s)
            out["camera_detected_from_s"] = _r(self.attribution.detected_from_s)
            att = self.onset_attribution or {}
            out["false_activation_track_id"] = att.get("track_id")
        return out


# ============================================================================================ verdict side
def _missing(v: Any) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


def _flag(v: Any) -> Optional[bool]:
    if _missing(v):
        return None
    if isinstance(v, str):
        return v.strip().lower() in ("true", "1", "yes")
    return bool(v)


def false_activation_verdict(metrics: Mapping[str, Any]) -> dict:
    """The verdict's ``false_activation`` object and ``pedestrian_visible_from_s`` from a run's flat metrics (or
    a results row). Runs recorded before false activations were judged give ``flagged: None``.

    Returns
    -------
    dict
        ``{"false_activation": {"flagged", "time_s", "cause", "causes", "detail"}, "pedestrian_visible_from_s",
        "vru"}``.
    """
    flagged = _flag(metrics.get("false_activation"))
    causes = metrics.get("false_activation_causes")
    cause = metrics.get("false_activation_cause")
    t = metrics.get("false_activation_time_s")
    vis = metrics.get("pedestrian_visible_from_s")
    vru = _flag(metrics.get("vru"))
    detail = metrics.get("false_activation_detail")
    return {
        "false_activation": {
            "flagged": flagged,
            "time_s": None if _missing(t) else float(t),
            "cause": None if _missing(cause) or cause == "" else str(cause),
            "causes": [c for c in str(causes).split(";") if c] if not _missing(causes) else [],
            "detail": "not recorded (run made before false activations were judged)" if flagged is None
            else ("" if _missing(detail) else str(detail)),
        },
        "pedestrian_visible_from_s": None if _missing(vis) else float(vis),
        "vru": True if vru is None else vru,
    }


def count(verdicts: Sequence[Mapping[str, Any]]) -> tuple[int, int]:
    """(flagged runs, runs) of verdicts made by :func:`false_activation_verdict` (or containing its keys)."""
    n = sum(1 for v in verdicts if (v.get("false_activation") or {}).get("flagged"))
    return n, len(verdicts)


__all__ = ["FalseActivationMonitor", "CameraView", "CameraAttribution", "false_activation_verdict", "count",
           "DRIVER_HOLD_BRAKE_NM", "MIN_VISIBLE_HEIGHT_PX", "ATTRIBUTION_IOU", "ATTRIBUTION_CONTAINED",
           "ATTRIBUTION_MAX_AREA_RATIO", "matches_truth", "MIN_MATCHED_SHARE", "CAUSES"]
