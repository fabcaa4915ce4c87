"""``twin can-decode``: a frame log (candump, ASC, BLF; written by :mod:`controllers.dbw.frame_log`) → one
CSV per message, PNG plots and a summary JSON, decoded with the DBC.

Reading never stops at a bad line. The text formats are read line by line and each line that is not a
frame is counted by kind (:data:`LINE_ERROR_KINDS`) in the summary's ``malformed`` block, beside the frame
kinds of :data:`~controllers.dbw.errors.FRAME_ERROR_KINDS`:

``unparsable_line``
    not the shape of a frame line (wrong fields, no ``#`` in a candump line, no time stamp in an ASC line);
``bad_timestamp``
    a frame line whose time stamp is not a number;
``bad_hex``
    an ID, a DLC or a data byte that is not a hexadecimal (``base dec``: decimal) number;
``missing_data``
    an ASC frame with fewer data bytes than its DLC;
``truncated_line``
    the last line, without its newline, that does not parse (a log cut mid-token); a cut last line that
    still parses is kept and checked like any frame;
``corrupt_data``
    BLF: the frames that the file header announces but that could not be read once the data became
    unreadable (at least 1); the frames before are kept.

ASC header lines (``date``, ``base``, comments, trigger blocks) and events that are not CAN frames
(statistics, chip status, J1939 …) are skipped, not counted as malformed. A log in which no frame can be
read at all (an empty file, random bytes, a garbage ASC, a file that is not BLF) raises
:class:`~controllers.dbw.errors.HilConfigError` naming the file and what was found, never "0 frames".
"""
from __future__ import annotations

import json
import logging
import math
import re
import struct
import zlib
from collections import Counter, defaultdict
from pathlib import Path
from typing import Iterable, Iterator, Optional

import can
import numpy as np
from can.io import blf as _blf
from can.io.blf import BLFParseError
from can.util import dlc2len

from twin.artifacts import atomic_output_dir, write_csv, write_json
from controllers.dbw.codec import decode_frame
from controllers.dbw.errors import FRAME_ERROR_KINDS, CanFrameError, HilConfigError
from controllers.dbw.frame_log import WRITERS

LOG = logging.getLogger("twin.hil")

LINE_ERROR_KINDS = ("unparsable_line", "bad_timestamp", "bad_hex", "missing_data", "truncated_line",
                    "corrupt_data")
"""Kinds of unreadable log content, counted in the summary beside the frame error kinds."""

_KIND_WORDS = {"unparsable_line": "unparsable", "bad_timestamp": "bad time stamp", "bad_hex": "bad hex",
               "missing_data": "missing data bytes", "truncated_line": "cut short", "corrupt_data": "corrupt"}
_MAX_EXAMPLES = 20
_HEX = re.compile(r"[0-9A-Fa-f]+")
_DEC = re.compile(r"[0-9]+")
_FLOAT = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_ASC_META = re.compile(r"(date\s|base\s|//|(no\s+)?internal\s+events\s+logged|begin\s+triggerblock|"
                       r"end\s+triggerblock)", re.IGNORECASE)
_ASC_BASE = re.compile(r"base\s+(hex|dec)\b", re.IGNORECASE)
_BLF_MAX_CHANNEL = 256
_BLF_MAX_GAP_S = 60.0
_CAN_ERR_FLAG = 0x20000000
_CAN_ERR_BUSERROR = 0x00000080


class LogLineError(ValueError):
    """One unreadable log line: ``kind`` (one of :data:`LINE_ERROR_KINDS`) and a short description.

    Parameters
    ----------
    kind : str
        One of :data:`LINE_ERROR_KINDS`.
    detail : str
        What is wrong with the line.
    """

    def __init__(self, kind: str, detail: str) -> None:
        super().__init__(detail)
        self.kind = kind


def _int(text: str, base: int, what: str) -> int:
    if not (_HEX if base == 16 else _DEC).fullmatch(text):
        raise LogLineError("bad_hex", f"{what} {text[:24]!r} is not a {'hexadecimal' if base == 16 else 'decimal'} "
                         f"number")
    return int(text, base)


def _float(text: str, what: str = "time stamp") -> float:
    if not _FLOAT.fullmatch(text):
        raise LogLineError("bad_timestamp", f"{what} {text[:24]!r} is not a number")
    return float(text)


