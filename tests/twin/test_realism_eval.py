"""``twin eval-realism``: refusals, the checks block, the contact sheet, an end-to-end run, and whether the
real-photo detector finds the twin's pedestrian in the paper's static scene."""
import csv
import json

import numpy as np
import pytest
from click.testing import CliRunner

from perception.detection.realism import RANGE_BINS_M, eligible, window_score
from twin.cli import main
from twin.scenarios.realism_eval import (DEFAULT_SSDLITE, RealismEvalConfig, TARGETS, check_targets, contact_sheet,
                                         load_realism_detector, pick_worst)


def _run(args):
    return CliRunner().invoke(main, args, catch_exceptions=False)


@pytest.mark.parametrize("args,option,allowed", [
    (["--seeds", "0"], "--seeds", "1 ≤ x ≤ 100"),
    (["--seeds", "2.5"], "--seeds", "integer"),
    (["--dataset-n", "0"], "--dataset-n", "1 ≤ x ≤ 10000"),
    (["--dataset-seed", "-1"], "--dataset-seed", "0 ≤ x"),
    (["--static-fps", "nan"], "--static-fps", "1 ≤ x ≤ 60 Hz"),
    (["--moving-fps", "100"], "--moving-fps", "1 ≤ x ≤ 60 Hz"),
    (["--lighting", "noon"], "--lighting", "day"),
    (["--source", "mall"], "--source", "paper_static"),
    (["--imgsz", "100", "--detector", str(DEFAULT_SSDLITE)], "--imgsz", "multiple of 32"),
    (["--imgsz", "32"], "--imgsz", "64 ≤ x ≤ 1920 px"),
    (["--backend", "onnx"], "--backend", "YOLO"),
    (["--imgsz", "320"], "--imgsz", "YOLO"),
    (["--detector", "no/such/file.onnx"], "--detector", "does not exist"),
    (["--detector", str(DEFAULT_SSDLITE), "--backend", "ultralytics"], "--detector", "onnxruntime"),
    (["--detector", str(DEFAULT_SSDLITE), "--imgsz", "320"], "--detector", "300 px"),
    (["--warp", "1"], "--warp", "No such option"),
])
def test_bad_options_exit_2_name_the_option_and_write_nothing(tmp_path, args, option, allowed):
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["eval-realism", "--out", str(out), *args])
    assert res.exit_code == 2, res.output
    assert option in res.output and allowed in res.output, res.output
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("content,suffix,message", [
    (b"", ".onnx", "empty"),
    (b"garbage" * 50, ".onnx", "cannot load as an ONNX model"),
    (b"garbage" * 50, ".txt", "unknown weights suffix"),
])
def test_unusable_detector_files_exit_2_and_write_nothing(tmp_path, content, suffix, message):
    bad = tmp_path / f"bad{suffix}"
    bad.write_bytes(content)
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["eval-realism", "--out", str(out), "--detector", str(bad)])
    assert res.exit_code == 2, res.output
    assert "--detector" in res.output and message in res.output, res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == [bad.name]


def test_config_refuses_by_field_name():
    for kwargs, field in (({"seeds": ()}, "seeds"), ({"lightings": ("day", "day")}, "lightings"),
                          ({"sources": ("mall",)}, "sources"), ({"dataset_n": 0}, "dataset_n"),
                          ({"static_fps": float("inf")}, "static_fps"), ({"worst_tiles": 0}, "worst_tiles")):
        with pytest.raises(ValueError, match=field):
            RealismEvalConfig(**kwargs)


def test_shipped_detector_loads_with_its_checked_sha256():
    det = load_realism_detector()
    d = det.describe()
    assert d["kind"] == "ssdlite-coco" and d["window_px"] == 300 and d["shipped"]
    assert d["sha256"] == "5eb590e8b1b16f45f6a4c0fbf9065eaca7d796a32719fa0fe29674fd43636d64"


