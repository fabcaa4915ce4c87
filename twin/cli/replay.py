"""``twin replay``: today's perception and controllers on a recorded log, against the commands in the log."""
from __future__ import annotations

import math
from pathlib import Path

import click

from twin.cli.options import (BRAKE_FIELDS, Bounded, InputPath, Text, brake_scenario, brake_scenario_options,
                              camera_models, camera_pose_options, config_errors, given, model_choice, model_options,
                              out_dir_option, refuse, refuse_models_unless, typed_option)

LOG_SUFFIXES = (".log", ".asc", ".blf", ".mcap")
"""LOG formats: a CAN log (candump, Vector ASC, BLF) of a car drive, or an MCAP (twin or car)."""
TWIN_ONLY = ("latency", "fixed_latency")
"""Options for twin logs only (the perception stage's latency model)."""
CAR_ONLY = ("speed", "pedestrian_distance", "ideal", "deadline", "perception_deadline", "camera_lateral",
            "camera_height", "camera_pitch", "camera_fovy")
"""Options for car drives only (a twin log fixes these)."""
MCAP_ONLY = ("image_topic", "can_topic")
CAN_LOG_ONLY = ("video", "frame_times")
NOT_REPLAY = ("perception", "seed", "pedestrian_in_path", "surface", "max_time", "camera_hz", "no_video", "lateral",
              "road", "radius")
"""``twin brake`` options that mean nothing in a replay (the log fixes them, or there is no simulation)."""
OVERRIDE_FIELDS = {"stop_distance": "stop_distance_m", "kp": "kp", "kd": "kd", "k_gain": "k",
                   "derivative": "derivative", "controller": "controller", "latency": "latency",
                   "fixed_latency": "fixed_latency_s"}
"""Replay option → the BrakeScenario field it overrides on a twin log (``--no-tracker``: ``tracker``)."""


class ToleranceSpec(click.ParamType):
    """A per-signal tolerance ``SIGNAL=VALUE`` (a signal of :data:`twin.replay.sources.SIGNALS`, 0 ≤ VALUE)."""

    name = "tolerance"

    def get_metavar(self, param, ctx=None) -> str:  # noqa: D102 - click API
        return "SIGNAL=VALUE"

    def convert(self, value, param, ctx):  # noqa: D102 - click API
        if isinstance(value, tuple):
            return value
        from twin.replay.sources import SIGNALS
        text = str(value).strip()
        signal, sep, number = text.partition("=")
        signal = signal.strip()
        if not sep or signal not in SIGNALS:
            self.fail(f"{text!r} is not SIGNAL=VALUE with SIGNAL one of {', '.join(SIGNALS)}", param, ctx)
        try:
            v = float(number)
        except ValueError:
            v = math.nan
        if not (math.isfinite(v) and 0.0 <= v <= 1e6):
            self.fail(f"{text!r}: the value {number.strip()!r} is outside the allowed range 0 ≤ x ≤ 1e+06 (the "
                      f"signal's unit)", param, ctx)
        return (signal, v)


def _refuse_given(ctx: click.Context, names, why: str) -> None:
    wrong = [typed_option(ctx, n) for n in names if given(ctx, n)]
    if wrong:
        refuse(f"{', '.join(wrong)}: {why}")


@click.command("replay")
@click.argument("log", type=InputPath(suffixes=LOG_SUFFIXES), metavar="LOG")
@out_dir_option("Output folder: replay.json, commands.csv, replay.png (replaced atomically).", required=True)
@click.option("--stage", type=click.Choice(["auto", "controllers", "perception"]), default="auto", show_default=True,
              help="Twin logs: perception (the logged frames through the pipeline, then the controllers) or "
                   "controllers (on the logged perception output); auto: perception when lossless frames were "
                   "logged. Car drives: always perception.")
@click.option("--tolerance", "tolerances", type=ToleranceSpec(), multiple=True, metavar="SIGNAL=VALUE",
              help="Largest allowed |replayed - logged| of a signal, repeatable, e.g. brake_value=0.01 "
                   "[defaults: cmd types and enable 0; brake_value, throttle_value, steering_wheel_angle_rad 1e-3].")
@click.option("--video", type=InputPath(), default=None,
              help="Car drive (LOG a CAN log): the roof camera's video.")
@click.option("--frame-times", type=InputPath(suffixes=(".csv", ".txt")), default=None,
              help="Car drive: the video's frame times, one row per frame ('stamp_s' or 'frame_index,stamp_s', "
                   "seconds on the CAN log's clock).")
@click.option("--image-topic", type=Text("a non-empty MCAP topic"), default="/camera/image", show_default=True,
              help="Car MCAP: the topic of the camera frames (foxglove.CompressedImage).")
@click.option("--can-topic", type=Text("a non-empty MCAP topic"), default="/can/frames", show_default=True,
              help="Car MCAP: the topic of the bus frames (JSON twin.CanFrame).")
@click.option("--deadline", type=Bounded(0.02, 1.0, "s"), default=0.1, show_default=True,
              help="Car drives: the bridge's command deadline, s (as twin hil).")
@click.option("--perception-deadline", type=Bounded(0.05, 5.0, "s"), default=0.5, show_default=True,
              help="Car drives: longest time without a processed frame before the bridge fails safe, s.")
