"""Regressions of GitHub issue 13 (items 4, 6, 7): each refusal now comes up front, in one line, exit 2,
with nothing written; the work the command would do is replaced by a trap that fails the test if reached."""
from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from twin.cli import main


def _run(args):
    return CliRunner().invoke(main, args, catch_exceptions=False)


def _refused(res, *names: str) -> str:
    err = res.stderr.strip()
    assert res.exit_code == 2, res.output
    assert err and "\n" not in err and "Traceback" not in res.output, res.output
    for name in names:
        assert name in err, (name, err)
    return err


def _trap(*_, **__):
    raise AssertionError("the command started its work before refusing")


@pytest.fixture
def work(tmp_path, monkeypatch):
    """An empty current folder; the listing of its parent is checked after each refusal."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    return cwd


def _listing(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.fixture
def no_brake_run(monkeypatch):
    import twin.scenarios.outputs as outputs
    monkeypatch.setattr(outputs, "run_and_write", _trap)


def test_brake_into_proc_is_refused_before_the_run(work, no_brake_run):
    _refused(_run(["brake", "--no-plots", "--max-time", "1", "--out", "/proc/x"]), "--out", "/proc/x")


def test_train_detector_into_proc_is_refused_before_training(work, monkeypatch):
    monkeypatch.setattr(main.commands["train-detector"], "callback", _trap)    # refused while parsing
    _refused(_run(["train-detector", "--out", "/proc/x.pt"]), "--out", "/proc/x.pt")
    monkeypatch.setattr(main.commands["train-box3d"], "callback", _trap)
    _refused(_run(["train-box3d", "--out", "/proc/x.pt"]), "--out")


def test_train_detector_report_beside_the_weights_is_checked_too(work, monkeypatch):
    import twin.cli.perception as perception_cli
    monkeypatch.setattr(perception_cli, "_dataset", _trap)
    (work / "w.train.json").mkdir()
    _refused(_run(["train-detector", "--out", "w.pt"]), "--out", "w.train.json")


@pytest.mark.parametrize("cmd, out", [(["brake"], "."), (["lane"], ".."), (["lateral-analysis"], "."),
                                      (["render", "--scene", "curve"], "..")])
def test_current_folder_and_its_parents_are_refused_and_no_partial_is_left(work, cmd, out):
    before = _listing(work.parent)
    _refused(_run([*cmd, "--out", out]), "--out")
    assert _listing(work.parent) == before, "a hidden .partial folder or anything else was left"


def test_an_unrelated_folder_is_never_replaced(work, no_brake_run):
    (work / "photos").mkdir()
    (work / "photos" / "holiday.jpg").write_bytes(b"jpg")
    _refused(_run(["brake", "--out", "photos"]), "--out", "not a previous run")
    assert (work / "photos" / "holiday.jpg").read_bytes() == b"jpg"


def test_a_previous_run_may_be_replaced(work, monkeypatch):
    import twin.scenarios.outputs as outputs
    calls = []

    def fake(cfg, out, **kw):
        calls.append(out)
        return {"final_gap_m": 5.0, "collision": False, "peak_decel_mps2": 6.0, "real_time_factor": 10.0}

    monkeypatch.setattr(outputs, "run_and_write", fake)
    (work / "old").mkdir()
    (work / "old" / ".twin-run").write_text("{}")
    (work / "old" / "metrics.json").write_text("{}")
    res = _run(["brake", "--out", "old"])
    assert res.exit_code == 0 and calls == [Path("old")], res.output


def test_eval_perception_needs_a_frame_per_range(work, monkeypatch):
    import twin.scenarios.perception_eval as pe
    monkeypatch.setattr(pe, "run_perception_eval", _trap)
    err = _refused(_run(["eval-perception", "--seconds-per-range", "0.1", "--fps", "1", "--out", "e"]),
                   "--seconds-per-range", "--fps")
    assert "one frame" in err and not (work / "e").exists()


@pytest.mark.parametrize("args", [["--n", "2"], ["--n", "1", "--val-fraction", "0.99"], ["--n", "3", "--val-fraction",
                                                                                           "0.1"]])
def test_dataset_needs_an_image_in_each_split(work, monkeypatch, args):
    import twin.scenarios.dataset as ds
    monkeypatch.setattr(ds, "generate_dataset", _trap)
    err = _refused(_run(["dataset", *args, "--out", "d"]), "--n", "--val-fraction")
    assert "each split" in err and _listing(work) == []


def test_dataset_with_both_splits_is_accepted(work, monkeypatch):
    import twin.scenarios.dataset as ds
    seen = []
    monkeypatch.setattr(ds, "generate_dataset", lambda cfg, out, progress: seen.append(cfg) or
                        {"train": cfg.n_train_images, "val": cfg.n_val_images, "yolo_boxes": 0, "empty_frames": 0})
    res = _run(["dataset", "--n", "10", "--out", "d"])
    assert res.exit_code == 0 and (seen[0].n_train_images, seen[0].n_val_images) == (9, 1), res.output


def _fake_dataset(root: Path, val_images: bool, val_folder: bool = True) -> Path:
    for split in ("train", "val"):
        if split == "val" and not val_folder:
            continue
        for sub in ("images", "labels", "labels3d"):
            (root / sub / split).mkdir(parents=True)
    (root / "images" / "train" / "000000.png").write_bytes(b"png")
    (root / "labels3d" / "train" / "000000.json").write_text("{}")
    if val_images:
        (root / "images" / "val" / "000001.png").write_bytes(b"png")
    (root / "data.yaml").write_text("# written by twin dataset\npath: .\ntrain: images/train\nval: images/val\n"
                                    "names:\n  0: person\n")
    return root


@pytest.mark.parametrize("val_folder", [True, False])
@pytest.mark.parametrize("command", ["train-detector", "train-box3d"])
def test_training_on_a_dataset_without_val_images_is_refused_in_one_line(tmp_path, work, monkeypatch, command,
                                                                         val_folder):
    monkeypatch.setattr(main.commands[command], "callback", _trap)
    data = _fake_dataset(tmp_path / "ds", val_images=False, val_folder=val_folder)
    err = _refused(_run([command, "--out", "w.pt", "--data", str(data)]), "--data")
    assert "val split" in err


@pytest.mark.parametrize("cmd", [["brake"], ["lane"], ["hil", "--mode", "mirror", "--dry-run"]])
def test_radius_below_20_m_is_refused_on_any_road(work, cmd):
    for radius in ("10", "-19.5", "0"):
        _refused(_run([*cmd, "--radius", radius, "--out", "o"]), "--radius", "20 ≤ |x| ≤ 5000 m")


def test_a_curve_too_tight_for_the_run_names_radius_before_the_run(work, monkeypatch):
    import twin.scenarios.lane_outputs as lo
    monkeypatch.setattr(lo, "run_and_write_lane", _trap)
    err = _refused(_run(["lane", "--road", "curved", "--radius", "60", "--out", "o"]), "--radius", "330")
    assert "radius_m" not in err and "length_m" not in err


@pytest.fixture
def no_render(monkeypatch):
    import twin.scenarios.render_scenes as rs
    monkeypatch.setattr(rs, "render_script", _trap)


def test_render_shorter_than_one_frame_is_refused(work, no_render):
    _refused(_run(["render", "--scene", "crossing", "--duration", "0.01", "--out", "r"]), "--duration", "--fps")
    _refused(_run(["render", "--scene", "crossing", "--duration", "0.5", "--fps", "1", "--out", "r"]), "--duration")


@pytest.mark.parametrize("option, value", [("--width", "17"), ("--height", "361")])
def test_odd_video_sizes_are_refused(work, no_render, option, value):
    err = _refused(_run(["render", "--scene", "crossing", option, value, "--out", "r"]), option, "even")
    assert value in err


def test_odd_sizes_are_fine_without_a_video(work, monkeypatch):
    import twin.scenarios.render_scenes as rs
    seen = []
    monkeypatch.setattr(rs, "render_script", lambda name, options, out, video, progress:
                        seen.append((options.camera.width_px, video)) or {"frames": 1, "visible_pedestrian_labels": 0})
    res = _run(["render", "--scene", "crossing", "--width", "17", "--no-video", "--out", "r"])
    assert res.exit_code == 0 and seen == [(17, False)], res.output


def test_hil_names_the_option_not_the_config_field(work):
    err = _refused(_run(["hil", "--mode", "mirror", "--dry-run", "--stop-distance", "40"]), "--stop-distance",
                   "--pedestrian-distance")
    assert "stop_distance_m" not in err and "0 ≤ x < 30 m" in err


@pytest.mark.parametrize("no_video", [True, False])
def test_camera_run_lists_only_the_files_it_wrote(work, monkeypatch, no_video):
    import twin.cli.brake as brake_cli
    import twin.scenarios.outputs as outputs
    monkeypatch.setattr(brake_cli, "camera_models", lambda o=None: (None, None))

    def fake(cfg, out, plots, video, models, pipelined=None):
        out.mkdir()
        names = ["metrics.json", "trace.csv", "perception.csv", "timing.json"] + (["video.mp4"] if video else [])
        for n in names:
            (out / n).write_text("x")
        return {"final_gap_m": 5.0, "collision": False, "peak_decel_mps2": 6.0, "real_time_factor": 1.0,
                "brake_reversals": 0, "perception": {"frames": 3, "detection_rate": 1.0, "tracker": True}}

    monkeypatch.setattr(outputs, "run_and_write", fake)
    res = _run(["brake", "--perception", "camera", "--no-plots", *(["--no-video"] if no_video else []), "--out", "c"])
    assert res.exit_code == 0, res.output
    listed = res.stdout.strip().splitlines()[-1].split(": ", 1)[1].split(", ")
    assert listed == ["metrics.json", "trace.csv"] + ([] if no_video else ["video.mp4"]) + \
        ["perception.csv", "timing.json"]
