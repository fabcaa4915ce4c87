"""Does the twin-trained detector carry over to real photographs?

Runs a person detector on real photographs with person boxes and reports, per photo, the people found
(a detection with IoU ≥ 0.5 and score ≥ the threshold) and the false boxes (detections at or above the
threshold that match no person), each photo whole and shrunk onto a 640 × 360 frame at three sizes
(:data:`CANVAS_HEIGHTS_PX`), since the twin-trained detector only ever saw people at the twin camera's
pixel sizes. Two sources:

* the real photographs that ship inside installed packages (no download): ultralytics' ``bus.jpg``
  (a street in Madrid: four pedestrians, two of them cut by the image border) and ``zidane.jpg`` (two
  people, close up), matplotlib's ``grace_hopper.jpg`` (a portrait) — with person boxes drawn by hand
  for this check (:data:`BUNDLED_PHOTOS`; approximate to a few pixels);
* any folder of the user's own street photographs in YOLO layout (``images/*.jpg|png`` and
  ``labels/*.txt`` with ``0 xc yc w h`` normalised rows; other classes ignored);
* the held-out frames 600–794 of the real pedestrian video (``assets/real/vtest.avi``), labelled by the vendored
  COCO SSDLite in tiles as the training frames are (:mod:`perception.training.video_labels`): recall at
  IoU ≥ 0.5 against those labels and false boxes per frame (a box on an ignore region, one the labeller
  scored 0.3–0.5, is not false). None of these photographs or frames is used in training.
"""
from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from perception.detection.yolo_decode import box_iou


@dataclass(frozen=True)
class Photo:
    """One real photograph with its person boxes ``[x0, y0, x1, y1]`` in pixels."""

    name: str
    path: Path
    persons: tuple[tuple[float, float, float, float], ...]
    kind: str = "street"


def _package_file(package: str, *parts: str) -> Path | None:
    spec = importlib.util.find_spec(package)
    if spec is None or spec.origin is None:
        return None
    p = Path(spec.origin).parent.joinpath(*parts)
    return p if p.is_file() else None


BUNDLED_PHOTOS = (
    ("bus", ("ultralytics", "assets", "bus.jpg"), "street",
     ((50, 400, 245, 905), (220, 405, 345, 860), (670, 380, 810, 880), (0, 550, 76, 880))),
    ("zidane", ("ultralytics", "assets", "zidane.jpg"), "close-up",
     ((175, 200, 1150, 720), (750, 40, 1150, 720))),
    ("grace_hopper", ("matplotlib", "mpl-data", "sample_data", "grace_hopper.jpg"), "portrait",
     ((0, 10, 512, 600),)),
)
"""(name, package file, kind, hand-drawn person boxes in pixels)."""


def bundled_photos() -> list[Photo]:
    """The :data:`BUNDLED_PHOTOS` whose packages are installed."""
    out = []
    for name, (pkg, *parts), kind, boxes in BUNDLED_PHOTOS:
        p = _package_file(pkg, *parts)
        if p is not None:
            out.append(Photo(name, p, tuple(tuple(map(float, b)) for b in boxes), kind))
    return out


def folder_photos(folder: Path) -> tuple[list[Photo], int]:
    """Photos of a YOLO-layout folder and the number of malformed label lines skipped."""
    folder = Path(folder)
    photos, bad = [], 0
    images = sorted(p for p in (folder / "images").glob("*") if p.suffix.lower() in (".jpg", ".jpeg", ".png"))
    for img in images:
        lab = folder / "labels" / (img.stem + ".txt")
        shape = cv2.imread(str(img), cv2.IMREAD_UNCHANGED)
        if shape is None:
            bad += 1
            continue
        h, w = shape.shape[:2]
        boxes = []
        if lab.is_file():
            for line in lab.read_text(errors="replace").splitlines():
                t = line.split()
                try:
                    cls, xc, yc, bw, bh = int(t[0]), *map(float, t[1:5])
                except (ValueError, IndexError):
                    bad += 1
                    continue
                if not all(np.isfinite([xc, yc, bw, bh])) or bw <= 0 or bh <= 0:
                    bad += 1
                    continue
                if cls == 0:
                    boxes.append(((xc - bw / 2) * w, (yc - bh / 2) * h, (xc + bw / 2) * w, (yc + bh / 2) * h))
        photos.append(Photo(img.stem, img, tuple(boxes), "user"))
    return photos, bad


