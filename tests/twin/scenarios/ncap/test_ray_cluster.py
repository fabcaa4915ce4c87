"""Ray sweeps across nodes (``twin.scenarios.ncap.sweep``, backend ray with ``ray_address``).

One loopback-only cluster for the module (:class:`ray.cluster_utils.Cluster`): a head of 0 CPUs and two
worker nodes of 1 CPU each, every node on 127.0.0.1, no dashboard, each worker node with its own input cache
(``TWIN_SWEEP_CACHE``), so that what a node reads came to it through Ray. The sweeps join it as the CLI's
``--ray-address 127.0.0.1:PORT`` does. Starting the cluster takes about 10 s on two cores.
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from ray.cluster_utils import Cluster  # noqa: E402

from tests.twin.scenarios.ncap.sweep_toy import node_run  # noqa: E402
from twin.scenarios.ncap import sweep  # noqa: E402
from twin.scenarios.ncap.sweep import RESULT_FILE, Job, run_sweep  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]
REPO = Path(__file__).resolve().parents[4]
LOST = {"NodeDiedError", "WorkerCrashedError", "ObjectLostError", "OwnerDiedError", "RayTaskError",
        "LocalRayletDiedError", "TaskUnschedulableError"}
"""What Ray raises for a task lost with its node."""
TEXT = "sub/ref.txt\nhello from the head\n"
"""What ``node_run`` reads from the input tree of :func:`_input_tree`."""


@dataclass
class LoopbackCluster:
    """The module's cluster, its two worker nodes and their caches."""

    cluster: Cluster
    nodes: list
    caches: list
    root: Path

    @property
    def address(self) -> str:
        return self.cluster.address

    def add_node(self, k: int):
        """A fresh worker node of 1 CPU on loopback, its cache ``cache-k``."""
        cache = self.root / f"cache-{k}"
        with _loopback_fallback():
            node = self.cluster.add_node(num_cpus=1, node_ip_address="127.0.0.1", env_vars=_node_env(cache))
        self.nodes.append(node)
        self.caches.append(cache)
        return node


@contextlib.contextmanager
def _loopback_fallback():
    """Ray's fallback IP in this process on loopback while nodes start (they ask for it to check versions)."""
    from ray._private import ray_constants
    saved = ray_constants.ENABLE_RAY_CLUSTER
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = saved


