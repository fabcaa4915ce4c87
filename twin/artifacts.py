"""Run outputs, written atomically and only where they may go.

Every command that writes results goes through this module:

* :func:`check_output_dir` / :func:`check_output_file` refuse an output location before any work is done,
  with a one-line :class:`OutputError` naming the option as the user typed it.
* :func:`atomic_output_dir` yields a hidden temporary folder beside ``--out`` (``.NAME.XXXX.partial``) and
  renames it into place only when the ``with`` block ends without an exception, so a crashed or
  interrupted run never looks finished. :func:`atomic_output_file` does the same for one file (weights,
  JSON, logs), and :func:`write_json_atomic` writes one JSON file that way.

Which folders may be replaced
-----------------------------
``--out`` may name a folder that does not exist yet, an empty folder, or a *previous run*, which is then
replaced as a whole. A folder is a previous run when

1. it holds a regular file ``.twin-run`` (:data:`RUN_MARKER`, written by :func:`atomic_output_dir`: a
   small JSON object with the tool, its version, the command line and the UTC time), or
2. it was written before that marker existed: its top level holds a regular file ``metrics.json``,
   ``summary.json``, ``results.json`` or ``manifest.json`` whose content is a JSON object, or a
   ``data.yaml`` whose first line starts with ``# written by twin``, *and* no hidden entry (a name
   starting with ``.``), so that a checkout or an environment (``.git``, ``.venv``) is never taken for a run.

Anything else that is not empty is refused and never touched. The current folder, any folder holding it
and the filesystem root are always refused, and so is a location where nothing can be created (checked by
creating and removing a temporary entry in the nearest existing folder).

Interruption
------------
Ctrl-C raises :class:`KeyboardInterrupt`; the first atomic writer used in the main thread also installs a
SIGTERM handler (once per process) that raises :class:`Terminated` (a :class:`SystemExit` with status 143),
so that ``kill`` cleans up the same way: the temporary entry is removed and no output appears. A SIGTERM
handler installed before is chained: it is called instead, and decides (a process that ignores SIGTERM
keeps ignoring it). SIGINT and SIGTERM are held back while a temporary entry is created, removed or renamed
into place, so that the cleanup itself is not cut short.
"""
from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import sys
import tempfile
import threading
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterable, Iterator, Optional, Sequence, Union

import numpy as np

from twin import __version__

PathLike = Union[str, "os.PathLike[str]"]

RUN_MARKER = ".twin-run"
"""Name of the marker file that :func:`atomic_output_dir` writes into every output folder."""

LEGACY_RUN_FILES = ("metrics.json", "summary.json", "results.json", "manifest.json", "data.yaml")
"""Files that mark a folder written by this project before :data:`RUN_MARKER` existed."""

_LEGACY_YAML_HEADER = "# written by twin"


class OutputError(ValueError):
    """An output location is refused; the message is one line naming the option as the user typed it."""


class Terminated(SystemExit):
    """Raised in the main thread on SIGTERM once an atomic writer has run: exit status 128 + 15."""

    def __init__(self, code: int = 128 + signal.SIGTERM) -> None:
        super().__init__(code)


# ---------------------------------------------------------------------------------------------- checks
def _label(path: PathLike, option: str) -> str:
    return f"{option} {os.fspath(path)!r}"


