"""Fine-tuning data and targets of the SSDLite person detector (perception.training.ssd, yolo_data, video_labels)."""
from pathlib import Path

import cv2
import numpy as np
import pytest

from perception.detection import ssd_anchors as A
from perception.training.ssd import SsdTrainConfig, match
from perception.training.video_labels import yolo_lines
from perception.training.yolo_data import read_yolo_boxes

REPO = Path(__file__).resolve().parents[3]


def test_every_person_gets_an_anchor_even_when_small_and_ignore_regions_are_not_background():
    cfg = SsdTrainConfig()
    anc = A.anchors(cfg.crop_hw_px)
    persons = np.array([[100.0, 100.0, 110.0, 130.0], [300.0, 50.0, 400.0, 300.0]])   # 30 px tall, and large
    ignore = np.array([[500.0, 100.0, 540.0, 200.0]])
    label, enc = match(anc, persons, ignore, cfg)
    pos = np.flatnonzero(label == 1)
    assert len(pos) >= 2 * 1 and (label == -1).any()
    dec = A.decode(enc[pos].astype(np.float64), anc[pos])
    for p in persons:   # each person is the decoded target of some positive anchor
        assert np.isclose(dec, p, atol=1e-3).all(1).any()
    cx, cy = anc[:, 0], anc[:, 1]
    inside = (cx >= 500) & (cx <= 540) & (cy >= 100) & (cy <= 200)
    assert (label[inside] != 0).all()
    label0, _ = match(anc, np.zeros((0, 4)), np.zeros((0, 4)), cfg)
    assert (label0 == 0).all()


def test_yolo_rows_round_trip_and_malformed_rows_are_counted(tmp_path):
    lines = yolo_lines([(np.array([10.0, 20.0, 30.0, 80.0]), 0.9)], [(np.array([0.0, 0.0, 5.0, 5.0]), 0.4)], 100, 100)
    f = tmp_path / "a.txt"
    f.write_text("\n".join(lines + ["junk", "0 0.5 0.5 -1 0.2", "7 0.5 0.5 0.1 0.1", "0 nan 0.5 0.1 0.1"]))
    counts = {}
    persons, ignore = read_yolo_boxes(f, 100, 100, counts)
    assert np.allclose(persons, [[10, 20, 30, 80]], atol=1e-3) and np.allclose(ignore, [[0, 0, 5, 5]], atol=1e-3)
    assert counts["malformed"] == 4
    p, i = read_yolo_boxes(tmp_path / "missing.txt", 100, 100)
    assert p.shape == (0, 4) and i.shape == (0, 4)


def _tiny_dataset(root: Path, n: int = 3) -> Path:
    rng = np.random.default_rng(0)
    for split in ("train", "val"):
        (root / "images" / split).mkdir(parents=True)
        (root / "labels" / split).mkdir(parents=True)
        for k in range(n):
            img = rng.integers(0, 255, (360, 640, 3), dtype=np.uint8)
            cv2.rectangle(img, (300, 100), (330, 200), (20, 20, 200), -1)
            cv2.imwrite(str(root / "images" / split / f"{k:06d}.png"), img)
            (root / "labels" / split / f"{k:06d}.txt").write_text("0 0.492188 0.416667 0.046875 0.277778\n")
    (root / "data.yaml").write_text("path: .\ntrain: images/train\nval: images/val\nnames:\n  0: person\n")
    return root


@pytest.mark.slow
def test_train_ssd_writes_a_loadable_detector_and_a_report(tmp_path):
    import json

    from click.testing import CliRunner

    from perception.detection.ssd_person import SsdPersonDetector
    from twin.cli import main
    data = _tiny_dataset(tmp_path / "ds")
    out = tmp_path / "w" / "det.onnx"
    res = CliRunner().invoke(main, ["train-ssd", "--twin-data", str(data), "--out", str(out), "--epochs", "0.7",
                                    "--batch", "2"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    rep = json.loads(out.with_suffix(".train.json").read_text())
    assert rep["iterations"] == 1 and rep["images"] == 3 and np.isfinite(rep["history"][-1]["loss"])
    det = SsdPersonDetector(out, threads=1)
    assert det.info.sha256 == rep["sha256"]
    assert not list(out.parent.glob("*.partial*"))


@pytest.mark.parametrize("args, name", [
    (["--epochs", "0"], "--epochs"), (["--batch", "0"], "--batch"), (["--lr", "2"], "--lr"),
    (["--out", "x.pt"], "--out"), (["--twin-data", "nope"], "--twin-data"), (["--real", "nope"], "--real")])
def test_train_ssd_refuses_bad_options_before_any_work(tmp_path, args, name):
    from click.testing import CliRunner

    from twin.cli import main
    data = _tiny_dataset(tmp_path / "ds", n=1)
    base = {"--twin-data": str(data), "--out": str(tmp_path / "d.onnx")}
    for k in ("--out", "--twin-data"):
        if k in args:
            base.pop(k)
    argv = ["train-ssd"] + [x for kv in base.items() for x in kv] + args
    res = CliRunner().invoke(main, argv)
    assert res.exit_code == 2 and name in res.output, res.output
    assert not (tmp_path / "d.onnx").exists()
