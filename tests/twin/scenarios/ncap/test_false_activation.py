"""False activations: braking for something other than the test's pedestrian is called out
(``twin/scenarios/false_activation.py``; ``docs/ncap.md``, "False activations")."""
from __future__ import annotations

import csv
import json
import math
import re
import sys

import pytest
from click.testing import CliRunner

from twin.cli import main
from twin.scenarios.false_activation import (DRIVER_HOLD_BRAKE_NM, MIN_VISIBLE_HEIGHT_PX, CameraView,
                                             FalseActivationMonitor, false_activation_verdict)
from twin.scenarios.ncap.report import build_html, false_activation_line
from twin.scenarios.ncap.runner import make_plan, run_concrete, twin_config
from twin.scenarios.ncap.verdicts import verdict
from twin.scenarios.ncap.xosc import load_scenario

from .test_reader import BASE

CPNA = BASE / "CPNA.xosc"
CPNCO = BASE / "CPNCO.xosc"

USER_MODULE = '''
from controllers.dbw import CmdType, DbwCommand, PedalCommand


class BrakeFrom1s:
    """Full brake pedal from 1 s on, whatever it sees (the issue's "new user" controller)."""

    def __init__(self, config):
        self.config = config

    def update(self, measurement, ego_speed_mps, time_s):
        if time_s is not None and time_s >= 1.0:
            return DbwCommand(brake=PedalCommand(CmdType.PEDAL, 0.5))
        return DbwCommand()


def brake_from_1s(config):
    return BrakeFrom1s(config)
'''
SPEC = "fa_user_ctl:brake_from_1s"