def _node_env(cache: Path | None) -> dict:
    """A node's environment: this checkout importable, no usage stats, Ray's fallback IP on loopback."""
    env = {"PYTHONPATH": os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p),
           "RAY_USAGE_STATS_ENABLED": "0", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
    if cache is not None:
        env[sweep.INPUT_CACHE_ENV] = str(cache)
    return env


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A loopback-only Ray cluster: head (0 CPUs) and two worker nodes of 1 CPU; always shut down."""
    root = tmp_path_factory.mktemp("ray_cluster")
    saved_env = os.environ.get("RAY_USAGE_STATS_ENABLED")
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    c = None
    try:
        with _loopback_fallback():
            c = Cluster(initialize_head=True, enable_token_auth=False, head_node_args={
                "node_ip_address": "127.0.0.1", "num_cpus": 0, "include_dashboard": False,
                "env_vars": _node_env(None)})
        lc = LoopbackCluster(c, [], [], root)
        lc.add_node(0)
        lc.add_node(1)
        c.wait_for_nodes()
        yield lc
    finally:
        ray.shutdown()
        if c is not None:
            c.shutdown()
        if saved_env is None:
            os.environ.pop("RAY_USAGE_STATS_ENABLED", None)
        else:
            os.environ["RAY_USAGE_STATS_ENABLED"] = saved_env


@pytest.fixture
def linux_ray(monkeypatch):
    """Ray's cluster mode as on Linux (a loopback host is swapped for the network address unless told not
    to), with the look-up of that network address made an error: nothing may leave loopback."""
    from ray._private import ray_constants, services

    def no_network_address(*args, **kwargs):
        raise AssertionError("Ray looked up this machine's network address")

    monkeypatch.setattr(ray_constants, "ENABLE_RAY_CLUSTER", True)
    monkeypatch.setattr(services, "node_ip_address_from_perspective", no_network_address)
    yield
    ray.shutdown()


def _input_tree(root: Path) -> Path:
    """A small input tree: ``main.txt`` naming ``sub/ref.txt``; the data file of the jobs."""
    (root / "in" / "sub").mkdir(parents=True)
    (root / "in" / "main.txt").write_text("sub/ref.txt\n")
    (root / "in" / "sub" / "ref.txt").write_text("hello from the head\n")
    return root / "in" / "main.txt"


def _calls(path: Path) -> list[tuple[int, str]]:
    if not path.exists():
        return []
    return [(int(i), node) for i, node in (line.split() for line in path.read_text().splitlines() if line.strip())]


def _records(runs: Path) -> list[dict]:
    out = []
    for f in runs.glob(f"*/{RESULT_FILE}"):
        try:
            out.append(json.loads(f.read_text()))
        except (OSError, ValueError):
            pass
    return out


# ------------------------------------------------------------------------------------------------ tests
def test_a_loopback_address_is_joined_with_the_driver_on_loopback(cluster, linux_ray):
    from ray._private import ray_constants
    assert cluster.address.startswith("127.0.0.1:")
    assert sweep._ray_init(1, cluster.address) is True
    assert ray.util.get_node_ip_address() == "127.0.0.1"
    assert ray._private.worker.global_worker.node.node_ip_address == "127.0.0.1"
    assert {n["NodeManagerAddress"] for n in ray.nodes() if n["Alive"]} == {"127.0.0.1"}
    assert ray_constants.ENABLE_RAY_CLUSTER is True            # turned off for the join only


def test_a_thread_budget_no_node_can_give_is_refused(cluster, tmp_path, linux_ray):
    jobs = [Job({"i": 0}, {"data": str(_input_tree(tmp_path))})]
    with pytest.raises(ValueError, match=r"threads_per_run=2 .*has 1\b"):
        run_sweep(jobs, node_run, tmp_path / "s", backend="ray", ray_address=cluster.address, threads_per_run=2,
                  progress=False)
    assert not ray.is_initialized()
    assert not list((tmp_path / "s" / "runs").iterdir())
    # the command line: one line naming the option, exit 2
    from click.testing import CliRunner

    from twin.cli import main
    scenario = REPO / "assets" / "ncap" / "OpenSCENARIO" / "NCAP" / "CA-FC_2026" / "CPNCO.xosc"
    variation = tmp_path / "one.xosc"
    variation.write_text(
        '<?xml version="1.0" encoding="utf-8"?>\n<OpenSCENARIO>'
        '<FileHeader revMajor="1" revMinor="3" date="2026-01-01T00:00:00" description="test" author="test"/>'
        f'<ParameterValueDistribution><ScenarioFile filepath="{scenario}"/><Deterministic>'
        '<DeterministicSingleParameterDistribution parameterName="Ego_speed_kph"><DistributionSet>'
        '<Element value="20"/></DistributionSet></DeterministicSingleParameterDistribution></Deterministic>'
        '</ParameterValueDistribution></OpenSCENARIO>\n')
    res = CliRunner().invoke(main, ["scenario", "sweep", str(variation), "--backend", "ray", "--ray-address",
                                    cluster.address, "--threads-per-run", "2", "--no-progress",
                                    "--out", str(tmp_path / "cli")], catch_exceptions=False)
    err = res.stderr.strip()
    assert res.exit_code == 2 and "\n" not in err and "--threads-per-run 2" in err and "has 1" in err, res.output
    assert not ray.is_initialized()


def test_runs_spread_over_the_nodes_take_their_inputs_through_ray_and_a_lost_node_is_resumed(
        cluster, tmp_path, monkeypatch, linux_ray):
    """Two worker nodes share the runs; the input tree is moved away once packed (the nodes get it through
    Ray); one node is removed mid-sweep: the finished runs stay whole, the lost ones are errors without a
    folder, and a second sweep (a fresh node added) completes the sweep without re-running the finished."""
    data = _input_tree(tmp_path)
    hidden = tmp_path / "in.hidden"
    calls = tmp_path / "calls.log"
    out = tmp_path / "s"
    runs = out / "runs"
    jobs = [Job({"i": i}, {"data": str(data), "delay_s": 1.5, "calls": str(calls)}) for i in range(8)]

    real_pack = sweep.pack_inputs
    packed = []

    def pack_then_hide(run_fn, todo):
        result = real_pack(run_fn, todo)
        (tmp_path / "in").rename(hidden)            # the head's originals are gone before any task runs
        packed.append(result[0])
        return result

    monkeypatch.setattr(sweep, "pack_inputs", pack_then_hide)
    by_id = {n.node_id: n for n in cluster.nodes}
    victim = cluster.nodes[1]
    killed: dict = {}
    stop = threading.Event()

    def kill_when_both_nodes_ran_and_the_victim_has_a_run_in_flight():
        while not stop.is_set():
            done = _records(runs) if runs.is_dir() else []
            nodes = {r["metrics"].get("node_id") for r in done if r["status"] == "ok"}
            finished = {r["params"]["i"] for r in done}
            in_flight = [i for i, node in _calls(calls) if node == victim.node_id and i not in finished]
            if set(by_id) <= nodes and in_flight:
                killed["in_flight"] = in_flight
                killed["done"] = {r["job_id"] for r in done}
                cluster.cluster.remove_node(victim)
                killed["at"] = time.monotonic()
                return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_when_both_nodes_ran_and_the_victim_has_a_run_in_flight, daemon=True)
    killer.start()
    try:
        first = run_sweep(jobs, node_run, out, backend="ray", ray_address=cluster.address, progress=False)
    finally:
        stop.set()
        killer.join(60)
        if hidden.exists():
            hidden.rename(tmp_path / "in")
    assert "at" in killed, "the victim node was never seen with a run in flight"
    assert not ray.is_initialized()                  # the sweep left the cluster it joined
    cluster.nodes.remove(victim)

    # --- the first sweep: both nodes ran, inputs came through Ray, the lost runs are errors without a folder
    bundle = packed[0]
    assert sorted(bundle.files) == ["main.txt", "sub/ref.txt"] and bundle.root == str(tmp_path / "in")
    assert json.loads((out / "sweep.json").read_text())["threads_per_run"] == 1      # a joined cluster's default
    assert first.n_ok + first.n_error == len(jobs) and first.n_error >= 1, first.records
    entries = list(runs.iterdir())
    assert not [p for p in entries if p.name.startswith(".")], entries              # no temporary folder
    ok = [r for r in first.records if r["status"] == "ok"]
    assert {r["metrics"]["node_id"] for r in ok} == set(by_id)                       # runs on both nodes
    caches = {str(c) for c in cluster.caches[:2]}
    for job, record in zip(jobs, first.records):
        folder = runs / job.job_id
        if record["status"] == "error":
            assert record["error"]["type"] in LOST, record["error"]
            assert not folder.exists() and record["job_id"] not in killed["done"]
            continue
        assert json.loads((folder / RESULT_FILE).read_text()) == record                # whole, as returned
        assert record["kwargs"] == {"data": str(data), "delay_s": 1.5, "calls": str(calls)}
        assert (folder / "copy.txt").read_text() == TEXT and record["metrics"]["text"] == TEXT
        assert record["metrics"]["cache"] in caches
        # the node read its own copy; paths into it come back as the head's
        assert record["metrics"]["data"] == str(data)
        assert json.loads((folder / "sub" / "where.json").read_text()) == {"data": str(data)}
        assert (folder / ".twin-run").is_file()
    for cache in cluster.caches[:2]:
        copies = list((Path(cache) / "inputs").iterdir())
        assert [p.name for p in copies] == [bundle.digest]
        assert (copies[0] / "sub" / "ref.txt").read_text() == "hello from the head\n"
    assert not list((Path(cluster.caches[0]) / "runs").iterdir())                    # run folders removed
    lost = [j.job_id for j, r in zip(jobs, first.records) if r["status"] == "error"]

    # --- the resume, with a fresh node: only the lost runs run again
    cluster.add_node(2)
    cluster.cluster.wait_for_nodes()
    before = _calls(calls)
    second = run_sweep(jobs, node_run, out, backend="ray", ray_address=cluster.address, progress=False)
    if hidden.exists():
        hidden.rename(tmp_path / "in")
    assert (second.ran, second.skipped, second.n_ok) == (len(lost), len(jobs) - len(lost), len(jobs))
    again = [i for i, _ in _calls(calls)[len(before):]]
    assert sorted(again) == sorted(j.params["i"] for j in jobs if j.job_id in lost)
    assert len(packed) == 2 and sorted(packed[1].files) == ["main.txt", "sub/ref.txt"]
    assert sorted(p.name for p in runs.iterdir()) == sorted(j.job_id for j in jobs)
    assert all(json.loads((runs / j.job_id / RESULT_FILE).read_text())["status"] == "ok" for j in jobs)
    import pyarrow.parquet as pq
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["job_id"] for r in rows] == [j.job_id for j in jobs] and {r["status"] for r in rows} == {"ok"}
    shutil.rmtree(tmp_path / "in")


def test_an_ncap_run_on_the_node_local_copy_of_its_inputs_is_the_run_on_the_originals(tmp_path, monkeypatch):
    """The vendored CPNCO packed (scenario, catalogs, road), its originals removed, the bundle unpacked into a
    node cache and run there as a Ray task would (no cluster needed: the bundle is handed over directly): the
    record and the run's JSON files are those of a run on the originals, paths included."""
    from twin.scenarios.ncap.sweep import _execute_shipped, _Shipped, execute, ncap_run, pack_inputs
    ncap = tmp_path / "ncap"
    for sub in ("OpenSCENARIO", "OpenDRIVE"):
        shutil.copytree(REPO / "assets" / "ncap" / sub, ncap / sub)
    scenario = ncap / "OpenSCENARIO" / "NCAP" / "CA-FC_2026" / "CPNCO.xosc"
    job = Job({"Ego_speed_kph": "20"}, {"scenario_file": str(scenario),
                                        "models": {"detector": "coco-ssdlite", "box3d": None}})
    bundle, rewrites = pack_inputs(ncap_run, [job])
    assert bundle.root == str(ncap.resolve())
    assert rewrites == [{"scenario_file": "OpenSCENARIO/NCAP/CA-FC_2026/CPNCO.xosc"}]      # no weights file
    assert {"OpenSCENARIO/NCAP/Catalogs/Pedestrians/Pedestrians.xosc",
            "OpenDRIVE/NCAP/StraightRoad_NCAP_noRoadmarks.xodr"} <= set(bundle.files)
    direct = execute(ncap_run, job, tmp_path / "runs")
    assert direct["status"] == "ok", direct
    shutil.rmtree(ncap)
    monkeypatch.setenv(sweep.INPUT_CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setattr(sweep, "apply_thread_budget", lambda threads: None)      # this process keeps its own
    record, files = _execute_shipped(1, ncap_run, job, _Shipped(bundle.digest, bundle.root, (bundle,), rewrites[0]))
    assert (tmp_path / "cache" / "inputs" / bundle.digest / rewrites[0]["scenario_file"]).is_file()
    assert not list((tmp_path / "cache" / "runs").iterdir())

    def same(a: dict, b: dict) -> None:
        strip = {"wall_s", "wall_time_s"}
        assert {k: v for k, v in a.items() if k not in strip} == {k: v for k, v in b.items() if k not in strip}

    same(record, direct)
    assert record["metrics"]["scenario_file"] == direct["metrics"]["scenario_file"] == job.kwargs["scenario_file"]
    folder = tmp_path / "runs" / job.job_id
    assert set(files) == {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()}
    for name in ("metrics.json", "verdict.json"):
        same(json.loads(files[name]), json.loads((folder / name).read_text()))
