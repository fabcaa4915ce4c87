"""Parameter sweeps: many runs of one picklable run function, on a local process pool or on Ray.

A sweep is a list of :class:`Job` (parameters and keyword arguments of one run) and a run function
called as ``run_fn(params=job.params, out=folder, **job.kwargs)``, which writes its own outputs into
``folder`` and returns a flat, JSON-able dictionary of metrics and verdicts (the signature of
``twin.scenarios.ncap.runner.run_concrete``). :func:`run_sweep` runs every job and writes::

    OUT/.twin-run                the marker of a twin output folder (a sweep folder may be resumed)
    OUT/sweep.json               the sweep: run function, backend, workers, every job (in order)
    OUT/runs/<job_id>/           one folder per finished run, renamed into place when complete
        result.json              job id, parameters, keyword arguments, status (ok/error), error, metrics
        error.txt                the traceback of a run that raised (status error)
        …                        whatever the run function wrote
    OUT/results.parquet          one row per finished run, in the jobs' order: job_id, status, error,
    OUT/results.csv              param.<name> for each parameter, then the metrics (nested keys joined by ".")

Design notes:

- **Resumable.** A run folder appears only when complete (:func:`twin.artifacts.atomic_output_dir`), so a
  ``result.json`` is always whole. On a re-run, a job whose folder holds a ``result.json`` with status ok
  and the same parameters and keyword arguments is skipped; a run that ended in an error is run again
  (``retry_errors=False`` keeps it). SIGINT and SIGTERM stop the sweep: the runs in flight remove their
  temporary folders, the table is written for the runs finished so far, and the signal's exit follows
  (:class:`twin.artifacts.Terminated`, status 143, for SIGTERM). Hidden temporary folders left by a
  killed process (SIGKILL) are removed when the sweep starts again.
- **Errors.** A run that raises is recorded (status ``error``, ``error`` = ``"Type: message"``, the
  traceback in ``error.txt``) and the sweep goes on. A worker process that dies records an error for the
  runs it took down, without a folder, so that they run again on a resume.
- **Backends.** ``local``: ``workers == 1`` runs in this process; more use a
  :class:`concurrent.futures.ProcessPoolExecutor` with the ``forkserver`` start method (``spawn`` where
  there is none): MuJoCo's GL contexts and torch do not survive ``fork``. ``ray``: ``ray.init(address=…)``
  joins a running cluster, or without an address starts a local one with ``num_cpus=workers``, no
  dashboard and every server on the loopback address (Ray then treats this machine as a single-node
  cluster, ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``); each run is a ``ray.remote`` task. The result of a
  run depends only on its job (its seed), so both backends give the same table, row for row.
- **Threads.** Each run gets a thread budget (:mod:`perception.threads`), by default the usable cores split
  over the workers: the worker's initializer (pool), the task (Ray, whose ``num_cpus`` is the budget) or the
  sweep itself (one worker) applies it before the run renders or loads a model, so two workers on two cores
  run one detector thread and one rasterizer each instead of four or more each. The budget changes no
  result (the table is identical for every worker count).
- **Order.** Rows follow the jobs' order, whatever order the runs finish in. The table is refreshed as
  runs finish (at most every :data:`TABLE_REFRESH_S` seconds) and written once more at the end, each time
  atomically.
"""
from __future__ import annotations

import hashlib
import json
import math
import multiprocessing
import os
import re
import shutil
import sys
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Literal, Mapping, Optional, Sequence

from perception.threads import MAX_THREADS, apply_thread_budget, split_cores
from twin.artifacts import (RUN_MARKER, OutputError, Terminated, atomic_output_dir, atomic_output_file, check_output_dir,
                            install_sigterm_handler, write_json)

BACKENDS = ("local", "ray")
"""The sweep backends."""
RESULT_FILE = "result.json"
"""The record of one finished run, in its folder."""
ERROR_FILE = "error.txt"
"""The traceback of a run that raised, in its folder."""
TABLE_REFRESH_S = 2.0
"""Shortest time between two refreshes of the results table while runs finish, s."""
PARAM_PREFIX = "param."
"""Prefix of the parameter columns of the results table."""
KEY_LENGTH = 10
"""Hexadecimal digits of a job's hash."""
_SLUG_MAX = 48
_POOL_WORKER = False         # set in pool worker processes: an interruption ends the process


