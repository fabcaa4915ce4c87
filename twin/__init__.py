"""MuJoCo digital twin of a 2017 Lincoln MKZ Hybrid with a Dataspeed drive-by-wire kit.

Importing the package loads nothing heavy: the OpenGL back-end defaults (``MUJOCO_GL=egl`` unless set)
and the triton-before-EGL load order are applied when ``mujoco`` or ``dm_control`` is first imported
(see :mod:`twin.gl`).
"""
from twin.gl import GL_HELP, install_import_hook

install_import_hook()

__all__ = ["GL_HELP", "__version__"]

__version__ = "0.1.0"
