"""Bridge and simulated ECU back to back on python-can virtual buses, lock-stepped in simulated time."""
import logging

import can
import numpy as np
import pytest

from controllers.dbw import CmdType, DbwCommand, PedalCommand
from controllers.dbw.bridge import BridgeConfig, DbwBridge
from twin.hil.closed_loop import LockStep, run_closed_loop
from controllers.dbw.codec import decode_frame
from twin.hil.ecu import EcuConfig, OverrideEvent, SimulatedEcu
from controllers.dbw.errors import HilConfigError
from controllers.dbw.frame_log import FrameLog
from twin.hil.logs import read_log
from twin.scenarios.braking import BrakeScenario, run_brake

HOLD = DbwCommand(brake=PedalCommand(CmdType.TORQUE, 800.0))


def _pair(paper_twin, buses, ecu_config=EcuConfig(), bridge_config=BridgeConfig(), log=None):
    paper_twin.reset(speed_mps=0.0)
    bridge = DbwBridge(buses[0], bridge_config, log=log)
    ecu = SimulatedEcu(paper_twin, buses[1], ecu_config)
    return bridge, ecu


def _run(loop, seconds):
    for _ in range(int(round(seconds / loop.period_s))):
        loop.tick()


def _sent(listener):
    out = []
    while (m := listener.recv(timeout=0.0)) is not None:
        out.append(m)
    return out


def test_closed_loop_over_the_bus_stops_at_the_plain_twin_gap(paper_twin, buses):
    cfg = BrakeScenario()
    plain = run_brake(cfg, paper_twin)
    plain_gap = float(plain.column("gap_m")[-1])
    bridge, ecu = _pair(paper_twin, buses)
    run = run_closed_loop(cfg, paper_twin, bridge, ecu)
    assert run.end_reason == "stopped"
    assert abs(run.final_gap_m - plain_gap) <= 0.25, (run.final_gap_m, plain_gap)
    assert abs(run.final_odometry_gap_m - run.final_gap_m) < 0.1
    assert run.bridge["failsafe_reason"] is None and run.bridge["frames"]["malformed_total"] == 0
    assert run.ecu["commands"]["brake"] == run.bridge["ticks"]
    assert np.all(run.column("ecu_brake_enabled")[1:] == 1.0)
    assert run.column("brake_torque_nm").max() > 1000.0           # it really braked through the bus
    assert run.brake_onset_time_s == pytest.approx(plain.brake_onset_time_s, abs=0.05)


def test_closed_loop_rows_run_on_the_lock_step_clock_and_steering_scenarios_are_refused(paper_twin, buses):
    bridge, ecu = _pair(paper_twin, buses)
    run = run_closed_loop(BrakeScenario(max_time_s=0.5), paper_twin, bridge, ecu)
    assert run.end_reason == "timeout" and run.stop_time_s is None
    assert run.column("time_s").tolist() == [k * 0.02 for k in range(26)]      # exact multiples, both ends
    assert run.bridge["ticks"] == 26 and run.ecu["commands"]["brake"] == 26
    for bad in ({"road": "curved", "lateral": "keep"}, {"lateral": "keep"}, {"perception": "noisy"}):
        with pytest.raises(ValueError, match=next(iter(bad)) if "perception" in bad else "lateral"):
            run_closed_loop(BrakeScenario(**bad), paper_twin, bridge, ecu)


def test_timeout_after_the_bridge_pauses_150_ms(paper_twin, buses):
    bridge, ecu = _pair(paper_twin, buses)
    loop = LockStep(bridge, ecu, lambda t, fb: HOLD)
    _run(loop, 0.5)
    assert ecu.enabled("brake") and bridge.feedback.enabled["brake"]
    loop.bridge_paused = lambda t: 0.5 <= t < 0.65
    _run(loop, 0.14)                        # up to t = 0.64 s: 140 ms without a command
    assert not ecu.enabled("brake") and ecu.subs["brake"].timed_out and ecu.watchdog_source() == 6
    _run(loop, 0.02)                        # the report of the timed-out state reaches the bridge
    fb = bridge.feedback
    assert fb.timeout["brake"] and not fb.enabled["brake"] and fb.watchdog_source == 6
    assert any(e["event"] == "timeout" for e in ecu.events)
    _run(loop, 0.1)                         # commands resume with EN: the subsystem follows them again
    assert ecu.enabled("brake") and not bridge.feedback.timeout["brake"]


def test_a_pause_shorter_than_100_ms_is_not_a_timeout(paper_twin, buses):
    bridge, ecu = _pair(paper_twin, buses)
    loop = LockStep(bridge, ecu, lambda t, fb: HOLD)
    loop.bridge_paused = lambda t: 0.2 <= t < 0.28     # 80 ms
    _run(loop, 0.6)
    assert ecu.enabled("brake") and not any(e["event"] == "timeout" for e in ecu.events)


