"""skhadem/3D-BoundingBox checkpoints: loading, refusal, input replication, decoding, ``open_box3d`` dispatch.

No download: the checkpoint is a seeded random init of the repository's layout, built here independently
(torchvision's ``vgg19_bn(weights=None).features`` plus the three heads written out below) and saved once
per module (≈ 185 MB; the tests that need it are ``slow``). The refusal tests use checkpoints whose tensors
are stride-0 views of one zero (right shapes, a few bytes on disk), so they are fast.
"""
import hashlib
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from torch import nn
from torch.nn import functional as F

from controllers.common import wrap_angle
from perception.box3d.estimator import Box3D, Box3DEstimator, solve_box
from perception.box3d.kitti_vgg import (
    CROP_HW_PX,
    PEDESTRIAN_MEAN_DIMS_HWL_M,
    KittiBox3DEstimator,
    KittiVggNet,
    crop_boxes_bgr,
    expected_state_shapes,
    load_3dbbox_checkpoint,
    normalise_bgr_crops,
)
from perception.box3d.loading import open_box3d
from perception.camera_model import PinholeCamera
from perception.errors import WeightsError

SHIPPED = Path(__file__).resolve().parents[3] / "assets" / "weights" / "box3d_person.pt"
ROT_CAR_FROM_CAM = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
CAM = PinholeCamera.from_fovy(640, 360, 43.3, ROT_CAR_FROM_CAM, (0.3, -1.4, 1.226), 1.556)


# ------------------------------------------------------------------ the repository's layout, written out
class RepoLayoutModel(nn.Module):
    """``torch_lib/Model.py``'s ``Model``: VGG19-bn features, then three heads on the 512·7·7 map."""

    def __init__(self, features, bins=2):
        super().__init__()
        self.bins = bins
        self.features = features
        self.orientation = nn.Sequential(
            nn.Linear(512 * 7 * 7, 256), nn.ReLU(True), nn.Dropout(),
            nn.Linear(256, 256), nn.ReLU(True), nn.Dropout(),
            nn.Linear(256, bins * 2))
        self.confidence = nn.Sequential(
            nn.Linear(512 * 7 * 7, 256), nn.ReLU(True), nn.Dropout(),
            nn.Linear(256, 256), nn.ReLU(True), nn.Dropout(),
            nn.Linear(256, bins))
        self.dimension = nn.Sequential(
            nn.Linear(512 * 7 * 7, 512), nn.ReLU(True), nn.Dropout(),
            nn.Linear(512, 512), nn.ReLU(True), nn.Dropout(),
            nn.Linear(512, 3))

    def forward(self, x):
        x = self.features(x).view(-1, 512 * 7 * 7)
        orientation = F.normalize(self.orientation(x).view(-1, self.bins, 2), dim=2)
        return orientation, self.confidence(x), self.dimension(x)


def _repo_model(bins=2):
    from torchvision.models import vgg19_bn
    return RepoLayoutModel(vgg19_bn(weights=None).features, bins)


def repo_input(rgb, box_int):
    """The repository's network input for a frame it read with ``cv2.imread`` (BGR) and an integer box
    ``((x1, y1), (x2, y2))``: inclusive crop, bicubic 224×224, ToTensor, ImageNet Normalize — all in BGR."""
    from torchvision import transforms
    bgr = np.ascontiguousarray(rgb[:, :, ::-1])
    (x1, y1), (x2, y2) = box_int
    crop = cv2.resize(bgr[y1:y2 + 1, x1:x2 + 1], dsize=(224, 224), interpolation=cv2.INTER_CUBIC)
    process = transforms.Compose([transforms.ToTensor(),
                                  transforms.Normalize(mean=[0.485, 0.456, 0.406], std=[0.229, 0.224, 0.225])])
    return process(crop)


def repo_decode(orient, conf, dim):
    """``Run.py``: the most confident bin's atan2(sin, cos) + its centre − π; dims + class average."""
    centres = np.array([0.5, 1.5]) * np.pi                      # generate_bins(2): interval/2 + i·interval
    k = int(np.argmax(conf))
    alpha = math.atan2(orient[k, 1], orient[k, 0]) + centres[k] - math.pi
    mean = np.array([7900.29, 2962.27, 3779.33]) / 4487.0   # class_averages.txt "pedestrian": total / count
    return alpha, dim + mean