# ================================================================================================ jobs
def _plain(value: Any) -> Any:
    """``value`` as plain JSON data: numpy scalars and arrays, tuples and paths converted, NaN and ±inf None."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):   # numpy scalar or array
        return _plain(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"{value!r} ({type(value).__name__}) is not JSON data")


def _canonical(value: Any) -> str:
    return json.dumps(_plain(value), sort_keys=True, separators=(",", ":"), allow_nan=False)


def _slug_value(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


@dataclass(frozen=True)
class Job:
    """One run of a sweep.

    Parameters
    ----------
    params : mapping
        The run's parameters (JSON data: numbers, strings, booleans, lists), passed as ``params=``; they
        are the ``param.*`` columns of the table.
    kwargs : mapping
        Further keyword arguments of the run function (scenario file, perception, seed …), JSON data or
        paths. Part of the job's identity: the same parameters with another seed are another job.
    label : str, optional
        Readable start of the job id (default: the parameters as ``name=value`` pairs).

    Notes
    -----
    :attr:`key` is a short hash of the parameters and keyword arguments; :attr:`job_id`, the run's folder
    name, is the label (letters, digits and ``.=_+-`` only, at most 48 characters) and the key. Both are
    stable: the same job has the same id in every sweep.
    """

    params: Mapping[str, Any]
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    label: Optional[str] = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", _plain(dict(self.params)))
        object.__setattr__(self, "kwargs", dict(self.kwargs))
        _canonical(self.kwargs)          # refuse what is not JSON data now, not in a worker

    @property
    def key(self) -> str:
        """Short hash of the parameters and keyword arguments (:data:`KEY_LENGTH` hex digits)."""
        text = _canonical({"params": self.params, "kwargs": self.kwargs})
        return hashlib.sha256(text.encode()).hexdigest()[:KEY_LENGTH]

    @property
    def job_id(self) -> str:
        """The run's folder name: a readable label and :attr:`key`, e.g. ``speed=8.3_gap=30-1a2b3c4d5e``."""
        label = self.label if self.label is not None else \
            "_".join(f"{k}={_slug_value(v)}" for k, v in self.params.items())
        slug = re.sub(r"[^A-Za-z0-9.=_+-]+", "-", label).strip("-.")[:_SLUG_MAX].rstrip("-.")
        return f"{slug}-{self.key}" if slug else self.key

    def record_matches(self, record: Mapping[str, Any]) -> bool:
        """Whether a ``result.json`` record belongs to this job (same id, parameters and keyword arguments)."""
        return (record.get("job_id") == self.job_id and record.get("params") == self.params
                and record.get("kwargs") == _plain(self.kwargs))


# ================================================================================================ one run
def _error_record(job: Job, err: BaseException, wall_s: float = 0.0) -> dict:
    return {"job_id": job.job_id, "key": job.key, "params": job.params, "kwargs": _plain(job.kwargs),
            "status": "error", "error": {"type": type(err).__name__, "message": " ".join(str(err).split())},
            "metrics": {}, "wall_s": wall_s}


