"""Person labels for real video frames, drawn by the vendored COCO SSDLite run in overlapping tiles.

The real pedestrian video (``assets/real/vtest.avi``, 768 × 576; labelled people 30–222 px tall, median 84) has no
labels. The SSDLite (trained on COCO photographs only) labels it here: the whole frame plus two rows of
square 320-px tiles (each a 300/320 zoom of its part), merged by :func:`perception.detection.sliced.merge_boxes`
(tile-cut fragments dropped, the same person from two tiles joined).

* a merged box scoring ≥ :data:`LABEL_SCORE` is a **person** label (YOLO class 0);
* one scoring in [:data:`IGNORE_SCORE`, :data:`LABEL_SCORE`) is an **ignore** region (class 1): training
  neither rewards nor punishes a detection there, since the labeller itself is unsure;
* everything else in the frame — cars, vans, bicycles, the square's furniture — is background.

Frames :data:`TRAIN_FRAMES` go to training, :data:`HELD_OUT_FRAMES` only to evaluation. Pure: no simulator import.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

LABEL_SCORE = 0.5
"""Merged SSDLite score from which a box is a person label."""
IGNORE_SCORE = 0.3
"""Merged score from which a box below :data:`LABEL_SCORE` is an ignore region."""
MIN_LABEL_HEIGHT_PX = 12
"""Boxes shorter than this (frame px) are ignore regions whatever their score."""
TRAIN_FRAMES = range(0, 600)
"""Frames of ``vtest.avi`` that training may use."""
HELD_OUT_FRAMES = range(600, 795)
"""Frames of ``vtest.avi`` kept for evaluation only."""
TILE_PX = 320
"""Side of the labelling tiles, frame px."""
VIDEO_SHA256 = "45cddc9490be69345cbdab64ca583be65987e864ca408038e648db99e10516cf"
"""sha256 of ``vtest.avi`` (``shared/realism/real/SOURCE.md``)."""


def video_layout(frame_hw_px: tuple[int, int]):
    """The labelling passes for frames of ``frame_hw_px``: the whole frame and two rows of tiles."""
    from perception.detection.sliced import SliceLayout, TileRow
    h, w = frame_hw_px
    t = min(TILE_PX, h, w)
    rows = (TileRow(t, 0, 0, w, t // 4), TileRow(t, h - t, 0, w, t // 4))
    return SliceLayout(frame_hw_px=(h, w), rows=rows, whole_frame=True)


class VideoLabeller:
    """Person and ignore boxes for frames of one size.

    Parameters
    ----------
    ssdlite_path : path-like
        The vendored ``ssdlite_mobilenet_v2_coco.onnx``.
    frame_hw_px : (int, int)
        Frame (height, width), px.
    threads : int
        onnxruntime intra-op threads.
    tiles : bool
        False: the whole frame only (photographs of one or two large people, which tiles cut apart).
    """

    def __init__(self, ssdlite_path, frame_hw_px: tuple[int, int], threads: int = 1, tiles: bool = True) -> None:
        from perception.detection.sliced import SliceLayout, SlicedDetector
        from perception.detection.ssdlite import SSDLITE_SHA256, SsdliteDetector
        inner = SsdliteDetector(ssdlite_path, expected_sha256=SSDLITE_SHA256, threads=threads, min_score=IGNORE_SCORE)
        layout = video_layout(frame_hw_px) if tiles else SliceLayout(frame_hw_px=tuple(frame_hw_px), whole_frame=True)
        self.detector = SlicedDetector(inner, layout=layout, min_score=IGNORE_SCORE)

    def label(self, rgb: np.ndarray) -> tuple[list[tuple[np.ndarray, float]], list[tuple[np.ndarray, float]]]:
        """(person boxes, ignore boxes) of one RGB frame, each ``(xyxy px, score)``."""
        persons, ignore = [], []
        for b in self.detector.detect(rgb):
            xyxy = np.asarray(b.xyxy, float)
            if b.score >= LABEL_SCORE and xyxy[3] - xyxy[1] >= MIN_LABEL_HEIGHT_PX:
                persons.append((xyxy, float(b.score)))
            elif b.score >= IGNORE_SCORE:
                ignore.append((xyxy, float(b.score)))
        return persons, ignore


def yolo_lines(persons, ignore, width_px: int, height_px: int) -> list[str]:
    """YOLO label lines: class 0 for persons, 1 for ignore regions, normalised centre and size."""
    out = []
    for cls, boxes in ((0, persons), (1, ignore)):
        for xyxy, _ in boxes:
            x0, y0, x1, y1 = np.clip(xyxy, 0, [width_px, height_px, width_px, height_px])
            if x1 - x0 < 1 or y1 - y0 < 1:
                continue
            out.append(f"{cls} {(x0 + x1) / 2 / width_px:.6f} {(y0 + y1) / 2 / height_px:.6f} "
                       f"{(x1 - x0) / width_px:.6f} {(y1 - y0) / height_px:.6f}")
    return out


def read_frames(video_path, frames: range):
    """Yield ``(index, rgb)`` for the given frame indices of a video (read in order)."""
    import cv2
    cap = cv2.VideoCapture(str(video_path))
    if not cap.isOpened():
        raise ValueError(f"{video_path}: cannot open as a video")
    try:
        i = 0
        wanted = set(frames)
        last = max(frames) if len(frames) else -1
        while i <= last:
            ok, bgr = cap.read()
            if not ok:
                break
            if i in wanted:
                yield i, np.ascontiguousarray(bgr[:, :, ::-1])
            i += 1
    finally:
        cap.release()


def label_video(video_path, ssdlite_path, out: Path, frames: range = TRAIN_FRAMES, split: str = "train",
                threads: int = 1) -> dict:
    """Write ``out/images/<split>/vtest_NNNN.png`` and ``out/labels/<split>/vtest_NNNN.txt`` for ``frames``.

    Returns counts: frames, persons, ignore regions, and the person box heights' quartiles (px).
    """
    import cv2
    out = Path(out)
    (out / "images" / split).mkdir(parents=True, exist_ok=True)
    (out / "labels" / split).mkdir(parents=True, exist_ok=True)
    labeller = None
    n_p = n_i = n_f = 0
    heights = []
    for i, rgb in read_frames(video_path, frames):
        h, w = rgb.shape[:2]
        if labeller is None:
            labeller = VideoLabeller(ssdlite_path, (h, w), threads=threads)
        persons, ignore = labeller.label(rgb)
        stem = f"vtest_{i:04d}"
        cv2.imwrite(str(out / "images" / split / f"{stem}.png"), rgb[:, :, ::-1])
        (out / "labels" / split / f"{stem}.txt").write_text("".join(s + "\n" for s in yolo_lines(persons, ignore, w, h)))
        n_f += 1
        n_p += len(persons)
        n_i += len(ignore)
        heights += [float(b[3] - b[1]) for b, _ in persons]
    q = np.percentile(heights, [25, 50, 75]).round(1).tolist() if heights else None
    return {"frames": n_f, "persons": n_p, "ignore": n_i, "person_height_px_quartiles": q,
            "label_score": LABEL_SCORE, "ignore_score": IGNORE_SCORE, "tile_px": TILE_PX}


PACKAGE_PHOTOS = (
    ("astronaut", "astronaut.png", "NASA, public domain (scikit-image data)"),
    ("camera", "camera.png", "CC0, Lav Varshney (scikit-image data)"),
    ("coffee", "coffee.png", "CC0, Rachel Michetti (scikit-image data)"),
    ("chelsea", "chelsea.png", "CC0, Stefan van der Walt (scikit-image data)"),
    ("rocket", "rocket.jpg", "SpaceX, public domain (scikit-image data)"),
)
"""Real photographs that the ``scikit-image`` wheel carries (no download), with their licences: two with a
person (astronaut, camera), three without (negatives). None of them is one of ``twin eval-real-photos``'s."""


