"""``twin bench …``: speed benchmarks, each against a raw baseline measured in the same run."""
from __future__ import annotations

from pathlib import Path

import click

from twin.cli.options import (Bounded, OneOf, bus_options, camera_models, imgsz_option, model_choice, model_options,
                              out_file_option)

CAN_TARGET_MS = 20.0
"""The DBW command period, ms (50 Hz)."""


@click.group("bench")
def bench() -> None:
    """Speed benchmarks, each against a raw baseline measured in the same run."""


def _write(out: Path, result: dict) -> None:
    from twin.artifacts import write_json_atomic
    write_json_atomic(out, result)


def _weights_error():
    from perception.errors import WeightsError
    return WeightsError


@bench.command("physics")
@out_file_option()
@click.option("--runs", type=Bounded(1, 100, integer=True), default=7, show_default=True,
              help="Timed repetitions of the paper scenario.")
def physics(out: Path, runs: int) -> None:
    """Real-time factor of the paper scenario and its overhead over a raw mj_step loop."""
    from twin.bench.physics import bench_physics
    result = bench_physics(runs=runs)
    _write(out, result)
    click.echo(f"real-time factor {result['real_time_factor']:.1f} (target ≥ {result['targets']['real_time_factor']}), "
               f"overhead ratio {result['overhead_ratio']:.2f} (target ≤ {result['targets']['overhead_ratio']}); "
               f"written {out}")


@bench.command("render")
@out_file_option()
@click.option("--frames", type=Bounded(1, 10_000, integer=True), default=60, show_default=True,
              help="Frames per timed repetition.")
@click.option("--repeats", type=Bounded(1, 100, integer=True), default=3, show_default=True,
              help="Timed repetitions (ours and raw alternate).")
def render(out: Path, frames: int, repeats: int) -> None:
    """Camera frames per second at 640×360, full scene, against a raw mujoco.Renderer loop."""
    from twin.bench.render import bench_render
    result = bench_render(frames=frames, repeats=repeats)
    _write(out, result)
    click.echo(f"{result['fps']:.1f} fps (target ≥ {result['targets']['fps']}), overhead ratio "
               f"{result['overhead_ratio']:.2f} (target ≤ {result['targets']['overhead_ratio']}), GPU: "
               f"{result['gpu'] or 'none'}; written {out}")


@bench.command("skin")
@out_file_option()
@click.option("--frames", type=Bounded(1, 10_000, integer=True), default=40, show_default=True,
              help="Frames per timed repetition.")
@click.option("--repeats", type=Bounded(1, 100, integer=True), default=3, show_default=True,
              help="Timed repetitions (the methods alternate).")
def skin(out: Path, frames: int, repeats: int) -> None:
    """Pedestrian mesh deformation: MuJoCo <skin> against a per-frame vertex update, 3 pedestrians."""
    from twin.bench.skin import bench_skin
    result = bench_skin(frames=frames, repeats=repeats)
    _write(out, result)
    f = result["fps"]
    click.echo(f"skin {f['skin']:.1f} fps, vertex update {f['vertex_update']:.1f} fps, no pedestrians "
               f"{f['no_pedestrians']:.1f} fps (640×360, 3 pedestrians); written {out}")


@bench.command("perception")
@out_file_option()
@click.option("--frames", type=Bounded(5, 10_000, integer=True), default=40, show_default=True,
              help="Frames timed (paper static scene, rendered before timing).")
@imgsz_option("Detector input size of an ultralytics .pt, px (multiple of 32; default 416).")
@model_options()
@click.option("--coco-ssdlite", "coco_ssdlite", is_flag=True, default=False,
              help="Also time the sliced COCO SSDLite (coco_ssdlite block) against the whole-frame SSDLite.")
