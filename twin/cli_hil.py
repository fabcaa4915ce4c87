"""``twin`` HIL / CAN commands: hil, ecu, can-decode, bench can."""
from __future__ import annotations

import sys
from pathlib import Path

import click

from twin.cli_types import Bounded

_MIRROR_ONLY = ("pedestrian_distance", "perception", "seed", "pedestrian_in_path", "surface", "max_time",
                "camera_hz", "latency", "fixed_latency", "no_video", "no_plots", "realtime")
"""``twin brake`` options that mean nothing in vehicle mode (the car and the camera are real)."""

_VEHICLE_ONLY = ("video", "camera_device", "duration", "camera_lateral", "camera_height", "camera_pitch",
                 "camera_fovy", "perception_deadline")


def _bus_options(f, command: bool = False):
    from controllers.dbw.bus import DEFAULT_BITRATE, VALID_INTERFACES
    decorators = (
        click.option("--can-interface", default="socketcan", show_default=True,
                     help=f"python-can interface: {', '.join(VALID_INTERFACES)}."),
        click.option("--can-channel", default="can0", show_default=True,
                     help="CAN channel (can0, PCAN_USBBUS1, 0, or any name with the virtual interface)."),
        click.option("--bitrate", type=Bounded(10_000, 1_000_000, "bit/s", integer=True), default=DEFAULT_BITRATE,
                     show_default=True, help="Bus bit rate, bit/s (the Dataspeed bus: 500000)."),
        click.option("--log", "log_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
                     help="Frame log of every frame sent and received: .log (candump), .asc or .blf "
                          "[default: OUT/frames.log]."),
    )
    for decorator in (decorators if command else reversed(decorators)):  # a Command appends, a function prepends
        f = decorator(f)
    return f


def _open(can_interface: str, can_channel: str, bitrate: int, dry_run: bool = False):
    """Validate the bus options and open the bus (None in dry-run); errors become clear CLI messages."""
    from controllers.dbw.bus import BusConfig, open_bus
    from controllers.dbw.errors import BusOpenError, HilConfigError
    try:
        cfg = BusConfig(can_interface, can_channel, int(bitrate))
        return cfg, (None if dry_run else open_bus(cfg))
    except (HilConfigError, BusOpenError) as err:
        raise click.UsageError(str(err)) if isinstance(err, HilConfigError) else click.ClickException(str(err))


def _check_log(log_path):
    from controllers.dbw.errors import HilConfigError
    from controllers.dbw.frame_log import check_log_path
    if log_path is None:
        return None
    try:
        return check_log_path(log_path)
    except HilConfigError as err:
        raise click.BadParameter(str(err), param_hint="'--log'") from None


