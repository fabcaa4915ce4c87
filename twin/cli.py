"""The ``twin`` command line: a thin layer over the Python API (``twin.scenarios``, ``twin.bench.physics``)."""
from __future__ import annotations

import sys
from pathlib import Path

import click
from pydantic import ValidationError

from twin.cli_types import Bounded

_OPTION_OF_FIELD = {
    "speed_mps": "--speed", "pedestrian_distance_m": "--pedestrian-distance", "stop_distance_m": "--stop-distance",
    "perception": "--perception", "seed": "--seed", "kp": "--kp", "kd": "--kd", "k": "--k",
    "surface": "--surface", "derivative": "--derivative", "max_time_s": "--max-time", "timestep_s": "--timestep",
    "camera_hz": "--camera-hz", "latency": "--latency", "fixed_latency_s": "--fixed-latency",
    "lateral": "--lateral", "road": "--road", "radius_m": "--radius",
}


def _usage_from_validation(err: ValidationError, option_of_field: dict | None = None) -> click.UsageError:
    """A UsageError naming the option of each invalid field (``option_of_field``: field → option)."""
    options = _OPTION_OF_FIELD if option_of_field is None else option_of_field
    msgs = []
    for e in err.errors():
        field = ".".join(str(x) for x in e["loc"]) or "configuration"
        msgs.append(f"{options.get(field, field)}: {e['msg']}")
    return click.UsageError("; ".join(msgs))


def brake_scenario_from_options(o: dict):
    """The :class:`~twin.scenarios.braking.BrakeScenario` of ``twin brake``'s options (by parameter name);
    shared with ``twin hil --mode mirror``. Invalid values raise a UsageError naming the option."""
    from twin.scenarios.braking import BrakeScenario
    try:
        return BrakeScenario(
            speed_mps=o["speed"], pedestrian_distance_m=o["pedestrian_distance"], stop_distance_m=o["stop_distance"],
            perception=o["perception"], seed=o["seed"], kp=o["kp"], kd=o["kd"], k=o["k_gain"],
            pedestrian_in_path=o["pedestrian_in_path"], ideal=o["ideal"], surface=o["surface"],
            derivative=o["derivative"], max_time_s=o["max_time"], camera_hz=o["camera_hz"], latency=o["latency"],
            fixed_latency_s=o["fixed_latency"], tracker=not o["no_tracker"], lateral=o["lateral"], road=o["road"],
            radius_m=o["radius"])
    except ValidationError as err:
        raise _usage_from_validation(err) from None


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 110})
@click.version_option(package_name="mkz-twin")
def main() -> None:
    """MuJoCo digital twin of a 2017 Lincoln MKZ Hybrid with Dataspeed drive-by-wire.

    Every distance is in metres, speed in m/s, time in seconds, torque in N·m.
    """


@main.command("brake")
@click.option("--speed", type=Bounded(0, 40, "m/s", lo_open=True), default=8.13, show_default=True,
              help="Test speed held by the driver until the controller brakes, m/s.")
@click.option("--pedestrian-distance", type=Bounded(0, 200, "m", lo_open=True), default=30.0, show_default=True,
              help="Distance at the start from the roof-rack sensor mount to the pedestrian, along the road, m.")
@click.option("--stop-distance", type=Bounded(0, 50, "m"), default=5.0, show_default=True,
              help="Safety distance the controller stops short of the pedestrian, m (< --pedestrian-distance).")
@click.option("--perception", type=click.Choice(["truth", "noisy", "camera"]), default="truth", show_default=True,
              help="Range source: exact; noisy 15 Hz camera-like ranging (std 0.10 m + 3 % of range, "
                   "5 % dropouts, 0.10 s latency); or camera: rendered frames through the YOLOv5 detector, "
                   "3D box, range fusion and tracker.")
@click.option("--seed", type=Bounded(0, 2**32 - 1, integer=True), default=0, show_default=True,
              help="Seed of every random draw (noisy perception).")
@click.option("--kp", type=Bounded(0, 10, "1/s", lo_open=True), default=0.8, show_default=True,
              help="Outer-loop proportional gain Kp, 1/s.")
@click.option("--kd", type=Bounded(0, 10), default=0.1, show_default=True, help="Outer-loop derivative gain Kd.")
@click.option("--k", "k_gain", type=Bounded(0, 1e6, "N·s/m", lo_open=True), default=10_000.0, show_default=True,
              help="Inner-loop gain K, N per m/s of speed error.")
