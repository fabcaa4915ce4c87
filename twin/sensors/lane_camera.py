"""The lane camera: the roof camera's frames → lane detector → lane filter, rate- and latency-stamped,
plus the ground truth it is scored against.

At each frame time (``rate_hz``, on the first :meth:`LaneCamera.poll` at or after it) the twin renders
the roof camera, Gaussian sensor noise (``noise_dn``, seeded) is added, the filter is predicted to the
frame's time with the mean speed and yaw rate the caller passed since the previous frame, the detector
(:class:`perception.lanes.detector.LaneDetector`, seeded by that prediction) finds the lane, and the filter
(:class:`perception.lanes.filter.LaneKalman`) folds the observation in. The resulting
:class:`~perception.lanes.filter.LaneEstimate` is stamped with the *frame's* time and delivered
``latency_s`` later. Between frames :meth:`~LaneCamera.poll` only does a comparison and two additions,
so it can be called at the control rate.
"""
from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Optional

import numpy as np

from controllers.common import wrap_angle
from perception.lanes.filter import LaneEstimate, LaneFilterConfig, LaneKalman
from perception.lanes.detector import LaneDetector, LaneDetectorConfig, LaneObservation
from twin.scene.compose import CameraRig
from twin.scene.road import RoadSpec
from twin.sensors.camera import Camera, add_sensor_noise


def lane_truth(road: RoadSpec, x_m: float, y_m: float, yaw_rad: float,
               s_hint_m: float | None = None) -> tuple[float, float, float]:
    """True (offset_m, heading_rad, curvature_1pm) of the ego lane for a vehicle origin at world (x, y)
    heading ``yaw_rad``.

    Signs as in :mod:`perception.lanes.detector`: offset > 0 left of the ego-lane centre line, heading > 0 yawed
    left of the lane tangent, curvature > 0 for a lane turning left (the road's curvature where the
    origin is: 0 on the lead-in). ``s_hint_m`` is passed to :meth:`RoadSpec.to_road`.
    """
    s, lateral = road.to_road(float(x_m), float(y_m), s_hint_m)
    _, _, heading = road.centre_pose(s)
    k = road.curvature_1pm if (road.kind == "curved" and s >= road.lead_in_m) else 0.0
    return float(lateral), float(wrap_angle(float(yaw_rad) - float(heading))), float(k)


@dataclass
class LaneFrame:
    """What happened at one lane-camera frame (no image kept).

    ``truth`` is :func:`lane_truth` at the frame's time; ``detect_ms`` the detector's wall time.
    """

    stamp_s: float
    observation: LaneObservation
    estimate: LaneEstimate
    truth: tuple[float, float, float]
    detect_ms: float
    render_ms: float