def _block(shares, n=10):
    per = [{"range_m": list(b), "pedestrians": n if s is not None else 0, "share_found": s,
            "median_score": s} for b, s in zip(RANGE_BINS_M, shares)]
    valid = [s for s in shares if s is not None]
    return {"overall": {"pedestrians": n * len(valid), "share_found": float(np.mean(valid)) if valid else None,
                        "median_score": None}, "per_range": per}


def test_checks_follow_the_issue_targets():
    sources = {"paper_static": {"day": _block([1.0, 0.9, 0.95, 1.0, 0.9, None]),
                                "dusk": _block([0.7, 0.8, 0.69, 0.9, 1.0, None]),
                                "night": _block([0.1, 0.0, 0.0, 0.0, 0.0, None])},
               "dataset": {"day": _block([0.9, 0.8, 0.7, 0.9, 0.8, 0.7])}}
    c = check_targets(sources)
    assert c["paper_static_day"]["met"] is True
    assert c["paper_static_dusk"]["met"] is False
    assert [e["met"] for e in c["paper_static_dusk"]["per_range"]] == [True, True, False, True, True]
    assert c["dataset_day"]["met"] is True and c["dataset_day"]["share_found"] == pytest.approx(0.8)
    assert c["night"]["reported_only"] and set(c["night"]["overall"]) == {"paper_static"}
    assert c["all_met"] is False
    # a range without pedestrians fails; a lighting not run is None, and so is all_met
    sources["paper_static"]["day"] = _block([1.0, None, 1.0, 1.0, 1.0, None])
    assert check_targets(sources)["paper_static_day"]["met"] is False
    c = check_targets({"paper_static": {"day": _block([1.0] * 6)}})
    assert c["paper_static_dusk"]["met"] is None and c["dataset_day"]["met"] is None and c["all_met"] is None
    assert TARGETS["paper_static_day_share_found_min"] == 0.9


def test_contact_sheet_grid():
    row = {"score": 0.01, "found": False, "distance_m": 12.3, "lighting": "day", "kind": "adult",
           "source": "paper_static", "seed": 0, "frame": 3}
    item = {"row": row, "resized": np.zeros((300, 300, 3), np.uint8), "label": np.array([100.0, 50.0, 160.0, 250.0])}
    sheet = contact_sheet([item] * 7, columns=6, side_px=200)
    assert sheet.shape == (2 * (200 + 46 + 4) + 4, 6 * (200 + 4) + 4, 3)
    assert sheet[4 + 50, 4 + 67].tolist() == [0, 220, 0]  # the label box's left edge, scaled 2/3
    assert contact_sheet([]).shape[2] == 3


def test_worst_tiles_are_shared_out_over_groups_without_near_copies():
    def item(source, score, seed=0, bin_=1, frame=0):
        return {"row": {"source": source, "score": score, "seed": seed, "bin": bin_, "frame": frame}}
    groups = {("paper_static", "day"): [item("paper_static", 0.0, frame=k) for k in range(4)]  # one situation
              + [item("paper_static", 0.1, bin_=2)],
              ("crossing", "day"): [item("crossing", s, frame=k, bin_=k) for k, s in enumerate((0.01, 0.02, 0.03))],
              ("dataset", "night"): [item("dataset", 0.5, frame=7), item("dataset", 0.6, frame=7)]}
    picked = pick_worst(groups, 5)
    assert [(it["row"]["source"], it["row"]["score"]) for it in picked] == [
        ("paper_static", 0.0), ("crossing", 0.01), ("crossing", 0.02), ("paper_static", 0.1), ("dataset", 0.5)]
    assert len(pick_worst(groups, 100)) == 6