def _umask() -> int:
    """The process umask, read without changing it where the system allows."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    old = os.umask(0o022)
    os.umask(old)
    return old


def _probe_creatable(folder: Path, label: str) -> None:
    """Raise unless an entry can be created under ``folder`` (or its nearest existing ancestor)."""
    anc = Path(os.path.abspath(folder))
    while not os.path.lexists(anc) and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise OutputError(f"{label}: {str(anc)!r} is not a folder, so nothing can be created under it")
    try:
        probe = tempfile.mkdtemp(prefix=".twin-probe-", dir=anc)
    except OSError as err:
        raise OutputError(f"{label}: nothing can be created in {str(anc)!r} ({err.strerror or err})") from None
    try:
        os.rmdir(probe)
    except OSError:
        pass


def _is_json_object(path: Path) -> bool:
    try:
        with open(path, encoding="utf-8") as fh:
            return isinstance(json.load(fh), dict)
    except (OSError, ValueError):
        return False


def _is_our_yaml(path: Path) -> bool:
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            return fh.readline().startswith(_LEGACY_YAML_HEADER)
    except OSError:
        return False


def is_previous_run(folder: PathLike) -> bool:
    """Whether ``folder`` is an output folder of ours (see the module notes for the exact rule).

    Parameters
    ----------
    folder : path-like
        An existing folder.

    Returns
    -------
    bool
        True when it carries :data:`RUN_MARKER`, or when it is a run written before the marker existed.
    """
    folder = Path(folder)
    if (folder / RUN_MARKER).is_file():
        return True
    try:
        names = os.listdir(folder)
    except OSError:
        return False
    if any(n.startswith(".") for n in names):
        return False
    for n in LEGACY_RUN_FILES:
        p = folder / n
        if n in names and p.is_file() and (_is_our_yaml(p) if n.endswith(".yaml") else _is_json_object(p)):
            return True
    return False


def _refuse_special_folder(path: PathLike, label: str) -> Path:
    """Refuse the current folder, a folder holding it and the root; returns the resolved path."""
    resolved = Path(path).resolve()
    cwd = Path.cwd().resolve()
    if resolved == Path(resolved.anchor):
        raise OutputError(f"{label}: the filesystem root cannot be an output folder; give a new or previous-run "
                          f"folder")
    if resolved == cwd:
        raise OutputError(f"{label}: the current folder cannot be an output folder; give a new or previous-run "
                          f"folder")
    if resolved in cwd.parents:
        raise OutputError(f"{label}: this folder holds the current folder and cannot be an output folder; give "
                          f"a new or previous-run folder")
    return resolved


def check_output_dir(path: PathLike, option: str = "--out") -> Path:
    """Refuse an output folder that must not be written or replaced; return it as a :class:`Path`.

    Parameters
    ----------
    path : path-like
        The folder as the user gave it.
    option : str
        The option name used in the message (``--out``, ``--save-dir`` …).

    Returns
    -------
    Path
        ``Path(path)``, unchanged.

    Raises
    ------
    OutputError
        For ``.``/``..``, the current folder or one holding it, the filesystem root, an existing path that
        is not a folder, a location where nothing can be created, and an existing folder that is not empty
        and not a previous run (see the module notes).
    """
    label = _label(path, option)
    text = os.fspath(path)
    if not text.strip():
        raise OutputError(f"{label}: an empty name cannot be an output folder; give a new or previous-run folder")
    p = Path(text)
    _refuse_special_folder(p, label)
    if os.path.lexists(p) and not p.is_dir():
        raise OutputError(f"{label}: this is a file, not a folder; give a new or previous-run folder")
    _probe_creatable(p.parent, label)
    if p.is_dir():
        try:
            empty = not os.listdir(p)
        except OSError as err:
            raise OutputError(f"{label}: the folder cannot be read ({err.strerror or err})") from None
        if not empty and not is_previous_run(p):
            raise OutputError(f"{label}: the folder is not empty and is not a previous run (no {RUN_MARKER} "
                              f"file); give a new or previous-run folder")
    return p


def _norm_suffixes(suffixes: Iterable[str]) -> list[str]:
    return [s.lower() if s.startswith(".") else f".{s.lower()}" for s in suffixes]


def check_output_file(path: PathLike, option: str = "--out",
                      suffixes: Optional[Sequence[str]] = None) -> Path:
    """Refuse an output file that cannot be written; return it as a :class:`Path`.

    Parameters
    ----------
    path : path-like
        The file as the user gave it.
    option : str
        The option name used in the message.
    suffixes : sequence of str, optional
        Allowed extensions (``".json"`` or ``"json"``, compared case-insensitively); any when None.

    Returns
    -------
    Path
        ``Path(path)``, unchanged.

    Raises
    ------
    OutputError
        For an empty name or one ending in a path separator, an existing folder, an existing entry that is
        not a regular file (a device, a pipe), a parent where nothing can be created, or an extension not in
        ``suffixes`` (the message lists them).
    """
    label = _label(path, option)
    text = os.fspath(path)
    if not text.strip():
        raise OutputError(f"{label}: an empty name cannot be an output file")
    p = Path(text)
    if text.endswith(("/", os.sep)) or p.name in ("", ".", "..") or p.is_dir():
        raise OutputError(f"{label}: this is a folder, not a file; give a file name")
    if os.path.lexists(p) and not p.is_file():
        raise OutputError(f"{label}: this exists and is not a regular file; give a file name")
    if suffixes is not None:
        allowed = _norm_suffixes(suffixes)
        if p.suffix.lower() not in allowed:
            got = repr(p.suffix) if p.suffix else "none"
            raise OutputError(f"{label}: extension {got} is not allowed; allowed: {', '.join(allowed)}")
    _probe_creatable(p.parent, label)
    return p


# ------------------------------------------------------------------------------------------ signals
_SIGTERM_LOCK = threading.Lock()
_SIGTERM_INSTALLED = False
_SIGTERM_PREVIOUS = None


def _on_sigterm(signum, frame) -> None:
    prev = _SIGTERM_PREVIOUS
    if callable(prev):
        prev(signum, frame)
        return
    raise Terminated(128 + signum)


def install_sigterm_handler() -> bool:
    """Make SIGTERM raise :class:`Terminated` in the main thread, so atomic writers clean up as on Ctrl-C.

    Installed once per process and only from the main thread; a previous Python handler is chained (called
    instead), and a process that ignores SIGTERM keeps ignoring it.

    Returns
    -------
    bool
        Whether the handler is in place after the call.
    """
    global _SIGTERM_INSTALLED, _SIGTERM_PREVIOUS
    with _SIGTERM_LOCK:
        if _SIGTERM_INSTALLED:
            return True
        if threading.current_thread() is not threading.main_thread():
            return False
        prev = signal.getsignal(signal.SIGTERM)
        if prev is signal.SIG_IGN:
            return False
        _SIGTERM_PREVIOUS = prev if callable(prev) and prev is not _on_sigterm else None
        signal.signal(signal.SIGTERM, _on_sigterm)
        _SIGTERM_INSTALLED = True
        return True


@contextmanager
def _signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back in this thread for the block; a pending one is delivered after it."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _remove(path: Path) -> None:
    if path.is_symlink() or not path.is_dir():
        try:
            path.unlink()
        except FileNotFoundError:
            pass
    else:
        shutil.rmtree(path, ignore_errors=True)


# ------------------------------------------------------------------------------------------- writers
def _marker(tool: str) -> dict:
    argv = list(sys.argv) or [tool]
    return {"tool": tool, "version": __version__, "command": " ".join([Path(argv[0]).name, *argv[1:]]),
            "time": datetime.now(timezone.utc).isoformat(timespec="seconds")}


@contextmanager
def atomic_output_dir(out: PathLike, option: str = "--out", tool: str = "twin") -> Iterator[Path]:
    """Yield a temporary folder; on success it replaces ``out``, on error or interruption it is removed.

    Parameters
    ----------
    out : path-like
        Final folder; checked with :func:`check_output_dir` first. Its parents are created.
    option : str
        The option name used in a refusal's message.
    tool : str
        Written into the :data:`RUN_MARKER` file.

    Yields
    ------
    Path
        The temporary folder (a hidden sibling of ``out``) to write into.

    Raises
    ------
    OutputError
        When ``out`` is refused, before anything is created; or when, at the end, ``out`` has meanwhile
        become a folder that is not a previous run (the new outputs are then removed, the folder kept).
    """
    out = check_output_dir(out, option)
    install_sigterm_handler()
    out.parent.mkdir(parents=True, exist_ok=True)
    mode = 0o777 & ~_umask()
    with _signals_held():
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
        os.chmod(tmp, mode)
    try:
        yield tmp
        write_json(tmp / RUN_MARKER, _marker(tool))
    except BaseException:
        with _signals_held():
            _remove(tmp)
        raise
    with _signals_held():
        if os.path.lexists(out):
            if out.is_dir() and (not os.listdir(out) or is_previous_run(out)):
                old = out.with_name(f".{out.name}.{secrets.token_hex(4)}.old")
                out.rename(old)
                tmp.rename(out)
                _remove(old)
            else:
                _remove(tmp)
                raise OutputError(f"{_label(out, option)}: the folder changed during the run and is no longer "
                                  f"empty or a previous run; it was left as it is and nothing was written")
        else:
            tmp.rename(out)


@contextmanager
def atomic_output_file(path: PathLike, option: str = "--out",
                       suffixes: Optional[Sequence[str]] = None) -> Iterator[Path]:
    """Yield a temporary file name beside ``path``; on success it is renamed to ``path``, else removed.

    Parameters
    ----------
    path : path-like
        Final file; checked with :func:`check_output_file` first. Its parents are created.
    option : str
        The option name used in a refusal's message.
    suffixes : sequence of str, optional
        Allowed extensions, passed to :func:`check_output_file`.

    Yields
    ------
    Path
        An empty temporary file (``.STEM.XXXX.partial.EXT``: it keeps the extension, for writers that choose
        the format by it) to write or overwrite.
    """
    path = check_output_file(path, option, suffixes)
    install_sigterm_handler()
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = 0o666 & ~_umask()
    with _signals_held():
        fd, name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".partial{path.suffix}", dir=path.parent)
        os.close(fd)
        tmp = Path(name)
        os.chmod(tmp, mode)
    try:
        yield tmp
    except BaseException:
        with _signals_held():
            _remove(tmp)
        raise
    with _signals_held():
        try:
            os.replace(tmp, path)
        except BaseException:
            _remove(tmp)
            raise


def write_json(path: PathLike, data: dict) -> None:
    """Write ``data`` as indented JSON (keys in insertion order; NaN refused)."""
    Path(path).write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")


def write_json_atomic(path: PathLike, data: dict, option: str = "--out") -> None:
    """Write a JSON file beside its final name, then rename it into place (see :func:`atomic_output_file`)."""
    with atomic_output_file(path, option) as tmp:
        write_json(tmp, data)


def write_csv(path: PathLike, columns: Sequence[str], rows: np.ndarray) -> None:
    """Write a numeric table with a header line; NaN cells stay empty."""
    with open(path, "w") as fh:
        fh.write(",".join(columns) + "\n")
        for row in rows:
            fh.write(",".join("" if np.isnan(v) else f"{v:.6g}" for v in row) + "\n")
