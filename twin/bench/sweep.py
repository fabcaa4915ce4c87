"""``twin bench sweep``: a parameter sweep on 1 and 2 workers and on Ray, in the same run.

``perception="noisy"`` (the default) is the physics-only sweep below; ``perception="camera"`` times camera
runs (:func:`camera_jobs`: one Euro NCAP CPNA case through the roof camera and the shipped detector, one
seed per job, so the jobs cost the same and two workers can split them evenly).

Each job is a braking run of the paper scenario at one test speed, repeated ``repeats`` times with noisy
perception (seeds 0 … repeats − 1) on one twin, so that a job costs about a second and the pool's start-up
is not all that is timed. The same jobs go through :func:`twin.scenarios.ncap.sweep.run_sweep` four times,
each into a fresh folder:

- ``local_1``: one worker, in this process (the baseline; modules and compiled kernels already loaded);
- ``local_2``: two worker processes (forkserver), started by the sweep and included in its time;
- ``ray_2``: a local Ray cluster with two CPUs, started before the timed sweep (its start-up is reported
  apart as ``ray_startup_s``);
- ``ray_2_cold``: the same with the cluster's start-up and shutdown inside the timed sweep.

Reported: wall time and runs per minute of each, ``speedup_2_workers`` = local_1 / local_2 wall time
(target ≥ 1.8 for physics and ≥ 1.7 for camera runs on two free cores), ``ray_overhead_ratio`` = ray_2 /
local_2 wall time, and whether the tables are identical row for row, leaving out the wall-clock columns
(:data:`WALL_CLOCK_SUFFIXES`). Each worker runs with its thread budget (:mod:`perception.threads`): the
one-worker legs with every core (a camera run then pipelines: it detects frame k while it renders frame
k+1), the two-worker legs with one thread each; each leg's ``threads_per_run`` records it.

The camera bench adds ``local_1_one_thread``: one worker held to one thread (a sequential camera loop), the
work of one of the two-worker legs' workers. ``scaling_2_workers_one_thread`` = its time / local_2's is how
close two workers come to twice one worker's throughput at the same per-run budget (2.0 when they do not
contend at all); ``speedup_2_workers`` is what a user sees going from ``--workers 1`` (which already uses
both cores through the pipelined loop) to ``--workers 2``. The camera's one-worker legs run in a fresh
process each (llvmpipe sizes its rasterizer pool once per process), their start-up timed with them.
"""
from __future__ import annotations

import os
import platform
import tempfile
import time
from pathlib import Path

SWEEP_TARGETS = {"speedup_2_workers": 1.8}
"""Targets of the physics-only sweep."""
CAMERA_SWEEP_TARGETS = {"speedup_2_workers": 1.7}
"""Targets of the camera sweep."""
CAMERA_SCENARIO = "assets/ncap/OpenSCENARIO/NCAP/CA-FC_2026/CPNA.xosc"
"""The camera jobs' scenario (repository-relative)."""
CAMERA_PARAMS = {"Scenario_ID": "CPNA", "Ego_speed_kph": "20", "ImpactLocation": "50", "VRU_finalSpeed_kph": "5",
                 "VRU_trajectoryOrientation": "1",
                 "RoadNetwork": "../../../OpenDRIVE/NCAP/StraightRoad_NCAP_noRoadmarks.xodr",
                 "LightingConditions": "Sunny"}
"""The camera jobs' concrete case: CPNA at 20 km/h, 50 % impact location, by day (a StandardRange cell)."""
WALL_CLOCK_SUFFIXES = ("wall_s", "wall_time_s", "_ms")
"""Table columns ending so are wall-clock timings, left out when tables are compared."""


