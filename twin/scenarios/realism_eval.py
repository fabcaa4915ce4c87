"""Realism check (``twin eval-realism``): does a detector trained only on real photographs find the twin's
pedestrians?

Sources, each rendered in every lighting asked for (day, dusk, night) by the project's own scene code
(:func:`twin.scenarios.render_scenes.render_script`, :func:`twin.scenarios.dataset.generate_dataset`)
into a temporary folder, read back and scored:

* ``paper_static`` — the paper's static scene (adult facing the car at 5, 10, 15, 20, 25 m, 2 s each) at
  ``static_fps``, for every appearance seed in ``seeds``;
* ``crossing``, ``occluded_child`` — the Euro NCAP-like scripted scenes at ``moving_fps``, same seeds;
* ``dataset`` — ``dataset_n`` domain-randomised images of ``twin dataset --seed dataset_seed``; every
  lighting renders the *same* randomised scenes (the dataset's lighting draw is forced to one value, which
  leaves every other draw unchanged), so the lightings compare pair by pair.

Every eligible labelled pedestrian (visible box ≥ 20 px, occlusion ≤ 0.2) is scored by the window
method of :mod:`perception.detection.realism` (that of ``shared/realism/check_render.py``); figures are
reported per source, lighting and range bin, with the issue's targets checked (:data:`TARGETS`).

Outputs (``out/``, written atomically): ``results.json``, ``per_pedestrian.csv`` and ``worst_misses.png``
(the lowest-scoring windows, label box drawn, score / range / lighting / source on each tile).
"""
from __future__ import annotations

import csv
import heapq
import json
import math
import shutil
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
import cv2
import numpy as np

from perception.detection.realism import (FOUND_SCORE_MIN, IOU_MIN, MAX_OCCLUSION, MIN_BOX_HEIGHT_PX, RANGE_BINS_M,
                                WINDOW_OVER_BOX_HEIGHT, eligible, range_bin, summarise_scores, window_score)
from perception.detection.ssdlite import SSDLITE_SHA256, file_sha256
from twin.artifacts import atomic_output_dir, write_json
from twin.scenarios.dataset import LIGHTINGS as DATASET_LIGHTINGS
from twin.scenarios.dataset import DatasetConfig, generate_dataset
from twin.scenarios.render_scenes import SceneOptions, render_script
from twin.sensors.perception import WEIGHTS_DIR

DEFAULT_SSDLITE = WEIGHTS_DIR / "ssdlite_mobilenet_v2_coco.onnx"
"""The shipped real-photo detector (model card: ``assets/weights/README.md``)."""
SOURCES = ("paper_static", "crossing", "occluded_child", "dataset")
"""Where the scored pedestrians come from."""
SCRIPTED = ("paper_static", "crossing", "occluded_child")
LIGHTINGS = ("day", "dusk", "night")
TARGETS = {
    "paper_static_day_share_found_min": 0.9,
    "paper_static_dusk_share_found_min": 0.7,
    "dataset_day_share_found_min": 0.8,
    "paper_static_ranges_m": [5.0, 10.0, 15.0, 20.0, 25.0],
}
"""The issue's targets: paper_static share found at every range 5–25 m (daylight ≥ 0.9, dusk ≥ 0.7,
all appearance seeds together); dataset sample, daylight, all eligible pedestrians ≥ 0.8; night is
reported only."""
CSV_COLUMNS = ("source", "lighting", "seed", "frame", "distance_m", "score", "found", "kind", "box_height_px",
               "occlusion", "truncation", "iou")
TILE_PX = 200
"""Side of a contact-sheet tile's image, px."""
YOLO_CONF = 0.01
"""Score floor of YOLO detectors here (the window score wants low scores too, for the median)."""


