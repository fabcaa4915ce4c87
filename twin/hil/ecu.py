"""``twin ecu``: the twin plays the car on the DBW bus.

:class:`SimulatedEcu` consumes BrakeCmd / ThrottleCmd / SteeringCmd, applies them to the twin's physics and
publishes the reports every 20 ms, following the firmware's rules (``shared/reference/dataspeed_dbw_can.md``):

* **timeout** — a subsystem that received no valid command for ``command_timeout_s`` (100 ms) is disabled
  and reports TMOUT (WDCSRC 6/10/14) until its next command, which it then follows (EN of that frame);
* **watchdog** — a command whose COUNT equals the previous one (the counter stopped incrementing) latches a
  watchdog fault: FLTWDC in that subsystem's report, WDCSRC 4/8/12;
* **faults block enable** — while any fault is latched no subsystem enables (faults last until the ECU is
  reset: a power cycle);
* **driver override** — a scripted driver input (:class:`OverrideEvent`, e.g. brake pedal pressed at
  t = 3 s) latches OVERRIDE, which disables the whole system; the latch clears only once the driver has let
  go *and* a command brings an explicit enable (CLEAR set, or EN going from 0 to 1);
* effective enable of a subsystem = EN requested ∧ not timed out ∧ no fault ∧ no override.

While a subsystem is not enabled the twin gets the driver's input instead: the scripted pedal during an
override, otherwise released pedals and the wheel held straight. Malformed frames (unknown ID, wrong DLC,
out-of-range or unsupported values such as DECEL on the hybrid) are counted and logged, never applied.
"""
from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass, field
from typing import Optional

import can

from controllers.dbw import (
    CmdType,
    DbwCommand,
    PedalCommand,
    brake_pedal_from_torque,
    brake_torque_request_nm,
    throttle_pedal_from_fraction,
)
from controllers.dbw.codec import (brake_from_signals, decode_frame, encode_message, steering_from_signals,
                            throttle_from_signals)
from controllers.dbw.dbc import BRAKE_CMD, COMMAND_PERIOD_S, STEERING_CMD, THROTTLE_CMD
from controllers.dbw.errors import FRAME_ERROR_KINDS, CanFrameError, HilConfigError
from controllers.dbw.feedback import KPH_PER_MPS
from controllers.dbw.frame_log import FrameLog
from twin.loop import Rates

LOG = logging.getLogger("twin.hil")

SUBSYSTEMS = ("brake", "throttle", "steering")
SUBSYSTEM_OF_ID = {BRAKE_CMD: "brake", THROTTLE_CMD: "throttle", STEERING_CMD: "steering"}
WDC_BASE = {"brake": 4, "throttle": 8, "steering": 12}
"""WDCSRC of a subsystem's counter fault; +2 is its command timeout."""

OVERRIDE_KINDS = ("brake", "throttle", "steering")
DEFAULT_OVERRIDE_PEDAL = {"brake": 0.25, "throttle": 0.25, "steering": 0.0}
"""Driver pedal fraction of a scripted override when none is given (brake 0.25 ≈ 1150 N·m)."""

STATIONARY_SPEED_MPS = 0.02
"""Speed below which BrakeInfoReport says STATIONARY, m/s."""


@dataclass(frozen=True)
class OverrideEvent:
    """A scripted driver input.

    Parameters
    ----------
    kind : {"brake", "throttle", "steering"}
        What the driver touches.
    start_s : float
        When, s (ECU time: from the start of the run).
    duration_s : float
        How long the driver holds it, s.
    pedal : float
        Pedal fraction the driver presses (brake or throttle; 0–1), ignored for steering.
    """

    kind: str
    start_s: float
    duration_s: float = 0.5
    pedal: float = 0.25

    def __post_init__(self) -> None:
        if self.kind not in OVERRIDE_KINDS:
            raise HilConfigError(f"--override kind {self.kind!r}: allowed {', '.join(OVERRIDE_KINDS)}")
        if not (math.isfinite(self.start_s) and 0.0 <= self.start_s <= 3600.0):
            raise HilConfigError(f"--override start {self.start_s!r}: allowed range 0 ≤ t ≤ 3600 s")
        if not (math.isfinite(self.duration_s) and 0.0 < self.duration_s <= 3600.0):
            raise HilConfigError(f"--override duration {self.duration_s!r}: allowed range 0 < d ≤ 3600 s")
        if not (math.isfinite(self.pedal) and 0.0 <= self.pedal <= 1.0):
            raise HilConfigError(f"--override pedal {self.pedal!r}: allowed range 0 ≤ p ≤ 1")

    @classmethod
    def parse(cls, text: str) -> "OverrideEvent":
        """``KIND@START[:DURATION[:PEDAL]]``, e.g. ``brake@3.0`` or ``brake@3.0:0.5:0.3`` (s, s, fraction)."""
        m = re.fullmatch(r"\s*(\w+)@([^:]+)(?::([^:]+))?(?::([^:]+))?\s*", text)
        if m is None:
            raise HilConfigError(f"--override {text!r}: expected KIND@START[:DURATION[:PEDAL]], "
                                 f"e.g. brake@3.0 or brake@3.0:0.5:0.3")
        kind = m.group(1)
        try:
            nums = [float(g) for g in m.groups()[1:] if g is not None]
        except ValueError:
            raise HilConfigError(f"--override {text!r}: START, DURATION and PEDAL must be numbers") from None
        pedal = nums[2] if len(nums) > 2 else DEFAULT_OVERRIDE_PEDAL.get(kind, 0.0)
        return cls(kind, nums[0], nums[1] if len(nums) > 1 else 0.5, pedal)

    def active(self, time_s: float) -> bool:
        """Whether the driver holds this input at ``time_s``."""
        return self.start_s <= time_s < self.start_s + self.duration_s


