"""Person detector backends: Box2D, ONNX models built here (both layouts), ultralytics weights, errors.

The ultralytics tests run in a child interpreter so that they do not depend on the import order of this
test process: on this platform importing triton (which ``torchvision.ops`` and so ``ultralytics`` pull in)
after Mesa's EGL driver is loaded crashes the process. ``twin/gl.py`` preloads triton for the twin
(:func:`perception.offline.preload_triton`); the child imports torch's extensions first itself.
"""
import dataclasses
import json
import os
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from perception.detection.detector import (Box2D, OnnxDetector, PersonDetector, UltralyticsDetector, export_onnx,
                                 load_detector, person_index_from_names)
from perception.errors import WeightsError
from perception.detection.yolo_decode import LAYOUT_ULTRALYTICS, LAYOUT_YOLOV5

REPO = Path(__file__).resolve().parents[3]

# Known boxes in network-input pixels (cx, cy, w, h), and the frame they are mapped back to.
# Frame 480×640 into a 256×320 (h×w) input: scale 0.5, resized 240×320, pad_y = 8, pad_x = 0.
FRAME_HW = (480, 640)
A_XYWH, B_XYWH, E_XYWH = (100., 108., 40., 80.), (104., 108., 40., 80.), (250., 100., 30., 60.)
C_XYWH = (200., 200., 40., 40.)  # a car
A_ORIG = [160., 120., 240., 280.]  # ((100-20)/.5, (108-40-8)/.5, (100+20)/.5, (108+40-8)/.5)
E_ORIG = [470., 124., 530., 244.]
N_CAND = 50


def _v5_rows(nc=3, person=0, car=1, n=N_CAND):
    """[N, 5 + nc]: A (0.81), B (0.64, suppressed by A), car C, E (0.49), the rest zeros."""
    out = np.zeros((n, 5 + nc), np.float32)
    for k, (xywh, obj, p, c) in enumerate([(A_XYWH, .9, .9, .05), (B_XYWH, .8, .8, .1), (C_XYWH, .9, .05, .9),
                                           (E_XYWH, .7, .7, .1)]):
        out[k, :4] = xywh
        out[k, 4] = obj
        out[k, 5 + person] = p
        if nc > 1:
            out[k, 5 + car] = c
    return out


def _ultra_cols(nc=3, person=0, car=1, n=N_CAND):
    """[4 + nc, N] with the same final scores as :func:`_v5_rows` (obj folded into the classes)."""
    v5 = _v5_rows(nc, person, car, n)
    return np.concatenate([v5[:, :4], v5[:, 5:] * v5[:, 4:5]], axis=1).T.copy()


def _export_constant_model(path: Path, output: np.ndarray, input_hw=(256, 320), dynamic=False, names=None):
    """An ONNX model (legacy TorchScript exporter) whose output is ``output`` whatever the image."""
    import torch

    class Constant(torch.nn.Module):
        def __init__(self, value):
            super().__init__()
            self.register_buffer("value", torch.from_numpy(value))

        def forward(self, x):
            return self.value + 0.0 * x.mean()  # keeps the image input in the graph

    axes = {"images": {2: "height", 3: "width"}} if dynamic else None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the legacy exporter's deprecation notices
        # dynamo=False: this torch's default (torch.export-based) exporter needs onnxscript, not installed
        torch.onnx.export(Constant(output[None]), (torch.zeros(1, 3, *input_hw),), str(path), dynamo=False,
                          input_names=["images"], output_names=["output0"], dynamic_axes=axes, opset_version=17)
    if names is not None:
        import onnx
        model = onnx.load(str(path))
        prop = model.metadata_props.add()
        prop.key, prop.value = "names", repr(names)
        onnx.save(model, str(path))
    return path


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    d = tmp_path_factory.mktemp("onnx_models")
    names3 = {0: "person", 1: "car", 2: "bus"}
    return {
        "v5": _export_constant_model(d / "v5.onnx", _v5_rows(), names=names3),
        "ultra": _export_constant_model(d / "ultra.onnx", _ultra_cols(), dynamic=True, names=names3),
        "v5_person2": _export_constant_model(d / "v5_p2.onnx", _v5_rows(person=2, car=0),
                                             names={0: "car", 1: "bus", 2: "person"}),
        "no_person": _export_constant_model(d / "no_person.onnx", _ultra_cols(nc=2), names={0: "car", 1: "bus"}),
        "nc2_unnamed": _export_constant_model(d / "nc2.onnx", _ultra_cols(nc=2)),
        "nc1_unnamed": _export_constant_model(d / "nc1.onnx", _v5_rows(nc=1)),
        # N must exceed 4 + nc = 84 here: with no names the smaller axis is taken as the channel axis
        "coco_unnamed": _export_constant_model(d / "coco.onnx", _ultra_cols(nc=80, n=100)),
        "square": _export_constant_model(d / "square.onnx", _v5_rows(), input_hw=(320, 320), names=names3),
    }


