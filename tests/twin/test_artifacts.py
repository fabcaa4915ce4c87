"""Output locations: refusals, the run marker, replacement of previous runs only, permissions, and
atomicity when the writer is interrupted by SIGTERM or SIGINT."""
import json
import os
import re
import signal
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import twin.artifacts as artifacts
from twin.artifacts import (RUN_MARKER, OutputError, atomic_output_dir, atomic_output_file, check_output_dir,
                            check_output_file, is_previous_run, write_csv, write_json, write_json_atomic)

REPO = Path(artifacts.__file__).resolve().parents[1]


def _entries(folder):
    return sorted(p.name for p in Path(folder).iterdir())


# ------------------------------------------------------------------------------------- check_output_dir
@pytest.mark.parametrize("text", [".", "./", ".."])
def test_the_current_folder_and_its_parents_are_refused(tmp_path, monkeypatch, text):
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    with pytest.raises(OutputError, match=rf"^--out {re.escape(repr(text))}: .*give a new or previous-run folder$"):
        check_output_dir(text)
    with pytest.raises(OutputError, match="holds the current folder"):
        check_output_dir(tmp_path / "a")
    with pytest.raises(OutputError, match=r"^--out '\.': the current folder cannot be an output folder; give a "
                                          r"new or previous-run folder$"):
        check_output_dir(".")


def test_the_root_a_file_and_an_empty_name_are_refused(tmp_path):
    with pytest.raises(OutputError, match="filesystem root"):
        check_output_dir("/")
    f = tmp_path / "notes.txt"
    f.write_text("keep me")
    with pytest.raises(OutputError, match=r"--save-dir '.*notes\.txt': this is a file"):
        check_output_dir(f, option="--save-dir")
    with pytest.raises(OutputError, match="is not a folder, so nothing can be created"):
        check_output_dir(f / "run")
    with pytest.raises(OutputError, match="empty name"):
        check_output_dir("")
    assert f.read_text() == "keep me"


def test_a_location_where_nothing_can_be_created_is_refused(tmp_path):
    with pytest.raises(OutputError, match=r"^--out '/proc/x/run': nothing can be created in '/proc'"):
        check_output_dir("/proc/x/run")
    before = _entries(tmp_path)
    check_output_dir(tmp_path / "new" / "deeper")              # the probe leaves nothing behind
    assert _entries(tmp_path) == before


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into a read-only folder")
def test_a_read_only_parent_is_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(OutputError, match="nothing can be created in"):
            check_output_dir(ro / "run")
        with pytest.raises(OutputError, match="nothing can be created in"):
            check_output_file(ro / "w.pt")
    finally:
        ro.chmod(0o755)


def test_an_unrelated_non_empty_folder_is_refused_and_an_empty_one_accepted(tmp_path):
    mine = tmp_path / "photos"
    mine.mkdir()
    (mine / "holiday.jpg").write_bytes(b"\xff\xd8")
    with pytest.raises(OutputError, match=rf"not empty and is not a previous run \(no {RUN_MARKER} file\)"):
        check_output_dir(mine)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert check_output_dir(empty) == empty
    assert check_output_dir(str(tmp_path / "new")) == tmp_path / "new"


def test_which_folders_count_as_previous_runs(tmp_path):
    def folder(name, files):
        d = tmp_path / name
        d.mkdir()
        for n, text in files.items():
            (d / n).write_text(text)
        return d
    assert is_previous_run(folder("marked", {RUN_MARKER: "{}", "x.bin": ""}))
    assert is_previous_run(folder("legacy", {"metrics.json": '{"a": 1}', "trace.csv": "t\n"}))
    assert is_previous_run(folder("dataset", {"data.yaml": "# written by twin dataset\nnames: {0: person}\n"}))
    assert not is_previous_run(folder("yolo", {"data.yaml": "names: [person]\n"}))           # someone's dataset
    assert not is_previous_run(folder("web", {"manifest.json": '{"name": "app"}', ".git": ""}))  # a checkout
    assert not is_previous_run(folder("list", {"results.json": "[1, 2]"}))
    assert not is_previous_run(folder("broken", {"summary.json": "{"}))


# ------------------------------------------------------------------------------------ check_output_file
def test_check_output_file_refusals(tmp_path):
    with pytest.raises(OutputError, match=r"^--out '.*': this is a folder, not a file"):
        check_output_file(tmp_path)
    with pytest.raises(OutputError, match="this is a folder"):
        check_output_file(f"{tmp_path}/x/")
    with pytest.raises(OutputError, match=r"--weights 'w\.txt': extension '\.txt' is not allowed; allowed: "
                                          r"\.pt, \.pth$"):
        check_output_file("w.txt", option="--weights", suffixes=(".pt", "pth"))
    with pytest.raises(OutputError, match="extension none is not allowed"):
        check_output_file(tmp_path / "w", suffixes=[".pt"])
    with pytest.raises(OutputError, match="nothing can be created in '/proc'"):
        check_output_file("/proc/x.json")
    with pytest.raises(OutputError, match="not a regular file"):
        check_output_file("/dev/null")
    assert check_output_file(tmp_path / "a" / "W.PT", suffixes=[".pt"]) == tmp_path / "a" / "W.PT"
    assert not (tmp_path / "a").exists()


# ----------------------------------------------------------------------------------- atomic_output_dir
def test_a_run_carries_the_marker_and_follows_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        with atomic_output_dir(tmp_path / "runs" / "r1") as tmp:
            assert tmp.parent == tmp_path / "runs" and tmp.name.startswith(".r1.") and tmp.name.endswith(".partial")
            write_json(tmp / "metrics.json", {"ok": True})
        with atomic_output_file(tmp_path / "w.json") as f:
            f.write_text("{}")
    finally:
        os.umask(old)
    out = tmp_path / "runs" / "r1"
    assert stat.S_IMODE(out.stat().st_mode) == 0o750
    assert stat.S_IMODE((tmp_path / "w.json").stat().st_mode) == 0o640
    marker = json.loads((out / RUN_MARKER).read_text())
    assert marker["tool"] == "twin" and marker["version"] and marker["command"]
    assert marker["time"].endswith("+00:00")
    assert _entries(tmp_path / "runs") == ["r1"]


