"""Bridge + ECU back to back on one bus, lock-stepped in simulated time (deterministic, no sleeps).

One tick (20 ms): the ECU publishes the reports of the twin's state → the bridge reads them → the controller
computes a command from the reported speed → the bridge sends it → the ECU applies it → the twin steps
20 ms. :func:`run_closed_loop` runs these ticks on the one run loop (:func:`twin.loop.run_loop`, trace
period = control period) with the braking run's pedestrian placement, controller and end conditions
(:mod:`twin.scenarios.braking`), so the closed loop over the bus must stop where the plain twin run stops,
up to the bus's quantisation (speed 0.01 km/h, pedal 1/65535, torque 1 N·m).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from controllers.dbw import DbwCommand
from controllers.dbw.bridge import DbwBridge
from controllers.dbw.controller_node import OdometryRange
from controllers.longitudinal import RangeMeasurement
from twin.hil.ecu import SimulatedEcu
from twin.loop import STOPPED_SPEED_MPS, Rates, Standstill, Task, passed, run_loop
from twin.scenarios.braking import STANDSTILL_HOLD_S, PlacedPedestrian, brake_test_controller, place_pedestrian
from twin.vehicle.spec import LENGTH_M
from twin.vehicle.state import VehicleState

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
        """One 20 ms tick of both sides (:meth:`exchange`), then the physics; the clock advances one period."""
        self.exchange(self.time_s)
        self.ecu.step_physics(self.period_s)
        self.n += 1
        self.time_s = self.n * self.period_s

    def exchange(self, t: float) -> None:
        """Both sides' part of the tick at bus time ``t`` (s), up to the ECU applying the command; no physics."""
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


class ClosedLoopTask(Task):
    """The hooks of the closed loop: each control tick is one :meth:`LockStep.exchange`, the run loop steps the
    physics between ticks.

    The bus runs on the lock-step clock (tick index × period, exactly as :meth:`LockStep.tick` counts it); the
    trace and the end conditions use that clock too.

    Parameters
    ----------
    lock : LockStep
        Bridge, ECU and the bridge side's controller.
    twin : Twin
        The ECU's twin (reset, pedestrian placed).
    pedestrian : PlacedPedestrian
        Where the pedestrian stands (a straight road: gaps in x).
    """

    columns = CLOSED_LOOP_COLUMNS

    def __init__(self, lock: LockStep, twin, pedestrian: PlacedPedestrian) -> None:
        self.lock, self.twin, self.ped = lock, twin, pedestrian
        self.standstill = Standstill(STANDSTILL_HOLD_S, STOPPED_SPEED_MPS)
        self.measurement: Optional[RangeMeasurement] = None
        """The bridge side's latest odometry range (set by its controller)."""
        self.ticks = 0
        self.bus_time_s = 0.0
        self.gap_m = math.nan

    def sense(self, time_s: float, state: VehicleState) -> None:
        """This tick's bus time and the true gap (sensor mount to the pedestrian's centre)."""
        self.bus_time_s = self.ticks * self.lock.period_s
        self.ticks += 1
        self.gap_m = self.ped.x_m - state.mount_x_m

    def act(self, time_s: float, state: VehicleState) -> None:
        """Reports → bridge → controller → command → ECU (the twin latches it)."""
        self.lock.exchange(self.bus_time_s)

    def record(self, time_s: float, state: VehicleState) -> tuple:
        """One row of :data:`CLOSED_LOOP_COLUMNS`."""
        lock, m = self.lock, self.measurement
        return (self.bus_time_s, self.gap_m, m.distance_m if m is not None else math.nan, state.speed_mps,
                lock.bridge.feedback.speed_mps, self.twin.actuation.brake_torque_nm, float(lock.bridge.enabled),
                float(lock.ecu.enabled("brake")))

    def end(self, time_s: float, state: VehicleState) -> Optional[str]:
        """1 s of standstill, or the car passed the pedestrian (the braking run's end conditions but contact)."""
        return self.standstill(self.bus_time_s, state.speed_mps) or passed(self.gap_m, LENGTH_M)


def run_closed_loop(cfg, twin, bridge: DbwBridge, ecu: SimulatedEcu,
                    bridge_paused: Callable[[float], bool] = lambda t: False) -> ClosedLoopRun:
    """The paper's braking test over the bus: the ECU's twin is the car, the bridge side runs the controller.

    Parameters
    ----------
    cfg : BrakeScenario
        The scenario (``perception`` must be ``truth``: the bridge's range is odometry from the reports; a
        straight road without lane keeping: the bridge side does not steer).
    twin : Twin
        Built for ``scene_for(cfg)`` (it is reset and the pedestrian placed as in ``run_brake``).
    bridge, ecu : DbwBridge, SimulatedEcu
        On two Bus objects of one channel; ``ecu.twin`` must be ``twin``.
    bridge_paused : callable
        ``bridge_paused(time_s)`` True: the bridge side skips that tick (fault injection).

    Returns
    -------
    ClosedLoopRun
        One trace row per 20 ms tick; in each row every column is the value at the row's time (the brake
        torque before that tick's physics).
    """
    if cfg.perception != "truth":
        raise ValueError(f"perception={cfg.perception!r}: the closed loop takes its range from odometry "
                         f"(allowed 'truth')")
    if cfg.road != "straight" or cfg.lateral != "none":
        raise ValueError(f"road={cfg.road!r}, lateral={cfg.lateral!r}: the closed loop does not steer "
                         f"(allowed road 'straight', lateral 'none')")
    if ecu.twin is not twin:
        raise ValueError("ecu.twin must be the twin given")
    twin.reset(speed_mps=cfg.speed_mps)
    pedestrian = place_pedestrian(twin, cfg)
    ecu.reset()
    node = brake_test_controller(twin, cfg)
    odo = OdometryRange(cfg.pedestrian_distance_m)

    def controller(t, fb):
        task.measurement = odo.update(t, fb.speed_mps)
        if not math.isfinite(fb.speed_mps):
            return None
        return node.update(t, fb.speed_mps, task.measurement)

    lock = LockStep(bridge, ecu, controller, cfg.control_period_s)
    lock.bridge_paused = bridge_paused
    task = ClosedLoopTask(lock, twin, pedestrian)
    loop = run_loop(twin, Rates(cfg.timestep_s, cfg.control_period_s, cfg.control_period_s), task, cfg.max_time_s)
    trace = loop.trace
    return ClosedLoopRun(float(trace[-1, 1]), float(trace[-1, 2]), task.standstill.stop_time_s, node.onset_s,
                         loop.end_reason, trace, bridge.summary(), ecu.summary())