def package_photo_paths() -> list[tuple[str, Path, str]]:
    """(name, path, licence) of the :data:`PACKAGE_PHOTOS` present in the installed ``scikit-image``."""
    import importlib.util
    spec = importlib.util.find_spec("skimage")
    if spec is None or spec.origin is None:
        return []
    data = Path(spec.origin).parent / "data"
    return [(n, data / f, lic) for n, f, lic in PACKAGE_PHOTOS if (data / f).is_file()]


def label_photos(ssdlite_path, out: Path, split: str = "train", threads: int = 1) -> dict:
    """Label the package photographs (:func:`package_photo_paths`) into ``out``: one whole-image pass each."""
    import cv2
    out = Path(out)
    (out / "images" / split).mkdir(parents=True, exist_ok=True)
    (out / "labels" / split).mkdir(parents=True, exist_ok=True)
    rows = []
    for name, path, lic in package_photo_paths():
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            continue
        rgb = np.ascontiguousarray(bgr[:, :, ::-1])
        h, w = rgb.shape[:2]
        persons, ignore = VideoLabeller(ssdlite_path, (h, w), threads=threads, tiles=False).label(rgb)
        cv2.imwrite(str(out / "images" / split / f"photo_{name}.png"), bgr)
        (out / "labels" / split / f"photo_{name}.txt").write_text(
            "".join(s + "\n" for s in yolo_lines(persons, ignore, w, h)))
        rows.append({"name": name, "licence": lic, "persons": len(persons), "ignore": len(ignore),
                     "scores": [round(s, 3) for _, s in persons]})
    return {"photos": rows}