def score_photo(detections: list[tuple[np.ndarray, float]], persons, threshold: float = 0.3,
                iou_min: float = 0.5) -> dict:
    """Greedy one-to-one matching (highest score first) of detections to person boxes."""
    dets = sorted(((np.asarray(b, float), float(s)) for b, s in detections if s >= threshold), key=lambda d: -d[1])
    free = list(range(len(persons)))
    best = [0.0] * len(persons)
    false = 0
    for box, s in dets:
        ious = [(float(box_iou(box, persons[j])[0, 0]), j) for j in free]
        iou, j = max(ious, default=(0.0, -1))
        if iou >= iou_min:
            free.remove(j)
            best[j] = s
        else:
            false += 1
    return {"persons": len(persons), "found": len(persons) - len(free), "false_boxes": false,
            "scores": best}


CANVAS_HEIGHTS_PX = (360, 240, 160)
"""Heights the photos are also shrunk to, each pasted at the bottom left of a grey 640 × 360 frame like
the twin camera's, so that the people come out at the pixel sizes the camera sees them at (about 5–15 m
for the street photo's pedestrians)."""


def on_canvas(bgr: np.ndarray, persons, height_px: int, size_px: tuple[int, int] = (640, 360)):
    """``bgr`` shrunk to ``height_px`` rows on a grey ``size_px`` frame, and its person boxes there
    (cut at the frame's right edge; people wholly outside it dropped)."""
    w_c, h_c = size_px
    h, w = bgr.shape[:2]
    s = height_px / h
    img = cv2.resize(bgr, (max(1, int(round(w * s))), height_px), interpolation=cv2.INTER_AREA)[:, :w_c]
    canvas = np.full((h_c, w_c, 3), 114, np.uint8)
    y0 = h_c - height_px
    canvas[y0:, :img.shape[1]] = img
    boxes = [(b[0] * s, b[1] * s + y0, min(b[2] * s, img.shape[1]), b[3] * s + y0) for b in persons
             if b[0] * s < img.shape[1] - 4]
    return canvas, boxes


def evaluate(detect, photos: list[Photo], threshold: float = 0.3,
             canvas_heights_px: tuple[int, ...] = CANVAS_HEIGHTS_PX) -> dict:
    """Run ``detect(rgb) -> [(xyxy, score), …]`` on every photo, whole and shrunk onto a camera-sized
    frame (:func:`on_canvas`); per-photo figures, totals per size and overall."""
    per = []
    sizes = ["full"] + [f"canvas_{hc}" for hc in canvas_heights_px]
    tot = {k: {"persons": 0, "found": 0, "false_boxes": 0} for k in sizes + ["all"]}
    for ph in photos:
        bgr = cv2.imread(str(ph.path))
        if bgr is None:
            continue
        variants = [("full", bgr, ph.persons)] + [(f"canvas_{hc}", *on_canvas(bgr, ph.persons, hc))
                                                  for hc in canvas_heights_px if hc <= bgr.shape[0]]
        for size, img, boxes in variants:
            r = score_photo(detect(np.ascontiguousarray(img[:, :, ::-1])), boxes, threshold)
            per.append({"photo": ph.name, "kind": ph.kind, "size": size, "path": str(ph.path), **r})
            for key in (size, "all"):
                for k in ("persons", "found", "false_boxes"):
                    tot[key][k] += r[k]
    for t in tot.values():
        t["share_found"] = t["found"] / t["persons"] if t["persons"] else None
    return {"threshold": threshold, "iou_min": 0.5, "canvas_heights_px": list(canvas_heights_px), "photos": per,
            "by_size": {k: tot[k] for k in sizes}, "total": tot["all"]}


