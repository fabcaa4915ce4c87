"""Hard negatives for the person detector: twin renders in which a detector boxes something that is not a person.

Two sources, both written in the YOLO layout of ``twin dataset`` (``images/train``, ``labels/train``; class 0 a
person's visible box, class 1 an *ignore* region: a pedestrian mostly hidden or too small to demand a box),
labelled with their **true** boxes only:

* :func:`ncap_frames` — the Euro NCAP scenes with parked cars (CPNCO above all): the roof camera is put at a
  row of places along the ego's lane, so the nearest parked car is 4–45 m ahead, in the scenario's day
  and night variants, with the child standing hidden or stepping out at several times. Every frame is
  kept (the parked cars are to be learnt as non-persons at every range); each one's best false box under
  the mining detector is recorded.
* :func:`mine_dataset` — frames of a ``twin dataset`` folder (street lamps, bins, trees, facades, lit
  windows at night) in which the mining detector's best box matching no true person scores at least
  ``min_false_score``: their file names, for training to repeat them.

A detection is *false* when its IoU with every true visible box is below 0.3 and no true box contains
half of it (the attribution rule of :mod:`twin.scenarios.false_activation`).
"""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from twin.scenarios.dataset import MAX_OCCLUSION, MIN_BOX_HEIGHT_PX

FALSE_IOU = 0.3
"""A detection below this IoU with every true box (and not half inside one) is false."""
NCAP_RANGES_M = tuple(float(r) for r in range(4, 46, 2))
"""Camera-to-nearest-parked-car distances the NCAP frames are rendered at, m."""
NCAP_PED_TIMES_S = (0.0, 1.5, 2.5, 3.5)
"""Pedestrian motion times each NCAP place is rendered at, s (0: standing at its start, hidden)."""
NCAP_LIGHTINGS = (
    ("day", {"LightingConditions": "Sunny",
             "RoadNetwork": "../../../OpenDRIVE/NCAP/StraightRoad_NCAP_noRoadmarks.xodr"}),
    ("night", {"LightingConditions": "Night",
               "RoadNetwork": "../../../OpenDRIVE/NCAP/StraightRoad_NCAP_noRoadmarks_Streetlights_Nearside.xodr"}),
)
"""The day and night variants of the StandardRange files: parameter values per lighting."""


def false_scores(dets, true_boxes) -> list[float]:
    """Scores of the detections ``[(xyxy, score), …]`` that match none of ``true_boxes``."""
    from perception.detection.yolo_decode import box_iou
    out = []
    tb = np.asarray(true_boxes, float).reshape(-1, 4)
    for box, s in dets:
        b = np.asarray(box, float).reshape(1, 4)
        if len(tb):
            iou = box_iou(b, tb)[0]
            ix = (np.clip(np.minimum(b[0, 2], tb[:, 2]) - np.maximum(b[0, 0], tb[:, 0]), 0, None)
                  * np.clip(np.minimum(b[0, 3], tb[:, 3]) - np.maximum(b[0, 1], tb[:, 1]), 0, None))
            area = max((b[0, 2] - b[0, 0]) * (b[0, 3] - b[0, 1]), 1e-9)
            if iou.max() >= FALSE_IOU or (ix / area).max() >= 0.5:
                continue
        out.append(float(s))
    return out


def _yolo(labels, w: int, h: int) -> tuple[list[str], list]:
    lines, persons = [], []
    for lab in labels:
        box = lab.get("bbox_visible")
        if box is None:
            continue
        x0, y0, x1, y1 = (float(v) for v in box)
        occl = lab.get("occlusion")
        full = (y1 - y0 >= MIN_BOX_HEIGHT_PX and (occl is None or occl < MAX_OCCLUSION))
        cls = 0 if full else 1
        if full:
            persons.append((x0, y0, x1, y1))
        lines.append(f"{cls} {(x0 + x1) / 2 / w:.6f} {(y0 + y1) / 2 / h:.6f} {(x1 - x0) / w:.6f} {(y1 - y0) / h:.6f}")
    return lines, persons


