"""``twin brake``: one pedestrian braking run."""
from __future__ import annotations

from pathlib import Path

import click

from twin.cli.options import (OneOf, brake_scenario, brake_scenario_options, camera_models, log_options, log_settings,
                              model_options, out_dir_option, refuse, refuse_models_unless)

PLOTS = ("summary.png", "distance.png", "speed.png", "brake.png")
CAMERA_FILES = ("video.mp4", "perception.csv", "timing.json")
LOG_FILES = ("run.mcap",)
CAMERA_LOOPS = {"auto": None, "sequential": False, "pipelined": True}
"""``--camera-loop`` modes: the run's ``pipelined`` argument (auto: pipelined when the process has ≥ 2 threads)."""


def written_files(out: Path, names) -> list[str]:
    """Those of ``names`` that exist in ``out`` (what a run actually wrote, in the given order)."""
    return [n for n in names if (Path(out) / n).is_file()]


@click.command("brake")
@brake_scenario_options
@model_options("With --perception camera: ")
@log_options()
@click.option("--camera-loop", type=OneOf(tuple(CAMERA_LOOPS), "a camera loop"), default="auto", show_default=True,
              help="With --perception camera: pipelined detects frame k on another core while frame k+1 is "
                   "rendered; sequential does one after the other; auto pipelines when the process has two "
                   "threads or more. The outputs are the same byte for byte; only the wall time differs.")
@out_dir_option("Output folder (replaced atomically when the run completes).", default="runs/brake")
def brake(out: Path, camera_loop: str = "auto", **options) -> None:
    """One pedestrian braking run; writes metrics.json, trace.csv and plots to --out."""
    if camera_loop != "auto" and options.get("perception") != "camera":
        refuse(f"--camera-loop {camera_loop}: applies to --perception camera only")
    cfg = brake_scenario(options)
    log = log_settings(options)
    refuse_models_unless(options, cfg.perception == "camera", "apply to --perception camera only")
    models = camera_models(options) if cfg.perception == "camera" else None
    from twin.scenarios.outputs import run_and_write
    metrics = run_and_write(cfg, out, plots=not options["no_plots"], video=not options["no_video"], models=models,
                            pipelined=CAMERA_LOOPS[camera_loop], **({"log": log} if log.active else {}))
    click.echo(f"final gap {metrics['final_gap_m']:.3f} m (stop distance {cfg.stop_distance_m:g} m), "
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
    names = written_files(out, ("metrics.json", "trace.csv", *PLOTS, *CAMERA_FILES, *LOG_FILES))
    click.echo(f"outputs in {out}/: {', '.join(names)}")
