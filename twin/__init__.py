"""MuJoCo digital twin of a 2017 Lincoln MKZ Hybrid with a Dataspeed drive-by-wire kit."""
import os as _os

# Off-screen rendering through EGL by default (Mesa's software EGL works with no GPU); set before
# dm_control or mujoco pick a backend. A user's own MUJOCO_GL wins.
_os.environ.setdefault("MUJOCO_GL", "egl")
_os.environ.setdefault("PYOPENGL_PLATFORM", _os.environ["MUJOCO_GL"] if _os.environ["MUJOCO_GL"] != "glfw" else "")

__version__ = "0.1.0"
