"""Camera-in-the-loop range source: rendered frames → perception pipeline → the controller's range.

At each frame time (``rate_hz``, on the first control tick at or after it) the twin renders the roof
camera, the perception pipeline (detector → 3D box → fused range → tracker) runs on the frame, and the
result becomes a :class:`~controllers.longitudinal.RangeMeasurement` stamped with the *frame's*
simulation time. It reaches the controller after a latency: ``fixed`` (``fixed_latency_s``, the
default, deterministic) or ``measured`` (the wall-clock time the perception step took on this machine,
so the run depends on the machine's speed).

Which pedestrian: the nearest path conflict of :class:`~controllers.aeb.PathConflictPredictor`
(:func:`~controllers.range_gate.conflict_range`). The tracker's tracks (position, ground velocity and
their variances) are predicted at constant velocity over the horizon against the car's course (an arc of
the lane's curvature when ``curvature`` is given, else of yaw rate / speed); the swept path reaches
``corridor_half_width_m`` each side of the car's centre line (the paper's pedestrian stands in line with
the sensor mount, 1.40 m right of the centre line; one in the car's path is at 0). The distance given to
the controller is the arc length along that course from the sensor mount to the conflict point (on a
straight road and for a standing pedestrian: the longitudinal distance from the mount, the paper's
measure); its variance and rate are the track's longitudinal ones. With ``tracker=False`` the frame's
fused observations are used, taken as standing.

The tracker works in an odometry frame; the car's pose comes from the twin's state (on the car it
would come from wheel odometry and the yaw rate).

Frame source. Live runs render each frame when it is due (``render``, ``pose``, ``yaw_rate`` and
``curvature`` sample the twin). A replay (:mod:`twin.replay`) gives ``frame_source`` instead: a callable
returning the logged frames (:class:`CapturedFrame`: the image and the car's pose, yaw rate and lane
curvature logged with it) as their time comes, so the same pipeline, conflict gate and latency model run on
recorded frames. Without ``frame_source`` nothing changes.

Pipelining. With ``pipelined=True`` (live frames and the ``fixed`` latency model only) the perception step of
a frame runs on one background thread while the caller goes on stepping the physics and renders the next
frame: frame k+1 is rendered while the detector works on frame k, on another core. Everything the step
reads about the car (pose, yaw rate, lane curvature, and ``on_capture``'s context) is sampled on the
calling thread when the frame is taken; the frames are processed one at a time in the order they were
taken, ``on_frame`` runs on that thread right after its frame's step (so it sees the tracker as it was then);
and a frame's measurement is waited for, if need be, when its delivery time (capture + ``fixed_latency_s``)
comes. The controller therefore gets the same measurements at the same simulation times as in the
sequential loop, and the run is the same byte for byte; only the wall clock differs. Call :meth:`drain` at
the end of a run to finish the frames still in flight (``frames`` holds every frame after it).
"""
from __future__ import annotations

import math
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Literal, Optional

import numpy as np

from controllers.aeb import PathConflictPredictor
from controllers.longitudinal import RangeMeasurement
from controllers.range_gate import aeb_config_for_corridor, conflict_range
from perception.pipeline import FrameResult, PerceptionPipeline


@dataclass(frozen=True)
class CameraRangeParams:
    """Settings of the camera range source.

    Parameters
    ----------
    rate_hz : float
        Camera frame rate, Hz (C920 in the paper: 15).
    latency : {"fixed", "measured"}
        Latency model from frame capture to the controller.
    fixed_latency_s : float
        Capture + inference latency of the ``fixed`` model, s (assumed: one 15 Hz frame of capture and
        transport plus ≈ 35 ms of inference).
    corridor_half_width_m : float
        Half-width of the car's swept path about its centre line, m: pedestrians predicted inside it when
        the car gets there are braked for (:mod:`controllers.aeb`).
    car_half_width_m : float
        Half the car's width, m (the MKZ: 1.864 / 2).
    front_x_m : float
        The front bumper's x in the car frame, m (the MKZ: 2.4249).
    horizon_s : float
        Prediction horizon of the path-conflict predictor, s.
    n_sigma : float
        Standard deviations of a track's predicted position that widen the path test.
    """

    rate_hz: float = 15.0
    latency: Literal["fixed", "measured"] = "fixed"
    fixed_latency_s: float = 0.10
    corridor_half_width_m: float = 2.5
    car_half_width_m: float = 0.932
    front_x_m: float = 2.4249
    horizon_s: float = 4.0
    n_sigma: float = 2.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= 60.0):
            raise ValueError(f"camera rate_hz={self.rate_hz!r}: allowed range [1, 60] Hz")
        if self.latency not in ("fixed", "measured"):
            raise ValueError(f"latency={self.latency!r}: allowed 'fixed' or 'measured'")
        if not (math.isfinite(self.fixed_latency_s) and 0.0 <= self.fixed_latency_s <= 1.0):
            raise ValueError(f"fixed_latency_s={self.fixed_latency_s!r}: allowed range [0, 1] s")
        if not (math.isfinite(self.corridor_half_width_m) and 0.0 < self.corridor_half_width_m <= 10.0):
            raise ValueError(f"corridor_half_width_m={self.corridor_half_width_m!r}: allowed range (0, 10] m")
        aeb_config_for_corridor(self.car_half_width_m, self.corridor_half_width_m, self.front_x_m, 0.0, 0.0,
                                horizon_s=self.horizon_s, n_sigma=self.n_sigma)  # refuses bad values