def test_counter_that_stops_incrementing_is_a_watchdog_fault_that_blocks_enable(paper_twin, buses):
    bridge, ecu = _pair(paper_twin, buses)
    loop = LockStep(bridge, ecu, lambda t, fb: HOLD)
    _run(loop, 0.2)
    assert ecu.enabled("brake")
    stuck = bridge.counts[0x060]

    def stuck_counter(t, fb):
        bridge.counts[0x060] = stuck           # a broken sender: the same COUNT every frame
        return HOLD
    loop.controller = stuck_counter
    _run(loop, 0.1)
    assert ecu.fault and ecu.subs["brake"].counter_fault and ecu.watchdog_source() == 4
    assert not any(ecu.enabled(s) for s in ("brake", "throttle", "steering"))
    fb = bridge.feedback
    assert fb.fault["brake"] and not fb.any_enabled
    loop.controller = lambda t, fb: HOLD       # the counter works again and the bridge re-enables …
    bridge.enable(loop.time_s)
    _run(loop, 0.2)
    assert not ecu.enabled("brake") and bridge.feedback.fault["brake"]   # … but the fault blocks enable


def test_driver_override_disables_until_an_explicit_re_enable(paper_twin, buses):
    ecfg = EcuConfig(overrides=(OverrideEvent.parse("brake@0.5:0.3:0.3"),))
    bridge, ecu = _pair(paper_twin, buses, ecu_config=ecfg)
    listener = buses[2]
    loop = LockStep(bridge, ecu, lambda t, fb: HOLD)
    _run(loop, 0.5)
    assert bridge.enabled and ecu.enabled("brake")
    _run(loop, 0.06)
    assert ecu.override_latched and not ecu.enabled("brake")
    assert bridge.override_latched and not bridge.enabled
    assert any(e["event"] == "override" for e in bridge.events)
    _sent(listener)
    _run(loop, 0.5)                            # the driver lets go at 0.8 s: still disabled, no EN sent
    frames = [decode_frame(m) for m in _sent(listener) if m.arbitration_id in (0x060, 0x062, 0x064)]
    assert frames and all(f.signals["EN"] == 0 for f in frames)
    assert ecu.override_latched and not ecu.enabled("brake")
    bridge.enable(loop.time_s)                 # explicit re-enable: CLEAR + EN
    _run(loop, 0.1)
    assert not ecu.override_latched and ecu.enabled("brake") and bridge.enabled
    assert bridge.feedback.enabled["brake"] and not bridge.feedback.override["brake"]


def test_driver_brake_during_override_reaches_the_physics(paper_twin, buses):
    ecfg = EcuConfig(overrides=(OverrideEvent("brake", 0.2, 1.0, 0.3),))
    bridge, ecu = _pair(paper_twin, buses, ecu_config=ecfg)
    loop = LockStep(bridge, ecu, lambda t, fb: DbwCommand())
    _run(loop, 0.6)
    assert ecu.applied.brake == PedalCommand(CmdType.PEDAL, 0.3)
    assert paper_twin.actuation.brake_torque_nm > 1000.0     # the driver's ≈ 2200 N·m


def test_malformed_frames_are_counted_and_logged_never_a_crash(paper_twin, buses, tmp_path, caplog):
    log = FrameLog(tmp_path / "frames.asc")
    bridge, ecu = _pair(paper_twin, buses, log=log)
    injector = buses[2]
    loop = LockStep(bridge, ecu, lambda t, fb: HOLD)
    bad = [can.Message(arbitration_id=0x060, data=bytes(5), is_extended_id=False),            # DLC
           can.Message(arbitration_id=0x065, data=bytes(3), is_extended_id=False),            # DLC
           can.Message(arbitration_id=0x3FF, data=bytes(8), is_extended_id=False),            # unknown ID
           can.Message(arbitration_id=0x060, data=bytes([0xFF, 0xFF, 0x30, 1, 0, 0, 0, 1]),
                       is_extended_id=False),                                                  # 65535 N·m
           can.Message(arbitration_id=0x062, data=bytes([0, 0, 0x70, 1, 0, 0, 0, 1]),
                       is_extended_id=False),                                                  # CMD_TYPE 7
           can.Message(arbitration_id=0x060, data=bytes([0x10, 0, 0x60, 1, 0, 0, 0, 9]),
                       is_extended_id=False)]                                                  # DECEL: unsupported
    with caplog.at_level(logging.WARNING, logger="twin.hil"):
        _run(loop, 0.1)
        for m in bad:
            injector.send(m)
        _run(loop, 0.1)
    log.close()
    assert ecu.malformed == {"unknown_id": 1, "dlc": 2, "out_of_range": 2, "unsupported": 1, "format": 0}
    assert bridge.counters.malformed["dlc"] == 2 and bridge.counters.malformed["unknown_id"] == 1
    assert ecu.enabled("brake") and not ecu.fault               # never applied, nothing broke
    assert ecu.applied.brake == HOLD.brake
    assert sum("malformed frame ignored" in r.message for r in caplog.records) == 5 + 6  # bridge + ECU
    logged = [m.arbitration_id for m in read_log(tmp_path / "frames.asc")]
    assert 0x3FF in logged


