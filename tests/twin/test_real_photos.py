"""Real-photo check of a person detector (``twin eval-real-photos``)."""
import json

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from twin.cli import main
from twin.scenarios.real_photos import bundled_photos, folder_photos, score_photo


def test_matching_is_one_to_one_and_counts_false_boxes():
    persons = [(0, 0, 10, 20), (30, 0, 40, 20)]
    dets = [(np.array([0, 0, 10, 19]), 0.9), (np.array([1, 0, 11, 20]), 0.8),   # two on the first person
            (np.array([31, 1, 40, 20]), 0.5), (np.array([60, 0, 70, 20]), 0.7), (np.array([30, 0, 40, 20]), 0.1)]
    r = score_photo(dets, persons, threshold=0.3)
    assert r["found"] == 2 and r["false_boxes"] == 2  # the duplicate and the one on nothing
    assert r["scores"] == [0.9, 0.5]
    assert score_photo([], persons)["found"] == 0


def test_bundled_photos_have_boxes_inside_their_images():
    photos = bundled_photos()
    assert {p.name for p in photos} >= {"bus", "zidane"}  # ultralytics is a dependency
    for p in photos:
        h, w = cv2.imread(str(p.path)).shape[:2]
        for b in p.persons:
            assert 0 <= b[0] < b[2] <= w and 0 <= b[1] < b[3] <= h


def test_user_folder_reader_counts_malformed_lines(tmp_path):
    (tmp_path / "images").mkdir()
    (tmp_path / "labels").mkdir()
    cv2.imwrite(str(tmp_path / "images" / "a.png"), np.zeros((100, 200, 3), np.uint8))
    (tmp_path / "images" / "broken.jpg").write_bytes(b"not an image")
    (tmp_path / "labels" / "a.txt").write_text("0 0.5 0.5 0.2 0.4\n2 0.1 0.1 0.1 0.1\ngarbage\n0 0.5 nan 0.1 0.1\n0 1 1")
    photos, bad = folder_photos(tmp_path)
    assert [p.name for p in photos] == ["a"] and bad == 4
    assert np.allclose(photos[0].persons, [(80.0, 30.0, 120.0, 70.0)])


@pytest.mark.parametrize("args, name", [(["--imgsz", "100"], "--imgsz"), (["--threshold", "0"], "--threshold"),
                                        (["--detector", "nope.pt"], "--detector")])
def test_bad_options_exit_2_and_write_nothing(tmp_path, args, name):
    out = tmp_path / "o"
    res = CliRunner().invoke(main, ["eval-real-photos", "--out", str(out), *args])
    assert res.exit_code == 2 and name in res.output
    assert not out.exists()


@pytest.mark.slow
def test_eval_real_photos_runs_the_shipped_detector(tmp_path):
    out = tmp_path / "rp"
    res = CliRunner().invoke(main, ["eval-real-photos", "--out", str(out)], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    d = json.loads((out / "results.json").read_text())
    assert d["total"]["persons"] >= 6 and {p["photo"] for p in d["photos"]} >= {"bus", "zidane"}
    assert (out / "detections.png").is_file()


def test_canvas_shrinks_the_photo_and_its_boxes_together():
    from twin.scenarios.real_photos import on_canvas
    img = np.zeros((1000, 500, 3), np.uint8)
    canvas, boxes = on_canvas(img, [(100, 200, 300, 1000), (400, 0, 500, 10), (490, 0, 500, 10)], 200)
    assert canvas.shape == (360, 640, 3)
    assert np.allclose(boxes, [(20, 200, 60, 360), (80, 160, 100, 162)])  # the last one is off the edge


def test_video_frame_scoring_skips_duplicates_and_ignore_regions():
    from twin.scenarios.real_photos import score_frame
    persons = [(0, 0, 10, 30), (50, 0, 60, 30)]
    ignore = [(100, 0, 110, 30)]
    dets = [((0, 0, 10, 29), 0.9), ((0, 1, 10, 30), 0.8),          # the first person and a duplicate of it
            ((101, 0, 111, 30), 0.7),                               # on the ignore region
            ((200, 0, 210, 30), 0.6), ((50, 0, 60, 30), 0.2)]       # a false box; the second person too low
    assert score_frame(dets, persons, ignore, 0.5) == {"persons": 2, "found": 1, "false_boxes": 1}
    assert score_frame(dets, persons, ignore, 0.1)["found"] == 2


def test_targets_are_judged_on_whole_photos_and_the_video():
    from twin.scenarios.real_photos import targets
    photos = {"by_size": {"full": {"share_found": 6 / 7, "false_boxes": 2}},
              "photos": [{"size": "full"}] * 3 + [{"size": "canvas_360"}]}
    t = targets(photos, {"recall": 0.79, "false_boxes_per_frame": 0.1})
    assert t["whole_photos_found"]["met"] and t["whole_photos_false_per_photo"]["value"] == pytest.approx(2 / 3)
    assert not t["video_recall"]["met"] and "video_recall" not in targets(photos, None)


def test_video_and_no_video_together_are_refused(tmp_path):
    res = CliRunner().invoke(main, ["eval-real-photos", "--out", str(tmp_path / "o"), "--no-video",
                                    "--video", "assets/real/vtest.avi"])
    assert res.exit_code == 2 and "--no-video" in res.output and not (tmp_path / "o").exists()
