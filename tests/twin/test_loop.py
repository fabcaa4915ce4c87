"""The run loop: nested rates, hook order, end conditions (a stand-in twin: no physics needed)."""
import numpy as np
import pytest

from twin.loop import Rates, Standstill, Task, passed, run_loop
from twin.vehicle.state import VehicleState
from twin.vehicle.step import N_STATE_FIELDS, ST_SPEED


class FakeTwin:
    """Counts physics steps; speed falls by 1 m/s per simulated second."""

    def __init__(self, dt=0.002, speed=2.0):
        self.dt, self.time_s, self.steps = dt, 0.0, 0
        self._v = np.zeros(N_STATE_FIELDS)
        self._v[ST_SPEED] = speed

    def step(self, n):
        self.steps += n
        self.time_s += n * self.dt
        self._v[ST_SPEED] = max(0.0, self._v[ST_SPEED] - n * self.dt)

    def state(self):
        return VehicleState(self._v)


class Recorder(Task):
    columns = ("time_s", "speed_mps", "acted")

    def __init__(self, stop=None):
        self.calls, self.acted, self.stop, self.closed = [], 0.0, stop, False

    def sense(self, t, state):
        self.calls.append(("sense", round(t, 6)))
        self.acted = 0.0

    def act(self, t, state):
        self.calls.append(("act", round(t, 6)))
        self.acted = 1.0

    def record(self, t, state):
        return (t, state.speed_mps, self.acted)

    def end(self, t, state):
        return self.stop(t, state.speed_mps) if self.stop else None

    def close(self):
        self.closed = True


def test_rates_must_nest():
    r = Rates(0.002, 0.01, 0.02)
    assert (r.steps_per_trace, r.traces_per_control, r.steps_per_control) == (5, 2, 10)
    with pytest.raises(ValueError, match="trace_period_s=0.003 must be an integer multiple of timestep_s"):
        Rates(0.002, 0.003, 0.006)
    with pytest.raises(ValueError, match="control_period_s=0.015"):
        Rates(0.002, 0.01, 0.015)
    with pytest.raises(ValueError, match="timestep_s"):
        Rates(float("nan"), 0.01, 0.02)


def test_act_runs_at_the_control_rate_and_rows_at_the_trace_rate():
    twin, task = FakeTwin(), Recorder()
    res = run_loop(twin, Rates(0.002, 0.01, 0.02), task, duration_s=0.1)
    assert res.end_reason == "timeout" and res.ticks == 11 and res.trace.shape == (11, 3)
    np.testing.assert_allclose(res.trace[:, 0], np.arange(11) * 0.01, atol=1e-12)
    assert res.trace[:, 2].tolist() == [1.0, 0.0] * 5 + [1.0]
    assert twin.steps == 10 * 5          # no step after the last row
    assert task.calls[:3] == [("sense", 0.0), ("act", 0.0), ("sense", 0.01)]
    assert task.closed


def test_standstill_ends_the_run_after_the_hold():
    task = Recorder(stop=Standstill(hold_s=1.0))
    res = run_loop(FakeTwin(speed=0.5), Rates(0.002, 0.01, 0.02), task, duration_s=60.0)
    assert res.end_reason == "stopped"
    assert task.stop.stop_time_s == pytest.approx(0.49, abs=0.011)
    assert res.trace[-1, 0] == pytest.approx(task.stop.stop_time_s + 1.0, abs=1e-9)


def test_close_runs_when_a_hook_raises():
    class Boom(Recorder):
        def act(self, t, state):
            raise RuntimeError("controller failed")
    task = Boom()
    with pytest.raises(RuntimeError):
        run_loop(FakeTwin(), Rates(0.002, 0.01, 0.02), task, duration_s=1.0)
    assert task.closed


def test_passed_and_timestep_mismatch():
    assert passed(-5.0, 4.9) == "passed" and passed(-4.0, 4.9) is None
    with pytest.raises(ValueError, match="differs from timestep_s"):
        run_loop(FakeTwin(dt=0.001), Rates(0.002, 0.01, 0.02), Recorder(), 1.0)
