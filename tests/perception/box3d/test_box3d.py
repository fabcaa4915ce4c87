import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from perception.box3d.estimator import FORMAT_TAG, Box3D, Box3DEstimator
from perception.box3d.net import (
    Box3DNet,
    box3d_loss,
    count_parameters,
    crop_boxes,
    normalise_crops,
)
from perception.training.box3d import train_box3d
from controllers.common import wrap_angle
from perception.camera_model import PinholeCamera, box_corners
from perception.errors import WeightsError
from perception.box3d.multibin import MultiBin

SHIPPED = Path(__file__).resolve().parents[3] / "assets" / "weights" / "box3d_person.pt"
ROT_CAR_FROM_CAM = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _cam(w=640, h=360):
    return PinholeCamera.from_fovy(w, h, 43.3, ROT_CAR_FROM_CAM, (0.3, -1.4, 1.226), 1.556)


def _tight_box(cam, center, dims, ry):
    uv = cam.project(box_corners(center, dims, ry))
    return [float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()), float(uv[:, 1].max())]


def _make_dataset(root: Path, n_train=4, n_val=2, seed=0) -> Path:
    """A tiny labelled data set: coloured 'pedestrian' boxes on noise, in the twin's layout."""
    rng = np.random.default_rng(seed)
    cam = _cam(160, 96)
    for split, n in (("train", n_train), ("val", n_val)):
        (root / "images" / split).mkdir(parents=True)
        (root / "labels3d" / split).mkdir(parents=True)
        for k in range(n):
            img = rng.integers(0, 255, (96, 160, 3), dtype=np.uint8)
            objects = []
            for i in range(2):
                kind = "child" if i else "adult"
                dims = [1.15, 0.3, 0.71] if kind == "child" else [1.8, 0.5, 0.6]
                z = float(rng.uniform(6.0, 20.0))
                c = np.array([float(rng.uniform(-0.2, 0.2)) * z, 0.6, z])
                ry = float(rng.uniform(-math.pi, math.pi))
                box = _tight_box(cam, c, dims, ry)
                b = [math.floor(box[0]), math.floor(box[1]), math.ceil(box[2]), math.ceil(box[3])]
                colour = rng.integers(0, 255, 3).tolist()
                cv2.rectangle(img, (b[0], b[1]), (b[2] - 1, b[3] - 1), colour, thickness=-1)
                objects.append({"id": i, "class": "person", "kind": kind, "bbox_visible": [float(v) for v in b],
                                "truncation": 0.0, "occlusion": 0.0, "dimensions_hwl_m": dims,
                                "center_cam_m": c.tolist(), "rotation_y_rad": ry,
                                "alpha_rad": wrap_angle(ry - math.atan2(c[0], c[2])),
                                "distance_m": float(np.linalg.norm(c)), "depth_m": z, "in_yolo": True})
            objects.append({**objects[0], "id": 9, "in_yolo": False})
            name = f"{k:06d}"
            cv2.imwrite(str(root / "images" / split / f"{name}.png"), img[:, :, ::-1])
            (root / "labels3d" / split / f"{name}.json").write_text(
                json.dumps({"camera": cam.to_dict(), "objects": objects}))
    return root


# ------------------------------------------------------------------------------------------ network
@pytest.mark.parametrize("crop", [(64, 32), (96, 48)])
def test_parameter_budget(crop):
    n = count_parameters(Box3DNet(2, crop))
    assert 0.3e6 <= n <= 5e6, n


def test_forward_shapes_and_unit_orientation():
    torch.manual_seed(0)
    net = Box3DNet(n_bins=2, crop_hw_px=(64, 32)).eval()
    with torch.no_grad():
        o, c, d = net(torch.randn(5, 3, 64, 32))
    assert o.shape == (5, 2, 2) and c.shape == (5, 2) and d.shape == (5, 3)
    assert torch.allclose(o.norm(dim=2), torch.ones(5, 2), atol=1e-5)
    with pytest.raises(ValueError, match="input"):
        net(torch.randn(1, 3, 32, 32))
    with pytest.raises(ValueError, match="crop_hw_px"):
        Box3DNet(crop_hw_px=(60, 32))