@camera_pose_options(prefix="car drives: ", fovy=True)
@brake_scenario_options
@model_options("Stage perception: ")
@click.pass_context
def replay(ctx, log: Path, out: Path, stage: str, tolerances, video, frame_times, image_topic, can_topic, deadline,
           perception_deadline, camera_lateral, camera_height, camera_pitch, camera_fovy, **brake) -> None:
    """Replay a recorded LOG through today's perception and controllers and compare their commands with the
    logged ones (exit 1 when a difference exceeds its --tolerance).

    LOG is an MCAP written by the twin (`twin brake`, `twin hil --mode mirror`, `twin lane`, `twin scenario
    run` with --mcap), an MCAP recorded on the car (camera frames and bus frames), or a car drive's CAN log
    (.log, .asc, .blf) with --video and --frame-times. On a braking log the options --stop-distance, --kp,
    --kd, --k, --derivative, --controller, --no-tracker, --latency and --fixed-latency change the logged
    configuration; on an NCAP log (`twin scenario run`) --stop-distance, --kp, --kd, --k, --derivative and
    --controller change the runner's braking controller; on a lane log (`twin lane`) --kp, --kd and --k change
    the lateral controller's outer P, D and inner yaw-rate gains. On a car drive they (and --speed) are its
    configuration, as in `twin hil --mode vehicle`.
    """
    _refuse_given(ctx, NOT_REPLAY, "not an option of twin replay (the log fixes it)")
    mcap = log.suffix.lower() == ".mcap"
    if mcap:
        _refuse_given(ctx, CAN_LOG_ONLY, "only with a CAN log (.log, .asc, .blf); an MCAP holds its own frames")
    else:
        _refuse_given(ctx, MCAP_ONLY, "an option of MCAP logs only")
        if video is None or frame_times is None:
            refuse(f"LOG {str(log)!r} is a CAN log: give the drive's camera with --video FILE and --frame-times FILE")
    tolerance = dict(tolerances)
    if len(tolerance) != len(tolerances):
        refuse("--tolerance: each signal at most once")
    from twin.replay.run import choose_stage
    from twin.replay.sources import CarLog, ReplayError, open_log
    try:
        opened = open_log(log, video, frame_times, image_topic, can_topic, stage)
    except ReplayError as err:
        refuse(" ".join(str(err).split()))
    car = isinstance(opened, CarLog)
    if car:
        _refuse_given(ctx, TWIN_ONLY, f"an option of twin logs only; LOG {str(log)!r} is a car drive")
        cfg = brake_scenario({**brake, "perception": "camera"})   # a drive's range comes from its camera
    else:
        _refuse_given(ctx, CAR_ONLY, f"an option of car drives only; LOG {str(log)!r} is a twin log, which fixes it")
        cfg = _twin_config(ctx, opened, brake)
    try:
        stage = choose_stage(opened, stage)
    except ReplayError as err:
        refuse(" ".join(str(err).split()))
    refuse_models_unless(brake, stage == "perception", "apply to --stage perception only (the controllers stage "
                                                       "runs on the logged perception output)")
    models = None
    if stage == "perception":
        models = camera_models(brake) if not car else model_choice(brake)
        if car:
            camera_models(brake)        # a bad weights file is refused before the drive is replayed
    from twin.replay.api import replay as run_replay
    rig = dict(lateral_m=camera_lateral, height_m=camera_height, pitch_rad=camera_pitch, fovy_deg=camera_fovy)
    try:
        s = run_replay(opened, cfg, stage, out, tolerance, plots=not brake["no_plots"], models=models,
                       rig_kwargs=rig, perception_deadline_s=perception_deadline, deadline_s=deadline)
    except ReplayError as err:
        raise click.ClickException(" ".join(str(err).split())) from None
    _report(s, out)
    if not s["passed"]:
        ctx.exit(1)


def _twin_config(ctx: click.Context, log, brake: dict):
    from twin.replay.api import LANE_OVERRIDES, allowed_overrides, twin_config
    from twin.replay.sources import ReplayError
    allowed = allowed_overrides(log)
    names = {**OVERRIDE_FIELDS, "no_tracker": "tracker"}
    wrong = [n for n, f in names.items() if f not in allowed]
    if log.command == "lane":
        _refuse_given(ctx, wrong, f"not an option for a `twin lane` log (LOG {str(log.path)!r}): its replay runs the "
                                  f"lateral controller (gains --kp, --kd, --k) and the speed-holding driver")
    elif log.command == "scenario":
        _refuse_given(ctx, wrong, f"not an option for a `twin scenario run` log (LOG {str(log.path)!r}): its replay "
                                  f"runs the braking controller on the logged range (allowed --stop-distance, "
                                  f"--kp, --kd, --k, --derivative, --controller)")
    overrides = {field: brake[name] for name, field in OVERRIDE_FIELDS.items() if given(ctx, name)}
    if given(ctx, "no_tracker"):
        overrides["tracker"] = not brake["no_tracker"]
    fields = {**BRAKE_FIELDS, "tracker": "--no-tracker"}
    if log.command == "lane":
        fields = {lane: BRAKE_FIELDS[field] for field, lane in LANE_OVERRIDES.items()}
    try:
        with config_errors(fields):
            return twin_config(log, overrides)
    except ReplayError as err:
        refuse(" ".join(str(err).split()))


def _report(s: dict, out: Path) -> None:
    diffs = ", ".join(f"{k} {v['max_abs_diff']:.3g}" if v["max_abs_diff"] is not None else f"{k} missing"
                      for k, v in s["signals"].items())
    t = s["first_divergence_time_s"]
    click.echo(f"replay of a {s['log_kind']} log, stage {s['stage']}: {s['ticks']} ticks; max |diff|: {diffs}")
    unpaired = s["unpaired_logged"] + s["unpaired_replayed"]
    click.echo(f"first divergence: {'none' if t is None else f'{t:.3f} s'}"
               + (f"; {unpaired} unpaired ticks" if unpaired else "")
               + f"; {s['malformed_total']} malformed records; {'passed' if s['passed'] else 'FAILED'}; "
                 f"outputs in {out}/")
