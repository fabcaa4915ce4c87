"""``twin`` lateral-control commands: lane, lateral-analysis."""
from __future__ import annotations

from pathlib import Path

import click

from twin.cli.options import (Bounded, Magnitude, check_curve_fits, config_errors, lateral_controller_option,
                              log_options, log_settings, out_dir_option, refuse, seed_option)

LANE_FIELDS = {
    "maneuver": "--maneuver", "road": "--road", "radius_m": "--radius", "speed_mps": "--speed",
    "perception": "--perception", "duration_s": "--duration", "seed": "--seed", "step_m": "--step",
    "step_time_s": "--step-time", "initial_offset_m": "--initial-offset", "kp": "--kp", "kd": "--kd", "k_r": "--kr",
    "schedule": "--no-schedule", "max_lateral_accel_mps2": "--max-lateral-accel", "camera_hz": "--camera-hz",
    "latency_s": "--latency", "lateral_controller": "--lateral-controller",
}
"""LaneScenario (and LateralConfig) field → option."""


def _gain_options(f):
    for decorator in reversed((
        click.option("--kp", type=Bounded(0, 10, "(rad/s)/m"), default=0.13, show_default=True,
                     help="Outer P gain on the lateral error at the reference speed 15 m/s, (rad/s)/m."),
        click.option("--kd", type=Bounded(0, 10, "(rad/s)/(m/s)"), default=0.16, show_default=True,
                     help="Outer D gain on the lateral-error rate at 15 m/s, (rad/s)/(m/s)."),
        click.option("--kr", "k_r", type=Bounded(0, 10, "rad/(rad/s)"), default=0.10, show_default=True,
                     help="Inner gain on the yaw-rate error, rad of road-wheel angle per rad/s."),
        click.option("--no-schedule", is_flag=True, help="Fixed outer gains instead of gains scaled by 15 m/s / v."),
    )):
        f = decorator(f)
    return f


@click.command("lane")
@click.option("--maneuver", type=click.Choice(["step", "double-lane-change", "keep"]), default="keep",
              show_default=True,
              help="step: a lane-change step of --step m at --step-time; double-lane-change: an ISO 3888-1-"
                   "style course; keep: hold the lane centre for --duration s.")
@click.option("--road", type=click.Choice(["straight", "curved"]), default="straight", show_default=True,
              help="Road shape (curved: --maneuver keep only).")
@click.option("--radius", type=Magnitude(20, 5000, "m"), default=300.0, show_default=True,
              help="Curve radius, m (20 ≤ |R| ≤ 5000; > 0 turns left, < 0 right).")
@click.option("--speed", type=Bounded(2, 40, "m/s"), default=15.0, show_default=True, help="Speed held, m/s.")
@click.option("--perception", type=click.Choice(["truth", "camera"]), default="truth", show_default=True,
              help="Lateral measurement: exact, or the roof camera's OpenCV lane detector + Kalman filter "
                   "(--maneuver keep only).")
@click.option("--duration", type=Bounded(0, 600, "s", lo_open=True), default=None,
              help="Simulated time, s [default: step 12, keep 60, double-lane-change until past the course].")
@seed_option("Seed of every random draw (camera noise, asphalt texture).")
@click.option("--step", "step_m", type=Bounded(-5, 5, "m"), default=3.5, show_default=True,
              help="Lane-change step, m (> 0 to the left).")
@click.option("--step-time", type=Bounded(0, 60, "s"), default=1.0, show_default=True, help="Time of the step, s.")
@click.option("--initial-offset", type=Bounded(-1, 1, "m"), default=0.0, show_default=True,
              help="Start offset from the lane centre, m (> 0 left).")
@_gain_options
@click.option("--max-lateral-accel", type=Bounded(0, 12, "m/s²", lo_open=True), default=None,
              help="Limit of the yaw-rate reference, m/s² [default: 4, double lane change 8].")
@click.option("--camera-hz", type=Bounded(1, 60, "Hz"), default=15.0, show_default=True,
              help="Lane camera frame rate, Hz.")
@click.option("--latency", type=Bounded(0, 1, "s"), default=0.10, show_default=True,
              help="Lane camera latency (capture + processing), s.")
