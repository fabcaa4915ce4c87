"""The project's import graph, from source: no import cycles, and the car-side code never imports the twin.

The graph is built with :mod:`ast` from every module of ``twin``, ``controllers`` and ``perception``:

* module-level *and* function-level imports count (a function-level import closes a cycle at run time too);
* ``import a.b`` is an edge to ``a.b``; ``from a import b`` is an edge to ``a.b`` where that is a module,
  else to ``a``; a package's edge goes to its ``__init__``;
* importing ``a.b.c`` also imports the packages ``a`` and ``a.b`` — edges to those are added, except to
  the importer's own parent packages (they are always initialised before the importer runs); an
  *explicit* import of a parent package (``from a import name``) stays an edge: it needs ``name``
  defined in ``a/__init__.py``, which may itself be importing the importer;
* imports under ``if TYPE_CHECKING:`` never run and are left out.

A cycle is a strongly connected component of more than one module, or a module that imports itself (a
package ``__init__`` importing a name from itself is not one: nothing is loaded).
"""
from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("twin", "controllers", "perception")
CAR_SIDE = ("controllers", "perception")
SIMULATOR = ("twin", "mujoco", "dm_control")


@dataclasses.dataclass(frozen=True)
class Edge:
    """One import: ``source`` imports ``target`` at ``line`` of ``path``."""

    source: str
    target: str
    path: str
    line: int


def find_modules(root: Path, packages: tuple[str, ...]) -> dict[str, Path]:
    """Every module of ``packages`` under ``root``: dotted name → file (a package is its ``__init__.py``)."""
    modules = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join(parts)] = path
    return modules


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _import_nodes(tree: ast.AST):
    """Import statements anywhere in ``tree`` except under ``if TYPE_CHECKING:``."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))


def _ancestors(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> tuple[list[Edge], list[Edge]]:
    """The imports of one module: (edges to modules in ``modules``, edges to anything else).

    External edges name the imported module as written (resolved for relative imports).
    """
    is_package = path.name == "__init__.py"
    package = name if is_package else name.rpartition(".")[0]
    own_parents = set(_ancestors(name)) | {name}  # initialised before (or while) this module runs
    internal, external = [], []
    rel = str(path.relative_to(REPO)) if path.is_relative_to(REPO) else str(path)

    def add(target: str, line: int) -> None:
        if target in modules:
            for parent in _ancestors(target):  # loaded on the way to the target
                if parent in modules and parent not in own_parents:
                    internal.append(Edge(name, parent, rel, line))
            internal.append(Edge(name, target, rel, line))
        else:
            external.append(Edge(name, target, rel, line))

    for node in _import_nodes(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name, node.lineno)
            continue
        if node.level:
            base = package.split(".")
            base = base[:len(base) - (node.level - 1)]
            module = ".".join(base + ([node.module] if node.module else []))
        else:
            module = node.module or ""
        for alias in node.names:
            sub = f"{module}.{alias.name}"
            if sub in modules:
                add(sub, node.lineno)
            elif module == name and is_package:
                continue  # a package importing a name from its own __init__: nothing is loaded
            else:
                add(module, node.lineno)
    by_line = lambda e: e.line  # noqa: E731
    # `from a import x, y` makes one edge, not one per name
    return sorted(dict.fromkeys(internal), key=by_line), sorted(dict.fromkeys(external), key=by_line)


def import_graph(root: Path, packages: tuple[str, ...]) -> tuple[dict[str, Path], list[Edge], list[Edge]]:
    """(modules, internal edges, external edges) of ``packages`` under ``root``."""
    modules = find_modules(root, packages)
    internal, external = [], []
    for name, path in modules.items():
        i, e = imports_of(name, path, modules)
        internal += i
        external += e
    return modules, internal, external


def strongly_connected(nodes: list[str], edges: list[Edge]) -> list[list[str]]:
    """The strongly connected components of the graph (Tarjan's algorithm, iterative), each sorted."""
    succ: dict[str, list[str]] = {n: [] for n in nodes}
    for e in edges:
        succ[e.source].append(e.target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    components = []
    counter = 0
    for start in nodes:
        if start in index:
            continue
        work = [(start, iter(succ[start]))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        top = stack.pop()
                        on_stack.discard(top)
                        comp.append(top)
                        if top == node:
                            break
                    components.append(sorted(comp))
            elif child not in index:
                index[child] = low[child] = counter
                counter += 1
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(succ[child])))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return components


def find_cycles(modules: dict[str, Path], edges: list[Edge]) -> list[tuple[list[str], list[Edge]]]:
    """Every cycle: (its modules, the imports between them), largest component first."""
    cycles = []
    for comp in strongly_connected(list(modules), edges):
        members = set(comp)
        inner = sorted({e for e in edges if e.source in members and e.target in members},
                       key=lambda e: (e.source, e.line, e.target))
        if len(comp) > 1 or any(e.source == e.target for e in inner):
            cycles.append((comp, inner))
    return sorted(cycles, key=lambda c: (-len(c[0]), c[0]))


def describe(cycles: list[tuple[list[str], list[Edge]]]) -> str:
    """A readable list of cycles with the import lines that make them."""
    lines = []
    for comp, inner in cycles:
        lines.append(f"cycle of {len(comp)}: {', '.join(comp)}")
        lines += [f"    {e.path}:{e.line}  {e.source} -> {e.target}" for e in inner]
    return "\n".join(lines)


# --------------------------------------------------------------------------- the graph builder itself
def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)