def perception(out: Path, frames: int, imgsz: int | None, coco_ssdlite: bool, **model_opts) -> None:
    """Per-frame latency of detector, 3D box and tracker; ONNX backend vs ultralytics predict (ultralytics-family
    detectors)."""
    from twin.bench.perception import bench_perception
    camera_models(model_opts)         # a bad weights file is refused before any frame is rendered
    try:
        result = bench_perception(frames=frames, imgsz=imgsz, models=model_choice(model_opts),
                                  coco_ssdlite=coco_ssdlite)
    except _weights_error() as err:
        raise click.ClickException(str(err)) from None
    _write(out, result)
    m = result["median_ms"]
    backends = (f"; ONNX {result['onnx_detect_ms']:.1f} ms vs ultralytics predict "
                f"{result['baseline_ultralytics_predict_ms']:.1f} ms" if result["onnx_detect_ms"] is not None else "")
    if result.get("baseline_onnx_session_ms") is not None:
        backends = (f"; raw ONNX session {result['baseline_onnx_session_ms']:.1f} ms (pipeline "
                    f"{result['pipeline_over_onnx_session_ratio']:.2f}× it)")
    click.echo(f"per frame (median): detector {m['detector_ms']:.1f} ms, 3D {m['box3d_ms']:.1f} ms, ranging "
               f"{m['ranging_ms']:.2f} ms, tracker {m['tracker_ms']:.2f} ms, total {m['total_ms']:.1f} ms "
               f"(target ≤ {result['targets']['total_ms']:.0f}){backends}; written {out}")
    if coco_ssdlite:
        c = result["coco_ssdlite"]
        click.echo(f"coco-ssdlite (sliced, {c['passes']} passes): {c['sliced_detect_ms']:.1f} ms vs whole frame "
                   f"{c['whole_frame_detect_ms']:.1f} ms; pipeline total {c['pipeline_median_ms']['total_ms']:.1f} ms")


@bench.command("loop")
@out_file_option()
@click.option("--camera-hz", "rates", type=Bounded(1, 60, "Hz"), multiple=True,
              help="Camera rate(s) to run (repeat the option). Default: 10 and 15 Hz.")
@model_options()
def loop(out: Path, rates: tuple, **model_opts) -> None:
    """Real-time factor of the camera-in-the-loop paper run, with a per-stage time breakdown."""
    from twin.bench.loop import bench_loop
    camera_models(model_opts)         # a bad weights file is refused before the runs
    try:
        result = bench_loop(tuple(dict.fromkeys(rates)) or (10.0, 15.0), models=model_choice(model_opts))
    except _weights_error() as err:
        raise click.ClickException(str(err)) from None
    _write(out, result)
    tg = result["targets"]
    for k, v in result["runs"].items():
        p = result["pipelined"][k]
        click.echo(f"{k} Hz: real-time factor sequential {v['real_time_factor']:.2f}, pipelined "
                   f"{p['real_time_factor']:.2f} ({result['pipelined_over_sequential'][k]:.2f}×); identical outputs "
                   f"{result['identical_outputs'][k]}")
    click.echo(f"targets: sequential ≥ {tg['real_time_factor_10hz_cpu']} at 10 Hz, pipelined ≥ "
               f"{tg['pipelined_real_time_factor_15hz_cpu']} at 15 Hz (CPU): met {result['meets_targets']}; "
               f"truth-ranging baseline {result['baseline_truth_ranging']['real_time_factor']:.1f}; written {out}")


@bench.command("can")
@out_file_option()
@click.option("--duration", type=Bounded(0.1, 600, "s"), default=10.0, show_default=True,
              help="Length of each timed loop (baseline, then CAN), s.")
@bus_options(interface="virtual", channel="twin-bench-can", log=False)
def can(out: Path, duration: float, can_interface: str, can_channel: str, bitrate: int) -> None:
    """50 Hz DBW command period and jitter over --duration, against the bare scheduler loop."""
    from controllers.dbw.errors import BusOpenError
    from twin.bench.can import bench_can
    try:
        result = bench_can(duration, interface=can_interface, channel=can_channel, bitrate=int(bitrate))
    except BusOpenError as err:
        raise click.ClickException(" ".join(str(err).split())) from None
    _write(out, result)
    click.echo(f"mean period {result['mean_period_ms']:.3f} ms (target {CAN_TARGET_MS} ms), p99 |deviation| "
               f"{result['p99_deviation_ms']:.3f} ms (target ≤ {result['targets']['p99_deviation_ms']} ms; "
               f"baseline {result['baseline']['p99_deviation_ms']:.3f} ms); {_latency_text(result)}; written {out}")


