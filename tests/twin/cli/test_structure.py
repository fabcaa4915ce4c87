"""The shape of ``twin.cli``: one options module shared by command modules that never import each other,
no import cycle, lazy domain imports (``twin --help`` loads no simulator), options defined once."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from tests.test_import_graph import REPO, find_cycles, import_graph
from twin.cli import main

CLI = REPO / "twin" / "cli"
COMMAND_MODULES = sorted(p.stem for p in CLI.glob("*.py") if p.stem not in ("__init__", "__main__", "options"))


@pytest.fixture(scope="module")
def cli_edges():
    modules, edges, _ = import_graph(REPO, ("twin",))
    return {name: path for name, path in modules.items() if name.startswith("twin.cli")}, \
        [e for e in edges if e.source.startswith("twin.cli")]


def test_command_modules_import_only_the_options_module_of_twin_cli(cli_edges):
    modules, edges = cli_edges
    assert set(COMMAND_MODULES) >= {"bench", "brake", "hil", "lanes", "lateral", "perception", "scenes"}
    for e in edges:
        if e.target.startswith("twin.cli") and e.source != "twin.cli":
            src = e.source.rpartition(".")[2]
            if src == "__main__":
                assert e.target == "twin.cli", e
            elif src == "options":
                raise AssertionError(f"twin.cli.options imports {e.target} ({e.path}:{e.line})")
            else:
                assert e.target == "twin.cli.options", f"{e.source} imports {e.target} ({e.path}:{e.line})"


def test_no_import_cycle_in_twin_cli(cli_edges):
    modules, edges = cli_edges
    cli_only = [e for e in edges if e.target.startswith("twin.cli")]
    assert not find_cycles(modules, cli_only)


def test_no_register_functions_and_old_modules_are_gone():
    for path in CLI.glob("*.py"):
        tree = ast.parse(path.read_text())
        names = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        assert "register" not in names, path
    assert not list((REPO / "twin").glob("cli*.py"))


def test_twin_help_imports_no_domain_module():
    code = ("import sys; from twin.cli import main; from click.testing import CliRunner; "
            "r = CliRunner().invoke(main, ['hil', '--help']); assert r.exit_code == 0, r.output; "
            "print(' '.join(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('twin', 'controllers', 'perception', 'mujoco', 'torch', 'cv2', 'can', 'pydantic', 'matplotlib'))))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    heavy = [m for m in loaded if not (m == "twin" or m.startswith(("twin.cli", "twin.gl")))]
    assert not heavy, f"--help loaded {heavy}"


def test_python_dash_m_twin_cli_is_the_same_command_line():
    res = subprocess.run([sys.executable, "-m", "twin.cli", "--help"], capture_output=True, text=True)
    assert res.returncode == 0 and "brake" in res.stdout and "eval-perception" in res.stdout


def _params(cmd: click.Command) -> dict:
    return {p.name: p for p in cmd.params}


def test_the_braking_options_are_one_definition_shared_by_brake_and_hil():
    brake, hil = _params(main.commands["brake"]), _params(main.commands["hil"])
    # --realtime: twin brake's opt-in pacing (run logs, docs/logs.md); twin hil keeps its own --realtime/--no-realtime;
    # the model options are one definition too (options.model_options) with a help prefix naming the modes;
    # --camera-loop: twin brake's choice of camera loop (a HIL run keeps the default, auto)
    shared = [n for n in brake if n not in ("out", "realtime", "detector", "detector_class", "box3d", "camera_loop")]
    assert len(shared) >= 20
    for name in shared:
        a, b = brake[name], hil[name]
        assert (a.opts, a.default, type(a.type), a.help) == (b.opts, b.default, type(b.type), b.help), name
        if hasattr(a.type, "describe"):
            assert a.type.describe() == b.type.describe(), name
    for name in ("detector", "detector_class", "box3d"):
        a, b = brake[name], hil[name]
        assert (a.opts, a.default, type(a.type)) == (b.opts, b.default, type(b.type)), name


def test_every_command_has_help_with_its_options():
    def walk(group, path=()):
        for name, cmd in group.commands.items():
            yield from walk(cmd, path + (name,)) if isinstance(cmd, click.Group) else [(path + (name,), cmd)]

    for path, cmd in walk(main):
        res = CliRunner().invoke(main, [*path, "--help"], catch_exceptions=False)
        assert res.exit_code == 0, path
        for p in cmd.params:
            if isinstance(p, click.Option) and not p.hidden:
                assert p.opts[0] in res.output, (path, p.opts[0])


def test_a_bare_group_still_shows_its_help():
    for args in ([], ["bench"]):
        res = CliRunner().invoke(main, args)
        assert "Commands:" in res.output and "Usage:" in res.output, res.output
