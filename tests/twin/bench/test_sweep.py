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
