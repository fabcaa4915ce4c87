"""Bridge + ECU back to back on one bus, lock-stepped in simulated time (deterministic, no sleeps).

One tick (20 ms): the ECU publishes the reports of the twin's state → the bridge reads them → the controller
computes a command from the reported speed → the bridge sends it → the ECU applies it → the twin steps
20 ms. This is the order of :func:`twin.scenarios.braking.run_brake` (state read, command, physics), so the
closed loop over the bus must stop where the plain twin run stops, up to the bus's quantisation
(speed 0.01 km/h, pedal 1/65535, torque 1 N·m).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from controllers.dbw import DbwCommand
from controllers.dbw.bridge import DbwBridge
from controllers.dbw.controller_node import BrakeTestController, OdometryRange, speed_hold_feedforward
from twin.hil.ecu import SimulatedEcu
from twin.scene.pedestrian import Motion
from twin.vehicle.actuation import S_BRAKE
from twin.vehicle.spec import LENGTH_M
from twin.vehicle.step import ST_MOUNT_X, ST_SPEED

STOPPED_SPEED_MPS = 0.02

CLOSED_LOOP_COLUMNS = ("time_s", "true_gap_m", "odometry_gap_m", "true_speed_mps", "reported_speed_mps",
                       "brake_torque_nm", "bridge_enabled", "ecu_brake_enabled")
"""Columns of :attr:`ClosedLoopRun.trace` (units in the names; enabled flags 0/1)."""


class LockStep:
    """Ticks a bridge and an ECU in simulated time.

    Parameters
    ----------
    bridge : DbwBridge
        The computer's side (its own Bus on the channel).
    ecu : SimulatedEcu
        The car's side (another Bus on the same channel).
    controller : callable
        ``controller(time_s, feedback) -> DbwCommand or None`` (None: produce nothing this tick).
    period_s : float
        Tick period, s.
    """

    def __init__(self, bridge: DbwBridge, ecu: SimulatedEcu,
                 controller: Callable[[float, object], Optional[DbwCommand]], period_s: float = 0.02) -> None:
        self.bridge, self.ecu, self.controller, self.period_s = bridge, ecu, controller, period_s
        self.time_s = 0.0
        self.bridge_paused: Callable[[float], bool] = lambda t: False
        self.n = 0

    def tick(self) -> None:
        """One 20 ms tick of both sides, then the physics."""
        t = self.time_s
        self.ecu.publish(t)
        self.bridge.poll(t)
        if not self.bridge_paused(t):
            try:
                cmd = self.controller(t, self.bridge.feedback)
            except Exception as err:  # the controller's failure is the bridge's fail-safe case
                self.bridge.fail(t, f"controller raised {type(err).__name__}: {err}")
                cmd = None
            if cmd is not None:
                self.bridge.submit(cmd, t)
            self.bridge.tick(t)
        self.ecu.poll(t)
        self.ecu.update(t)
        self.ecu.step_physics(self.period_s)
        self.n += 1
        self.time_s = self.n * self.period_s


@dataclass
class ClosedLoopRun:
    """Result of :func:`run_closed_loop`."""

    final_gap_m: float
    final_odometry_gap_m: float
    stop_time_s: Optional[float]
    brake_onset_time_s: Optional[float]
    end_reason: str
    trace: np.ndarray
    bridge: dict
    ecu: dict

    def column(self, name: str) -> np.ndarray:
        """One trace column by name."""
        return self.trace[:, CLOSED_LOOP_COLUMNS.index(name)]


def run_closed_loop(cfg, twin, bridge: DbwBridge, ecu: SimulatedEcu,
                    bridge_paused: Callable[[float], bool] = lambda t: False) -> ClosedLoopRun:
    """The paper's braking test over the bus: the ECU's twin is the car, the bridge side runs the controller.

    Parameters
    ----------
    cfg : BrakeScenario
        The scenario (``perception`` must be ``truth``: the bridge's range is odometry from the reports).
    twin : Twin
        Built for ``scene_for(cfg)`` (it is reset and the pedestrian placed as in ``run_brake``).
    bridge, ecu : DbwBridge, SimulatedEcu
        On two Bus objects of one channel; ``ecu.twin`` must be ``twin``.
    bridge_paused : callable
        ``bridge_paused(time_s)`` True: the bridge side skips that tick (fault injection).
    """
    if cfg.perception != "truth":
        raise ValueError(f"perception={cfg.perception!r}: the closed loop takes its range from odometry "
                         f"(allowed 'truth')")
    if ecu.twin is not twin:
        raise ValueError("ecu.twin must be the twin given")
    twin.reset(speed_mps=cfg.speed_mps)
    mount0 = twin.mount_pos()
    ped_x = float(mount0[0] + cfg.pedestrian_distance_m)
    ped_y = 0.0 if cfg.pedestrian_in_path else float(mount0[1])
    twin.pedestrians.set_motion(0, Motion(start=(ped_x, ped_y), heading_rad=0.0))
    twin.pedestrians.update(0.0)
    ecu.reset()
    veh = twin.config.vehicle
    ff = speed_hold_feedforward(cfg.speed_mps, twin.total_mass_kg, twin.wheel_radius_m,
                                veh.aero.drag_coeff_n_s2_m2, veh.tire.rolling_resistance,
                                veh.powertrain.max_wheel_torque_nm, cfg.ideal)
    node = BrakeTestController(cfg, twin.wheel_radius_m, ff)
    odo = OdometryRange(cfg.pedestrian_distance_m)
    last_meas = [None]

    def controller(t, fb):
        meas = odo.update(t, fb.speed_mps)
        last_meas[0] = meas
        if not math.isfinite(fb.speed_mps):
            return None
        return node.update(t, fb.speed_mps, meas)

    loop = LockStep(bridge, ecu, controller, cfg.control_period_s)
    loop.bridge_paused = bridge_paused
    rows = []
    stop_t = None
    end = "timeout"
    n_max = int(math.ceil(cfg.max_time_s / cfg.control_period_s)) + 1
    while True:
        t = loop.time_s
        state = twin.read_state()
        gap = ped_x - float(state[ST_MOUNT_X])
        speed = float(state[ST_SPEED])
        loop.tick()
        fb = bridge.feedback
        m = last_meas[0]
        rows.append((t, gap, m.distance_m if m is not None else math.nan, speed, fb.speed_mps,
                     float(twin.actuation.state[S_BRAKE]), float(bridge.enabled), float(ecu.enabled("brake"))))
        if stop_t is None and t > 0.0 and abs(speed) < STOPPED_SPEED_MPS:
            stop_t = t
        if stop_t is not None and t - stop_t >= 1.0:
            end = "stopped"
            break
        if gap < -LENGTH_M:
            end = "passed"
            break
        if loop.n >= n_max:
            break
    trace = np.array(rows, dtype=float).reshape(-1, len(CLOSED_LOOP_COLUMNS))
    return ClosedLoopRun(float(trace[-1, 1]), float(trace[-1, 2]), stop_t, node.onset_s, end, trace,
                         bridge.summary(), ecu.summary())
