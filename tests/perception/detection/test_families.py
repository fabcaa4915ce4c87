"""``--detector PATH`` weight families: sniffing, loading, class choice, and .pt ≡ its ONNX export.

Every model is built here with random weights (nothing is downloaded):

* YOLOv5-repository checkpoints in the repository's own pickle layout (:mod:`yolov5_repo_fixture`:
  ``models.yolo.Model`` 6.x-style with 80 COCO-like classes, ``models.yolo.DetectionModel`` 7.0-style with
  two custom classes), and their ONNX exports ``[1, N, 5 + nc]``;
* ``ultralytics`` YOLOv8n models from ``yolov8n.yaml`` (one class "pedestrian"; two classes "cyclist",
  "walker") saved with ``YOLO.save``, and their ONNX exports ``[1, 4 + nc, N]`` — built, and run on the
  ultralytics backend, in a child interpreter (see ``test_detector.py`` for why ultralytics is kept out of
  this process).
"""
import json
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from perception.detection.detector import Box2D, OnnxDetector  # noqa: E402
from perception.detection.families import open_detector, sniff_family  # noqa: E402
from perception.detection.yolo_decode import decode, letterbox  # noqa: E402
from perception.errors import WeightsError  # noqa: E402
from perception.model_info import ModelInfo, file_sha256  # noqa: E402

from tests.perception.detection import yolov5_repo_fixture as fx  # noqa: E402

REPO = Path(__file__).resolve().parents[3]
IMGSZ = 160
COCO_LIKE = ["person"] + [f"class{i}" for i in range(1, 80)]


@pytest.fixture(scope="module")
def repo_files(tmp_path_factory):
    """Two repository-layout checkpoints and their ONNX exports (square and rect shapes)."""
    torch.set_num_threads(1)
    d = tmp_path_factory.mktemp("yolov5_repo")
    coco = fx.build(80, names=COCO_LIKE, model_class=fx.Model, class_bias={0: 1.5}, obj_bias=-2.0)
    custom = fx.build(2, names={0: "bike", 1: "person"}, model_class=fx.DetectionModel, seed=1,
                      class_bias={1: 0.5}, obj_bias=-2.0)
    files = {
        "coco_pt": fx.save_release(coco, d / "yolov5n_coco.pt", train_imgsz=IMGSZ),
        "custom_pt": fx.save_release(custom, d / "best.pt", extra={"best_fitness": np.float64(0.5)}),
        "coco_onnx": fx.export_onnx(coco, d / "yolov5n_coco.onnx", (IMGSZ, IMGSZ)),
        "coco_onnx_rect": fx.export_onnx(coco, d / "yolov5n_coco_128x160.onnx", (128, IMGSZ)),
        "custom_onnx": fx.export_onnx(custom, d / "best.onnx", (IMGSZ, IMGSZ)),
    }
    assert "models" not in sys.modules and "models.yolo" not in sys.modules  # the fake modules are gone
    return files