def register(main: click.Group, bench_group: click.Group) -> None:
    """Add these commands to the ``twin`` group and its ``bench`` subgroup."""
    from twin.cli import brake_scenario_from_options
    brake_params = [p for p in main.commands["brake"].params if p.name not in ("out",)]

    @click.pass_context
    def hil_cmd(ctx, mode, can_interface, can_channel, bitrate, log_path, dry_run, out, deadline, realtime,
                video, camera_device, duration, camera_lateral, camera_height, camera_pitch, camera_fovy,
                perception_deadline, **brake):
        """Hardware-in-the-loop on the Dataspeed DBW CAN bus.

        mirror: the twin runs the braking scenario (any `twin brake` option) and every command also goes on
        the bus. vehicle: the bus's reports (speed, wheel speeds) are the controllers' feedback and the range
        comes from camera frames (--camera-device N or --video FILE) through the perception pipeline.
        """
        from click.core import ParameterSource

        def given(name):
            return ctx.get_parameter_source(name) not in (ParameterSource.DEFAULT, None)

        wrong = [n for n in (_VEHICLE_ONLY if mode == "mirror" else _MIRROR_ONLY) if given(n)]
        if wrong:
            opts = ", ".join("--" + n.replace("_", "-") for n in wrong)
            raise click.UsageError(f"{opts}: not an option of --mode {mode}")
        log_path = _check_log(log_path)
        out = out or Path("runs/hil_mirror" if mode == "mirror" else "runs/hil_vehicle")
        bus_cfg, bus = _open(can_interface, can_channel, bitrate, dry_run)
        from controllers.dbw.bridge import BridgeConfig, DbwBridge
        try:
            cfg = brake_scenario_from_options(brake)
            bridge = DbwBridge(bus, BridgeConfig(deadline_s=deadline), dry_run=dry_run, printer=click.echo)
            if mode == "mirror":
                _mirror(cfg, bridge, out, realtime, log_path, bus_cfg, brake)
            else:
                _vehicle(cfg, bridge, out, log_path, bus_cfg, video, camera_device, duration, camera_lateral,
                         camera_height, camera_pitch, camera_fovy, perception_deadline, brake)
        finally:
            if bus is not None:
                bus.shutdown()

    hil = click.Command("hil", callback=hil_cmd, help=hil_cmd.__doc__, params=[
        click.Option(["--mode"], type=click.Choice(["mirror", "vehicle"]), required=True,
                     help="mirror: the twin is the plant, commands mirrored on the bus; vehicle: the car (its "
                          "reports) is the plant, range from the camera."),
    ])
    hil = _bus_options(hil, command=True)
    for opt in (
        click.Option(["--dry-run"], is_flag=True, help="Print every frame (ID, data hex, decoded signals) instead "
                                                      "of sending it; no bus is opened."),
        click.Option(["--out"], type=click.Path(file_okay=False, path_type=Path), default=None,
                     help="Output folder, replaced atomically [default: runs/hil_mirror or runs/hil_vehicle]."),
        click.Option(["--deadline"], type=Bounded(0.02, 1.0, "s"), default=0.1, show_default=True,
                     help="Largest age of the controller's latest command before the bridge stops asserting EN, s."),
        click.Option(["--realtime/--no-realtime"], default=True, show_default=True,
                     help="mirror: send each command at its simulated time on the wall clock (50 Hz), or as "
                          "fast as the twin runs."),
        click.Option(["--video"], type=click.Path(dir_okay=False, path_type=Path), default=None,
                     help="vehicle: frames from this video file."),
        click.Option(["--camera-device"], type=Bounded(0, 63, integer=True), default=None,
                     help="vehicle: frames from this camera device index (cv2.VideoCapture)."),
        click.Option(["--duration"], type=Bounded(0, 3600, "s", lo_open=True), default=60.0, show_default=True,
                     help="vehicle: longest run, s (a video also ends the run)."),
        click.Option(["--camera-lateral"], type=Bounded(-2.5, 2.5, "m"), default=-1.40, show_default=True,
                     help="vehicle: camera lateral offset in the car, m (negative: passenger side)."),
        click.Option(["--camera-height"], type=Bounded(0.3, 3.0, "m"), default=1.556, show_default=True,
                     help="vehicle: camera height above the ground, m."),
        click.Option(["--camera-pitch"], type=Bounded(-0.5, 0.5, "rad"), default=0.0, show_default=True,
                     help="vehicle: camera pitch, rad, positive looks down."),
        click.Option(["--camera-fovy"], type=Bounded(10, 120, "deg"), default=43.3, show_default=True,
                     help="vehicle: camera vertical field of view, degrees (C920 at 16:9: 43.3)."),
        click.Option(["--perception-deadline"], type=Bounded(0.05, 5.0, "s"), default=0.5, show_default=True,
                     help="vehicle: longest time without a processed frame before the bridge fails safe, s."),
    ):
        hil.params.append(opt)
    hil.params.extend(brake_params)
    main.add_command(hil)

    @main.command("ecu")
    @_bus_options
    @click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
                  help="Write ecu.json (counters, events) and ecu_trace.csv here, atomically (and the default log).")
    @click.option("--speed", type=Bounded(0, 40, "m/s"), default=8.13, show_default=True,
                  help="Speed the car rolls at when the ECU starts, m/s.")
    @click.option("--pedestrian-distance", type=Bounded(0, 200, "m", lo_open=True), default=30.0, show_default=True,
                  help="Sensor mount to the pedestrian at the start, m (the trace's true gap).")
    @click.option("--surface", type=click.Choice(["dry", "wet", "snow", "ice"]), default="dry", show_default=True,
                  help="Road surface friction preset.")
    @click.option("--ideal", is_flag=True, help="Ideal actuators (no lag, dead time, drag).")
    @click.option("--override", "overrides", multiple=True, metavar="KIND@START[:DURATION[:PEDAL]]",
                  help="Scripted driver override, repeatable: e.g. brake@3.0 (brake pedal pressed at t = 3 s for "
                       "0.5 s at 0.25) or throttle@2:1:0.3. KIND: brake, throttle, steering.")
    @click.option("--duration", type=Bounded(0, 3600, "s", lo_open=True), default=30.0, show_default=True,
                  help="How long the ECU runs, s.")
    @click.option("--command-timeout", type=Bounded(0.02, 1.0, "s"), default=0.1, show_default=True,
                  help="Disable and TMOUT after this long without a command, s (firmware: 0.1).")
    def ecu_cmd(can_interface, can_channel, bitrate, log_path, out, speed, pedestrian_distance, surface, ideal,
                overrides, duration, command_timeout) -> None:
        """The twin plays the car on the bus: consumes DBW commands, applies them to its physics and publishes
        the reports at 50 Hz, with the firmware's timeout, watchdog, override and fault rules."""
        from twin.hil.ecu import EcuConfig, OverrideEvent
        from controllers.dbw.errors import HilConfigError
        try:
            events = tuple(OverrideEvent.parse(o) for o in overrides)
            ecfg = EcuConfig(command_timeout_s=command_timeout, overrides=events)
        except HilConfigError as err:
            raise click.BadParameter(str(err), param_hint="'--override'") from None
        log_path = _check_log(log_path)
        bus_cfg, bus = _open(can_interface, can_channel, bitrate)
        try:
            from twin.hil.ecu_run import run_ecu_realtime
            summary = run_ecu_realtime(bus, bus_cfg, ecfg, speed, pedestrian_distance, surface, ideal, duration,
                                       out, log_path)
        finally:
            bus.shutdown()
        click.echo(f"ECU ran {summary['duration_s']:.1f} s: {summary['received']} frames in, {summary['sent']} out, "
                   f"{summary['malformed_total']} malformed; enabled {summary['enabled']}, override "
                   f"{summary['override_latched']}, fault {summary['fault']}"
                   + (f"; outputs in {out}/" if out else ""))

    @main.command("can-decode")
    @click.argument("log", type=click.Path(dir_okay=False, path_type=Path))
    @click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
                  help="Output folder: one CSV (time_s + signals) and PNG per message, summary.json.")
    @click.option("--no-plots", is_flag=True, help="Skip the PNG plots.")
    def can_decode_cmd(log, out, no_plots) -> None:
        """Decode a candump (.log), ASC or BLF frame log with the Dataspeed DBC."""
        from controllers.dbw.errors import HilConfigError
        from twin.hil.logs import decode_log
        try:
            s = decode_log(log, out, plots=not no_plots)
        except HilConfigError as err:
            raise click.BadParameter(str(err), param_hint="'LOG'") from None
        click.echo(f"{s['frames']} frames, {s['decoded']} decoded in {len(s['messages'])} messages, "
                   f"{s['malformed_total']} malformed or unknown; written {out}/")

    @bench_group.command("can")
    @click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="JSON file to write.")
    @click.option("--duration", type=Bounded(0.1, 600, "s"), default=10.0, show_default=True,
                  help="Length of each timed loop (baseline, then CAN), s.")
    @click.option("--can-interface", default="virtual", show_default=True, help="python-can interface.")
    @click.option("--can-channel", default="twin-bench-can", show_default=True, help="CAN channel.")
    @click.option("--bitrate", type=Bounded(10_000, 1_000_000, "bit/s", integer=True), default=500_000,
                  show_default=True, help="Bus bit rate, bit/s.")
    def bench_can_cmd(out, duration, can_interface, can_channel, bitrate) -> None:
        """50 Hz DBW command period and jitter over --duration, against the bare scheduler loop."""
        from twin.artifacts import write_json_atomic
        from twin.bench.can import bench_can
        _open(can_interface, can_channel, bitrate, dry_run=True)   # validate before the timed loops
        try:
            result = bench_can(duration, interface=can_interface, channel=can_channel, bitrate=int(bitrate))
        except Exception as err:
            from controllers.dbw.errors import BusOpenError
            if isinstance(err, BusOpenError):
                raise click.ClickException(str(err)) from None
            raise
        write_json_atomic(out, result)
        click.echo(f"mean period {result['mean_period_ms']:.3f} ms (target {CAN_TARGET_MS} ms), p99 |deviation| "
                   f"{result['p99_deviation_ms']:.3f} ms (target ≤ {result['targets']['p99_deviation_ms']} ms; "
                   f"baseline {result['baseline']['p99_deviation_ms']:.3f} ms); written {out}")


