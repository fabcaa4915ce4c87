"""2023-protocol files (``Overlap``, ``Scenario_ID`` ``CPNA-25``) beside the 2026 ones (``ImpactLocation``)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from twin.cli import main
from twin.scenarios.ncap.errors import ScenarioError
from twin.scenarios.ncap.protocol import (EURO_NCAP_2023, EURO_NCAP_2026, not_graded, protocol_of,
                                          base_test, scenario_id_location)
from twin.scenarios.ncap.report import build_html, grade_and_report
from twin.scenarios.ncap.runner import make_plan, run_concrete, verdict_of
from twin.scenarios.ncap.verdicts import verdict
from twin.scenarios.ncap.xosc import load_scenario

from .test_reader import BASE

DATA = Path(__file__).resolve().parent / "data" / "AEB_VRU_2023"
CPNA_2023 = DATA / "NCAP_AEB_VRU_CPNA_2023.xosc"
CBLA_2023 = DATA / "NCAP_AEB_VRU_CBLA_2023.xosc"
WIDTH_M = 1.864


def test_scenario_id_naming():
    assert scenario_id_location("CPNA-25") == 25.0 and scenario_id_location("CPLA-50") == 50.0
    assert scenario_id_location("CPRA/Cm-50") == 50.0
    for plain in ("CPNA", "CPLA_FCW", "", None, 25):
        assert scenario_id_location(plain) is None
    assert base_test("CPNA-25") == "CPNA" and base_test("cpfa-50") == "CPFA" and base_test("CPNCO") == "CPNCO"


@pytest.mark.parametrize("file, params", [
    ("CPNA.xosc", {}), ("CPNCO.xosc", {}),
    ("CBLA.xosc", {"Target_catalogName": "Pedestrians", "Target_catalogEntry": "NCAP_Adult"})])
def test_vendored_2026_files_are_2026(file, params):
    sc = load_scenario(BASE / file, params)
    assert (sc.protocol, sc.protocol_evidence) == (EURO_NCAP_2026, "FileHeader description")
    assert (sc.impact_location_pct, sc.impact_location_source) == (50.0, "ImpactLocation")


@pytest.mark.parametrize("file, sid", [(CPNA_2023, "CPNA-25"), (CBLA_2023, "CPLA-25")])
def test_2023_files_read_overlap_and_scenario_id(file, sid):
    sc = load_scenario(file)
    assert (sc.protocol, sc.protocol_evidence) == (EURO_NCAP_2023, "FileHeader description")
    assert sc.scenario_id == sid
    assert (sc.impact_location_pct, sc.impact_location_source) == (25.0, "Overlap+Scenario_ID")
    assert make_plan(sc).impact_location_pct == 25.0
    other = load_scenario(file, {"Overlap": 75, "Scenario_ID": sid[:-2] + "75"})
    assert other.impact_location_pct == 75.0


def test_protocol_from_the_parameter_naming_without_header(tmp_path):
    """A copy without the header's and story's markers still reads as 2023 by its Overlap parameter."""
    text = CPNA_2023.read_text().replace("NCAP 2023 AEB VRU", "pedestrian").replace(
        "NCAP_AEB_VRU_CPNA_2023", "Story").replace("../../../../../../", str(Path(__file__).parents[4]) + "/")
    f = tmp_path / "plain.xosc"
    f.write_text(text)
    sc = load_scenario(f)
    assert (sc.protocol, sc.protocol_evidence) == (EURO_NCAP_2023, "parameter Overlap")


@pytest.mark.parametrize("file, params, shown", [
    (CPNA_2023, {"Scenario_ID": "CPNA-75"}, "Overlap = 25 but Scenario_ID = 'CPNA-75' names 75 %"),
    (CPNA_2023, {"Overlap": 75}, "Overlap = 75 but Scenario_ID = 'CPNA-25' names 25 %"),
    (BASE / "CPNA.xosc", {"Scenario_ID": "CPNA-25"}, "ImpactLocation = 50 but Scenario_ID = 'CPNA-25' names 25 %"),
])
def test_disagreeing_impact_locations_are_refused(file, params, shown):
    with pytest.raises(ScenarioError) as err:
        load_scenario(file, params)
    assert shown in str(err.value) and "\n" not in str(err.value)


def test_disagreement_is_a_one_line_exit_2(tmp_path):
    res = CliRunner().invoke(main, ["scenario", "run", str(CPNA_2023), "--param", "Scenario_ID=CPNA-75",
                                    "--out", str(tmp_path / "r")])
    assert res.exit_code == 2, res.output
    assert "Overlap = 25 but Scenario_ID = 'CPNA-75' names 75 %" in res.output
    assert len(res.output.strip().splitlines()) == 1 and not (tmp_path / "r").exists()


@pytest.mark.parametrize("file, speed", [(CPNA_2023, 40), (CBLA_2023, 40)])
def test_2023_no_aeb_strikes_at_25_pct(file, speed):
    m = run_concrete(file, {"Ego_speed_kph": speed}, aeb=False)
    assert m["collision"] and m["impact_location_pct"] == 25.0
    assert m["actual_impact_location_pct"] == pytest.approx(25.0, abs=1.0), m
    assert abs(m["impact_location_error_m"]) <= 0.02
    assert (m["protocol"], m["impact_location_source"]) == (EURO_NCAP_2023, "Overlap+Scenario_ID")
    v = verdict_of(m)
    assert v["ncap_band"] is None and v["ncap_grid"] is None and "no Euro NCAP grid applies" in v["ncap_note"]
    assert v["protocol"] == EURO_NCAP_2023 and v["fmvss127"]["result"] == "fail"   # contact, 25 % in daylight


def test_2023_aeb_run_verdict(tmp_path):
    m = run_concrete(CPNA_2023, {"Ego_speed_kph": 40}, out=tmp_path / "r")
    v = json.loads((tmp_path / "r" / "verdict.json").read_text())
    assert not m["collision"] and v["scenario_id"] == "CPNA-25" and v["test"] == "CPNA"
    assert v["ncap_band"] is None and v["ncap_grid"] is None and v["ncap_note"]
    assert v["fmvss127"]["result"] == "pass" and v["r152"]["result"] == "not applicable"
    assert json.loads((tmp_path / "r" / "metrics.json").read_text())["protocol"] == EURO_NCAP_2023


def test_2026_run_unchanged():
    """CPNA 40 km/h 25 % with truth perception: the metrics measured before protocols were read, plus the new keys."""
    m = run_concrete(BASE / "CPNA.xosc", {"Ego_speed_kph": 40, "ImpactLocation": 25})
    before = {"scenario_id": "CPNA", "ego_speed_kph": 40.0, "impact_location_pct": 25.0, "collision": False,
              "impact_speed_mps": 0.0, "speed_reduction_kph": 40.0, "nominal_impact_time_s": 5.631018,
              "stop_time_s": 10.899999999999812, "brake_onset_time_s": 4.199999999999955,
              "peak_decel_mps2": 5.958531841581781, "brake_reversals": 6,
              "min_conflict_distance_m": 3.1436392439128706, "pedestrian_start_time_s": 2.6156580000000003,
              "end_reason": "stopped", "sim_time_s": 11.90999999999979}
    for k, value in before.items():
        assert m[k] == (pytest.approx(value, abs=1e-9) if isinstance(value, float) else value), k
    assert (m["protocol"], m["impact_location_source"]) == (EURO_NCAP_2026, "ImpactLocation")
    v = verdict_of(m)
    assert v["ncap_band"] == "green" and v["ncap_grid"].startswith(EURO_NCAP_2026) and v["ncap_note"] is None


ROW = {"scenario_id": "CPNA", "ego_speed_kph": 40.0, "impact_location_pct": 25.0, "lighting": "day",
       "collision": True, "impact_speed_mps": 2.0}


def test_verdict_grid_by_protocol():
    assert verdict(ROW)["ncap_band"] == "orange" and verdict(ROW)["protocol"] == EURO_NCAP_2026
    old_2023 = {**ROW, "scenario_id": "CPNA-25"}            # a row of a sweep made before `protocol` was recorded
    assert protocol_of(old_2023) == EURO_NCAP_2023 and verdict(old_2023)["ncap_band"] is None
    v = verdict({**ROW, "scenario_id": "CPNA-25", "protocol": EURO_NCAP_2023})
    assert v["ncap_band"] is None and v["ncap_note"] and v["fmvss127"]["result"] == "fail"


def test_report_and_calculator_leave_2023_runs_out(tmp_path):
    rows = [ROW, {**ROW, "scenario_id": "CPNA-25", "protocol": EURO_NCAP_2023}]
    assert not_graded(rows) == {EURO_NCAP_2023: 1}
    page = build_html(rows, None)
    assert "1 euro-ncap-2023 run not graded: no Euro NCAP grid applies" in page
    import pandas as pd
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    pd.DataFrame([{**rows[1], "status": "ok"}]).to_parquet(sweep / "results.parquet")
    line = grade_and_report([sweep], tmp_path / "rep")
    assert line.startswith("Euro NCAP calculator not run; false activations:")
    assert "; 0 runs graded (1 euro-ncap-2023 run not graded" in line
    assert (tmp_path / "rep" / "report.html").is_file() and not (tmp_path / "rep" / "grading").exists()