@dataclass(frozen=True)
class CapturedFrame:
    """One frame from a ``frame_source`` (e.g. read back from a run log) and what the car knew with it.

    Parameters
    ----------
    stamp_s : float
        Time the frame was taken, s (the measurement's stamp).
    rgb : numpy.ndarray
        H×W×3 uint8 RGB image, exactly as the pipeline is to see it.
    ego : EgoPose
        The car's odometry pose and speed when the frame was taken.
    yaw_rate_rad_s : float
        The car's yaw rate then, rad/s.
    curvature_1pm : float or None
        The lane curvature the AEB course used then, 1/m (None: the yaw rate's course).
    """

    stamp_s: float
    rgb: np.ndarray
    ego: object
    yaw_rate_rad_s: float = 0.0
    curvature_1pm: Optional[float] = None


@dataclass
class FrameRecord:
    """What happened at one camera frame (for metrics, plots and the video); ``rgb`` only in ``on_frame``;
    ``curvature_1pm`` the lane curvature the AEB course used (None: the yaw rate's)."""

    stamp_s: float
    result: FrameResult
    measurement: Optional[RangeMeasurement]
    wall_s: float
    rgb: np.ndarray | None = None
    curvature_1pm: Optional[float] = None
    ego: object = None
    """The car's :class:`~perception.tracking.tracker.EgoPose` when the frame was taken."""
    yaw_rate_rad_s: float = 0.0
    """The car's yaw rate when the frame was taken, rad/s."""
    context: object = None
    """What ``on_capture`` returned when the frame was taken (None without it)."""