@click.option("--pedestrian-in-path", is_flag=True,
              help="Pedestrian stands on the car's centre line (collision possible) instead of in line "
                   "with the sensor mount, clear of the car (the paper's set-up).")
@click.option("--ideal", is_flag=True,
              help="No drag, rolling resistance, creep, brake lag or dead time; brake torque exactly as "
                   "commanded (for the analytic cross-check).")
@click.option("--surface", type=click.Choice(["dry", "wet", "snow", "ice"]), default="dry", show_default=True,
              help="Road surface friction preset.")
@click.option("--derivative", type=click.Choice(["ego_speed", "distance_rate"]), default="ego_speed",
              show_default=True, help="Source of the outer loop's de/dt: ego speed or filtered range rate.")
@click.option("--max-time", type=Bounded(0, 600, "s", lo_open=True), default=60.0, show_default=True,
              help="Longest simulated time, s.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("runs/brake"),
              show_default=True, help="Output folder (replaced atomically when the run completes).")
@click.option("--no-plots", is_flag=True, help="Skip the PNG plots.")
@click.option("--camera-hz", type=Bounded(1, 60, "Hz"), default=15.0, show_default=True,
              help="Camera frame rate with --perception camera, Hz.")
@click.option("--latency", type=click.Choice(["fixed", "measured"]), default="fixed", show_default=True,
              help="Camera latency model: fixed (--fixed-latency, deterministic) or measured (wall-clock time "
                   "of each perception step).")
@click.option("--fixed-latency", type=Bounded(0, 1, "s"), default=0.10, show_default=True,
              help="Capture + inference latency of the fixed model, s.")
@click.option("--no-tracker", is_flag=True, help="Feed raw per-frame camera ranges to the controller.")
@click.option("--no-video", is_flag=True, help="Skip video.mp4 of a camera run.")
@click.option("--lateral", type=click.Choice(["none", "keep"]), default="none", show_default=True,
              help="Lateral control: none (wheel straight) or keep (the nested lateral controller holds the lane "
                   "centre from exact lane measurements; --perception truth or noisy).")
@click.option("--road", type=click.Choice(["straight", "curved"]), default="straight", show_default=True,
              help="Road shape; curved needs --lateral keep. Distances then run along the road.")
@click.option("--radius", type=Bounded(-5000, 5000, "m"), default=150.0, show_default=True,
              help="Curve radius with --road curved, m (|R| ≥ 20; > 0 turns left). The curve starts 10 m ahead.")
def brake_cmd(speed, pedestrian_distance, stop_distance, perception, seed, kp, kd, k_gain, pedestrian_in_path,
              ideal, surface, derivative, max_time, out, no_plots, camera_hz, latency, fixed_latency, no_tracker,
              no_video, lateral, road, radius) -> None:
    """One pedestrian braking run; writes metrics.json, trace.csv and plots to --out."""
    if stop_distance >= pedestrian_distance:
        raise click.BadParameter(
            f"{stop_distance:g} m must be less than --pedestrian-distance ({pedestrian_distance:g} m); "
            f"allowed range 0 ≤ x < {pedestrian_distance:g} m", param_hint="'--stop-distance'")
    cfg = brake_scenario_from_options(dict(
        speed=speed, pedestrian_distance=pedestrian_distance, stop_distance=stop_distance, perception=perception,
        seed=seed, kp=kp, kd=kd, k_gain=k_gain, pedestrian_in_path=pedestrian_in_path, ideal=ideal, surface=surface,
        derivative=derivative, max_time=max_time, camera_hz=camera_hz, latency=latency, fixed_latency=fixed_latency,
        no_tracker=no_tracker, lateral=lateral, road=road, radius=radius))
    if perception != "camera" and (no_tracker or no_video or latency != "fixed"):
        raise click.UsageError("--no-tracker, --no-video and --latency apply to --perception camera only")
    from twin.scenarios.outputs import run_and_write
    models = None
    if perception == "camera":
        from perception.errors import WeightsError
        from twin.sensors.perception import make_box3d, make_detector
        try:
            models = (make_detector(), make_box3d())
        except WeightsError as err:
            raise click.ClickException(str(err)) from None
    metrics = run_and_write(cfg, out, plots=not no_plots, video=not no_video, models=models)
    click.echo(f"final gap {metrics['final_gap_m']:.3f} m (stop distance {stop_distance:g} m), "
               f"collision {metrics['collision']}, peak decel {metrics['peak_decel_mps2']:.2f} m/s², "
               f"real-time factor {metrics['real_time_factor']:.1f}")
    if "perception" in metrics:
        p = metrics["perception"]
        dr = p["detection_rate"]
        click.echo(f"camera: {p['frames']} frames, detection rate {dr if dr is None else round(dr, 3)}, "
                   f"brake reversals {metrics['brake_reversals']}, tracker {p['tracker']}")
    if "lateral" in metrics:
        lat = metrics["lateral"]
        click.echo(f"lane keeping: RMS lateral error {lat['rms_lateral_error_m']:.3f} m, max "
                   f"{lat['max_lateral_error_m']:.3f} m")
    click.echo(f"outputs in {out}/: metrics.json, trace.csv" + ("" if no_plots else
               ", summary.png, distance.png, speed.png, brake.png")
               + (", video.mp4, perception.csv, timing.json" if perception == "camera" else ""))