@pytest.fixture
def user_controller(tmp_path, monkeypatch):
    (tmp_path / "fa_user_ctl.py").write_text(USER_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield SPEC
    sys.modules.pop("fa_user_ctl", None)


FA_KEYS = ("false_activation", "false_activation_time_s", "false_activation_cause", "false_activation_causes",
           "false_activation_detail", "pedestrian_visible_from_s", "brake_demand_onset_s", "vru")


# ------------------------------------------------------------------------------------------------ runs
def test_brake_at_1s_controller_in_cpna_40_is_flagged_before_visible(user_controller, tmp_path):
    m = run_concrete(CPNA, {"Ego_speed_kph": 40}, controller=user_controller, out=tmp_path / "run")
    # what the issue saw: "avoids" the pedestrian with the full speed reduction …
    assert not m["collision"] and m["speed_reduction_kph"] == pytest.approx(40.0)
    # … by braking at 1 s, before the pedestrian (55 m ahead, < 20 px tall) is visible to the camera
    assert m["brake_demand_onset_s"] == pytest.approx(1.0)
    assert m["false_activation"] is True and m["false_activation_cause"] == "before_visible"
    assert m["false_activation_time_s"] == pytest.approx(1.0)
    assert m["pedestrian_visible_from_s"] is None or m["pedestrian_visible_from_s"] > 1.0
    v = json.loads((tmp_path / "run" / "verdict.json").read_text())
    assert v["false_activation"]["flagged"] is True and v["false_activation"]["cause"] == "before_visible"
    assert v["false_activation"]["time_s"] == pytest.approx(1.0) and "1.00 s" in v["false_activation"]["detail"]
    assert set(v["false_activation"]) >= {"flagged", "time_s", "cause", "causes", "detail"}
    assert "pedestrian_visible_from_s" in v
    # the calculator's input is unchanged: the band is the impact speed's (no contact: green)
    assert v["ncap_band"] == "green" and v["impact_speed_kph"] == 0.0


def test_shipped_controller_truth_cpna_is_not_flagged():
    m = run_concrete(CPNA, {"Ego_speed_kph": 40})
    assert all(k in m for k in FA_KEYS)
    assert m["false_activation"] is False and m["false_activation_cause"] is None
    assert m["false_activation_time_s"] is None
    # the pedestrian is visible (≥ 20 px, 40 m ahead) before the AEB brakes (4.20 s)
    assert 1.5 < m["pedestrian_visible_from_s"] < m["brake_demand_onset_s"] == pytest.approx(m["brake_onset_time_s"])
    assert verdict(m)["false_activation"]["flagged"] is False


def test_shipped_controller_truth_cpnco_waits_for_the_child():
    """The child is hidden behind the parked cars: visible only once out, and the truth AEB brakes after."""
    m = run_concrete(CPNCO, {"Ego_speed_kph": 40})
    assert m["false_activation"] is False
    assert m["pedestrian_visible_from_s"] > 3.5 and m["brake_onset_time_s"] >= m["pedestrian_visible_from_s"]


def test_no_vru_with_brake_at_1s_controller_is_flagged(user_controller):
    m = run_concrete(CPNA, {"Ego_speed_kph": 40}, controller=user_controller, vru=False)
    assert m["vru"] is False and not m["collision"]
    assert m["false_activation"] is True and m["false_activation_cause"] == "no_vru"
    assert m["false_activation_time_s"] == pytest.approx(1.0) and m["pedestrian_visible_from_s"] is None


def test_no_vru_with_the_shipped_controller_is_not_flagged():
    m = run_concrete(CPNA, {"Ego_speed_kph": 40}, vru=False)
    assert m["vru"] is False and m["false_activation"] is False and m["brake_demand_onset_s"] is None
    assert not m["collision"] and m["brake_onset_time_s"] is None


def test_no_vru_scene_has_no_pedestrian():
    plan = make_plan(load_scenario(CPNA, {"Ego_speed_kph": 40}))
    assert len(twin_config(plan).scene.pedestrians) == 1
    assert twin_config(plan, vru=False).scene.pedestrians == ()


# ------------------------------------------------------------------------------------------------ the rules
class _Cmd:
    def __init__(self, pedal):
        from controllers.dbw import CmdType, PedalCommand
        self.brake = PedalCommand(CmdType.PEDAL, pedal) if pedal else PedalCommand()


def test_monitor_rules_without_a_camera():
    assert DRIVER_HOLD_BRAKE_NM == 0.0 and MIN_VISIBLE_HEIGHT_PX == 20.0
    fa = FalseActivationMonitor(view=None)
    fa.control(0.5, _Cmd(0.0))
    assert fa.onset_s is None
    fa.pedestrian(0.8, 30.0, 0.0, 0.0, 0.6, 0.5, 1.8, in_sight=False)     # hidden: not visible yet
    fa.control(0.9, _Cmd(0.3))                                         # brakes now: before visible
    fa.pedestrian(1.2, 30.0, 0.0, 0.0, 0.6, 0.5, 1.8, in_sight=lambda: True)
    r = fa.result()
    assert r["pedestrian_visible_from_s"] == 1.2 and r["brake_demand_onset_s"] == 0.9
    assert r["false_activation"] and r["false_activation_cause"] == "before_visible"
    ok = FalseActivationMonitor(view=None)
    ok.pedestrian(1.0, 30.0, 0.0, 0.0, 0.6, 0.5, 1.8)
    ok.control(1.0, _Cmd(0.3))                                         # at the first visible tick: allowed
    assert not ok.result()["false_activation"]
    nov = FalseActivationMonitor(view=None, vru=False)
    nov.control(3.0, _Cmd(0.3))
    assert nov.result()["false_activation_cause"] == "no_vru"


def test_camera_view_needs_20_px():
    from twin.sim import Twin
    plan = make_plan(load_scenario(CPNA, {"Ego_speed_kph": 40}))
    twin = Twin(twin_config(plan))
    twin.reset(speed_mps=plan.speed_mps)
    view = CameraView(twin)
    eye = view.eye()
    # an adult 1.8 m tall is 20 px tall at f·1.8/20 m from the camera (f ≈ 453 px for the 43.3° rig)
    limit = view.f_px * 1.8 / MIN_VISIBLE_HEIGHT_PX
    assert 38.0 < limit < 43.0
    assert view.in_image(eye[0] + limit - 2.0, eye[1], 0.0, 0.3, 0.5, 1.8)
    assert not view.in_image(eye[0] + limit + 3.0, eye[1], 0.0, 0.3, 0.5, 1.8)
    assert not view.in_image(eye[0] - 5.0, eye[1], 0.0, 0.3, 0.5, 1.8)          # behind the camera
    assert not view.in_image(eye[0] + 10.0, eye[1] + 30.0, 0.0, 0.3, 0.5, 1.8)   # far outside the field of view


def test_verdict_of_old_rows_says_not_recorded():
    fa = false_activation_verdict({"scenario_id": "CPNA"})
    assert fa["false_activation"]["flagged"] is None and "not recorded" in fa["false_activation"]["detail"]
    assert fa["vru"] is True and fa["pedestrian_visible_from_s"] is None


# ------------------------------------------------------------------------------------------------ report
def _row(speed, location, collision=False, fa=False, cause=None, vru=True):
    return dict(scenario_id="CPNCO", ego_speed_kph=speed, impact_location_pct=location, lighting="Sunny",
                collision=collision, impact_speed_mps=5.0 if collision else 0.0, false_activation=fa,
                false_activation_time_s=2.66 if fa else None, false_activation_cause=cause,
                false_activation_causes=cause or "", false_activation_detail="brake demand 300 N·m from 2.66 s",
                pedestrian_visible_from_s=4.0, vru=vru)


def _grid_pixels(text, name):
    import base64
    import io

    import numpy as np
    from PIL import Image
    m = re.search(r'<img usemap="#' + name + r'" alt="[^"]*" src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)
    assert m, name
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(m.group(1)))).convert("RGB"))


