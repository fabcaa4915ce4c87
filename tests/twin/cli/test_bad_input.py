"""The bad-input table: every option of every ``twin`` command, fed every class of bad value.

The table is built from the command line's own definitions (click's introspection of ``main``), so a new
command or option is covered as soon as it exists. For each parameter, the bad values of its *type* are
generated (numbers: negative, zero, NaN, ±inf, huge, wrong type, a fraction for integers; choices: an
unknown one; input paths: a missing one, a folder for a file and a file for a folder; output locations:
``/proc/…``, ``.``, ``..``, an existing file, an unrelated non-empty folder …). A value the type accepts
(0 where 0 is allowed) is skipped by asking the type itself (:meth:`Bounded.contains`), not a hand list.

Each case asserts: exit code 2, one line on stderr naming the option as typed, nothing on stdout, no
traceback, and nothing created, changed or removed in the working folder or the fixtures. Every refusal
happens while the options are parsed or in the command's up-front checks, so each case takes milliseconds.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from twin.cli import main
from twin.cli.options import (Bounded, ControllerFactory, DatasetDir, Host, InputPath, OneOf, OutputDir,
                              OutputFile, OverrideSpec, Text)
from twin.cli.replay import ToleranceSpec

pytestmark = pytest.mark.timeout(60)

NUMBER_CANDIDATES = ("-1", "-1e9", "0", "nan", "inf", "-inf", "1e30", "abc", "")
"""Bad numbers, before the type's own range filters out the ones it allows."""


def walk(group: click.Group, path: tuple = ()):
    """Every leaf command under ``group``: (command path, command)."""
    for name, cmd in sorted(group.commands.items()):
        if isinstance(cmd, click.Group):
            yield from walk(cmd, path + (name,))
        else:
            yield path + (name,), cmd


def takes_value(p: click.Parameter) -> bool:
    """Whether a parameter takes a value (not a flag, not --help/--version)."""
    return not (isinstance(p, click.Option) and (p.is_flag or p.is_bool_flag or p.count)) and not p.is_eager


def typed(p: click.Parameter) -> str:
    """The parameter as a user types it (an option's first spelling, an argument's metavar)."""
    return p.opts[0] if isinstance(p, click.Option) else p.make_metavar(click.Context(click.Command("x")))


def bad_values(t: click.ParamType) -> list[tuple[str, str]]:
    """(label, value) pairs of bad values for a parameter of type ``t``; ``<…>`` values are fixtures."""
    if isinstance(t, Bounded):
        out = []
        for v in NUMBER_CANDIDATES + (("1.5", "1" + "0" * 30) if t.integer else ()):
            try:
                ok = t.contains(float(v))
            except ValueError:
                ok = False
            if not ok:
                out.append((f"number {v or 'empty'}", v))
        if t.lo is not None and t.hi is not None:       # just outside each end
            for v in (t.lo - 1e-3 * max(1.0, abs(t.lo)) if not t.lo_open else t.lo,
                      t.hi + 1e-3 * max(1.0, abs(t.hi)) if not t.hi_open else t.hi):
                if not t.contains(v):
                    out.append((f"edge {v:g}", repr(v)))
        return out
    if isinstance(t, OneOf):
        vals = [("unknown choice", "no-such-choice"), ("empty", "")]
        if t.cast is int:
            vals += [("negative", "-1"), ("zero", "0"), ("nan", "nan"), ("huge", "1e30")]
        if t.many:
            vals += [("only commas", ",,"), ("repeated", f"{t.choices[0]},{t.choices[0]}")]
        return vals
    if isinstance(t, click.Choice):
        return [("unknown choice", "no-such-choice"), ("empty", "")]
    if isinstance(t, DatasetDir):
        return [("missing folder", "<missing>"), ("a file", "<file>"), ("empty folder", "<empty-dir>"),
                ("dataset with an empty val split", "<dataset-no-val>"), ("not a dataset", "<unrelated>")]
    if isinstance(t, InputPath) and t.folder:
        return [("missing folder", "<missing>"), ("a file", "<file>")] + \
            ([("empty folder", "<empty-dir>")] if t.contents else [])
    if isinstance(t, InputPath):
        vals = [("missing file", "<missing>"), ("a folder", "<dir>")]
        if t.suffixes:
            vals.append(("wrong suffix", "<file>"))
        return vals
    if isinstance(t, OutputDir):
        return [("unwritable /proc/x", "/proc/x"), ("current folder", "."), ("parent folder", ".."),
                ("unrelated non-empty folder", "unrelated"), ("an existing file", "<file>"), ("empty", "")]
    if isinstance(t, OutputFile):
        return [("unwritable /proc", f"/proc/x{t.suffixes[0]}"), ("current folder", "."), ("a folder", "<dir>"),
                ("wrong suffix", "x.wrong-suffix"), ("empty", "")]
    if isinstance(t, Text):
        return [("empty", ""), ("blank", "   ")]
    if isinstance(t, ControllerFactory):
        return [("no colon", "mymodule"), ("missing module", "no_such_module_xyz:make"),
                ("missing factory", "math:no_such_factory"), ("not callable", "math:pi"), ("empty", "")]
    if isinstance(t, Host):
        return [("empty", ""), ("not a host", "not a host!"), ("bad address", "999.1.1.1"),
                ("does not resolve", "no-such-host.invalid")]
    if isinstance(t, ToleranceSpec):
        return [("garbage", "garbage"), ("unknown signal", "clutch=1"), ("negative", "brake_value=-1"),
                ("nan", "brake_value=nan"), ("no value", "brake_value="), ("empty", "")]
    if isinstance(t, OverrideSpec):
        return [("garbage", "garbage"), ("unknown kind", "clutch@1"), ("nan start", "brake@nan"),
                ("negative start", "brake@-1"), ("pedal above 1", "brake@1:1:2")]
    return []


