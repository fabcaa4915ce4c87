"""Lane truth (fast), and the lane camera on real rendered twin frames (slow)."""
import json
import math

import numpy as np
import pytest

from twin.scene.road import RoadSpec
from twin.sensors.lane_camera import lane_truth


def test_lane_truth_straight_and_signs():
    road = RoadSpec(start_x_m=-10.0)
    off, hdg, k = lane_truth(road, 12.0, 0.4, 0.03)
    assert (off, hdg, k) == pytest.approx((0.4, 0.03, 0.0))
    assert lane_truth(road, 12.0, -0.5, -0.02)[:2] == pytest.approx((-0.5, -0.02))


@pytest.mark.parametrize("radius_m", [150.0, -300.0])
def test_lane_truth_on_a_curve(radius_m):
    road = RoadSpec(kind="curved", radius_m=radius_m, lead_in_m=20.0, start_x_m=-10.0)
    x, y, h = road.point(45.0, -0.3)
    off, hdg, k = lane_truth(road, float(x), float(y), float(h) - 0.02)
    assert off == pytest.approx(-0.3, abs=1e-9)
    assert hdg == pytest.approx(-0.02, abs=1e-9)
    assert k == pytest.approx(1.0 / radius_m)
    x, y, h = road.point(10.0, 0.2)  # on the lead-in: straight
    assert lane_truth(road, float(x), float(y), float(h))[2] == 0.0


# ---------------------------------------------------------------------------------------- rendered


def _twin(road, lighting="day"):
    from twin.scene.compose import SceneSpec
    from twin.sim import Twin, TwinConfig
    twin = Twin(TwinConfig(scene=SceneSpec(road=road, lighting=lighting)))
    twin.reset()
    return twin


@pytest.fixture(scope="module")
def curve_camera():
    from twin.sensors.lane_camera import LaneCamera
    road = RoadSpec(kind="curved", radius_m=150.0, lead_in_m=20.0, length_m=200.0, start_x_m=-10.0)
    twin = _twin(road)
    cam = LaneCamera(twin, road, seed=1)
    yield twin, road, cam
    cam.close()


def _raw_errors(twin, road, cam, poses):
    from twin.sensors.camera import add_sensor_noise
    rng = np.random.default_rng(5)
    errs = []
    for s, off, hd in poses:
        x, y, h = road.point(s, off)
        twin.reset(0.0, float(x), float(y), float(h) + math.radians(hd))
        obs = cam.detector.detect(add_sensor_noise(cam.cam.render_rgb(), rng, 2.0))
        truth = cam.truth()
        assert obs.valid
        errs.append((obs.offset_m - truth[0], obs.heading_rad - truth[1], obs.curvature_1pm - truth[2]))
    return np.array(errs)


POSES = [(s, off, hd) for s in (36.0, 43.0) for off, hd in ((-0.6, 2.0), (0.0, 0.0), (0.5, -2.0))]


@pytest.mark.slow
def test_rendered_straight_day_and_dusk_offset_within_0_1_m():
    road = RoadSpec(length_m=150.0, start_x_m=-10.0)
    from twin.sensors.lane_camera import LaneCamera
    for lighting in ("day", "dusk"):
        twin = _twin(road, lighting)
        cam = LaneCamera(twin, road)
        try:
            e = _raw_errors(twin, road, cam, POSES)
        finally:
            cam.close()
        assert np.abs(e[:, 0]).max() <= 0.1, (lighting, e[:, 0])
        assert np.abs(e[:, 1]).max() <= 0.015, (lighting, e[:, 1])


@pytest.mark.slow
def test_rendered_curve_r150_offset_heading_curvature(curve_camera):
    twin, road, cam = curve_camera
    e = _raw_errors(twin, road, cam, POSES)
    assert np.abs(e[:, 0]).max() <= 0.1, e[:, 0]
    assert np.abs(e[:, 1]).max() <= 0.015, e[:, 1]
    assert np.abs(e[:, 2]).max() <= 0.003, e[:, 2]  # 1/150 = 0.0067


