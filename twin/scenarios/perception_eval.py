"""The paper's static perception test (``twin eval-perception``): detection rate and range errors vs range.

Set-up: the car stands still (brake held) on a straight road; one adult stands in line with the camera
at 5, 10, 15, 20 and 25 m (``ranges_m``), ``seconds_per_range`` at each, facing the car and swaying
slowly (±0.3 rad of heading at 0.25 Hz, so consecutive frames differ). Frames are rendered at ``fps``
with Gaussian sensor noise (``noise_dn`` digital numbers, seeded) and go through the full pipeline
(detector → 3D box → range cues → fusion → tracker). The tracker is reset when the pedestrian moves to
the next range (a new test position, as in the paper).

Held-out appearance: each run's draws come from ``numpy.random.default_rng([EVAL_SEED_TAG, seed,
lighting index])`` — the dataset generator draws from ``default_rng([dataset seed, frame])``, so the
looks (clothes, skin, hair, height ×0.92–1.08) and road textures differ from every training frame.

Outputs: ``results.json``, ``frames.csv`` (one row per frame), ``detection_range.png`` (estimated vs true
distance over time, first seed of each lighting) and ``samples/`` (one annotated frame per range and
lighting: true box green, detections red with their fused range).

Truth: the horizontal distance from the camera's optical centre to the pedestrian's vertical axis, and
the pedestrian's visible 2D box from a segmentation render (``twin.sensors.ground_truth``). A detection
is a true positive when its IoU with that box is ≥ ``iou_threshold``; every other detection is a false
positive. Range errors use the matched detection; the tracked range is the confirmed track nearest to
the truth.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from controllers.dbw import CmdType, DbwCommand, PedalCommand
from twin.artifacts import atomic_output_dir, write_csv, write_json
from twin.loop import Rates, Task, run_loop
from twin.scene.compose import CameraRig, SceneSpec
from twin.scene.pedestrian import Motion, PedestrianSpec, random_appearance
from twin.scene.road import RoadSpec
from perception.detection.yolo_decode import box_iou
from twin.sensors.camera import Camera, add_sensor_noise
from twin.sensors.ground_truth import pedestrian_labels
from twin.sensors.overlay import annotate_frame
from twin.sim import Twin, TwinConfig
from twin.vehicle.state import VehicleState

EVAL_SEED_TAG = 0x5EED_E7A1
"""First element of every evaluation seed sequence (keeps evaluation draws apart from dataset draws)."""
LIGHTINGS = ("day", "dusk", "night")
ESTIMATORS = ("raw_3d", "ground_plane", "height_prior", "fused", "tracked")
"""Range estimators reported (``raw_3d`` is the Mousavian 2D–3D solution)."""
FRAME_COLUMNS = ("lighting_index", "seed", "t_s", "range_index", "true_range_m", "gt_visible", "n_detections",
                 "matched", "iou", "raw_3d_m", "ground_plane_m", "height_prior_m", "fused_m", "tracked_m",
                 "detector_ms", "box3d_ms", "ranging_ms", "tracker_ms")
TARGETS = {"recall_min": 0.95, "precision_min": 0.95, "tracked_rmse_pct_max": 5.0, "raw_3d_rmse_pct_max": 10.0}
"""The issue's daylight targets (at every test range)."""
# frames.csv: one row per frame; lighting_index indexes LIGHTINGS; NaN where an estimate is missing