ULTRA_CHILD = textwrap.dedent(r'''
    import json, sys
    from pathlib import Path
    from perception.offline import configure_ultralytics, preload_torch_extensions
    preload_torch_extensions()
    configure_ultralytics()
    import numpy as np
    import torch
    from ultralytics import YOLO
    from ultralytics.nn.tasks import DetectionModel
    from perception.detection.detector import OnnxDetector, export_onnx
    from perception.detection.yolo_decode import decode, letterbox
    from perception.detection.families import open_detector, sniff_family
    from perception.errors import WeightsError

    torch.set_num_threads(1)
    tmp = Path(sys.argv[1])
    IMGSZ = 160

    def build(nc, names, path, train_args):
        torch.manual_seed(nc)
        yolo = YOLO("yolov8n.yaml")  # a yaml: nothing is downloaded
        net = DetectionModel("yolov8n.yaml", nc=nc, verbose=False)
        head = net.model[-1]
        last = {id(seq[-1]) for seq in list(head.cv2) + list(head.cv3)}
        dfl = getattr(getattr(head, "dfl", None), "conv", None)  # fixed 0..15 bin weights: keep them
        for m in net.modules():  # responsive random weights (see test_detector.py)
            if m is dfl:
                continue
            if isinstance(m, torch.nn.Conv2d):
                if id(m) in last:
                    torch.nn.init.normal_(m.weight, std=0.05)
                else:
                    torch.nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
            elif isinstance(m, torch.nn.BatchNorm2d):
                m.reset_running_stats()
                m.momentum = None
        net.train()
        with torch.no_grad():
            g = torch.Generator().manual_seed(1)
            for _ in range(2):
                net(torch.rand(4, 3, 128, 128, generator=g))
            for seq in head.cv2:  # distance bins biased low: boxes a few strides wide, not the whole image
                seq[-1].weight.mul_(4.0)
                seq[-1].bias.copy_((-0.5 * torch.arange(head.reg_max, dtype=torch.float32)).repeat(4))
        net.eval()
        net.names, net.args, net.task = names, yolo.model.args, "detect"
        yolo.model = net
        if train_args:
            yolo.ckpt = {"train_args": train_args}
        yolo.save(str(path))
        return path

    res = {}
    walker = build(2, {0: "cyclist", 1: "walker"}, tmp / "walker.pt", {"imgsz": IMGSZ, "task": "detect"})
    single = build(1, {0: "pedestrian"}, tmp / "pedestrian.pt", None)
    export_onnx(walker, tmp / "walker.onnx", imgsz=IMGSZ)
    export_onnx(walker, tmp / "walker_128x160.onnx", imgsz=(128, IMGSZ))
    export_onnx(single, tmp / "pedestrian.onnx", imgsz=IMGSZ)
    res["sniff"] = {p.name: sniff_family(p) for p in sorted(tmp.glob("*.pt")) + sorted(tmp.glob("*.onnx"))}

    frames = json.loads(sys.argv[2])
    images = [np.random.default_rng(seed).integers(0, 256, tuple(hw) + (3,), dtype=np.uint8) for seed, hw in frames]
    def pick_conf(det, img, k=8):
        """A threshold between two well-separated raw scores with about k boxes above it."""
        lb, _ = letterbox(img, det._input_hw, auto=False)
        _, s = decode(det._run((lb.transpose(2, 0, 1)[None] / 255.0).astype(np.float32)), 0.0, det.person_index,
                      layout=det.layout)
        s = np.sort(s)[::-1]
        for i in range(k, len(s) - 1):
            if s[i] - s[i + 1] > 1e-3:
                return float((s[i] + s[i + 1]) / 2)
        raise RuntimeError("no score gap")

    ref = OnnxDetector(tmp / "walker.onnx", detector_class="walker")
    confs = [pick_conf(ref, im) for im in images]
    res["confs"] = confs

    def boxes(det):
        out = []
        for im, conf in zip(images, confs):
            det.conf = conf
            out.append([[b.x_min_px, b.y_min_px, b.x_max_px, b.y_max_px, b.score] for b in det.detect(im)])
        return out

    pt = open_detector(walker, detector_class="walker")
    res["walker_pt"] = {"info": pt.info.as_dict(), "imgsz": pt.imgsz, "family": pt.info.family, "boxes": boxes(pt)}
    ul_onnx = open_detector(tmp / "walker.onnx", detector_class=1, backend="ultralytics", imgsz=IMGSZ)
    res["walker_onnx_ultralytics"] = {"info": ul_onnx.info.as_dict(), "boxes": boxes(ul_onnx)}
    single_pt = open_detector(single)
    res["single_pt"] = {"info": single_pt.info.as_dict(), "imgsz": single_pt.imgsz}
    shipped = open_detector(Path(sys.argv[4]))
    res["shipped"] = shipped.info.as_dict()
    for key, kw in {"no_default": {}, "no_name": {"detector_class": "person"}, "no_index": {"detector_class": 2}}.items():
        try:
            open_detector(walker, **kw)
            res[key] = None
        except WeightsError as e:
            res[key] = str(e)
    print("RESULT " + json.dumps(res))
''')

# (seed, (h, w)): square frames give the .pt ("rect" letterbox) and a square export the same input; the
# 120×160 frame gives the .pt a 128×160 input, which the (128, 160) exports have fixed.
SQUARE_FRAMES = [(0, (160, 160)), (1, (320, 320)), (2, (160, 160))]
RECT_FRAMES = [(3, (120, 160)), (4, (240, 320))]


def _images(frames):
    return [np.random.default_rng(seed).integers(0, 256, hw + (3,), dtype=np.uint8) for seed, hw in frames]


