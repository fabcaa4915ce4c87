"""Report: one self-contained HTML file, eight inline grids, the verdict table."""

import base64
import re

from twin.scenarios.ncap.report import grid_locations_pct, write_report

GRADING = {"calculator": "euroncap-rating-2026", "calculator_version": "5.4.9", "pedestrian_cyclist_score": 0.625,
           "pedestrian_cyclist_max": 20.0, "tests_claimed": ["CPNA"], "verification_points": 5,
           "scenario_scores": {"CPNA": {"Standard": [0.5, 1.0]}},
           "test_scores": [{"stage_element": "Frontal Collisions", "stage_subelement": "Pedestrian & cyclist",
                            "score": 0.625, "max": 20.0}]}


def sweep():
    out = []
    for s in (10, 20, 30, 40, 50, 60):
        for p in (25, 50, 75):
            out.append(dict(scenario_id="CPNA", ego_speed_kph=s, impact_location_pct=p, lighting="Sunny",
                            collision=s >= 50, impact_speed_mps=(s - 40) / 3.6 if s >= 50 else 0.0))
    out.append(dict(scenario_id="CPLA", ego_speed_kph=40, impact_location_pct=25, lighting="Night",
                    collision=False, impact_speed_mps=0.0))
    return out


def test_grid_columns_follow_the_calculator():
    assert grid_locations_pct("CPNA") == [90, 75, 50, 25, 10]
    assert grid_locations_pct("CPNCO") == [75, 50, 25]
    assert grid_locations_pct("CPLA") == [75, 50, 25, 10]


def test_report_is_self_contained(tmp_path):
    out = write_report(sweep(), GRADING, tmp_path / "report.html")
    assert out == tmp_path / "report.html"
    assert [p.name for p in tmp_path.iterdir()] == ["report.html"]  # no leftovers beside it
    text = out.read_text(encoding="utf-8")
    images = re.findall(r'<img [^>]*src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)
    assert len(images) == 8  # 4 tests x day/night
    assert all(base64.b64decode(i).startswith(b"\x89PNG") for i in images)
    assert text.count("<img") == 8
    assert not re.search(r'(src|href)="(?!data:)', text)
    assert "http://" not in text and "https://" not in text and "<link" not in text and "<script" not in text
    assert "0.625" in text
    assert text.count("<tr>") >= 19 + 1  # one verdict row per run plus its header
    assert "not applicable" in text and "fail" in text and "pass" in text


def test_report_without_grading(tmp_path):
    text = write_report(sweep()[:2], None, tmp_path / "r.html").read_text(encoding="utf-8")
    assert "Not graded" in text and text.count("<img") == 8
