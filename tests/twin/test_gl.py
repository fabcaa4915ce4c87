"""``import twin`` loads nothing heavy; the first import of mujoco/dm_control gets the GL defaults and triton first.

Each check runs in a fresh interpreter: what a process has imported cannot be undone. The crash that the
triton order prevents is exercised end to end by ``tests/twin/test_perception_loop.py``
(``test_renderer_first_then_torch_ops_does_not_crash``).
"""
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
HEAVY = ("mujoco", "dm_control", "torch", "triton", "OpenGL")
HAS_TRITON = importlib.util.find_spec("triton") is not None

_REPORT = """
import json, os, sys
mods = list(sys.modules)
print("REPORT " + json.dumps({
    "loaded": [m for m in %r if m in sys.modules],
    "order": {m: mods.index(m) for m in ("triton", "mujoco", "dm_control") if m in sys.modules},
    "env": {k: os.environ.get(k) for k in ("MUJOCO_GL", "PYOPENGL_PLATFORM")},
    "extra": extra,
}))
""" % (HEAVY,)


def _child(code: str, **env: str) -> dict:
    """Run ``code`` (which sets ``extra``) in a fresh interpreter with the GL variables unset unless given."""
    clean = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    clean.update(env)
    res = subprocess.run([sys.executable, "-c", code + _REPORT], capture_output=True, text=True, cwd=REPO,
                         env=clean, timeout=180)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("REPORT ")]
    assert res.returncode == 0 and lines, res.stdout[-2000:] + res.stderr[-3000:]
    return json.loads(lines[-1][len("REPORT "):])


def test_import_twin_loads_no_simulator_torch_or_triton_and_leaves_the_environment():
    r = _child("import twin\nextra = twin.GL_HELP\n")
    assert r["loaded"] == []
    assert r["env"] == {"MUJOCO_GL": None, "PYOPENGL_PLATFORM": None}
    assert "MUJOCO_GL" in r["extra"]


def test_first_mujoco_import_gets_egl_default_and_triton_first():
    r = _child("import twin, mujoco\n"
               "extra = [type(mujoco.GLContext(8, 8)).__module__, type(mujoco.__spec__.loader).__name__]\n")
    assert r["env"] == {"MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"}
    # the EGL context class was bound at import, and an EGL context opens; mujoco keeps its own loader
    assert r["extra"] == ["mujoco.egl", "SourceFileLoader"]
    if HAS_TRITON:
        assert r["order"]["triton"] < r["order"]["mujoco"], r["order"]
    assert "torch" not in r["loaded"]


@pytest.mark.skipif(not HAS_TRITON, reason="triton not installed")
def test_dm_control_first_also_gets_triton_before_its_egl_display():
    # dm_control with MUJOCO_GL=egl opens its EGL display (Mesa's LLVM) while it is being imported
    r = _child("import twin\nfrom dm_control import mjcf\nextra = None\n")
    assert r["env"]["MUJOCO_GL"] == "egl"
    assert r["order"]["triton"] < r["order"]["dm_control"] and r["order"]["triton"] < r["order"]["mujoco"]


def test_a_users_backend_wins():
    r = _child("import twin, mujoco\nextra = mujoco.GLContext.__module__\n", MUJOCO_GL="glfw")
    assert r["env"] == {"MUJOCO_GL": "glfw", "PYOPENGL_PLATFORM": None}
    assert r["extra"] == "mujoco.glfw"


@pytest.mark.skipif(not HAS_TRITON, reason="triton not installed")
def test_mujoco_imported_before_twin_still_gets_triton_at_twin_import():
    # no EGL display exists yet after `import mujoco`: loading triton now still avoids the crash
    r = _child("import sys, mujoco\nbefore = 'triton' in sys.modules\nimport twin\nextra = before\n", MUJOCO_GL="egl")
    assert r["extra"] is False and "triton" in r["loaded"]


def test_prepare_gl_is_idempotent_and_the_hook_is_installed_once():
    r = _child("import os, sys, twin.gl as g\n"
               "a = g.prepare_gl(); os.environ['MUJOCO_GL'] = 'osmesa'; b = g.prepare_gl()\n"
               "g.install_import_hook()\n"
               "extra = [a, b, sum(isinstance(f, g._PrepareGLFirst) for f in sys.meta_path)]\n")
    assert r["extra"] == ["egl", "osmesa", 1]
    assert r["env"] == {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "egl"}  # set once, by the first call
