"""Lane-detection accuracy on rendered twin frames (``twin eval-lanes``).

Two parts per road (straight, R = 300 m and R = 150 m left curves) and lighting (day, dusk):

- **grid** — the car at rest, placed at a grid of lateral offsets × headings × stations along the road
  (inside the curve, so the whole look-ahead is on the arc); one noisy frame each, scored raw against
  :func:`~twin.sensors.lane_camera.lane_truth`;
- **sequence** — the car moved kinematically (teleported each 20 ms tick, no physics) along a path
  weaving ±``weave_amplitude_m`` about the lane centre at ``speed_mps``; a
  :class:`~twin.sensors.lane_camera.LaneCamera` (15 Hz, filter driven by the path's speed and yaw rate)
  is polled at 50 Hz, and both its raw observations and filtered estimates (at the frame times) are
  scored.

Outputs: ``results.json`` (per road and lighting, and per road over lightings: detection rate, mean /
max / RMS offset error in m, heading error in rad, curvature error in 1/m, raw and filtered, median
detector time), ``frames.csv`` (one row per frame), and annotated sample PNGs.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twin.artifacts import atomic_output_dir, write_json
from twin.scene.compose import SceneSpec
from twin.scene.lighting import LIGHTING
from twin.scene.road import RoadSpec
from twin.sensors.camera import add_sensor_noise
from twin.sensors.lane_camera import LaneCamera, draw_lanes, lane_truth
from twin.sim import Twin, TwinConfig

ROADS: dict[str, dict] = {
    "straight": {"kind": "straight"},
    "r300": {"kind": "curved", "radius_m": 300.0},
    "r150": {"kind": "curved", "radius_m": 150.0},
}
"""The evaluated roads by name."""
LEAD_IN_M = 20.0
CSV_COLUMNS = ("road", "lighting", "part", "station_s_m", "t_s", "true_offset_m", "true_heading_rad",
               "true_curvature_1pm", "raw_valid", "raw_offset_m", "raw_heading_rad", "raw_curvature_1pm",
               "lane_width_m", "left_valid", "right_valid", "filt_valid", "filt_offset_m", "filt_heading_rad",
               "filt_curvature_1pm", "detect_ms")


@dataclass(frozen=True)
class LaneEvalConfig:
    """What ``twin eval-lanes`` renders.

    Parameters
    ----------
    roads : tuple[str, ...]
        Names from :data:`ROADS`.
    lightings : tuple[str, ...]
        Lighting presets.
    offsets_m : tuple[float, ...]
        Lateral offsets of the grid, m (> 0 left of the lane centre).
    headings_deg : tuple[float, ...]
        Headings of the grid relative to the lane, degrees (> 0 yawed left).
    stations_m : tuple[float, ...]
        Arc lengths past the curve's start (``LEAD_IN_M``) where the grid is placed, m (they vary where
        the centre line's dashes fall).
    sequence_s : float
        Duration of the driven sequence per road and lighting, s (0: none).
    speed_mps : float
        Speed of the sequence, m/s.
    weave_amplitude_m, weave_period_s : float
        The sequence's lateral weave about the lane centre.
    seed : int
        Seed of the sensor noise and the road texture.
    samples : int
        Annotated PNGs to write per road and lighting.
    """

    roads: tuple[str, ...] = ("straight", "r300", "r150")
    lightings: tuple[str, ...] = ("day", "dusk")
    offsets_m: tuple[float, ...] = (-0.6, -0.3, 0.0, 0.3, 0.6)
    headings_deg: tuple[float, ...] = (-2.0, 0.0, 2.0)
    stations_m: tuple[float, ...] = (15.0, 21.0, 27.0)
    sequence_s: float = 4.0
    speed_mps: float = 10.0
    weave_amplitude_m: float = 0.4
    weave_period_s: float = 5.0
    seed: int = 0
    samples: int = 2

    def __post_init__(self) -> None:
        for r in self.roads:
            if r not in ROADS:
                raise ValueError(f"road={r!r}: allowed {sorted(ROADS)}")
        for lit in self.lightings:
            if lit not in LIGHTING:
                raise ValueError(f"lighting={lit!r}: allowed {sorted(LIGHTING)}")
        if not self.roads or not self.lightings:
            raise ValueError("roads and lightings: at least one each")
        for name, vals, lo, hi in (("offsets_m", self.offsets_m, -1.2, 1.2), ("headings_deg", self.headings_deg, -8, 8),
                                   ("stations_m", self.stations_m, 0.0, 200.0)):
            for v in vals:
                if not (math.isfinite(v) and lo <= v <= hi):
                    raise ValueError(f"{name} value {v!r}: allowed range [{lo:g}, {hi:g}]")
        for name, v, lo, hi in (("sequence_s", self.sequence_s, 0.0, 60.0), ("speed_mps", self.speed_mps, 0.5, 40.0),
                                ("weave_amplitude_m", self.weave_amplitude_m, 0.0, 1.0),
                                ("weave_period_s", self.weave_period_s, 1.0, 60.0), ("samples", self.samples, 0, 50)):
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name}={v!r}: allowed range [{lo:g}, {hi:g}]")


def road_spec(name: str, seed: int = 0) -> RoadSpec:
    """The evaluated road ``name`` (the car's origin starts 10 m in; curves start at ``LEAD_IN_M``)."""
    return RoadSpec(**ROADS[name], lead_in_m=LEAD_IN_M, length_m=300.0, start_x_m=-10.0, seed=seed)


def _row(road, lighting, part, s, t, truth, obs, est, ms) -> dict:
    return {"road": road, "lighting": lighting, "part": part, "station_s_m": s, "t_s": t,
            "true_offset_m": truth[0], "true_heading_rad": truth[1], "true_curvature_1pm": truth[2],
            "raw_valid": bool(obs.valid), "raw_offset_m": obs.offset_m, "raw_heading_rad": obs.heading_rad,
            "raw_curvature_1pm": obs.curvature_1pm, "lane_width_m": obs.lane_width_m,
            "left_valid": bool(obs.left_valid), "right_valid": bool(obs.right_valid),
            "filt_valid": bool(est.valid) if est is not None else False,
            "filt_offset_m": est.offset_m if est is not None else math.nan,
            "filt_heading_rad": est.heading_rad if est is not None else math.nan,
            "filt_curvature_1pm": est.curvature_1pm if est is not None else math.nan, "detect_ms": ms}


def _stats(err: list[float]) -> dict:
    e = np.array([v for v in err if math.isfinite(v)])
    if not len(e):
        return {"n": 0, "mean": None, "mean_abs": None, "max_abs": None, "rms": None}
    return {"n": int(len(e)), "mean": float(e.mean()), "mean_abs": float(np.abs(e).mean()),
            "max_abs": float(np.abs(e).max()), "rms": float(np.sqrt(np.mean(e ** 2)))}


def summarise(rows: list[dict]) -> dict:
    """Error statistics of a set of :data:`CSV_COLUMNS` rows (grid raw, sequence raw and filtered)."""
    out: dict = {}
    for part in ("grid", "sequence"):
        sub = [r for r in rows if r["part"] == part]
        if not sub:
            continue
        raw = [r for r in sub if r["raw_valid"]]
        blk = {"frames": len(sub), "detection_rate": len(raw) / len(sub),
               "both_boundaries_rate": sum(r["left_valid"] and r["right_valid"] for r in sub) / len(sub),
               "raw_offset_error_m": _stats([r["raw_offset_m"] - r["true_offset_m"] for r in raw]),
               "raw_heading_error_rad": _stats([r["raw_heading_rad"] - r["true_heading_rad"] for r in raw]),
               "raw_curvature_error_1pm": _stats([r["raw_curvature_1pm"] - r["true_curvature_1pm"] for r in raw]),
               "median_detect_ms": float(np.median([r["detect_ms"] for r in sub]))}
        filt = [r for r in sub if r["filt_valid"]]
        if part == "sequence":
            blk["filtered_valid_rate"] = len(filt) / len(sub)
            blk["filtered_offset_error_m"] = _stats([r["filt_offset_m"] - r["true_offset_m"] for r in filt])
            blk["filtered_heading_error_rad"] = _stats([r["filt_heading_rad"] - r["true_heading_rad"] for r in filt])
            blk["filtered_curvature_error_1pm"] = _stats([r["filt_curvature_1pm"] - r["true_curvature_1pm"]
                                                          for r in filt])
        out[part] = blk
    return out


class _Weave:
    """The sequence's path: s = s0 + v·t, lateral = A·sin(2πt/T); pose, speed and yaw rate at t."""

    def __init__(self, road: RoadSpec, s0: float, cfg: LaneEvalConfig) -> None:
        self.road, self.s0, self.cfg = road, s0, cfg

    def pose(self, t: float) -> tuple[float, float, float]:
        c = self.cfg
        w = 2.0 * math.pi / c.weave_period_s
        s = self.s0 + c.speed_mps * t
        lat = c.weave_amplitude_m * math.sin(w * t)
        dlat = c.weave_amplitude_m * w * math.cos(w * t)
        x, y, h = self.road.point(s, lat)
        # ground speed along the road at this lateral offset is v·(1 − κ·lat)
        along = c.speed_mps * (1.0 - self.road.curvature_1pm * lat * (s >= LEAD_IN_M))
        return float(x), float(y), float(h) + math.atan2(dlat, along)

    def yaw_rate(self, t: float, dt: float = 1e-3) -> float:
        return math.remainder(self.pose(t + dt)[2] - self.pose(t - dt)[2], 2.0 * math.pi) / (2.0 * dt)


def _evaluate_one(road_name: str, lighting: str, cfg: LaneEvalConfig, out: Path, progress: bool) -> list[dict]:
    import cv2
    road = road_spec(road_name, cfg.seed)
    twin = Twin(TwinConfig(scene=SceneSpec(road=road, lighting=lighting)))
    twin.reset()
    cam = LaneCamera(twin, road, seed=cfg.seed)
    rng = np.random.default_rng([cfg.seed, 0x1A2E, 1])
    rows: list[dict] = []
    samples = []
    try:
        # grid: at rest, raw detector (no prior), one frame per pose
        for s in cfg.stations_m:
            for off in cfg.offsets_m:
                for hd in cfg.headings_deg:
                    x, y, h = road.point(LEAD_IN_M + s, off)
                    yaw = float(h) + math.radians(hd)
                    twin.reset(0.0, float(x), float(y), yaw)
                    rgb = add_sensor_noise(cam.cam.render_rgb(), rng, cam.noise_dn)
                    t0 = time.perf_counter()
                    obs = cam.detector.detect(rgb)
                    ms = 1e3 * (time.perf_counter() - t0)
                    p = twin.chassis_pos()
                    truth = lane_truth(road, p[0], p[1], twin.yaw_rad)
                    rows.append(_row(road_name, lighting, "grid", LEAD_IN_M + s, 0.0, truth, obs, None, ms))
                    if len(samples) < cfg.samples and off != 0.0 and hd != 0.0 and (off > 0) == (len(samples) % 2 == 0):
                        samples.append(draw_lanes(rgb, cam.detector, obs, None, (
                            f"{road_name} {lighting}: true off {truth[0]:+.2f} m  hdg "
                            f"{math.degrees(truth[1]):+.1f} deg",)))
        # sequence: kinematic weave, LaneCamera polled at 50 Hz
        if cfg.sequence_s > 0:
            path = _Weave(road, LEAD_IN_M + cfg.stations_m[0], cfg)
            n_frames = len(cam.frames)
            for k in range(int(round(cfg.sequence_s / 0.02)) + 1):
                t = 0.02 * k
                x, y, yaw = path.pose(t)
                twin.reset(cfg.speed_mps, x, y, yaw)
                cam.poll(t, cfg.speed_mps, path.yaw_rate(t))
            for f in cam.frames[n_frames:]:
                rows.append(_row(road_name, lighting, "sequence", math.nan, f.stamp_s, f.truth, f.observation,
                                 f.estimate, f.detect_ms))
            if cam.last_frame is not None and cfg.samples:
                samples.append(cam.annotate(lines=(f"{road_name} {lighting}: sequence, t {cam.frames[-1].stamp_s:.2f} s"
                                                   f"  true off {cam.frames[-1].truth[0]:+.2f} m",)))
    finally:
        cam.close()
    for i, img in enumerate(samples):
        cv2.imwrite(str(out / f"sample_{road_name}_{lighting}_{i}.png"), np.ascontiguousarray(img[:, :, ::-1]))
    if progress:
        s = summarise(rows)
        g = s["grid"]["raw_offset_error_m"]
        print(f"{road_name:8s} {lighting:5s}: grid offset RMS {g['rms']:.3f} m, max {g['max_abs']:.3f} m")
    return rows


def _clean(v):
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def evaluate_lanes(cfg: LaneEvalConfig, out: Path, progress: bool = False) -> dict:
    """Render, detect and score every road × lighting of ``cfg``; write the results into ``out``."""
    t0 = time.perf_counter()
    with atomic_output_dir(out) as tmp:
        rows: list[dict] = []
        for road_name in cfg.roads:
            for lighting in cfg.lightings:
                rows += _evaluate_one(road_name, lighting, cfg, tmp, progress)
        results = {"config": {k: list(v) if isinstance(v, tuple) else v for k, v in cfg.__dict__.items()},
                   "method": "classical OpenCV pipeline (perception.lanes.detector); the paper used YOLOP",
                   "target_offset_error_m": 0.1, "roads": {}}
        for road_name in cfg.roads:
            per = {lit: summarise([r for r in rows if r["road"] == road_name and r["lighting"] == lit])
                   for lit in cfg.lightings}
            per["all"] = summarise([r for r in rows if r["road"] == road_name])
            results["roads"][road_name] = per
        results["all"] = summarise(rows)
        grid = results["all"]["grid"]["raw_offset_error_m"]
        results["meets_target"] = bool(grid["max_abs"] is not None and grid["max_abs"] <= 0.1)
        results["wall_s"] = time.perf_counter() - t0
        write_json(tmp / "results.json", _clean(results))
        with open(tmp / "frames.csv", "w") as fh:
            fh.write(",".join(CSV_COLUMNS) + "\n")
            for r in rows:
                fh.write(",".join(_fmt(r[c]) for c in CSV_COLUMNS) + "\n")
    return results


def _fmt(v) -> str:
    if isinstance(v, bool):
        return str(int(v))
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.6g}"
    return str(v)


__all__ = ["ROADS", "LaneEvalConfig", "road_spec", "summarise", "evaluate_lanes"]