def _channel(text: str):
    return int(text) if _DEC.fullmatch(text) else text


def parse_candump_line(line: str) -> can.Message:
    """One ``candump -L`` line (``(1.5) can0 065#0011223344556677 R``) as a frame.

    Parameters
    ----------
    line : str
        The line, without its newline.

    Returns
    -------
    can.Message
        The frame (python-can's conventions: an ID longer than 3 digits is extended; an ID with the error
        flag and the bus-error bit is an error frame; ``##F…`` is CAN FD; ``#R`` is a remote frame).

    Raises
    ------
    LogLineError
        ``unparsable_line``, ``bad_timestamp`` or ``bad_hex``.
    """
    fields = line.split()
    is_rx = True
    if len(fields) == 4 and fields[3] in ("R", "T", "r", "t"):
        is_rx = fields[3] in ("R", "r")
        fields = fields[:3]
    if len(fields) != 3:
        raise LogLineError("unparsable_line", f"{len(fields)} fields, expected '(time) channel ID#DATA [R|T]'")
    stamp, channel, frame = fields
    if not (stamp.startswith("(") and stamp.endswith(")")):
        raise LogLineError("unparsable_line", f"{stamp[:24]!r} is not a '(time stamp)'")
    timestamp = _float(stamp[1:-1])
    if "#" not in frame:
        raise LogLineError("unparsable_line", f"{frame[:24]!r} has no '#' between the ID and the data")
    id_text, data = frame.split("#", 1)
    if not 1 <= len(id_text) <= 8:
        raise LogLineError("bad_hex", f"ID {id_text[:24]!r} is not 1 to 8 hexadecimal digits")
    can_id = _int(id_text, 16, "ID")
    is_fd = brs = esi = False
    if data.startswith("#"):
        if len(data) < 2:
            raise LogLineError("unparsable_line", "CAN FD frame without its flags digit")
        flags = _int(data[1], 16, "CAN FD flags")
        is_fd, brs, esi, data = True, bool(flags & 1), bool(flags & 2), data[2:]
    remote = data[:1] in ("R", "r")
    if remote:
        dlc = _int(data[1:], 16, "remote DLC") if len(data) > 1 else 0
        payload = None
    else:
        data = data.replace(".", "")
        if data and not _HEX.fullmatch(data):
            raise LogLineError("bad_hex", f"data {data[:24]!r} is not hexadecimal")
        if len(data) % 2:
            raise LogLineError("bad_hex", f"data {data[:24]!r} has an odd number of hex digits")
        payload = bytes.fromhex(data)
        dlc = len(payload)
    if can_id & _CAN_ERR_FLAG and can_id & _CAN_ERR_BUSERROR:
        return can.Message(timestamp=timestamp, is_error_frame=True, is_rx=is_rx, channel=_channel(channel))
    return can.Message(timestamp=timestamp, arbitration_id=can_id & 0x1FFFFFFF, is_extended_id=len(id_text) > 3,
                       is_remote_frame=remote, is_fd=is_fd, bitrate_switch=brs, error_state_indicator=esi,
                       is_rx=is_rx, dlc=dlc, data=payload, channel=_channel(channel), check=False)


class _AscState:
    """What an ASC header sets for the lines after it: the number base of IDs and data."""

    def __init__(self) -> None:
        self.base = 16


def _asc_bytes(tokens: list[str], n: int, base: int) -> bytes:
    if len(tokens) < n:
        raise LogLineError("missing_data", f"{len(tokens)} data bytes, the DLC says {n}")
    out = bytearray()
    for t in tokens[:n]:
        if len(t) > (2 if base == 16 else 3):
            raise LogLineError("bad_hex", f"data byte {t[:24]!r} is not one byte")
        v = _int(t, base, "data byte")
        if v > 255:
            raise LogLineError("bad_hex", f"data byte {t!r} is not one byte")
        out.append(v)
    return bytes(out)


def _asc_id(text: str, base: int) -> tuple[int, bool]:
    ext = text[-1:] in ("x", "X")
    return _int(text[:-1] if ext else text, base, "ID"), ext


