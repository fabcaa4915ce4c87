"""Run outputs written atomically: everything goes to a hidden temporary folder beside ``--out``,
renamed into place only when complete, so a crashed or interrupted run never looks finished."""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np


@contextmanager
def atomic_output_dir(out: Path) -> Iterator[Path]:
    """Yield a temporary folder; on success it replaces ``out``, on error it is removed."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if out.exists():
        old = out.with_name(f".{out.name}.old-{os.getpid()}")
        out.rename(old)
        tmp.rename(out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        tmp.rename(out)


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` as indented JSON (keys in insertion order)."""
    Path(path).write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")


def write_json_atomic(path: Path, data: dict) -> None:
    """Write a JSON file beside its final name, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    write_json(tmp, data)
    tmp.replace(path)


def write_csv(path: Path, columns: Sequence[str], rows: np.ndarray) -> None:
    """Write a numeric table with a header line; NaN cells stay empty."""
    with open(path, "w") as fh:
        fh.write(",".join(columns) + "\n")
        for row in rows:
            fh.write(",".join("" if np.isnan(v) else f"{v:.6g}" for v in row) + "\n")