# ------------------------------------------------------------------ fast: fake checkpoints with the right shapes
@pytest.fixture(scope="module")
def layout_shapes():
    with torch.device("meta"):
        model = _repo_model(2)
    return {k: (tuple(v.shape), v.dtype) for k, v in model.state_dict().items()}


def _fake_state(shapes):
    """Stride-0 tensors of the given shapes: valid for the checks, a few bytes in the file."""
    return {k: torch.zeros((), dtype=dt).expand(shape) for k, (shape, dt) in shapes.items()}


def _save(path, obj):
    torch.save(obj, path)
    return path


def test_expected_shapes_are_the_repository_layout(layout_shapes):
    got = expected_state_shapes()
    assert list(got) == list(layout_shapes)
    assert got == {k: s for k, (s, _) in layout_shapes.items()}
    assert got["orientation.6.weight"] == (4, 256) and got["confidence.6.weight"] == (2, 256)
    assert got["dimension.0.weight"] == (512, 25088) and got["features.0.weight"] == (64, 3, 3, 3)
    assert sum(math.prod(s) for s in got.values()) == pytest.approx(46.1e6, rel=0.01)


def test_pedestrian_average_is_the_repository_entry():
    assert PEDESTRIAN_MEAN_DIMS_HWL_M == pytest.approx((1.76071, 0.66019, 0.84228), abs=1e-5)


@pytest.mark.parametrize("case", ["missing", "extra", "shape", "bins3", "module_prefix", "not_tensor"])
def test_bad_state_dicts_are_refused(tmp_path, layout_shapes, case):
    state = _fake_state(layout_shapes)
    if case == "missing":
        del state["dimension.6.bias"]
        expect = "missing keys dimension.6.bias"
    elif case == "extra":
        state["features.99.weight"] = torch.zeros(3)
        expect = "unexpected keys features.99.weight"
    elif case == "shape":
        state["orientation.0.weight"] = torch.zeros(()).expand(256, 4096)
        expect = "orientation.0.weight (256, 4096) (expected (256, 25088))"
    elif case == "bins3":
        with torch.device("meta"):
            m3 = _repo_model(3)
        state = _fake_state({k: (tuple(v.shape), v.dtype) for k, v in m3.state_dict().items()})
        expect = "bins=3"
    elif case == "module_prefix":
        state = {"module." + k: v for k, v in state.items()}
        expect = "strip the 'module.' prefix"
    else:
        state["epoch_note"] = "not a tensor"
        expect = "must be tensors"
    path = _save(tmp_path / f"{case}.pkl", {"epoch": 3, "model_state_dict": state, "optimizer_state_dict": {}})
    for load in (load_3dbbox_checkpoint, open_box3d):
        with pytest.raises(WeightsError) as err:
            load(path)
        msg = str(err.value)
        assert "\n" not in msg and str(path) in msg and expect in msg, msg


