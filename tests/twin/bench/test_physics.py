import json

import pytest
from click.testing import CliRunner

from twin.cli import main
from twin.scenarios.braking import BrakeScenario, run_brake


def test_bench_physics_times_the_whole_paper_run_against_raw_baseline(tmp_path, paper_twin):
    out = tmp_path / "bench.json"
    res = CliRunner().invoke(main, ["bench", "physics", "--out", str(out), "--runs", "2"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert data["real_time_factor"] > 0 and data["overhead_ratio"] > 0
    assert data["runs"] == 2 and all(len(data[k]) == 2 for k in
                                     ("wall_time_s_all", "raw_mj_step_wall_time_s_all", "overhead_ratio_all",
                                      "physics_over_raw_ratio_all"))
    # the run loop's physics is a part of the run's wall time
    assert all(0 < p < o for p, o in zip(data["physics_over_raw_ratio_all"], data["overhead_ratio_all"]))
    assert data["targets"]["overhead_ratio"] == 1.25
    # what was timed is the paper run to its stop, every physics step of it: the same run here, on the
    # twin's own clock and the compiled model's timestep
    ref = run_brake(BrakeScenario(), paper_twin)
    assert ref.column("time_s")[-1] > 1.0
    assert data["sim_time_s"] == pytest.approx(float(ref.column("time_s")[-1]), abs=1e-9)
    assert data["physics_steps"] == round(paper_twin.data.time / paper_twin.model.opt.timestep)
