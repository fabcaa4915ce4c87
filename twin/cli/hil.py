"""``twin`` HIL / CAN commands: hil (mirror or vehicle mode), ecu, can-decode."""
from __future__ import annotations

from pathlib import Path

import click

from twin.cli.options import (LOG_SUFFIXES, SURFACES, Bounded, InputPath, OverrideSpec, brake_scenario,
                              brake_scenario_options, bus_options, camera_models, camera_pose_options, check_dir,
                              config_errors, given, log_options, log_settings, model_choice, model_options,
                              out_dir_option, refuse, refuse_models_unless, typed_option)

MIRROR_ONLY = ("pedestrian_distance", "perception", "seed", "pedestrian_in_path", "surface", "max_time",
               "camera_hz", "latency", "fixed_latency", "no_video", "no_plots", "realtime", "lateral_controller")
"""``twin brake`` options (and ``--realtime``) that mean nothing in vehicle mode (the car and camera are real)."""
VEHICLE_ONLY = ("video", "camera_device", "duration", "camera_lateral", "camera_height", "camera_pitch",
                "camera_fovy", "perception_deadline")
"""Options of vehicle mode only."""
ODOMETRY_REFUSED = tuple(n for n in MIRROR_ONLY + VEHICLE_ONLY if n not in ("pedestrian_distance", "duration")) + (
    "dry_run", "lateral", "road", "radius", "mcap_lossless")
"""Options that mean nothing in odometry mode (no camera, no twin on this side, no steering; it needs the bus)."""
NOT_IN_MODE = {"mirror": VEHICLE_ONLY, "vehicle": MIRROR_ONLY, "odometry": ODOMETRY_REFUSED}
DEFAULT_OUT = {"mirror": Path("runs/hil_mirror"), "vehicle": Path("runs/hil_vehicle"),
               "odometry": Path("runs/hil_odometry")}


def _open_bus(can_interface: str, can_channel: str, bitrate: int, dry_run: bool = False):
    """The bus configuration and the open bus (None in dry-run); a channel that cannot open ends with exit 1."""
    from controllers.dbw.bus import BusConfig, open_bus
    from controllers.dbw.errors import BusOpenError
    with config_errors({}):        # BusConfig's messages name the options already
        cfg = BusConfig(can_interface, can_channel, int(bitrate))
    if dry_run:
        return cfg, None
    try:
        return cfg, open_bus(cfg)
    except BusOpenError as err:
        raise click.ClickException(" ".join(str(err).split())) from None


@click.command("hil")
@click.option("--mode", type=click.Choice(["mirror", "vehicle", "odometry"]), required=True,
              help="mirror: the twin is the plant, commands mirrored on the bus; vehicle: the car (its reports) is "
                   "the plant, range from the camera; odometry: the car (or `twin ecu` in another process) is the "
                   "plant, range = --pedestrian-distance minus the distance integrated from the reported speed.")
@bus_options()
@click.option("--dry-run", is_flag=True, help="Print every frame (ID, data hex, decoded signals) instead of sending "
                                              "it; no bus is opened.")
@out_dir_option("Output folder, replaced atomically [default: runs/hil_mirror or runs/hil_vehicle].")
@click.option("--deadline", type=Bounded(0.02, 1.0, "s"), default=0.1, show_default=True,
              help="Largest age of the controller's latest command before the bridge stops asserting EN, s.")
@click.option("--realtime/--no-realtime", default=True, show_default=True,
              help="mirror: send each command at its simulated time on the wall clock (50 Hz), or as fast as the "
                   "twin runs.")
@click.option("--video", type=InputPath(), default=None, help="vehicle: frames from this video file.")
@click.option("--camera-device", type=Bounded(0, 63, integer=True), default=None,
              help="vehicle: frames from this camera device index (cv2.VideoCapture).")
@click.option("--duration", type=Bounded(0, 3600, "s", lo_open=True), default=60.0, show_default=True,
              help="vehicle, odometry: longest run, s (a video, a standstill or a fail-safe also ends the run).")
@camera_pose_options(prefix="vehicle: ", fovy=True)
@click.option("--perception-deadline", type=Bounded(0.05, 5.0, "s"), default=0.5, show_default=True,
              help="vehicle: longest time without a processed frame before the bridge fails safe, s.")