@dataclass(frozen=True)
class EcuConfig:
    """Firmware timing of the simulated ECU.

    Parameters
    ----------
    command_timeout_s : float
        A subsystem without a valid command for this long is disabled and reports TMOUT, s (firmware: 0.1).
    report_period_s : float
        Report period, s (50 Hz).
    overrides : tuple of OverrideEvent
        Scripted driver inputs.
    """

    command_timeout_s: float = 0.1
    report_period_s: float = COMMAND_PERIOD_S
    overrides: tuple = ()

    def __post_init__(self) -> None:
        if not (0.02 <= self.command_timeout_s <= 1.0):
            raise HilConfigError(f"command_timeout_s={self.command_timeout_s!r}: allowed range [0.02, 1] s")
        if not (0.005 <= self.report_period_s <= 0.1):
            raise HilConfigError(f"report_period_s={self.report_period_s!r}: allowed range [0.005, 0.1] s")
        for ev in self.overrides:
            if not isinstance(ev, OverrideEvent):
                raise HilConfigError(f"overrides: {ev!r} is not an OverrideEvent")


@dataclass
class _Subsystem:
    en_requested: bool = False
    last_cmd_s: Optional[float] = None
    last_count: Optional[int] = None
    timed_out: bool = False
    counter_fault: bool = False
    pedal: PedalCommand = field(default_factory=PedalCommand)
    angle_rad: float = 0.0
    rate_rad_s: float = 0.0
    commands: int = 0


