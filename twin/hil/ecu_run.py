"""``twin ecu`` in real time: build the twin, run :class:`~twin.hil.ecu.SimulatedEcu` at 50 Hz on the wall
clock, write the ECU's counters, events and trace."""
from __future__ import annotations

import time
from contextlib import ExitStack
from pathlib import Path
from typing import Optional

import numpy as np

from twin.artifacts import atomic_output_dir, write_csv, write_json
from twin.hil.ecu import SUBSYSTEMS, EcuConfig, SimulatedEcu
from controllers.dbw.frame_log import FrameLog
from controllers.dbw.scheduler import Ticker
from twin.vehicle.actuation import S_BRAKE
from twin.vehicle.step import ST_MOUNT_X, ST_SPEED

ECU_TRACE_COLUMNS = ("time_s", "speed_mps", "true_gap_m", "brake_torque_nm", "brake_enabled", "throttle_enabled",
                     "steering_enabled", "override", "fault", "watchdog_source")
"""Columns of ``ecu_trace.csv`` (flags 0/1)."""


def run_ecu(ecu: SimulatedEcu, duration_s: float, ped_x_m: float, clock=None, realtime: bool = True,
            stop=None) -> np.ndarray:
    """Run the ECU for ``duration_s``: each 20 ms poll, update, publish, step; returns the trace rows.

    ``realtime`` ticks on the wall clock (absolute deadlines); otherwise as fast as possible. ``stop()``
    returning True ends the run early.
    """
    period = ecu.config.report_period_s
    ticker = Ticker(period) if realtime else None
    n = int(round(duration_s / period))
    rows = np.full((n, len(ECU_TRACE_COLUMNS)), np.nan)
    if ticker is not None:
        ticker.start()
    twin = ecu.twin
    k = 0
    for k in range(n):
        if ticker is not None:
            ticker.wait()
        t = k * period
        ecu.poll(t)
        ecu.update(t)
        ecu.publish(t)
        st = twin.read_state()
        rows[k] = (t, st[ST_SPEED], ped_x_m - st[ST_MOUNT_X], twin.actuation.state[S_BRAKE],
                   *(float(ecu.enabled(s)) for s in SUBSYSTEMS), float(ecu.override_latched), float(ecu.fault),
                   ecu.watchdog_source())
        ecu.step_physics(period)
        if stop is not None and stop():
            k += 1
            break
    else:
        k = n
    return rows[:k]


def run_ecu_realtime(bus, bus_cfg, ecfg: EcuConfig, speed_mps: float, pedestrian_distance_m: float, surface: str,
                     ideal: bool, duration_s: float, out: Optional[Path], log_path: Optional[Path]) -> dict:
    """The ``twin ecu`` command: returns the ECU summary (also written to ``OUT/ecu.json``)."""
    from twin.scene.pedestrian import Motion
    from twin.scenarios.braking import BrakeScenario, scene_for
    from twin.sim import Twin
    cfg = BrakeScenario(speed_mps=max(speed_mps, 1e-3), pedestrian_distance_m=pedestrian_distance_m,
                        stop_distance_m=0.0, surface=surface, ideal=ideal)
    twin = Twin(scene_for(cfg))
    twin.reset(speed_mps=speed_mps)
    mount0 = twin.mount_pos()
    ped_x = float(mount0[0] + pedestrian_distance_m)
    twin.pedestrians.set_motion(0, Motion(start=(ped_x, float(mount0[1])), heading_rad=0.0))
    twin.pedestrians.update(0.0)
    with ExitStack() as stack:
        tmp = stack.enter_context(atomic_output_dir(Path(out))) if out is not None else None
        if log_path is None and tmp is not None:
            log_path = tmp / "frames.log"
        log = stack.enter_context(FrameLog(log_path, bus_cfg.channel)) if log_path is not None else None
        ecu = SimulatedEcu(twin, bus, ecfg, log)
        t0 = time.perf_counter()
        try:
            rows = run_ecu(ecu, duration_s, ped_x, realtime=True)
        except KeyboardInterrupt:
            rows = np.zeros((0, len(ECU_TRACE_COLUMNS)))
        summary = {"duration_s": time.perf_counter() - t0, **ecu.summary()}
        if log is not None:
            log.close()
        if tmp is not None:
            write_csv(tmp / "ecu_trace.csv", ECU_TRACE_COLUMNS, rows)
            write_json(tmp / "ecu.json", summary)
    return summary
