"""The camera-in-the-loop parts of a braking run (``twin brake --perception camera``).

:class:`CameraLoop` owns the roof camera's renderer, the perception pipeline and the
:class:`~twin.sensors.camera_range.CameraRange` the controller polls; per frame it records the ground
truth (the pedestrian's visible box from a segmentation render, the true gap at the frame's time) and
optionally writes an annotated ``video.mp4``. With lane keeping on the camera (:meth:`CameraLoop.lane_camera`)
the lane detector gets the very frame the pedestrian pipeline got: one render per frame feeds both, and
the lane's curvature (:attr:`CameraLoop.lane_curvature_1pm`) shapes the AEB predictor's course. Sensor noise (Gaussian, ``NOISE_DN``) is drawn from the
run's seed, and so are the pedestrian's looks (:func:`camera_pedestrian`), so a seed fixes the run.

Pipelined (the default where the process has two threads or more, :mod:`perception.threads`, and the latency
is fixed): the detector works on frame k on a background thread while the run steps the physics and
renders frame k+1 (:class:`~twin.sensors.camera_range.CameraRange`'s module notes). What a frame's row
needs of the world — the true gap, the segmentation's ground truth, the brake request for the video — is
taken when the frame is rendered; the rest when its step is done. A run is the same byte for byte
pipelined or not. A run that logs (``recorder``) is sequential, so that its log's messages keep their order.

This module knows nothing of the braking scenario: :mod:`twin.scenarios.braking` imports it (one way).
"""
from __future__ import annotations

import math
import statistics
import time
from pathlib import Path

import cv2
import numpy as np

from perception.tracking.tracker import EgoPose
from twin.scene.pedestrian import Motion, PedestrianSpec, random_appearance
from perception.detection.yolo_decode import box_iou
from twin.sensors.camera import Camera, add_sensor_noise
from twin.sensors.camera_range import CameraRange, CameraRangeParams, FrameRecord
from twin.sensors.ground_truth import pedestrian_labels
from twin.sensors.overlay import annotate_frame
from twin.sensors.models import load_models, models_record
from twin.sensors.perception import make_pipeline

NOISE_DN = 2.0
"""Std of the Gaussian sensor noise added to every frame, digital numbers (0–255)."""
IOU_MATCH = 0.5
"""IoU with the true visible box that counts a detection as the pedestrian."""


def camera_pedestrian(x_m: float, y_m: float, seed: int) -> PedestrianSpec:
    """The braking run's pedestrian with looks and height drawn from ``seed`` (facing the car)."""
    rng = np.random.default_rng([seed, 0xCA4E])
    return PedestrianSpec(Motion(start=(x_m, y_m), heading_rad=math.pi), appearance=random_appearance(rng),
                          height_scale=float(rng.uniform(0.92, 1.08)))


