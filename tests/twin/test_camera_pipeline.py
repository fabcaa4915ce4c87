"""The pipelined camera loop: frame k detected on a background thread while frame k+1 is rendered, with the
same measurements at the same simulation times as the sequential loop, byte for byte in the outputs."""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from perception.pipeline import FrameResult
from perception.tracking.tracker import EgoPose, TrackEstimate
from twin.sensors.camera_range import CameraRange, CameraRangeParams


class _SlowPipeline:
    """One confirmed track whose range depends on the frame's pixels and on the frames before (like a
    tracker's state); each step sleeps, so the pipelined loop really runs it while the caller goes on."""

    tracker = object()

    def __init__(self) -> None:
        self.threads: list[str] = []
        self.total = 0.0

    def process(self, rgb, stamp_s, ego):
        self.threads.append(threading.current_thread().name)
        time.sleep(0.004)
        self.total += float(rgb[0, 0, 0])          # state carried from frame to frame, in frame order
        rng = 15.0 + 0.01 * self.total - ego.x_m
        tr = TrackEstimate(0, stamp_s, rng, -1.4, math.hypot(rng, 1.4), -8.0, -8.0, 0.04, 0.1, 0.04, 0.1)
        return FrameResult(stamp_s, [], [tr], {"detector_ms": 1.0})


def _drive(pipelined: bool, latency_s: float = 0.10, rate_hz: float = 15.0):
    """Poll a camera range source at 50 Hz for 2 s of a car moving at 8 m/s; what the controller got."""
    state = {"t": 0.0, "k": 0}

    def render():
        state["k"] += 1
        return np.full((2, 2, 3), state["k"] % 7, np.uint8)

    pipe = _SlowPipeline()
    captured = []
    src = CameraRange(pipe, render=render, pose=lambda: EgoPose(8.0 * state["t"], 0.0, 0.0, 8.0), mount_x_m=0.3,
                      params=CameraRangeParams(rate_hz=rate_hz, fixed_latency_s=latency_s),
                      on_capture=lambda t: captured.append(t) or {"t": t}, pipelined=pipelined)
    got = []
    for k in range(101):
        state["t"] = k * 0.02
        m = src.poll(state["t"])
        got.append(None if m is None else (m.stamp_s, m.distance_m, m.variance_m2, m.range_rate_mps))
    src.drain()
    return got, src, pipe, captured


@pytest.mark.parametrize("latency_s", [0.10, 0.0, 0.033])
def test_the_pipelined_loop_delivers_what_the_sequential_loop_delivers_at_the_same_ticks(latency_s):
    seq, s_src, s_pipe, s_cap = _drive(False, latency_s)
    pip, p_src, p_pipe, p_cap = _drive(True, latency_s)
    assert any(m is not None for m in seq)
    assert pip == seq                                           # same measurement at every control tick
    assert [f.stamp_s for f in p_src.frames] == [f.stamp_s for f in s_src.frames] == p_src.captures == p_cap
    assert [f.context for f in p_src.frames] == [{"t": t} for t in s_cap]
    assert set(s_pipe.threads) == {threading.current_thread().name}
    assert set(p_pipe.threads) == {"camera-perception_0"}     # the steps ran on the background thread
    assert p_src._executor is None and not p_src._pending      # drained and stopped


def test_the_measured_latency_model_stays_sequential():
    pipe = _SlowPipeline()
    src = CameraRange(pipe, render=lambda: np.ones((2, 2, 3), np.uint8), pose=lambda: EgoPose(0, 0, 0, 8.0),
                      mount_x_m=0.3, params=CameraRangeParams(latency="measured"), pipelined=True)
    for k in range(20):
        src.poll(k * 0.02)
    assert set(pipe.threads) == {threading.current_thread().name} and src._executor is None


def test_an_error_in_a_background_step_reaches_the_run():
    class Broken(_SlowPipeline):
        def process(self, rgb, stamp_s, ego):
            raise RuntimeError("detector failed")

    src = CameraRange(Broken(), render=lambda: np.ones((2, 2, 3), np.uint8), pose=lambda: EgoPose(0, 0, 0, 8.0),
                      mount_x_m=0.3, params=CameraRangeParams(fixed_latency_s=0.1), pipelined=True)
    with pytest.raises(RuntimeError, match="detector failed"):
        for k in range(20):
            src.poll(k * 0.02)
    src._pending.clear()
    src.drain()


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_the_paper_camera_run_writes_the_same_trace_and_perception_csv_pipelined(tmp_path):
    from twin.scenarios.braking import BrakeScenario
    from twin.scenarios.outputs import run_and_write
    cfg = BrakeScenario(perception="camera")
    for mode in (False, True):
        run_and_write(cfg, tmp_path / str(mode), plots=False, video=False, pipelined=mode)
    for name in ("trace.csv", "perception.csv"):
        assert (tmp_path / "False" / name).read_bytes() == (tmp_path / "True" / name).read_bytes(), name


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_a_cpna_camera_run_is_the_same_pipelined_as_sequential(tmp_path, monkeypatch):
    """The NCAP runner's camera (its frames' travel, the false-activation attribution) gives the same trace and
    the same metrics and verdict but for the wall-clock keys; the loop follows the thread budget."""
    import json
    from perception.threads import THREADS_ENV
    from twin.bench.sweep import CAMERA_PARAMS, CAMERA_SCENARIO
    from twin.scenarios.ncap.runner import run_concrete
    runs = {}
    for budget in ("1", "2"):                                  # 1 thread: sequential; 2: pipelined
        monkeypatch.setenv(THREADS_ENV, budget)
        out = tmp_path / budget
        out.mkdir()
        run_concrete(CAMERA_SCENARIO, dict(CAMERA_PARAMS), perception="camera", seed=1, out=out)
        runs[budget] = out
    assert (runs["1"] / "trace.csv").read_bytes() == (runs["2"] / "trace.csv").read_bytes()
    timing = ("wall_time_s", "camera_median_detector_ms", "camera_median_render_ms")
    a, b = (json.loads((runs[k] / "metrics.json").read_text()) for k in ("1", "2"))
    assert {k: v for k, v in a.items() if k not in timing} == {k: v for k, v in b.items() if k not in timing}
    assert a["camera_frames"] > 50 and a["false_activation_detail"]
    assert (runs["1"] / "verdict.json").read_bytes() == (runs["2"] / "verdict.json").read_bytes()
