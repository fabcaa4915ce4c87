"""MuJoCo digital twin of a 2017 Lincoln MKZ Hybrid with a Dataspeed drive-by-wire kit."""
import os as _os

# Off-screen rendering through EGL by default (Mesa's software EGL works with no GPU); set before
# dm_control or mujoco pick a backend. A user's own MUJOCO_GL wins.
_os.environ.setdefault("MUJOCO_GL", "egl")
if _os.environ["MUJOCO_GL"] in ("egl", "osmesa"):
    _os.environ.setdefault("PYOPENGL_PLATFORM", _os.environ["MUJOCO_GL"])

GL_HELP = ("Set the environment variable MUJOCO_GL to one of: 'egl' (the default; needs libEGL — Mesa's "
           "software EGL works without a GPU), 'osmesa' (needs libOSMesa), 'glfw' (needs a display).")
"""How to fix an OpenGL back end that does not start."""

# triton (torch's compiler, with its own LLVM) must load before Mesa's EGL driver or the process crashes
# later when torchvision/ultralytics import it; see perception.offline.preload_triton.
from perception.offline import preload_triton as _preload_triton  # noqa: E402

_preload_triton()

try:  # mujoco opens its OpenGL back end on import: say clearly what to do if that fails
    import mujoco as _mujoco  # noqa: F401
except (ImportError, AttributeError, OSError) as _err:
    raise ImportError(f"MuJoCo could not load its OpenGL back end MUJOCO_GL={_os.environ['MUJOCO_GL']!r}: "
                      f"{_err!r}. {GL_HELP}") from _err

__version__ = "0.1.0"