@dataclass(frozen=True)
class RealismEvalConfig:
    """Settings of one realism evaluation (units in the names).

    Parameters
    ----------
    seeds : tuple of int
        Appearance seeds of the scripted scenes (``twin render --seed``).
    lightings : tuple of str
        Subset of :data:`LIGHTINGS`.
    sources : tuple of str
        Subset of :data:`SOURCES`.
    dataset_n : int
        Images of the dataset sample per lighting, [1, 10000].
    dataset_seed : int
        Seed of the dataset sample.
    static_fps : float
        Frame rate of ``paper_static``, Hz (its 10 s: 2 s per range).
    moving_fps : float
        Frame rate of ``crossing`` and ``occluded_child``, Hz.
    worst_tiles : int
        Tiles of ``worst_misses.png``.
    """

    seeds: tuple[int, ...] = (0, 1, 2)
    lightings: tuple[str, ...] = LIGHTINGS
    sources: tuple[str, ...] = SOURCES
    dataset_n: int = 60
    dataset_seed: int = 11
    static_fps: float = 2.0
    moving_fps: float = 5.0
    worst_tiles: int = 24

    def __post_init__(self) -> None:
        if not self.seeds or not all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s < 2**32
                                     for s in self.seeds):
            raise ValueError(f"seeds={self.seeds!r}: one or more integers in [0, 2^32)")
        for name, values, allowed in (("lightings", self.lightings, LIGHTINGS), ("sources", self.sources, SOURCES)):
            if not values or any(v not in allowed for v in values) or len(set(values)) != len(values):
                raise ValueError(f"{name}={values!r}: one or more distinct values of {list(allowed)}")
        if isinstance(self.dataset_n, bool) or not isinstance(self.dataset_n, int) or not 1 <= self.dataset_n <= 10_000:
            raise ValueError(f"dataset_n={self.dataset_n!r}: allowed integer range [1, 10000]")
        if isinstance(self.dataset_seed, bool) or not isinstance(self.dataset_seed, int) \
                or not 0 <= self.dataset_seed < 2**32:
            raise ValueError(f"dataset_seed={self.dataset_seed!r}: allowed integer range [0, 2^32)")
        for name in ("static_fps", "moving_fps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and 1.0 <= v <= 60.0):
                raise ValueError(f"{name}={v!r}: allowed range [1, 60] Hz")
        if isinstance(self.worst_tiles, bool) or not isinstance(self.worst_tiles, int) \
                or not 1 <= self.worst_tiles <= 100:
            raise ValueError(f"worst_tiles={self.worst_tiles!r}: allowed integer range [1, 100]")


@dataclass
class RealismDetector:
    """A detector for the window method with what ``results.json`` says about it.

    Attributes
    ----------
    detector : object
        Has ``detect(rgb) -> list[Box2D]`` (person boxes).
    kind : str
        ``ssdlite-coco`` (TensorFlow Object Detection API graph), ``yolo-ultralytics`` or ``yolo-onnx``.
    path : Path
    sha256 : str
    window_px : int
        Side each window is resized to before detection.
    backend : str
    """

    detector: object
    kind: str
    path: Path
    sha256: str
    window_px: int
    backend: str

    def describe(self) -> dict:
        """The ``detector`` block of ``results.json``."""
        return {"path": str(self.path), "file": self.path.name, "sha256": self.sha256, "kind": self.kind,
                "backend": self.backend, "window_px": self.window_px,
                "shipped": self.path.resolve() == DEFAULT_SSDLITE.resolve()}


def load_realism_detector(path: Path | None = None, backend: str = "auto", imgsz: int | None = None,
                          threads: int = 2) -> RealismDetector:
    """The detector of ``twin eval-realism``.

    Parameters
    ----------
    path : Path, optional
        Default: the shipped SSDLite (its sha256 checked). An ``.onnx`` with the TensorFlow Object
        Detection API's interface runs as SSDLite; any other ``.onnx`` or a ``.pt`` is a COCO (or
        person-only) YOLOv5/ultralytics model run by :func:`twin.sensors.perception.make_detector`'s
        backends, person class only.
    backend : {"auto", "ultralytics", "onnx"}
        YOLO runtime (``auto``: by suffix). SSDLite always runs on onnxruntime (``auto`` or ``onnx``).
    imgsz : int, optional
        YOLO input side, px (multiple of 32; default 416, or a fixed-shape ONNX model's own); each window
        is resized to it.
    threads : int
        onnxruntime threads of SSDLite.

    Raises
    ------
    WeightsError
        Missing, corrupt or unsuitable weights (the shipped file with a wrong sha256 included).
    ValueError
        A backend or ``imgsz`` that does not fit the file.
    """
    from perception.detection.ssdlite import SsdliteDetector, is_tf_detection_onnx
    from twin.sensors.perception import BACKENDS, DEFAULT_IMGSZ, make_detector
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}: allowed {list(BACKENDS)}")
    if path is None or (Path(path).suffix.lower() == ".onnx" and is_tf_detection_onnx(path)):
        p = DEFAULT_SSDLITE if path is None else Path(path)
        if backend == "ultralytics":
            raise ValueError(f"{p}: a TensorFlow Object Detection API graph runs on onnxruntime; "
                             "use --backend auto or onnx")
        if imgsz is not None:
            raise ValueError(f"imgsz={imgsz}: SSDLite has a fixed 300 px input; --imgsz is for YOLO detectors")
        det = SsdliteDetector(p, expected_sha256=SSDLITE_SHA256 if path is None else None, threads=threads)
        return RealismDetector(det, "ssdlite-coco", det.path, det.sha256, det.window_px, "onnxruntime")
    p = Path(path)
    side = DEFAULT_IMGSZ if imgsz is None else int(imgsz)
    from perception.detection.ssd_person import SsdPersonDetector, is_ssd_person_onnx
    if p.suffix.lower() == ".onnx" and is_ssd_person_onnx(p):
        if backend == "ultralytics" or imgsz is not None:
            raise ValueError(f"{p}: the SSDLite person detector runs on onnxruntime at its fixed input; "
                             "--backend ultralytics and --imgsz are for YOLO detectors")
        det = SsdPersonDetector(p, conf=YOLO_CONF, threads=threads)
        return RealismDetector(det, "ssd-person", p.resolve(), file_sha256(p), int(min(det.input_hw)), "onnxruntime")
    if p.suffix.lower() == ".onnx" and backend in ("auto", "onnx"):
        from perception.detection.detector import load_detector
        det = load_detector(p, backend="onnxruntime", imgsz=imgsz, conf=YOLO_CONF)
        kind, used = "yolo-onnx", "onnxruntime"
    else:
        det = make_detector(p, backend=backend, imgsz=side, conf=YOLO_CONF, frame_hw=(side, side))
        kind = "yolo-onnx" if backend == "onnx" else "yolo-ultralytics"
        used = "onnxruntime" if backend == "onnx" else "ultralytics"
    window = det.imgsz if isinstance(det.imgsz, int) else int(min(det.imgsz))
    return RealismDetector(det, kind, p.resolve(), file_sha256(p), int(window), used)