class LaneCamera:
    """Lane measurements from the twin's roof camera; call :meth:`poll` every control tick.

    Parameters
    ----------
    twin : Twin
        The running twin (its scene holds the camera rig).
    road : RoadSpec or None
        The road, for the ground truth (default: the twin's scene road).
    rig : CameraRig or None
        The camera rig; must be the twin's (default: the twin's).
    rate_hz : float
        Frame rate, Hz (1–60; the paper's C920: 15).
    latency_s : float
        Capture-to-controller latency, s (0–1).
    seed : int
        Seed of the sensor noise.
    noise_dn : float
        Std of the Gaussian sensor noise, digital numbers (0–50).
    detector_config, filter_config : LaneDetectorConfig, LaneFilterConfig
        Tuning of the detector and the filter.
    use_pitch : bool
        Give the detector the chassis pitch from the twin (an IMU on the car); off by default: the
        flat-road geometry as calibrated at rest.
    camera : Camera or None
        Share this renderer of the roof camera instead of opening one (it is not closed by :meth:`close`).
    frame_source : callable or None
        ``frame_source()`` returns the current frame, sensor noise included, in place of a render of this
        camera's own (one render per frame for the lane and pedestrian pipelines); ``noise_dn`` is then unused.
    """

    def __init__(self, twin, road: RoadSpec | None = None, rig: CameraRig | None = None, rate_hz: float = 15.0,
                 latency_s: float = 0.1, seed: int = 0, noise_dn: float = 2.0,
                 detector_config: LaneDetectorConfig = LaneDetectorConfig(),
                 filter_config: LaneFilterConfig = LaneFilterConfig(), use_pitch: bool = False,
                 camera: Camera | None = None, frame_source=None) -> None:
        for name, v, lo, hi in (("rate_hz", rate_hz, 1.0, 60.0), ("latency_s", latency_s, 0.0, 1.0),
                                ("noise_dn", noise_dn, 0.0, 50.0)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
                raise ValueError(f"lane camera {name}={v!r}: allowed range [{lo:g}, {hi:g}]")
        scene_rig = twin.config.scene.camera
        if rig is not None and rig != scene_rig:
            raise ValueError(f"lane camera rig={rig!r}: must be the twin's scene camera {scene_rig!r} "
                             f"(the render uses the model's camera)")
        self.twin, self.road = twin, road if road is not None else twin.config.scene.road
        self.rig = scene_rig
        self.rate_hz, self.latency_s, self.noise_dn = float(rate_hz), float(latency_s), float(noise_dn)
        self.use_pitch = bool(use_pitch)
        self._own_cam = camera is None
        self.cam = camera if camera is not None else Camera(twin.model, twin.data, scene_rig.width_px,
                                                            scene_rig.height_px, twin.pedestrians.geom_owner)
        self.frame_source = frame_source
        self.camera_model = self.cam.model_in_car()
        self.detector = LaneDetector(self.camera_model, detector_config, ignore_mask=self.cam.self_mask())
        self.filter = LaneKalman(filter_config)
        self._rng = np.random.default_rng([int(seed), 0x1A2E])
        self._next_frame_s = 0.0
        self._in_flight: deque = deque()
        self._latest: Optional[LaneEstimate] = None
        self._sum_v = self._sum_r = 0.0
        self._n_motion = 0
        self.frames: list[LaneFrame] = []
        """One :class:`LaneFrame` per frame taken."""
        self.last_frame: np.ndarray | None = None
        """RGB of the latest frame (with noise), or None before the first."""
        self.last_observation: LaneObservation | None = None
        """The detector's output on :attr:`last_frame`."""
        self.last_estimate: LaneEstimate | None = None
        """The filter's estimate at the latest frame (not yet delivered while in flight)."""

    # ------------------------------------------------------------------ the sensor
    def truth(self) -> tuple[float, float, float]:
        """:func:`lane_truth` of the twin's current state."""
        p = self.twin.chassis_pos()
        return lane_truth(self.road, p[0], p[1], self.twin.yaw_rad)

    def _frame(self, t_s: float) -> None:
        n = max(1, self._n_motion)
        v, r = self._sum_v / n, self._sum_r / n
        self._sum_v = self._sum_r = 0.0
        self._n_motion = 0
        t0 = time.perf_counter()
        if self.frame_source is not None:
            rgb = self.frame_source()
        else:
            rgb = add_sensor_noise(self.cam.render_rgb(), self._rng, self.noise_dn)
        t1 = time.perf_counter()
        self.filter.predict(t_s, v, r)
        prior = self.filter.estimate()
        pitch = self.twin.pitch_rad if self.use_pitch else 0.0
        obs = self.detector.detect(rgb, pitch_rad=pitch, prior=prior if prior.valid else None)
        t2 = time.perf_counter()
        est = self.filter.update(obs)
        self._in_flight.append((t_s + self.latency_s, est))
        self.last_frame, self.last_observation, self.last_estimate = rgb, obs, est
        self.frames.append(LaneFrame(t_s, obs, est, self.truth(), 1e3 * (t2 - t1), 1e3 * (t1 - t0)))

    def poll(self, t_s: float, speed_mps: float, yaw_rate_rad_s: float) -> Optional[LaneEstimate]:
        """The latest estimate delivered by ``t_s`` (None before the first), taking a frame if one is due.

        Parameters
        ----------
        t_s : float
            Simulation time now, s (non-decreasing between calls).
        speed_mps : float
            The car's speed now, m/s (drives the filter's prediction).
        yaw_rate_rad_s : float
            The car's yaw rate now, rad/s (> 0 turning left).

        Returns
        -------
        LaneEstimate or None
            Stamped with its frame's capture time (``stamp_s``); the same object is returned until a
            newer one is delivered. Check ``valid`` before using it.
        """
        self._sum_v += speed_mps
        self._sum_r += yaw_rate_rad_s
        self._n_motion += 1
        if t_s + 1e-9 >= self._next_frame_s:
            period = 1.0 / self.rate_hz
            self._next_frame_s += period * max(1, math.floor((t_s - self._next_frame_s) / period) + 1)
            self._frame(t_s)
        q = self._in_flight
        while q and q[0][0] <= t_s + 1e-9:
            self._latest = q.popleft()[1]
        return self._latest

    # ------------------------------------------------------------------ overlays, summary
    def annotate(self, frame: np.ndarray | None = None, lines: tuple[str, ...] = ()) -> np.ndarray:
        """RGB copy of ``frame`` (default :attr:`last_frame`) with the latest frame's fitted boundaries
        (green: fitted from their own markings, yellow: shifted from the other), the lane centre (cyan),
        the marking points (red), the raw and filtered values and extra text ``lines`` written on it."""
        return draw_lanes(frame if frame is not None else self.last_frame, self.detector, self.last_observation,
                          self.last_estimate, lines)

    def summary(self) -> dict:
        """Frame count, detection rate, raw and filtered RMS errors against the truth, median timings."""
        rows = self.frames
        if not rows:
            return {"frames": 0}

        def rms(e):
            e = [v for v in e if math.isfinite(v)]
            return float(math.sqrt(sum(v * v for v in e) / len(e))) if e else None

        raw = [f for f in rows if f.observation.valid]
        filt = [f for f in rows if f.estimate.valid]
        return {
            "frames": len(rows), "camera_hz": self.rate_hz, "latency_s": self.latency_s,
            "detection_rate": len(raw) / len(rows),
            "raw_offset_rmse_m": rms([f.observation.offset_m - f.truth[0] for f in raw]),
            "raw_heading_rmse_rad": rms([f.observation.heading_rad - f.truth[1] for f in raw]),
            "filtered_offset_rmse_m": rms([f.estimate.offset_m - f.truth[0] for f in filt]),
            "filtered_heading_rmse_rad": rms([f.estimate.heading_rad - f.truth[1] for f in filt]),
            "median_detect_ms": float(np.median([f.detect_ms for f in rows])),
            "median_render_ms": float(np.median([f.render_ms for f in rows])),
        }

    def close(self) -> None:
        """Free the renderer (unless it was shared)."""
        if self._own_cam:
            self.cam.close()


def draw_lanes(rgb: np.ndarray | None, detector: LaneDetector, obs: LaneObservation | None,
               est: LaneEstimate | None = None, lines: tuple[str, ...] = ()) -> np.ndarray:
    """RGB copy of ``rgb`` with ``obs``'s boundaries, centre and points, the values and extra ``lines``."""
    import cv2
    if rgb is None:
        raise ValueError("no frame to annotate: poll() has not taken one yet")
    img = np.ascontiguousarray(rgb).copy()
    text = []
    if obs is not None:
        x0, x1 = obs.x_range_m
        xs = np.linspace(x0, x1, 40)

        def poly(coeffs, colour, thick):
            c0, c1, c2 = coeffs
            if not all(math.isfinite(v) for v in coeffs):
                return
            u, v, front = detector.ground_to_pixels(xs, c0 + c1 * xs + c2 * xs * xs)
            pts = np.stack([u, v], axis=1)[front & np.isfinite(u)]
            if len(pts) >= 2:
                cv2.polylines(img, [np.round(pts).astype(np.int32)], False, colour, thick, cv2.LINE_AA)

        for b in (obs.left, obs.right):
            if len(b.points_xy_m):
                u, v, front = detector.ground_to_pixels(b.points_xy_m[:, 0], b.points_xy_m[:, 1])
                for uu, vv in zip(u[front], v[front]):
                    cv2.circle(img, (int(round(uu)), int(round(vv))), 1, (255, 0, 0), -1)
            poly(b.coeffs, (0, 220, 0) if b.valid else (255, 220, 0), 2)
        poly(obs.centre_coeffs(), (0, 220, 255), 1)
        if obs.valid:
            text.append(f"raw  off {obs.offset_m:+.2f} m  hdg {math.degrees(obs.heading_rad):+.1f} deg  "
                        f"R {_radius(obs.curvature_1pm)}")
        else:
            text.append("raw  no lane")
    if est is not None and est.valid:
        text.append(f"filt off {est.offset_m:+.2f} m  hdg {math.degrees(est.heading_rad):+.1f} deg  "
                    f"R {_radius(est.curvature_1pm)}")
    for k, t in enumerate(text + list(lines)):
        cv2.putText(img, t, (8, 44 + 18 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def _radius(curvature_1pm: float) -> str:
    if not math.isfinite(curvature_1pm) or abs(curvature_1pm) < 1e-3:
        return "straight"
    return f"{1.0 / curvature_1pm:+.0f} m"


__all__ = ["lane_truth", "LaneFrame", "LaneCamera", "draw_lanes"]
