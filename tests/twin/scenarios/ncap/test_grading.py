"""Grading: the rating calculator fills and scores a synthetic sweep (runs the real calculator, ~10 s each)."""

import openpyxl
import pytest

from twin.scenarios.ncap.grading import grade


def rows(test, lighting, speeds, locations, impact_kph=lambda s: 0.0):
    return [dict(scenario_id=test, ego_speed_kph=s, impact_location_pct=p, lighting=lighting,
                 collision=impact_kph(s) > 0, impact_speed_mps=impact_kph(s) / 3.6)
            for s in speeds for p in locations]


def test_cpna_day_all_avoided(tmp_path):
    g = grade(rows("CPNA", "Sunny", (10, 20, 30, 40, 50, 60), (10, 25, 50, 75, 90)), tmp_path)
    assert g["cells_filled"] == 30
    assert g["verification_points"] == 5  # 3 standard + 2 extended for CPNA day
    # all day cells Green, night unclaimed: full CPNA-day standard (0.5 of the 1.0 CPNA standard),
    # full CPNA extended (0.125), no robustness claimed -> 0.625 of 20 Pedestrian & cyclist points.
    assert g["scenario_scores"]["CPNA"]["Standard"] == [0.5, 1.0]
    assert g["scenario_scores"]["CPNA"]["Extended"] == [0.125, 0.125]
    assert g["scenario_scores"]["CPNA"]["Robustness"][0] == 0.0
    assert g["pedestrian_cyclist_score"] == pytest.approx(0.625)
    assert g["pedestrian_cyclist_max"] == 20.0
    assert g["scenario_scores"]["CPFA"]["Standard"][0] == 0.0
    ws = openpyxl.load_workbook(g["filled_workbook"])["FC - Ped & Cyc pred."]
    assert ws["F74"].value == "Green" and ws["J79"].value == "Green"
    assert ws["F83"].value is None  # CPNA night not run: left as the template has it


def test_cpna_day_bands_lower_the_score(tmp_path):
    # impacts from 40 km/h up: 40 -> 5 (orange), 50 -> 15 (orange), 60 -> 25 (brown)
    sweep = rows("CPNA", "Sunny", (10, 20, 30, 40, 50, 60), (10, 25, 50, 75, 90),
                 impact_kph=lambda s: max(0.0, s - 35.0))
    g = grade(sweep, tmp_path, seed=3)
    ws = openpyxl.load_workbook(g["filled_workbook"])["FC - Ped & Cyc pred."]
    assert [ws[f"H{r}"].value for r in range(74, 80)] == ["Green"] * 3 + ["Orange", "Orange", "Brown"]
    # standard range (75/50/25 %): 18 cells scoring 1, 1, 1, .5, .5, .25 per row -> 4.25/6 of 0.5;
    # the predictions are exact, so verification keeps them whole.
    assert g["scenario_scores"]["CPNA"]["Standard"][0] == pytest.approx(round(0.5 * 4.25 / 6, 3))
    assert g["pedestrian_cyclist_score"] < 0.625