def execute(run_fn: Callable[..., Mapping[str, Any]], job: Job, runs_dir: Path) -> dict:
    """Run one job into ``runs_dir/<job_id>`` (atomically) and return its record (also its ``result.json``).

    Parameters
    ----------
    run_fn : callable
        ``run_fn(params=…, out=folder, **kwargs) -> dict`` of metrics and verdicts.
    job : Job
        The job.
    runs_dir : Path
        The sweep's ``runs`` folder.

    Returns
    -------
    dict
        ``job_id``, ``key``, ``params``, ``kwargs``, ``status`` (``ok`` or ``error``), ``error`` (None or
        ``{"type", "message"}``), ``metrics`` (plain JSON data; NaN and ±inf become None), ``wall_s``.

    Notes
    -----
    An exception of the run function (any :class:`Exception`) is recorded, its traceback written to
    ``error.txt``. An interruption (SIGINT, SIGTERM) removes the temporary folder and propagates; in a
    pool worker it then ends the process at once, so that it takes no further job.
    """
    t0 = time.perf_counter()
    try:
        with atomic_output_dir(Path(runs_dir) / job.job_id, option="--out", tool="twin sweep") as tmp:
            try:
                metrics = run_fn(params=dict(job.params), out=tmp, **job.kwargs)
                if not isinstance(metrics, Mapping):
                    raise TypeError(f"the run function returned {type(metrics).__name__}, not a dict of metrics")
                record = {"job_id": job.job_id, "key": job.key, "params": job.params, "kwargs": _plain(job.kwargs),
                          "status": "ok", "error": None, "metrics": _plain(metrics)}
            except Exception as err:     # noqa: BLE001 - a failing run is a result, not the sweep's end
                (tmp / ERROR_FILE).write_text(traceback.format_exc())
                record = _error_record(job, err)
            record["wall_s"] = time.perf_counter() - t0
            write_json(tmp / RESULT_FILE, record)
    except OutputError as err:            # the run's folder is taken by something else: recorded, not written
        return _error_record(job, err, time.perf_counter() - t0)
    except (KeyboardInterrupt, Terminated):
        if _POOL_WORKER:
            os._exit(130)
        raise
    return record


def load_record(folder: Path, job: Job) -> Optional[dict]:
    """The ``result.json`` record of a finished run of ``job`` in ``folder``, or None (missing, unreadable,
    or another job's)."""
    try:
        record = json.loads((Path(folder) / RESULT_FILE).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("status") not in ("ok", "error") or not job.record_matches(record):
        return None
    return record


# ================================================================================================ table
def _flatten(metrics: Mapping[str, Any], prefix: str = "") -> dict:
    out: dict = {}
    for k, v in metrics.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, name + "."))
        elif isinstance(v, list):
            out[name] = json.dumps(v)
        else:
            out[name] = v
    return out


def record_row(record: Mapping[str, Any]) -> dict:
    """One table row of a run record: ``job_id``, ``status``, ``error``, ``param.*``, then the metrics."""
    err = record.get("error")
    row = {"job_id": record["job_id"], "status": record["status"],
           "error": f"{err['type']}: {err['message']}" if err else None}
    row.update(_flatten(record.get("params", {}), PARAM_PREFIX))
    for k, v in _flatten(record.get("metrics", {})).items():
        row[k if k not in row else f"metric.{k}"] = v
    return row


def rows_table(rows: Sequence[Mapping[str, Any]]):
    """A :class:`pyarrow.Table` of the rows (columns in order of first appearance; a column whose values
    have no common type holds their JSON text)."""
    import pyarrow as pa
    columns: dict[str, list] = {"job_id": [], "status": [], "error": []}
    for row in rows:
        for k in row:
            columns.setdefault(k, [])
    arrays = {}
    for name in columns:
        values = [row.get(name) for row in rows]
        kinds = {type(v) for v in values if v is not None}
        if name in ("job_id", "status", "error") or not kinds:
            arrays[name] = pa.array(values, type=pa.string())
        elif kinds <= {int, float} and bool not in kinds:
            arrays[name] = pa.array([None if v is None else (float(v) if float in kinds else v) for v in values])
        elif len(kinds) == 1:
            arrays[name] = pa.array(values)
        else:
            arrays[name] = pa.array([None if v is None else json.dumps(v) for v in values], type=pa.string())
    return pa.table(arrays)