@brake_scenario_options
@model_options("mirror with --perception camera, vehicle: ")
@log_options(realtime=False)
@click.pass_context
def hil(ctx, mode, can_interface, can_channel, bitrate, log_path, dry_run, out, deadline, realtime, video,
        camera_device, duration, camera_lateral, camera_height, camera_pitch, camera_fovy, perception_deadline,
        **brake) -> None:
    """Hardware-in-the-loop on the Dataspeed DBW CAN bus.

    mirror: the twin runs the braking scenario (any `twin brake` option) and every command also goes on the
    bus. vehicle: the bus's reports (speed, wheel speeds) are the controllers' feedback and the range comes
    from camera frames (--camera-device N or --video FILE) through the perception pipeline. odometry: the
    same feedback, the range from --pedestrian-distance minus the distance integrated from the reported
    speed (no camera); pairs with `twin ecu --wait-for-command S` in another process; exit 1 when it failed
    safe (e.g. the reports stopped).
    """
    wrong = [typed_option(ctx, n) for n in NOT_IN_MODE[mode] if given(ctx, n)]
    if wrong:
        refuse(f"{', '.join(wrong)}: not an option of --mode {mode}")
    if mode == "vehicle" and (video is None) == (camera_device is None):
        refuse("--mode vehicle needs exactly one frame source: --video FILE or --camera-device N")
    cfg = brake_scenario(brake)
    log = log_settings(brake, realtime=False)      # --realtime/--no-realtime paces the mirror itself
    refuse_models_unless(brake, mode == "vehicle" or (mode == "mirror" and cfg.perception == "camera"),
                         "apply to --mode vehicle and to --mode mirror with --perception camera only")
    if mode == "vehicle":
        camera_models(brake)        # a bad weights file is refused before the bus opens
    out = check_dir(out or DEFAULT_OUT[mode])
    bus_cfg, bus = _open_bus(can_interface, can_channel, bitrate, dry_run)
    from controllers.dbw.bridge import BridgeConfig, DbwBridge
    try:
        bridge = DbwBridge(bus, BridgeConfig(deadline_s=deadline), dry_run=dry_run, printer=click.echo)
        if mode == "mirror":
            _mirror(cfg, bridge, out, realtime, log_path, bus_cfg, brake, log)
        elif mode == "odometry":
            _odometry(cfg, bridge, out, log_path, bus_cfg, duration, log)
        else:
            _vehicle(cfg, bridge, out, log_path, bus_cfg, video, camera_device, duration,
                     dict(lateral_m=camera_lateral, height_m=camera_height, pitch_rad=camera_pitch,
                          fovy_deg=camera_fovy), perception_deadline, not brake["no_tracker"], log,
                     model_choice(brake))
    finally:
        if bus is not None:
            bus.shutdown()


def _mirror(cfg, bridge, out: Path, realtime: bool, log_path, bus_cfg, brake: dict, log=None) -> None:
    models = camera_models(brake) if cfg.perception == "camera" else None
    from twin.hil.mirror import run_mirror
    m = run_mirror(cfg, bridge, out, realtime=realtime, models=models, plots=not brake["no_plots"],
                   video=not brake["no_video"], log_path=log_path, channel=bus_cfg.channel, record=log)
    h = m["hil"]
    click.echo(f"final gap {m['final_gap_m']:.3f} m, collision {m['collision']}; {h['commands_mirrored']} commands "
               f"mirrored ({h['frames']['sent']} frames sent, {h['frames']['received']} received, "
               f"{h['frames']['malformed_total']} malformed), fail-safe: {h['failsafe_reason'] or 'none'}; "
               f"outputs in {out}/")


def _vehicle(cfg, bridge, out: Path, log_path, bus_cfg, video, camera_device, duration: float, rig: dict,
             perception_deadline: float, tracker: bool, log=None, models=None) -> None:
    from controllers.dbw.errors import HilConfigError
    from twin.hil.vehicle_run import run_vehicle_cli
    try:
        s = run_vehicle_cli(cfg, bridge, out, log_path, bus_cfg, video, camera_device, duration, rig,
                            perception_deadline, tracker=tracker, record=log, models=models)
    except HilConfigError as err:     # a frame source OpenCV cannot open
        refuse(" ".join(str(err).split()))
    lat = s["capture_to_command_ms"]
    figures = (f"capture → command median {lat['median']:.1f} ms, p99 {lat['p99']:.1f} ms ({lat['count']} frames)"
               if lat["count"] else "no frame led to a command")
    click.echo(f"vehicle run: {s['frames']} frames processed, {s['hil']['frames']['sent']} frames sent, "
               f"brake onset {s['brake_onset_time_s']}, {figures}, fail-safe: {s['hil']['failsafe_reason'] or 'none'}; "
               f"outputs in {out}/")