def test_report_marks_a_flagged_green_cell():
    rows = [_row(30, 50, fa=True, cause="unmatched_detections"), _row(40, 50), _row(50, 50, collision=True)]
    text = build_html(rows, {"calculator": "c", "calculator_version": "1", "pedestrian_cyclist_score": 1.5,
                             "pedestrian_cyclist_max": 20.0, "tests_claimed": ["CPNCO"], "verification_points": 3})
    # the count beside the score
    score_par = re.search(r"<p>c 1: .*?</p>", text).group(0)
    assert "<b>1.5</b>" in score_par and "false activations: 1 of 3 runs (1 in green cells)" in score_par
    # the flagged cell has a tooltip (image map) naming the cause and time …
    area = re.search(r'<map name="fa-CPNCO-Sunny"><area shape="rect" coords="(\d+),(\d+),(\d+),(\d+)" title="([^"]*)"',
                     text)
    assert area and "unmatched_detections" in area.group(5) and "2.66 s" in area.group(5)
    x0, y0, x1, y1 = map(int, area.groups()[:4])
    # … and is not drawn plain green: hatched, outlined, "FA" (black pixels inside), unlike the plain green one
    px = _grid_pixels(text, "fa-CPNCO-Sunny")
    flagged = px[y0 + 4:y1 - 4, x0 + 4:x1 - 4].reshape(-1, 3)
    dark = (flagged.max(axis=1) < 80).mean()
    plain = px[y0 + 4 + (y1 - y0):y1 - 4 + (y1 - y0), x0 + 4:x1 - 4].reshape(-1, 3)   # the 40 km/h cell below
    assert dark > 0.08 and (plain.max(axis=1) < 80).mean() < dark / 2
    # the false-activation table lists it
    assert "<h2>False activations</h2>" in text and "unmatched_detections" in text.split("<h2>False activations</h2>")[1]


def test_report_counts_no_vru_runs_and_never_grades_them():
    rows = [_row(30, 50, fa=True, cause="no_vru", vru=False), _row(40, 50, vru=False), _row(20, 50)]
    verdicts = [verdict(r) for r in rows]
    assert false_activation_line(verdicts) == ("false activations: 0 of 1 runs (0 in green cells); "
                                               "false activations with no VRU: 1 of 2 runs")
    text = build_html(rows, None)
    assert "false activations with no VRU: 1 of 2 runs" in text and "Not graded" in text
    assert 'usemap="#fa-CPNCO-Sunny"' not in text     # no-VRU runs are not drawn in the grids


# ------------------------------------------------------------------------------------------------ CLI, table
def test_no_vru_with_no_aeb_is_refused():
    for args in (["scenario", "run", str(CPNA), "--no-vru", "--no-aeb", "--out", "x"],
                 ["scenario", "sweep", str(BASE / "Variations/StandardRange/CPNA.xosc"), "--no-vru", "--no-aeb",
                  "--out", "x"]):
        res = CliRunner().invoke(main, args)
        assert res.exit_code == 2 and "--no-vru" in res.output and "--no-aeb" in res.output, res.output


def test_results_csv_has_the_columns(tmp_path, user_controller):
    from twin.scenarios.ncap.sweep import Job, ncap_run, run_sweep
    kw = {"scenario_file": str(CPNA), "controller": user_controller}
    jobs = [Job({"Ego_speed_kph": 40}, kw), Job({"Ego_speed_kph": 40}, {**kw, "vru": False})]
    res = run_sweep(jobs, ncap_run, tmp_path / "sweep", progress=False)
    assert res.n_ok == 2
    with open(res.csv, newline="") as f:
        rows = list(csv.DictReader(f))
    for col in ("false_activation", "false_activation_time_s", "false_activation_cause", "pedestrian_visible_from_s",
                "verdict.false_activation.flagged", "verdict.false_activation.cause"):
        assert col in rows[0], col
    assert [r["false_activation_cause"] for r in rows] == ["before_visible", "no_vru"]
    assert [r["false_activation"] for r in rows] == ["true", "true"]
    assert all(math.isclose(float(r["false_activation_time_s"]), 1.0) for r in rows)


