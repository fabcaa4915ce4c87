"""Camera-in-the-loop braking: the range source's timing, a short run in the default suite, the paper run."""
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from perception.pipeline import FrameResult
from perception.tracking.tracker import EgoPose, TrackEstimate
from twin.cli import main
from twin.sensors.camera_range import CameraRange, CameraRangeParams


class _FakePipeline:
    """Reports one confirmed track 20 m ahead of the car origin, 1.4 m to the right."""

    tracker = object()

    def process(self, rgb, stamp_s, ego):
        tr = TrackEstimate(0, stamp_s, 20.0, -1.4, math.hypot(20, 1.4), -8.0, -8.0, 0.04, 0.1, 0.04, 0.1)
        return FrameResult(stamp_s, [], [tr], {"detector_ms": 1.0})


def _source(**kw):
    frames = []
    src = CameraRange(_FakePipeline(), render=lambda: np.zeros((2, 2, 3), np.uint8),
                      pose=lambda: EgoPose(0, 0, 0, 8.0), mount_x_m=0.3, params=CameraRangeParams(**kw),
                      on_frame=frames.append)
    return src, frames


def test_frames_at_the_camera_rate_and_measurements_after_the_fixed_latency():
    src, frames = _source(rate_hz=10.0, fixed_latency_s=0.1)
    delivered = {}
    for k in range(51):  # 50 Hz control ticks for 1 s
        t = k * 0.02
        m = src.poll(t)
        delivered[round(t, 2)] = m
    assert [round(f.stamp_s, 2) for f in frames] == [round(0.1 * i, 2) for i in range(11)]
    assert delivered[0.08] is None and delivered[0.1].stamp_s == 0.0  # frame 0 arrives 0.1 s later
    assert delivered[0.5].stamp_s == pytest.approx(0.4)
    assert delivered[0.5].distance_m == pytest.approx(19.7)  # longitudinal from the mount
    assert delivered[0.5].range_rate_mps == -8.0


def test_pedestrians_outside_the_corridor_are_ignored():
    src, _ = _source(corridor_half_width_m=1.0, fixed_latency_s=0.0)
    assert src.poll(0.0) is None


@pytest.mark.parametrize("kw, needle", [({"rate_hz": 0.5}, "rate_hz"), ({"latency": "fast"}, "latency"),
                                        ({"fixed_latency_s": 2.0}, "fixed_latency_s")])
def test_bad_camera_parameters_name_the_field(kw, needle):
    with pytest.raises(ValueError, match=needle):
        CameraRangeParams(**kw)


def test_short_camera_run_detects_the_pedestrian_and_brakes():
    from twin.scenarios.braking import BrakeScenario, run_brake
    cfg = BrakeScenario(perception="camera", pedestrian_distance_m=20.0, max_time_s=1.5, camera_hz=10.0)
    run = run_brake(cfg)
    block = run.camera.metrics(None)
    assert block["frames"] == 16 and block["gt_visible_frames"] == 16  # 0.0, 0.1, …, 1.5 s
    assert block["detection_rate"] >= 0.9
    assert run.brake_onset_time_s is not None and run.brake_onset_time_s < 1.0
    assert np.nanmax(run.column("brake_torque_cmd_nm")) > 500.0
    assert abs(block["frame_range_rmse_m"]) < 2.0


@pytest.mark.slow
def test_paper_run_with_the_camera_stops_near_5_m_and_is_deterministic(tmp_path):
    outs = []
    for name in ("a", "b"):
        out = tmp_path / name
        res = CliRunner().invoke(main, ["brake", "--perception", "camera", "--seed", "1", "--out", str(out)],
                                 catch_exceptions=False)
        assert res.exit_code == 0, res.output
        outs.append(json.loads((out / "metrics.json").read_text()))
    a, b = outs
    assert 4.0 <= a["final_gap_m"] <= 6.0 and not a["collision"]
    assert a["perception"]["detection_rate"] >= 0.95
    det, b3 = a["perception"]["models"]["detector"], a["perception"]["models"]["box3d"]
    from perception.model_info import file_sha256
    from twin.sensors.perception import DEFAULT_BOX3D, DEFAULT_DETECTOR
    assert det == {"path": str(DEFAULT_DETECTOR.resolve()), "sha256": file_sha256(DEFAULT_DETECTOR),
                   "family": "ssd-person", "input_hw_px": [352, 640], "class": "person", "class_index": 0}
    assert b3["family"] == "twin-box3d" and b3["sha256"] == file_sha256(DEFAULT_BOX3D)
    for key in ("wall_time_s", "real_time_factor"):
        a.pop(key), b.pop(key)
    assert a == b
    assert (tmp_path / "a" / "video.mp4").stat().st_size > 50_000
    assert {"video.mp4", "perception.csv", "timing.json", "summary.png"} <= {p.name for p in (tmp_path / "a").iterdir()}


def test_camera_only_options_are_refused_without_the_camera(tmp_path):
    res = CliRunner().invoke(main, ["brake", "--no-tracker", "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and "--perception camera" in res.output
    res = CliRunner().invoke(main, ["brake", "--perception", "camera", "--camera-hz", "100",
                                    "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and "--camera-hz" in res.output
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_pedestrian_in_path_is_not_hit_thanks_to_the_self_occlusion_mask():
    from twin.scenarios.braking import BrakeScenario, run_brake
    run = run_brake(BrakeScenario(perception="camera", pedestrian_in_path=True))
    gap = run.column("gap_m")[-1]
    assert not run.collision and 4.0 <= gap <= 6.0, gap
    assert run.camera.pipeline.self_mask.any()


def _imports(module):
    """(module imported, at module level?) for every import statement of ``module``'s source."""
    import ast
    import importlib
    path = importlib.util.find_spec(module).origin
    tree = ast.parse(open(path, encoding="utf-8").read())
    top = set(map(id, tree.body))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.append((node.module, id(node) in top))
        elif isinstance(node, ast.Import):
            out.extend((a.name, id(node) in top) for a in node.names)
    return out


def test_braking_imports_the_camera_loop_one_way_only():
    assert ("twin.scenarios.camera_loop", True) in _imports("twin.scenarios.braking")
    assert not [m for m, _ in _imports("twin.scenarios.camera_loop") if m.startswith("twin.scenarios")]
    assert not [m for m, top in _imports("twin.scenarios.braking") if not top]   # no lazy imports either