def parse_asc_line(line: str, state: Optional[_AscState] = None) -> Optional[can.Message]:
    """One Vector ASC line as a frame, or None for a header line or an event that is not a CAN frame.

    Parameters
    ----------
    line : str
        The line, without its newline.
    state : _AscState, optional
        The header state (``base hex|dec``), updated by a ``base`` line.

    Returns
    -------
    can.Message or None
        The frame (channel numbers from 0, as python-can's ``ASCReader``).

    Raises
    ------
    LogLineError
        ``unparsable_line``, ``bad_timestamp``, ``bad_hex`` or ``missing_data``.
    """
    state = state or _AscState()
    text = line.strip()
    if _ASC_META.match(text):
        if m := _ASC_BASE.match(text):
            state.base = 10 if m.group(1).lower() == "dec" else 16
        return None
    tok = text.split()
    looks_like_frame = len(tok) >= 4 and (tok[1] == "CANFD" or (_DEC.fullmatch(tok[1]) and tok[3] in ("Rx", "Tx")))
    if not tok or not _FLOAT.fullmatch(tok[0]):
        if looks_like_frame:
            _float(tok[0])
        raise LogLineError("unparsable_line", f"{text[:32]!r} is neither an ASC header line nor a time-stamped event")
    timestamp = float(tok[0])
    base = state.base
    if len(tok) >= 3 and _DEC.fullmatch(tok[1]) and tok[2].lower() == "errorframe":
        return can.Message(timestamp=timestamp, is_error_frame=True, channel=int(tok[1]) - 1)
    if len(tok) >= 5 and _DEC.fullmatch(tok[1]) and tok[3] in ("Rx", "Tx"):
        can_id, ext = _asc_id(tok[2], base)
        kw = dict(timestamp=timestamp, arbitration_id=can_id, is_extended_id=ext, is_rx=tok[3] == "Rx",
                  channel=int(tok[1]) - 1, check=False)
        kind = tok[4].lower()
        if kind == "r":
            dlc = _int(tok[5], base, "DLC") if len(tok) > 5 else 0
            return can.Message(is_remote_frame=True, dlc=dlc, **kw)
        if kind != "d":
            raise LogLineError("unparsable_line", f"frame type {tok[4][:8]!r} is neither 'd' (data) nor 'r' (remote)")
        if len(tok) < 6:
            raise LogLineError("missing_data", "no DLC after 'd'")
        dlc = dlc2len(min(_int(tok[5], base, "DLC"), 15))
        return can.Message(data=_asc_bytes(tok[6:], min(8, dlc), base), dlc=dlc, **kw)
    if len(tok) >= 5 and tok[1] == "CANFD":
        if not _DEC.fullmatch(tok[2]):
            raise LogLineError("unparsable_line", f"CAN FD channel {tok[2][:8]!r} is not a number")
        kw = dict(timestamp=timestamp, is_fd=True, is_rx=tok[3] == "Rx", channel=int(tok[2]) - 1, check=False)
        if tok[4].lower() == "errorframe":
            return can.Message(is_error_frame=True, **kw)
        can_id, ext = _asc_id(tok[4], base)
        rest = tok[5:] if len(tok) > 5 and _DEC.fullmatch(tok[5]) else tok[6:]   # optional symbolic name
        if len(rest) < 4:
            raise LogLineError("missing_data", "CAN FD frame without BRS, ESI, DLC and data length")
        brs, esi, dlc_text, n_text = rest[:4]
        _int(dlc_text, 16, "DLC")
        n = _int(n_text, 10, "data length")
        if n == 0:
            return can.Message(arbitration_id=can_id, is_extended_id=ext, is_remote_frame=True,
                               dlc=int(dlc_text, 16), bitrate_switch=brs == "1", error_state_indicator=esi == "1",
                               **kw)
        return can.Message(arbitration_id=can_id, is_extended_id=ext, data=_asc_bytes(rest[4:], n, base), dlc=n,
                           bitrate_switch=brs == "1", error_state_indicator=esi == "1", **kw)
    return None        # a time-stamped event that is not a CAN frame: statistics, chip status, J1939 …


