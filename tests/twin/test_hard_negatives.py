"""Hard negatives for the person detector (twin.scenarios.hard_negatives, twin mine-negatives, twin label-real)."""
import numpy as np
import pytest
from click.testing import CliRunner

from twin.cli import main
from twin.scenarios.hard_negatives import false_scores


def test_a_box_on_a_person_or_half_inside_one_is_not_false():
    persons = [(100, 100, 120, 160)]
    dets = [((100, 100, 121, 161), 0.9),     # the person
            ((105, 105, 118, 130), 0.6),     # a part of the person (inside it)
            ((300, 100, 330, 180), 0.4),     # a parked car
            ((90, 90, 150, 200), 0.3)]       # loose box around the person: IoU < 0.3 and mostly outside
    assert false_scores(dets, persons) == [0.4, 0.3]
    assert false_scores(dets[:1], []) == [0.9]


@pytest.mark.slow
def test_ncap_frames_render_the_parked_cars_with_true_labels_only(tmp_path):
    import json

    from twin.scenarios.hard_negatives import NCAP_LIGHTINGS, ncap_frames
    from twin.sensors.perception import PREVIOUS_DETECTOR, make_detector
    det = make_detector(PREVIOUS_DETECTOR, backend="onnx", conf=0.05)
    r = ncap_frames("assets/ncap/OpenSCENARIO/NCAP/CA-FC_2026/CPNCO.xosc", tmp_path, det, ranges_m=(20.0,),
                    times_s=(0.0, 3.5), lightings=NCAP_LIGHTINGS[:1])
    assert r["frames"] == 2 and set(r["false_by_range"]["day"]) == {"20"}
    imgs = sorted((tmp_path / "images" / "train").glob("*.png"))
    assert [p.stem for p in imgs] == ["cpnco_day_20m_t00", "cpnco_day_20m_t35"]
    rows = [(tmp_path / "labels" / "train" / f"{p.stem}.txt").read_text().split() for p in imgs]
    assert rows[0] == []                        # the child stands hidden behind the parked cars
    assert all(len(r) % 5 == 0 and all(c in ("0", "1") for c in r[::5]) for r in rows)
    json.dumps(r)


@pytest.mark.parametrize("args, name", [
    (["--min-false-score", "0"], "--min-false-score"), (["--data", "nope"], "--data"),
    (["--scenario", "x.txt"], "--scenario"), (["--detector", "missing.pt"], "--detector")])
def test_mine_negatives_refuses_bad_options(tmp_path, args, name):
    from tests.perception.training.test_ssd_training import _tiny_dataset
    data = _tiny_dataset(tmp_path / "ds", n=1)
    base = ["mine-negatives", "--out", str(tmp_path / "o")]
    if "--data" not in args:
        base += ["--data", str(data)]
    res = CliRunner().invoke(main, base + args)
    assert res.exit_code == 2 and name in res.output, res.output
    assert not (tmp_path / "o").exists()


def test_label_real_refuses_a_bad_video_option(tmp_path):
    res = CliRunner().invoke(main, ["label-real", "--out", str(tmp_path / "o"), "--video", str(tmp_path / "v.avi")])
    assert res.exit_code == 2 and "--video" in res.output
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_video_labeller_finds_the_walkers_of_a_training_frame():
    from pathlib import Path

    from perception.training.video_labels import VIDEO_SHA256, VideoLabeller, read_frames
    from perception.model_info import file_sha256
    video = Path("assets/real/vtest.avi")
    assert file_sha256(video) == VIDEO_SHA256
    (i, rgb), = list(read_frames(video, range(100, 101)))
    lab = VideoLabeller("assets/weights/ssdlite_mobilenet_v2_coco.onnx", rgb.shape[:2])
    persons, ignore = lab.label(rgb)
    assert i == 100 and rgb.shape == (576, 768, 3)
    assert len(persons) >= 3 and all(s >= 0.5 for _, s in persons) and all(s < 0.5 for _, s in ignore)
    assert all(b[3] - b[1] >= 12 for b, _ in persons)


def test_eval_negatives_refuses_a_bad_detector_before_rendering(tmp_path):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not onnx")
    res = CliRunner().invoke(main, ["eval-negatives", "--out", str(tmp_path / "o"), "--detector", str(bad)])
    assert res.exit_code == 2 and "--detector" in res.output, res.output
    assert not (tmp_path / "o").exists()