def _odometry(cfg, bridge, out: Path, log_path, bus_cfg, duration: float, log=None) -> None:
    from controllers.dbw.errors import ReportTimeoutError
    from twin.hil.odometry_run import run_odometry_cli
    try:
        s = run_odometry_cli(cfg, bridge, out, log_path, bus_cfg, duration, record=log)
    except ReportTimeoutError as err:       # nothing was sent, nothing written
        raise click.ClickException(" ".join(str(err).split())) from None
    h = s["hil"]
    line = (f"odometry run: {s['end_reason']}, odometry gap {s['final_odometry_gap_m']:.3f} m, brake onset "
            f"{s['brake_onset_time_s']}, {h['frames']['sent']} frames sent, {h['frames']['received']} received")
    if s["end_reason"] == "failsafe":       # the bridge dropped EN (reports lost, transport closed …): exit 1
        raise click.ClickException(f"failed safe ({h['failsafe_reason']}); EN dropped, released commands sent; "
                                   f"{line}; outputs in {out}/")
    click.echo(f"{line}; fail-safe: none; outputs in {out}/")


@click.command("ecu")
@bus_options()
@out_dir_option("Write ecu.json (counters, events) and ecu_trace.csv here, atomically (and the default log).")
@click.option("--speed", type=Bounded(0, 40, "m/s"), default=8.13, show_default=True,
              help="Speed the car rolls at when the ECU starts, m/s.")
@click.option("--pedestrian-distance", type=Bounded(0, 200, "m", lo_open=True), default=30.0, show_default=True,
              help="Sensor mount to the pedestrian at the start, m (the trace's true gap).")
@click.option("--surface", type=click.Choice(SURFACES), default="dry", show_default=True,
              help="Road surface friction preset.")
@click.option("--ideal", is_flag=True, help="Ideal actuators (no lag, dead time, drag).")
@click.option("--override", "overrides", type=OverrideSpec(), multiple=True, metavar="KIND@START[:DURATION[:PEDAL]]",
              help="Scripted driver override, repeatable: e.g. brake@3.0 (brake pedal pressed at t = 3 s for 0.5 s "
                   "at 0.25) or throttle@2:1:0.3. KIND: brake, throttle, steering.")
@click.option("--duration", type=Bounded(0, 3600, "s", lo_open=True), default=30.0, show_default=True,
              help="How long the ECU runs, s.")
@click.option("--command-timeout", type=Bounded(0.02, 1.0, "s"), default=0.1, show_default=True,
              help="Disable and TMOUT after this long without a command, s (firmware: 0.1).")
@click.option("--wait-for-command", type=Bounded(0, 600, "s", lo_open=True), default=None,
              help="Hold the twin at its start (reports published, no physics) until the first command frame, at "
                   "most this long, s; --duration then counts from that command (pairs with twin hil --mode "
                   "odometry in another process).")
def ecu(can_interface, can_channel, bitrate, log_path, out, speed, pedestrian_distance, surface, ideal, overrides,
        duration, command_timeout, wait_for_command) -> None:
    """The twin plays the car on the bus: consumes DBW commands, applies them to its physics and publishes
    the reports at 50 Hz, with the firmware's timeout, watchdog, override and fault rules."""
    from twin.hil.ecu import EcuConfig
    with config_errors({"command_timeout_s": "--command-timeout", "overrides": "--override"}):
        ecfg = EcuConfig(command_timeout_s=command_timeout, overrides=tuple(overrides))
    bus_cfg, bus = _open_bus(can_interface, can_channel, bitrate)
    from controllers.dbw.errors import ReportTimeoutError
    try:
        from twin.hil.ecu_run import run_ecu_realtime
        summary = run_ecu_realtime(bus, bus_cfg, ecfg, speed, pedestrian_distance, surface, ideal, duration, out,
                                   log_path, wait_for_command_s=wait_for_command)
    except ReportTimeoutError as err:       # held the whole wait: nothing written
        raise click.ClickException(" ".join(str(err).split())) from None
    finally:
        bus.shutdown()
    click.echo(f"ECU ran {summary['duration_s']:.1f} s: {summary['received']} frames in, {summary['sent']} out, "
               f"{summary['malformed_total']} malformed; enabled {summary['enabled']}, override "
               f"{summary['override_latched']}, fault {summary['fault']}" + (f"; outputs in {out}/" if out else ""))


@click.command("can-decode")
@click.argument("log", type=InputPath(suffixes=LOG_SUFFIXES), metavar="LOG")
@out_dir_option("Output folder: one CSV (time_s + signals) and PNG per message, summary.json.", required=True)
@click.option("--no-plots", is_flag=True, help="Skip the PNG plots.")
def can_decode(log: Path, out: Path, no_plots: bool) -> None:
    """Decode a candump (.log), ASC or BLF frame log with the Dataspeed DBC."""
    from controllers.dbw.errors import HilConfigError
    from twin.hil.logs import decode_log
    try:
        s = decode_log(log, out, plots=not no_plots)
    except HilConfigError as err:
        raise click.UsageError(" ".join(str(err).split())) from None
    click.echo(f"{s['frames']} frames, {s['decoded']} decoded in {len(s['messages'])} messages, "
               f"{s['malformed_total']} malformed or unknown; written {out}/")