def _inflate(data: bytes, step: int = 64) -> tuple[bytes, Optional[Exception]]:
    """Inflate a zlib stream as far as it goes: ``(what came out, the error that stopped it or None)``."""
    z = zlib.decompressobj()
    out = []
    try:
        for i in range(0, len(data), step):
            out.append(z.decompress(data[i:i + step]))
        out.append(z.flush())
    except zlib.error as err:
        return b"".join(out), err
    return b"".join(out), None if z.eof else EOFError("compressed container cut short")


class _SalvagingBLFReader(can.BLFReader):
    """python-can's BLF reader, yielding every frame before a corrupt or cut container before it raises.

    Its top-level loop is redone here (python-can inflates a whole container at once, so one bad byte
    loses all its frames, and a file cut short ends silently); objects are parsed by python-can. Frames
    kept from a damaged container are counted in ``suspect_frames``: a container has one checksum, so a
    changed byte inside one of them cannot be told.
    """

    def __init__(self, file: str) -> None:
        super().__init__(file)
        self.suspect_frames = 0
        self.skipped_containers = 0
        self._last_ts: Optional[float] = None

    def __iter__(self) -> Iterator[can.Message]:
        head_struct = _blf.OBJ_HEADER_BASE_STRUCT
        while True:
            head = self.file.read(head_struct.size)
            if not head:
                break
            if len(head) < head_struct.size:
                raise EOFError("file cut short inside an object header")
            signature, _, _, obj_size, obj_type = head_struct.unpack(head)
            if signature != b"LOBJ" or obj_size < head_struct.size:
                raise BLFParseError("no valid object header")
            body = self.file.read(obj_size - head_struct.size)
            cut = len(body) < obj_size - head_struct.size
            self.file.read(obj_size % 4)
            if obj_type == _blf.LOG_CONTAINER:
                if len(body) < _blf.LOG_CONTAINER_STRUCT.size:
                    raise EOFError("file cut short inside a container header")
                method, _ = _blf.LOG_CONTAINER_STRUCT.unpack_from(body)
                payload = body[_blf.LOG_CONTAINER_STRUCT.size:]
                err: Optional[Exception] = None
                if method == _blf.NO_COMPRESSION:
                    data = payload
                elif method == _blf.ZLIB_DEFLATE:
                    data, err = _inflate(payload)
                else:
                    self.skipped_containers += 1
                    continue
                if cut and err is None:
                    err = EOFError("file cut short inside a container")
                if err is None:
                    for msg in self._parse_container(data):
                        self._last_ts = msg.timestamp
                        yield msg
                    continue
                # inflated data goes wrong from the damage on, possibly before zlib notices: keep the frames
                # up to the first implausible one (time stamp backwards, past the stop time or a minute
                # after the frame before; a channel or a length no CAN frame has)
                try:
                    for msg in self._parse_container(data):
                        if not self._plausible(msg):
                            break
                        self._last_ts = msg.timestamp
                        self.suspect_frames += 1
                        yield msg
                except (BLFParseError, struct.error, ValueError):
                    pass
                raise err
            if cut:
                raise EOFError("file cut short inside an object")
        self.stop()

    def _plausible(self, msg: can.Message) -> bool:
        """Whether a frame from a damaged container still looks like the frames before it."""
        if msg.channel is not None and not -1 <= msg.channel < _BLF_MAX_CHANNEL:
            return False
        if len(msg.data) > 64 or msg.dlc > 64:
            return False
        stop = self.stop_timestamp if self.stop_timestamp > self.start_timestamp > 0 else math.inf
        if msg.timestamp > stop + 1e-3:
            return False
        last = self._last_ts
        return last is None or last - 1e-6 <= msg.timestamp <= last + _BLF_MAX_GAP_S