@dataclass
class CameraRange:
    """Range source driven by rendered frames; call :meth:`poll` every control tick.

    ``render`` returns the current RGB frame; ``pose`` the car's :class:`EgoPose` now; ``mount_x_m`` and
    ``mount_y_m`` the sensor mount in the car frame (distances are measured from it; the MKZ's is 1.40 m
    right of the centre line); ``on_frame(record)``, if given, is called after each frame (video, ground
    truth); ``yaw_rate()``, if given, the car's yaw rate now (rad/s; else 0); ``curvature()``, if given,
    the lane's curvature now (1/m, or None when unknown) for the car's course; ``predictor``, if given, the
    path-conflict predictor to use (distances from this mount) instead of the one of ``params``' corridor.
    ``frame_source(time_s)``, if given, replaces the rate schedule and ``render``, ``pose``, ``yaw_rate``,
    ``curvature`` (which may then be None): called at every :meth:`observe`, it returns the next
    :class:`CapturedFrame` taken by ``time_s``, or None when there is none (yet); each one returned is
    processed at its own stamp. ``on_capture(time_s)``, if given, is called on the calling thread when a live
    frame is taken; what it returns is the record's ``context`` (e.g. the frame's ground truth). ``pipelined``
    runs the perception steps on a background thread (see the module notes; live frames with the ``fixed``
    latency model only, else it is ignored); ``captures`` lists the stamps of the frames taken so far, at once
    (``frames`` fills as their steps finish).
    """

    pipeline: PerceptionPipeline
    render: object
    pose: object
    mount_x_m: float
    params: CameraRangeParams = field(default_factory=CameraRangeParams)
    on_frame: object = None
    mount_y_m: float = -1.40
    yaw_rate: object = None
    curvature: object = None
    predictor: Optional[PathConflictPredictor] = None
    frame_source: object = None
    on_capture: object = None
    pipelined: bool = False
    frames: list[FrameRecord] = field(default_factory=list, init=False)
    captures: list[float] = field(default_factory=list, init=False)
    _next_frame_s: float = field(default=0.0, init=False)
    _in_flight: deque = field(default_factory=deque, init=False)
    _latest: Optional[RangeMeasurement] = field(default=None, init=False)
    _pending: deque = field(default_factory=deque, init=False)
    _executor: Optional[ThreadPoolExecutor] = field(default=None, init=False)

    def __post_init__(self) -> None:
        if self.predictor is not None:
            return
        p = self.params
        self.predictor = PathConflictPredictor(aeb_config_for_corridor(
            p.car_half_width_m, p.corridor_half_width_m, p.front_x_m, self.mount_x_m, self.mount_y_m,
            horizon_s=p.horizon_s, n_sigma=p.n_sigma))

    def observe(self, time_s: float) -> None:
        """Take and process a frame if one is due at ``time_s`` (with ``frame_source``: every frame it
        returns for ``time_s``)."""
        if self.frame_source is not None:
            while (frame := self.frame_source(time_s)) is not None:
                t0 = time.perf_counter()
                self._process(frame.stamp_s, frame.rgb, t0, frame.ego, float(frame.yaw_rate_rad_s),
                              frame.curvature_1pm)
            return
        if time_s + 1e-9 < self._next_frame_s:
            return
        period = 1.0 / self.params.rate_hz
        self._next_frame_s += period * max(1, math.floor((time_s - self._next_frame_s) / period) + 1)
        rgb = self.render()
        t0 = time.perf_counter()
        ego = self.pose()
        yaw_rate = float(self.yaw_rate()) if self.yaw_rate is not None else 0.0
        curvature = self.curvature() if self.curvature is not None else None
        context = self.on_capture(time_s) if self.on_capture is not None else None
        self.captures.append(time_s)
        if self.pipelined and self.params.latency == "fixed":
            if self._executor is None:
                self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="camera-perception")
            t_submit = time.perf_counter()
            future = self._executor.submit(self._step, time_s, rgb, t_submit, ego, yaw_rate, curvature, context)
            self._pending.append((time_s + self.params.fixed_latency_s, future))
            return
        self._deliver(self._step(time_s, rgb, t0, ego, yaw_rate, curvature, context))

    def _process(self, time_s: float, rgb: np.ndarray, t0: float, ego, yaw_rate: float,
                 curvature: Optional[float], context=None) -> None:
        """The pipeline, the conflict gate and the latency model on one frame taken at ``time_s``
        (``t0``: the wall clock when its processing began)."""
        self._deliver(self._step(time_s, rgb, t0, ego, yaw_rate, curvature, context))

    def _step(self, time_s: float, rgb: np.ndarray, t0: float, ego, yaw_rate: float, curvature: Optional[float],
              context) -> FrameRecord:
        """The perception step of one frame (on the background thread when pipelined): pipeline, conflict
        gate, ``on_frame``; returns the record (``frames`` gets it here, in the frames' order)."""
        res = self.pipeline.process(rgb, time_s, ego)
        meas = conflict_range(res, time_s, self.mount_x_m, self.mount_y_m, self.predictor, ego.speed_mps, yaw_rate,
                              curvature, self.pipeline.tracker is not None)
        wall = time.perf_counter() - t0
        record = FrameRecord(time_s, res, meas, wall, rgb, curvature, ego, yaw_rate, context)
        if self.on_frame is not None:
            self.on_frame(record)
        record.rgb = None  # frames are not kept (memory); on_frame may use them
        self.frames.append(record)
        return record

    def _deliver(self, record: FrameRecord) -> None:
        """Queue a finished frame's measurement for the controller at capture time + latency."""
        if record.measurement is not None:
            latency = self.params.fixed_latency_s if self.params.latency == "fixed" else record.wall_s
            self._in_flight.append((record.stamp_s + latency, record.measurement))

    def _collect(self, time_s: float) -> None:
        """Wait for the pipelined frames whose delivery time has come by ``time_s`` and queue their results."""
        p = self._pending
        while p and p[0][0] <= time_s + 1e-9:
            self._deliver(p.popleft()[1].result())

    def drain(self) -> None:
        """Finish every frame still in flight (pipelined) and stop the background thread; idempotent.

        Measurements of frames whose delivery time has not come stay undelivered, as in the sequential loop.
        An error of a frame's step is raised here (or at its delivery).
        """
        try:
            while self._pending:
                self._pending.popleft()[1].result()   # its record is in ``frames``; the run has ended
        finally:
            if self._executor is not None:
                self._executor.shutdown(wait=True, cancel_futures=True)
                self._executor = None

    def poll(self, time_s: float, true_distance_m: float | None = None) -> Optional[RangeMeasurement]:
        """Latest measurement delivered by ``time_s`` (None before the first); ``true_distance_m`` unused."""
        self.observe(time_s)
        if self._pending:
            self._collect(time_s)
        q = self._in_flight
        while q and q[0][0] <= time_s + 1e-9:
            self._latest = q.popleft()[1]
        return self._latest

