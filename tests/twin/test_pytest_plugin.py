"""The ``twin`` pytest plugin: a user's regression test runs a scenario in a pytest subprocess."""
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
NCAP = REPO / "assets" / "ncap" / "OpenSCENARIO" / "NCAP" / "CA-FC_2026"

USER_TESTS = f'''
import pytest

CPNA = r"{NCAP / "CPNA.xosc"}"


def test_cpna_at_20_kph_is_avoided(twin_scenario):
    result = twin_scenario(CPNA, Ego_speed_kph=20)
    assert not result.metrics["collision"]
    assert result.verdict


def test_cpna_without_aeb_is_struck(twin_scenario):
    result = twin_scenario(CPNA, aeb=False, Ego_speed_kph=20)
    assert result.collision


@pytest.mark.twin_variation(r"{NCAP / "Variations" / "StandardRange" / "CPNA.xosc"}")
def test_standard_range(twin_scenario, twin_case):
    result = twin_scenario(twin_case.scenario_file, **twin_case.params)
    assert result.metrics["scenario_id"] == "CPNA"
'''


@pytest.fixture
def user_tests(tmp_path):
    path = tmp_path / "test_user_scenarios.py"
    path.write_text(USER_TESTS)
    return path


def _pytest(*args, cwd):
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args],
                          cwd=cwd, capture_output=True, text=True, timeout=600)


def test_fixture_runs_scenarios_in_a_user_test_session(user_tests):
    res = _pytest(str(user_tests), "-k", "not standard_range", cwd=user_tests.parent)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "2 passed" in res.stdout


def test_variation_marker_parametrises_every_combination(user_tests):
    res = _pytest(str(user_tests), "-k", "standard_range", "--collect-only", cwd=user_tests.parent)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "36/38 tests collected (2 deselected)" in res.stdout, res.stdout
    assert "test_standard_range[Ego_speed_kph:40-ImpactLocation:25-" in res.stdout


@pytest.mark.slow
def test_variation_cases_run(user_tests):
    res = _pytest(str(user_tests), "-k", "standard_range and Ego_speed_kph:10-ImpactLocation:50", cwd=user_tests.parent)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "2 passed" in res.stdout


def test_perception_option_is_checked(user_tests):
    res = _pytest(str(user_tests), "--twin-perception", "radar", "--collect-only", cwd=user_tests.parent)
    assert res.returncode == 4 and "radar" in res.stderr


MODEL_TESTS = f'''
import pytest
from twin.sensors.models import ModelOptionError

CPNA = r"{NCAP / "CPNA.xosc"}"


def test_a_bad_detector_keyword_names_the_option(twin_scenario, tmp_path):
    with pytest.raises(ModelOptionError, match="--detector .*missing.pt"):
        twin_scenario(CPNA, perception="camera", detector=str(tmp_path / "missing.pt"), Ego_speed_kph=20)


def test_the_detector_option_reaches_the_fixture(twin_scenario):
    with pytest.raises(ModelOptionError, match="--detector .*from_option.pt"):
        twin_scenario(CPNA, perception="camera", Ego_speed_kph=20)
'''


def test_model_options_reach_the_fixture(tmp_path):
    path = tmp_path / "test_user_models.py"
    path.write_text(MODEL_TESTS)
    res = _pytest(str(path), "--twin-detector", str(tmp_path / "from_option.pt"), cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "2 passed" in res.stdout
