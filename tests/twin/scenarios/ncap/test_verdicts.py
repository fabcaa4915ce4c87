"""Verdicts: the Euro NCAP bands come from the calculator; FMVSS 127 and UN R152 applicability and outcomes."""

import json

import pytest

from twin.scenarios.ncap.verdicts import KPH_PER_MPS, ncap_band, r152_max_impact_kph, verdict


def run(**over):
    base = dict(scenario_id="CPNA", ego_speed_kph=40.0, impact_location_pct=50.0, lighting="Sunny",
                collision=False, impact_speed_mps=0.0)
    base.update(over)
    return base


# (ego speed, impact speed [km/h], band) at and around every boundary of the calculator's table
# (matrix_processing.ComputedTestPoint._compute_color_logic, half open, Green = {0}).
BOUNDARIES = [
    (10, 0.0, "green"), (10, 0.01, "red"), (20, 0.0, "green"), (20, 5.0, "red"),
    (30, 0.0, "green"), (30, 0.01, "brown"), (30, 9.99, "brown"), (30, 10.0, "red"),
    (40, 0.01, "orange"), (40, 9.99, "orange"), (40, 10.0, "brown"), (40, 19.99, "brown"), (40, 20.0, "red"),
    (50, 0.01, "yellow"), (50, 9.99, "yellow"), (50, 10.0, "orange"), (50, 19.99, "orange"),
    (50, 20.0, "brown"), (50, 29.99, "brown"), (50, 30.0, "red"),
    (60, 9.99, "yellow"), (60, 30.0, "red"), (80, 29.99, "brown"),
]


@pytest.mark.parametrize("speed,impact,band", BOUNDARIES)
def test_band_boundaries_match_the_calculator(speed, impact, band):
    assert ncap_band("CPNA", "Sunny", speed, impact) == band
    assert ncap_band("CPFA", "Night", speed, impact) == band


def test_band_off_grid_or_other_test_is_none():
    assert ncap_band("CPNA", "Sunny", 45.0, 0.0) is None
    assert ncap_band("CCRs", "Sunny", 40.0, 0.0) is None
    assert ncap_band("CPNA", "Sunny", 40.4, 0.0) == "green"


def test_verdict_units_reduction_and_json():
    v = verdict(run(ego_speed_kph=50.0, collision=True, impact_speed_mps=15.0 / KPH_PER_MPS, extra="ignored"))
    assert v["impact_speed_kph"] == pytest.approx(15.0)
    assert v["speed_reduction_kph"] == pytest.approx(35.0)
    assert v["ncap_band"] == "orange"
    assert "extra" not in v
    json.dumps(v)
    v = verdict(run(collision=True, impact_speed_mps=1.0, speed_reduction_kph=12.5))
    assert v["speed_reduction_kph"] == 12.5


def test_no_contact_counts_as_zero_impact():
    v = verdict(run(collision="False", impact_speed_mps=3.0))
    assert v["impact_speed_kph"] == 0.0 and v["ncap_band"] == "green"


@pytest.mark.parametrize("key", ["scenario_id", "ego_speed_kph", "impact_location_pct", "lighting",
                                 "collision", "impact_speed_mps"])
def test_missing_key_is_value_error(key):
    metrics = run()
    del metrics[key]
    with pytest.raises(ValueError, match=key):
        verdict(metrics)


def test_bad_lighting_is_value_error():
    with pytest.raises(ValueError):
        verdict(run(lighting="Dusk"))


@pytest.mark.parametrize("over,result", [
    (dict(), "pass"),
    (dict(collision=True, impact_speed_mps=1.0), "fail"),
    (dict(impact_location_pct=25.0), "pass"),
    (dict(impact_location_pct=25.0, lighting="Night"), "not applicable"),
    (dict(impact_location_pct=75.0), "not applicable"),
    (dict(ego_speed_kph=60.0), "pass"),
    (dict(ego_speed_kph=70.0), "not applicable"),
    (dict(ego_speed_kph=5.0), "not applicable"),
    (dict(scenario_id="CPNCO", ego_speed_kph=50.0), "pass"),
    (dict(scenario_id="CPNCO", ego_speed_kph=60.0), "not applicable"),
    (dict(scenario_id="CPNCO", lighting="Night"), "not applicable"),
    (dict(scenario_id="CPFA", lighting="Night", collision=True, impact_speed_mps=2.0), "fail"),
    (dict(scenario_id="CPLA", impact_location_pct=25.0, ego_speed_kph=65.0, lighting="Night"), "pass"),
    (dict(scenario_id="CPLA", impact_location_pct=50.0), "not applicable"),
])
def test_fmvss127(over, result):
    assert verdict(run(**over))["fmvss127"]["result"] == result


def test_r152_limits():
    assert r152_max_impact_kph(40.0) == 0.0
    assert r152_max_impact_kph(50.0) == 25.0
    assert r152_max_impact_kph(60.0) == 35.0
    assert r152_max_impact_kph(43.5) == pytest.approx(12.5)
    assert r152_max_impact_kph(19.0) is None and r152_max_impact_kph(61.0) is None


@pytest.mark.parametrize("over,result", [
    (dict(ego_speed_kph=40.0), "pass"),
    (dict(ego_speed_kph=40.0, collision=True, impact_speed_mps=0.5), "fail"),
    (dict(ego_speed_kph=50.0, collision=True, impact_speed_mps=25.0 / KPH_PER_MPS), "pass"),
    (dict(ego_speed_kph=50.0, collision=True, impact_speed_mps=26.0 / KPH_PER_MPS), "fail"),
    (dict(ego_speed_kph=10.0), "not applicable"),
    (dict(lighting="Night"), "not applicable"),
    (dict(impact_location_pct=25.0), "not applicable"),
    (dict(scenario_id="CPFA"), "not applicable"),
])
def test_r152(over, result):
    assert verdict(run(**over))["r152"]["result"] == result
