"""The one run loop every scenario, evaluation and lock-step HIL run uses.

Rates are nested integer multiples of the physics step: the trace (logging) period is ``steps_per_trace``
physics steps and the control period ``traces_per_control`` trace periods. A camera or any other sensor
keeps its own rate inside the task (it is polled at the control or trace ticks and decides whether a frame
is due), so the loop itself never runs Python between physics steps: it batches ``steps_per_trace`` steps
into one :meth:`twin.sim.Twin.step` call, and the hooks cost per trace tick only.

One tick, in this order::

    state = twin.state()              # the named vehicle state, read once
    task.sense(t, state)              # every trace tick: derived quantities (gaps, lane pose, …)
    task.act(t, state)                # control ticks only: sensors → controllers → DBW command
    row = task.record(t, state)       # every trace tick: one trace row
    reason = task.end(t, state)       # end conditions; a string ends the run
    twin.step(steps_per_trace)        # unless the run ended or the trace is full

A twin with ``step_state(n)`` (:meth:`twin.sim.Twin.step_state`) does the step and the next tick's state read
in one call.

This is dm_control's task hooks (``before_step`` / ``after_step``) and highway-env's act / step split,
reduced to what a braking or lane run needs. End conditions shared by several runs are small callables
here (:class:`Standstill`, :func:`passed`).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from twin.vehicle.state import VehicleState

RATE_TOLERANCE = 1e-6
"""Largest relative mismatch for a period to count as an integer multiple of another."""


def _multiple(period_s: float, base_s: float, name: str, base_name: str) -> int:
    ratio = period_s / base_s
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > RATE_TOLERANCE:
        raise ValueError(f"{name}={period_s} must be an integer multiple of {base_name}={base_s}")
    return n


@dataclass(frozen=True)
class Rates:
    """The loop's nested rates.

    Parameters
    ----------
    timestep_s : float
        Physics step, s.
    trace_period_s : float
        Trace (logging) period, s: an integer multiple of ``timestep_s``.
    control_period_s : float
        Control period, s: an integer multiple of ``trace_period_s``.
    """

    timestep_s: float
    trace_period_s: float
    control_period_s: float
    steps_per_trace: int = field(init=False)
    traces_per_control: int = field(init=False)

    def __post_init__(self) -> None:
        for name in ("timestep_s", "trace_period_s", "control_period_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name}={v!r}: allowed range x > 0 s")
        object.__setattr__(self, "steps_per_trace",
                           _multiple(self.trace_period_s, self.timestep_s, "trace_period_s", "timestep_s"))
        object.__setattr__(self, "traces_per_control",
                           _multiple(self.control_period_s, self.trace_period_s, "control_period_s",
                                     "trace_period_s"))

    @property
    def steps_per_control(self) -> int:
        """Physics steps per control period."""
        return self.steps_per_trace * self.traces_per_control

    def trace_rows(self, duration_s: float) -> int:
        """Rows of a trace that covers ``duration_s`` (s): both ends included."""
        return int(math.ceil(duration_s / self.trace_period_s - 1e-9)) + 1


class Task:
    """The hooks of one run; subclass and override what the run needs (every hook defaults to nothing).

    ``columns`` names the trace columns :meth:`record` returns, in order.
    """

    columns: Sequence[str] = ()

    def sense(self, time_s: float, state: VehicleState) -> None:
        """Every trace tick, first: read what the other hooks need."""

    def act(self, time_s: float, state: VehicleState) -> None:
        """Control ticks only (the first tick is one): sensors, controllers, the DBW command."""

    def record(self, time_s: float, state: VehicleState) -> Sequence[float]:
        """Every trace tick: one trace row (``len(columns)`` numbers)."""
        return ()

    def end(self, time_s: float, state: VehicleState) -> Optional[str]:
        """Every trace tick, after :meth:`record`: the end reason, or None to go on."""
        return None

    def close(self) -> None:
        """Once, after the last tick, also when a hook raised (release renderers, files, buses)."""


@dataclass
class LoopResult:
    """What :func:`run_loop` returns."""

    trace: np.ndarray
    """One row per trace tick (``task.columns``); NaN where a hook left a value undefined."""
    end_reason: str
    """The reason :meth:`Task.end` gave, or ``"timeout"`` when the trace filled up."""
    ticks: int
    """Trace ticks run (rows of ``trace``)."""
    physics_wall_s: float
    """Wall-clock seconds spent in physics steps (with the state read that follows each batch)."""
    wall_s: float
    """Wall-clock seconds of the whole loop."""


def run_loop(twin, rates: Rates, task: Task, duration_s: float) -> LoopResult:
    """Run ``task`` on ``twin`` (already reset) for at most ``duration_s`` simulated seconds.

    Parameters
    ----------
    twin : twin.sim.Twin
        The simulated car; its physics step must equal ``rates.timestep_s``.
    rates : Rates
        Physics, trace and control rates.
    task : Task
        The run's hooks.
    duration_s : float
        Longest simulated time, s: the trace holds at most :meth:`Rates.trace_rows` rows and the run
        ends with ``"timeout"`` when it is full (the last row is not followed by a physics step).

    Returns
    -------
    LoopResult
    """
    if abs(twin.dt - rates.timestep_s) > 1e-12:
        raise ValueError(f"twin timestep {twin.dt} differs from timestep_s={rates.timestep_s}")
    wall0 = time.perf_counter()
    n_max = rates.trace_rows(duration_s)
    width = len(task.columns)
    rows = np.full((n_max, width), np.nan)
    per_control = rates.traces_per_control
    steps = rates.steps_per_trace
    physics_s = 0.0
    n = 0
    reason = "timeout"
    # the hooks and the twin's methods, looked up once (the loop's own cost is per trace tick); a twin with
    # ``step_state(n)`` (step, then the state, in one call: twin.sim.Twin) is stepped with it
    sense, act, record, end = task.sense, task.act, task.record, task.end
    read_state, clock = twin.state, time.perf_counter
    step_state = getattr(twin, "step_state", None)
    if step_state is None:
        step = twin.step

        def step_state(n: int):
            step(n)
            return read_state()
    try:
        state = read_state()
        while True:
            t = twin.time_s
            sense(t, state)
            if n % per_control == 0:
                act(t, state)
            if width:
                rows[n] = record(t, state)
            n += 1
            why = end(t, state)
            if why is not None:
                reason = why
                break
            if n >= n_max:
                break
            p0 = clock()
            state = step_state(steps)
            physics_s += clock() - p0
    finally:
        task.close()
    return LoopResult(rows[:n], reason, n, physics_s, time.perf_counter() - wall0)


STOPPED_SPEED_MPS = 0.02
"""Speed below which the car counts as stopped, m/s."""


class Standstill:
    """End condition: the car has stood still (|speed| < ``threshold_mps``) for ``hold_s`` seconds.

    ``stop_time_s`` is the first time it was seen stopped after the start (None until then).
    """

    def __init__(self, hold_s: float = 1.0, threshold_mps: float = STOPPED_SPEED_MPS) -> None:
        self.hold_s, self.threshold_mps = hold_s, threshold_mps
        self.stop_time_s: Optional[float] = None

    def __call__(self, time_s: float, speed_mps: float) -> Optional[str]:
        """``"stopped"`` once the hold is over, else None."""
        if self.stop_time_s is None and time_s > 0.0 and abs(speed_mps) < self.threshold_mps:
            self.stop_time_s = time_s
        if self.stop_time_s is not None and time_s - self.stop_time_s >= self.hold_s:
            return "stopped"
        return None


def passed(gap_m: float, car_length_m: float) -> Optional[str]:
    """End condition: ``"passed"`` once the sensor mount is more than a car length beyond the target."""
    return "passed" if gap_m < -car_length_m else None