def _render_unit(cfg: RealismEvalConfig, source: str, lighting: str, seed: int | None,
                 tmp: Path) -> list[tuple[int, Path, Path]]:
    """Render one (source, lighting, seed) into ``tmp``; its (frame, image, label JSON) files in order."""
    if source == "dataset":
        out = tmp / f"dataset_{lighting}"
        weights = tuple(1.0 if x == lighting else 0.0 for x in DATASET_LIGHTINGS)
        generate_dataset(DatasetConfig(n=cfg.dataset_n, seed=cfg.dataset_seed, val_fraction=0.0,
                                       lighting_weights=weights), out, progress=False)
        labels = sorted((out / "labels3d" / "train").glob("*.json"))
        return [(int(lp.stem), out / "images" / "train" / f"{lp.stem}.png", lp) for lp in labels]
    out = tmp / f"{source}_{lighting}_{seed}"
    fps = cfg.static_fps if source == "paper_static" else cfg.moving_fps
    render_script(source, SceneOptions(fps=fps, lighting=lighting, seed=seed), out, video=False)
    labels = sorted((out / "labels").glob("*.json"))
    return [(int(lp.stem), out / "frames" / f"{lp.stem}.png", lp) for lp in labels]


def _read_rgb(path: Path) -> np.ndarray:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise RuntimeError(f"{path}: rendered frame missing or unreadable")
    return np.ascontiguousarray(bgr[:, :, ::-1])