def test_loss_terms():
    mb = MultiBin()
    alpha = np.array([0.3, -2.0, 3.0])
    conf, cs, mask = (torch.from_numpy(a) for a in mb.encode(alpha))
    dres = torch.zeros(3, 3)
    # perfect prediction: orientation term 0, CE small with confident logits
    total, parts = box3d_loss(cs.float(), 20 * conf.float(), dres, cs.float(), conf.float(), mask, dres)
    assert parts["orient"] == pytest.approx(0.0, abs=1e-6) and parts["dims"] == 0.0 and parts["conf"] < 1e-6
    # opposite orientation: 1 − cos = 2 on every covering bin
    total, parts = box3d_loss(-cs.float(), conf.float(), dres, cs.float(), conf.float(), mask, dres + 0.1)
    assert parts["orient"] == pytest.approx(2.0) and parts["dims"] == pytest.approx(0.01)
    assert float(total) == pytest.approx(0.6 * 0.01 + parts["conf"] + 0.4 * 2.0)
    total, _ = box3d_loss(-cs.float(), conf.float(), dres, cs.float(), conf.float(), mask, dres + 0.1,
                          w_dim=4.0, w_orient=1.0)
    assert float(total) == pytest.approx(4.0 * 0.01 + parts["conf"] + 2.0)


def test_crops_and_normalisation():
    rgb = np.zeros((100, 200, 3), np.uint8)
    rgb[20:60, 50:70] = 200
    crops = crop_boxes(rgb, np.array([[50, 20, 70, 60], [-5, -5, 3, 4], [190, 90, 260, 130]]), (64, 32))
    assert crops.shape == (3, 64, 32, 3) and crops.dtype == np.uint8
    assert crops[0].min() == 200
    x = normalise_crops(crops)
    assert x.shape == (3, 3, 64, 32) and x.dtype == torch.float32
    with pytest.raises(ValueError, match="rgb"):
        crop_boxes(rgb.astype(float), np.zeros((1, 4)), (64, 32))


# ------------------------------------------------------------------------------------------ estimator
def test_untrained_estimate_shapes_and_flags():
    est = Box3DEstimator.untrained(seed=0)
    cam = _cam()
    rgb = np.random.default_rng(0).integers(0, 255, (360, 640, 3), dtype=np.uint8)
    boxes = np.array([[300.0, 150.0, 330.0, 240.0], [0.0, 100.0, 25.0, 200.0], [500, 170, 510, 200]])
    out = est.estimate(rgb, boxes, cam)
    assert len(out) == 3 and all(isinstance(b, Box3D) for b in out)
    for b in out:
        assert b.dims_hwl_m.shape == (3,) and b.center_cam_m.shape == (3,) and np.all(b.dims_hwl_m > 0)
        assert -math.pi <= b.alpha_rad < math.pi and -math.pi <= b.rotation_y_rad < math.pi
        assert b.distance_m == pytest.approx(float(np.linalg.norm(b.center_cam_m)))
        assert b.depth_m == pytest.approx(float(b.center_cam_m[2])) and b.depth_m > 0
        assert 0.0 <= b.bin_confidence <= 1.0 and b.residual == b.residual_px
    assert [b.truncated for b in out] == [False, True, False]
    assert est.estimate(rgb, np.zeros((0, 4)), cam) == []
    # the untrained net predicts near-zero residuals: dims ≈ class mean
    assert np.allclose(out[0].dims_hwl_m, est.mean_dims_hwl_m, atol=0.05)


def test_estimate_places_mean_sized_box_consistently():
    """With the dims and yaw the estimator predicts, the solved box re-projects onto the input box."""
    est = Box3DEstimator.untrained(seed=1)
    cam = _cam()
    rgb = np.full((360, 640, 3), 90, np.uint8)
    dims = np.asarray(est.mean_dims_hwl_m)
    box = np.array(_tight_box(cam, np.array([1.5, 0.8, 12.0]), dims, 0.3))
    b3 = est.estimate(rgb, box[None], cam)[0]
    uv = cam.project(box_corners(b3.center_cam_m, tuple(b3.dims_hwl_m), b3.rotation_y_rad))
    reproj = np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])
    assert np.abs(reproj - box).max() < 1.0
    assert 8.0 < b3.distance_m < 18.0