def _frame(hw=FRAME_HW, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (*hw, 3), dtype=np.uint8)


def _assert_known(boxes, expected=(A_ORIG, E_ORIG), scores=(0.81, 0.49)):
    assert [type(b) for b in boxes] == [Box2D] * len(expected)
    np.testing.assert_allclose([b.xyxy for b in boxes], expected, atol=1e-3)
    np.testing.assert_allclose([b.score for b in boxes], scores, atol=1e-5)


# --- Box2D -------------------------------------------------------------------------------------------

def test_box2d_helpers():
    a = Box2D(10, 20, 50, 100, 0.9)
    assert a.width_px == 40 and a.height_px == 80 and a.area_px2 == 3200
    np.testing.assert_array_equal(a.xyxy, [10, 20, 50, 100])
    assert a.xyxy.dtype == np.float64
    b = Box2D(30, 20, 70, 100, 0.5)
    assert a.iou(b) == pytest.approx(1600 / 4800)
    assert a.iou(a) == 1.0 and a.iou(Box2D(60, 0, 70, 10, 0.1)) == 0.0
    assert Box2D(5, 5, 5, 5, 0.1).iou(Box2D(5, 5, 5, 5, 0.1)) == 0.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.score = 0.1


@pytest.mark.parametrize("args, needle", [
    ((10, 0, 5, 10, 0.5), "x_max_px=5.0 < x_min_px=10.0"), ((0, 10, 5, 5, 0.5), "y_max_px"),
    ((0, 0, 5, 5, 1.5), r"score=1.5: allowed range \[0, 1\]"), ((0, 0, float("nan"), 5, 0.5), "x_max_px=nan"),
    ((0, 0, 5, 5, True), "score=True"),
])
def test_box2d_rejects_bad_values(args, needle):
    with pytest.raises(ValueError, match=needle):
        Box2D(*args)


def test_box2d_iou_needs_a_box():
    with pytest.raises(TypeError, match="Box2D"):
        Box2D(0, 0, 1, 1, 0.5).iou((0, 0, 1, 1))


# --- OnnxDetector on hand-built models ------------------------------------------------------------------

def test_onnx_yolov5_layout_fixed_shape(models):
    det = load_detector(models["v5"])
    assert isinstance(det, OnnxDetector) and isinstance(det, PersonDetector)
    assert det.layout == LAYOUT_YOLOV5 and det.nc == 3 and det.person_index == 0
    assert det.fixed_shape and det.imgsz == (256, 320) and det.conf == 0.25 and det.iou == 0.45
    assert det.name == "onnxruntime:v5.onnx"
    _assert_known(det.detect(_frame()))


def test_onnx_ultralytics_layout_dynamic_shape(models):
    det = OnnxDetector(models["ultra"], imgsz=320)
    assert det.layout == LAYOUT_ULTRALYTICS and det.nc == 3 and not det.fixed_shape and det.imgsz == 320
    # rect letterbox: 480×640 → 240×320 plus (256 - 240) % 32 = 16 rows → pad_y = 8, as the fixed model
    _assert_known(det.detect(_frame()))
    assert OnnxDetector(models["ultra"]).imgsz == 416  # the default for dynamic models