def good_value(p: click.Parameter) -> str:
    """A value of a required parameter that passes its type (``<…>``: a fixture)."""
    t = p.type
    if isinstance(t, Bounded):
        v = t.lo if not t.lo_open else t.hi if not t.hi_open else 0.5 * (t.lo + t.hi)
        return str(int(v)) if t.integer else repr(v)
    if isinstance(t, click.Choice):
        return str(t.choices[0])
    if isinstance(t, OutputDir):
        return "new-out"
    if isinstance(t, OutputFile):
        return "new-out" + t.suffixes[0]
    if isinstance(t, DatasetDir):
        return "<dataset>"
    if isinstance(t, InputPath):
        return "<input" + (t.suffixes[0] if t.suffixes else ".bin") + ">"
    raise AssertionError(f"no good value for required {p.name} of type {t!r}")


def _cases():
    cases = []
    for path, cmd in walk(main):
        for p in cmd.params:
            if not takes_value(p):
                continue
            for label, value in bad_values(p.type):
                cases.append(pytest.param(path, p.name, value, id=f"{' '.join(path)} {typed(p)} {label}"))
    return cases


CASES = _cases()


# -------------------------------------------------------------------------------------------- fixtures
def _snapshot(root: Path) -> dict:
    return {str(q.relative_to(root)): (q.is_dir(), q.stat().st_size if q.is_file() else 0)
            for q in sorted(root.rglob("*"))}


@pytest.fixture
def places(tmp_path, monkeypatch):
    """The working folder (the command's current folder, holding an unrelated folder) and the fixtures."""
    work, fx = tmp_path / "work", tmp_path / "fixtures"
    (work / "unrelated").mkdir(parents=True)
    (work / "unrelated" / "keep.txt").write_text("not a run\n")
    fx.mkdir()
    (fx / "file.txt").write_text("a file\n")
    (fx / "dir").mkdir()
    (fx / "empty-dir").mkdir()
    (fx / "unrelated").mkdir()
    (fx / "unrelated" / "notes.txt").write_text("x\n")
    ds = fx / "dataset-no-val"
    for sub in ("images/train", "images/val", "labels/train", "labels/val", "labels3d/train", "labels3d/val"):
        (ds / sub).mkdir(parents=True)
    (ds / "images" / "train" / "000000.png").write_bytes(b"png")
    (ds / "labels3d" / "train" / "000000.json").write_text("{}")
    (ds / "data.yaml").write_text("path: .\ntrain: images/train\nval: images/val\nnames:\n  0: person\n")
    good = fx / "dataset"            # a finished dataset: one image in each split, 3D labels of the train split
    for sub in ("images/train", "images/val", "labels/train", "labels/val", "labels3d/train"):
        (good / sub).mkdir(parents=True)
    for split in ("train", "val"):
        (good / "images" / split / "000000.png").write_bytes(b"png")
    (good / "labels3d" / "train" / "000000.json").write_text("{}")
    (good / "data.yaml").write_text("path: .\ntrain: images/train\nval: images/val\nnames:\n  0: person\n")
    for suffix in (".log", ".asc", ".blf", ".pt", ".bin"):
        (fx / f"input{suffix}").write_bytes(b"")
    monkeypatch.chdir(work)
    return work, fx


