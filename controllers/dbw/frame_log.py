"""Frame logs (candump ``.log``, Vector ``.asc``, ``.blf``) written with python-can's writers.

A log is written beside its final name (``.NAME.partial.EXT``) and renamed into place when it is closed,
so an interrupted process never leaves a file that looks complete.
"""
from __future__ import annotations

import os
from pathlib import Path

import can

from controllers.dbw.errors import HilConfigError

WRITERS = {".log": can.CanutilsLogWriter, ".asc": can.ASCWriter, ".blf": can.BLFWriter}
"""Log writer by file extension: candump, Vector ASC, Vector BLF."""


def check_log_path(path: Path) -> Path:
    """Refuse a log file whose extension has no writer (naming the allowed ones)."""
    path = Path(path)
    if path.suffix.lower() not in WRITERS:
        raise HilConfigError(f"--log {str(path)!r}: unknown log format {path.suffix!r}; allowed extensions: "
                             f"{', '.join(WRITERS)} (candump, ASC, BLF)")
    return path


def looks_like_frame_log(path: Path) -> bool:
    """Whether an existing file is a frame log a run may overwrite: empty, or its start is a candump line
    (``(t) iface ID#DATA``), an ASC header (``date …`` / ``base hex``) or a BLF file's ``LOGG`` signature."""
    import re
    path = Path(path)
    with open(path, "rb") as f:
        head = f.read(2048)
    if not head.strip():
        return True
    ext = path.suffix.lower()
    if ext == ".blf":
        return head[:4] == b"LOGG"
    text = head.decode("latin-1", errors="replace")
    if ext == ".asc":
        return bool(re.search(r"^\s*(date |base hex)", text, re.MULTILINE))
    first = next((ln for ln in text.splitlines() if ln.strip()), "")
    return bool(re.match(r"^\(\d+(\.\d+)?\)\s+\S+\s+[0-9A-Fa-f]+#", first.strip()))


class FrameLog:
    """Every frame sent and received, into a python-can log writer chosen by the file's extension.

    Parameters
    ----------
    path : Path
        Final file name (``.log``, ``.asc`` or ``.blf``).
    channel : str
        Channel name written with each frame.
    """

    def __init__(self, path: Path, channel: str = "can0") -> None:
        self.path = check_log_path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")
        self._writer = WRITERS[self.path.suffix.lower()](str(self._tmp))
        self.channel = channel
        self.frames = 0

    def write(self, msg: can.Message, timestamp_s: float, is_rx: bool) -> None:
        """Log ``msg`` stamped ``timestamp_s`` (s), as received (``is_rx``) or sent."""
        self._writer.on_message_received(can.Message(
            timestamp=timestamp_s, arbitration_id=msg.arbitration_id, data=bytes(msg.data), dlc=len(msg.data),
            is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
            is_error_frame=msg.is_error_frame, is_rx=is_rx, channel=self.channel))
        self.frames += 1

    def close(self) -> None:
        """Flush, close and rename the log into place."""
        if self._writer is None:
            return
        self._writer.stop()
        self._writer = None
        os.replace(self._tmp, self.path)

    def __enter__(self) -> "FrameLog":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
