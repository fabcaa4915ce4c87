"""Every weight family in the camera loop, from fixtures built here (no download): `twin brake --perception
camera` with the original YOLOv5 repository's checkpoint and its ONNX export, an ultralytics YOLOv8 with its own
classes (.pt and ONNX, picked with --detector-class) and a skhadem/3D-BoundingBox checkpoint; each run records the
weights it used (path, sha256, family, input size, class) in metrics.json."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from click.testing import CliRunner

torch = pytest.importorskip("torch")

from perception.model_info import file_sha256  # noqa: E402
from twin.cli import main  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow

ULTRA_CHILD = textwrap.dedent(r'''
    import sys
    from pathlib import Path
    from perception.offline import configure_ultralytics, preload_torch_extensions
    preload_torch_extensions()
    configure_ultralytics()
    import torch
    from ultralytics import YOLO
    from ultralytics.nn.tasks import DetectionModel
    from perception.detection.detector import export_onnx
    torch.manual_seed(0)
    yolo = YOLO("yolov8n.yaml")                     # from the yaml: nothing is downloaded
    net = DetectionModel("yolov8n.yaml", nc=2, verbose=False).eval()
    net.names, net.args, net.task = {0: "cyclist", 1: "walker"}, yolo.model.args, "detect"
    yolo.model = net
    yolo.ckpt = {"train_args": {"imgsz": 160, "task": "detect"}}
    out = Path(sys.argv[1])
    yolo.save(str(out / "walker.pt"))
    export_onnx(out / "walker.pt", out / "walker.onnx", imgsz=(96, 160))
''')


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    from tests.perception.detection import yolov5_repo_fixture as fx
    d = tmp_path_factory.mktemp("weights")
    names = ["person"] + [f"class{i}" for i in range(1, 80)]
    repo = fx.build(80, names=names, model_class=fx.Model, class_bias={0: 1.5}, obj_bias=-2.0)
    files = {"repo_pt": fx.save_release(repo, d / "yolov5n.pt", train_imgsz=160),
             "repo_onnx": fx.export_onnx(repo, d / "yolov5n.onnx", (96, 160))}
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
               YOLO_CONFIG_DIR=str(d / "cfg"), OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-c", ULTRA_CHILD, str(d)], capture_output=True, text=True, cwd=REPO,
                          env=env, timeout=900, check=False)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    files["ultra_pt"], files["ultra_onnx"] = d / "walker.pt", d / "walker.onnx"
    from tests.perception.box3d.test_kitti_vgg import _repo_model
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(3)
        net = _repo_model(2)
    files["kitti"] = d / "epoch_10.pkl"
    torch.save({"epoch": 10, "model_state_dict": net.state_dict(), "optimizer_state_dict": {}}, files["kitti"])
    return files


def _run(tmp_path, name, *args):
    out = tmp_path / name
    res = CliRunner().invoke(main, ["brake", "--perception", "camera", "--max-time", "0.4", "--camera-hz", "5",
                                    "--no-video", "--no-plots", *args, "--out", str(out)], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    m = json.loads((out / "metrics.json").read_text())
    assert m["perception"]["frames"] == 3          # 0.0, 0.2, 0.4 s: the loop ran on these weights
    return m["perception"]["models"]


@pytest.mark.parametrize("key, family, cls, index, args", [
    ("repo_pt", "yolov5-repo", "person", 0, []),
    ("repo_onnx", "onnx-yolov5", "person", 0, []),
    ("ultra_pt", "ultralytics", "walker", 1, ["--detector-class", "walker"]),
    ("ultra_onnx", "onnx-ultralytics", "walker", 1, ["--detector-class", "1"]),
])
def test_each_detector_family_runs_in_the_loop(tmp_path, weights, key, family, cls, index, args):
    path = weights[key]
    models = _run(tmp_path, key, "--detector", str(path), *args)
    det = models["detector"]
    assert det["path"] == str(path.resolve()) and det["sha256"] == file_sha256(path)
    assert (det["family"], det["class"], det["class_index"]) == (family, cls, index)
    assert models["box3d"]["family"] == "twin-box3d"


def test_a_3d_boundingbox_checkpoint_runs_in_the_loop(tmp_path, weights):
    models = _run(tmp_path, "kitti", "--box3d", str(weights["kitti"]))
    b3 = models["box3d"]
    assert b3["family"] == "3d-boundingbox" and b3["input_hw_px"] == [224, 224] and b3["class"] == "pedestrian"
    assert b3["sha256"] == file_sha256(weights["kitti"])


def test_a_model_without_the_class_is_refused_naming_the_option(tmp_path, weights):
    out = tmp_path / "no_class"
    res = CliRunner().invoke(main, ["brake", "--perception", "camera", "--detector", str(weights["ultra_onnx"]),
                                    "--out", str(out)])
    assert res.exit_code == 2 and "--detector" in res.output and "person" in res.output, res.output
    res = CliRunner().invoke(main, ["brake", "--perception", "camera", "--detector", str(weights["ultra_pt"]),
                                    "--detector-class", "car", "--out", str(out)])
    assert res.exit_code == 2 and "--detector-class car" in res.output, res.output
    assert not out.exists()
