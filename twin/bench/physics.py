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


def bench_physics(runs: int = 7) -> dict:
    """Paper scenario (truth perception) ``runs`` times after a warm-up, then a raw ``mj_step`` loop.

    ``real_time_factor`` = simulated time / wall time of the run loop (median over runs);
    ``overhead_ratio`` = median over runs of (our run's wall time / the wall time of a raw
    ``mj_step`` loop on the same compiled model for the same number of steps, timed right after it).
    Build and settle time is reported apart (``build_and_settle_s``).
    """
    cfg = BrakeScenario()
    t0 = time.perf_counter()
    twin = Twin(scene_for(cfg))
    build_s = time.perf_counter() - t0
    run_brake(cfg, twin)  # warm-up: compiled kernels, caches
    m, d = twin.model, twin.data
    walls, raw, ratios = [], [], []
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
        "us_per_step": wall / steps * 1e6,
        "raw_us_per_step": raw_wall / steps * 1e6,
        "build_and_settle_s": build_s,
        "targets": PHYSICS_TARGETS,
        "meets_targets": bool(rtf >= PHYSICS_TARGETS["real_time_factor"] and ratio <= PHYSICS_TARGETS["overhead_ratio"]),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "mujoco": mujoco.__version__,
                    "processor": platform.processor() or platform.machine()},
    }
