"""``twin can-decode``: a frame log (candump, ASC, BLF; written by :mod:`controllers.dbw.frame_log`) → one
CSV per message, PNG plots and a summary JSON, decoded with the DBC."""
from __future__ import annotations

import json
import logging
import math
from collections import Counter, defaultdict
from pathlib import Path
from typing import Iterable

import can
import numpy as np

from twin.artifacts import atomic_output_dir, write_csv, write_json
from controllers.dbw.codec import decode_frame
from controllers.dbw.errors import FRAME_ERROR_KINDS, CanFrameError, HilConfigError
from controllers.dbw.frame_log import WRITERS

LOG = logging.getLogger("twin.hil")

def read_log(path: Path) -> Iterable[can.Message]:
    """The frames of a candump / ASC / BLF log (python-can's ``LogReader``)."""
    path = Path(path)
    if not path.is_file():
        raise HilConfigError(f"LOG {str(path)!r}: no such file")
    if path.suffix.lower() not in WRITERS:
        raise HilConfigError(f"LOG {str(path)!r}: unknown log format {path.suffix!r}; allowed: {', '.join(WRITERS)}")
    return can.LogReader(str(path))


def decode_messages(frames: Iterable[can.Message]) -> tuple[dict, dict]:
    """Decode frames: ``({message: {"time_s": [...], signal: [...]}}, summary)``.

    ``time_s`` is the frame's time stamp minus the first frame's. Malformed frames and unknown IDs are
    counted (by kind) in the summary, never raised.
    """
    tables: dict = {}
    counts: Counter = Counter()
    errors: Counter = Counter({k: 0 for k in FRAME_ERROR_KINDS})
    unknown_ids: Counter = Counter()
    examples: list[str] = []
    t0 = None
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
            if len(examples) < 20:
                examples.append(f"t={t:.3f} s {err}")
            continue
        counts[d.name] += 1
        tab = tables.setdefault(d.name, defaultdict(list))
        tab["time_s"].append(t)
        for k, v in d.signals.items():
            tab[k].append(float(v))
    summary = {"frames": n, "decoded": int(sum(counts.values())), "messages": dict(sorted(counts.items())),
               "malformed": dict(errors), "malformed_total": int(sum(errors.values())),
               "unknown_ids": dict(sorted(unknown_ids.items())), "examples": examples,
               "duration_s": 0.0 if t0 is None else t}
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