def _camera_options(f):
    for decorator in reversed((
        click.option("--width", type=Bounded(16, 4096, "px", integer=True), default=640, show_default=True,
                     help="Render width, px."),
        click.option("--height", type=Bounded(16, 4096, "px", integer=True), default=360, show_default=True,
                     help="Render height, px."),
        click.option("--camera-lateral", type=Bounded(-2.5, 2.5, "m"), default=None,
                     help="Camera lateral offset in the car, m (negative: passenger side) [default: -1.40]."),
        click.option("--camera-height", type=Bounded(0.3, 3.0, "m"), default=None,
                     help="Camera height above the ground, m [default: 1.556]."),
        click.option("--camera-pitch", type=Bounded(-0.5, 0.5, "rad"), default=None,
                     help="Camera pitch, rad, positive looks down [default: 0]."),
    )):
        f = decorator(f)
    return f


def _rig(width, height, camera_lateral, camera_height, camera_pitch):
    from twin.scene.compose import CameraRig
    changes = {"width_px": width, "height_px": height, "lateral_m": camera_lateral, "height_m": camera_height,
               "pitch_rad": camera_pitch}
    try:
        return CameraRig(**{k: v for k, v in changes.items() if v is not None})
    except ValueError as err:
        raise click.UsageError(str(err)) from None


@main.command("render")
@click.option("--scene", "scene_name", type=click.Choice(["paper_static", "crossing", "occluded_child", "curve"]),
              required=True, help="Scripted scene to simulate and render.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Output folder: frames/, labels/ (one JSON per frame), camera.json, scene.json, video.mp4.")
@click.option("--duration", type=Bounded(0, 120, "s", lo_open=True), default=None,
              help="Simulated time to render, s [default: the scene's own].")
@click.option("--fps", type=Bounded(1, 60, "Hz"), default=15.0, show_default=True, help="Camera frame rate, Hz.")
@click.option("--lighting", type=click.Choice(["day", "dusk", "night"]), default="day", show_default=True,
              help="Lighting preset (dusk and night switch the low beams on).")
@click.option("--radius", type=Bounded(20, 5000, "m"), default=150.0, show_default=True,
              help="Curve radius of the 'curve' scene, m.")
@click.option("--seed", type=Bounded(0, 2**32 - 1, integer=True), default=0, show_default=True,
              help="Seed of the appearance draws.")
@_camera_options
@click.option("--no-video", is_flag=True, help="Skip video.mp4.")
def render_cmd(scene_name, out, duration, fps, lighting, radius, seed, width, height, camera_lateral, camera_height,
               camera_pitch, no_video) -> None:
    """Render a scripted scene from the roof-rack camera, with exact labels per frame."""
    from twin.scenarios.render_scenes import SceneOptions, render_script
    rig = _rig(width, height, camera_lateral, camera_height, camera_pitch)
    options = SceneOptions(duration_s=duration, fps=fps, lighting=lighting, radius_m=radius, seed=seed, camera=rig)
    summary = render_script(scene_name, options, out, video=not no_video, progress=True)
    click.echo(f"{summary['frames']} frames, {summary['visible_pedestrian_labels']} visible pedestrian labels; "
               f"outputs in {out}/")


@main.command("dataset")
@click.option("--n", "n_images", type=Bounded(1, 1_000_000, integer=True), required=True,
              help="Number of images.")
