import math
from dataclasses import dataclass

import numpy as np
import pytest

from perception.pipeline import STAGES, PerceptionPipeline
from perception.tracking.tracker import TrackerConfig
from tests.perception.tracking.test_ranging import _camera, _project_car


@dataclass
class _Box:
    xyxy: np.ndarray
    score: float = 0.9


class _ScriptedDetector:
    """Returns the exact box of a 1.80 m pedestrian walking away at 1 m/s, plus pixel noise."""

    def __init__(self, cam, noise_px, seed=0):
        self.cam, self.noise_px, self.t = cam, noise_px, 0.0
        self.rng = np.random.default_rng(seed)

    def truth(self, t):
        return 10.0 + 1.0 * t

    def detect(self, rgb):
        r = self.truth(self.t)
        h = self.cam.height_above_ground_m
        head = _project_car(self.cam, np.array([r, 0.0, 1.80 - h]))
        foot = _project_car(self.cam, np.array([r, 0.0, -h]))
        box = np.array([head[0] - 6, head[1], head[0] + 6, foot[1]]) + self.rng.normal(0, self.noise_px, 4)
        return [_Box(box)]


def _run(tracker: bool):
    cam = _camera()
    det = _ScriptedDetector(cam, noise_px=1.5)
    pipe = PerceptionPipeline(det, cam, box3d=None, tracker_config=TrackerConfig() if tracker else None)
    frame = np.zeros((360, 640, 3), np.uint8)
    fused_err, track_err = [], []
    cam_xy = np.asarray(cam.position_in_car_m)[:2]
    for k in range(150):
        det.t = k / 15.0
        res = pipe.process(frame, det.t)
        assert set(res.timings_ms) == set(STAGES)
        truth = det.truth(det.t)
        fused_err.append(res.observations[0].fused.range_m - truth)
        if res.tracks and k >= 15:
            tr = res.tracks[0]
            track_err.append(math.hypot(tr.longitudinal_m - cam_xy[0], tr.lateral_m - cam_xy[1]) - truth)
    return np.array(fused_err), np.array(track_err)


def test_pipeline_ranges_and_tracker_smooths():
    fused, _ = _run(tracker=False)
    fused2, tracked = _run(tracker=True)
    assert np.allclose(fused, fused2)
    rms_fused = float(np.sqrt(np.mean(fused[15:] ** 2)))
    rms_tracked = float(np.sqrt(np.mean(tracked ** 2)))
    assert rms_fused < 0.1 * 20  # sane: within 10 % of the farthest range
    assert rms_tracked < 0.5 * rms_fused


def test_pipeline_refuses_frames_of_the_wrong_size():
    cam = _camera()
    pipe = PerceptionPipeline(_ScriptedDetector(cam, 0.0), cam, tracker_config=None)
    with pytest.raises(ValueError, match="640×360"):
        pipe.process(np.zeros((100, 100, 3), np.uint8), 0.0)
    with pytest.raises(ValueError, match="rgb"):
        pipe.process(np.zeros((360, 640), np.uint8), 0.0)


def test_boxes_whose_feet_the_car_hides_give_no_range():
    cam = _camera()
    mask = np.zeros((360, 640), bool)
    mask[300:, :320] = True  # the hood, lower left
    det = _ScriptedDetector(cam, noise_px=0.0)
    pipe = PerceptionPipeline(det, cam, tracker_config=None, self_mask=mask)
    assert not pipe.bottom_hidden([400, 100, 420, 297])
    assert pipe.bottom_hidden([300, 100, 330, 298]) and not pipe.bottom_hidden([300, 100, 330, 290])
    res = pipe.process(np.zeros((360, 640, 3), np.uint8), 0.0)
    assert res.observations[0].fused.valid  # the scripted pedestrian stands right of the hood
    obs, _, _ = pipe.observe(None, [_Box(np.array([300.0, 100.0, 330.0, 298.0]))])
    assert not obs[0].fused.valid and obs[0].position_car_m is None
    assert "hidden" in obs[0].fused.reason
    with pytest.raises(ValueError, match="self_mask"):
        PerceptionPipeline(det, cam, tracker_config=None, self_mask=np.zeros((10, 10), bool))


def test_a_box_ending_just_above_the_hood_counts_as_cut_with_a_margin():
    cam = _camera()
    mask = np.zeros((360, 640), bool)
    mask[300:, :] = True                                  # the hood from row 300 down
    box = [300.0, 100.0, 340.0, 290.0]                    # 190 px tall, bottom 10 px above the hood
    assert not PerceptionPipeline(detector=None, camera=cam, self_mask=mask).bottom_hidden(box)
    p = PerceptionPipeline(detector=None, camera=cam, self_mask=mask, hidden_margin_frac=0.08)
    assert p.bottom_hidden(box)                           # 0.08 × 190 px = 15 px reach
    assert not p.bottom_hidden([300.0, 100.0, 340.0, 270.0])   # 30 px above: not cut
    with pytest.raises(ValueError, match="hidden_margin_frac"):
        PerceptionPipeline(detector=None, camera=cam, hidden_margin_frac=0.9)
