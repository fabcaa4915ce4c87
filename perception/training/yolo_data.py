"""Reading YOLO-layout detection datasets: person boxes (class 0) and ignore regions (class 1).

The project's datasets (``twin dataset``, the real-video labels of :mod:`perception.training.video_labels`,
the hard negatives of ``twin mine-negatives``) share one layout: ``images/<split>/<stem>.png|jpg`` and
``labels/<split>/<stem>.txt`` with ``cls xc yc w h`` rows normalised to the image. Class 0 is a person;
class 1 an ignore region (a detection there is neither rewarded nor punished). A malformed row is counted
and skipped, never fatal. Pure: no simulator import.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def read_yolo_boxes(label_path, width_px: int, height_px: int, counts: dict | None = None):
    """(person boxes ``(N, 4)``, ignore boxes ``(M, 4)``) in pixels ``[x0, y0, x1, y1]`` from one label file.

    A missing file is an image with no person. ``counts["malformed"]`` is increased per bad row.
    """
    persons, ignore = [], []
    p = Path(label_path)
    if p.is_file():
        for line in p.read_text(errors="replace").splitlines():
            t = line.split()
            if not t:
                continue
            try:
                cls, xc, yc, bw, bh = int(t[0]), *map(float, t[1:5])
            except (ValueError, IndexError):
                if counts is not None:
                    counts["malformed"] = counts.get("malformed", 0) + 1
                continue
            if not np.all(np.isfinite([xc, yc, bw, bh])) or bw <= 0 or bh <= 0 or cls not in (0, 1):
                if counts is not None:
                    counts["malformed"] = counts.get("malformed", 0) + 1
                continue
            box = ((xc - bw / 2) * width_px, (yc - bh / 2) * height_px, (xc + bw / 2) * width_px, (yc + bh / 2) * height_px)
            (persons if cls == 0 else ignore).append(box)
    return np.array(persons, float).reshape(-1, 4), np.array(ignore, float).reshape(-1, 4)


def list_images(data, split: str = "train") -> list[tuple[Path, Path]]:
    """(image, label file) pairs of one split of a YOLO-layout folder, sorted by name."""
    data = Path(data)
    imgs = sorted(p for p in (data / "images" / split).glob("*") if p.suffix.lower() in IMAGE_SUFFIXES)
    return [(p, data / "labels" / split / f"{p.stem}.txt") for p in imgs]
