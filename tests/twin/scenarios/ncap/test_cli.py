"""``twin scenario run`` and ``twin scenario list`` through the command line."""
from __future__ import annotations

import json

from click.testing import CliRunner

from twin.cli import main

from .test_reader import BASE

CPNA = str(BASE / "CPNA.xosc")


def test_run_writes_the_outputs(tmp_path):
    out = tmp_path / "run"
    res = CliRunner().invoke(main, ["scenario", "run", CPNA, "--param", "Ego_speed_kph=20", "--param",
                                    "ImpactLocation=75", "--no-aeb", "--out", str(out)], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert {"metrics.json", "verdict.json", "trace.csv", "summary.png"} <= {p.name for p in out.iterdir()}
    m = json.loads((out / "metrics.json").read_text())
    assert m["collision"] and m["ego_speed_kph"] == 20 and abs(m["impact_location_error_m"]) <= 0.1
    v = json.loads((out / "verdict.json").read_text())
    assert v["collision"] is True and "speed_reduction_kph" in v
    assert "CPNA 20 km/h" in res.output


def test_run_a_variation_with_one_combination(tmp_path):
    var = tmp_path / "one.xosc"
    text = (BASE / "Variations" / "StandardRange" / "CPFA.xosc").read_text()
    text = text.replace('<DistributionRange stepWidth="10">\n          <Range lowerLimit="10" upperLimit="60" />',
                        '<DistributionRange stepWidth="10">\n          <Range lowerLimit="30" upperLimit="30" />')
    text = text.replace(f'filepath="../../CPNA.xosc"', f'filepath="{BASE / "CPNA.xosc"}"')
    start = text.index("<DeterministicMultiParameterDistribution>")
    end = text.index("</DeterministicMultiParameterDistribution>") + len("</DeterministicMultiParameterDistribution>")
    var.write_text(text[:start] + text[end:])
    res = CliRunner().invoke(main, ["scenario", "run", str(var), "--no-aeb", "--out", str(tmp_path / "r")],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert m["scenario_id"] == "CPFA" and m["ego_speed_kph"] == 30 and m["collision"]


def _refused(args, *words):
    res = CliRunner().invoke(main, ["scenario", "run", *args], catch_exceptions=False)
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert "\n" not in err and all(w in err for w in words), err
    assert res.stdout == ""


def test_bad_params_are_one_line_refusals_before_any_work(tmp_path):
    out = tmp_path / "never"
    _refused([CPNA, "--param", "Nope=1", "--out", str(out)], "--param", "Nope")
    _refused([CPNA, "--param", "ImpactLocation=95", "--out", str(out)], "--param", "ImpactLocation", "line 11")
    _refused([CPNA, "--param", "Ego_speed_kph=fast", "--out", str(out)], "--param", "Ego_speed_kph")
    _refused([CPNA, "--param", "ImpactLocation", "--out", str(out)], "--param", "NAME=VALUE")
    _refused([CPNA, "--param", "Ego_width=2", "--out", str(out)], "--param", "MKZ")
    _refused([CPNA, "--perception", "lidar", "--out", str(out)], "--perception")
    _refused([str(BASE / "Variations" / "StandardRange" / "CPNA.xosc"), "--out", str(out)], "36 combinations")
    assert not out.exists()


def test_list_shows_parameters_and_combinations():
    res = CliRunner().invoke(main, ["scenario", "list", str(BASE)], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    out = res.output
    assert "CPNA.xosc: scenario, 21 parameters" in out
    assert "ImpactLocation (double) = 50  [≥ 10 and ≤ 90]" in out
    assert "VRU_trajectoryOrientation (int) = 1  [= -1 or = 1]" in out
    assert "StandardRange/CPNA.xosc: variation of CPNA.xosc, 36 combinations" in out
    assert "ExtendedRange/CPFA.xosc: variation of CPNA.xosc, 48 combinations" in out
