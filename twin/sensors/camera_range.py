"""Camera-in-the-loop range source: rendered frames → perception pipeline → the controller's range.

At each frame time (``rate_hz``, on the first control tick at or after it) the twin renders the roof
camera, the perception pipeline (detector → 3D box → fused range → tracker) runs on the frame, and the
result becomes a :class:`~controllers.longitudinal.RangeMeasurement` stamped with the *frame's*
simulation time. It reaches the controller after a latency: ``fixed`` (``fixed_latency_s``, the
default, deterministic) or ``measured`` (the wall-clock time the perception step took on this machine,
so the run depends on the machine's speed).

Which pedestrian: the nearest one ahead whose lateral offset from the car's centre line is within
``corridor_half_width_m`` (the paper's pedestrian stands in line with the sensor mount, 1.40 m right of
the centre line; one in the car's path is at 0). The distance given to the controller is the
longitudinal distance from the sensor mount (the paper's measure): with the tracker, the confirmed
track's; with ``tracker=False`` the frame's fused range projected on the car's axis.

The tracker works in an odometry frame; the car's pose comes from the twin's state (on the car it
would come from wheel odometry and the yaw rate).
"""
from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Literal, Optional

import numpy as np

from controllers.longitudinal import RangeMeasurement
from controllers.range_gate import nearest_in_path_range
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
        Pedestrians within this lateral distance of the car's centre line are braked for, m.
    """

    rate_hz: float = 15.0
    latency: Literal["fixed", "measured"] = "fixed"
    fixed_latency_s: float = 0.10
    corridor_half_width_m: float = 2.5

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= 60.0):
            raise ValueError(f"camera rate_hz={self.rate_hz!r}: allowed range [1, 60] Hz")
        if self.latency not in ("fixed", "measured"):
            raise ValueError(f"latency={self.latency!r}: allowed 'fixed' or 'measured'")
        if not (math.isfinite(self.fixed_latency_s) and 0.0 <= self.fixed_latency_s <= 1.0):
            raise ValueError(f"fixed_latency_s={self.fixed_latency_s!r}: allowed range [0, 1] s")
        if not (math.isfinite(self.corridor_half_width_m) and 0.0 < self.corridor_half_width_m <= 10.0):
            raise ValueError(f"corridor_half_width_m={self.corridor_half_width_m!r}: allowed range (0, 10] m")


@dataclass
class FrameRecord:
    """What happened at one camera frame (for metrics, plots and the video); ``rgb`` only in ``on_frame``."""

    stamp_s: float
    result: FrameResult
    measurement: Optional[RangeMeasurement]
    wall_s: float
    rgb: np.ndarray | None = None


@dataclass
class CameraRange:
    """Range source driven by rendered frames; call :meth:`poll` every control tick.

    ``render`` returns the current RGB frame; ``pose`` the car's :class:`EgoPose` now; ``mount_x_m`` the
    sensor mount's x in the car frame (distances are measured from it); ``on_frame(record)``, if given,
    is called after each frame (video, ground truth).
    """

    pipeline: PerceptionPipeline
    render: object
    pose: object
    mount_x_m: float
    params: CameraRangeParams = field(default_factory=CameraRangeParams)
    on_frame: object = None
    frames: list[FrameRecord] = field(default_factory=list, init=False)
    _next_frame_s: float = field(default=0.0, init=False)
    _in_flight: deque = field(default_factory=deque, init=False)
    _latest: Optional[RangeMeasurement] = field(default=None, init=False)

    def observe(self, time_s: float) -> None:
        """Take and process a frame if one is due at ``time_s``."""
        if time_s + 1e-9 < self._next_frame_s:
            return
        period = 1.0 / self.params.rate_hz
        self._next_frame_s += period * max(1, math.floor((time_s - self._next_frame_s) / period) + 1)
        rgb = self.render()
        t0 = time.perf_counter()
        res = self.pipeline.process(rgb, time_s, self.pose())
        meas = nearest_in_path_range(res, time_s, self.mount_x_m, self.params.corridor_half_width_m,
                                    self.pipeline.tracker is not None)
        wall = time.perf_counter() - t0
        latency = self.params.fixed_latency_s if self.params.latency == "fixed" else wall
        if meas is not None:
            self._in_flight.append((time_s + latency, meas))
        record = FrameRecord(time_s, res, meas, wall, rgb)
        if self.on_frame is not None:
            self.on_frame(record)
        record.rgb = None  # frames are not kept (memory); on_frame may use them
        self.frames.append(record)

    def poll(self, time_s: float, true_distance_m: float | None = None) -> Optional[RangeMeasurement]:
        """Latest measurement delivered by ``time_s`` (None before the first); ``true_distance_m`` unused."""
        self.observe(time_s)
        q = self._in_flight
        while q and q[0][0] <= time_s + 1e-9:
            self._latest = q.popleft()[1]
        return self._latest