def _latency_text(result: dict) -> str:
    """The capture-to-command figures of ``twin bench can`` (its ``capture_to_command_ms`` block) as a phrase."""
    lat = result.get("capture_to_command_ms") or {}
    if not lat.get("count"):
        return f"capture → command: no frame led to a command ({lat.get('frames', 0)} frames)"
    return (f"capture → command median {lat['median']:.1f} ms, p99 {lat['p99']:.1f} ms ({lat['count']} of "
            f"{lat['frames']} frames; stand-ins, no inference)")


@bench.command("sweep")
@out_file_option()
@click.option("--perception", type=OneOf(("noisy", "camera"), "a sweep kind"), default="noisy", show_default=True,
              help="noisy: the physics-only sweep; camera: camera runs (CPNA 20 km/h by day, one seed a job) and "
                   "then the physics-only sweep, each with 1 and 2 workers and on Ray, all judged in one report.")
@click.option("--runs", type=Bounded(2, 256, integer=True), default=8, show_default=True,
              help="Jobs of the physics-only sweep (test speeds from 5 to 12 m/s).")
@click.option("--repeats", type=Bounded(1, 1000, integer=True), default=40, show_default=True,
              help="Braking runs per job (noisy perception, one seed each).")
@click.option("--camera-runs", type=Bounded(2, 64, integer=True), default=4, show_default=True,
              help="With --perception camera: jobs of the camera sweep (seeds 0 … N − 1).")
@click.option("--no-ray", is_flag=True, help="Skip the Ray legs.")
def sweep(out: Path, perception: str, runs: int, repeats: int, camera_runs: int, no_ray: bool) -> None:
    """A sweep with 1 and 2 local workers and on Ray: speed-up, runs per minute, Ray's overhead."""
    from twin.bench.sweep import bench_sweep
    result = {}
    if perception == "camera":
        result["camera"] = bench_sweep(runs=camera_runs, ray=not no_ray, perception="camera")
        _sweep_lines("camera", result["camera"], no_ray)
    result["physics"] = bench_sweep(runs=runs, repeats=repeats, ray=not no_ray)
    _sweep_lines("physics", result["physics"], no_ray)
    if perception != "camera":
        result = result["physics"]          # the report of a physics-only bench, as before
    else:
        result["meets_targets"] = bool(result["camera"]["meets_targets"] and result["physics"]["meets_targets"])
    _write(out, result)
    click.echo(f"targets met: {result['meets_targets']}; written {out}")


def _sweep_lines(kind: str, r: dict, no_ray: bool) -> None:
    """One line per leg of a sweep bench, then its summary."""
    for name, leg in r["legs"].items():
        click.echo(f"{kind} {name}: {leg['wall_s']:.1f} s, {leg['runs_per_min']:.2f} runs/min, {leg['ok']} ok, "
                   f"{leg['errors']} errors, {leg['threads_per_run']} thread(s) a run, load {leg['load_avg_1min']:.2f}")
    ray_text = "" if no_ray else (f", Ray {r['ray_overhead_ratio']:.2f}× the local pool's time "
                                  f"(+{r['ray_startup_s']:.1f} s cluster start)")
    scaling = r.get("scaling_2_workers_one_thread")
    scaling_text = "" if scaling is None else f" ({scaling:.2f} against one worker held to one thread)"
    click.echo(f"{kind}: speed-up {r['speedup_2_workers']:.2f} with 2 workers{scaling_text} (target ≥ "
               f"{r['targets']['speedup_2_workers']}){ray_text}; identical tables: {r['identical_tables']}")