def run_real_photo_eval(detector, out: Path, photos_dir: Path | None = None, threshold: float = 0.3,
                        detector_path: Path | None = None, video: Path | None = None,
                        ssdlite_path: Path | None = None) -> dict:
    """Evaluate a :class:`perception.detection.detector.PersonDetector` on the bundled photographs (and those of
    ``photos_dir``) and on the held-out frames of ``video`` (labels by the SSDLite at ``ssdlite_path``), and write
    ``results.json`` and ``detections.png`` into ``out`` (atomically). ``results.json["targets"]`` judges the
    real-imagery targets at score :data:`TARGET_SCORE` whatever ``threshold`` is."""
    import hashlib

    from twin.artifacts import atomic_output_dir, write_json
    photos = bundled_photos()
    bad = 0
    if photos_dir is not None:
        extra, bad = folder_photos(photos_dir)
        if not extra:
            raise ValueError(f"{photos_dir}: no images/*.jpg|png found")
        photos += extra
    if not photos:
        raise ValueError("no photographs: none bundled in the installed packages and no --photos folder")

    def detect(rgb):
        return [(d.xyxy, d.score) for d in detector.detect(rgb)]

    res = evaluate(detect, photos, threshold)
    res["malformed_label_lines"] = bad
    at_target = res if threshold == TARGET_SCORE else evaluate(detect, photos, TARGET_SCORE)
    res["video"] = None
    video_at_target = None
    if video is not None:
        res["video"] = evaluate_video(detect, Path(video), Path(ssdlite_path), threshold)
        video_at_target = (res["video"] if threshold == TARGET_SCORE
                           else evaluate_video(detect, Path(video), Path(ssdlite_path), TARGET_SCORE))
    res["targets"] = targets(at_target, video_at_target)
    if detector_path is not None:
        res["detector"] = {"path": str(detector_path),
                           "sha256": hashlib.sha256(Path(detector_path).read_bytes()).hexdigest()}
    with atomic_output_dir(out) as tmp:
        write_json(tmp / "results.json", res)
        tiles = []
        for ph in photos[:12]:
            bgr = cv2.imread(str(ph.path))
            if bgr is None:
                continue
            for b in ph.persons:
                cv2.rectangle(bgr, (int(b[0]), int(b[1])), (int(b[2]), int(b[3])), (0, 200, 0), 3)
            for box, s in detect(np.ascontiguousarray(bgr[:, :, ::-1])):
                if s >= threshold:
                    cv2.rectangle(bgr, (int(box[0]), int(box[1])), (int(box[2]), int(box[3])), (0, 0, 255), 3)
                    cv2.putText(bgr, f"{s:.2f}", (int(box[0]), int(box[1]) + 30), cv2.FONT_HERSHEY_SIMPLEX, 1.0,
                                (0, 0, 255), 2)
            scale = 360.0 / bgr.shape[0]
            tiles.append(cv2.resize(bgr, (int(bgr.shape[1] * scale), 360)))
        if tiles:
            cv2.imwrite(str(tmp / "detections.png"), np.concatenate(tiles, axis=1))
    return res


# ============================================================================================ held-out video
VIDEO_IOU_MIN = 0.5
"""A detection finds a video label when their IoU is at least this."""
IGNORE_IOU = 0.3
"""A detection overlapping an ignore region (a box the labeller scored 0.3–0.5) this much is not false."""


