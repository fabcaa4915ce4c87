"""Benchmarks. Each reports ratios against a raw baseline measured in the same process and run."""
from __future__ import annotations

import os
import platform
import statistics
import time

import mujoco

from twin.scenarios.braking import BrakeScenario, run_brake, scene_for
from twin.sim import Twin

PHYSICS_TARGETS = {"real_time_factor": 50.0, "overhead_ratio": 2.0}


def bench_physics(runs: int = 5) -> dict:
    """Paper scenario (truth perception) ``runs`` times after a warm-up, then a raw ``mj_step`` loop.

    ``real_time_factor`` = simulated time / wall time of the run loop (median over runs);
    ``overhead_ratio`` = our wall time per physics step / raw ``mj_step`` wall time per step on the
    same compiled model, for the same number of steps.
    """
    cfg = BrakeScenario()
    t0 = time.perf_counter()
    twin = Twin(scene_for(cfg))
    build_s = time.perf_counter() - t0
    run_brake(cfg, twin)  # warm-up: compiled kernels, caches
    walls, sims = [], []
    for _ in range(runs):
        r = run_brake(cfg, twin)
        walls.append(r.wall_time_s)
        sims.append(float(r.column("time_s")[-1]))
    steps = int(round(sims[-1] / cfg.timestep_s))
    raw = []
    m, d = twin.model, twin.data
    for _ in range(runs):
        twin.reset(speed_mps=cfg.speed_mps)
        t = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(m, d)
        raw.append(time.perf_counter() - t)
    wall = statistics.median(walls)
    raw_wall = statistics.median(raw)
    rtf = sims[-1] / wall
    ratio = wall / raw_wall
    return {
        "scenario": cfg.model_dump(),
        "runs": runs,
        "sim_time_s": sims[-1],
        "physics_steps": steps,
        "wall_time_s": wall,
        "wall_time_s_all": walls,
        "raw_mj_step_wall_time_s": raw_wall,
        "raw_mj_step_wall_time_s_all": raw,
        "real_time_factor": rtf,
        "raw_real_time_factor": sims[-1] / raw_wall,
        "overhead_ratio": ratio,
        "us_per_step": wall / steps * 1e6,
        "raw_us_per_step": raw_wall / steps * 1e6,
        "build_and_settle_s": build_s,
        "targets": PHYSICS_TARGETS,
        "meets_targets": bool(rtf >= PHYSICS_TARGETS["real_time_factor"] and ratio <= PHYSICS_TARGETS["overhead_ratio"]),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "mujoco": mujoco.__version__,
                    "processor": platform.processor() or platform.machine()},
    }