def test_estimate_bad_inputs():
    est = Box3DEstimator.untrained()
    cam = _cam()
    rgb = np.zeros((360, 640, 3), np.uint8)
    with pytest.raises(ValueError, match="rgb"):
        est.estimate(rgb[:, :, 0], np.zeros((1, 4)), cam)
    with pytest.raises(ValueError, match="rgb"):
        est.estimate(np.zeros((100, 100, 3), np.uint8), np.array([[1, 1, 5, 5]]), cam)
    with pytest.raises(ValueError, match="boxes"):
        est.estimate(rgb, np.zeros((2, 3)), cam)
    with pytest.raises(ValueError, match="boxes"):
        est.estimate(rgb, np.array([[10, 10, 5, 20]]), cam)
    with pytest.raises(ValueError, match="mean_dims_hwl_m"):
        Box3DEstimator(Box3DNet(), mean_dims_hwl_m=(1.7, 0.0, 0.5))
    with pytest.raises(ValueError, match="horizontal"):
        Box3DEstimator.untrained(horizontal="both")


def test_save_load_round_trip(tmp_path):
    est = Box3DEstimator.untrained(seed=3, metadata={"note": "test", "arr": np.arange(3)}, horizontal="center")
    p = est.save(tmp_path / "w" / "b.pt")
    back = Box3DEstimator.load(p)
    assert back.mean_dims_hwl_m == est.mean_dims_hwl_m and back.crop_hw_px == est.crop_hw_px
    assert back.metadata == {"note": "test", "arr": [0, 1, 2]} and back.horizontal == "center"
    assert Box3DEstimator.load(p, horizontal="sides").horizontal == "sides"
    crops = np.random.default_rng(0).integers(0, 255, (4, *est.crop_hw_px, 3), dtype=np.uint8)
    for a, b in zip(est.predict_crops(crops), back.predict_crops(crops)):
        assert np.array_equal(a, b)


def test_weights_errors(tmp_path):
    with pytest.raises(WeightsError, match="missing.pt.*not found"):
        Box3DEstimator.load(tmp_path / "missing.pt")
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    with pytest.raises(WeightsError, match="corrupt.pt.*not a readable torch file"):
        Box3DEstimator.load(bad)
    other = tmp_path / "other.pt"
    torch.save({"format": "yolo", "state_dict": {}}, other)
    with pytest.raises(WeightsError, match="other.pt.*format tag 'yolo'"):
        Box3DEstimator.load(other)
    lst = tmp_path / "list.pt"
    torch.save([1, 2, 3], lst)
    with pytest.raises(WeightsError, match="list.pt.*expected a dict"):
        Box3DEstimator.load(lst)
    est = Box3DEstimator.untrained(class_name="car")
    car = est.save(tmp_path / "car.pt")
    with pytest.raises(WeightsError, match="car.pt.*class 'car'"):
        Box3DEstimator.load(car)
    blob = torch.load(car, weights_only=True)
    blob["class_name"] = "person"
    blob["state_dict"] = {"nope": torch.zeros(1)}
    torch.save(blob, tmp_path / "broken.pt")
    with pytest.raises(WeightsError, match="broken.pt.*valid network"):
        Box3DEstimator.load(tmp_path / "broken.pt")
    assert issubclass(WeightsError, ValueError)
    assert FORMAT_TAG == "mkz-box3d/1"


# ------------------------------------------------------------------------------------------ training
def test_tiny_training_run_is_deterministic(tmp_path):
    ds = _make_dataset(tmp_path / "ds")
    kw = {"batch_size": 4, "crop_hw_px": (32, 16), "widths": (4, 8, 8, 16), "fc": 16, "num_threads": 1}
    r1 = train_box3d([ds], tmp_path / "a" / "box3d.pt", epochs=1, seed=5, **kw)
    r2 = train_box3d([ds], tmp_path / "b" / "box3d.pt", epochs=1, seed=5, evaluate=False, **kw)
    assert (tmp_path / "a" / "box3d.train.json").is_file()
    metrics = json.loads((tmp_path / "a" / "box3d.train.json").read_text())
    assert metrics["train"]["n_objects"] == 8                       # in_yolo only
    assert metrics["train"]["mean_dims_hwl_m"] == pytest.approx([1.475, 0.4, 0.655])
    val = r1["val"]
    assert val["n_objects"] == 4 and set(val["dims_mae_m"]) == {"h", "w", "l"}
    assert set(val["orientation_error_deg"]) == {"mean", "median"}
    rng = val["range_error"]["horizontal_sides"]["predicted"]["all"]
    assert rng["n"] == 4 and math.isfinite(rng["rms_pct"]) and math.isfinite(rng["median_abs_pct"])
    a = Box3DEstimator.load(r1["weights_path"])
    b = Box3DEstimator.load(r2["weights_path"])
    assert a.metadata["settings"]["seed"] == 5 and a.crop_hw_px == (32, 16)
    for (ka, va), (kb, vb) in zip(a.net.state_dict().items(), b.net.state_dict().items()):
        assert ka == kb and torch.equal(va, vb)
    r3 = train_box3d([ds], tmp_path / "c" / "box3d.pt", epochs=1, seed=6, evaluate=False, **kw)
    c = Box3DEstimator.load(r3["weights_path"])
    assert not all(torch.equal(va, vc) for va, vc in zip(a.net.state_dict().values(), c.net.state_dict().values()))


