"""One concrete NCAP run: the no-AEB impact location, the pedestrian independent of braking, the AEB."""
from __future__ import annotations

import json

import numpy as np
import pytest

from twin.scenarios.ncap.runner import TRACE_COLUMNS, make_plan, run_concrete
from twin.scenarios.ncap.xosc import load_scenario

from .test_reader import BASE

IMPACT_TOLERANCE_M = 0.1
"""The no-AEB car must strike within this much of the requested impact location, m of the car's width."""

SCENARIOS = {
    "CPNA": ("CPNA.xosc", {}),
    "CPFA": ("CPNA.xosc", {"Scenario_ID": "CPFA", "VRU_finalSpeed_kph": 8, "VRU_initLatDist": 6,
                           "VRU_accelerationDist": 1.5, "VRU_trajectoryOrientation": -1}),
    "CPNCO": ("CPNCO.xosc", {}),
    "CPLA": ("CBLA.xosc", {"Scenario_ID": "CPLA", "Target_catalogName": "Pedestrians",
                           "Target_catalogEntry": "NCAP_Adult", "Target_final_speed_kph": 5,
                           "Target_steadyStateDist": 10, "Target_accelerationDist": 1}),
}
FAST = [("CPNA", 40, 25), ("CPFA", 60, 75), ("CPNCO", 20, 50), ("CPLA", 40, 75)]
GRID = [(s, v, il) for s in SCENARIOS for v in (20, 40, 60) for il in (25, 50, 75) if (s, v, il) not in FAST]


def _run(name: str, speed_kph: float, location_pct: float, **kw) -> dict:
    file, params = SCENARIOS[name]
    return run_concrete(BASE / file, {**params, "Ego_speed_kph": speed_kph, "ImpactLocation": location_pct}, **kw)


def _check_impact(m: dict, speed_kph: float, location_pct: float) -> None:
    assert m["collision"], m
    assert m["impact_speed_kph"] == pytest.approx(speed_kph, abs=0.5)
    assert m["impact_location_pct"] == location_pct
    assert abs(m["impact_location_error_m"]) <= IMPACT_TOLERANCE_M, m
    assert m["impact_location_error_m"] == pytest.approx((m["actual_impact_location_pct"] - location_pct) / 100 * 1.864)


@pytest.mark.parametrize("name, speed_kph, location_pct", FAST)
def test_no_aeb_strikes_at_the_impact_location(name, speed_kph, location_pct):
    m = _run(name, speed_kph, location_pct, aeb=False)
    _check_impact(m, speed_kph, location_pct)
    assert m["brake_onset_time_s"] is None and m["scenario_id"] == name


@pytest.mark.slow
@pytest.mark.parametrize("name, speed_kph, location_pct", GRID)
def test_no_aeb_strikes_at_the_impact_location_grid(name, speed_kph, location_pct):
    _check_impact(_run(name, speed_kph, location_pct, aeb=False), speed_kph, location_pct)


def test_the_impact_side_follows_the_files():
    """0 % is the side the pedestrian comes from: nearside starts right of the car, farside left."""
    near = make_plan(load_scenario(BASE / "CPNA.xosc", {"ImpactLocation": 25}))
    far = make_plan(load_scenario(BASE / "CPNA.xosc", {**SCENARIOS["CPFA"][1], "ImpactLocation": 25}))
    assert near.side == 1 and near.motion.start[1] < 0 and near.ped_ref_y(near.nominal_impact_time_s)[1] < 0
    assert far.side == -1 and far.motion.start[1] > 0 and far.ped_ref_y(far.nominal_impact_time_s)[1] > 0


def test_the_pedestrian_does_not_depend_on_braking(tmp_path):
    """With the AEB braking hard the pedestrian's positions over time equal those of the no-AEB run."""
    braked = _run("CPNA", 40, 50, aeb=True, out=tmp_path / "aeb")
    free = _run("CPNA", 40, 50, aeb=False)
    assert braked["brake_onset_time_s"] is not None and braked["peak_decel_mps2"] > 5.0
    assert not braked["collision"] and free["collision"]
    trace = np.genfromtxt(tmp_path / "aeb" / "trace.csv", delimiter=",", names=True)
    t = trace["time_s"]
    plan = make_plan(load_scenario(BASE / "CPNA.xosc", {"Ego_speed_kph": 40, "ImpactLocation": 50}))
    expect = np.array([plan.motion.state_at(ti, plan.ped_height_m) for ti in t], dtype=object)
    assert np.allclose(trace["ped_x_m"], [s.x_m for s in expect]) and np.allclose(trace["ped_y_m"], [s.y_m for s in expect])
    assert trace["ped_y_m"][-1] > trace["ped_y_m"][0] + 3.0      # it walked
    # the same times in the no-AEB run: same positions, though the car there did not brake
    free_trace = _trace_of("CPNA", 40, 50, tmp_path / "free")
    n = min(len(t), len(free_trace))
    assert np.array_equal(trace["ped_x_m"][:n], free_trace["ped_x_m"][:n])
    assert np.array_equal(trace["ped_y_m"][:n], free_trace["ped_y_m"][:n])
    assert not np.allclose(trace["speed_mps"][:n], free_trace["speed_mps"][:n])


def _trace_of(name, speed_kph, location_pct, out):
    _run(name, speed_kph, location_pct, aeb=False, out=out)
    return np.genfromtxt(out / "trace.csv", delimiter=",", names=True)


def test_outputs_and_noisy_perception(tmp_path):
    m = _run("CPLA", 20, 50, perception="noisy", seed=3, out=tmp_path / "run")
    files = {p.name for p in (tmp_path / "run").iterdir()}
    assert {"metrics.json", "verdict.json", "trace.csv", "summary.png"} <= files
    saved = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert saved["scenario_id"] == "CPLA" and saved["perception"] == "noisy" and saved["collision"] == m["collision"]
    header = (tmp_path / "run" / "trace.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == TRACE_COLUMNS


def test_unknown_perception_is_refused():
    with pytest.raises(ValueError, match="perception='lidar'"):
        _run("CPNA", 40, 50, perception="lidar")