@out_dir_option("Output folder (replaced atomically when the run completes).", default="runs/lane")
@click.option("--no-plots", is_flag=True, help="Skip the PNG plots.")
@click.option("--no-video", is_flag=True, help="Skip video.mp4 (roof camera, 10 Hz).")
@lateral_controller_option
@log_options()
def lane(maneuver, road, radius, speed, perception, duration, seed, step_m, step_time, initial_offset, kp, kd, k_r,
         no_schedule, max_lateral_accel, camera_hz, latency, out, no_plots, no_video, lateral_controller=None,
         **log_opts) -> None:
    """One lateral-control run; writes metrics.json, trace.csv, lateral.png, path.png and video.mp4."""
    if maneuver != "keep" and road != "straight":
        refuse(f"--road {road}: --maneuver {maneuver} runs on a straight road only (curved: --maneuver keep)")
    if maneuver != "keep" and perception != "truth":
        refuse(f"--perception {perception}: --maneuver {maneuver} supports --perception truth only (the camera's "
               "lane detector follows one lane; use --maneuver keep)")
    if maneuver == "step" and duration is not None and duration <= step_time:
        refuse(f"--duration {duration:g} s must exceed --step-time ({step_time:g} s)")
    from twin.scenarios.lane import LaneScenario, road_for
    with config_errors(LANE_FIELDS):
        cfg = LaneScenario(maneuver=maneuver, road=road, radius_m=radius, speed_mps=speed, perception=perception,
                           duration_s=duration, seed=seed, step_m=step_m, step_time_s=step_time,
                           initial_offset_m=initial_offset, kp=kp, kd=kd, k_r=k_r, schedule=not no_schedule,
                           max_lateral_accel_mps2=max_lateral_accel, camera_hz=camera_hz, latency_s=latency,
                           lateral_controller=lateral_controller)
    if cfg.road == "curved":
        check_curve_fits(lambda r: road_for(cfg.model_copy(update={"radius_m": r})), cfg.radius_m,
                         f"a {cfg.run_duration_s:g} s run at --speed {cfg.speed_mps:g} m/s")
    log = log_settings(log_opts)
    from twin.scenarios.lane_outputs import run_and_write_lane
    m = run_and_write_lane(cfg, out, plots=not no_plots, video=not no_video, log=log)
    line = (f"{maneuver} at {speed:g} m/s: RMS lateral error {m['rms_lateral_error_m']:.3f} m, max "
            f"{m['max_lateral_error_m']:.3f} m, max lateral accel {m['max_lateral_accel_mps2']:.2f} m/s²")
    if maneuver == "step":
        st = m["settling_time_s"]
        line += (f"; overshoot {m['overshoot_m']:.3f} m, settled (±0.1 m) after "
                 f"{'never' if st is None else f'{st:.2f} s'}")
    elif maneuver == "double-lane-change":
        line += f"; min cone clearance {m['min_cone_clearance_m']:.3f} m"
    else:
        line += f"; lane departures {m['lane_departures']}"
    click.echo(f"{line}; {'PASS' if m['pass'] else 'FAIL'}; written {out}")


@click.command("lateral-analysis")
@_gain_options
@out_dir_option("Output folder: results.json and poles.png.", default="runs/lateral_analysis")
def lateral_analysis(kp, kd, k_r, no_schedule, out: Path) -> None:
    """Closed-loop eigenvalues of the nested lateral controller on the linear single-track model, 5–30 m/s,
    and the twin's yaw-rate gain against the model's at 10 and 20 m/s."""
    from controllers.lateral import LateralConfig
    from twin.artifacts import atomic_output_dir, write_json
    from twin.scenarios.lateral_validation import analyse, plot_poles, stable_summary
    from twin.sim import Twin

    twin = Twin()
    with config_errors(LANE_FIELDS):
        cfg = LateralConfig(vehicle=twin.bicycle_params(), kp=kp, kd=kd, k_r=k_r, schedule=not no_schedule)
    results = analyse(cfg, twin)
    with atomic_output_dir(out) as tmp:
        write_json(tmp / "results.json", results)
        plot_poles(results, tmp / "poles.png")
    click.echo(stable_summary(results) + f"\nwritten {out}")