def test_onnx_person_index_from_names_and_fallbacks(models):
    det = OnnxDetector(models["v5_person2"])
    assert det.person_index == 2 and det.names[2] == "person"
    _assert_known(det.detect(_frame()))
    assert OnnxDetector(models["nc1_unnamed"]).person_index == 0
    coco = OnnxDetector(models["coco_unnamed"])
    assert coco.nc == 80 and coco.person_index == 0 and coco.names is None
    _assert_known(coco.detect(_frame()))
    # an explicit person_index wins: class 1 ("car") of the unnamed two-class model
    car = OnnxDetector(models["nc2_unnamed"], person_index=1)
    _assert_known(car.detect(_frame()), expected=[[360., 344., 440., 424.]], scores=[0.81])


def test_onnx_thresholds_and_image_sizes(models):
    det = OnnxDetector(models["v5"], conf=0.5)
    _assert_known(det.detect(_frame()), expected=[A_ORIG], scores=[0.81])
    det = OnnxDetector(models["v5"], iou=0.9)  # A and B (IoU ≈ 0.82) both stay
    boxes = det.detect(_frame())
    assert [round(b.score, 2) for b in boxes] == [0.81, 0.64, 0.49]
    # a square frame into the square model: only a resize (scale 320/640 = 0.5, no padding)
    det = OnnxDetector(models["square"])
    got = det.detect(_frame((640, 640)))
    np.testing.assert_allclose(got[0].xyxy, [160., 136., 240., 296.], atol=1e-3)
    # boxes are clipped to the frame: a tiny frame, the same input-pixel boxes
    tiny = det.detect(_frame((32, 32)))
    assert all(0 <= b.x_min_px <= b.x_max_px <= 32 and 0 <= b.y_min_px <= b.y_max_px <= 32 for b in tiny)


def test_onnx_detect_rejects_bad_images(models):
    det = OnnxDetector(models["v5"])
    with pytest.raises(ValueError, match="rgb.dtype=float32"):
        det.detect(np.zeros((10, 10, 3), np.float32))
    with pytest.raises(ValueError, match=r"rgb.shape=\(10, 10, 4\)"):
        det.detect(np.zeros((10, 10, 4), np.uint8))
    with pytest.raises(TypeError, match="numpy array"):
        det.detect([[1, 2, 3]])


def test_onnx_argument_errors(models):
    with pytest.raises(ValueError, match=r"fixed input size \(height, width\)=\(256, 320\)"):
        OnnxDetector(models["v5"], imgsz=416)
    assert OnnxDetector(models["v5"], imgsz=(256, 320)).imgsz == (256, 320)
    assert OnnxDetector(models["square"], imgsz=320).imgsz == 320
    with pytest.raises(ValueError, match="multiple of 32"):
        OnnxDetector(models["ultra"], imgsz=400)
    with pytest.raises(ValueError, match=r"conf=2: allowed range \[0, 1\]"):
        OnnxDetector(models["v5"], conf=2)
    with pytest.raises(ValueError, match="iou=-0.1"):
        OnnxDetector(models["v5"], iou=-0.1)
    with pytest.raises(ValueError, match=r"person_index=3: allowed integer range \[0, 2\]"):
        OnnxDetector(models["v5"], person_index=3)
    with pytest.raises(ValueError, match="threads=0"):
        OnnxDetector(models["v5"], threads=0)


# --- errors -----------------------------------------------------------------------------------------------

def test_names_without_person_are_refused(models):
    with pytest.raises(WeightsError, match=r"no_person\.onnx: not a person detector.*'car'.*'bus'"):
        load_detector(models["no_person"])
    with pytest.raises(WeightsError, match=r"nc=2 .*pass person_index"):
        load_detector(models["nc2_unnamed"])
    with pytest.raises(WeightsError, match="no 'person'"):
        person_index_from_names(["car", "bus"], "x.pt")
    assert person_index_from_names({0: "car", 5: " Person "}, "x.pt") == 5