def test_a_previous_run_is_replaced_and_an_unrelated_folder_never_touched(tmp_path):
    out = tmp_path / "out"
    with atomic_output_dir(out) as tmp:
        (tmp / "old.csv").write_text("1\n")
    with atomic_output_dir(out) as tmp:
        (tmp / "new.csv").write_text("2\n")
    assert _entries(out) == [RUN_MARKER, "new.csv"]
    legacy = tmp_path / "legacy"
    legacy.mkdir()
    (legacy / "results.json").write_text("{}")
    with atomic_output_dir(legacy) as tmp:
        (tmp / "results.json").write_text('{"v": 2}')
    assert json.loads((legacy / "results.json").read_text()) == {"v": 2}

    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    with pytest.raises(OutputError, match="--out"):
        with atomic_output_dir(mine):
            raise AssertionError("the body must not run")
    assert _entries(mine) == ["thesis.tex"]

    late = tmp_path / "late"                    # becomes someone's folder while the run is going
    with pytest.raises(OutputError, match="changed during the run"):
        with atomic_output_dir(late) as tmp:
            (tmp / "a.csv").write_text("1\n")
            late.mkdir()
            (late / "theirs.txt").write_text("x")
    assert _entries(late) == ["theirs.txt"]
    assert _entries(tmp_path) == ["late", "legacy", "mine", "out"]


def test_an_error_leaves_no_output_and_no_partial(tmp_path):
    with pytest.raises(RuntimeError):
        with atomic_output_dir(tmp_path / "out") as tmp:
            (tmp / "half.csv").write_text("1\n")
            raise RuntimeError("crash")
    with pytest.raises(KeyboardInterrupt):
        with atomic_output_file(tmp_path / "w.pt") as f:
            f.write_bytes(b"half")
            raise KeyboardInterrupt
    assert _entries(tmp_path) == []


def test_atomic_output_file_and_write_json_atomic(tmp_path):
    target = tmp_path / "sub" / "bench.json"
    target.parent.mkdir()
    target.write_text("old")
    with atomic_output_file(target) as f:
        assert f.parent == target.parent and f.name.endswith(".partial.json") and f.exists()
        f.write_text("{}")
        assert target.read_text() == "old"
    assert target.read_text() == "{}"
    write_json_atomic(tmp_path / "deep" / "r.json", {"a": 1})
    assert json.loads((tmp_path / "deep" / "r.json").read_text()) == {"a": 1}
    with pytest.raises(OutputError, match="this is a folder"):
        write_json_atomic(tmp_path / "deep", {"a": 1})
    with pytest.raises(ValueError):
        write_json_atomic(tmp_path / "nan.json", {"a": float("nan")})
    assert _entries(tmp_path) == ["deep", "sub"] and _entries(tmp_path / "sub") == ["bench.json"]


def test_write_csv_leaves_nan_cells_empty(tmp_path):
    import numpy as np
    write_csv(tmp_path / "t.csv", ["a", "b"], np.array([[1.0, np.nan], [0.5, 2.0]]))
    assert (tmp_path / "t.csv").read_text() == "a,b\n1,\n0.5,2\n"


# ------------------------------------------------------------------------------------------- signals
_WRITER = """
import os, signal, sys, time
from pathlib import Path
from twin.artifacts import atomic_output_dir, atomic_output_file
{setup}
kind, target = sys.argv[1], Path(sys.argv[2])
ctx = atomic_output_dir(target) if kind == "dir" else atomic_output_file(target)
with ctx as tmp:
    (tmp / "part.csv" if kind == "dir" else tmp).write_text("half")
    print("writing", flush=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        time.sleep(0.02)
print("not interrupted", flush=True)
"""


def _interrupt(tmp_path, kind, sig, setup=""):
    target = tmp_path / ("out" if kind == "dir" else "weights.pt")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-c", _WRITER.format(setup=textwrap.dedent(setup)), kind, str(target)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=env)
    try:
        line = proc.stdout.readline()
        assert line == "writing\n", proc.stderr.read()
        assert any(".partial" in n for n in _entries(tmp_path))     # it was under way
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, out, err, target


@pytest.mark.parametrize("kind", ["dir", "file"])
def test_sigterm_leaves_neither_output_nor_partial(tmp_path, kind):
    rc, out, err, target = _interrupt(tmp_path, kind, signal.SIGTERM)
    assert rc == 143, err
    assert "not interrupted" not in out and "Traceback" not in err
    assert not target.exists() and _entries(tmp_path) == []


@pytest.mark.parametrize("kind", ["dir", "file"])
def test_sigint_leaves_neither_output_nor_partial(tmp_path, kind):
    rc, out, err, target = _interrupt(tmp_path, kind, signal.SIGINT)
    assert rc in (-signal.SIGINT, 130), err
    assert "not interrupted" not in out
    assert not target.exists() and _entries(tmp_path) == []


def test_a_previous_sigterm_handler_is_chained(tmp_path):
    setup = """
    def mine(signum, frame):
        print("own handler", flush=True)
        sys.exit(7)
    signal.signal(signal.SIGTERM, mine)
    """
    rc, out, err, target = _interrupt(tmp_path, "dir", signal.SIGTERM, setup=setup)
    assert rc == 7 and "own handler" in out, err
    assert _entries(tmp_path) == []
