"""The ``twin`` command line: contracts, outputs and refusals."""
import json
import subprocess
import sys

import pytest
from click.testing import CliRunner

from twin.cli import main


def _run(args):
    return CliRunner().invoke(main, args, catch_exceptions=False)


def test_help_lists_commands_and_options_with_units_and_defaults():
    top = _run(["--help"])
    assert top.exit_code == 0
    for command in ("brake", "bench"):
        assert command in top.output
    text = _run(["brake", "--help"]).output
    for option in ("--speed", "--pedestrian-distance", "--stop-distance", "--perception", "--seed", "--kp", "--kd",
                   "--k ", "--pedestrian-in-path", "--ideal", "--out"):
        assert option in text
    assert "m/s" in text and "default: 8.13" in text and "default: 30.0" in text


def test_brake_writes_the_artefact_set(tmp_path):
    out = tmp_path / "run"
    res = _run(["brake", "--out", str(out)])
    assert res.exit_code == 0, res.output
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("final_gap_m", "final_bumper_gap_m", "collision", "impact_speed_mps", "stop_time_s",
                "brake_onset_gap_m", "peak_decel_mps2", "peak_jerk_mps3", "brake_reversals", "sim_time_s",
                "wall_time_s", "real_time_factor"):
        assert key in metrics
    assert abs(metrics["final_gap_m"] - 5.0) < 0.25
    lines = (out / "trace.csv").read_text().splitlines()
    header = lines[0].split(",")
    for col in ("time_s", "position_m", "speed_mps", "accel_mps2", "gap_m", "reference_speed_mps", "force_n",
                "brake_pedal", "brake_torque_nm", "throttle_fraction", "wheel_speed_fl_rad_s"):
        assert col in header
    times = [float(row.split(",")[0]) for row in lines[1:]]
    assert max(b - a for a, b in zip(times, times[1:])) <= 0.01 + 1e-9  # ≥ 100 Hz
    for png in ("summary.png", "distance.png", "speed.png", "brake.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
    assert [p.name for p in tmp_path.iterdir()] == ["run"], "no temporary folders left behind"


@pytest.mark.parametrize("args,option,allowed", [
    (["--speed", "-3"], "--speed", "0 < x ≤ 40 m/s"),
    (["--speed", "nan"], "--speed", "0 < x ≤ 40 m/s"),
    (["--pedestrian-distance", "inf"], "--pedestrian-distance", "0 < x ≤ 200 m"),
    (["--stop-distance", "30"], "--stop-distance", "< 30 m"),
    (["--stop-distance", "12", "--pedestrian-distance", "10"], "--stop-distance", "< 10 m"),
    (["--kp", "0"], "--kp", "0 < x ≤ 10"),
    (["--seed", "1.5"], "--seed", "integer"),
    (["--perception", "lidar"], "--perception", "truth"),
    (["--warp-drive"], "--warp-drive", "No such option"),
])
def test_bad_input_exit_2_names_option_and_range_and_writes_nothing(tmp_path, args, option, allowed):
    out = tmp_path / "never"
    res = _run(["brake", "--out", str(out), *args])
    assert res.exit_code == 2
    assert option in res.output and allowed in res.output, res.output
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_console_script_entry_point(tmp_path):
    res = subprocess.run([sys.executable, "-m", "twin.cli", "brake", "--speed", "-1", "--out", str(tmp_path / "x")],
                         capture_output=True, text=True)
    assert res.returncode == 2 and "--speed" in res.stderr