def _units(cfg: RealismEvalConfig) -> list[tuple[str, str, int | None]]:
    """(source, lighting, seed) render units, in run order."""
    units = []
    for source in cfg.sources:
        for lighting in cfg.lightings:
            if source == "dataset":
                units.append((source, lighting, None))
            else:
                units.extend((source, lighting, s) for s in cfg.seeds)
    return units


def _block(rows: list[dict]) -> dict:
    """Overall and per-range figures of a set of per-pedestrian rows."""
    per_range = []
    for k, (lo, hi) in enumerate(RANGE_BINS_M):
        per_range.append({"range_m": [lo, hi],
                          **summarise_scores([r["score"] for r in rows if r["bin"] == k])})
    return {"overall": summarise_scores([r["score"] for r in rows]),
            "overall_untruncated": summarise_scores([r["score"] for r in rows if r["truncation"] <= 0.0]),
            "per_range": per_range}


def _range_check(block: dict | None, target: float) -> dict:
    """Target share found at every range bin of 5–25 m (bins 0–4)."""
    if block is None:
        return {"target_share_found_min": target, "per_range": None, "met": None, "note": "not run"}
    per = []
    for entry in block["per_range"][:5]:
        share = entry["share_found"]
        per.append({"range_m": entry["range_m"], "pedestrians": entry["pedestrians"], "share_found": share,
                    "met": share is not None and share >= target})
    return {"target_share_found_min": target, "per_range": per, "met": all(e["met"] for e in per)}


def check_targets(sources: dict) -> dict:
    """The ``checks`` block of ``results.json`` from its ``sources`` block (``met`` None: not run)."""
    static = sources.get("paper_static", {})
    dataset = sources.get("dataset", {})
    day = _range_check(static.get("day"), TARGETS["paper_static_day_share_found_min"])
    dusk = _range_check(static.get("dusk"), TARGETS["paper_static_dusk_share_found_min"])
    ds_target = TARGETS["dataset_day_share_found_min"]
    if "day" in dataset:
        o = dataset["day"]["overall"]
        u = dataset["day"].get("overall_untruncated", {})
        ds = {"target_share_found_min": ds_target, "pedestrians": o["pedestrians"], "share_found": o["share_found"],
              "met": o["share_found"] is not None and o["share_found"] >= ds_target,
              "untruncated": {"pedestrians": u.get("pedestrians"), "share_found": u.get("share_found"),
                              "note": "reported only: pedestrians whose projected box lies wholly inside the "
                                      "image (the reflected border mirrors a cut-off one)"}}
    else:
        ds = {"target_share_found_min": ds_target, "pedestrians": None, "share_found": None, "met": None,
              "note": "not run"}
    night = {src: entry["night"]["overall"] for src, entry in sources.items() if "night" in entry}
    mets = [day["met"], dusk["met"], ds["met"]]
    return {"paper_static_day": day, "paper_static_dusk": dusk, "dataset_day": ds,
            "night": {"reported_only": True, "overall": night},
            "all_met": None if any(m is None for m in mets) else all(mets)}


def _small(rgb: np.ndarray) -> np.ndarray:
    return cv2.resize(rgb, (TILE_PX, TILE_PX), interpolation=cv2.INTER_AREA)


def pick_worst(by_group: dict, n: int) -> list[dict]:
    """Up to ``n`` contact-sheet items, lowest score first, shared out over the (source, lighting) groups.

    ``by_group`` maps a group to its items, lowest score first (each item's ``row`` has ``seed``,
    ``frame``, ``bin`` and ``score``). Within a group only the lowest item of each (seed, range bin) is
    taken — the static scene's frames at one range are near-copies — and the groups take turns, the group
    with the lowest score first, so that every source and lighting shows its worst cases.
    """
    queues = []
    for items in by_group.values():
        seen, unique = set(), []
        for it in items:
            key = (it["row"]["seed"], it["row"]["bin"]) if it["row"]["source"] != "dataset" else it["row"]["frame"]
            if key not in seen:
                seen.add(key)
                unique.append(it)
        if unique:
            queues.append(unique)
    queues.sort(key=lambda q: q[0]["row"]["score"])
    picked: list[dict] = []
    while len(picked) < n and any(queues):
        for q in queues:
            if q and len(picked) < n:
                picked.append(q.pop(0))
    return sorted(picked, key=lambda it: it["row"]["score"])