@dataclass(frozen=True)
class PerceptionEvalConfig:
    """Settings of one evaluation (units in the names)."""

    ranges_m: tuple[float, ...] = (5.0, 10.0, 15.0, 20.0, 25.0)
    seconds_per_range: float = 5.0
    fps: float = 15.0
    seeds: tuple[int, ...] = (0, 1, 2)
    lightings: tuple[str, ...] = LIGHTINGS
    noise_dn: float = 2.0
    iou_threshold: float = 0.5
    camera: CameraRig = field(default_factory=CameraRig)

    def __post_init__(self) -> None:
        if not self.ranges_m or not all(math.isfinite(r) and 2.0 <= r <= 80.0 for r in self.ranges_m):
            raise ValueError(f"ranges_m={self.ranges_m!r}: each range must lie in [2, 80] m")
        if not (math.isfinite(self.seconds_per_range) and 0.1 <= self.seconds_per_range <= 60.0):
            raise ValueError(f"seconds_per_range={self.seconds_per_range!r}: allowed range [0.1, 60] s")
        if not (math.isfinite(self.fps) and 1.0 <= self.fps <= 60.0):
            raise ValueError(f"fps={self.fps!r}: allowed range [1, 60] Hz")
        if self.seconds_per_range * self.fps < 1.0 - 1e-9:
            raise ValueError(f"seconds_per_range={self.seconds_per_range!r} at fps={self.fps!r}: fewer than one "
                             f"frame per range; allowed seconds_per_range × fps ≥ 1")
        if not self.seeds or not all(isinstance(s, int) and 0 <= s < 2**32 for s in self.seeds):
            raise ValueError(f"seeds={self.seeds!r}: one or more integers in [0, 2^32)")
        bad = [x for x in self.lightings if x not in LIGHTINGS]
        if not self.lightings or bad:
            raise ValueError(f"lightings={self.lightings!r}: allowed values {list(LIGHTINGS)}")
        if not (0.0 <= self.noise_dn <= 50.0):
            raise ValueError(f"noise_dn={self.noise_dn!r}: allowed range [0, 50]")
        if not (0.0 < self.iou_threshold < 1.0):
            raise ValueError(f"iou_threshold={self.iou_threshold!r}: allowed range (0, 1)")


def _error_stats(est: np.ndarray, truth: np.ndarray, n_frames: int) -> dict:
    ok = np.isfinite(est)
    n = int(ok.sum())
    out = {"n": n, "availability": n / n_frames if n_frames else 0.0}
    if n == 0:
        return {**out, "bias_m": None, "std_m": None, "rmse_m": None, "rmse_pct": None}
    e = est[ok] - truth[ok]
    rmse = float(np.sqrt(np.mean(e ** 2)))
    return {**out, "bias_m": float(e.mean()), "std_m": float(e.std()), "rmse_m": rmse,
            "rmse_pct": float(100.0 * rmse / np.mean(truth[ok]))}


def summarise(rows: list[dict], ranges_m: tuple[float, ...]) -> dict:
    """Per-range detection and range-error statistics of frame rows (one lighting)."""
    per_range = {}
    for k, r in enumerate(ranges_m):
        sel = [row for row in rows if row["range_index"] == k]
        gt = [row for row in sel if row["gt_visible"]]
        tp = sum(row["matched"] for row in gt)
        n_det = sum(row["n_detections"] for row in sel)
        truth = np.array([row["true_range_m"] for row in gt])
        entry = {"range_m": r, "frames": len(sel), "gt_frames": len(gt),
                 "detection_rate": tp / len(gt) if gt else None,
                 "precision": tp / n_det if n_det else None, "detections": n_det, "true_positives": tp}
        for name in ESTIMATORS:
            entry[name] = _error_stats(np.array([row[f"{name}_m"] for row in gt], dtype=float), truth, len(gt))
        per_range[f"{r:g}"] = entry
    return per_range


def _check_targets(per_range: dict) -> dict:
    checks = {}
    for key, e in per_range.items():
        rr, pr = e["detection_rate"], e["precision"]
        tr, r3 = e["tracked"]["rmse_pct"], e["raw_3d"]["rmse_pct"]
        checks[key] = {"recall": rr is not None and rr >= TARGETS["recall_min"],
                       "precision": pr is not None and pr >= TARGETS["precision_min"],
                       "tracked_rmse": tr is not None and tr <= TARGETS["tracked_rmse_pct_max"],
                       "raw_3d_rmse": r3 is not None and r3 <= TARGETS["raw_3d_rmse_pct_max"]}
    return {"targets": TARGETS, "per_range": checks,
            "all_met": all(all(c.values()) for c in checks.values())}