def test_missing_file_and_unknown_suffix(tmp_path):
    for name in ("nope.pt", "nope.onnx"):
        with pytest.raises(WeightsError, match=r"nope\.(pt|onnx): weights file does not exist"):
            load_detector(tmp_path / name)
    (tmp_path / "w.tflite").write_bytes(b"x")
    with pytest.raises(WeightsError, match=r"unknown weights suffix '\.tflite'; allowed \['\.pt', '\.onnx'\]"):
        load_detector(tmp_path / "w.tflite")
    (tmp_path / "empty.onnx").write_bytes(b"")
    with pytest.raises(WeightsError, match="is empty"):
        load_detector(tmp_path / "empty.onnx")
    with pytest.raises(WeightsError, match="unknown weights suffix"):
        load_detector(tmp_path / "w.tflite", backend="onnxruntime")
    (tmp_path / "dir.pt").mkdir()
    with pytest.raises(WeightsError, match="not a regular file"):
        load_detector(tmp_path / "dir.pt")


def _torch_zip(path: Path) -> bytes:
    import torch
    torch.save({"model": torch.zeros(1000)}, str(path))
    return path.read_bytes()


@pytest.mark.parametrize("kind", ["random", "text", "truncated", "zip_without_pickle", "flipped_byte"])
def test_corrupt_pt_is_refused_before_torch_unpickles(tmp_path, kind):
    p = tmp_path / "bad.pt"
    if kind == "random":
        p.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    elif kind == "text":
        p.write_text("this is not a checkpoint\n")
    elif kind == "truncated":
        p.write_bytes(_torch_zip(tmp_path / "ok.pt")[:3000])
    elif kind == "zip_without_pickle":
        import zipfile
        with zipfile.ZipFile(p, "w") as z:
            z.writestr("readme.txt", "hi")
    else:  # one byte of a stored tensor flipped: the CRC check finds it
        data = bytearray(_torch_zip(tmp_path / "ok.pt"))
        i = data.index(b"\x00" * 64) + 10
        data[i] ^= 0xFF
        p.write_bytes(bytes(data))
    with pytest.raises(WeightsError, match=r"bad\.pt: .*(not a PyTorch checkpoint|damaged|truncated)"):
        load_detector(p)
    with pytest.raises(WeightsError, match=r"bad\.pt"):
        export_onnx(p, tmp_path / "out.onnx")


