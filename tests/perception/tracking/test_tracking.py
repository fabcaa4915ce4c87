import math

import numpy as np
import pytest

from perception.tracking.tracker import Detection, EgoPose, PedestrianTracker, TrackerConfig


def _run(seed, sigma=0.8, dropout=0.0, with_clutter=False):
    """Car braking from 8 m/s towards a pedestrian walking across at 1.2 m/s; 15 Hz detections."""
    rng = np.random.default_rng(seed)
    tracker = PedestrianTracker()
    ego_x, v = 0.0, 8.0
    raw_err, trk_err = [], []
    for k in range(90):
        t = k / 15.0
        ped = np.array([40.0, -3.0 + 1.2 * t])
        rel = ped - np.array([ego_x, 0.0])
        dets = []
        if rng.random() >= dropout:
            noisy = rel + rng.normal(0.0, [sigma, 0.2])
            dets.append(Detection(float(noisy[0]), float(noisy[1]), ((sigma ** 2, 0.0), (0.0, 0.04))))
            raw_err.append(noisy[0] - rel[0])
        if with_clutter and k % 7 == 0:
            dets.append(Detection(float(rng.uniform(5, 60)), float(rng.uniform(-10, 10)), ((1.0, 0.0), (0.0, 1.0))))
        out = tracker.update(t, EgoPose(ego_x, 0.0, 0.0, v), dets)
        best = [e for e in out if abs(e.lateral_m - rel[1]) < 2.0]
        if best and k > 15:
            trk_err.append(best[0].longitudinal_m - rel[0])
            assert best[0].longitudinal_rate_mps == pytest.approx(-v, abs=1.5)
            assert best[0].var_longitudinal_m2 > 0
        ego_x += v / 15.0
        v = max(0.0, v - 2.0 / 15.0)  # the car brakes at 2 m/s²: not constant velocity in the car frame
    return np.sqrt(np.mean(np.square(raw_err))), np.sqrt(np.mean(np.square(trk_err)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tracker_halves_range_rmse(seed):
    raw, tracked = _run(seed)
    assert tracked * 2.0 <= raw, (raw, tracked)


def test_tracker_survives_dropouts_and_clutter():
    raw, tracked = _run(3, dropout=0.2, with_clutter=True)
    assert tracked * 2.0 <= raw


def test_two_pedestrians_keep_their_ids():
    tracker = PedestrianTracker()
    ids = set()
    for k in range(30):
        t = k / 15.0
        dets = [Detection(20.0 - 0.5 * t, 2.0, ((0.1, 0), (0, 0.05))), Detection(22.0, -2.0 + 0.3 * t, ((0.1, 0), (0, 0.05)))]
        out = tracker.update(t, EgoPose(0.0, 0.0, 0.0, 0.0), dets[::-1] if k % 2 else dets)
        if k > 2:
            assert len(out) == 2
            ids |= {e.track_id for e in out}
    assert ids == {0, 1}


def test_tracks_die_when_unseen():
    tracker = PedestrianTracker(TrackerConfig(max_coast_s=0.5))
    for k in range(3):
        tracker.update(k / 15.0, EgoPose(0, 0, 0, 0), [Detection(10.0, 0.0, ((0.1, 0), (0, 0.1)))])
    assert len(tracker.update(0.3, EgoPose(0, 0, 0, 0), [])) == 1
    assert tracker.update(1.0, EgoPose(0, 0, 0, 0), []) == []


def test_bad_config():
    with pytest.raises(ValueError, match="accel_noise_mps2"):
        TrackerConfig(accel_noise_mps2=-1.0)
    with pytest.raises(ValueError, match="confirm_hits"):
        TrackerConfig(confirm_hits=0)
    assert math.isfinite(TrackerConfig().gate_chi2)
