"""The OpenGL back end and the load order it needs, applied right before MuJoCo or dm_control is imported.

Three things must happen, in this order, before the first off-screen frame (and, first of all, the thread
variables of OpenMP, the BLAS libraries and llvmpipe not set by the user get this process's budget,
:func:`perception.threads.default_thread_env`):

1. ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM`` for ``egl``/``osmesa``) must be set. ``mujoco`` binds its
   ``GLContext`` class and ``dm_control`` its renderer from ``MUJOCO_GL`` *when they are imported*; with
   the variable unset both pick GLFW, which needs a display. The twin's default is ``egl`` (Mesa's
   software EGL works without a GPU); a user's own setting wins.
2. triton (torch's compiler, with its own LLVM) must be loaded before Mesa's EGL driver initialises a
   display (which loads Mesa's LLVM), or the process crashes later when ``torchvision.ops`` or
   ultralytics import triton (:func:`perception.offline.preload_triton`). ``import mujoco`` with
   ``MUJOCO_GL=egl`` loads ``libEGL`` but no display yet; ``import dm_control`` with ``MUJOCO_GL=egl``
   creates its EGL display at import time, and ``mujoco.Renderer`` creates one when it opens.
3. Only then may ``mujoco`` and ``dm_control`` be imported.

Any module of the twin may be the first to import ``mujoco`` or ``dm_control`` (the simulator, the scene
builders, the camera, the benches), so the single place where this is done is that first import itself:
:func:`install_import_hook` (called by ``twin/__init__.py``, and loading nothing) puts a finder on
``sys.meta_path`` that runs :func:`prepare_gl` when ``mujoco`` or ``dm_control`` is about to be imported,
and turns a failure of their OpenGL back end at import into an ``ImportError`` that says how to fix it
(:data:`GL_HELP`). ``import twin`` alone therefore loads neither mujoco, dm_control, torch nor triton.
"""
from __future__ import annotations

import importlib.abc
import importlib.machinery
import os
import sys
import types

GL_HELP = ("Set the environment variable MUJOCO_GL to one of: 'egl' (the default; needs libEGL — Mesa's "
           "software EGL works without a GPU), 'osmesa' (needs libOSMesa), 'glfw' (needs a display).")
"""How to fix an OpenGL back end that does not start."""

DEFAULT_BACKEND = "egl"
"""The ``MUJOCO_GL`` the twin uses when the user has set none."""

GL_MODULES = ("mujoco", "dm_control")
"""Top-level packages that choose their OpenGL back end when imported."""

_prepared = False


def prepare_gl() -> str:
    """Set the OpenGL back-end defaults and preload triton, once per process.

    Call before ``mujoco`` or ``dm_control`` is imported (the import hook of :func:`install_import_hook`
    does); later calls do nothing.

    Returns
    -------
    str
        The back end in use, ``os.environ["MUJOCO_GL"]``.
    """
    global _prepared
    if not _prepared:
        os.environ.setdefault("MUJOCO_GL", DEFAULT_BACKEND)
        backend = os.environ["MUJOCO_GL"]
        if backend in ("egl", "osmesa"):
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
        from perception.threads import default_thread_env
        default_thread_env()          # the thread pools' sizes, before OpenMP, BLAS or llvmpipe load
        from perception.offline import preload_triton
        preload_triton()
        _prepared = True
    return os.environ["MUJOCO_GL"]


class _ExplainGLFailure(importlib.abc.Loader):
    """Runs a package's own loader; an OpenGL failure while it executes is re-raised with :data:`GL_HELP`."""

    def __init__(self, loader: importlib.abc.Loader) -> None:
        self._loader = loader

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType | None:
        """Delegate module creation to the package's loader."""
        return self._loader.create_module(spec)

    def exec_module(self, module: types.ModuleType) -> None:
        """Execute the package with its own loader (visible as its ``__loader__`` from the start)."""
        module.__loader__ = self._loader
        if module.__spec__ is not None:
            module.__spec__.loader = self._loader
        try:
            self._loader.exec_module(module)
        except (ImportError, AttributeError, OSError) as err:
            raise ImportError(f"{module.__name__} could not load its OpenGL back end "
                              f"MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}: {err!r}. {GL_HELP}") from err


class _PrepareGLFirst(importlib.abc.MetaPathFinder):
    """Runs :func:`prepare_gl` just before ``mujoco`` or ``dm_control`` is first imported."""

    def find_spec(self, fullname: str, path, target=None) -> importlib.machinery.ModuleSpec | None:
        """Prepare the back end and find the package with the other finders; None for any other name."""
        if fullname not in GL_MODULES:
            return None
        prepare_gl()
        for finder in sys.meta_path:
            find = getattr(finder, "find_spec", None)
            if finder is self or find is None:
                continue
            spec = find(fullname, path, target)
            if spec is not None:
                if spec.loader is not None and hasattr(spec.loader, "exec_module"):
                    spec.loader = _ExplainGLFailure(spec.loader)
                return spec
        return None


def install_import_hook() -> None:
    """Make the first import of ``mujoco`` or ``dm_control`` run :func:`prepare_gl` first (idempotent).

    If one of them is already imported (the caller imported it before the twin), :func:`prepare_gl` runs
    at once so that triton still loads before the first EGL display, where that is still possible.
    """
    if not any(isinstance(f, _PrepareGLFirst) for f in sys.meta_path):
        sys.meta_path.insert(0, _PrepareGLFirst())
    if any(name in sys.modules for name in GL_MODULES):
        prepare_gl()