class _FailingBus(can.BusABC):
    """A virtual bus whose sends fail for a while (a driver error / bus-off)."""

    def __init__(self, channel, fail_from, fail_until):
        super().__init__(channel=channel)
        self.inner = can.Bus(interface="virtual", channel=channel)
        self.calls = 0
        self.fail_from, self.fail_until = fail_from, fail_until
        self.channel_info = "failing virtual"

    def send(self, msg, timeout=None):
        self.calls += 1
        if self.fail_from <= self.calls < self.fail_until:
            raise can.CanOperationError("bus-off (injected)")
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout):
        return self.inner.recv(timeout), False

    def shutdown(self):
        self.inner.shutdown()
        super().shutdown()


def test_a_send_failure_makes_the_bridge_fail_safe(paper_twin, channel):
    bus = _FailingBus(channel, fail_from=31, fail_until=34)
    ecu_bus = can.Bus(interface="virtual", channel=channel)
    try:
        paper_twin.reset(speed_mps=0.0)
        bridge, ecu = DbwBridge(bus), SimulatedEcu(paper_twin, ecu_bus)
        loop = LockStep(bridge, ecu, lambda t, fb: HOLD)
        _run(loop, 0.2)                         # 10 ticks × 3 frames
        assert ecu.enabled("brake")
        _run(loop, 0.04)
        assert bridge.failsafe_reason and "send failure" in bridge.failsafe_reason
        assert not bridge.enabled and bridge.counters.send_failures >= 1
        _run(loop, 0.1)                         # the bus works again: frames flow with EN = 0
        assert not any(ecu.enabled(s) for s in ("brake", "throttle", "steering"))
        assert ecu.applied.brake == PedalCommand()
        assert any(e["event"] == "fail_safe" for e in bridge.events)
    finally:
        bus.shutdown()
        ecu_bus.shutdown()


def test_controller_stopping_or_raising_makes_the_bridge_drop_en(paper_twin, buses):
    bridge, ecu = _pair(paper_twin, buses)
    loop = LockStep(bridge, ecu, lambda t, fb: HOLD if t < 0.3 else None)
    _run(loop, 0.3)
    assert bridge.enabled
    _run(loop, 0.12)
    assert not bridge.enabled and "deadline" in bridge.failsafe_reason
    _run(loop, 0.04)
    assert not ecu.enabled("brake")

    bridge2, ecu2 = _pair(paper_twin, buses)

    def boom(t, fb):
        if t >= 0.2:
            raise RuntimeError("perception crashed")
        return HOLD
    loop2 = LockStep(bridge2, ecu2, boom)
    _run(loop2, 0.3)
    assert "perception crashed" in bridge2.failsafe_reason and not ecu2.enabled("brake")


def test_en_only_while_enabled_and_count_increments_every_frame(paper_twin, buses):
    bridge, ecu = _pair(paper_twin, buses)
    listener = buses[2]
    loop = LockStep(bridge, ecu, lambda t, fb: HOLD)
    _run(loop, 6.0)                             # 300 ticks: COUNT wraps past 255
    bridge.disable(loop.time_s)
    _run(loop, 0.1)
    brake = [decode_frame(m).signals for m in _sent(listener) if m.arbitration_id == 0x060]
    counts = [int(s["COUNT"]) for s in brake]
    assert all((b - a) % 256 == 1 for a, b in zip(counts, counts[1:])) and len(counts) == 305
    assert [s["EN"] for s in brake[:300]] == [1] * 300 and [s["EN"] for s in brake[300:]] == [0] * 5
    assert all(s["CMD_TYPE"] == 3 and s["PCMD"] == 800 for s in brake[:300])


def test_override_script_is_validated():
    assert OverrideEvent.parse("brake@3") == OverrideEvent("brake", 3.0, 0.5, 0.25)
    for bad, needle in (("clutch@1", "kind"), ("brake", "KIND@START"), ("brake@x", "numbers"),
                        ("brake@1:0", "duration"), ("brake@1:1:2", "pedal")):
        with pytest.raises(HilConfigError, match=needle):
            OverrideEvent.parse(bad)