def write_tables(out: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    """Write ``results.parquet`` and ``results.csv`` into ``out``, each atomically."""
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq
    table = rows_table(rows)
    with atomic_output_file(Path(out) / "results.parquet") as tmp:
        pq.write_table(table, tmp)
    with atomic_output_file(Path(out) / "results.csv") as tmp:
        pcsv.write_csv(table, tmp)


# ================================================================================================ backends
def _pool_init(threads: int) -> None:
    global _POOL_WORKER
    _POOL_WORKER = True
    apply_thread_budget(threads)
    install_sigterm_handler()


def _execute_with_budget(threads: int, run_fn, job: Job, runs_dir: Path) -> dict:
    """:func:`execute` after giving this process ``threads`` threads (a Ray task's body; its ``num_cpus``)."""
    apply_thread_budget(threads)
    return execute(run_fn, job, runs_dir)


def _mp_context():
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def _stop_processes(processes) -> None:
    for p in processes:
        if p.is_alive():
            p.terminate()
    deadline = time.monotonic() + 10.0
    for p in processes:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()
            p.join(1.0)


def _run_in_process(run_fn, jobs, todo, runs_dir, workers, threads) -> Iterator[tuple[int, dict]]:
    apply_thread_budget(threads)
    for i in todo:
        yield i, execute(run_fn, jobs[i], runs_dir)


def _run_pool(run_fn, jobs, todo, runs_dir, workers, threads) -> Iterator[tuple[int, dict]]:
    ex = ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=_mp_context(), initializer=_pool_init,
                             initargs=(int(threads),))
    futures = {}
    try:
        futures = {ex.submit(execute, run_fn, jobs[i], runs_dir): i for i in todo}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in sorted(done, key=futures.get):
                i = futures[fut]
                try:
                    record = fut.result()
                except Exception as err:    # noqa: BLE001 - a dead worker, an unpicklable result …
                    record = _error_record(jobs[i], err)
                yield i, record
    except BaseException:
        for fut in futures:
            fut.cancel()
        _stop_processes(list(getattr(ex, "_processes", {}).values()))
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown(wait=True)


def _loopback_ray() -> None:
    """Make a local Ray cluster started from here bind the loopback address only."""
    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"      # read by Ray at import, here and in its processes
    if "ray" in sys.modules:
        from ray._private import ray_constants
        ray_constants.ENABLE_RAY_CLUSTER = False


def _ray_init(workers: int, ray_address: Optional[str], threads: int = 1) -> bool:
    """Join the cluster at ``ray_address`` or start a local one of ``workers × threads`` CPUs; whether this
    call started it."""
    if ray_address is None:
        _loopback_ray()
    import ray
    if ray.is_initialized():
        return False
    if ray_address is not None:
        ray.init(address=ray_address, log_to_driver=False, configure_logging=False)
    else:
        ray.init(num_cpus=workers * threads, include_dashboard=False, log_to_driver=False, configure_logging=False)
    return True


def _run_ray(run_fn, jobs, todo, runs_dir, workers, threads, ray_address=None) -> Iterator[tuple[int, dict]]:
    import ray
    started = _ray_init(workers, ray_address, threads)
    refs: dict = {}
    try:
        task = ray.remote(num_cpus=threads, max_retries=0)(_execute_with_budget)
        refs = {task.remote(threads, run_fn, jobs[i], runs_dir): i for i in todo}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                i = refs[ref]
                try:
                    record = ray.get(ref)
                except Exception as err:    # noqa: BLE001 - a dead worker, a task error
                    record = _error_record(jobs[i], err)
                yield i, record
    except BaseException:
        for ref in refs:
            try:
                ray.cancel(ref, force=True)
            except Exception:          # noqa: BLE001 - finished already
                pass
        raise
    finally:
        if started:
            ray.shutdown()


# ================================================================================================ NCAP runs
TIMING_KEYS = ("wall_time_s",)
"""Metrics of a run that are wall-clock timings: kept in its folder, left out of the table (which then
depends only on the jobs)."""


def ncap_run(params: dict, out: Path, scenario_file: str, perception: str = "truth", aeb: bool = True,
             seed: int = 0, controller: str | None = None, models: dict | None = None,
             vru: bool = True) -> dict:
    """One concrete Euro NCAP run of a sweep: ``run_concrete`` and its verdict, as one flat dictionary.

    Parameters
    ----------
    params : dict
        One combination of the variation's parameters.
    out : Path
        The run's folder (``metrics.json``, ``verdict.json``, ``trace.csv``, ``summary.png``).
    scenario_file : str
        The base scenario.
    perception, aeb, seed, controller, vru
        As :func:`twin.scenarios.ncap.runner.run_concrete` (``vru=False``: the pedestrian removed, ``--no-vru``).
    models : dict, optional
        The camera's models (:meth:`twin.sensors.models.ModelChoice.as_dict`, with the files' sha256); each
        worker process loads them once. Default: the shipped ones.

    Returns
    -------
    dict
        The run's metrics without :data:`TIMING_KEYS`, and its verdict under ``verdict``.
    """
    from twin.scenarios.ncap.runner import run_concrete, verdict_of
    if models is not None:
        _check_model_files(models)
    metrics = run_concrete(scenario_file, params, perception=perception, aeb=aeb, seed=seed, out=out,
                           controller=controller, models=models, **({} if vru else {"vru": False}))
    row = {k: v for k, v in metrics.items() if k not in TIMING_KEYS}
    row["verdict"] = {k: v for k, v in verdict_of(metrics).items() if k != "models"}   # once per row: models.*
    return row


