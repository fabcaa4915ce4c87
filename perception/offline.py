"""Run ultralytics with no network, and load torch's compiled parts in a safe order.

Import this module (or call :func:`configure_ultralytics`) before ``import ultralytics``. It

* sets ``YOLO_OFFLINE=true`` (the word; ``1`` is ignored by ultralytics) so nothing is fetched;
* points ``YOLO_CONFIG_DIR`` at a project cache folder (unless the user set one) and puts a font named
  ``Arial.ttf`` there — matplotlib's bundled DejaVu Sans — because ultralytics' font check ignores
  ``YOLO_OFFLINE`` and would otherwise try the network;
* turns off ultralytics' analytics sync and experiment-tracker callbacks;
* lets torch use the process's thread budget (:mod:`perception.threads`; every usable core unless a sweep
  split them) where ultralytics would cap it at ``cpu_count − 1``.

:func:`preload_triton` imports triton (torch's compiler back end, which bundles its own LLVM) *now*.
With this machine's torch build, triton loaded after Mesa's EGL driver (which loads another LLVM —
``import dm_control`` with ``MUJOCO_GL=egl`` or the first ``mujoco.Renderer`` is enough) crashes the
process with a segmentation fault; loaded before, both work. ``torchvision.ops``, ``torch._dynamo`` and
ultralytics' predict path import triton lazily, so the twin calls :func:`preload_triton` right before
``mujoco`` or ``dm_control`` is first imported (:mod:`twin.gl`; only where triton is installed).
"""
from __future__ import annotations

import importlib.util
import os
import shutil
from pathlib import Path

_CONFIGURED = False


def cache_dir() -> Path:
    """The project's cache folder (``$XDG_CACHE_HOME/mkz-twin`` or ``~/.cache/mkz-twin``)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "mkz-twin"


from perception.threads import thread_budget, usable_cpus  # noqa: E402,F401  (usable_cpus: re-exported)


def configure_ultralytics() -> Path:
    """Set the offline environment for ultralytics (idempotent); returns its config folder."""
    global _CONFIGURED
    os.environ["YOLO_OFFLINE"] = "true"
    cfg = Path(os.environ.setdefault("YOLO_CONFIG_DIR", str(cache_dir() / "ultralytics")))
    if not _CONFIGURED:
        cfg.mkdir(parents=True, exist_ok=True)
        font = cfg / "Arial.ttf"
        if not font.exists():
            import matplotlib
            src = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"
            shutil.copyfile(src, font)
        _CONFIGURED = True
        import ultralytics  # noqa: F401  (after the environment is set)
        import ultralytics.utils.torch_utils as torch_utils
        from ultralytics import settings
        # ultralytics resets torch to cpu_count − 1 threads on every device selection (1 on a 2-core machine);
        # the cores this process may run on (taskset / sched_setaffinity), not the machine's
        torch_utils.NUM_THREADS = thread_budget()
        wanted = {"sync": False, "tensorboard": False, "wandb": False, "mlflow": False, "clearml": False,
                  "comet": False, "dvc": False, "neptune": False, "raytune": False, "vscode_msg": False,
                  "openvino_msg": False, "weights_dir": str(cfg / "weights"), "runs_dir": str(cfg / "runs"),
                  "datasets_dir": str(cfg / "datasets")}
        settings.update({k: v for k, v in wanted.items() if k in settings})
    return cfg


def preload_triton() -> bool:
    """Import triton if it is installed (before any EGL/Mesa library is loaded); True if it was."""
    if importlib.util.find_spec("triton") is None:
        return False
    import triton  # noqa: F401
    return True


def preload_torch_extensions() -> bool:
    """Import torch's compiled extensions (torchvision.ops, triton) if installed; True if torch is present.

    Call before the first OpenGL (EGL) context is created in this process; later calls are cheap.
    """
    if importlib.util.find_spec("torch") is None:
        return False
    import torch  # noqa: F401
    if importlib.util.find_spec("triton") is not None:
        import triton  # noqa: F401
    if importlib.util.find_spec("torchvision") is not None:
        import torchvision.ops  # noqa: F401
    return True