class FrameLogReader:
    """The frames of a candump / ASC / BLF log, with the unreadable content counted instead of raised.

    Iterate it once for the frames (:class:`can.Message`); afterwards ``problems`` counts the unreadable
    lines or BLF data by kind (:data:`LINE_ERROR_KINDS`) and ``examples`` describes the first few.

    Parameters
    ----------
    path : Path
        An existing log file with a known extension (see :func:`read_log`).

    Raises
    ------
    HilConfigError
        At the end of the iteration, when no frame at all could be read; the message names the file and
        what it held (e.g. ``no CAN frame in 12 lines (12 unparsable)``).
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.format = self.path.suffix.lower()
        self.problems: Counter = Counter({k: 0 for k in LINE_ERROR_KINDS})
        self.examples: list[str] = []
        self.lines = 0
        self.skipped = 0
        self.frames = 0
        self.suspect = 0
        self._blf_note: Optional[str] = None

    def _problem(self, kind: str, where: str, detail: str, n: int = 1) -> None:
        self.problems[kind] += n
        if len(self.examples) < _MAX_EXAMPLES:
            self.examples.append(f"{where}: {kind}: {detail}")

    def __iter__(self) -> Iterator[can.Message]:
        frames = self._blf() if self.format == ".blf" else self._text()
        for msg in frames:
            self.frames += 1
            yield msg
        if self.frames == 0:
            raise HilConfigError(f"LOG {str(self.path)!r}: {self._nothing_found()}")

    def _text(self) -> Iterator[can.Message]:
        state = _AscState()
        parse = parse_candump_line if self.format == ".log" else (lambda ln: parse_asc_line(ln, state))
        with open(self.path, "rb") as fh:
            for number, raw in enumerate(fh, start=1):
                line = raw.decode("utf-8", errors="replace").strip()
                if not line:
                    continue
                self.lines += 1
                try:
                    msg = parse(line)
                except LogLineError as err:
                    cut = not raw.endswith(b"\n")
                    self._problem("truncated_line" if cut else err.kind, f"line {number}",
                                  f"{err} (last line, no newline)" if cut else str(err))
                    continue
                if msg is None:
                    self.skipped += 1
                    continue
                yield msg

    def _blf(self) -> Iterator[can.Message]:
        size = self.path.stat().st_size
        try:
            reader = _SalvagingBLFReader(str(self.path))
        except (BLFParseError, struct.error, ValueError, OSError):
            self._blf_note = f"not a BLF file ({size} bytes, no 'LOGG' file header)"
            return
        announced = int(reader.object_count)
        it = iter(reader)
        try:
            while True:
                try:
                    msg = next(it)
                except StopIteration:
                    break
                except (BLFParseError, struct.error, zlib.error, ValueError, OverflowError, EOFError) as err:
                    pos = reader.file.tell()
                    lost = max(announced - self.frames, 1)
                    self.suspect = reader.suspect_frames
                    self._problem("corrupt_data", f"byte {pos} of {size}",
                                  f"unreadable BLF data ({type(err).__name__}: {err or 'bad object'}); "
                                  f"{lost} frame(s) of the {announced} announced not read"
                                  + (f"; the {self.suspect} read from the damaged container may hold wrong bytes"
                                     if self.suspect else ""), n=lost)
                    self._blf_note = f"BLF data unreadable after byte {pos} of {size}"
                    break
                yield msg
        finally:
            reader.stop()
        if reader.skipped_containers:
            self._problem("corrupt_data", "BLF", f"{reader.skipped_containers} container(s) with an unknown "
                          f"compression method skipped", n=reader.skipped_containers)
        if self._blf_note is None:
            self._blf_note = f"{announced} objects announced, none a CAN frame"

    def _nothing_found(self) -> str:
        if self.format == ".blf":
            return f"no CAN frame: {self._blf_note}"
        if self.lines == 0:
            return "empty file, no CAN frame"
        parts = [f"{n} {_KIND_WORDS[k]}" for k, n in self.problems.items() if n]
        if self.skipped:
            parts.append(f"{self.skipped} header or event lines")
        return f"no CAN frame in {self.lines} lines ({', '.join(parts)})"


def read_log(path: Path) -> FrameLogReader:
    """The frames of a candump / ASC / BLF log (see :class:`FrameLogReader`).

    Raises
    ------
    HilConfigError
        The file does not exist, is a folder, cannot be read, or its extension is not a log format.
    """
    path = Path(path)
    if path.is_dir():
        raise HilConfigError(f"LOG {str(path)!r}: is a folder, not a log file")
    if not path.is_file():
        raise HilConfigError(f"LOG {str(path)!r}: no such file")
    if path.suffix.lower() not in WRITERS:
        raise HilConfigError(f"LOG {str(path)!r}: unknown log format {path.suffix!r}; allowed: {', '.join(WRITERS)}")
    try:
        with open(path, "rb"):
            pass
    except OSError as err:
        raise HilConfigError(f"LOG {str(path)!r}: cannot be read ({err.strerror or err})") from None
    return FrameLogReader(path)


def decode_messages(frames: Iterable[can.Message]) -> tuple[dict, dict]:
    """Decode frames: ``({message: {"time_s": [...], signal: [...]}}, summary)``.

    ``time_s`` is the frame's time stamp minus the first frame's. Malformed frames and unknown IDs are
    counted (by kind) in the summary, never raised; when ``frames`` is a :class:`FrameLogReader`, its
    unreadable lines are counted there too (``malformed`` holds both sets of kinds).
    """
    tables: dict = {}
    counts: Counter = Counter()
    errors: Counter = Counter({k: 0 for k in FRAME_ERROR_KINDS})
    unknown_ids: Counter = Counter()
    examples: list[str] = []
    t0 = None
    t = 0.0
    n = 0
    for msg in frames:
        n += 1
        if t0 is None:
            t0 = float(msg.timestamp)
        t = float(msg.timestamp) - t0
        try:
            d = decode_frame(msg)
        except CanFrameError as err:
            errors[err.kind] += 1
            if err.kind == "unknown_id":
                unknown_ids[f"0x{msg.arbitration_id:03X}"] += 1
            if len(examples) < _MAX_EXAMPLES:
                examples.append(f"t={t:.3f} s {err}")
            continue
        counts[d.name] += 1
        tab = tables.setdefault(d.name, defaultdict(list))
        tab["time_s"].append(t)
        for k, v in d.signals.items():
            tab[k].append(float(v))
    summary = {"frames": n, "decoded": int(sum(counts.values())), "messages": dict(sorted(counts.items()))}
    if isinstance(frames, FrameLogReader):
        errors.update(frames.problems)
        examples = (frames.examples + examples)[:_MAX_EXAMPLES]
        summary.update(format=frames.format, lines=frames.lines, skipped_lines=frames.skipped,
                       suspect_frames=frames.suspect)
    summary.update(malformed=dict(errors), malformed_total=int(sum(errors.values())),
                   unknown_ids=dict(sorted(unknown_ids.items())), examples=examples,
                   duration_s=0.0 if t0 is None else t)
    return tables, summary


def _plot(name: str, table: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from controllers.dbw.dbc import load_dbc
    sigs = [k for k in table if k != "time_s"]
    units = {s.name: s.unit or "" for s in load_dbc().get_message_by_name(name).signals}
    fig, axes = plt.subplots(len(sigs), 1, figsize=(8, 1.4 * len(sigs) + 0.8), sharex=True, squeeze=False)
    t = np.asarray(table["time_s"])
    for ax, s in zip(axes[:, 0], sigs):
        ax.step(t, table[s], where="post", lw=1.0)
        ax.set_ylabel(f"{s}\n[{units[s]}]" if units[s] else s, fontsize=7)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(f"{name} ({len(t)} frames)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def decode_log(log_path: Path, out: Path, plots: bool = True) -> dict:
    """``twin can-decode``: write ``<Message>.csv`` (columns ``time_s`` + signals), ``<Message>.png`` and
    ``summary.json`` into ``out`` (replaced atomically); returns the summary."""
    reader = read_log(log_path)
    tables, summary = decode_messages(reader)
    summary = {"log": str(log_path), **summary}
    with atomic_output_dir(Path(out)) as tmp:
        for name, tab in tables.items():
            cols = list(tab)
            write_csv(tmp / f"{name}.csv", cols, np.array([tab[c] for c in cols], dtype=float).T)
            if plots:
                _plot(name, tab, tmp / f"{name}.png")
        write_json(tmp / "summary.json", summary)
    return summary


def load_csv(path: Path) -> dict:
    """A ``can-decode`` CSV back as ``{column: np.ndarray}`` (for tests and scripts)."""
    lines = Path(path).read_text().splitlines()
    cols = lines[0].split(",")
    data = np.array([[float(x) if x else math.nan for x in ln.split(",")] for ln in lines[1:]]).reshape(-1, len(cols))
    return {c: data[:, i] for i, c in enumerate(cols)}


def summary_json(summary: dict) -> str:
    """The summary as indented JSON."""
    return json.dumps(summary, indent=2)

