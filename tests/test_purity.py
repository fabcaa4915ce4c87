"""The car-side packages run without the simulator: importing all of them loads no mujoco, dm_control or twin.

``controllers`` and ``perception`` run on the car, where there is no simulator. A fresh interpreter imports
every module of both (found by walking the packages, so a new module is covered without editing this
test) and reports, for each module, which simulator modules its import loaded. Function-level imports of
the simulator are caught from source by ``tests/test_import_graph.py``.
"""
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CAR_SIDE = ("controllers", "perception")
FORBIDDEN = ("mujoco", "dm_control", "twin")

_CHILD = r"""
import importlib, json, pkgutil, sys

forbidden = tuple(sys.argv[1].split(","))
packages = sys.argv[2:]

def loaded():
    return {m for m in sys.modules if m.split(".")[0] in forbidden}

names, culprits, errors = [], {}, {}
def walk_error(name):
    errors[name] = repr(sys.exc_info()[1])

for package in packages:
    before = loaded()
    pkg = importlib.import_module(package)
    names.append(package)
    if loaded() - before:
        culprits[package] = sorted(loaded() - before)
    for info in pkgutil.walk_packages(pkg.__path__, package + ".", onerror=walk_error):
        before = loaded()
        try:
            importlib.import_module(info.name)
        except Exception as err:  # report every module that does not import, not only the first
            errors[info.name] = repr(err)
        names.append(info.name)
        new = loaded() - before
        if new:
            culprits[info.name] = sorted(new)
print("RESULT " + json.dumps({"modules": names, "culprits": culprits, "errors": errors,
                              "loaded": sorted(loaded())}))
"""


def import_all(packages: tuple[str, ...], forbidden: tuple[str, ...] = FORBIDDEN) -> dict:
    """Import every module of ``packages`` in a fresh interpreter; which ``forbidden`` modules came in."""
    res = subprocess.run([sys.executable, "-c", _CHILD, ",".join(forbidden), *packages], capture_output=True,
                         text=True, cwd=REPO, timeout=600)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("RESULT ")]
    assert res.returncode == 0 and lines, res.stdout[-2000:] + res.stderr[-3000:]
    return json.loads(lines[-1][len("RESULT "):])


def _py_modules(package: str) -> set[str]:
    """Dotted names of every ``.py`` file of a package on disk."""
    out = set()
    for path in (REPO / package).rglob("*.py"):
        parts = path.relative_to(REPO).with_suffix("").parts
        out.add(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return out


def test_car_side_packages_import_without_the_simulator():
    r = import_all(CAR_SIDE)
    assert not r["errors"], r["errors"]
    # the walk reached every file on disk (a folder without __init__.py would be skipped silently)
    assert set(r["modules"]) == _py_modules("controllers") | _py_modules("perception")
    assert not r["culprits"], "car-side modules that load the simulator: " + json.dumps(r["culprits"], indent=1)
    assert r["loaded"] == []


def test_the_check_names_a_module_that_loads_the_simulator():
    # any twin subpackage loads the twin itself: the same check must name it
    r = import_all(("twin.vehicle",))
    assert "twin.vehicle" in r["culprits"] and "twin" in r["culprits"]["twin.vehicle"]
    assert "twin" in r["loaded"]