def test_training_rejects_bad_settings(tmp_path):
    ds = _make_dataset(tmp_path / "ds", n_train=1, n_val=0)
    with pytest.raises(ValueError, match="epochs"):
        train_box3d([ds], tmp_path / "x.pt", epochs=0)
    with pytest.raises(ValueError, match="jitter_edge_frac"):
        train_box3d([ds], tmp_path / "x.pt", epochs=1, jitter_edge_frac=0.5)
    with pytest.raises(FileNotFoundError, match="labels3d"):
        train_box3d([tmp_path / "nothing"], tmp_path / "x.pt", epochs=1)


# ------------------------------------------------------------------------------------------ shipped weights
@pytest.mark.slow
def test_shipped_weights_load_and_are_sane():
    est = Box3DEstimator.load(SHIPPED)
    assert SHIPPED.stat().st_size < 5e6
    assert count_parameters(est.net) <= 5e6
    meta = est.metadata
    assert meta["format"] == FORMAT_TAG and meta["train"]["n_objects"] > 1000
    h = est.mean_dims_hwl_m[0]
    assert 1.4 < h < 1.8
    # synthetic checks: a plain grey figure on a road-grey frame, at 8 m and 16 m straight ahead
    cam = _cam()
    rgb = np.full((360, 640, 3), 110, np.uint8)
    boxes = []
    for z in (8.0, 16.0):
        box = _tight_box(cam, np.array([0.5, 0.65, z]), (1.75, 0.5, 0.6), 1.0)
        b = [math.floor(box[0]), math.floor(box[1]), math.ceil(box[2]), math.ceil(box[3])]
        cv2.rectangle(rgb, (b[0] + 2, b[1]), (b[2] - 3, b[3] - 1), (40, 60, 150), -1)
        boxes.append(b)
    out = est.estimate(rgb, np.array(boxes, float), cam)
    for b, z in zip(out, (8.0, 16.0)):
        # labels are the body mesh's standing extent now (≈ 1.80 × 0.49 × 0.30 m for an average man)
        assert 0.9 < b.dims_hwl_m[0] < 2.1 and 0.2 < b.dims_hwl_m[1] < 0.7 and 0.15 < b.dims_hwl_m[2] < 0.9
        assert 0.6 * z < b.depth_m < 1.6 * z
        assert not b.truncated and b.residual_px < 5.0
    assert out[1].depth_m > out[0].depth_m


@pytest.mark.slow
def test_shipped_weights_on_rendered_pedestrians(tmp_path):
    """Val-like frames freshly rendered by the twin (another seed than the training set)."""
    from twin.scenarios.dataset import DatasetConfig, generate_dataset

    generate_dataset(DatasetConfig(n=8, seed=123, val_fraction=0.0, lighting_weights=(1.0, 0.0, 0.0),
                                   range_m=(5.0, 22.0)), tmp_path / "ds", progress=False)
    est = Box3DEstimator.load(SHIPPED)
    rel = []
    for f in sorted((tmp_path / "ds" / "labels3d" / "train").glob("*.json")):
        d = json.loads(f.read_text())
        cam = PinholeCamera.from_dict(d["camera"])
        objs = [o for o in d["objects"] if o["in_yolo"] and o["truncation"] < 0.05 and (o["occlusion"] or 0) < 0.1
                and 5.0 <= o["distance_m"] <= 25.0]
        if not objs:
            continue
        rgb = cv2.cvtColor(cv2.imread(str(tmp_path / "ds" / "images" / "train" / (f.stem + ".png"))), cv2.COLOR_BGR2RGB)
        for o, b in zip(objs, est.estimate(rgb, np.array([o["bbox_visible"] for o in objs]), cam)):
            assert 0.9 < b.dims_hwl_m[0] < 2.1
            rel.append(b.distance_m / o["distance_m"] - 1.0)
    assert len(rel) >= 3
    assert np.median(np.abs(rel)) < 0.2