def _pick_conf(det, img, k=8):
    """A threshold for ``img`` between two well-separated raw scores, about k candidates above it."""
    lb, _ = letterbox(img, det._input_hw, auto=False)
    out = det._run((lb.transpose(2, 0, 1)[None] / 255.0).astype(np.float32))
    _, s = decode(out, 0.0, det.person_index, layout=det.layout)
    s = np.sort(s)[::-1]
    for i in range(k, len(s) - 1):
        if s[i] - s[i + 1] > 1e-3:  # the backends' scores differ by < 1e-4
            return float((s[i] + s[i + 1]) / 2)
    raise RuntimeError("no score gap")


@pytest.fixture(scope="module")
def ultra(tmp_path_factory):
    """ultralytics models (child interpreter): files, and what the ultralytics backend found."""
    tmp = tmp_path_factory.mktemp("ultra_families")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
               YOLO_CONFIG_DIR=str(tmp / "cfg"), OMP_NUM_THREADS="1")
    frames = SQUARE_FRAMES
    proc = subprocess.run([sys.executable, "-c", ULTRA_CHILD, str(tmp), json.dumps(frames), "",
                           str(REPO / "assets/weights/yolov5n_person.pt")],
                          capture_output=True, text=True, cwd=REPO, env=env, timeout=900, check=False)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, proc.stdout[-3000:] + proc.stderr[-3000:]
    return tmp, json.loads(lines[-1][len("RESULT "):])


def _as_boxes(rows):
    return [Box2D(*r) for r in rows]


def _assert_same(a, b, min_boxes=1):
    assert len(a) == len(b) and len(a) >= min_boxes, (len(a), len(b))
    for x, y in zip(a, b):
        assert x.iou(y) > 0.99 and np.abs(x.xyxy - y.xyxy).max() < 1.0, (x, y)
        assert abs(x.score - y.score) < 1e-3, (x, y)


def _check_info(det, path, family, hw, name, index):
    info = det.info
    assert isinstance(info, ModelInfo) and info.role == "detector"
    assert info.path == str(Path(path).resolve()) and info.sha256 == file_sha256(path)
    assert (info.family, info.input_hw_px, info.class_name, info.class_index) == (family, hw, name, index)


# --- sniffing ----------------------------------------------------------------------------------------------

def test_sniff_every_family(repo_files):
    assert sniff_family(repo_files["coco_pt"]) == "yolov5-repo"
    assert sniff_family(repo_files["custom_pt"]) == "yolov5-repo"  # 7.0 names: models.yolo.DetectionModel
    assert sniff_family(repo_files["coco_onnx"]) == "onnx-yolov5"
    assert sniff_family(REPO / "assets/weights/yolov5n_person.pt") == "ultralytics"


def test_sniff_reads_no_pickle(repo_files, monkeypatch):
    import pickle
    monkeypatch.setattr(pickle, "Unpickler", None)  # any unpickling would fail
    monkeypatch.setattr(pickle, "load", None)
    assert sniff_family(repo_files["coco_pt"]) == "yolov5-repo"


# --- the repository layout: .pt ≡ ONNX export ------------------------------------------------------------

def test_repo_pt_and_onnx_info(repo_files):
    pt = open_detector(repo_files["coco_pt"])
    assert pt.imgsz == IMGSZ and pt.train_imgsz == IMGSZ  # the checkpoint's opt["imgsz"]
    assert pt.nc == 80 and pt.names[0] == "person" and pt.stride == 32
    _check_info(pt, repo_files["coco_pt"], "yolov5-repo", (IMGSZ, IMGSZ), "person", 0)
    onnx = open_detector(repo_files["coco_onnx"])
    assert isinstance(onnx, OnnxDetector) and onnx.layout == "yolov5" and onnx.names[79] == "class79"
    _check_info(onnx, repo_files["coco_onnx"], "onnx-yolov5", (IMGSZ, IMGSZ), "person", 0)
    custom = open_detector(repo_files["custom_pt"], imgsz=IMGSZ)
    _check_info(custom, repo_files["custom_pt"], "yolov5-repo", (IMGSZ, IMGSZ), "person", 1)  # names a dict
    assert open_detector(repo_files["custom_pt"]).imgsz == 416  # no training size recorded: 416
    bike = open_detector(repo_files["custom_onnx"], detector_class="BIKE")
    _check_info(bike, repo_files["custom_onnx"], "onnx-yolov5", (IMGSZ, IMGSZ), "bike", 0)


