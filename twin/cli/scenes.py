"""``twin render`` (scripted camera scenes) and ``twin dataset`` (domain-randomised training images)."""
from __future__ import annotations

import math
from pathlib import Path

import click

from twin.cli.options import (Bounded, LIGHTINGS, RIG_FIELDS, camera_rig, camera_rig_options, check_video_size,
                              config_errors, out_dir_option, refuse, seed_option, size_options)

SCENE_NAMES = ("paper_static", "crossing", "occluded_child", "curve")
"""Scripted scenes (``twin.scenarios.render_scenes.SCENES``)."""


@click.command("render")
@click.option("--scene", "scene_name", type=click.Choice(SCENE_NAMES), required=True,
              help="Scripted scene to simulate and render.")
@out_dir_option("Output folder: frames/, labels/ (one JSON per frame), camera.json, scene.json, video.mp4.",
                required=True)
@click.option("--duration", type=Bounded(0, 120, "s", lo_open=True), default=None,
              help="Simulated time to render, s (at least one frame: ≥ 1/--fps) [default: the scene's own].")
@click.option("--fps", type=Bounded(1, 60, "Hz"), default=15.0, show_default=True, help="Camera frame rate, Hz.")
@click.option("--lighting", type=click.Choice(LIGHTINGS), default="day", show_default=True,
              help="Lighting preset (dusk and night switch the low beams on).")
@click.option("--radius", type=Bounded(20, 5000, "m"), default=150.0, show_default=True,
              help="Curve radius of the 'curve' scene, m.")
@seed_option("Seed of the appearance draws.")
@camera_rig_options
@click.option("--no-video", is_flag=True, help="Skip video.mp4.")
def render(scene_name, out, duration, fps, lighting, radius, seed, width, height, camera_lateral, camera_height,
           camera_pitch, no_video) -> None:
    """Render a scripted scene from the roof-rack camera, with exact labels per frame."""
    if duration is not None and math.floor(duration * fps + 1e-9) < 1:
        refuse(f"--duration {duration:g} s at --fps {fps:g} Hz is shorter than one frame; allowed --duration ≥ "
               f"1/--fps = {1.0 / fps:.4g} s")
    if not no_video:
        check_video_size(width, height)
    from twin.scenarios.render_scenes import SceneOptions, render_script
    rig = camera_rig(width, height, camera_lateral, camera_height, camera_pitch)
    with config_errors({"duration_s": "--duration", "fps": "--fps", "lighting": "--lighting", "radius_m": "--radius",
                        "seed": "--seed", **RIG_FIELDS}):
        options = SceneOptions(duration_s=duration, fps=fps, lighting=lighting, radius_m=radius, seed=seed, camera=rig)
    summary = render_script(scene_name, options, out, video=not no_video, progress=True)
    click.echo(f"{summary['frames']} frames, {summary['visible_pedestrian_labels']} visible pedestrian labels; "
               f"outputs in {out}/")


@click.command("dataset")
@click.option("--n", "n_images", type=Bounded(1, 1_000_000, integer=True), required=True,
              help="Number of images (at least one in each split).")
@seed_option("Seed: the same seed gives the same files.")
@out_dir_option("Output folder (YOLO layout; data.yaml is written last).", required=True)
@click.option("--val-fraction", type=Bounded(0, 1, lo_open=True, hi_open=True), default=0.1, show_default=True,
              help="Share of images in the val split (the last ones); both splits get at least one image.")
@size_options()
def dataset(n_images: int, seed: int, out: Path, val_fraction: float, width: int, height: int) -> None:
    """Domain-randomised pedestrian dataset: YOLO images/labels, 3D labels, data.yaml."""
    from twin.scenarios.dataset import DatasetConfig, generate_dataset
    with config_errors({"n": "--n", "seed": "--seed", "val_fraction": "--val-fraction", **RIG_FIELDS}):
        cfg = DatasetConfig(n=n_images, seed=seed, val_fraction=val_fraction, width_px=width, height_px=height)
    if cfg.n_val_images < 1 or cfg.n_train_images < 1:
        refuse(f"--n {n_images} with --val-fraction {val_fraction:g} gives {cfg.n_train_images} train and "
               f"{cfg.n_val_images} val images; a dataset needs at least one image in each split: allowed "
               f"1 ≤ round(--n × --val-fraction) ≤ --n − 1")
    manifest = generate_dataset(cfg, out, progress=True)
    click.echo(f"{manifest['train']} train + {manifest['val']} val images, {manifest['yolo_boxes']} person boxes, "
               f"{manifest['empty_frames']} images without a box; written {out}/")
