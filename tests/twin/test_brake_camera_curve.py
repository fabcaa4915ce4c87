"""Camera braking on a curve (issue 14): the AEB course follows the lane, one render feeds both pipelines."""
import math

import numpy as np
import pytest

from perception.pipeline import FrameResult
from perception.tracking.tracker import EgoPose, TrackEstimate
from twin.sensors.camera_range import CameraRange, CameraRangeParams

RADIUS_M = 150.0
MOUNT_X_M, MOUNT_Y_M = 0.30, -1.40


class _ArcPipeline:
    """One standing pedestrian 40 m along a left arc of 150 m through the centre line (5.3 m off the straight)."""

    tracker = object()

    def process(self, rgb, stamp_s, ego):
        s = 40.0
        x = MOUNT_X_M + RADIUS_M * math.sin(s / RADIUS_M)
        y = RADIUS_M * (1.0 - math.cos(s / RADIUS_M))
        tr = TrackEstimate(0, stamp_s, x, y, math.hypot(x, y), -8.0, -8.0, 0.04, 0.1, 0.04, 0.1, 0.0, 0.0, 0.04, 0.01)
        return FrameResult(stamp_s, [], [tr], {})


@pytest.mark.parametrize("curvature, found", [(None, False), (1.0 / RADIUS_M, True)])
def test_camera_range_finds_the_pedestrian_on_the_arc_only_with_the_lane_curvature(curvature, found):
    src = CameraRange(_ArcPipeline(), render=lambda: np.zeros((2, 2, 3), np.uint8),
                      pose=lambda: EgoPose(0.0, 0.0, 0.0, 8.0), mount_x_m=MOUNT_X_M, mount_y_m=MOUNT_Y_M,
                      params=CameraRangeParams(fixed_latency_s=0.0), curvature=lambda: curvature)
    m = src.poll(0.0)
    assert (m is not None) == found
    if found:
        assert m.distance_m == pytest.approx(40.0, abs=1e-6)  # arc length from the mount


@pytest.mark.slow
def test_camera_braking_with_camera_lane_keeping_on_a_curve():
    from twin.scenarios.braking import BrakeScenario, run_brake
    run = run_brake(BrakeScenario(perception="camera", lateral="keep", road="curved", radius_m=RADIUS_M))
    cam = run.camera
    frames = len(cam.rows)
    assert frames > 50
    assert cam.renders == frames == len(cam.lane.frames)  # one render per frame, shared by both pipelines
    assert not run.collision and run.end_reason == "stopped"
    assert 4.0 <= run.column("gap_m")[-1] <= 6.0
    offset = run.column("lane_offset_m")
    assert float(np.sqrt(np.nanmean(offset ** 2))) < 0.1
    # on the arc at speed (from 1.5 s, the curve starts 10 m in), the AEB course has the lane's curvature
    k = np.array([r["aeb_curvature_1pm"] for r in cam.rows if 1.5 <= r["stamp_s"] <= run.brake_onset_time_s])
    assert k.size >= 5 and np.all(k > 0.0)
    assert float(np.mean(k)) == pytest.approx(1.0 / RADIUS_M, rel=0.25)
    # the pedestrian was the conflict on every frame once tracked (no frame lost it)
    assert all(r.measurement is not None for r in cam.sensor.frames if r.result.tracks)
    lane = cam.lane.summary()
    assert lane["detection_rate"] > 0.9