@pytest.mark.parametrize("case", ["list", "no_state", "state_not_dict", "corrupt", "empty", "absent", "directory"])
def test_bad_files_are_refused(tmp_path, case):
    path = tmp_path / f"{case}.pkl"
    expect = {"list": "expected a dict", "no_state": "no 'model_state_dict'", "state_not_dict": "is a list",
              "corrupt": "not a readable torch file", "empty": "empty file", "absent": "file not found",
              "directory": "not a file"}[case]
    if case == "list":
        _save(path, [torch.zeros(2)])
    elif case == "no_state":
        _save(path, {"epoch": 0, "state_dict": {}})
    elif case == "state_not_dict":
        _save(path, {"model_state_dict": [torch.zeros(2)]})
    elif case == "corrupt":
        _save(path, {"model_state_dict": {"a": torch.zeros(1000)}})
        path.write_bytes(path.read_bytes()[:300] + b"\x00garbage" * 50)
    elif case == "empty":
        path.write_bytes(b"")
    elif case == "directory":
        path.mkdir()
    with pytest.raises(WeightsError) as err:
        load_3dbbox_checkpoint(path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and expect in msg, msg


@pytest.mark.parametrize("obj", [[1, 2], {"state_dict": {}}, "text"])
def test_open_box3d_refuses_neither_format(tmp_path, obj):
    path = _save(tmp_path / "x.pt", obj)
    with pytest.raises(WeightsError, match="neither a project file") as err:
        open_box3d(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_open_box3d_refuses_other_format_tag(tmp_path):
    path = _save(tmp_path / "x.pt", {"format": "mkz-box3d/2", "state_dict": {}})
    with pytest.raises(WeightsError, match="format tag 'mkz-box3d/2'"):
        open_box3d(path)


@pytest.mark.parametrize("case", ["empty", "absent", "corrupt"])
def test_open_box3d_refuses_unreadable_files(tmp_path, case):
    path = tmp_path / "w.pt"
    if case == "empty":
        path.write_bytes(b"")
    elif case == "corrupt":
        path.write_bytes(b"PK\x03\x04 not really a zip" * 10)
    with pytest.raises(WeightsError) as err:
        open_box3d(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_open_box3d_shipped_project_weights():
    est = open_box3d(SHIPPED)
    assert isinstance(est, Box3DEstimator)
    info = est.info
    assert info.role == "box3d" and info.family == "twin-box3d"
    assert info.path == str(SHIPPED.resolve())
    assert info.sha256 == hashlib.sha256(SHIPPED.read_bytes()).hexdigest()
    assert info.input_hw_px == est.crop_hw_px and info.class_name == "person" and info.class_index == -1
    assert Box3DEstimator.load(SHIPPED).info == info                   # the direct loader records the same


def test_crops_replicate_the_repository_input():
    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 256, (CAM.height_px, CAM.width_px, 3), dtype=np.uint8)
    rgb[100:300, 200:260] = (250, 20, 10)                               # red block: tells RGB from BGR
    boxes = np.array([[200.0, 100.0, 259.0, 299.0], [0.0, 40.0, 30.4, 359.0], [600.6, 10.2, 639.0, 80.7]])
    crops = crop_boxes_bgr(rgb, boxes)
    assert crops.shape == (3, *CROP_HW_PX, 3) and crops.dtype == np.uint8
    assert tuple(crops[0, 112, 30]) == (10, 20, 250)                   # BGR, as cv2.imread would give
    ours = normalise_bgr_crops(crops)
    for i, b in enumerate(boxes):
        box_int = ((int(round(b[0])), int(round(b[1]))), (int(round(b[2])), int(round(b[3]))))
        torch.testing.assert_close(ours[i], repo_input(rgb, box_int), atol=1e-6, rtol=1e-6)


def test_alpha_decode_matches_the_repository():
    from perception.box3d.multibin import MultiBin
    rng = np.random.default_rng(0)
    mb = MultiBin(2, 0.1)
    for _ in range(200):
        orient = rng.normal(size=(2, 2))
        orient /= np.linalg.norm(orient, axis=1, keepdims=True)
        conf = rng.normal(size=2)
        repo_alpha, _ = repo_decode(orient, conf, np.zeros(3))
        ours = mb.decode(conf, orient)
        assert -math.pi <= ours < math.pi
        assert wrap_angle(ours - repo_alpha) == pytest.approx(0.0, abs=1e-12)


# ------------------------------------------------------------------ slow: one real (random) checkpoint
@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A seeded random init of the repository's layout (BatchNorm statistics perturbed too), saved once."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(1234)
        model = _repo_model(2)
        for m in model.modules():
            if isinstance(m, nn.BatchNorm2d):
                m.weight.data.uniform_(0.5, 1.5)
                m.bias.data.normal_(0.0, 0.1)
                m.running_mean.normal_(0.0, 0.1)
                m.running_var.uniform_(0.5, 2.0)
                m.num_batches_tracked.fill_(7)
    path = tmp_path_factory.mktemp("kitti_vgg") / "epoch_10.pkl"
    torch.save({"epoch": 0, "model_state_dict": model.state_dict(), "optimizer_state_dict": {}}, path)
    return path


@pytest.fixture(scope="module")
def frame():
    """A synthetic frame with two person-like blocks, their boxes and the boxes as the repository's ints."""
    rng = np.random.default_rng(7)
    rgb = rng.integers(60, 120, (CAM.height_px, CAM.width_px, 3), dtype=np.uint8)
    boxes = np.array([[300.2, 120.6, 341.7, 250.3], [452.0, 150.0, 470.0, 205.0]])
    for (x1, y1, x2, y2), colour in zip(boxes.astype(int), ((200, 40, 40), (30, 180, 60))):
        rgb[y1:y2, x1:x2] = colour
        rgb[y1:y1 + (y2 - y1) // 5, x1 + 5:x2 - 5] = (230, 190, 160)     # a "head"
    ints = [((int(round(b[0])), int(round(b[1]))), (int(round(b[2])), int(round(b[3])))) for b in boxes]
    return rgb, boxes, ints


@pytest.fixture(scope="module")
def reference(checkpoint, frame):
    """The checkpoint loaded into the independent build, and its outputs on the repository's inputs."""
    model = _repo_model(2)
    model.load_state_dict(torch.load(checkpoint, weights_only=True)["model_state_dict"], strict=True)
    model.eval()
    rgb, _, ints = frame
    x = torch.stack([repo_input(rgb, b) for b in ints])
    with torch.no_grad():
        return [t.double().numpy() for t in model(x)]


@pytest.fixture(scope="module")
def estimator(checkpoint):
    return open_box3d(checkpoint)


@pytest.mark.slow
def test_checkpoint_loads_with_outputs_equal_to_the_independent_build(checkpoint, frame, reference, estimator):
    net = load_3dbbox_checkpoint(checkpoint)
    assert isinstance(net, KittiVggNet) and not net.training
    assert list(net.state_dict()) == list(expected_state_shapes())
    assert all(p.dtype == torch.float32 and p.device.type == "cpu" for p in net.parameters())
    rgb, boxes, _ = frame
    with torch.no_grad():
        ours = [t.double().numpy() for t in net(normalise_bgr_crops(crop_boxes_bgr(rgb, boxes)))]
    names = ("orientation", "confidence", "dimension")
    for name, a, b in zip(names, ours, reference):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5, err_msg=name)
    assert ours[0].shape == (2, 2, 2) and ours[1].shape == (2, 2) and ours[2].shape == (2, 3)
    assert np.abs(ours[2]).max() > 1e-3                                # the heads are not trivially zero


@pytest.mark.slow
def test_open_box3d_vgg_checkpoint_info(checkpoint, estimator):
    assert isinstance(estimator, KittiBox3DEstimator)
    info = estimator.info
    assert info.role == "box3d" and info.family == "3d-boundingbox"
    assert info.path == str(checkpoint.resolve())
    assert info.sha256 == hashlib.sha256(checkpoint.read_bytes()).hexdigest()
    assert info.input_hw_px == (224, 224) == estimator.crop_hw_px
    assert info.class_name == "pedestrian" and info.class_index == -1
    assert info.as_dict()["family"] == "3d-boundingbox"


@pytest.mark.slow
def test_estimate_decodes_as_the_repository_and_solves_with_the_project_solver(frame, reference, estimator):
    rgb, boxes, _ = frame
    with pytest.raises(ValueError, match="does not match the camera"):
        estimator.estimate(rgb[:200], boxes, CAM)
    assert estimator.estimate(rgb, np.zeros((0, 4)), CAM) == []
    out = estimator.estimate(rgb, boxes, CAM)
    assert len(out) == 2 and all(isinstance(b, Box3D) for b in out)
    orient, conf, dim = reference
    for i, b in enumerate(out):
        alpha, dims = repo_decode(orient[i], conf[i], dim[i])
        assert wrap_angle(b.alpha_rad - alpha) == pytest.approx(0.0, abs=1e-4)
        np.testing.assert_allclose(b.dims_hwl_m, np.maximum(dims, 0.05), rtol=1e-4, atol=1e-5)
        assert np.all(np.isfinite(b.center_cam_m)) and math.isfinite(b.distance_m) and b.depth_m > 0
        assert math.isfinite(b.residual_px) and 0.5 <= b.bin_confidence <= 1.0
        np.testing.assert_array_equal(b.box_px, boxes[i])
        sol, ry, cut = solve_box(boxes[i], b.dims_hwl_m, b.alpha_rad, CAM)   # the shared path, same answer
        np.testing.assert_allclose(b.center_cam_m, sol.center_cam_m, atol=1e-12)
        assert b.rotation_y_rad == pytest.approx(ry) and b.truncated == cut


def test_non_finite_parameters_are_refused(tmp_path, layout_shapes):
    state = _fake_state(layout_shapes)
    state["dimension.3.weight"] = torch.full((), float("nan")).expand(512, 512)
    path = _save(tmp_path / "nan.pkl", {"model_state_dict": state})
    with pytest.raises(WeightsError, match="non-finite values in dimension.3.weight"):
        load_3dbbox_checkpoint(path)
