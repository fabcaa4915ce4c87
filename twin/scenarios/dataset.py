"""Domain-randomised, labelled camera datasets (``twin dataset``): YOLO format plus 3D labels.

Layout of ``--out DIR``::

    images/{train,val}/NNNNNN.png      rendered frames (640×360 by default)
    labels/{train,val}/NNNNNN.txt      YOLO: "0 xc yc w h" per visible pedestrian, normalised 0–1
    labels3d/{train,val}/NNNNNN.json   every pedestrian's full ground truth (twin.sensors.ground_truth)
    manifest.json                      generation settings and counts
    data.yaml                          written last: names {0: person}, train/val folders

Randomised per frame (all from ``numpy.random.default_rng([seed, frame])``, so a frame depends only on
the seed and its index): scene variant (straight road, or curved with R ∈ {150, 300, −200} m; day, dusk
or night lighting; asphalt shade; the street dressing seeded from the variant's road), the car's place
on the road (the street lights follow it), the sun's azimuth and elevation
(:func:`~twin.scene.lighting.lighting_variant`), the parked cars' paint, camera height (±5 cm) and pitch
(±0.03 rad), 0–3 pedestrians (10 % of frames have none; adults and children, heights ×0.9–1.1,
clothes and skin colours, standing or walking with any gait phase, heading, range 3–40 m from the
camera and lateral position from the far sidewalk to the near one), parked cars, poles and signs.

A YOLO label is written for a pedestrian whose visible box is at least ``MIN_BOX_HEIGHT_PX`` tall and
less than ``MAX_OCCLUSION`` hidden; the rest stay in the 3D labels (flagged ``in_yolo: false``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import mujoco
import numpy as np

from twin.artifacts import atomic_output_dir, write_json
from twin.scene.compose import CameraRig, SceneSpec
from twin.scene.lighting import lighting as lighting_preset, lighting_variant
from twin.scene.pedestrian import Motion, PedestrianSpec, random_appearance
from twin.scene.props import PropSpec, random_car_rgb
from twin.scene.road import RoadSpec, sidewalk_centre_lateral_m
from twin.scene.street import aim_street_lights, street_layout
from twin.sensors.camera import Camera
from twin.sensors.ground_truth import pedestrian_labels
from twin.sim import Twin, TwinConfig

MIN_BOX_HEIGHT_PX = 8
"""Smallest visible box height that gets a YOLO label, px."""
MAX_OCCLUSION = 0.8
"""Largest hidden share of a pedestrian that still gets a YOLO label."""
N_PEDESTRIANS, N_CARS, N_POLES, N_SIGNS = 3, 3, 2, 2
ROAD_VARIANTS = (("straight", 0.0), ("curved", 150.0), ("curved", 300.0), ("curved", -200.0))
LIGHTINGS = ("day", "dusk", "night")


@dataclass(frozen=True)
class DatasetConfig:
    """Settings of one dataset generation."""

    n: int
    seed: int = 0
    val_fraction: float = 0.1
    width_px: int = 640
    height_px: int = 360
    lighting_weights: tuple[float, float, float] = (0.6, 0.2, 0.2)
    range_m: tuple[float, float] = (3.0, 40.0)

    def __post_init__(self) -> None:
        if not (isinstance(self.n, int) and 1 <= self.n <= 1_000_000):
            raise ValueError(f"n={self.n!r}: allowed range [1, 1000000]")
        if not (0.0 <= self.val_fraction < 1.0):
            raise ValueError(f"val_fraction={self.val_fraction!r}: allowed range [0, 1)")
        lo, hi = self.range_m
        if not (1.0 <= lo < hi <= 100.0):
            raise ValueError(f"range_m={self.range_m!r}: allowed 1 ≤ min < max ≤ 100 m")
        CameraRig(width_px=self.width_px, height_px=self.height_px)

    @property
    def n_val_images(self) -> int:
        """Images in the val split (the last ones): ``round(n × val_fraction)``."""
        return int(round(self.n * self.val_fraction))

    @property
    def n_train_images(self) -> int:
        """Images in the train split: ``n − n_val_images``."""
        return self.n - self.n_val_images


class _Variant:
    """A built scene variant with its pools of pedestrians and props."""

    def __init__(self, road: RoadSpec, lighting: str, cfg: DatasetConfig) -> None:
        peds = tuple(PedestrianSpec(Motion(start=(0.0, 0.0)), kind="child" if i == N_PEDESTRIANS - 1 else "adult")
                     for i in range(N_PEDESTRIANS))
        props = tuple([PropSpec("small_car" if i % 2 else "large_car") for i in range(N_CARS)]
                      + [PropSpec("pole")] * N_POLES + [PropSpec("sign")] * N_SIGNS)
        rig = CameraRig(width_px=cfg.width_px, height_px=cfg.height_px)
        self.road = road
        self.lighting = lighting
        spec = SceneSpec(road=road, pedestrians=peds, props=props, lighting=lighting, camera=rig)
        self.twin = Twin(TwinConfig(scene=spec))
        self.street = street_layout(road, spec.street)
        self.camera = Camera(self.twin.model, self.twin.data, cfg.width_px, cfg.height_px,
                             self.twin.pedestrians.geom_owner)
        m = self.twin.model
        self.road_material = m.material("road_surface").id
        self.cam_pos0 = m.cam_pos[self.camera.cam_id].copy()
        self.cam_quat0 = m.cam_quat[self.camera.cam_id].copy()
        self.sun = m.light("sun").id
        self.car_paint = [m.geom(f"prop_{j}_body").id for j, p in enumerate(props) if p.kind.endswith("car")]


def _randomise(v: _Variant, rng: np.random.Generator, cfg: DatasetConfig) -> None:
    tw, road, m = v.twin, v.road, v.twin.model
    s_car = float(rng.uniform(0.0, 0.25 * road.length_m))
    x, y, h = road.point(s_car, float(rng.uniform(-0.3, 0.3)))
    tw.reset(0.0, float(x), float(y), float(h) + float(rng.normal(0.0, 0.02)))
    # camera jitter: height ±5 cm, pitch ±0.03 rad (about the camera's own x axis)
    cid = v.camera.cam_id
    m.cam_pos[cid] = v.cam_pos0 + np.array([0.0, 0.0, rng.uniform(-0.05, 0.05)])
    pitch = rng.uniform(-0.03, 0.03)
    dq = np.array([math.cos(0.5 * pitch), math.sin(0.5 * pitch), 0.0, 0.0])
    q = np.zeros(4)
    mujoco.mju_mulQuat(q, v.cam_quat0, dq)
    m.cam_quat[cid] = q
    m.mat_rgba[v.road_material] = (*rng.uniform(0.75, 1.2, 1).repeat(3).clip(0, 1), 1.0)
    # pedestrians: 0 (10 %) to 3, placed by range from the camera along the road
    n_peds = 0 if rng.random() < 0.1 else int(rng.integers(1, N_PEDESTRIANS + 1))
    order = rng.permutation(N_PEDESTRIANS)
    peds = tw.pedestrians
    lat_lo = sidewalk_centre_lateral_m(road, "right") - 0.8
    lat_hi = sidewalk_centre_lateral_m(road, "left") + 0.8
    cam_s = s_car + 0.3
    for slot in range(N_PEDESTRIANS):
        i = int(order[slot])
        peds.visible[i] = slot < n_peds
        if slot >= n_peds:
            continue
        s = cam_s + float(rng.uniform(*cfg.range_m))
        lat = float(rng.uniform(lat_lo, lat_hi)) if rng.random() < 0.7 else float(rng.normal(-1.4, 1.0))
        px, py, ph = road.point(s, lat)
        heading = float(rng.uniform(-math.pi, math.pi))
        speed = 0.0 if rng.random() < 0.35 else float(rng.uniform(0.6, 2.2))
        end = (float(px) + 30 * math.cos(heading), float(py) + 30 * math.sin(heading))
        peds.set_motion(i, Motion(start=(float(px), float(py)), end=end if speed else None, speed_mps=speed,
                                  accel_distance_m=0.0, heading_rad=heading,
                                  phase0_rad=float(rng.uniform(0, 2 * math.pi))))
        peds.set_scale(i, float(rng.uniform(0.9, 1.1)))
        a = random_appearance(rng)
        v.camera.upload_texture(peds.set_appearance(i, a))
    # props: parked cars in the parking strip, poles and signs on the sidewalks; some hidden
    park = road.edges["right_kerb"] + 1.0
    for j in range(len(tw.props)):
        if rng.random() < 0.4:
            tw.props.hide(j)
            continue
        kind = tw.props.specs[j].kind
        s = cam_s + float(rng.uniform(2.0, 60.0))
        lat = park if kind.endswith("car") else float(rng.choice([road.edges["right_kerb"] - 0.4,
                                                                   road.edges["left_kerb"] + 0.4]))
        px, py, ph = road.point(s, lat)
        tw.props.place(j, float(px), float(py), float(ph))
    # street lights under the lamps ahead of this frame's car; the sun at a random azimuth and elevation
    aim_street_lights(m, v.street, s_car, lights_on=lighting_preset(v.lighting).headlights)
    m.light_dir[v.sun] = lighting_variant(v.lighting, rng).sun_dir
    for gid in v.car_paint:
        m.geom_rgba[gid, :3] = random_car_rgb(rng)
    peds.update(0.0)


def generate_dataset(cfg: DatasetConfig, out: Path, progress: bool = True) -> dict:
    """Render ``cfg.n`` randomised frames with labels into ``out`` (atomically); returns the manifest."""
    variants: dict[tuple, _Variant] = {}
    n_val = cfg.n_val_images
    counts = {"train": 0, "val": 0, "yolo_boxes": 0, "empty_frames": 0}
    iterator = range(cfg.n)
    if progress:
        from tqdm import tqdm
        iterator = tqdm(iterator, desc="dataset", unit="img")
    with atomic_output_dir(out) as tmp:
        for split in ("train", "val"):
            for sub in ("images", "labels", "labels3d"):
                (tmp / sub / split).mkdir(parents=True)
        for k in iterator:
            rng = np.random.default_rng([cfg.seed, k])
            road_kind, radius = ROAD_VARIANTS[int(rng.integers(len(ROAD_VARIANTS)))]
            light = LIGHTINGS[int(rng.choice(len(LIGHTINGS), p=np.array(cfg.lighting_weights) / sum(cfg.lighting_weights)))]
            key = (road_kind, radius, light)
            if key not in variants:
                road = RoadSpec(kind=road_kind, radius_m=radius or 300.0, lead_in_m=40.0, length_m=320.0,
                                seed=len(variants))
                variants[key] = _Variant(road, light, cfg)
            v = variants[key]
            _randomise(v, rng, cfg)
            rgb = v.camera.render_rgb()
            labels = pedestrian_labels(v.camera, v.twin.pedestrians, 0.0)
            split = "val" if k >= cfg.n - n_val else "train"
            counts[split] += 1
            lines = []
            for lab in labels:
                box = lab["bbox_visible"]
                occl = lab.get("occlusion")
                lab["in_yolo"] = bool(box is not None and box[3] - box[1] >= MIN_BOX_HEIGHT_PX
                                      and (occl is None or occl < MAX_OCCLUSION))
                if lab["in_yolo"]:
                    xc = 0.5 * (box[0] + box[2]) / cfg.width_px
                    yc = 0.5 * (box[1] + box[3]) / cfg.height_px
                    lines.append(f"0 {xc:.6f} {yc:.6f} {(box[2] - box[0]) / cfg.width_px:.6f} "
                                 f"{(box[3] - box[1]) / cfg.height_px:.6f}")
            counts["yolo_boxes"] += len(lines)
            counts["empty_frames"] += not lines
            name = f"{k:06d}"
            cv2.imwrite(str(tmp / "images" / split / f"{name}.png"), rgb[:, :, ::-1])
            (tmp / "labels" / split / f"{name}.txt").write_text("".join(line + "\n" for line in lines))
            write_json(tmp / "labels3d" / split / f"{name}.json",
                       {"frame": k, "lighting": light, "road": {"kind": road_kind, "radius_m": radius},
                        "camera": v.camera.model_in_car().to_dict(), "objects": labels})
        manifest = {"n": cfg.n, "seed": cfg.seed, "val_fraction": cfg.val_fraction, "width_px": cfg.width_px,
                    "height_px": cfg.height_px, "range_m": list(cfg.range_m), **counts,
                    "variants_built": len(variants)}
        write_json(tmp / "manifest.json", manifest)
        # data.yaml last: a folder without it is not a finished dataset
        (tmp / "data.yaml").write_text("# written by twin dataset; paths relative to this file's folder\n"
                                       "path: .\ntrain: images/train\nval: images/val\nnames:\n  0: person\n")
    for v in variants.values():
        v.camera.close()
    return manifest