@click.option("--seed", type=Bounded(0, 2**32 - 1, integer=True), default=0, show_default=True,
              help="Seed: the same seed gives the same files.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Output folder (YOLO layout; data.yaml is written last).")
@click.option("--val-fraction", type=Bounded(0, 1, hi_open=True), default=0.1, show_default=True,
              help="Share of images in the val split (the last ones).")
@click.option("--width", type=Bounded(16, 4096, "px", integer=True), default=640, show_default=True,
              help="Render width, px.")
@click.option("--height", type=Bounded(16, 4096, "px", integer=True), default=360, show_default=True,
              help="Render height, px.")
def dataset_cmd(n_images, seed, out, val_fraction, width, height) -> None:
    """Domain-randomised pedestrian dataset: YOLO images/labels, 3D labels, data.yaml."""
    from twin.scenarios.dataset import DatasetConfig, generate_dataset
    try:
        cfg = DatasetConfig(n=n_images, seed=seed, val_fraction=val_fraction, width_px=width, height_px=height)
    except ValueError as err:
        raise click.UsageError(str(err)) from None
    manifest = generate_dataset(cfg, out, progress=True)
    click.echo(f"{manifest['train']} train + {manifest['val']} val images, {manifest['yolo_boxes']} person boxes, "
               f"{manifest['empty_frames']} images without a box; written {out}/")


@main.group("bench")
def bench_group() -> None:
    """Speed benchmarks, each against a raw baseline measured in the same run."""


@bench_group.command("physics")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="JSON file to write.")
@click.option("--runs", type=Bounded(1, 100, integer=True), default=7, show_default=True,
              help="Timed repetitions of the paper scenario.")
def bench_physics_cmd(out, runs) -> None:
    """Real-time factor of the paper scenario and its overhead over a raw mj_step loop."""
    from twin.artifacts import write_json_atomic
    from twin.bench.physics import bench_physics
    result = bench_physics(runs=runs)
    write_json_atomic(out, result)
    click.echo(f"real-time factor {result['real_time_factor']:.1f} (target ≥ {result['targets']['real_time_factor']}), "
               f"overhead ratio {result['overhead_ratio']:.2f} (target ≤ {result['targets']['overhead_ratio']}); "
               f"written {out}")


@bench_group.command("render")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="JSON file to write.")
@click.option("--frames", type=Bounded(1, 10_000, integer=True), default=60, show_default=True,
              help="Frames per timed repetition.")
@click.option("--repeats", type=Bounded(1, 100, integer=True), default=3, show_default=True,
              help="Timed repetitions (ours and raw alternate).")
def bench_render_cmd(out, frames, repeats) -> None:
    """Camera frames per second at 640×360, full scene, against a raw mujoco.Renderer loop."""
    from twin.artifacts import write_json_atomic
    from twin.bench.render import bench_render
    result = bench_render(frames=frames, repeats=repeats)
    write_json_atomic(out, result)
    click.echo(f"{result['fps']:.1f} fps (target ≥ {result['targets']['fps']}), overhead ratio "
               f"{result['overhead_ratio']:.2f} (target ≤ {result['targets']['overhead_ratio']}), GPU: "
               f"{result['gpu'] or 'none'}; written {out}")


@bench_group.command("skin")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="JSON file to write.")
@click.option("--frames", type=Bounded(1, 10_000, integer=True), default=40, show_default=True,
              help="Frames per timed repetition.")
@click.option("--repeats", type=Bounded(1, 100, integer=True), default=3, show_default=True,
              help="Timed repetitions (the methods alternate).")
def bench_skin_cmd(out, frames, repeats) -> None:
    """Pedestrian mesh deformation: MuJoCo <skin> against a per-frame vertex update, 3 pedestrians."""
    from twin.artifacts import write_json_atomic
    from twin.bench.skin import bench_skin
    result = bench_skin(frames=frames, repeats=repeats)
    write_json_atomic(out, result)
    f = result["fps"]
    click.echo(f"skin {f['skin']:.1f} fps, vertex update {f['vertex_update']:.1f} fps, no pedestrians "
               f"{f['no_pedestrians']:.1f} fps (640×360, 3 pedestrians); written {out}")


from twin import cli_hil, cli_lanes, cli_lateral, cli_perception  # noqa: E402

for _module in (cli_perception, cli_lateral, cli_lanes, cli_hil):
    _module.register(main, bench_group)

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