def test_builder_sees_function_level_from_and_relative_imports_and_skips_type_checking(tmp_path):
    _write(tmp_path, {
        "pkg/__init__.py": "from pkg.api import run\nfrom . import VERSION\n",
        "pkg/api.py": "def run():\n    from pkg import sub\n    return sub\n",
        "pkg/sub/__init__.py": "",
        "pkg/sub/core.py": "from typing import TYPE_CHECKING\nimport numpy\nif TYPE_CHECKING:\n"
                           "    from pkg.api import run\nelse:\n    from .. import api\n",
        "pkg/sub/leaf.py": "from .core import numpy\nimport pkg.sub.core as c\n",
    })
    modules, internal, external = import_graph(tmp_path, ("pkg",))
    assert set(modules) == {"pkg", "pkg.api", "pkg.sub", "pkg.sub.core", "pkg.sub.leaf"}
    pairs = {(e.source, e.target) for e in internal}
    assert ("pkg.api", "pkg.sub") in pairs  # function-level `from pkg import sub`, sub a package
    assert ("pkg.sub.core", "pkg.api") in pairs  # relative import in the else branch of TYPE_CHECKING
    assert ("pkg.sub.leaf", "pkg.sub.core") in pairs
    assert ("pkg.sub.leaf", "pkg.sub") not in pairs  # own parent package: initialised before leaf runs
    assert ("pkg", "pkg") not in pairs  # `from . import VERSION` in the package itself
    assert ("pkg", "pkg.api") in pairs
    assert [(e.source, e.target, e.line) for e in external] == [("pkg.sub.core", "typing", 1),
                                                                ("pkg.sub.core", "numpy", 2)]
    # only the TYPE_CHECKING import would have made core -> api a second time at line 4
    assert [e.line for e in internal if (e.source, e.target) == ("pkg.sub.core", "pkg.api")] == [6]


def test_builder_finds_a_function_level_cycle_and_a_self_import(tmp_path):
    _write(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/a.py": "import pkg.b\n",
        "pkg/b.py": "def f():\n    from pkg import c\n",
        "pkg/c.py": "from pkg.a import x\n",
        "pkg/d.py": "import pkg.b\n",
        "pkg/e.py": "def g():\n    import pkg.e\n",
        # a package that imports its submodule, which takes a name from the package: a cycle
        "pkg/p/__init__.py": "from pkg.p.cmd import run\nhelper = 1\n",
        "pkg/p/cmd.py": "from pkg.p import helper\n",
        # the same shape, but the submodule takes its sibling: the package is only passed through
        "pkg/q/__init__.py": "from pkg.q.cmd import run\n",
        "pkg/q/cmd.py": "from pkg.q.util import h\nimport pkg.q.util\n",
        "pkg/q/util.py": "",
    })
    modules, internal, _ = import_graph(tmp_path, ("pkg",))
    cycles = find_cycles(modules, internal)
    assert [c[0] for c in cycles] == [["pkg.a", "pkg.b", "pkg.c"], ["pkg.p", "pkg.p.cmd"], ["pkg.e"]]
    text = describe(cycles)
    assert "pkg/b.py:2  pkg.b -> pkg.c" in text and "pkg.d" not in text


def test_no_cycle_in_an_acyclic_graph(tmp_path):
    _write(tmp_path, {"pkg/__init__.py": "from pkg.a import x\n", "pkg/a.py": "import pkg.b\n",
                      "pkg/b.py": "import os\n"})
    modules, internal, _ = import_graph(tmp_path, ("pkg",))
    assert find_cycles(modules, internal) == []


# --------------------------------------------------------------------------- the project
@pytest.fixture(scope="module")
def project():
    return import_graph(REPO, PACKAGES)


def test_the_graph_covers_every_package(project):
    modules, internal, _ = project
    assert {m.split(".")[0] for m in modules} == set(PACKAGES)
    assert {"twin.sim", "controllers.dbw.bridge", "perception.pipeline"} <= set(modules)
    assert {e.source.split(".")[0] for e in internal} == set(PACKAGES)


def test_no_import_cycles(project):
    modules, internal, _ = project
    cycles = find_cycles(modules, internal)
    assert not cycles, "import cycles:\n" + describe(cycles)


def test_car_side_code_never_imports_the_simulator(project):
    _, internal, external = project
    bad = [e for e in internal + external
           if e.source.split(".")[0] in CAR_SIDE and e.target.split(".")[0] in SIMULATOR]
    assert not bad, "\n".join(f"{e.path}:{e.line}  {e.source} imports {e.target}" for e in bad)
