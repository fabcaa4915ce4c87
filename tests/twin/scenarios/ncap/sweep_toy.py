"""A toy run function for the sweep tests (importable by worker processes), and a sweep script.

``python -m tests.twin.scenarios.ncap.sweep_toy OUT N WORKERS BACKEND DELAY_S [FAIL_ON]`` runs
:func:`toy_jobs` (``N`` jobs) with :func:`toy_run` into ``OUT``; the tests interrupt it.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from twin.scenarios.ncap.sweep import Job, declare_inputs, run_sweep


def toy_run(params: dict, out: Path, seed: int = 0, delay_s: float = 0.0, fail_on: int | None = None,
            calls: str | None = None) -> dict:
    """A deterministic stand-in for a scenario run.

    Parameters
    ----------
    params : dict
        ``i`` (an index) and ``speed`` (m/s).
    out : Path
        The run's folder; ``trace.csv`` is written there.
    seed : int
        Seed of the run's noise (drawn from ``[seed, i]``).
    delay_s : float
        Sleep before returning, s (to interrupt a sweep mid-way).
    fail_on : int, optional
        Raise ``RuntimeError`` for this ``i``.
    calls : str, optional
        File to which ``i`` is appended at each call (to count what ran).

    Returns
    -------
    dict
        Metrics and a verdict.
    """
    i = int(params["i"])
    if calls:
        with open(calls, "a") as fh:
            fh.write(f"{i}\n")
    if delay_s:
        time.sleep(delay_s)
    if fail_on is not None and i == fail_on:
        raise RuntimeError(f"toy run {i} failed on purpose")
    rng = np.random.default_rng([seed, i])
    noise = rng.normal(size=5)
    np.savetxt(out / "trace.csv", noise, delimiter=",")
    speed = float(params["speed"])
    gap = 10.0 - 0.5 * speed + float(noise[0])
    return {"final_gap_m": gap, "noise_mean": float(noise.mean()), "collision": bool(gap < 0),
            "verdict": "pass" if gap >= 0 else "fail", "impact_speed_mps": None if gap >= 0 else speed,
            "stats": {"n": 5, "pid": 0}}


def budget_run(params: dict, out: Path) -> dict:
    """The thread budget a run sees: :func:`perception.threads.thread_budget` and the libraries' variables."""
    from perception.threads import LIBRARY_ENV, thread_budget
    return {"budget": thread_budget(), **{k: os.environ.get(k) for k in LIBRARY_ENV}, "pid": os.getpid()}


def _data_references(path: Path, params: dict) -> list[Path]:
    """The files a data file of :func:`node_run` names, one a line, relative to its folder."""
    return [path.parent / line for line in path.read_text().split()]


@declare_inputs("data", references=_data_references)
def node_run(params: dict, out: Path, data: str, delay_s: float = 0.0, calls: str | None = None) -> dict:
    """A toy run that reads an input file tree and says where it ran (for the Ray cluster tests).

    Parameters
    ----------
    params : dict
        ``i`` (an index).
    out : Path
        The run's folder; ``copy.txt`` (the data file and what it references) and ``sub/where.json`` are
        written there.
    data : str
        A data file naming further files, one a line, relative to its folder (declared an input file, so the
        Ray backend ships it and them).
    delay_s : float
        Sleep before returning, s.
    calls : str, optional
        File to which ``i`` and the node id are appended when a call starts.

    Returns
    -------
    dict
        ``i``, ``text`` (the files' contents), ``data`` (the path read), ``node_id`` (the Ray node, or None
        outside Ray) and ``cache`` (``$TWIN_SWEEP_CACHE`` of the process).
    """
    i = int(params["i"])
    node = None
    try:
        import ray
        if ray.is_initialized():
            node = ray.get_runtime_context().get_node_id()
    except ImportError:
        pass
    if calls:
        with open(calls, "a") as fh:
            fh.write(f"{i} {node}\n")
    path = Path(data)
    text = path.read_text() + "".join((path.parent / line).read_text() for line in path.read_text().split())
    if delay_s:
        time.sleep(delay_s)
    (out / "copy.txt").write_text(text)
    (out / "sub").mkdir()
    (out / "sub" / "where.json").write_text(json.dumps({"data": str(data)}) + "\n")
    return {"i": i, "text": text, "data": str(data), "node_id": node, "cache": os.environ.get("TWIN_SWEEP_CACHE")}


def toy_jobs(n: int, **kwargs) -> list[Job]:
    """``n`` jobs of :func:`toy_run`, speeds 5, 6, …, with keyword arguments ``kwargs``."""
    return [Job({"i": i, "speed": 5.0 + 2.0 * i}, kwargs) for i in range(n)]


def main(argv: list[str]) -> int:
    """The sweep script (see the module docstring)."""
    out, n, workers, backend, delay = Path(argv[0]), int(argv[1]), int(argv[2]), argv[3], float(argv[4])
    fail_on = int(argv[5]) if len(argv) > 5 else None
    jobs = toy_jobs(n, delay_s=delay, fail_on=fail_on, calls=str(out.parent / "calls.log"))
    res = run_sweep(jobs, toy_run, out, workers=workers, backend=backend, progress=False)
    print(f"ran {res.ran} skipped {res.skipped} pid {os.getpid()}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
