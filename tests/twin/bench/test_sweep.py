"""``twin bench sweep``: the same physics sweep on 1 and 2 workers (and Ray), its report."""
import json

import pytest
from click.testing import CliRunner

from twin.bench.sweep import brake_job
from twin.cli import main

pytestmark = pytest.mark.timeout(300)


def test_bench_sweep_times_the_same_jobs_on_one_and_two_workers(tmp_path):
    out = tmp_path / "bench.json"
    res = CliRunner().invoke(main, ["bench", "sweep", "--out", str(out), "--runs", "2", "--repeats", "1", "--no-ray"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert set(data["legs"]) == {"local_1", "local_2"} and "ray_overhead_ratio" not in data
    for leg in data["legs"].values():
        assert leg["ok"] == 2 and leg["errors"] == 0
        assert leg["runs_per_min"] == pytest.approx(60 * 2 / leg["wall_s"])
    assert data["speedup_2_workers"] == pytest.approx(data["legs"]["local_1"]["wall_s"] / data["legs"]["local_2"]["wall_s"])
    assert data["identical_tables"] is True and data["speeds_mps"] == [5.0, 12.0]
    # what each leg timed is the real braking run: its simulated time is the run's own
    assert data["sim_time_s"] == pytest.approx(sum(brake_job({"speed_mps": v}, tmp_path)["sim_time_s"]
                                                   for v in (5.0, 12.0)))


@pytest.mark.parametrize("args, option", [(["--runs", "1"], "--runs"), (["--repeats", "0"], "--repeats")])
def test_bench_sweep_refuses_bad_options(tmp_path, args, option):
    res = CliRunner().invoke(main, ["bench", "sweep", "--out", str(tmp_path / "b.json"), *args])
    assert res.exit_code == 2 and option in res.stderr and not (tmp_path / "b.json").exists()


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_bench_sweep_camera_times_camera_runs_and_the_physics_sweep_in_one_report(tmp_path, monkeypatch):
    """The report's legs, budgets and figures. The jobs are the bench's own CPNA case with exact perception
    (the same run function, a second each), so the test times the sweep machinery, not the camera; that a camera
    run's table is the same pipelined and sequential, on 1 or 2 threads, is tests/twin/test_camera_pipeline.py's."""
    import twin.bench.sweep as bench
    real = bench.camera_jobs

    def cheap(runs):
        from twin.scenarios.ncap.sweep import Job
        return [Job(j.params, {**j.kwargs, "perception": "truth"}, label=j.label) for j in real(runs)]

    monkeypatch.setattr(bench, "camera_jobs", cheap)
    out = tmp_path / "bench.json"
    res = CliRunner().invoke(main, ["bench", "sweep", "--perception", "camera", "--camera-runs", "2", "--runs", "2",
                                    "--repeats", "1", "--no-ray", "--out", str(out)], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    cam, phys = data["camera"], data["physics"]
    assert set(cam["legs"]) == {"local_1", "local_1_one_thread", "local_2"} and set(phys["legs"]) == {"local_1", "local_2"}
    assert cam["legs"]["local_1_one_thread"]["threads_per_run"] == 1 and cam["legs"]["local_2"]["threads_per_run"] == 1
    for leg in cam["legs"].values():
        assert leg["ok"] == 2 and leg["errors"] == 0
    assert cam["identical_tables"] is True and cam["seeds"] == [0, 1] and cam["perception"] == "camera"
    assert cam["speedup_2_workers"] == pytest.approx(cam["legs"]["local_1"]["wall_s"] / cam["legs"]["local_2"]["wall_s"])
    assert cam["scaling_2_workers_one_thread"] == pytest.approx(
        cam["legs"]["local_1_one_thread"]["wall_s"] / cam["legs"]["local_2"]["wall_s"])
    assert data["meets_targets"] == (cam["meets_targets"] and phys["meets_targets"])
    lines = res.output.splitlines()
    assert sum(line.startswith("camera local_") for line in lines) == 3        # a line per leg
    assert sum(line.startswith("physics local_") for line in lines) == 2