CAN_TARGET_MS = 20.0


def _mirror(cfg, bridge, out, realtime, log_path, bus_cfg, brake) -> None:
    if cfg.perception != "camera" and (brake["no_tracker"] or brake["no_video"] or brake["latency"] != "fixed"):
        raise click.UsageError("--no-tracker, --no-video and --latency apply to --perception camera only")
    models = None
    if cfg.perception == "camera":
        from perception.errors import WeightsError
        from twin.sensors.perception import make_box3d, make_detector
        try:
            models = (make_detector(), make_box3d())
        except WeightsError as err:
            raise click.ClickException(str(err)) from None
    from twin.hil.mirror import run_mirror
    m = run_mirror(cfg, bridge, out, realtime=realtime, models=models, plots=not brake["no_plots"],
                   video=not brake["no_video"], log_path=log_path, channel=bus_cfg.channel)
    h = m["hil"]
    click.echo(f"final gap {m['final_gap_m']:.3f} m, collision {m['collision']}; {h['commands_mirrored']} commands "
               f"mirrored ({h['frames']['sent']} frames sent, {h['frames']['received']} received, "
               f"{h['frames']['malformed_total']} malformed), fail-safe: {h['failsafe_reason'] or 'none'}; "
               f"outputs in {out}/")


def _vehicle(cfg, bridge, out, log_path, bus_cfg, video, camera_device, duration, camera_lateral, camera_height,
             camera_pitch, camera_fovy, perception_deadline, brake) -> None:
    from controllers.dbw.errors import HilConfigError
    from twin.hil.vehicle_run import run_vehicle_cli
    try:
        s = run_vehicle_cli(cfg, bridge, out, log_path, bus_cfg, video, camera_device, duration,
                            dict(lateral_m=camera_lateral, height_m=camera_height, pitch_rad=camera_pitch,
                                 fovy_deg=camera_fovy), perception_deadline, tracker=not brake["no_tracker"])
    except HilConfigError as err:
        raise click.UsageError(str(err)) from None
    click.echo(f"vehicle run: {s['frames']} frames processed, {s['hil']['frames']['sent']} frames sent, "
               f"brake onset {s['brake_onset_time_s']}, fail-safe: {s['hil']['failsafe_reason'] or 'none'}; "
               f"outputs in {out}/", file=sys.stdout)