@pytest.mark.slow
def test_poll_rate_latency_stamps_and_filtering(curve_camera):
    twin, road, cam = curve_camera
    from twin.sensors.lane_camera import LaneCamera
    cam = LaneCamera(twin, road, rate_hz=15.0, latency_s=0.1, seed=2)
    try:
        v, k = 10.0, 1.0 / 150.0
        s0 = 35.0
        delivered = []
        for n in range(76):  # 1.5 s at 50 Hz along the lane centre, 0.3 m left of it
            t = 0.02 * n
            x, y, h = road.point(s0 + v * t, 0.3)
            twin.reset(v, float(x), float(y), float(h))
            est = cam.poll(t, v, v * k)
            if n < 5:  # the first frame (t = 0) arrives after the 0.1 s latency
                assert est is None
            delivered.append((t, est))
        assert len(cam.frames) == 23  # frames at 0, 1/15, … ≤ 1.5 s, each on the first 50 Hz tick after
        assert [f.stamp_s for f in cam.frames[:3]] == pytest.approx([0.0, 0.08, 0.14])
        for t, est in delivered[5:]:
            assert est is not None and t - est.stamp_s >= 0.1 - 1e-9 and t - est.stamp_s < 0.1 + 1 / 15 + 0.02
        last = cam.frames[-1]
        assert last.estimate.valid
        assert last.estimate.offset_m == pytest.approx(last.truth[0], abs=0.05)
        assert last.estimate.heading_rad == pytest.approx(last.truth[1], abs=0.01)
        assert last.estimate.offset_std_m < 0.05
        summary = cam.summary()
        assert summary["frames"] == 23 and summary["detection_rate"] == 1.0
        assert summary["filtered_offset_rmse_m"] <= 0.1
        img = cam.annotate()
        assert img.shape == (360, 640, 3) and img.dtype == np.uint8
        assert np.any(img != cam.last_frame)
    finally:
        cam.close()


@pytest.mark.slow
def test_lane_camera_refuses_bad_settings(curve_camera):
    from twin.scene.compose import CameraRig
    from twin.sensors.lane_camera import LaneCamera
    twin, road, _ = curve_camera
    with pytest.raises(ValueError, match="rate_hz"):
        LaneCamera(twin, road, rate_hz=0.0)
    with pytest.raises(ValueError, match="latency_s"):
        LaneCamera(twin, road, latency_s=2.0)
    with pytest.raises(ValueError, match="rig"):
        LaneCamera(twin, road, rig=CameraRig(lateral_m=0.0))


@pytest.mark.slow
def test_eval_lanes_writes_results(tmp_path):
    from twin.scenarios.lane_eval import LaneEvalConfig, evaluate_lanes
    cfg = LaneEvalConfig(roads=("r300",), lightings=("day",), stations_m=(21.0,), offsets_m=(-0.4, 0.4),
                         headings_deg=(2.0,), sequence_s=1.0, samples=1)
    res = evaluate_lanes(cfg, tmp_path / "ev")
    saved = json.loads((tmp_path / "ev" / "results.json").read_text())
    assert saved["roads"]["r300"]["day"]["grid"]["frames"] == 2
    g = saved["all"]["grid"]
    assert g["detection_rate"] == 1.0 and g["raw_offset_error_m"]["max_abs"] <= 0.1
    assert saved["all"]["sequence"]["filtered_offset_error_m"]["rms"] <= 0.1
    assert res["meets_target"]
    rows = (tmp_path / "ev" / "frames.csv").read_text().splitlines()
    assert rows[0].startswith("road,lighting,part") and len(rows) == 1 + 2 + 16
    assert list((tmp_path / "ev").glob("sample_*.png"))


def test_eval_lanes_cli_refuses_unknown_road():
    from click.testing import CliRunner

    from twin.cli import main
    res = CliRunner().invoke(main, ["eval-lanes", "--out", "/tmp/never_written", "--roads", "oval"])
    assert res.exit_code == 2 and "--roads" in res.output and "'oval'" in res.output
