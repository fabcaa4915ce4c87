"""Benchmarks. Each reports ratios against a raw baseline measured in the same process and run."""
from __future__ import annotations

import os
import platform
import statistics
import time

import mujoco

from twin.scenarios.braking import BrakeScenario, run_brake, scene_for
from twin.sim import Twin

PHYSICS_TARGETS = {"real_time_factor": 50.0, "overhead_ratio": 1.25}


def bench_physics(runs: int = 7) -> dict:
    """Paper scenario (truth perception) ``runs`` times after a warm-up, each followed by a raw ``mj_step`` loop.

    ``wall_time_s`` is the whole of :func:`~twin.scenarios.braking.run_brake` on the built twin: the reset,
    the pedestrian, controller and range source set up, the run loop (physics, the hooks, the trace) and
    the result (acceleration column, false-activation verdict). Medians over the runs:

    ``real_time_factor`` = simulated time / ``wall_time_s``;
    ``overhead_ratio`` = our run's ``wall_time_s`` / the wall time of the raw loop timed right after it
    (``mujoco.mj_step`` through the bindings on the same compiled model, from the same reset, for the same
    number of steps, nothing else in the loop);
    ``physics_over_raw_ratio`` = the run loop's own physics time (its batches of steps, each with the state read
    after it: ``stage_wall_s["physics_s"]``) / that raw loop's time. ``overhead_ratio`` minus it is the share of
    Python per tick (hooks, controller, trace) and the run's set-up.

    The raw loop does less than the run: nothing touches the car's inputs, so after the reset it coasts on
    its frictionless tire spheres (the constraint solver needs about a tenth fewer iterations than on the
    braking run's path), and it steps back to back with no Python in between to evict the caches. The
    run's steps also carry the tire and actuator model (a compiled kernel per step). Build and settle time is
    reported apart (``build_and_settle_s``).
    """
    cfg = BrakeScenario()
    t0 = time.perf_counter()
    twin = Twin(scene_for(cfg))
    build_s = time.perf_counter() - t0
    run_brake(cfg, twin)  # warm-up: compiled kernels, caches
    m, d = twin.model, twin.data
    walls, raw, ratios, physics_ratios = [], [], [], []
    sim_s = steps = 0
    for _ in range(runs):
        # ours and the raw loop alternate, so slow drift of the machine hits both alike
        r = run_brake(cfg, twin)
        sim_s = float(r.column("time_s")[-1])
        steps = int(round(sim_s / cfg.timestep_s))
        twin.reset(speed_mps=cfg.speed_mps)
        t = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(m, d)
        raw_s = time.perf_counter() - t
        walls.append(r.wall_time_s)
        raw.append(raw_s)
        ratios.append(r.wall_time_s / raw_s)
        physics_ratios.append(r.stage_wall_s["physics_s"] / raw_s)
    wall = statistics.median(walls)
    raw_wall = statistics.median(raw)
    ratio = statistics.median(ratios)
    rtf = sim_s / wall
    return {
        "scenario": cfg.model_dump(),
        "runs": runs,
        "sim_time_s": sim_s,
        "physics_steps": steps,
        "wall_time_s": wall,
        "wall_time_s_all": walls,
        "raw_mj_step_wall_time_s": raw_wall,
        "raw_mj_step_wall_time_s_all": raw,
        "real_time_factor": rtf,
        "raw_real_time_factor": sim_s / raw_wall,
        "overhead_ratio": ratio,
        "overhead_ratio_all": ratios,
        "physics_over_raw_ratio": statistics.median(physics_ratios),
        "physics_over_raw_ratio_all": physics_ratios,
        "us_per_step": wall / steps * 1e6,
        "raw_us_per_step": raw_wall / steps * 1e6,
        "build_and_settle_s": build_s,
        "targets": PHYSICS_TARGETS,
        "meets_targets": bool(rtf >= PHYSICS_TARGETS["real_time_factor"] and ratio <= PHYSICS_TARGETS["overhead_ratio"]),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "mujoco": mujoco.__version__,
                    "processor": platform.processor() or platform.machine()},
    }