def _check_model_files(models: dict) -> None:
    """Refuse to run when a model file's sha256 is not the one the sweep was started with."""
    from perception.model_info import file_sha256
    for role in ("detector", "box3d"):
        path, want = models.get(role), models.get(f"{role}_sha256")
        if path and want and Path(path).is_file() and file_sha256(path) != want:
            raise RuntimeError(f"{role} weights {path} changed since the sweep started (sha256 {want[:12]}…)")


# ================================================================================================ the sweep
@dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    out : Path
        The sweep folder.
    jobs : list of Job
        The jobs, in order.
    records : list of dict or None
        Each job's record (``result.json``), None where the run did not finish.
    ran, skipped : int
        Runs done by this call, and runs found finished and skipped.
    """

    out: Path
    jobs: list
    records: list
    ran: int
    skipped: int

    @property
    def rows(self) -> list[dict]:
        """The table rows (finished runs, in the jobs' order)."""
        return [record_row(r) for r in self.records if r is not None]

    @property
    def n_ok(self) -> int:
        """Runs finished with status ok."""
        return sum(1 for r in self.records if r is not None and r["status"] == "ok")

    @property
    def n_error(self) -> int:
        """Runs finished with status error."""
        return sum(1 for r in self.records if r is not None and r["status"] == "error")

    @property
    def parquet(self) -> Path:
        """``results.parquet``."""
        return self.out / "results.parquet"

    @property
    def csv(self) -> Path:
        """``results.csv``."""
        return self.out / "results.csv"


def _fn_name(fn: Callable) -> str:
    return f"{getattr(fn, '__module__', '?')}:{getattr(fn, '__qualname__', repr(fn))}"


def _remove_stale(runs_dir: Path) -> None:
    """Remove hidden temporary folders a killed run left in ``runs_dir``."""
    for p in runs_dir.glob(".*"):
        if p.name.endswith((".partial", ".old")) or ".partial." in p.name:
            shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)