class SimulatedEcu:
    """The DBW firmware around a :class:`~twin.sim.Twin`.

    Per tick (the caller's clock): :meth:`poll` (commands in), :meth:`update` (rules, command to the twin),
    :meth:`publish` (reports out), :meth:`step_physics`. The caller resets and places the twin.

    Parameters
    ----------
    twin : Twin
        The physics; the ECU commands it and reads its state.
    bus : can.BusABC
        The DBW bus (its own Bus object: the bridge has another on the same channel).
    config : EcuConfig
        Timeout, report period, scripted overrides.
    log : FrameLog or None
        Every frame sent and received.
    """

    def __init__(self, twin, bus: Optional[can.BusABC], config: EcuConfig = EcuConfig(),
                 log: Optional[FrameLog] = None) -> None:
        self.twin, self.bus, self.config, self.log = twin, bus, config, log
        self.reset()

    def reset(self) -> None:
        """Power cycle: forget commands, faults and the override latch."""
        self.subs = {s: _Subsystem() for s in SUBSYSTEMS}
        self.override_latched = False
        self.driver_active: dict = {k: False for k in OVERRIDE_KINDS}
        self.received = 0
        self.sent = 0
        self.malformed = {k: 0 for k in FRAME_ERROR_KINDS}
        self.events: list[dict] = []
        self._last_speed: Optional[tuple[float, float]] = None
        self.accel_mps2 = 0.0
        self.applied = DbwCommand(enable=False)

    # ------------------------------------------------------------------ state
    @property
    def fault(self) -> bool:
        """Some fault is latched (blocks enable)."""
        return any(s.counter_fault for s in self.subs.values())

    def enabled(self, sub: str) -> bool:
        """Effective enable of one subsystem."""
        s = self.subs[sub]
        return s.en_requested and not s.timed_out and not self.fault and not self.override_latched

    def watchdog_source(self) -> int:
        """WDCSRC: the first active watchdog source (counter fault, then command timeout), 0 if none."""
        for name in SUBSYSTEMS:
            if self.subs[name].counter_fault:
                return WDC_BASE[name]
        for name in SUBSYSTEMS:
            if self.subs[name].timed_out:
                return WDC_BASE[name] + 2
        return 0

    def _event(self, time_s: float, event: str, detail: str) -> None:
        self.events.append({"time_s": float(time_s), "event": event, "detail": detail})
        LOG.warning("ECU %s at t=%.3f s: %s", event, time_s, detail)

    # ------------------------------------------------------------------ commands
    def handle(self, msg: can.Message, now_s: float) -> None:
        """Take one received frame (malformed ones are counted and logged, never applied)."""
        self.received += 1
        if self.log is not None:
            self.log.write(msg, now_s, is_rx=True)
        try:
            d = decode_frame(msg)
            name = SUBSYSTEM_OF_ID.get(d.frame_id)
            if name is None:
                return  # a report (another node) or a gear / turn-signal command: not modelled
            sig = d.signals
            if name == "brake":
                pedal, angle = brake_from_signals(sig), None
            elif name == "throttle":
                pedal, angle = throttle_from_signals(sig), None
            else:
                pedal, angle = None, steering_from_signals(sig)
        except CanFrameError as err:
            self.malformed[err.kind] += 1
            LOG.warning("ECU t=%.3f s malformed frame ignored: %s", now_s, err)
            return
        s = self.subs[name]
        count = int(sig["COUNT"])
        if s.last_count is not None and count == s.last_count and not s.counter_fault:
            s.counter_fault = True
            self._event(now_s, "watchdog_fault", f"{name} COUNT stayed at {count}: counter did not increment "
                                                 f"(FLTWDC, WDCSRC {WDC_BASE[name]})")
        s.last_count = count
        en = bool(sig["EN"])
        explicit = bool(sig["CLEAR"]) or (en and not s.en_requested)
        if self.override_latched and explicit and not any(self.driver_active.values()):
            self.override_latched = False
            self._event(now_s, "override_cleared", f"explicit enable on {name} after the driver let go")
        if s.timed_out:
            self._event(now_s, "timeout_cleared", f"{name} command received again")
        s.en_requested, s.last_cmd_s, s.timed_out = en, now_s, False
        s.commands += 1
        if pedal is not None:
            s.pedal = pedal
        else:
            s.angle_rad, s.rate_rad_s = angle

    def poll(self, now_s: float) -> int:
        """Handle every frame waiting on the bus; returns how many."""
        if self.bus is None:
            return 0
        n = 0
        while True:
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return n
            self.handle(msg, now_s)
            n += 1

    def update(self, now_s: float) -> DbwCommand:
        """Apply the timeout and override rules, then command the twin; returns the command applied."""
        for name, s in self.subs.items():
            if (s.last_cmd_s is not None and not s.timed_out
                    and now_s - s.last_cmd_s > self.config.command_timeout_s + 1e-9):
                s.timed_out, s.en_requested = True, False
                self._event(now_s, "timeout", f"no {name} command for {1e3 * (now_s - s.last_cmd_s):.0f} ms: "
                                              f"disabled, TMOUT (WDCSRC {WDC_BASE[name] + 2})")
        for kind in OVERRIDE_KINDS:
            self.driver_active[kind] = any(ev.kind == kind and ev.active(now_s) for ev in self.config.overrides)
        if any(self.driver_active.values()) and not self.override_latched:
            self.override_latched = True
            who = ", ".join(k for k, v in self.driver_active.items() if v)
            self._event(now_s, "override", f"driver input ({who}): whole system disabled until re-enabled")
        pedal_of = {ev.kind: ev.pedal for ev in self.config.overrides if ev.active(now_s)}
        brake = self.subs["brake"].pedal if self.enabled("brake") else PedalCommand()
        if "brake" in pedal_of:
            driver = PedalCommand(CmdType.PEDAL, pedal_of["brake"])
            if brake_torque_request_nm(driver) >= brake_torque_request_nm(brake):
                brake = driver
        throttle = self.subs["throttle"].pedal if self.enabled("throttle") else PedalCommand()
        if "throttle" in pedal_of and not self.enabled("throttle"):
            throttle = PedalCommand(CmdType.PEDAL, pedal_of["throttle"])
        st = self.subs["steering"]
        angle, rate = (st.angle_rad, st.rate_rad_s) if self.enabled("steering") else (0.0, 0.0)
        self.applied = DbwCommand(brake=brake, throttle=throttle, steering_wheel_angle_rad=angle,
                                  steering_rate_rad_s=rate, enable=any(self.enabled(s) for s in SUBSYSTEMS))
        self.twin.command(self.applied)
        return self.applied

    def step_physics(self, dt_s: float) -> None:
        """Advance the twin by ``dt_s`` (a whole number of physics steps)."""
        try:
            n = Rates(self.twin.dt, dt_s, dt_s).steps_per_trace
        except ValueError:
            raise ValueError(f"dt_s={dt_s!r} must be a positive multiple of the twin's timestep "
                             f"{self.twin.dt}") from None
        self.twin.step(n)

    # ------------------------------------------------------------------ reports
    def report_frames(self, now_s: float) -> list[can.Message]:
        """The reports of the current state (Brake, Throttle, Steering, WheelSpeed, Gear, BrakeInfo)."""
        state = self.twin.state()
        speed = state.speed_mps
        if self._last_speed is not None and now_s > self._last_speed[0]:
            self.accel_mps2 = (speed - self._last_speed[1]) / (now_s - self._last_speed[0])
        self._last_speed = (now_s, speed)
        act = self.twin.actuation
        wdc = self.watchdog_source()
        b, t, st = self.subs["brake"], self.subs["throttle"], self.subs["steering"]
        drv_b = self.driver_active["brake"]
        drv_t = self.driver_active["throttle"]
        ev_pedal = {ev.kind: ev.pedal for ev in self.config.overrides if ev.active(now_s)}
        brake_pc = brake_pedal_from_torque(brake_torque_request_nm(b.pedal)) if b.pedal.cmd_type else 0.0
        brake_po = brake_pedal_from_torque(act.brake_request_nm) if act.brake_request_nm > 0.0 else 0.0
        thr_pc = (t.pedal.value if t.pedal.cmd_type == CmdType.PEDAL
                  else throttle_pedal_from_fraction(t.pedal.value) if t.pedal.cmd_type else 0.0)
        thr_po = throttle_pedal_from_fraction(act.throttle_fraction) if act.throttle_fraction > 1e-6 else 0.0

        def flags(sub: str, s: _Subsystem) -> dict:
            return {"ENABLED": int(self.enabled(sub)), "OVERRIDE": int(self.override_latched),
                    "FLTWDC": int(s.counter_fault), "TMOUT": int(s.timed_out)}

        def clamp(v: float, lim: float) -> float:
            return max(-lim, min(lim, v))

        wheels = [clamp(w, 327.67) for w in state.wheel_speeds_rad_s]
        angle_deg = clamp(math.degrees(self.twin.steering_wheel_angle_rad), 1638.3)     # measured, not commanded
        return [
            encode_message("BrakeReport", {"PI": ev_pedal.get("brake", 0.0) if drv_b else 0.0, "PC": brake_pc,
                                           "PO": brake_po, "WDCSRC": wdc, "DRIVER": int(drv_b),
                                           **flags("brake", b)}, now_s),
            encode_message("ThrottleReport", {"PI": ev_pedal.get("throttle", 0.0) if drv_t else 0.0, "PC": thr_pc,
                                              "PO": thr_po, "WDCSRC": wdc, "DRIVER": int(drv_t),
                                              **flags("throttle", t)}, now_s),
            encode_message("SteeringReport", {"ANGLE": angle_deg,
                                              "CMD": clamp(math.degrees(st.angle_rad), 1638.3),
                                              "SPEED": min(abs(speed) * KPH_PER_MPS, 655.34),
                                              **flags("steering", st)}, now_s),
            encode_message("WheelSpeedReport", dict(zip(("FL", "FR", "RL", "RR"), wheels)), now_s),
            encode_message("GearReport", {"STATE": 4, "CMD": 0}, now_s),
            encode_message("BrakeInfoReport", {
                "BRK_TRQ_REQ": min(act.brake_request_nm, 16380.0), "BRK_TRQ_ACT": min(act.brake_torque_nm, 16380.0),
                "STATIONARY": int(abs(speed) < STATIONARY_SPEED_MPS),
                "ACCEL_OVER_GND": clamp(self.accel_mps2, 17.885)}, now_s),
        ]

    def publish(self, now_s: float) -> int:
        """Send the reports; returns how many went out (a send failure is logged, the ECU keeps running)."""
        frames = self.report_frames(now_s)
        n = 0
        for f in frames:
            if self.bus is not None:
                try:
                    self.bus.send(f)
                except can.CanError as err:
                    LOG.error("ECU t=%.3f s report send failed: %s", now_s, err)
                    continue
            if self.log is not None:
                self.log.write(f, now_s, is_rx=False)
            n += 1
        self.sent += n
        return n

    def summary(self) -> dict:
        """Counters, events, the final state (JSON-ready)."""
        return {"received": self.received, "sent": self.sent, "malformed": dict(self.malformed),
                "malformed_total": sum(self.malformed.values()), "events": list(self.events),
                "enabled": {s: self.enabled(s) for s in SUBSYSTEMS}, "override_latched": self.override_latched,
                "fault": self.fault, "watchdog_source": self.watchdog_source(),
                "timed_out": {s: self.subs[s].timed_out for s in SUBSYSTEMS},
                "commands": {s: self.subs[s].commands for s in SUBSYSTEMS}}