@pytest.mark.parametrize("kind", ["random", "text", "truncated"])
def test_corrupt_onnx_is_refused(tmp_path, models, kind):
    p = tmp_path / "bad.onnx"
    if kind == "random":
        p.write_bytes(np.random.default_rng(1).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    elif kind == "text":
        p.write_text("names: {0: person}\n")
    else:
        p.write_bytes(Path(models["v5"]).read_bytes()[:-200])
    with pytest.raises(WeightsError, match=r"bad\.onnx: "):
        load_detector(p)


def test_onnx_that_is_not_a_detector_is_refused(tmp_path):
    import torch

    class Classifier(torch.nn.Module):
        def forward(self, x):
            return x.mean(dim=(2, 3))  # [1, 3]

    p = tmp_path / "cls.onnx"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(Classifier(), (torch.zeros(1, 3, 64, 64),), str(p), dynamo=False)
    with pytest.raises(WeightsError, match=r"cls\.onnx: first output has shape \[1, 3\]"):
        load_detector(p)
    bad_names = _export_constant_model(tmp_path / "names.onnx", _v5_rows(), names=None)
    import onnx
    m = onnx.load(str(bad_names))
    prop = m.metadata_props.add()
    prop.key, prop.value = "names", "{0: person"  # not a literal
    onnx.save(m, str(bad_names))
    with pytest.raises(WeightsError, match="metadata 'names' is not a Python literal"):
        load_detector(bad_names)
    mismatch = _export_constant_model(tmp_path / "mismatch.onnx", _v5_rows(), names={0: "person"})
    with pytest.raises(WeightsError, match="fits neither layout for nc=1"):
        load_detector(mismatch)


def test_unknown_keyword_and_backend(models, tmp_path):
    with pytest.raises(TypeError, match=r"unknown keyword argument\(s\) \['colour', 'imgs'\]"):
        load_detector(models["v5"], imgs=416, colour="red")
    with pytest.raises(TypeError, match=r"\['person_index'\] for backend 'ultralytics'"):
        load_detector(tmp_path / "missing.pt", person_index=0)  # checked before the file
    with pytest.raises(ValueError, match=r"backend='tensorrt': allowed \['auto', 'ultralytics', 'onnxruntime'\]"):
        load_detector(models["v5"], backend="tensorrt")
    with pytest.raises(TypeError, match="unexpected keyword"):
        OnnxDetector(models["v5"], colour="red")


def test_ultralytics_detector_argument_errors(tmp_path):
    p = tmp_path / "x.pt"
    with pytest.raises(WeightsError, match="does not exist"):
        UltralyticsDetector(p)
    p.write_bytes(b"junk")
    with pytest.raises(ValueError, match="multiple of 32"):
        UltralyticsDetector(p, imgsz=100)
    with pytest.raises(TypeError, match="takes one int"):
        UltralyticsDetector(p, imgsz=(320, 416))
    with pytest.raises(ValueError, match="device"):
        UltralyticsDetector(p, device="")
    with pytest.raises(WeightsError, match="not a PyTorch checkpoint"):
        UltralyticsDetector(p)
    with pytest.raises(ValueError, match="must end in .onnx"):
        export_onnx(p, tmp_path / "out.bin")


# --- ultralytics weights (child interpreter) ----------------------------------------------------------------

CHILD = textwrap.dedent(r'''
    import json, sys
    from pathlib import Path
    from perception.offline import configure_ultralytics, preload_torch_extensions
    preload_torch_extensions()
    configure_ultralytics()
    import numpy as np
    import torch
    from ultralytics import YOLO
    from ultralytics.nn.tasks import DetectionModel
    from perception.detection.detector import OnnxDetector, UltralyticsDetector, export_onnx, load_detector
    from perception.errors import WeightsError
    from perception.detection.yolo_decode import decode, letterbox

    torch.set_num_threads(1)
    tmp = Path(sys.argv[1])
    IMGSZ = 256
    res = {}

    def build(nc, names, path):
        """yolov5n from ultralytics' yaml with random weights that respond to the image."""
        torch.manual_seed(0)
        yolo = YOLO("yolov5n.yaml")  # no download: a yaml
        net = DetectionModel("yolov5n.yaml", nc=nc, verbose=False)
        head = net.model[-1]
        last = {id(seq[-1]) for seq in list(head.cv2) + list(head.cv3)}
        for m in net.modules():  # default init + unit BN stats leave the features ~constant: re-init
            if isinstance(m, torch.nn.Conv2d):
                if id(m) in last:
                    torch.nn.init.normal_(m.weight, std=0.05)
                else:
                    torch.nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
            elif isinstance(m, torch.nn.BatchNorm2d):
                m.reset_running_stats()
                m.momentum = None
        net.train()
        with torch.no_grad():  # calibrate the BN statistics on noise images
            g = torch.Generator().manual_seed(1)
            for _ in range(2):
                net(torch.rand(4, 3, 128, 128, generator=g))
        net.eval()
        net.names, net.args, net.task = names, yolo.model.args, "detect"
        yolo.model = net
        yolo.save(str(path))
        return path

    pt = build(1, {0: "person"}, tmp / "person.pt")
    wrong = build(80, {i: str(i) for i in range(80)}, tmp / "numbers.pt")
    onnx_path = export_onnx(pt, tmp / "out" / "person.onnx", imgsz=IMGSZ)
    res["export_dir_listing"] = sorted(p.name for p in tmp.iterdir())
    res["onnx_exists"] = onnx_path.is_file()

    ul = load_detector(pt, imgsz=IMGSZ)
    ox = load_detector(onnx_path)
    ul_onnx = load_detector(onnx_path, backend="ultralytics", imgsz=IMGSZ)
    res["types"] = [type(ul).__name__, type(ox).__name__, type(ul_onnx).__name__]
    res["names"] = [ul.names, ox.names]
    res["person_index"] = [ul.person_index, ox.person_index]
    res["onnx_layout"], res["onnx_imgsz"] = ox.layout, ox.imgsz

    def pick_conf(det, frame, k=12):
        """A threshold between two well-separated raw scores with about k boxes above it."""
        img, _ = letterbox(frame, det._input_hw, auto=False)
        out = det._run((img.transpose(2, 0, 1)[None] / 255.0).astype(np.float32))
        _, s = decode(out, 0.0, det.person_index, layout=det.layout)
        s = np.sort(s)[::-1]
        for i in range(k, len(s) - 1):
            if s[i] - s[i + 1] > 1e-4 * s[i]:
                return float((s[i] + s[i + 1]) / 2)
        raise RuntimeError("no score gap")

    def compare(a_det, b_det, frame, conf):
        for d in (a_det, b_det):
            d.conf = conf
        a, b = a_det.detect(frame), b_det.detect(frame)
        diff = max((float(np.abs(x.xyxy - y.xyxy).max()) for x, y in zip(a, b)), default=0.0)
        sdiff = max((abs(x.score - y.score) for x, y in zip(a, b)), default=0.0)
        return {"n": [len(a), len(b)], "max_px": diff, "max_score": sdiff, "conf": conf}

    rng = np.random.default_rng(0)
    square = rng.integers(0, 256, (320, 320, 3), dtype=np.uint8)  # same network input for both
    wide = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
    res["pt_vs_onnx_square"] = compare(ul, ox, square, pick_conf(ox, square))
    res["ultralytics_onnx_vs_onnx_wide"] = compare(ul_onnx, ox, wide, pick_conf(ox, wide))
    res["pt_vs_onnx_wide"] = compare(ul, ox, wide, pick_conf(ox, wide))  # rect vs square padding: reported only

    try:
        load_detector(wrong)
        res["wrong_class"] = None
    except WeightsError as e:
        res["wrong_class"] = str(e)
    print("RESULT " + json.dumps(res))
''')


@pytest.fixture(scope="module")
def ultralytics_results(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ultra")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
               YOLO_CONFIG_DIR=str(tmp / "cfg"), OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-c", CHILD, str(tmp)], capture_output=True, text=True, cwd=REPO,
                          env=env, timeout=600, check=False)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, proc.stdout[-3000:] + proc.stderr[-3000:]
    return json.loads(lines[-1][len("RESULT "):])


@pytest.mark.slow
def test_ultralytics_pt_and_exported_onnx_load(ultralytics_results):
    r = ultralytics_results
    assert r["types"] == ["UltralyticsDetector", "OnnxDetector", "UltralyticsDetector"]
    assert r["names"] == [{"0": "person"}, {"0": "person"}]  # (JSON keys)
    assert r["person_index"] == [0, 0]
    assert r["onnx_layout"] == "ultralytics" and r["onnx_imgsz"] == 256
    assert r["onnx_exists"] and r["export_dir_listing"] == ["cfg", "numbers.pt", "out", "person.pt"]


@pytest.mark.slow
def test_ultralytics_and_onnx_backends_agree(ultralytics_results):
    for key in ("pt_vs_onnx_square", "ultralytics_onnx_vs_onnx_wide"):
        c = ultralytics_results[key]
        assert c["n"][0] == c["n"][1] and c["n"][0] >= 3, (key, c)
        assert c["max_px"] < 1.0 and c["max_score"] < 1e-3, (key, c)


@pytest.mark.slow
def test_ultralytics_model_without_person_is_refused(ultralytics_results):
    msg = ultralytics_results["wrong_class"]
    assert msg is not None and "numbers.pt" in msg and "no 'person'" in msg and "80 classes" in msg