def prepare_out(out: Path, option: str = "--out") -> Path:
    """Check ``out`` (new, empty, or a previous run such as an earlier sweep) and make it a sweep folder.

    Parameters
    ----------
    out : Path
        The sweep folder.
    option : str
        The option named in a refusal.

    Returns
    -------
    Path
        ``out``; it now exists with :data:`twin.artifacts.RUN_MARKER` and a ``runs`` folder.

    Raises
    ------
    twin.artifacts.OutputError
        When ``out`` is refused (:func:`twin.artifacts.check_output_dir`).
    """
    out = check_output_dir(out, option)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    marker = out / RUN_MARKER
    if not marker.is_file():
        write_json(marker, {"tool": "twin sweep", "time": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
    _remove_stale(out / "runs")
    return out


def run_sweep(jobs: Sequence[Job], run_fn: Callable[..., Mapping[str, Any]], out: Path, workers: int = 1,
              backend: Literal["local", "ray"] = "local", ray_address: Optional[str] = None,
              progress: bool = True, retry_errors: bool = True, meta: Optional[Mapping[str, Any]] = None,
              threads_per_run: Optional[int] = None) -> SweepResult:
    """Run every job (skipping those already finished in ``out``) and write the results table.

    Parameters
    ----------
    jobs : sequence of Job
        The runs, in the table's order; their ids must be distinct.
    run_fn : callable
        A picklable (module-level) function ``run_fn(params=…, out=folder, **kwargs) -> dict``.
    out : Path
        The sweep folder: new, empty, or an earlier sweep to resume (see the module notes).
    workers : int
        Runs at a time (local: worker processes, 1 = this process; ray: ``num_cpus`` of a local cluster).
    backend : {"local", "ray"}
        Where the runs go.
    ray_address : str, optional
        A running Ray cluster to join (``"auto"``, ``"host:port"``); None starts a local one.
    progress : bool
        Show a progress bar on stderr.
    retry_errors : bool
        Run again the jobs whose earlier run ended in an error.
    meta : mapping, optional
        What else identifies the sweep (e.g. ``models``: the weights' records), written into ``sweep.json``.
    threads_per_run : int, optional
        The thread budget of each run (:mod:`perception.threads`: torch, onnxruntime, OpenMP, llvmpipe) and
        the ``num_cpus`` of each Ray task. Default: this machine's usable cores split over ``workers``
        (:func:`perception.threads.split_cores`; 2 cores and 2 workers: 1 each, 1 worker: 2).

    Returns
    -------
    SweepResult
        The records, in the jobs' order.

    Raises
    ------
    ValueError
        For an unknown backend, ``workers < 1``, a ``ray_address`` with the local backend, or two jobs with
        the same id.
    twin.artifacts.OutputError
        When ``out`` is refused.
    """
    jobs = list(jobs)
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r}: allowed {', '.join(BACKENDS)}")
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ValueError(f"workers={workers!r}: allowed an integer ≥ 1")
    if ray_address is not None and backend != "ray":
        raise ValueError("ray_address applies to backend='ray' only")
    if not all(isinstance(j, Job) for j in jobs):
        raise TypeError("jobs must be Job instances")
    threads = split_cores(int(workers)) if threads_per_run is None else threads_per_run
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= MAX_THREADS:
        raise ValueError(f"threads_per_run={threads!r}: allowed integer range [1, {MAX_THREADS}]")
    ids = [j.job_id for j in jobs]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise ValueError(f"two jobs have the id {dup!r} (the same parameters and keyword arguments)")
    out = prepare_out(Path(out))
    runs_dir = out / "runs"
    install_sigterm_handler()
    with atomic_output_file(out / "sweep.json") as tmp:
        write_json(tmp, {"run_fn": _fn_name(run_fn), "backend": backend, "workers": int(workers),
                         "threads_per_run": threads, "ray_address": ray_address, **_plain(dict(meta or {})), "jobs": [
                             {"job_id": j.job_id, "params": j.params, "kwargs": _plain(j.kwargs)} for j in jobs]})
    records: list = [None] * len(jobs)
    for i, job in enumerate(jobs):
        rec = load_record(runs_dir / job.job_id, job)
        if rec is not None and (rec["status"] == "ok" or not retry_errors):
            records[i] = rec
    todo = [i for i, r in enumerate(records) if r is None]
    skipped = len(jobs) - len(todo)
    result = SweepResult(out=out, jobs=jobs, records=records, ran=0, skipped=skipped)

    from tqdm import tqdm
    if not todo:
        write_tables(out, result.rows)
        return result
    if backend == "ray":
        runner = _run_ray(run_fn, jobs, todo, runs_dir, int(workers), threads, ray_address)
    elif workers == 1:
        runner = _run_in_process(run_fn, jobs, todo, runs_dir, 1, threads)
    else:
        runner = _run_pool(run_fn, jobs, todo, runs_dir, int(workers), threads)
    last_write = time.monotonic()
    bar = tqdm(total=len(jobs), initial=skipped, desc="sweep", unit="run", file=sys.stderr, disable=not progress,
               dynamic_ncols=True)
    try:
        for i, record in runner:
            records[i] = record
            result.ran += 1
            bar.update(1)
            if record["status"] == "error":
                bar.set_postfix(errors=result.n_error, refresh=False)
            if time.monotonic() - last_write >= TABLE_REFRESH_S:
                write_tables(out, result.rows)
                last_write = time.monotonic()
    finally:
        runner.close()
        bar.close()
        write_tables(out, result.rows)
    return result


def previous_meta(out: Path) -> Optional[dict]:
    """The ``sweep.json`` of an earlier sweep in ``out`` (None when there is none or it cannot be read)."""
    try:
        data = json.loads((Path(out) / "sweep.json").read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


__all__ = ["Job", "SweepResult", "previous_meta", "run_sweep", "ncap_run", "execute", "load_record", "record_row", "rows_table", "write_tables",
           "prepare_out", "BACKENDS"]
