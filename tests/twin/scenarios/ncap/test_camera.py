"""``perception="camera"`` on a Euro NCAP run: the roof camera, the perception pipeline, the runner's AEB predictor."""
from __future__ import annotations

import math

import pytest

from twin.scenarios.ncap.runner import run_concrete

from .test_reader import BASE

CPNA_20_DAY = {"Ego_speed_kph": 20, "ImpactLocation": 50}
VOLATILE = ("wall_time_s", "camera_median_detector_ms", "camera_median_render_ms")
"""Metrics that measure this machine, not the run."""


def _stable(m: dict) -> dict:
    return {k: v for k, v in m.items() if k not in VOLATILE}


@pytest.fixture(scope="module")
def cpna_20_day() -> dict:
    """CPNA 20 km/h, 50 %, day, camera perception, seed 0 (one rendered run shared by the tests)."""
    return run_concrete(BASE / "CPNA.xosc", CPNA_20_DAY, perception="camera", seed=0)


@pytest.mark.slow
def test_camera_cpna_20_kph_day_avoids_the_pedestrian(cpna_20_day):
    m = cpna_20_day
    assert m["perception"] == "camera"
    assert m["lighting"] == "day" and not m["low_beam"]
    assert not m["collision"], m
    assert m["impact_speed_mps"] == 0.0
    assert m["brake_onset_time_s"] is not None and m["brake_onset_time_s"] < m["nominal_impact_time_s"]
    # 15 Hz frames over the whole run; the pedestrian detected and in conflict before the brake
    assert m["camera_hz"] == 15.0 and m["camera_latency_s"] == pytest.approx(0.10)
    assert m["camera_frames"] == pytest.approx(15.0 * m["sim_time_s"], abs=2)
    assert m["camera_detection_rate"] > 0.5
    assert m["first_detection_time_s"] < m["brake_onset_time_s"]
    assert m["first_detection_range_m"] > 10.0
    assert m["first_conflict_time_s"] + m["camera_latency_s"] <= m["brake_onset_time_s"] + 1e-9


@pytest.mark.slow
def test_camera_run_is_deterministic_for_a_seed(cpna_20_day):
    again = run_concrete(BASE / "CPNA.xosc", CPNA_20_DAY, perception="camera", seed=0)
    assert _stable(again) == _stable(cpna_20_day)
    assert math.isfinite(again["min_conflict_distance_m"])