class _StaticTestTask(Task):
    """The hooks of one static-test run: the brake held every tick; from the second tick on, one frame per
    tick (the trace period is the frame period) through the pipeline, ``n_per_range`` frames per range."""

    def __init__(self, cfg: PerceptionEvalConfig, twin: Twin, cam: Camera, pipe, lighting: str, seed: int,
                 sway_phase: float, noise_rng: np.random.Generator, cam_xy: np.ndarray, n_per_range: int,
                 samples: dict | None) -> None:
        self.cfg, self.twin, self.cam, self.pipe = cfg, twin, cam, pipe
        self.lighting, self.seed, self.sway_phase, self.noise_rng = lighting, seed, sway_phase, noise_rng
        self.cam_xy, self.n_per, self.samples = cam_xy, n_per_range, samples
        self.n_frames = len(cfg.ranges_m) * n_per_range
        self.hold = DbwCommand(brake=PedalCommand(CmdType.TORQUE, 600.0))
        self.tick = 0
        self.rows: list[dict] = []

    def sense(self, time_s: float, state: VehicleState) -> None:
        """Frame ``tick − 1`` (none at the first tick): pose the pedestrian, render, detect, score."""
        f = self.tick - 1
        if 0 <= f < self.n_frames:
            self._frame(f // self.n_per, f % self.n_per, time_s)

    def act(self, time_s: float, state: VehicleState) -> None:
        """Hold the brake for the next frame period (no command after the last frame)."""
        if self.tick < self.n_frames:
            self.twin.command(self.hold)

    def end(self, time_s: float, state: VehicleState) -> Optional[str]:
        """``"done"`` once the last frame is scored."""
        self.tick += 1
        return "done" if self.tick > self.n_frames else None

    def _frame(self, k: int, j: int, t: float) -> None:
        cfg, twin, cam, rig = self.cfg, self.twin, self.cam, self.cfg.camera
        r = cfg.ranges_m[k]
        if j == 0:
            self.pipe.reset()                   # a new test position
        heading = math.pi + 0.3 * math.sin(2 * math.pi * 0.25 * t + self.sway_phase)
        twin.pedestrians.set_motion(0, Motion(start=(rig.x_m + r, rig.lateral_m), heading_rad=heading))
        twin.pedestrians.update(t)
        rgb = cam.render_rgb()
        rgb = add_sensor_noise(rgb, self.noise_rng, cfg.noise_dn)
        labels = pedestrian_labels(cam, twin.pedestrians, t, full_silhouettes=False)
        lab = labels[0] if labels else None
        gt_box = lab["bbox_visible"] if lab else None
        pos, _ = cam.pose_world()
        true_range = math.hypot(lab["world_xy_m"][0] - pos[0], lab["world_xy_m"][1] - pos[1]) if lab else math.nan
        res = self.pipe.process(rgb, t)
        best_iou, best = 0.0, None
        if gt_box is not None and res.observations:
            ious = box_iou(np.array([o.box.xyxy for o in res.observations]), gt_box)[:, 0]
            k_best = int(np.argmax(ious))
            best_iou, best = float(ious[k_best]), res.observations[k_best]
        matched = best is not None and best_iou >= cfg.iou_threshold
        row = {"lighting": self.lighting, "seed": self.seed, "t_s": t, "range_index": k, "true_range_m": true_range,
               "gt_visible": gt_box is not None, "n_detections": len(res.observations), "matched": matched,
               "iou": best_iou}
        for name, cue in (("raw_3d", "box3d"), ("ground_plane", "ground_plane"), ("height_prior", "height_prior")):
            c = best.cues.get(cue) if matched else None
            row[f"{name}_m"] = c.range_m if c is not None and c.valid else math.nan
        row["fused_m"] = best.fused.range_m if matched and best.fused.valid else math.nan
        tracked = math.nan
        if res.tracks and lab is not None:
            cam_xy = self.cam_xy
            ranges = [math.hypot(tr.longitudinal_m - cam_xy[0], tr.lateral_m - cam_xy[1]) for tr in res.tracks]
            errs = [abs(x - true_range) for x in ranges]
            tracked = ranges[int(np.argmin(errs))]
        row["tracked_m"] = tracked
        row.update(res.timings_ms)
        if self.samples is not None and j == self.n_per // 2:
            self.samples[f"{self.lighting}_seed{self.seed}_{r:g}m.png"] = annotate_frame(
                rgb, gt_box, res.observations, (f"true {true_range:.1f} m",))
        self.rows.append(row)


def _run_one(cfg: PerceptionEvalConfig, lighting: str, seed: int, detector, box3d, tracker: bool,
             samples: dict | None = None) -> list[dict]:
    from twin.sensors.perception import make_pipeline
    li = LIGHTINGS.index(lighting)
    rng = np.random.default_rng([EVAL_SEED_TAG, seed, li])
    rig = cfg.camera
    ped = PedestrianSpec(Motion(start=(rig.x_m + cfg.ranges_m[0], rig.lateral_m), heading_rad=math.pi),
                         appearance=random_appearance(rng), height_scale=float(rng.uniform(0.92, 1.08)))
    road = RoadSpec(length_m=max(120.0, max(cfg.ranges_m) + 60.0), seed=int(rng.integers(1 << 30)))
    twin = Twin(TwinConfig(scene=SceneSpec(road=road, pedestrians=(ped,), lighting=lighting, camera=rig)))
    cam = Camera(twin.model, twin.data, rig.width_px, rig.height_px, twin.pedestrians.geom_owner)
    twin.reset(speed_mps=0.0)
    model = cam.model_in_car()
    pipe = make_pipeline(model, detector=detector, box3d=box3d, tracker=tracker)
    cam_xy = np.asarray(model.position_in_car_m)[:2]
    sway_phase = float(rng.uniform(0, 2 * math.pi))
    noise_rng = np.random.default_rng([EVAL_SEED_TAG, seed, li, 1])
    n_per = int(round(cfg.seconds_per_range * cfg.fps))
    # frames at whole physics steps: the frame period rounded to the step (at least one step)
    frame_period_s = max(1, int(round(1.0 / (cfg.fps * twin.dt)))) * twin.dt
    task = _StaticTestTask(cfg, twin, cam, pipe, lighting, seed, sway_phase, noise_rng, cam_xy, n_per, samples)
    try:
        run_loop(twin, Rates(twin.dt, frame_period_s, frame_period_s), task, task.n_frames * frame_period_s)
    finally:
        cam.close()
    return task.rows


def _plot(rows: list[dict], cfg: PerceptionEvalConfig, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(cfg.lightings), 1, figsize=(9, 3.2 * len(cfg.lightings)), squeeze=False)
    for ax, lighting in zip(axes[:, 0], cfg.lightings):
        sel = [r for r in rows if r["lighting"] == lighting and r["seed"] == cfg.seeds[0]]
        t = np.array([r["t_s"] for r in sel])
        for key, style, label in (("true_range_m", "k-", "true"), ("raw_3d_m", "C0.", "raw 3D box"),
                                  ("fused_m", "C1.", "fused"), ("tracked_m", "C2-", "tracked")):
            ax.plot(t, [r[key] for r in sel], style, ms=3, lw=1.5, label=label)
        ax.set_title(f"static test, {lighting}, seed {cfg.seeds[0]}")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("distance [m]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_perception_eval(cfg: PerceptionEvalConfig, out: Path, detector=None, box3d=None, tracker: bool = True,
                        meta: dict | None = None, progress: bool = False) -> dict:
    """Run the static test for every lighting and seed; write ``out/`` (atomically); return the results."""
    from twin.sensors.perception import make_box3d, make_detector
    detector = detector if detector is not None else make_detector()
    box3d = box3d if box3d is not None else make_box3d()
    runs = [(lighting, seed) for lighting in cfg.lightings for seed in cfg.seeds]
    if progress:
        from tqdm import tqdm
        runs = tqdm(runs, desc="eval-perception", unit="run")
    rows: list[dict] = []
    samples: dict = {}
    for lighting, seed in runs:
        rows.extend(_run_one(cfg, lighting, seed, detector, box3d, tracker,
                             samples if seed == cfg.seeds[0] else None))
    by_lighting = {}
    for lighting in cfg.lightings:
        per_range = summarise([r for r in rows if r["lighting"] == lighting], cfg.ranges_m)
        by_lighting[lighting] = {"per_range": per_range, "checks": _check_targets(per_range)}
    timing = {k: float(np.median([r[k] for r in rows])) for k in ("detector_ms", "box3d_ms", "ranging_ms", "tracker_ms")}
    timing["total_ms"] = float(sum(timing.values()))
    cfg_dict = asdict(cfg)
    results = {
        "config": {**cfg_dict, "eval_seed_tag": EVAL_SEED_TAG, **(meta or {})},
        "per_range": by_lighting["day"]["per_range"] if "day" in by_lighting else None,
        "targets_met_daylight": by_lighting["day"]["checks"]["all_met"] if "day" in by_lighting else None,
        "by_lighting": by_lighting,
        "median_stage_ms": timing,
    }
    with atomic_output_dir(out) as tmp:
        write_json(tmp / "results.json", _finite(results))
        table = np.array([[LIGHTINGS.index(r["lighting"]) if c == "lighting_index" else float(r[c])
                           for c in FRAME_COLUMNS] for r in rows])
        write_csv(tmp / "frames.csv", FRAME_COLUMNS, table)
        _plot(rows, cfg, tmp / "detection_range.png")
        import cv2
        (tmp / "samples").mkdir()
        for name, img in samples.items():
            cv2.imwrite(str(tmp / "samples" / name), img)
    return results


def _finite(x):
    """JSON-safe copy: numpy scalars become Python ones, NaN/inf become None."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