def _tile(item: dict, side_px: int = 200) -> np.ndarray:
    """One contact-sheet tile (BGR): the window as the detector saw it, label box in green, caption below."""
    img = cv2.resize(item["resized"], (side_px, side_px), interpolation=cv2.INTER_AREA)[:, :, ::-1].copy()
    s = side_px / item["resized"].shape[0]
    x0, y0, x1, y1 = (np.asarray(item["label"]) * s).round().astype(int)
    cv2.rectangle(img, (int(x0), int(y0)), (int(x1) - 1, int(y1) - 1), (0, 220, 0), 1)
    band = np.full((46, side_px, 3), 30, np.uint8)
    r = item["row"]
    lines = (f"score {r['score']:.3f} {'found' if r['found'] else 'MISS'}",
             f"{r['distance_m']:.1f} m  {r['lighting']}  {r['kind']}",
             f"{r['source']} s{r['seed']} f{r['frame']}")
    for i, text in enumerate(lines):
        cv2.putText(band, text, (4, 13 + 14 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (240, 240, 240), 1, cv2.LINE_AA)
    return np.vstack([img, band])


def contact_sheet(items: list[dict], columns: int = 6, side_px: int = 200) -> np.ndarray:
    """The tiles of ``items`` (lowest score first) on a grid, BGR; a blank note if there are none."""
    if not items:
        sheet = np.full((80, 520, 3), 255, np.uint8)
        cv2.putText(sheet, "no eligible pedestrians", (10, 45), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 0), 2)
        return sheet
    tiles = [_tile(it, side_px) for it in items]
    rows = math.ceil(len(tiles) / columns)
    th, tw = tiles[0].shape[:2]
    gap = 4
    sheet = np.full((rows * (th + gap) + gap, columns * (tw + gap) + gap, 3), 255, np.uint8)
    for i, t in enumerate(tiles):
        r, c = divmod(i, columns)
        sheet[gap + r * (th + gap):gap + r * (th + gap) + th, gap + c * (tw + gap):gap + c * (tw + gap) + tw] = t
    return sheet


