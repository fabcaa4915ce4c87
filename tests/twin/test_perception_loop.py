"""Perception in the twin: import order, the static evaluation, the benchmark, CLI refusals (slow)."""
import json
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from twin.cli import main

pytestmark = pytest.mark.slow


def _run(args):
    return CliRunner().invoke(main, args, catch_exceptions=False)


def test_renderer_first_then_torch_ops_does_not_crash():
    """The twin preloads torch's extensions before its first EGL context (platform crash otherwise)."""
    code = (
        "from twin.scenarios.render_scenes import SceneOptions, build_script\n"
        "from twin.sensors.camera import Camera\n"
        "from twin.sim import Twin, TwinConfig\n"
        "s = build_script('paper_static', SceneOptions())\n"
        "tw = Twin(TwinConfig(scene=s.spec)); tw.reset()\n"
        "cam = Camera(tw.model, tw.data, 320, 180, tw.pedestrians.geom_owner)\n"
        "rgb = cam.render_rgb()\n"
        "from perception.offline import configure_ultralytics; configure_ultralytics()\n"
        "import torch, torchvision.ops, ultralytics\n"
        "b = torch.tensor([[0., 0., 10., 10.], [1., 1., 11., 11.]])\n"
        "print(len(torchvision.ops.nms(b, torch.tensor([0.9, 0.8]), 0.5)), rgb.mean() > 0)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.split()[-2:] == ["1", "True"]


def test_eval_perception_writes_results_with_every_named_key(tmp_path):
    out = tmp_path / "eval"
    res = _run(["eval-perception", "--out", str(out), "--seeds", "1", "--lighting", "day",
                "--seconds-per-range", "0.6", "--fps", "5"])
    assert res.exit_code == 0, res.output
    results = json.loads((out / "results.json").read_text())
    assert set(results["per_range"]) == {"5", "10", "15", "20", "25"}
    for entry in results["per_range"].values():
        for key in ("detection_rate", "precision"):
            assert key in entry
        for est in ("raw_3d", "fused", "tracked"):
            assert {"bias_m", "std_m", "rmse_m", "rmse_pct"} <= set(entry[est])
    near = results["per_range"]["5"]
    assert near["detection_rate"] >= 0.9 and near["precision"] >= 0.9
    assert near["fused"]["rmse_pct"] < 10.0
    assert (out / "detection_range.png").stat().st_size > 10_000
    assert (out / "frames.csv").read_text().startswith("lighting_index,seed,t_s")
    # one frame per frame period from t = 1/fps on, 3 per range (0.6 s at 5 Hz), after the step that ends it
    t = np.loadtxt(out / "frames.csv", delimiter=",", skiprows=1, usecols=2)
    np.testing.assert_allclose(t, 0.2 * np.arange(1, 16), atol=1e-5)


def test_bench_perception_reports_stages_and_the_raw_session(tmp_path):
    out = tmp_path / "bench.json"
    res = _run(["bench", "perception", "--out", str(out), "--frames", "6"])
    assert res.exit_code == 0, res.output
    r = json.loads(out.read_text())
    for key in ("detector_ms", "box3d_ms", "ranging_ms", "tracker_ms", "total_ms"):
        assert r["median_ms"][key] > 0
    assert r["models"]["detector"]["family"] == "ssd-person"
    assert r["baseline_onnx_session_ms"] > 0 and r["pipeline_over_onnx_session_ratio"] > 0
    assert r["baseline_ultralytics_predict_ms"] is None
    assert r["targets"]["total_ms"] == 50.0


def test_bench_perception_compares_both_backends_for_an_ultralytics_detector(tmp_path):
    from twin.sensors.perception import PREVIOUS_DETECTOR
    out = tmp_path / "bench.json"
    res = _run(["bench", "perception", "--out", str(out), "--frames", "6", "--detector", str(PREVIOUS_DETECTOR)])
    assert res.exit_code == 0, res.output
    r = json.loads(out.read_text())
    assert r["baseline_ultralytics_predict_ms"] > 0 and r["onnx_detect_ms"] > 0
    assert r["backend_agreement"]["frames_with_different_box_count"] <= 1
    assert r["baseline_onnx_session_ms"] is None


@pytest.mark.parametrize("args, needle", [
    (["--seeds", "0"], "--seeds"),
    (["--seconds-per-range", "100"], "--seconds-per-range"),
    (["--lighting", "noon"], "--lighting"),
    (["--imgsz", "100"], "multiple of 32"),
])
def test_eval_perception_refuses_bad_options_and_writes_nothing(tmp_path, args, needle):
    out = tmp_path / "eval"
    res = _run(["eval-perception", "--out", str(out), *args])
    assert res.exit_code == 2 and needle in res.output
    assert not out.exists()


def test_eval_perception_refuses_missing_and_corrupt_weights(tmp_path):
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"\x80\x04 not a checkpoint")
    for path, code in ((tmp_path / "missing.pt", 2), (bad, 2)):   # both refused naming --detector, exit 2
        out = tmp_path / "eval"
        res = _run(["eval-perception", "--out", str(out), "--detector", str(path)])
        assert res.exit_code == code and path.name in res.output and "--detector" in res.output, res.output
        assert not out.exists()


def test_shipped_weights_detect_the_rendered_pedestrian():
    from twin.scenarios.render_scenes import SceneOptions, build_script
    from perception.detection.yolo_decode import box_iou
    from twin.sensors.camera import Camera
    from twin.sensors.ground_truth import pedestrian_labels
    from twin.sensors.perception import make_detector
    from twin.sim import Twin, TwinConfig
    script = build_script("paper_static", SceneOptions(seed=5))
    twin = Twin(TwinConfig(scene=script.spec))
    twin.reset()
    cam = Camera(twin.model, twin.data, 640, 360, twin.pedestrians.geom_owner)
    det = make_detector()
    for t in (1.0, 3.0, 7.0):  # 5, 10, 20 m
        script.on_frame(twin, t)
        twin.pedestrians.update(t)
        gt = pedestrian_labels(cam, twin.pedestrians, t, full_silhouettes=False)[0]["bbox_visible"]
        boxes = det.detect(cam.render_rgb())
        assert boxes, f"no detection at t={t}"
        assert box_iou(np.array([b.xyxy for b in boxes]), gt).max() >= 0.5
    cam.close()