def _resolve(value: str, fx: Path) -> str:
    if not (value.startswith("<") and value.endswith(">")):
        return value
    name = value[1:-1]
    return str({"missing": fx / "no" / "such" / "path.pt", "file": fx / "file.txt", "dir": fx / "dir"}.get(
        name, fx / name))


def _args(path: tuple, cmd: click.Command, bad_name: str, bad_value: str, fx: Path) -> list[str]:
    args = list(path)
    for p in cmd.params:
        if p.name == bad_name:
            value = _resolve(bad_value, fx)
        elif p.required:
            value = _resolve(good_value(p), fx)
        else:
            continue
        args += [value] if isinstance(p, click.Argument) else [p.opts[0], value]
    return args


# -------------------------------------------------------------------------------------------- the table
def test_the_table_covers_every_option_of_every_command():
    missing = []
    commands = dict(walk(main))
    assert {"brake", "render", "dataset", "hil", "ecu", "can-decode", "lane", "train-detector"} <= \
        {p[-1] for p in commands} and ("bench", "physics") in commands
    for path, cmd in commands.items():
        for p in cmd.params:
            if takes_value(p) and not bad_values(p.type):
                missing.append(f"{' '.join(path)} {typed(p)} ({type(p.type).__name__})")
    assert not missing, f"parameters with no bad-value class (give them a twin.cli.options type): {missing}"
    assert len(CASES) > 800


@pytest.mark.parametrize("path, name, value", CASES)
def test_bad_value_is_refused_in_one_line_with_exit_2_and_nothing_written(places, path, name, value):
    work, fx = places
    cmd = dict(walk(main))[path]
    param = next(p for p in cmd.params if p.name == name)
    before = (_snapshot(work), _snapshot(fx))
    res = CliRunner().invoke(main, _args(path, cmd, name, value, fx), catch_exceptions=False)
    err = res.stderr.strip()
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output and res.stdout == "", res.output
    assert err and "\n" not in err, f"not one line: {err!r}"
    assert typed(param) in err, f"{typed(param)} not named: {err!r}"
    assert (_snapshot(work), _snapshot(fx)) == before, "something was created, changed or removed"


# -------------------------------------------------------------------------------------------- the real `twin`
def _twin() -> list[str]:
    exe = Path(sys.executable).with_name("twin")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "twin.cli"]


@pytest.mark.parametrize("args, option", [
    (["brake", "--no-plots", "--max-time", "1", "--out", "/proc/x"], "--out"),
    (["brake", "--out", "."], "--out"),
    (["render", "--scene", "curve", "--out", "r", "--width", "17"], "--width"),
    (["dataset", "--n", "2", "--out", "d"], "--val-fraction"),
    (["hil", "--mode", "mirror", "--stop-distance", "40", "--dry-run"], "--stop-distance"),
    (["bench", "physics", "--out", "unrelated"], "--out"),
])
def test_the_installed_command_refuses_in_one_line(places, args, option):
    work, _ = places
    before = _snapshot(work)
    res = subprocess.run(_twin() + args, capture_output=True, text=True, timeout=60,
                         env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and option in lines[0] and "Traceback" not in res.stderr, res.stderr
    assert res.stdout == "" and _snapshot(work) == before


def test_bounds_filter_only_allowed_values():
    """The generator skips exactly what the type allows (a check of the table itself)."""
    t = Bounded(0, 10, integer=True)
    labels = dict(bad_values(t))
    assert "number 0" not in labels and "number -1" in labels and "number 1.5" in labels
    assert all(not math.isfinite(float(v)) or not t.contains(float(v))
               for v in labels.values() if v not in ("abc", ""))
