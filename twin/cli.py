"""The ``twin`` command line: a thin layer over the Python API (``twin.scenarios``, ``twin.bench``)."""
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
}


def _usage_from_validation(err: ValidationError) -> click.UsageError:
    msgs = []
    for e in err.errors():
        field = ".".join(str(x) for x in e["loc"]) or "configuration"
        msgs.append(f"{_OPTION_OF_FIELD.get(field, field)}: {e['msg']}")
    return click.UsageError("; ".join(msgs))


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
@click.option("--perception", type=click.Choice(["truth", "noisy"]), default="truth", show_default=True,
              help="Range source: exact, or noisy 15 Hz camera-like ranging (std 0.10 m + 3 % of range, "
                   "5 % dropouts, 0.10 s latency).")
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
def brake_cmd(speed, pedestrian_distance, stop_distance, perception, seed, kp, kd, k_gain, pedestrian_in_path,
              ideal, surface, derivative, max_time, out, no_plots) -> None:
    """One pedestrian braking run; writes metrics.json, trace.csv and plots to --out."""
    if stop_distance >= pedestrian_distance:
        raise click.BadParameter(
            f"{stop_distance:g} m must be less than --pedestrian-distance ({pedestrian_distance:g} m); "
            f"allowed range 0 ≤ x < {pedestrian_distance:g} m", param_hint="'--stop-distance'")
    from twin.scenarios.braking import BrakeScenario
    try:
        cfg = BrakeScenario(speed_mps=speed, pedestrian_distance_m=pedestrian_distance, stop_distance_m=stop_distance,
                            perception=perception, seed=seed, kp=kp, kd=kd, k=k_gain,
                            pedestrian_in_path=pedestrian_in_path, ideal=ideal, surface=surface,
                            derivative=derivative, max_time_s=max_time)
    except ValidationError as err:
        raise _usage_from_validation(err) from None
    from twin.scenarios.outputs import run_and_write
    metrics = run_and_write(cfg, out, plots=not no_plots)
    click.echo(f"final gap {metrics['final_gap_m']:.3f} m (stop distance {stop_distance:g} m), "
               f"collision {metrics['collision']}, peak decel {metrics['peak_decel_mps2']:.2f} m/s², "
               f"real-time factor {metrics['real_time_factor']:.1f}")
    click.echo(f"outputs in {out}/: metrics.json, trace.csv" + ("" if no_plots else
               ", summary.png, distance.png, speed.png, brake.png"))


@main.group("bench")
def bench_group() -> None:
    """Speed benchmarks, each against a raw baseline measured in the same run."""


@bench_group.command("physics")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="JSON file to write.")
@click.option("--runs", type=Bounded(1, 100, integer=True), default=7, show_default=True,
              help="Timed repetitions of the paper scenario.")
def bench_physics_cmd(out, runs) -> None:
    """Real-time factor of the paper scenario and its overhead over a raw mj_step loop."""
    from twin.bench import bench_physics
    from twin.artifacts import write_json
    result = bench_physics(runs=runs)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".partial")
    write_json(tmp, result)
    tmp.replace(out)
    click.echo(f"real-time factor {result['real_time_factor']:.1f} (target ≥ {result['targets']['real_time_factor']}), "
               f"overhead ratio {result['overhead_ratio']:.2f} (target ≤ {result['targets']['overhead_ratio']}); "
               f"written {out}")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
