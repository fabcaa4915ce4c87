"""Parameter sweeps (``twin.scenarios.ncap.sweep``): folders, table, errors, resume, interruption, backends."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.csv as pcsv
import pyarrow.parquet as pq
import pytest

from tests.twin.scenarios.ncap.sweep_toy import toy_jobs, toy_run
from twin.artifacts import OutputError
from twin.scenarios.ncap.sweep import PARAM_PREFIX, Job, run_sweep

pytestmark = pytest.mark.timeout(120)
REPO = Path(__file__).resolve().parents[4]


def _calls(path: Path) -> list[int]:
    return [int(x) for x in path.read_text().split()] if path.exists() else []


def _table(out: Path) -> list[dict]:
    return pq.read_table(out / "results.parquet").to_pylist()


def _script(out: Path, n: int, workers: int, backend: str, delay_s: float, *more: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([sys.executable, "-m", "tests.twin.scenarios.ncap.sweep_toy", str(out), str(n),
                             str(workers), backend, str(delay_s), *more], cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


# ------------------------------------------------------------------------------------------------ jobs
def test_job_id_is_a_readable_label_and_a_stable_hash_of_params_and_kwargs():
    a = Job({"Ego_Speed": 20.0, "Ped Speed": "1.5"}, {"seed": 0})
    assert a.job_id == Job({"Ego_Speed": 20.0, "Ped Speed": "1.5"}, {"seed": 0}).job_id
    assert a.job_id.startswith("Ego_Speed=20_Ped-Speed=1.5-") and a.job_id.endswith(a.key) and len(a.key) == 10
    assert Job({"Ego_Speed": 20.0, "Ped Speed": "1.5"}, {"seed": 1}).key != a.key
    assert Job({"Ego_Speed": 25.0, "Ped Speed": "1.5"}, {"seed": 0}).key != a.key
    assert "/" not in Job({"path": "a/b/../c"}).job_id
    with pytest.raises(TypeError):
        Job({"x": 1}, {"fn": object()})


# ------------------------------------------------------------------------------------------------ a sweep
@pytest.mark.parametrize("workers", [1, 2])
def test_sweep_writes_a_folder_per_run_and_the_table_in_job_order(tmp_path, workers):
    jobs = toy_jobs(5, seed=3)
    res = run_sweep(jobs, toy_run, tmp_path / "s", workers=workers, progress=False)
    assert (res.ran, res.skipped, res.n_ok, res.n_error) == (5, 0, 5, 0)
    runs = tmp_path / "s" / "runs"
    assert sorted(p.name for p in runs.iterdir()) == sorted(j.job_id for j in jobs)
    for job in jobs:
        record = json.loads((runs / job.job_id / "result.json").read_text())
        assert record["status"] == "ok" and record["params"] == job.params and record["kwargs"]["seed"] == 3
        assert (runs / job.job_id / "trace.csv").is_file()
    rows = _table(tmp_path / "s")
    assert [r["job_id"] for r in rows] == [j.job_id for j in jobs]
    assert [r[PARAM_PREFIX + "i"] for r in rows] == [0, 1, 2, 3, 4]
    expected = [toy_run(j.params, tmp_path, **j.kwargs)["final_gap_m"] for j in jobs]
    assert [r["final_gap_m"] for r in rows] == expected
    assert rows[0]["stats.n"] == 5 and rows[0]["status"] == "ok" and rows[0]["error"] is None
    sweep = json.loads((tmp_path / "s" / "sweep.json").read_text())
    assert [j["job_id"] for j in sweep["jobs"]] == [j.job_id for j in jobs]
    assert sweep["run_fn"].endswith("sweep_toy:toy_run")


@pytest.mark.parametrize("workers", [1, 2])
def test_a_crashing_run_is_recorded_with_its_traceback_and_the_others_finish(tmp_path, workers):
    jobs = toy_jobs(4, fail_on=1)
    res = run_sweep(jobs, toy_run, tmp_path / "s", workers=workers, progress=False)
    assert (res.n_ok, res.n_error) == (3, 1)
    rows = _table(tmp_path / "s")
    assert [r["status"] for r in rows] == ["ok", "error", "ok", "ok"]
    assert rows[1]["error"] == "RuntimeError: toy run 1 failed on purpose" and rows[1]["final_gap_m"] is None
    folder = tmp_path / "s" / "runs" / jobs[1].job_id
    record = json.loads((folder / "result.json").read_text())
    assert record["error"] == {"type": "RuntimeError", "message": "toy run 1 failed on purpose"}
    tb = (folder / "error.txt").read_text()
    assert "Traceback" in tb and "toy_run" in tb and "failed on purpose" in tb


def _not_a_dict(params, out):
    return [1, 2]


def test_a_run_returning_no_dict_is_an_error(tmp_path):
    res = run_sweep([Job({"i": 0})], _not_a_dict, tmp_path / "s", progress=False)
    assert res.records[0]["status"] == "error" and res.records[0]["error"]["type"] == "TypeError"


def test_resume_skips_finished_runs_and_reruns_errors(tmp_path):
    calls = tmp_path / "calls.log"
    out = tmp_path / "s"
    run_sweep(toy_jobs(3, fail_on=2, calls=str(calls)), toy_run, out, progress=False)
    assert _calls(calls) == [0, 1, 2]
    res = run_sweep(toy_jobs(5, fail_on=2, calls=str(calls)), toy_run, out, progress=False)
    assert _calls(calls) == [0, 1, 2, 2, 3, 4]          # 0 and 1 were done; 2 failed, so it runs again
    assert (res.ran, res.skipped) == (3, 2) and len(_table(out)) == 5
    res = run_sweep(toy_jobs(5, fail_on=2, calls=str(calls)), toy_run, out, progress=False, retry_errors=False)
    assert (res.ran, res.skipped) == (0, 5) and len(_calls(calls)) == 6
    # other keyword arguments are other jobs: nothing is taken from the earlier runs
    res = run_sweep(toy_jobs(2, seed=9, calls=str(calls)), toy_run, out, progress=False)
    assert (res.ran, res.skipped) == (2, 0)


def test_sigterm_mid_sweep_leaves_complete_runs_and_a_table_and_the_rerun_completes_it(tmp_path):
    out = tmp_path / "s"
    proc = _script(out, 12, 2, "local", 1.0)          # 6 s of runs: SIGTERM comes well before the end
    runs = out / "runs"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len([p for p in runs.glob("*") if not p.name.startswith(".")]) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    entries = list(runs.iterdir())
    assert all(not p.name.startswith(".") for p in entries), entries     # no temporary folder left
    done = {p.name for p in entries}
    assert 2 <= len(done) < 12
    assert all((p / "result.json").is_file() for p in entries)
    assert {r["job_id"] for r in _table(out)} == done                    # the table of the runs finished
    ran_before = _calls(tmp_path / "calls.log")
    jobs = toy_jobs(12, delay_s=1.0, fail_on=None, calls=str(tmp_path / "calls.log"))   # the script's jobs
    res = run_sweep(jobs, toy_run, out, workers=2, progress=False)
    assert res.skipped == len(done) and res.ran == 12 - len(done)
    finished_first = [int(j.params["i"]) for j in jobs if j.job_id in done]
    calls = _calls(tmp_path / "calls.log")
    assert all(calls.count(i) == 1 for i in finished_first), (ran_before, calls)
    rows = _table(out)
    assert [r["job_id"] for r in rows] == [j.job_id for j in jobs] and {r["status"] for r in rows} == {"ok"}


def test_parquet_and_csv_hold_the_same_table(tmp_path):
    run_sweep(toy_jobs(4, fail_on=3), toy_run, tmp_path / "s", progress=False)
    parquet = _table(tmp_path / "s")
    csv = pcsv.read_csv(tmp_path / "s" / "results.csv").to_pylist()
    assert list(csv[0]) == list(parquet[0]) and len(csv) == len(parquet) == 4
    for a, b in zip(parquet, csv):
        for k in a:
            assert a[k] == b[k] or (a[k] is None and b[k] in (None, "")), (k, a[k], b[k])


def test_local_and_ray_backends_give_the_same_table_run_for_run(tmp_path):
    """A local Ray cluster (started by the script, about 5 s) and the process pool agree row for row."""
    jobs = toy_jobs(4, delay_s=0.0, fail_on=2, calls=str(tmp_path / "calls.log"))   # the script's jobs
    local = run_sweep(jobs, toy_run, tmp_path / "local", workers=2, progress=False)
    proc = _script(tmp_path / "ray", 4, 2, "ray", 0.0, "2")
    _, err = proc.communicate(timeout=110)
    assert proc.returncode == 0, err
    assert local.n_ok == 3 and _table(tmp_path / "ray") == _table(tmp_path / "local")
    for job in local.jobs:
        a, b = (json.loads((tmp_path / s / "runs" / job.job_id / "result.json").read_text()) for s in ("local", "ray"))
        assert {k: v for k, v in a.items() if k != "wall_s"} == {k: v for k, v in b.items() if k != "wall_s"}


def test_each_worker_gets_its_share_of_the_cores_as_its_thread_budget(tmp_path):
    """Two pool workers given one thread each: the budget and OpenMP/MKL/OpenBLAS/llvmpipe see it; one worker
    in this process gets the default (every usable core split over one worker)."""
    from perception.threads import split_cores, usable_cpus
    from tests.twin.scenarios.ncap.sweep_toy import budget_run
    jobs = [Job({"i": i}) for i in range(4)]
    res = run_sweep(jobs, budget_run, tmp_path / "two", workers=2, threads_per_run=1, progress=False)
    metrics = [r["metrics"] for r in res.records]
    assert all(m["budget"] == 1 and m["OMP_NUM_THREADS"] == "1" and m["MKL_NUM_THREADS"] == "1"
               and m["OPENBLAS_NUM_THREADS"] == "1" and m["LP_NUM_THREADS"] == "0" for m in metrics), metrics
    assert all(m["pid"] != os.getpid() for m in metrics)
    assert json.loads((tmp_path / "two" / "sweep.json").read_text())["threads_per_run"] == 1
    one = run_sweep(jobs[:1], budget_run, tmp_path / "one", workers=1, progress=False)
    assert one.records[0]["metrics"]["budget"] == split_cores(1) == usable_cpus()
    assert split_cores(2, cores=2) == 1 and split_cores(2, cores=5) == 2 and split_cores(3, cores=2) == 1


# ------------------------------------------------------------------------------------------------ Ray: files, addresses
def test_loopback_addresses_are_told_from_others():
    from twin.scenarios.ncap.sweep import _loopback_host
    assert _loopback_host("127.0.0.1:6379") == "127.0.0.1" and _loopback_host("localhost:6379") == "127.0.0.1"
    assert _loopback_host("127.0.0.5:6379") == "127.0.0.5" and _loopback_host("[::1]:6379") == "::1"
    assert _loopback_host("LOCALHOST") == "127.0.0.1" and _loopback_host("::1") == "::1"
    for other in ("192.0.2.2:6379", "10.0.0.1:6379", "auto", "head.example:6379", "ray://127.0.0.1:10001", ""):
        assert _loopback_host(other) is None, other


def test_input_files_are_packed_once_with_what_they_reference(tmp_path):
    from tests.twin.scenarios.ncap.sweep_toy import node_run
    from twin.scenarios.ncap.sweep import bundle_digest, pack_inputs
    (tmp_path / "in" / "sub").mkdir(parents=True)
    (tmp_path / "in" / "main.txt").write_text("sub/ref.txt\n")
    (tmp_path / "in" / "sub" / "ref.txt").write_text("x\n")
    (tmp_path / "in" / "other.txt").write_text("\n")
    jobs = [Job({"i": 0}, {"data": str(tmp_path / "in" / "main.txt")}),
            Job({"i": 1}, {"data": str(tmp_path / "in" / "other.txt")}),
            Job({"i": 2}, {"data": str(tmp_path / "missing.txt")})]          # passed on unchanged
    bundle, rewrites = pack_inputs(node_run, jobs)
    assert bundle.root == str(tmp_path / "in") and sorted(bundle.files) == ["main.txt", "other.txt", "sub/ref.txt"]
    assert rewrites == [{"data": "main.txt"}, {"data": "other.txt"}, {}]
    assert bundle.files["sub/ref.txt"] == b"x\n"
    assert bundle.digest == bundle_digest(dict(reversed(bundle.files.items())))             # order-free
    assert pack_inputs(node_run, jobs[1:])[0].digest != bundle.digest
    assert pack_inputs(toy_run, toy_jobs(2)) == (None, [{}, {}])                # no declaration: nothing shipped


def test_the_ncap_run_ships_its_scenario_catalogs_road_and_weights_files(tmp_path):
    from twin.scenarios.ncap.sweep import ncap_run, pack_inputs
    weights = tmp_path / "w.onnx"
    weights.write_bytes(b"not really weights")
    job = Job({"Ego_speed_kph": "20"}, {"scenario_file": str(NCAP / "CPNCO.xosc"),
                                        "models": {"detector": str(weights), "box3d": None}})
    bundle, (rewrite,) = pack_inputs(ncap_run, [job])
    files = set(bundle.files)
    assert {rewrite["scenario_file"], rewrite["models.detector"]} <= files and len(rewrite) == 2
    assert any(f.endswith("Catalogs/Pedestrians/Pedestrians.xosc") for f in files)
    assert any(f.endswith(".xodr") for f in files) and bundle.files[rewrite["models.detector"]] == weights.read_bytes()


def test_a_run_folder_sent_back_is_written_atomically_and_cannot_climb_out(tmp_path):
    from twin.scenarios.ncap.sweep import _safe_rel, _store
    job = Job({"i": 0})
    record = {"job_id": job.job_id, "status": "ok", "wall_s": 0.1}
    assert _store(tmp_path / "runs", job, record, {"result.json": b"{}", "a/b.txt": b"b"}) is record
    assert (tmp_path / "runs" / job.job_id / "a" / "b.txt").read_bytes() == b"b"
    for bad in ("../x", "/etc/x", "a/../../x", ""):
        with pytest.raises(ValueError):
            _safe_rel(bad)
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / job.job_id).mkdir()
    (tmp_path / "taken" / job.job_id / "notes.txt").write_text("x\n")           # not a run folder: kept
    refused = _store(tmp_path / "taken", job, record, {"result.json": b"{}"})
    assert refused["status"] == "error" and refused["error"]["type"] == "OutputError"


# ------------------------------------------------------------------------------------------------ refusals
def test_bad_arguments_are_refused_before_any_work(tmp_path):
    jobs = toy_jobs(2)
    for kwargs in ({"backend": "dask"}, {"workers": 0}, {"workers": 1.5}, {"ray_address": "auto"},
                   {"threads_per_run": 0}, {"threads_per_run": 2.5}):
        with pytest.raises(ValueError):
            run_sweep(jobs, toy_run, tmp_path / "s", progress=False, **kwargs)
    with pytest.raises(ValueError, match="the same parameters"):
        run_sweep(jobs + jobs[:1], toy_run, tmp_path / "s", progress=False)
    assert not (tmp_path / "s").exists()
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("x\n")
    with pytest.raises(OutputError):
        run_sweep(jobs, toy_run, tmp_path / "other", progress=False)
    assert os.listdir(tmp_path / "other") == ["notes.txt"]


# ------------------------------------------------------------------------------------------------ twin scenario sweep
NCAP = REPO / "assets" / "ncap" / "OpenSCENARIO" / "NCAP" / "CA-FC_2026"


def _variation(folder: Path, speeds=("20", "40")) -> Path:
    """A two-run variation of the vendored CPNCO scenario (ego speed only)."""
    elements = "".join(f'<Element value="{v}"/>' for v in speeds)
    path = folder / "two.xosc"
    path.write_text(
        '<?xml version="1.0" encoding="utf-8"?>\n<OpenSCENARIO>'
        '<FileHeader revMajor="1" revMinor="3" date="2026-01-01T00:00:00" description="test" author="test"/>'
        f'<ParameterValueDistribution><ScenarioFile filepath="{NCAP / "CPNCO.xosc"}"/><Deterministic>'
        f'<DeterministicSingleParameterDistribution parameterName="Ego_speed_kph"><DistributionSet>{elements}'
        '</DistributionSet></DeterministicSingleParameterDistribution></Deterministic>'
        '</ParameterValueDistribution></OpenSCENARIO>\n')
    return path


def _snapshot(root: Path) -> list:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.mark.parametrize("args, option", [
    (["--workers", "0"], "--workers"),
    (["--workers", "1.5"], "--workers"),
    (["--backend", "dask"], "--backend"),
    (["--ray-address", "127.0.0.1:6379"], "--ray-address"),          # needs --backend ray
    (["--threads-per-run", "0"], "--threads-per-run"),
    (["--threads-per-run", "1.5"], "--threads-per-run"),
    (["--threads-per-run", "2000"], "--threads-per-run"),
    (["--perception", "lidar"], "--perception"),
    (["--seed", "-1"], "--seed"),
    (["--out", "unrelated"], "--out"),
    (["<concrete>"], "VARIATION"),                                    # a concrete scenario, not a variation
    (["<missing>"], "VARIATION"),
])
def test_sweep_command_refuses_bad_input_in_one_line_with_exit_2(tmp_path, monkeypatch, args, option):
    from click.testing import CliRunner

    from twin.cli import main
    monkeypatch.chdir(tmp_path)
    (tmp_path / "unrelated").mkdir()
    (tmp_path / "unrelated" / "keep.txt").write_text("x\n")
    variation = _variation(tmp_path)
    given = {"<concrete>": str(NCAP / "CPNCO.xosc"), "<missing>": str(tmp_path / "no.xosc")}
    argv = [given.get(a, a) for a in args]
    if not any(a.endswith(".xosc") for a in argv):
        argv.append(str(variation))
    if "--out" not in argv:
        argv += ["--out", "new-sweep"]
    before = _snapshot(tmp_path)
    res = CliRunner().invoke(main, ["scenario", "sweep", *argv], catch_exceptions=False)
    err = res.stderr.strip()
    assert res.exit_code == 2, res.output
    assert err and "\n" not in err and option in err and "Traceback" not in err, err
    assert _snapshot(tmp_path) == before


def test_threads_per_run_has_the_thread_budgets_range():
    from perception.threads import MAX_THREADS
    from twin.cli.sweep import THREADS_PER_RUN_MAX
    assert THREADS_PER_RUN_MAX == MAX_THREADS


def test_sweep_command_runs_a_variation_and_resumes_it(tmp_path):
    from click.testing import CliRunner

    from twin.cli import main
    variation = _variation(tmp_path)
    out = tmp_path / "sweep"
    argv = ["scenario", "sweep", str(variation), "--perception", "noisy", "--seed", "3", "--no-progress",
            "--out", str(out)]
    res = CliRunner().invoke(main, argv, catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert "2 ok, 0 errors (2 run now, 0 kept from before)" in res.stdout
    rows = _table(out)
    assert [r["param.Ego_speed_kph"] for r in rows] == ["20", "40"] and {r["status"] for r in rows} == {"ok"}
    assert all(r["verdict.scenario_id"] == "CPNCO" for r in rows) and "wall_time_s" not in rows[0]
    assert all((out / "runs" / r["job_id"] / "metrics.json").is_file() for r in rows)
    res = CliRunner().invoke(main, argv, catch_exceptions=False)
    assert res.exit_code == 0 and "(0 run now, 2 kept from before)" in res.stdout, res.output
    assert _table(out) == rows


def test_sweep_grades_with_the_calculator_and_report_joins_sweeps(tmp_path):
    from click.testing import CliRunner

    from twin.cli import main
    variation = _variation(tmp_path)
    out = tmp_path / "sweep"
    res = CliRunner().invoke(main, ["scenario", "sweep", str(variation), "--no-progress", "--out", str(out)],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert "Euro NCAP calculator: pedestrian & cyclist" in res.stdout and (out / "report.html").is_file()
    html = (out / "report.html").read_text()
    assert "CPNCO" in html and "data:image/png;base64," in html and "src=\"http" not in html
    assert (out / "grading" / "ca_filled.xlsx").is_file()
    rep = tmp_path / "report"
    res = CliRunner().invoke(main, ["scenario", "report", str(out), str(out), "--out", str(rep)],
                             catch_exceptions=False)
    assert res.exit_code == 0 and "4 runs graded" in res.stdout, res.output
    assert (rep / "report.html").is_file() and (rep / ".twin-run").is_file()
    res = CliRunner().invoke(main, ["scenario", "report", str(tmp_path), "--out", str(tmp_path / "r2")])
    assert res.exit_code == 2 and not (tmp_path / "r2").exists()
