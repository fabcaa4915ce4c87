"""Thread budgets (``perception.threads``): the share of cores, the environment, and results that do not move."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from perception.threads import (LIBRARY_ENV, THREADS_ENV, apply_thread_budget, split_cores, thread_budget,
                                usable_cpus)

REPO = Path(__file__).resolve().parents[2]


def test_split_cores_gives_each_worker_its_share_and_never_less_than_one():
    assert split_cores(1, cores=2) == 2 and split_cores(2, cores=2) == 1 and split_cores(4, cores=2) == 1
    assert split_cores(3, cores=16) == 5
    assert split_cores(1) == usable_cpus() == len(os.sched_getaffinity(0))
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="workers"):
            split_cores(bad)
    with pytest.raises(ValueError, match="cores"):
        split_cores(1, cores=0)


def test_the_budget_sets_the_libraries_environment_and_torch(monkeypatch):
    for k in (THREADS_ENV, *LIBRARY_ENV):
        monkeypatch.delenv(k, raising=False)
    assert thread_budget() == usable_cpus()
    import torch
    before = torch.get_num_threads()
    try:
        rec = apply_thread_budget(1)
        assert thread_budget() == 1 and torch.get_num_threads() == 1 and rec["torch_threads"] == 1
        assert os.environ["OMP_NUM_THREADS"] == "1" and os.environ["LP_NUM_THREADS"] == "0"
        apply_thread_budget(3)
        assert os.environ["LP_NUM_THREADS"] == "3" and thread_budget() == 3
    finally:
        torch.set_num_threads(before)
    monkeypatch.setenv(THREADS_ENV, "zero")            # unreadable: every usable core
    assert thread_budget() == usable_cpus()
    for bad in (0, 1025, 2.0, None):
        with pytest.raises(ValueError, match="threads"):
            apply_thread_budget(bad)


@pytest.mark.slow
def test_the_shipped_detector_gives_bit_identical_outputs_with_one_thread_and_with_two():
    """Why a sweep's table does not depend on its worker count: the session's sums are not split by threads."""
    import cv2
    from perception.detection.ssd_person import SsdPersonDetector
    cap = cv2.VideoCapture(str(REPO / "assets" / "real" / "vtest.avi"))
    ok, bgr = cap.read()
    cap.release()
    assert ok
    rgb = np.ascontiguousarray(cv2.resize(bgr, (640, 360))[:, :, ::-1])
    weights = REPO / "assets" / "weights" / "ssdlite_person.onnx"
    one, two = (SsdPersonDetector(weights, threads=n).raw(rgb) for n in (1, 2))
    assert len(one) == len(two)
    for a, b in zip(one, two):
        assert a.shape == b.shape and a.size > 0 and np.array_equal(a, b)


def test_a_single_run_fills_in_only_the_variables_nobody_set(monkeypatch):
    from perception.threads import default_thread_env
    for k in (THREADS_ENV, *LIBRARY_ENV, "OMP_WAIT_POLICY"):
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "7")                 # the user's own setting stays
    done = default_thread_env()
    n = str(usable_cpus())
    assert os.environ["OMP_NUM_THREADS"] == "7" and "OMP_NUM_THREADS" not in done
    assert os.environ["MKL_NUM_THREADS"] == n and os.environ["OMP_WAIT_POLICY"] == "PASSIVE"
    assert default_thread_env() == {}                          # a second call sets nothing
