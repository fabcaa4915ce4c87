"""A process's thread budget: how many cores its renderer, detector and numeric libraries may use.

Every library the camera loop runs brings its own thread pool and, left alone, sizes it to every core of
the machine: onnxruntime's intra-op pool, torch's intra- and inter-op pools, OpenMP / MKL / OpenBLAS, and
Mesa llvmpipe's rasterizer threads. Two sweep workers on two cores then run four or more busy threads
each and spend their time descheduled. A *budget* is one number of threads per process:

- :func:`split_cores` gives each of ``workers`` processes its share of the cores this process may run on
  (``os.sched_getaffinity``), at least one;
- :func:`apply_thread_budget` sets the environment variables the libraries read when they load or create
  their pools (``OMP_NUM_THREADS``, ``MKL_NUM_THREADS``, ``OPENBLAS_NUM_THREADS``, ``LP_NUM_THREADS``, and
  :data:`THREADS_ENV` for this project's own sessions) and resizes the pools that are already loaded
  (torch, OpenCV);
- :func:`thread_budget` is what a detector uses for its onnxruntime session when no thread count is given.

Mesa reads ``LP_NUM_THREADS`` when a process creates its first llvmpipe screen, OpenMP when it loads:
apply the budget before the first render and before torch is imported for it to hold everywhere (the sweep
does it in each worker's initializer, a single run at start). Torch's inter-op pool can be sized only
before its first parallel work; later calls leave it as it is.

The budget does not change results: onnxruntime and torch split a convolution over its outputs, not over
its sums, so a detection is bit-identical with one thread or with two (tested in
``tests/perception/test_threads.py``).
"""
from __future__ import annotations

import os

THREADS_ENV = "MKZ_TWIN_THREADS"
"""Environment variable holding the process's thread budget (an integer ≥ 1); unset: every usable core."""
LIBRARY_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "LP_NUM_THREADS")
"""Environment variables of the numeric libraries and Mesa llvmpipe set by :func:`apply_thread_budget` (which
also sets ``OMP_WAIT_POLICY=PASSIVE`` unless the user set it: OpenMP threads sleep, not spin, between regions)."""
MAX_THREADS = 1024
"""Largest budget accepted."""


def usable_cpus() -> int:
    """The CPU cores this process may run on (``os.sched_getaffinity`` where the platform has it), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _check(threads, name: str = "threads") -> int:
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= MAX_THREADS:
        raise ValueError(f"{name}={threads!r}: allowed integer range [1, {MAX_THREADS}]")
    return threads


def split_cores(workers: int, cores: int | None = None) -> int:
    """Threads per process when ``workers`` processes share ``cores`` (default :func:`usable_cpus`).

    Parameters
    ----------
    workers : int
        Processes that run at once (≥ 1).
    cores : int, optional
        Cores they share (≥ 1).

    Returns
    -------
    int
        ``cores // workers``, at least 1 (more workers than cores: one thread each).
    """
    workers = _check(workers, "workers")
    cores = usable_cpus() if cores is None else _check(cores, "cores")
    return max(1, cores // workers)


def thread_budget() -> int:
    """This process's budget: :data:`THREADS_ENV` when it holds an integer in [1, 1024], else :func:`usable_cpus`."""
    raw = os.environ.get(THREADS_ENV, "").strip()
    if raw:
        try:
            return _check(int(raw))
        except ValueError:
            pass
    return usable_cpus()


def _library_env(threads: int) -> dict:
    """:data:`LIBRARY_ENV` for a budget of ``threads`` (llvmpipe: 0 extra rasterizer threads for one)."""
    return {"OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads), "OPENBLAS_NUM_THREADS": str(threads),
            "LP_NUM_THREADS": str(threads if threads > 1 else 0)}


def default_thread_env() -> dict:
    """Fill in the libraries' thread variables that are not set, from :func:`thread_budget` (a single run).

    Unlike :func:`apply_thread_budget` this keeps every variable the user (or a sweep worker) set, and loads
    nothing. The twin calls it right before MuJoCo is first imported (:func:`twin.gl.prepare_gl`), so a single
    run's renderer, OpenMP and the BLAS libraries size their pools to the cores the process may use (taskset, a
    container's CPU set), not to the machine's.

    Returns
    -------
    dict
        The variables this call set (name → value).
    """
    wanted = {**_library_env(thread_budget()), "OMP_WAIT_POLICY": "PASSIVE"}
    done = {k: v for k, v in wanted.items() if k not in os.environ}
    os.environ.update(done)
    return done


def apply_thread_budget(threads: int) -> dict:
    """Give this process ``threads`` threads: set the environment and resize the pools already loaded.

    Parameters
    ----------
    threads : int
        The budget, in [1, 1024].

    Returns
    -------
    dict
        What was set: ``threads``, ``env`` (variable → value), ``torch_threads`` (None when torch is not
        loaded), ``torch_interop_threads`` (None when not loaded or no longer settable).

    Notes
    -----
    ``LP_NUM_THREADS`` is the number of llvmpipe rasterizer threads *besides* the thread that renders; with a
    budget of 1 it is 0 (the rendering thread rasterizes), with more it is the budget.
    """
    import sys
    threads = _check(threads)
    env = {THREADS_ENV: str(threads), **_library_env(threads)}
    os.environ.update(env)
    # OpenMP's threads spin after each parallel region unless told to sleep: torch's 3D-box network then keeps
    # both cores busy between its layers, and the renderer and detector wait for them (measured: a camera run's
    # 3D-box stage 5.5 ms a frame on an idle machine, 120-220 ms with one other busy process). A user's own
    # setting is kept.
    env["OMP_WAIT_POLICY"] = os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    torch_threads = interop = None
    if "torch" in sys.modules:
        import torch
        torch.set_num_threads(threads)
        torch_threads = torch.get_num_threads()
        try:
            torch.set_num_interop_threads(threads)
            interop = threads
        except RuntimeError:          # parallel work has run already: the inter-op pool stays as it is
            interop = None
    if "cv2" in sys.modules:
        import cv2
        cv2.setNumThreads(threads)
    return {"threads": threads, "env": env, "torch_threads": torch_threads, "torch_interop_threads": interop}


__all__ = ["THREADS_ENV", "LIBRARY_ENV", "apply_thread_budget", "default_thread_env", "split_cores", "thread_budget", "usable_cpus"]
