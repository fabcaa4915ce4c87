"""The ``camera`` perception of a Euro NCAP run: the roof camera, the perception pipeline, the AEB predictor.

:class:`NcapCamera` wraps :class:`~twin.scenarios.camera_loop.CameraLoop` (the renderer, the shipped YOLOv5
detector + 3D box + tracker, the frame clock and the latency queue of ``twin brake --perception camera``):
15 Hz frames, a fixed 0.10 s latency. Each frame's confirmed tracks become
:class:`~controllers.aeb.PedestrianEstimate` in the camera mount's frame
(:func:`~controllers.range_gate.pedestrian_estimates`, through
:func:`~controllers.range_gate.conflict_range`) and go to a
:class:`~controllers.aeb.PathConflictPredictor` with the runner's own :class:`~controllers.aeb.AebConfig`
(the truth and noisy paths' swept path and horizon), re-based from the twin's sensor-mount site to the
camera's mount. The predictor runs at the frame's time on the car's speed and yaw rate then; its conflict
distance reaches the runner a latency later, and the runner subtracts the travel since the frame.

The pedestrian is the scene's own (its :class:`~twin.scene.pedestrian.Motion`, time only); the lighting
(night: the low beams and lit street lamps) is the scene's, set by :func:`twin.scenarios.ncap.runner.twin_config`.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Optional

from controllers.aeb import AebConfig, PathConflictPredictor
from controllers.longitudinal import RangeMeasurement

CAMERA_HZ = 15.0
"""Frame rate of the roof camera, Hz (the C920 of the paper)."""
CAMERA_LATENCY_S = 0.10
"""Fixed capture + inference latency from a frame to the AEB, s."""


class NcapCamera:
    """Roof camera + perception + path-conflict predictor of one NCAP run.

    Parameters
    ----------
    twin : twin.sim.Twin
        The reset twin (its scene has the roof camera rig).
    aeb_config : AebConfig
        The runner's AEB configuration; ``front_from_mount_m`` and ``centre_y_from_mount_m`` are replaced by
        the camera mount's.
    ped_x_m : float
        The pedestrian's start x in the world, m (the camera loop's default true gap; see ``true_gap_fn``).
    seed : int
        Seed of the sensor noise.
    ground_truth : bool
        Render the segmentation each frame to score detections (first detection, detection rate).
    models : (detector, box3d), optional
        Loaded perception models (default: the shipped ones).
    """

    def __init__(self, twin, aeb_config: AebConfig, ped_x_m: float, seed: int, ground_truth: bool = True,
                 models=None) -> None:
        from twin.scenarios.camera_loop import CameraLoop
        from twin.sensors.camera_range import CameraRangeParams
        self.twin = twin
        self.latency_s = CAMERA_LATENCY_S
        params = CameraRangeParams(rate_hz=CAMERA_HZ, latency="fixed", fixed_latency_s=CAMERA_LATENCY_S,
                                   car_half_width_m=aeb_config.car_half_width_m)
        bumper_x_car = aeb_config.front_from_mount_m + self._site_mount_x_car()

        def predictor_for(mount_x_m: float, mount_y_m: float) -> PathConflictPredictor:
            # the runner's swept path, re-based to the camera mount (on the MKZ the runner's mount site,
            # (0.30 m, −1.40 m), to 0.1 mm), instead of the camera range source's side-standing corridor
            self.predictor = PathConflictPredictor(replace(
                aeb_config, front_from_mount_m=bumper_x_car - mount_x_m, centre_y_from_mount_m=-mount_y_m))
            return self.predictor

        self.loop = CameraLoop(twin, ped_x_m, seed, params, tracker=True, ground_truth=ground_truth,
                               predictor_for=predictor_for, models=models)
        self.travel_at: dict[float, float] = {}
        """Ego travel (m) at each frame's time, by the frame's stamp."""

    def _site_mount_x_car(self) -> float:
        """The twin's sensor-mount site's x in the car frame (chassis origin), m (the runner's reference)."""
        s = self.twin.state()
        mount = self.twin.mount_pos()
        chassis = self.twin.chassis_pos()
        c, sn = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
        return c * float(mount[0] - chassis[0]) + sn * float(mount[1] - chassis[1])

    @property
    def true_gap_fn(self):
        """Callable giving the true gap now (m) for the per-frame rows (set by the runner)."""
        return self.loop.true_gap_fn

    @true_gap_fn.setter
    def true_gap_fn(self, fn) -> None:
        self.loop.true_gap_fn = fn

    def poll(self, time_s: float, travelled_m: float) -> tuple[Optional[RangeMeasurement], Optional[float], bool]:
        """Take a frame if one is due, and return what the AEB has by ``time_s``.

        Parameters
        ----------
        time_s : float
            Simulation time now, s.
        travelled_m : float
            The ego's travel since the start now, m (recorded for a frame taken now).

        Returns
        -------
        measurement : RangeMeasurement or None
            The latest delivered conflict (distance from the camera mount at the frame's time, stamped with it).
        travel_then_m : float or None
            The ego's travel at that frame's time, m.
        fresh : bool
            Whether that conflict came from the latest delivered frame (False: that frame saw no conflict).
        """
        sensor = self.loop.sensor
        n = len(sensor.captures)
        m = sensor.poll(time_s)
        if len(sensor.captures) > n:          # a frame was taken now (its step may still be running)
            self.travel_at[sensor.captures[-1]] = travelled_m
        if m is None:
            return None, None, False
        latest = None
        for rec in reversed(sensor.frames):
            if rec.stamp_s + self.latency_s <= time_s + 1e-9:
                latest = rec.stamp_s
                break
        return m, self.travel_at[m.stamp_s], latest is not None and m.stamp_s == latest

    def metrics(self) -> dict:
        """The camera's flat metrics: first detection and first conflict, frames, detection rate, stage times.

        ``first_detection_time_s`` is the first frame whose detector box matches the pedestrian's true visible
        box (IoU ≥ 0.5), ``first_detection_range_m`` the true longitudinal gap from the camera mount to the
        pedestrian's centre then; ``first_conflict_time_s`` the first frame whose tracks gave a path conflict
        (it reaches the AEB ``camera_latency_s`` later).
        """
        rows = self.loop.rows
        det = next((r for r in rows if r["detected"]), None)
        conf = next((r for r in rows if math.isfinite(r["measured_m"])), None)
        pm = self.loop.metrics(None)
        return {
            "camera_hz": pm["camera_hz"],
            "camera_latency_s": pm["latency_s"],
            "camera_frames": pm["frames"],
            "camera_gt_visible_frames": pm["gt_visible_frames"],
            "camera_detection_rate": pm["detection_rate"],
            "first_detection_time_s": det["stamp_s"] if det is not None else None,
            "first_detection_range_m": det["true_gap_m"] if det is not None else None,
            "first_conflict_time_s": conf["stamp_s"] if conf is not None else None,
            "first_conflict_range_m": conf["measured_m"] if conf is not None else None,
            "camera_raw_range_rmse_m": pm["raw_range_rmse_m"],
            "camera_median_detector_ms": pm["median_stage_ms"]["detector_ms"],
            "camera_median_render_ms": pm["median_stage_ms"]["render_ms"],
            "models": pm["models"],
        }

    def close(self) -> None:
        """Release the renderer."""
        self.loop.close()