def run_realism_eval(cfg: RealismEvalConfig, out: Path, detector: RealismDetector, progress: bool = False) -> dict:
    """Render every source × lighting, score every eligible pedestrian, write ``out/``; return the results.

    Parameters
    ----------
    cfg : RealismEvalConfig
    out : Path
        Output folder (replaced atomically when complete).
    detector : RealismDetector
        From :func:`load_realism_detector`.
    progress : bool
        Show a progress bar over the render units.

    Returns
    -------
    dict
        The content of ``results.json``.
    """
    t_start = time.perf_counter()
    units = _units(cfg)
    iterator = units
    if progress:
        from tqdm import tqdm
        iterator = tqdm(units, desc="eval-realism", unit="render")
    rows: list[dict] = []
    worst: dict = {}  # (source, lighting) → heap of (-score, -order, item): its worst_tiles lowest
    frames_seen: dict = {}
    render_s = detect_s = 0.0
    with tempfile.TemporaryDirectory(prefix="twin_realism_") as tmp_str:
        tmp = Path(tmp_str)
        for source, lighting, seed in iterator:
            t0 = time.perf_counter()
            files = _render_unit(cfg, source, lighting, seed, tmp)
            render_s += time.perf_counter() - t0
            row_seed = cfg.dataset_seed if seed is None else seed
            counts = frames_seen.setdefault((source, lighting), {"frames": 0, "visible_labels": 0, "eligible": 0})
            t0 = time.perf_counter()
            for frame, image_path, label_path in files:
                counts["frames"] += 1
                objects = [o for o in json.loads(label_path.read_text())["objects"] if o.get("bbox_visible")]
                counts["visible_labels"] += len(objects)
                objects = [o for o in objects if eligible(o)]
                counts["eligible"] += len(objects)
                rgb = _read_rgb(image_path) if objects else None
                for obj in objects:
                    b = obj["bbox_visible"]
                    ws = window_score(detector.detector, rgb, b, window_px=detector.window_px)
                    row = {"source": source, "lighting": lighting, "seed": row_seed, "frame": frame,
                           "distance_m": float(obj["distance_m"]), "score": ws.score,
                           "found": ws.score >= FOUND_SCORE_MIN, "kind": obj.get("kind", ""),
                           "box_height_px": float(b[3] - b[1]), "occlusion": float(obj["occlusion"]),
                           "truncation": float(obj.get("truncation") or 0.0), "iou": ws.iou,
                           "bin": range_bin(float(obj["distance_m"]))}
                    order = len(rows)
                    rows.append(row)
                    heap = worst.setdefault((source, lighting), [])
                    if len(heap) < cfg.worst_tiles or (-ws.score, -order) > heap[0][:2]:
                        entry = (-ws.score, -order, {"row": row, "resized": _small(ws.resized),
                                                     "label": ws.label_resized_px * TILE_PX / ws.resized.shape[0]})
                        if len(heap) < cfg.worst_tiles:
                            heapq.heappush(heap, entry)
                        else:
                            heapq.heapreplace(heap, entry)
            detect_s += time.perf_counter() - t0
            _empty_folder(tmp)
    sources: dict = {}
    for source in cfg.sources:
        sources[source] = {}
        for lighting in cfg.lightings:
            sel = [r for r in rows if r["source"] == source and r["lighting"] == lighting]
            sources[source][lighting] = {**frames_seen.get((source, lighting), {}), **_block(sel)}
    checks = check_targets(sources)
    results = {
        "detector": detector.describe(),
        "method": {
            "reference": "shared/realism/check_render.py (reimplemented in perception/detection/realism.py)",
            "window": "square, side = window_over_box_height × visible box height, centred on the box, "
                      "border reflect (cv2.BORDER_REFLECT), resized bilinear to window_px",
            "window_over_box_height": WINDOW_OVER_BOX_HEIGHT, "window_px": detector.window_px,
            "score": "best person-box score with IoU ≥ iou_min against the label; 0 when none",
            "iou_min": IOU_MIN, "found_score_min": FOUND_SCORE_MIN,
            "eligible": {"max_occlusion": MAX_OCCLUSION, "min_box_height_px": MIN_BOX_HEIGHT_PX},
            "range_bins_m": [list(b) for b in RANGE_BINS_M],
            "distance": "camera to the pedestrian's 3D box centre (labels' distance_m)",
        },
        "config": {**asdict(cfg), "dataset_lighting": "forced per lighting (same randomised scenes)"},
        "targets": TARGETS,
        "sources": sources,
        "checks": checks,
        "timing_s": {"total": time.perf_counter() - t_start, "render": render_s, "detect": detect_s,
                     "windows": len(rows)},
    }
    items = pick_worst({k: [e[2] for e in sorted(h, key=lambda e: (-e[0], -e[1]))] for k, h in worst.items()},
                       cfg.worst_tiles)
    with atomic_output_dir(out) as tmp_out:
        write_json(tmp_out / "results.json", results)
        with open(tmp_out / "per_pedestrian.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(CSV_COLUMNS)
            for r in rows:
                w.writerow([r["source"], r["lighting"], r["seed"], r["frame"], f"{r['distance_m']:.3f}",
                            f"{r['score']:.4f}", int(r["found"]), r["kind"], f"{r['box_height_px']:.0f}",
                            f"{r['occlusion']:.3f}", f"{r['truncation']:.3f}", f"{r['iou']:.3f}"])
        cv2.imwrite(str(tmp_out / "worst_misses.png"), contact_sheet(items))
    return results


def _empty_folder(folder: Path) -> None:
    """Remove what ``folder`` holds (each render unit's files go once scored)."""
    for child in Path(folder).iterdir():
        if child.is_dir():
            shutil.rmtree(child, ignore_errors=True)
        else:
            child.unlink(missing_ok=True)


__all__ = ["RealismEvalConfig", "RealismDetector", "load_realism_detector", "run_realism_eval", "check_targets",
           "contact_sheet", "SOURCES", "LIGHTINGS", "TARGETS", "DEFAULT_SSDLITE"]