class CameraLoop:
    """Camera, pipeline and range source of one braking run.

    Parameters
    ----------
    twin : Twin
        The run's twin (its scene must contain the camera rig).
    ped_x_m : float
        The pedestrian's world x (for the true gap).
    seed : int
        Seed of the sensor noise.
    params : CameraRangeParams
        Camera rate, latency model, corridor.
    tracker : bool
        Track (True) or feed raw per-frame ranges to the controller.
    models : (detector, box3d) or None
        Loaded perception models (default: the shipped ones).
    video_path : Path or None
        Write an annotated MP4 here.
    ground_truth : bool
        Render the segmentation each frame to score detections (off for benchmarks).
    predictor_for : callable, optional
        ``predictor_for(mount_x_m, mount_y_m) -> PathConflictPredictor`` for the camera mount (car frame, m):
        the AEB predictor of the range source (default: the one of ``params``' corridor).
    pipelined : bool, optional
        Run the perception step of frame k while frame k+1 is rendered (see the module notes). Default:
        when the process's thread budget (:func:`perception.threads.thread_budget`) is 2 or more.
    """

    def __init__(self, twin, ped_x_m: float, seed: int, params: CameraRangeParams, tracker: bool = True,
                 models=None, video_path: Path | None = None, ground_truth: bool = True, predictor_for=None,
                 pipelined: bool | None = None) -> None:
        self.twin, self.ped_x_m, self.ground_truth = twin, float(ped_x_m), ground_truth
        rig = twin.config.scene.camera
        self.cam = Camera(twin.model, twin.data, rig.width_px, rig.height_px, twin.pedestrians.geom_owner)
        model = self.cam.model_in_car()
        self.camera_model = model
        """The camera's :class:`~perception.camera_model.PinholeCamera` in the car (intrinsics, mount)."""
        detector, box3d = models if models is not None else load_models()
        self.pipeline = make_pipeline(model, detector=detector, box3d=box3d, tracker=tracker,
                                      self_mask=self.cam.self_mask())
        self.mount_x_m = float(model.position_in_car_m[0])
        self.mount_y_m = float(model.position_in_car_m[1])
        self._noise = np.random.default_rng([seed, 0x0015E])
        self.lane_curvature_1pm: float | None = None
        """The latest delivered lane curvature (1/m) when a lane camera shares the frames, else None."""
        self.true_gap_fn = None
        """Callable giving the true gap now (m; e.g. along a curved road); default: the x difference."""
        self.lane = None
        """The :class:`~twin.sensors.lane_camera.LaneCamera` made by :meth:`lane_camera`, if any."""
        self.renders = 0
        """Frames rendered (one per camera frame, shared with the lane camera)."""
        self._shared: tuple[float, np.ndarray] | None = None
        self.rows: list[dict] = []
        self.render_ms: list[float] = []
        self._writer = None
        self._recorder = None
        self.frame_listeners: list = []
        """Callables ``fn(record, labels)`` called after each frame (``labels``: the frame's ground-truth
        pedestrian labels, None without ground truth), e.g. the false-activation attribution."""
        if video_path is not None:
            self._writer = cv2.VideoWriter(str(video_path), cv2.VideoWriter_fourcc(*"mp4v"), params.rate_hz,
                                           (rig.width_px, rig.height_px))
        if pipelined is None:
            from perception.threads import thread_budget
            pipelined = thread_budget() >= 2
        self.sensor = CameraRange(self.pipeline, render=self._render, pose=self._pose, mount_x_m=self.mount_x_m,
                                  params=params, on_frame=self._on_frame, mount_y_m=self.mount_y_m,
                                  yaw_rate=lambda: twin.yaw_rate_rad_s, curvature=self._curvature,
                                  predictor=predictor_for(self.mount_x_m, self.mount_y_m) if predictor_for else None,
                                  on_capture=self._capture, pipelined=bool(pipelined))

    @property
    def pipelined(self) -> bool:
        """Whether frames are processed on a background thread while the next is rendered."""
        return self.sensor.pipelined and self.sensor.params.latency == "fixed"

    @property
    def recorder(self):
        """A :class:`~twin.record.recorder.Recorder` that gets every frame (set by the run; None: none).
        Setting one makes the loop sequential (the log's messages keep the order of a sequential run)."""
        return self._recorder

    @recorder.setter
    def recorder(self, value) -> None:
        self._recorder = value
        if value is not None:
            self.sensor.pipelined = False

    def _curvature(self):
        """The lane's curvature for the AEB course (1/m), or None without a lane estimate."""
        return self.lane_curvature_1pm

    def _render(self) -> np.ndarray:
        t0 = time.perf_counter()
        rgb = self.cam.render_rgb()
        self.render_ms.append(1e3 * (time.perf_counter() - t0))
        self.renders += 1
        frame = add_sensor_noise(rgb, self._noise, NOISE_DN)
        self._shared = (float(self.twin.time_s), frame)
        return frame

    def shared_frame(self) -> np.ndarray:
        """The frame rendered at this simulation instant (noise included), rendering one if there is none."""
        if self._shared is not None and self._shared[0] == float(self.twin.time_s):
            return self._shared[1]
        return self._render()

    def lane_camera(self, seed: int):
        """A :class:`~twin.sensors.lane_camera.LaneCamera` on this loop's renderer and frames (same rate and
        fixed latency as the pedestrian camera, so its frames are the pedestrian pipeline's frames)."""
        from twin.sensors.lane_camera import LaneCamera
        p = self.sensor.params
        self.lane = LaneCamera(self.twin, rate_hz=p.rate_hz, latency_s=p.fixed_latency_s, seed=seed, camera=self.cam,
                               frame_source=self.shared_frame)
        return self.lane

    def _pose(self) -> EgoPose:
        s = self.twin.state()
        return EgoPose(s.chassis_x_m, s.chassis_y_m, s.yaw_rad, s.speed_mps)

    def _capture(self, stamp_s: float) -> dict:
        """What a frame's row needs of the world when the frame is taken (on the simulation's thread)."""
        true_gap = (float(self.true_gap_fn()) if self.true_gap_fn is not None
                    else self.ped_x_m - self.twin.state().mount_x_m)
        labels = None
        if self.ground_truth:
            labels = pedestrian_labels(self.cam, self.twin.pedestrians, stamp_s, full_silhouettes=False)
        brake_nm = self.twin.actuation.brake_request_nm if self._writer is not None else None
        return {"true_gap_m": true_gap, "labels": labels, "brake_request_nm": brake_nm}

    def _on_frame(self, rec: FrameRecord) -> None:
        ctx = rec.context
        true_gap, labels = ctx["true_gap_m"], ctx["labels"]
        gt_box, best_iou = None, 0.0
        if labels is not None:
            gt_box = labels[0]["bbox_visible"] if labels else None
            if gt_box is not None:
                boxes = [o.box.xyxy for o in rec.result.observations]
                best_iou = float(box_iou(np.array(boxes), gt_box).max()) if boxes else 0.0
        near = [o for o in rec.result.observations if o.position_car_m is not None]
        raw = min((float(o.position_car_m[0]) - self.mount_x_m for o in near), default=math.nan)
        self.rows.append({
            "stamp_s": rec.stamp_s, "true_gap_m": true_gap, "gt_visible": gt_box is not None,
            "detected": best_iou >= IOU_MATCH, "n_detections": len(rec.result.observations),
            "raw_range_m": raw,
            "measured_m": rec.measurement.distance_m if rec.measurement is not None else math.nan,
            "wall_s": rec.wall_s,
            "aeb_curvature_1pm": rec.curvature_1pm if rec.curvature_1pm is not None else math.nan,
            **rec.result.timings_ms,
        })
        for listener in self.frame_listeners:
            listener(rec, labels)
        if self._writer is not None:
            self._writer.write(self._annotate(rec, gt_box, true_gap, ctx["brake_request_nm"]))
        if self._recorder is not None:
            self._recorder.camera_frame(rec.stamp_s, rec.rgb, self.camera_model, rec.result.observations,
                                        self.mount_x_m, None if labels is None else [lb["bbox_visible"] for lb in labels],
                                        rec.ego, rec.yaw_rate_rad_s, rec.curvature_1pm)

    def _annotate(self, rec: FrameRecord, gt_box, true_gap: float, brake_nm: float) -> np.ndarray:
        m = rec.measurement
        if m is None:
            target = "no target"
        elif m.range_rate_mps is not None:
            target = f"track {m.distance_m:5.1f} m  rate {m.range_rate_mps:+.1f} m/s"
        else:
            target = f"range {m.distance_m:5.1f} m"
        return annotate_frame(rec.rgb, gt_box, rec.result.observations,
                              (f"t {rec.stamp_s:5.2f} s   true gap {true_gap:5.1f} m", target,
                               f"brake cmd {brake_nm:6.0f} N.m"))

    def metrics(self, measured_range_rmse_m: float | None) -> dict:
        """The ``perception`` block of ``metrics.json``."""
        rows = self.rows
        gt = [r for r in rows if r["gt_visible"]]
        det = sum(r["detected"] for r in gt)
        raw_err = [r["raw_range_m"] - r["true_gap_m"] for r in rows if math.isfinite(r["raw_range_m"])]
        meas_err = [r["measured_m"] - r["true_gap_m"] for r in rows if math.isfinite(r["measured_m"])]

        def rms(e):
            return float(math.sqrt(sum(x * x for x in e) / len(e))) if e else None

        stage = {k: float(statistics.median(r[k] for r in rows)) if rows else None
                 for k in ("detector_ms", "box3d_ms", "ranging_ms", "tracker_ms")}
        stage["render_ms"] = float(statistics.median(self.render_ms)) if self.render_ms else None
        p = self.sensor.params
        return {
            "frames": len(rows),
            "gt_visible_frames": len(gt),
            "detection_rate": det / len(gt) if gt else None,
            "frames_with_extra_detections": sum(1 for r in rows if r["n_detections"] > (1 if r["detected"] else 0)),
            "raw_range_rmse_m": rms(raw_err),
            "frame_range_rmse_m": rms(meas_err),
            "measured_range_rmse_m": measured_range_rmse_m,
            "tracker": self.pipeline.tracker is not None,
            "camera_hz": p.rate_hz,
            "latency_model": p.latency,
            "latency_s": p.fixed_latency_s if p.latency == "fixed" else (
                float(statistics.mean(r["wall_s"] for r in rows)) if rows else None),
            "median_stage_ms": stage,
            "models": models_record(self.pipeline.detector, self.pipeline.box3d),
        }

    def close(self) -> None:
        """Finish the frames in flight, release the renderer and finish the video."""
        try:
            self.sensor.drain()
        finally:
            self._close_outputs()

    def _close_outputs(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        self.cam.close()