def brake_job(params: dict, out: Path, repeats: int = 1) -> dict:
    """One job of the bench: the paper braking run at ``params["speed_mps"]``, ``repeats`` noisy seeds.

    Parameters
    ----------
    params : dict
        ``speed_mps``: the test speed, m/s.
    out : Path
        The run's folder (nothing is written there: the metrics go into the sweep's table).
    repeats : int
        Runs on one twin, perception noisy with seeds 0 … repeats − 1.

    Returns
    -------
    dict
        Simulated time, collisions, and the smallest and mean final gap over the repeats.
    """
    from twin.scenarios.braking import BrakeScenario, run_brake, scene_for
    from twin.sim import Twin
    base = BrakeScenario(speed_mps=float(params["speed_mps"]), perception="noisy")
    twin = Twin(scene_for(base))
    gaps, collisions, sim_s = [], 0, 0.0
    for seed in range(int(repeats)):
        r = run_brake(base.model_copy(update={"seed": seed}), twin)
        gaps.append(float(r.column("gap_m")[-1]))
        collisions += bool(r.collision)
        sim_s += float(r.column("time_s")[-1])
    return {"sim_time_s": sim_s, "collisions": collisions, "min_final_gap_m": min(gaps),
            "mean_final_gap_m": sum(gaps) / len(gaps)}


def _table(out: Path) -> list[dict]:
    import pyarrow.parquet as pq
    return [{k: v for k, v in row.items() if not k.endswith(WALL_CLOCK_SUFFIXES)}
            for row in pq.read_table(out / "results.parquet").to_pylist()]


def _sweep_counts(jobs, run_fn, out: Path, kw: dict) -> tuple[int, int]:
    from twin.scenarios.ncap.sweep import run_sweep
    res = run_sweep(jobs, run_fn, out, progress=False, **kw)
    return res.n_ok, res.n_error


def _in_fresh_process(jobs, run_fn, out: Path, kw: dict) -> tuple[int, int]:
    """``run_sweep`` in a new process (forkserver; its start-up is part of the leg's time); ``(ok, errors)``."""
    from concurrent.futures import ProcessPoolExecutor
    from twin.scenarios.ncap.sweep import _mp_context
    with ProcessPoolExecutor(max_workers=1, mp_context=_mp_context()) as ex:
        return ex.submit(_sweep_counts, jobs, run_fn, out, kw).result()


def camera_jobs(runs: int) -> list:
    """``runs`` jobs of :data:`CAMERA_PARAMS` with ``perception="camera"``, seeds 0 … runs − 1 (for ``ncap_run``)."""
    from twin.scenarios.ncap.sweep import Job
    scenario = str(Path(__file__).resolve().parents[2] / CAMERA_SCENARIO)
    return [Job(CAMERA_PARAMS, {"scenario_file": scenario, "perception": "camera", "seed": s}, label=f"seed={s}")
            for s in range(int(runs))]


