"""Detector training path: a tiny offline run, and refusals of bad datasets/settings."""
import json

import numpy as np
import pytest
from PIL import Image

from perception.training.yolo import DetectorTrainConfig, train_detector


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    from twin.scenarios.dataset import DatasetConfig, generate_dataset
    out = tmp_path_factory.mktemp("ds") / "tiny"
    generate_dataset(DatasetConfig(n=6, seed=3, val_fraction=0.34), out, progress=False)
    return out


@pytest.mark.slow
def test_one_epoch_on_a_few_images_trains_offline_and_loads(tiny_dataset, tmp_path, monkeypatch):
    monkeypatch.setenv("YOLO_OFFLINE", "true")
    out = tmp_path / "w" / "tiny.pt"
    summary = train_detector(tiny_dataset, out, DetectorTrainConfig(epochs=1, imgsz=128, batch=2, workers=0))
    assert out.is_file() and out.stat().st_size > 100_000
    report = json.loads(out.with_suffix(".train.json").read_text())
    assert report["settings"]["epochs"] == 1 and report["dataset"]["n"] == 6
    assert set(summary["val_metrics"]) == {"precision", "recall", "map50", "map50_95"}
    from perception.detection.detector import Box2D, UltralyticsDetector, load_detector
    det = load_detector(out, imgsz=128, conf=1e-4)  # one epoch from scratch: keep its weak boxes
    assert isinstance(det, UltralyticsDetector) and det.names == {0: "person"} and det.person_index == 0
    frame = np.asarray(Image.open(sorted((tiny_dataset / "images" / "train").glob("*.png"))[0]).convert("RGB"))
    h, w = frame.shape[:2]
    boxes = det.detect(frame)
    assert boxes and all(isinstance(b, Box2D) for b in boxes)
    assert all(0 <= b.x_min_px <= b.x_max_px <= w and 0 <= b.y_min_px <= b.y_max_px <= h for b in boxes)
    scores = [b.score for b in boxes]
    assert scores == sorted(scores, reverse=True) and scores[-1] >= 1e-4


def test_refuses_a_folder_without_data_yaml(tmp_path):
    with pytest.raises(FileNotFoundError, match="data.yaml"):
        train_detector(tmp_path, tmp_path / "x.pt", DetectorTrainConfig(epochs=1))


def test_refuses_other_class_names_and_empty_splits(tmp_path):
    ds = tmp_path / "ds"
    (ds / "images" / "train").mkdir(parents=True)
    (ds / "data.yaml").write_text("path: .\ntrain: images/train\nval: images/val\nnames:\n  0: person\n")
    with pytest.raises(ValueError, match="'train' folder"):
        train_detector(ds, tmp_path / "x.pt", DetectorTrainConfig(epochs=1))
    (ds / "data.yaml").write_text("path: .\ntrain: images/train\nval: images/val\nnames:\n  0: car\n")
    with pytest.raises(ValueError, match="person"):
        train_detector(ds, tmp_path / "x.pt", DetectorTrainConfig(epochs=1))


@pytest.mark.parametrize("kw, needle", [({"epochs": 0}, "epochs"), ({"imgsz": 100}, "multiple of 32"),
                                        ({"model": "yolov8n.yaml"}, "model"), ({"fraction": 0.0}, "fraction")])
def test_bad_settings_name_the_field(kw, needle):
    with pytest.raises(ValueError, match=needle):
        DetectorTrainConfig(**kw)