@pytest.mark.parametrize("frames, onnx_key", [(SQUARE_FRAMES, "coco_onnx"), (RECT_FRAMES[:1], "coco_onnx_rect")])
def test_repo_pt_and_onnx_give_the_same_boxes(repo_files, frames, onnx_key):
    pt = open_detector(repo_files["coco_pt"])
    onnx = open_detector(repo_files[onnx_key], threads=1)
    for img in _images(frames):
        pt.conf = onnx.conf = _pick_conf(onnx, img)
        _assert_same(pt.detect(img), onnx.detect(img), min_boxes=2)


def test_repo_loader_matches_the_fixture_forward(repo_files):
    """The loader's decode equals the repository-form forward of the saved weights (no letterbox involved)."""
    det = open_detector(repo_files["custom_pt"], imgsz=IMGSZ)
    blob = np.random.default_rng(5).random((1, 3, 96, 160), dtype=np.float32)
    ref = fx.build(2, names={0: "bike", 1: "person"}, model_class=fx.DetectionModel, seed=1, class_bias={1: 0.5},
                   obj_bias=-2.0)
    np.testing.assert_allclose(det._run(blob), fx.raw_output(ref, blob), atol=0.1, rtol=1e-3)


def test_detector_class_on_repo_checkpoints(repo_files):
    assert open_detector(repo_files["custom_pt"], detector_class=0).class_name == "bike"
    assert open_detector(repo_files["custom_pt"], detector_class="1").person_index == 1
    with pytest.raises(WeightsError, match=r"best\.pt: no class named 'car'; its classes are \{0: 'bike', 1: 'person'\}"):
        open_detector(repo_files["custom_pt"], detector_class="car")
    with pytest.raises(WeightsError, match=r"best\.pt: no class index 2; the model has 2 classes, allowed indices \[0, 1\]"):
        open_detector(repo_files["custom_pt"], detector_class=2)
    with pytest.raises(WeightsError, match=r"no class named 'cat'.*'class1'.*\(80 classes\)"):
        open_detector(repo_files["coco_pt"], detector_class="cat")


# --- ultralytics ---------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_ultralytics_families_and_info(ultra):
    tmp, r = ultra
    assert r["sniff"] == {"pedestrian.pt": "ultralytics", "walker.pt": "ultralytics",
                          "pedestrian.onnx": "onnx-ultralytics", "walker.onnx": "onnx-ultralytics",
                          "walker_128x160.onnx": "onnx-ultralytics"}
    w = r["walker_pt"]
    assert w["imgsz"] == IMGSZ  # train_args["imgsz"]
    assert w["info"] == {"path": str((tmp / "walker.pt").resolve()), "sha256": file_sha256(tmp / "walker.pt"),
                         "family": "ultralytics", "input_hw_px": [IMGSZ, IMGSZ], "class": "walker", "class_index": 1}
    assert r["walker_onnx_ultralytics"]["info"]["family"] == "onnx-ultralytics"
    s = r["single_pt"]  # one class, not named person: its single class; no train_args: 416
    assert s["imgsz"] == 416 and s["info"]["class"] == "pedestrian" and s["info"]["class_index"] == 0
    assert s["info"]["input_hw_px"] == [416, 416]
    shipped = r["shipped"]
    assert shipped["family"] == "ultralytics" and shipped["class"] == "person" and shipped["class_index"] == 0
    assert shipped["sha256"] == file_sha256(REPO / "assets/weights/yolov5n_person.pt")
    assert "not a person detector" in r["no_default"] and "'cyclist'" in r["no_default"]
    assert "no class named 'person'; its classes are {0: 'cyclist', 1: 'walker'}" in r["no_name"]
    assert "no class index 2" in r["no_index"] and "[0, 1]" in r["no_index"]
    for msg in (r["no_default"], r["no_name"], r["no_index"]):
        assert "walker.pt" in msg and "\n" not in msg


@pytest.mark.slow
def test_ultralytics_pt_and_onnx_give_the_same_boxes(ultra):
    tmp, r = ultra
    onnx = open_detector(tmp / "walker.onnx", detector_class="walker")
    _check_info(onnx, tmp / "walker.onnx", "onnx-ultralytics", (IMGSZ, IMGSZ), "walker", 1)
    images = _images(SQUARE_FRAMES)
    for img, conf, pt_rows, ul_rows in zip(images, r["confs"], r["walker_pt"]["boxes"],
                                           r["walker_onnx_ultralytics"]["boxes"]):
        onnx.conf = conf
        ours = onnx.detect(img)
        _assert_same(_as_boxes(pt_rows), ours, min_boxes=2)
        _assert_same(_as_boxes(ul_rows), ours, min_boxes=2)