def ncap_frames(scenario_file, out: Path, detector=None, ranges_m=NCAP_RANGES_M, times_s=NCAP_PED_TIMES_S,
                lightings=NCAP_LIGHTINGS, params: dict | None = None, prefix: str | None = None,
                progress: bool = False) -> dict:
    """Render an NCAP scene's parked cars from the ego lane (module docstring) into ``out`` (YOLO layout).

    Parameters
    ----------
    scenario_file : path-like
        A base scenario with parked cars (``CPNCO.xosc``).
    out : Path
        Dataset folder; ``images/train`` and ``labels/train`` get ``<prefix>_<lighting>_<range>_<time>``.
    detector : PersonDetector, optional
        The detector whose false boxes are recorded per frame (None: not run).
    ranges_m, times_s : sequences of float
        Camera-to-nearest-car distances, m, and pedestrian motion times, s.
    lightings : sequence of (name, parameter dict)
        Scenario parameter values per lighting variant.
    params : dict, optional
        Further scenario parameters (e.g. ``Ego_speed_kph``).

    Returns
    -------
    dict
        Frames written, person boxes, and per lighting the best false score by range.
    """
    from twin.scenarios.ncap.runner import make_plan, twin_config
    from twin.scenarios.ncap.xosc import load_scenario
    from twin.sensors.camera import Camera
    from twin.sensors.ground_truth import pedestrian_labels
    from twin.sim import Twin
    out = Path(out)
    prefix = prefix or Path(scenario_file).stem.lower()
    (out / "images" / "train").mkdir(parents=True, exist_ok=True)
    (out / "labels" / "train").mkdir(parents=True, exist_ok=True)
    summary = {"scenario": str(scenario_file), "frames": 0, "person_boxes": 0, "false_by_range": {}}
    for light, lp in lightings:
        sc = load_scenario(Path(scenario_file), {**(params or {}), **lp})
        plan = make_plan(sc)
        twin = Twin(twin_config(plan))
        rig = twin.config.scene.camera
        cam = Camera(twin.model, twin.data, rig.width_px, rig.height_px, twin.pedestrians.geom_owner)
        twin.reset(0.0)
        cam_dx = float(twin.mount_pos()[0]) - float(twin.chassis_pos()[0])
        car_x = [float(x) for k, x, *_ in plan.props if str(k).endswith("car")]
        if not car_x:
            raise ValueError(f"{scenario_file}: no parked cars in the scene")
        nearest_rear = min(car_x) - 2.3   # the catalog cars are ≈ 4.4 m long, centred on x
        best: dict[str, float] = {}
        for r in ranges_m:
            x_chassis = nearest_rear - r - cam_dx
            twin.reset(0.0, x_chassis, 0.0, 0.0)
            for t in times_s:
                twin.pedestrians.update(float(t))
                rgb = cam.render_rgb()
                labels = pedestrian_labels(cam, twin.pedestrians, float(t))
                lines, persons = _yolo(labels, rig.width_px, rig.height_px)
                stem = f"{prefix}_{light}_{int(round(r)):02d}m_t{int(round(10 * t)):02d}"
                cv2.imwrite(str(out / "images" / "train" / f"{stem}.png"), rgb[:, :, ::-1])
                (out / "labels" / "train" / f"{stem}.txt").write_text("".join(s + "\n" for s in lines))
                summary["frames"] += 1
                summary["person_boxes"] += len(persons)
                if detector is not None:
                    fs = false_scores([(d.xyxy, d.score) for d in detector.detect(rgb)], persons)
                    key = f"{r:.0f}"
                    best[key] = max(best.get(key, 0.0), max(fs, default=0.0))
        summary["false_by_range"][light] = best
        if progress:
            print(f"{prefix} {light}: {len(ranges_m) * len(times_s)} frames; best false score by range {best}")
    return summary


def mine_dataset(data: Path, detector, min_false_score: float = 0.25, split: str = "train") -> dict:
    """Frames of a ``twin dataset`` folder whose best false box under ``detector`` scores ≥ ``min_false_score``.

    Returns ``{"frames": [stem, …], "scores": {stem: best false score}, "searched": n}``.
    """
    from perception.training.yolo_data import read_yolo_boxes
    data = Path(data)
    hard, scores, n = [], {}, 0
    for img in sorted((data / "images" / split).glob("*.png")):
        bgr = cv2.imread(str(img))
        if bgr is None:
            continue
        n += 1
        h, w = bgr.shape[:2]
        persons, ignore = read_yolo_boxes(data / "labels" / split / f"{img.stem}.txt", w, h)
        fs = false_scores([(d.xyxy, d.score) for d in detector.detect(np.ascontiguousarray(bgr[:, :, ::-1]))],
                          list(persons) + list(ignore))
        s = max(fs, default=0.0)
        if s >= min_false_score:
            hard.append(img.stem)
            scores[img.stem] = round(s, 4)
    return {"frames": hard, "scores": scores, "searched": n, "min_false_score": min_false_score}


def write_manifest(out: Path, name: str, content: dict) -> None:
    """``out/<name>.json``, pretty-printed."""
    Path(out).mkdir(parents=True, exist_ok=True)
    (Path(out) / f"{name}.json").write_text(json.dumps(content, indent=1, default=float) + "\n")