# ------------------------------------------------------------------------------------------------ camera (slow)
@pytest.mark.slow
def test_camera_cpnco_30_day_brakes_for_the_parked_car_and_is_flagged():
    """docs/ncap.md: the previous twin-only YOLOv5n boxes the far parked car as a person and brakes for it before
    the child is visible (CPNCO 30 km/h day, seed 0)."""
    from twin.sensors.perception import PREVIOUS_DETECTOR
    m = run_concrete(CPNCO, {"Ego_speed_kph": 30}, perception="camera", seed=0,
                     models={"detector": str(PREVIOUS_DETECTOR)})
    assert not m["collision"]
    assert m["false_activation"] is True
    assert m["false_activation_cause"] in ("unmatched_detections", "before_visible")
    assert "unmatched_detections" in m["false_activation_causes"].split(";")
    assert m["false_activation_time_s"] < m["pedestrian_visible_from_s"]


@pytest.mark.slow
def test_camera_cpnco_30_day_with_the_shipped_detector_brakes_for_the_child():
    """Issue 21: the shipped SSDLite gives the parked cars no person box; the car brakes after the child is visible."""
    m = run_concrete(CPNCO, {"Ego_speed_kph": 30}, perception="camera", seed=0)
    assert not m["collision"] and m["false_activation"] is False
    assert m["brake_onset_time_s"] > m["pedestrian_visible_from_s"]


def test_twin_brake_metrics_have_the_false_activation(user_controller, tmp_path):
    from twin.scenarios.braking import BrakeScenario
    from twin.scenarios.outputs import run_and_write
    paper = run_and_write(BrakeScenario(), tmp_path / "paper", plots=False)["false_activation"]
    assert paper["flagged"] is False and paper["pedestrian_visible_from_s"] == 0.0
    user = run_and_write(BrakeScenario(controller=user_controller, pedestrian_distance_m=60.0), tmp_path / "user",
                         plots=False)
    fa = json.loads((tmp_path / "user" / "metrics.json").read_text())["false_activation"]
    assert fa == user["false_activation"]
    assert fa["flagged"] is True and fa["cause"] == "before_visible" and fa["time_s"] == pytest.approx(1.0)


def test_attribution_counts_a_partly_hidden_pedestrian_boxed_whole():
    from twin.scenarios.false_activation import matches_truth
    child_visible = [100.0, 60.0, 112.0, 75.0]                    # the head and shoulders past a parked car
    assert matches_truth([98.0, 58.0, 114.0, 100.0], [child_visible])[1]        # boxed whole: IoU 0.27, holds all
    assert not matches_truth([40.0, 50.0, 180.0, 110.0], [child_visible])[1]    # the whole parked car: too large
    assert not matches_truth([300.0, 60.0, 312.0, 75.0], [child_visible])[1]    # elsewhere
    assert not matches_truth([98.0, 58.0, 114.0, 100.0], [])[1]                 # no true box: no match
    iou, ok = matches_truth(child_visible, [child_visible])
    assert ok and iou == 1.0


def test_a_detection_matching_the_truth_proves_the_pedestrian_visible():
    from types import SimpleNamespace
    from twin.scenarios.false_activation import FalseActivationMonitor
    seen = SimpleNamespace(truth_visible_from_s=None, detected_from_s=0.8, judge=lambda stamp: {"unmatched": False})
    mon = FalseActivationMonitor(view=None, vru=True, attribution=seen)
    mon.control(1.0, _Cmd(0.3), conflict_frame_s=0.9)                  # brakes before the 20 px rule would pass
    assert mon.visible_from_s == 0.8 and mon.causes() == []
    unseen = SimpleNamespace(truth_visible_from_s=None, detected_from_s=None, judge=lambda stamp: {"unmatched": False})
    mon = FalseActivationMonitor(view=None, vru=True, attribution=unseen)
    mon.control(1.0, _Cmd(0.3), conflict_frame_s=0.9)
    assert mon.causes() == ["before_visible"]