def bench_sweep(runs: int = 8, repeats: int = 40, ray: bool = True, perception: str = "noisy") -> dict:
    """Time the same sweep of ``runs`` jobs with 1 and 2 local workers and on Ray (see the module notes).

    Parameters
    ----------
    runs : int
        Jobs (physics: test speeds evenly from 5 to 12 m/s; camera: seeds 0 … runs − 1).
    repeats : int
        Braking runs per job (physics only).
    ray : bool
        Also time the Ray backend.
    perception : {"noisy", "camera"}
        The physics-only sweep, or camera runs (:func:`camera_jobs`).

    Returns
    -------
    dict
        The bench report (JSON data).
    """
    from perception.threads import split_cores
    from twin.scenarios.ncap.sweep import Job, ncap_run, run_sweep
    if perception not in ("noisy", "camera"):
        raise ValueError(f"perception={perception!r}: allowed 'noisy' or 'camera'")
    camera = perception == "camera"
    if camera:
        jobs, run_fn = camera_jobs(runs), ncap_run
    else:
        speeds = [5.0 + 7.0 * i / max(1, runs - 1) for i in range(runs)]
        jobs = [Job({"speed_mps": round(v, 4)}, {"repeats": int(repeats)}) for v in speeds]
        run_fn = brake_job
    targets = CAMERA_SWEEP_TARGETS if camera else SWEEP_TARGETS
    legs: dict[str, dict] = {}
    tables: dict[str, list] = {}
    ray_startup_s = None
    with tempfile.TemporaryDirectory(prefix="twin-bench-sweep-") as tmp:
        def leg(name: str, fresh: bool = False, **kw) -> None:
            out = Path(tmp) / name
            t0 = time.perf_counter()
            if fresh:
                n_ok, n_error = _in_fresh_process(jobs, run_fn, out, kw)
            else:
                res = run_sweep(jobs, run_fn, out, progress=False, **kw)
                n_ok, n_error = res.n_ok, res.n_error
            wall = time.perf_counter() - t0
            legs[name] = {"wall_s": wall, "runs_per_min": 60.0 * len(jobs) / wall, "ok": n_ok,
                          "errors": n_error, "threads_per_run": kw.get("threads_per_run") or split_cores(kw["workers"]),
                          "load_avg_1min": os.getloadavg()[0], **{k: v for k, v in kw.items()}}
            tables[name] = _table(out)

        if camera:
            # each one-worker leg in a process of its own: llvmpipe sizes its rasterizer pool once per process
            leg("local_1", fresh=True, workers=1, backend="local")
            leg("local_1_one_thread", fresh=True, workers=1, backend="local", threads_per_run=1)
        else:
            leg("local_1", workers=1, backend="local")
        leg("local_2", workers=2, backend="local")
        if ray:
            from twin.scenarios.ncap.sweep import _ray_init
            import ray as ray_mod
            t0 = time.perf_counter()
            _ray_init(2, None, split_cores(2))
            ray_startup_s = time.perf_counter() - t0
            try:
                leg("ray_2", workers=2, backend="ray")
            finally:
                ray_mod.shutdown()
            if not camera:          # a camera run dwarfs the cluster's start-up: no cold leg
                leg("ray_2_cold", workers=2, backend="ray")
    names = list(tables)
    identical = all(tables[n] == tables[names[0]] for n in names)
    speedup = legs["local_1"]["wall_s"] / legs["local_2"]["wall_s"]
    scaling = (legs["local_1_one_thread"]["wall_s"] / legs["local_2"]["wall_s"]) if camera else None
    result = {
        "perception": perception, "runs": runs,
        **({"scenario": CAMERA_SCENARIO, "params": CAMERA_PARAMS, "seeds": list(range(runs))} if camera else
           {"repeats": repeats, "speeds_mps": [j.params["speed_mps"] for j in jobs],
            "sim_time_s": sum(r["sim_time_s"] for r in tables["local_1"])}),
        "legs": legs,
        "speedup_2_workers": speedup,
        "runs_per_min_1_worker": legs["local_1"]["runs_per_min"],
        "runs_per_min_2_workers": legs["local_2"]["runs_per_min"],
        "identical_tables": identical,
        **({"scaling_2_workers_one_thread": scaling} if camera else {}),
        "errors": sum(leg["errors"] for leg in legs.values()),
        "targets": targets,
        "meets_targets": bool(speedup >= targets["speedup_2_workers"] and identical
                              and not any(leg["errors"] for leg in legs.values())),
        "machine": {"cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0], "python": platform.python_version(),
                    "processor": platform.processor() or platform.machine()},
    }
    if ray:
        result.update({
            "ray_startup_s": ray_startup_s,
            "ray_overhead_ratio": legs["ray_2"]["wall_s"] / legs["local_2"]["wall_s"],
            "ray_overhead_s": legs["ray_2"]["wall_s"] - legs["local_2"]["wall_s"],
            **({} if camera else {"ray_cold_overhead_ratio": legs["ray_2_cold"]["wall_s"] / legs["local_2"]["wall_s"]}),
        })
    return result