@pytest.mark.slow
def test_yolov8_onnx_with_custom_classes(ultra):
    tmp, _ = ultra
    by_name = open_detector(tmp / "walker.onnx", detector_class="walker")
    by_index = open_detector(tmp / "walker.onnx", detector_class=1)
    assert (by_name.person_index, by_name.class_name) == (by_index.person_index, by_index.class_name) == (1, "walker")
    cyclist = open_detector(tmp / "walker.onnx", detector_class="Cyclist")
    assert cyclist.info.class_index == 0
    for img in _images(SQUARE_FRAMES):
        by_name.conf = by_index.conf = _pick_conf(by_name, img)
        _assert_same(by_name.detect(img), by_index.detect(img), min_boxes=2)
    rect = open_detector(tmp / "walker_128x160.onnx", detector_class="walker")
    assert rect.info.input_hw_px == (128, IMGSZ)
    with pytest.raises(WeightsError, match=r"walker\.onnx: not a person detector .*'cyclist'.*'walker'"):
        open_detector(tmp / "walker.onnx")
    with pytest.raises(WeightsError, match=r"walker\.onnx: no class index 5; .* allowed indices \[0, 1\]"):
        open_detector(tmp / "walker.onnx", detector_class=5)
    single = open_detector(tmp / "pedestrian.onnx")
    assert single.info.class_name == "pedestrian" and single.info.class_index == 0


# --- refusals ----------------------------------------------------------------------------------------------

def _one_line_error(path, pattern):
    with pytest.raises(WeightsError, match=pattern) as e:
        open_detector(path)
    msg = str(e.value)
    assert "\n" not in msg and str(Path(path).name) in msg, msg
    with pytest.raises(WeightsError):
        sniff_family(path)
    return msg