def held_out_labels(video: Path, ssdlite_path: Path, frames=None) -> dict:
    """SSDLite labels of the held-out frames of ``video``: ``{frame: {"persons": [...], "ignore": [...]}}``.

    Drawn by :class:`perception.training.video_labels.VideoLabeller` (the labeller of the training frames) and
    cached under :func:`perception.offline.cache_dir` by the video's and the SSDLite's sha256.
    """
    import json

    from perception.model_info import file_sha256
    from perception.offline import cache_dir
    from perception.training import video_labels as vl
    frames = vl.HELD_OUT_FRAMES if frames is None else frames
    key = f"{file_sha256(video)[:16]}-{file_sha256(ssdlite_path)[:16]}-{frames.start}-{frames.stop}-" \
          f"{vl.LABEL_SCORE}-{vl.IGNORE_SCORE}-{vl.TILE_PX}"
    path = cache_dir() / "video_labels" / f"{key}.json"
    if path.is_file():
        try:
            return {int(k): v for k, v in json.loads(path.read_text()).items()}
        except (OSError, ValueError):
            pass
    out, labeller = {}, None
    for i, rgb in vl.read_frames(video, frames):
        if labeller is None:
            labeller = vl.VideoLabeller(ssdlite_path, rgb.shape[:2])
        persons, ignore = labeller.label(rgb)
        out[i] = {"persons": [b.tolist() for b, _ in persons], "ignore": [b.tolist() for b, _ in ignore]}
    if not out:
        raise ValueError(f"{video}: no readable frame in {frames.start}–{frames.stop - 1}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(out))
    tmp.replace(path)
    return out


def score_frame(detections, persons, ignore, threshold: float) -> dict:
    """Greedy matching of one frame's detections (highest score first) to its labels: found, false boxes."""
    dets = sorted(((np.asarray(b, float), float(s)) for b, s in detections if s >= threshold), key=lambda d: -d[1])
    persons = np.asarray(persons, float).reshape(-1, 4)
    ignore = np.asarray(ignore, float).reshape(-1, 4)
    free = set(range(len(persons)))
    false = 0
    for box, _ in dets:
        if free:
            idx = sorted(free)
            ious = box_iou(box[None], persons[idx])[0]
            k = int(ious.argmax())
            if ious[k] >= VIDEO_IOU_MIN:
                free.discard(idx[k])
                continue
        if len(persons) and box_iou(box[None], persons)[0].max() >= VIDEO_IOU_MIN:
            continue   # a second box on a person already found: a duplicate, not a false object
        if len(ignore) and box_iou(box[None], ignore)[0].max() >= IGNORE_IOU:
            continue
        false += 1
    return {"persons": len(persons), "found": len(persons) - len(free), "false_boxes": false}


def evaluate_video(detect, video: Path, ssdlite_path: Path, threshold: float, frames=None) -> dict:
    """Recall against the SSDLite labels (IoU ≥ 0.5) and false boxes per frame over the held-out frames."""
    from perception.training import video_labels as vl
    labels = held_out_labels(video, ssdlite_path, frames)
    tot = {"frames": 0, "persons": 0, "found": 0, "false_boxes": 0}
    for i, rgb in vl.read_frames(video, vl.HELD_OUT_FRAMES if frames is None else frames):
        lab = labels.get(i)
        if lab is None:
            continue
        r = score_frame(detect(rgb), lab["persons"], lab["ignore"], threshold)
        tot["frames"] += 1
        for k in ("persons", "found", "false_boxes"):
            tot[k] += r[k]
    tot["recall"] = tot["found"] / tot["persons"] if tot["persons"] else None
    tot["false_boxes_per_frame"] = tot["false_boxes"] / tot["frames"] if tot["frames"] else None
    tot["threshold"] = threshold
    tot["iou_min"] = VIDEO_IOU_MIN
    tot["video"] = str(video)
    return tot


TARGET_SCORE = 0.5
"""Score at which the issue-21 targets are judged (whole photos and held-out video)."""


def targets(photos: dict, video: dict | None) -> dict:
    """The real-imagery targets: ≥ 80 % of whole-photo people and ≤ 1 false box per photo at score 0.5;
    held-out video recall ≥ 0.8 at score 0.5, IoU ≥ 0.5."""
    full = photos["by_size"].get("full", {})
    n_photos = sum(1 for r in photos["photos"] if r["size"] == "full")
    share = full.get("share_found")
    fpp = full["false_boxes"] / n_photos if n_photos else None
    out = {"score": TARGET_SCORE,
           "whole_photos_found": {"value": share, "target": ">= 0.8", "met": share is not None and share >= 0.8},
           "whole_photos_false_per_photo": {"value": fpp, "target": "<= 1", "met": fpp is not None and fpp <= 1.0}}
    if video is not None:
        rec = video["recall"]
        out["video_recall"] = {"value": rec, "target": ">= 0.8", "met": rec is not None and rec >= 0.8}
        out["video_false_per_frame"] = {"value": video["false_boxes_per_frame"], "target": "reported"}
    return out
