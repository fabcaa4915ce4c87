"""The camera pipeline's model options (--detector, --detector-class, --box3d): choice, refusals, sweep identity."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from perception.model_info import ModelInfo
from twin.cli import main
from twin.sensors.models import COCO_SSDLITE, ModelChoice, ModelOptionError, load_models

NCAP = Path(__file__).resolve().parents[2] / "assets" / "ncap"


def _cpna() -> Path:
    return next(NCAP.rglob("CPNA.xosc"))


def test_choice_resolves_paths_and_round_trips(tmp_path):
    c = ModelChoice(str(tmp_path / "w.pt"), "1", None)
    assert c.detector == str((tmp_path / "w.pt").resolve()) and not c.is_default
    assert ModelChoice.from_dict(c.as_dict()) == c
    assert ModelChoice(COCO_SSDLITE).detector == COCO_SSDLITE
    assert ModelChoice().is_default and ModelChoice.from_dict(None).is_default
    with pytest.raises(ValueError, match="unknown keys"):
        ModelChoice.from_dict({"detector": None, "detektor": "x"})


def test_shipped_models_carry_their_records():
    det, b3 = load_models()
    assert isinstance(det.info, ModelInfo) and det.info.family == "ssd-person" and det.info.class_name == "person"
    assert b3.info.family == "twin-box3d" and b3.info.role == "box3d"
    assert load_models()[0] is det          # loaded once per process


def test_shipped_detector_has_no_other_class():
    with pytest.raises(ModelOptionError, match="--detector-class car"):
        load_models(ModelChoice(None, "car"))


@pytest.mark.parametrize("args, needle", [
    (["--detector", "missing.pt"], "--detector"),
    (["--detector", "weights.txt"], "allowed suffixes: .pt, .onnx"),
    (["--box3d", "missing.pt"], "--box3d"),
    (["--detector-class", "-1"], "--detector-class"),
    (["--detector-class", ""], "--detector-class"),
])
def test_brake_refuses_bad_model_options_before_any_work(tmp_path, args, needle):
    (tmp_path / "weights.txt").write_text("x")
    out = tmp_path / "out"
    args = [str(tmp_path / a) if a.endswith((".pt", ".txt")) else a for a in args]
    res = CliRunner().invoke(main, ["brake", "--perception", "camera", *args, "--out", str(out)])
    assert res.exit_code == 2 and needle in res.output, res.output
    assert not out.exists()


@pytest.mark.parametrize("command", [["brake"], ["scenario", "run", "FILE"], ["scenario", "sweep", "VARIATION"]])
def test_model_options_need_the_camera(tmp_path, command):
    variation = next(NCAP.rglob("StandardRange/CPNA.xosc"))
    command = [str(_cpna()) if c == "FILE" else str(variation) if c == "VARIATION" else c for c in command]
    out = tmp_path / "out"
    res = CliRunner().invoke(main, [*command, "--detector", COCO_SSDLITE, "--out", str(out)])
    assert res.exit_code == 2 and "--detector: apply to --perception camera only" in res.output, res.output
    assert not out.exists()


def test_empty_and_corrupt_weights_are_refused_in_one_line(tmp_path):
    empty = tmp_path / "empty.pt"
    empty.write_bytes(b"")
    corrupt = tmp_path / "corrupt.onnx"
    corrupt.write_bytes(b"\x00\x01 definitely not a protobuf" * 10)
    for path, needle in ((empty, "empty"), (corrupt, "corrupt.onnx")):
        out = tmp_path / "out"
        res = CliRunner().invoke(main, ["brake", "--perception", "camera", "--detector", str(path), "--out", str(out)])
        assert res.exit_code == 2, res.output
        line = [ln for ln in res.output.splitlines() if "--detector" in ln and needle in ln]
        assert line, res.output
        assert not out.exists()


def test_sweep_resume_with_other_weights_is_refused(tmp_path, monkeypatch):
    import twin.cli.sweep as cli_sweep

    class Fake:
        def __init__(self, role, sha):
            self.info = ModelInfo(role, f"/w/{role}-{sha}.pt", sha * 8, "ultralytics" if role == "detector"
                                  else "twin-box3d", (256, 416), "person", 0)

    out = tmp_path / "sweep"
    out.mkdir()
    (out / "sweep.json").write_text(json.dumps({"models": {"detector": Fake("detector", "aaaaaaaa").info.as_dict(),
                                                           "box3d": Fake("box3d", "bbbbbbbb").info.as_dict()}}))
    monkeypatch.setattr(cli_sweep, "camera_models", lambda o: (Fake("detector", "cccccccc"), Fake("box3d", "bbbbbbbb")))
    import click
    with pytest.raises(click.UsageError, match="--detector: --out .* holds a sweep run with the detector"):
        cli_sweep._sweep_models({}, out)
    monkeypatch.setattr(cli_sweep, "camera_models", lambda o: (Fake("detector", "aaaaaaaa"), Fake("box3d", "bbbbbbbb")))
    kw, meta = cli_sweep._sweep_models({}, out)
    assert kw is None and meta["models"]["detector"]["sha256"] == "aaaaaaaa" * 8
    kw, _ = cli_sweep._sweep_models({"detector": str(tmp_path / "w.pt")}, out)
    assert kw["detector"] == str((tmp_path / "w.pt").resolve()) and kw["detector_sha256"] == "aaaaaaaa" * 8


@pytest.mark.parametrize("command", [
    ["brake", "--perception", "camera"],
    ["scenario", "run", "CPNA", "--perception", "camera"],
    ["scenario", "sweep", "VARIATION", "--perception", "camera"],
    ["hil", "--mode", "vehicle", "--video", "VIDEO", "--dry-run"],
    ["eval-perception"],
    ["bench", "perception"],
    ["bench", "loop"],
])
def test_every_camera_command_refuses_a_corrupt_detector_before_any_work(tmp_path, command):
    bad = tmp_path / "yolov5s.pt"
    bad.write_bytes(b"PK\x03\x04 truncated zip" * 4)
    (tmp_path / "drive.mp4").write_bytes(b"x")
    fixtures = {"CPNA": str(_cpna()), "VIDEO": str(tmp_path / "drive.mp4"),
                "VARIATION": str(next(NCAP.rglob("StandardRange/CPNA.xosc")))}
    command = [fixtures.get(c, c) for c in command]
    out = tmp_path / ("out.json" if command[0] == "bench" else "out")
    res = CliRunner().invoke(main, [*command, "--detector", str(bad), "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert f"--detector {bad}" in res.output and "yolov5s.pt" in res.output, res.output
    assert not out.exists()
