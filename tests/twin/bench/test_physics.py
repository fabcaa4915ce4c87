import json

from click.testing import CliRunner

from twin.cli import main


def test_bench_physics_reports_ratios_against_raw_baseline(tmp_path):
    out = tmp_path / "bench.json"
    res = CliRunner().invoke(main, ["bench", "physics", "--out", str(out), "--runs", "1"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert data["real_time_factor"] > 0 and data["overhead_ratio"] > 0
    assert data["physics_steps"] == round(data["sim_time_s"] / data["scenario"]["timestep_s"])
    assert abs(data["overhead_ratio"] - data["wall_time_s"] / data["raw_mj_step_wall_time_s"]) < 1e-9  # one run
    assert data["overhead_ratio_all"] == [data["overhead_ratio"]]