def test_missing_empty_and_corrupt_files(tmp_path, repo_files):
    _one_line_error(tmp_path / "nope.pt", "does not exist")
    (tmp_path / "empty.onnx").write_bytes(b"")
    _one_line_error(tmp_path / "empty.onnx", "is empty")
    (tmp_path / "random.pt").write_bytes(np.random.default_rng(0).integers(0, 256, 4096, np.uint8).tobytes())
    _one_line_error(tmp_path / "random.pt", "corrupt or not a weights file|not a PyTorch checkpoint")
    (tmp_path / "random.onnx").write_bytes(b"\x08\x07" + bytes(range(256)) * 8)
    _one_line_error(tmp_path / "random.onnx", "corrupt or not a weights file .*readable ONNX model")
    data = Path(repo_files["coco_pt"]).read_bytes()
    (tmp_path / "truncated.pt").write_bytes(data[: len(data) // 2])
    _one_line_error(tmp_path / "truncated.pt", "damaged or truncated")
    onnx = Path(repo_files["coco_onnx"]).read_bytes()
    (tmp_path / "truncated.onnx").write_bytes(onnx[: len(onnx) // 2])
    _one_line_error(tmp_path / "truncated.onnx", "corrupt or not a weights file")


def test_wrong_families_are_refused(tmp_path):
    sd = tmp_path / "state_dict.pt"
    torch.save(torch.nn.Conv2d(3, 8, 3).state_dict(), str(sd))
    _one_line_error(sd, r"a bare state_dict .*expected a YOLO detector")
    _one_line_error(REPO / "assets/weights/ssdlite_mobilenet_v2_coco.onnx",
                    r"the COCO SSDLite-MobileNetV2 .*use --detector coco-ssdlite")
    whole = tmp_path / "module.pt"
    torch.save({"model": torch.nn.Sequential(torch.nn.Conv2d(3, 8, 3))}, str(whole))
    _one_line_error(whole, r"a PyTorch file of another family \(pickles only torch\.nn layers\)")
    script = tmp_path / "script.pt"
    torch.jit.save(torch.jit.script(torch.nn.Conv2d(3, 8, 3)), str(script))
    _one_line_error(script, "a TorchScript archive")


def _ckpt_with(tmp_path, module, name, fname):
    """A checkpoint that pickles ``module.name`` (a stand-in class registered only while saving)."""
    import types

    cls = type(name, (torch.nn.Module,), {"__module__": module})
    mods = {}
    parts = module.split(".")
    for k in range(1, len(parts) + 1):
        mods[".".join(parts[:k])] = types.ModuleType(".".join(parts[:k]))
    setattr(mods[module], name, cls)
    saved = {n: sys.modules.get(n) for n in mods}
    sys.modules.update(mods)
    try:
        torch.save({"model": cls(), "epoch": -1}, str(tmp_path / fname))
    finally:
        for n, m in saved.items():
            if m is None:
                sys.modules.pop(n, None)
            else:
                sys.modules[n] = m
    return tmp_path / fname


def test_other_tasks_and_blocks_are_refused(tmp_path):
    _one_line_error(_ckpt_with(tmp_path, "models.yolo", "SegmentationModel", "seg.pt"),
                    r"a YOLOv5-repository segmentation checkpoint \(models\.yolo\.SegmentationModel\)")
    _one_line_error(_ckpt_with(tmp_path, "models.common", "SPPCSPC", "v7.pt"),
                    r"unsupported block models\.common\.SPPCSPC \(supported: Conv, DWConv, Bottleneck, C3, SPPF")
    _one_line_error(_ckpt_with(tmp_path, "ultralytics.nn.tasks", "SegmentationModel", "useg.pt"),
                    r"an ultralytics 'segment' model, not a detection model")
    _one_line_error(_ckpt_with(tmp_path, "ultralytics.nn.tasks", "PoseModel", "pose.pt"), r"'pose' model")
    _one_line_error(_ckpt_with(tmp_path, "__main__", "Net", "net.pt"), r"another family \(pickles __main__\.Net\)")


def test_the_restricted_unpickler_refuses_foreign_globals(tmp_path):
    """A repository checkpoint that also pickles something else: the loader refuses it, nothing is called."""
    from perception.detection.yolov5_repo import load_checkpoint

    class Evil:
        def __reduce__(self):
            return (os.system, ("echo pwned",))

    p = tmp_path / "evil.pt"
    coco = fx.build(1, names=["person"], obj_bias=-2.0)
    fx.save_release(coco, p, extra={"hook": Evil()})
    with pytest.raises(WeightsError, match=r"evil\.pt: refusing to unpickle posix\.system"):
        sniff_family(p)
    with pytest.raises(WeightsError, match=r"refusing to unpickle posix\.system"):
        load_checkpoint(p)
    assert zipfile.is_zipfile(p)


def test_onnx_wrong_layouts_are_refused(tmp_path):
    import warnings

    class Flat(torch.nn.Module):
        def forward(self, x):
            return x.mean(dim=(2, 3))  # [1, 3]

    class Grey(torch.nn.Module):
        def forward(self, x):
            return x.mean(dim=1, keepdim=True).flatten(2)  # [1, 1, H·W]: 1 channel, no layout

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(Flat(), (torch.zeros(1, 3, 64, 64),), str(tmp_path / "flat.onnx"), dynamo=False)
        torch.onnx.export(Grey(), (torch.zeros(1, 3, 32, 32),), str(tmp_path / "grey.onnx"), dynamo=False)
        torch.onnx.export(Flat(), (torch.zeros(1, 1, 64, 64),), str(tmp_path / "mono.onnx"), dynamo=False)
    _one_line_error(tmp_path / "flat.onnx", r"not a YOLO detector's layout — first output has 2 dims")
    _one_line_error(tmp_path / "grey.onnx", r"not a YOLO detector's layout — .*ultralytics layout needs at least 5")
    _one_line_error(tmp_path / "mono.onnx", r"not a YOLO detector's layout .*expected one float image input")


def test_backend_choice(repo_files):
    with pytest.raises(ValueError, match=r"backend='ultralytics': a 'yolov5-repo' file runs on \['auto', 'torch'\]"):
        open_detector(repo_files["coco_pt"], backend="ultralytics")
    with pytest.raises(ValueError, match=r"backend='torch': a 'onnx-yolov5' file runs on"):
        open_detector(repo_files["coco_onnx"], backend="torch")
    with pytest.raises(ValueError, match="backend='tensorrt'"):
        open_detector(repo_files["coco_onnx"], backend="tensorrt")
    assert open_detector(repo_files["coco_pt"], backend="torch").info.family == "yolov5-repo"