@pytest.mark.slow
def test_end_to_end_tiny_run_writes_results_csv_and_sheet(tmp_path):
    out = tmp_path / "realism"
    res = _run(["eval-realism", "--out", str(out), "--lighting", "day", "--seeds", "1", "--dataset-n", "4",
                "--static-fps", "1", "--moving-fps", "2"])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["realism"], "no temporary folders left behind"
    r = json.loads((out / "results.json").read_text())
    for key in ("detector", "method", "config", "targets", "sources", "checks", "timing_s"):
        assert key in r
    assert r["detector"]["kind"] == "ssdlite-coco" and r["detector"]["sha256"].startswith("5eb590e8")
    assert r["method"]["window_over_box_height"] == 2.2 and r["method"]["iou_min"] == 0.5
    assert r["method"]["found_score_min"] == 0.3 and r["method"]["window_px"] == 300
    assert set(r["sources"]) == {"paper_static", "crossing", "occluded_child", "dataset"}
    for source, by_light in r["sources"].items():
        assert set(by_light) == {"day"}
        entry = by_light["day"]
        assert {"overall", "per_range", "frames", "visible_labels", "eligible"} <= set(entry)
        assert [b["range_m"] for b in entry["per_range"]] == [list(b) for b in RANGE_BINS_M]
        for b in entry["per_range"]:
            assert set(b) == {"range_m", "pedestrians", "share_found", "median_score"}
    assert r["sources"]["paper_static"]["day"]["frames"] == 10
    assert r["sources"]["dataset"]["day"]["frames"] == 4
    assert r["checks"]["paper_static_dusk"]["met"] is None and r["checks"]["all_met"] is None
    with open(out / "per_pedestrian.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and {"source", "lighting", "seed", "frame", "distance_m", "score", "found"} <= set(rows[0])
    assert len(rows) == r["timing_s"]["windows"] == sum(e["day"]["overall"]["pedestrians"]
                                                         for e in r["sources"].values())
    assert (out / "worst_misses.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_a_yolo_detector_goes_through_the_project_backends(tmp_path):
    weights = DEFAULT_SSDLITE.parent / "yolov5n_person.pt"
    out = tmp_path / "realism"
    res = _run(["eval-realism", "--out", str(out), "--lighting", "day", "--seeds", "1", "--source", "paper_static",
                "--static-fps", "1", "--detector", str(weights), "--imgsz", "320"])
    assert res.exit_code == 0, res.output
    r = json.loads((out / "results.json").read_text())
    assert r["detector"]["kind"] == "yolo-ultralytics" and r["detector"]["window_px"] == 320
    assert set(r["sources"]) == {"paper_static"}
    assert r["sources"]["paper_static"]["day"]["overall"]["pedestrians"] == 10


@pytest.mark.slow
def test_real_photo_detector_finds_the_paper_static_pedestrian_in_daylight(tmp_path):
    """The issue's realism bar: a COCO detector (real photographs only) finds the twin's adult at 10–20 m
    in daylight, window method, share found ≥ 0.8 over two appearance seeds."""
    import cv2

    from twin.scenarios.render_scenes import SceneOptions, render_script
    det = load_realism_detector().detector
    scores = []
    for seed in (0, 1):
        folder = tmp_path / f"static_{seed}"
        render_script("paper_static", SceneOptions(fps=2.0, lighting="day", seed=seed), folder, video=False)
        for label_path in sorted((folder / "labels").glob("*.json")):
            rgb = cv2.imread(str(folder / "frames" / f"{label_path.stem}.png"))[:, :, ::-1].copy()
            for obj in json.loads(label_path.read_text())["objects"]:
                if eligible(obj) and 7.5 <= obj["distance_m"] < 22.5:
                    scores.append(window_score(det, rgb, obj["bbox_visible"]).score)
    assert len(scores) >= 20  # 3 ranges × 4–5 frames × 2 seeds
    share = float(np.mean(np.array(scores) >= 0.3))
    assert share >= 0.8, f"found {share:.2f} of the pedestrians at 10–20 m (scores {np.round(scores, 2).tolist()})"
