"""The 50 Hz loop: absolute deadlines on ``time.perf_counter``, sleep until ~1 ms before each, then spin.

Deadlines are ``t0 + k·period`` (no drift: a late tick does not push the later ones). A tick that comes
more than one period late skips the missed deadlines (counted in :attr:`Ticker.overruns`) instead of
bursting to catch up, so commands never go out faster than 50 Hz.
"""
from __future__ import annotations

import time
from typing import Callable, Optional


class Ticker:
    """Absolute-deadline periodic scheduler.

    Parameters
    ----------
    period_s : float
        Tick period, s (0.02 for the DBW's 50 Hz).
    spin_s : float
        The last ``spin_s`` seconds before a deadline are busy-waited (``time.sleep`` is too coarse), s.
    clock : callable
        Monotonic clock in seconds (``time.perf_counter``).
    sleep : callable
        Sleep function (seconds).
    """

    def __init__(self, period_s: float = 0.02, spin_s: float = 0.001,
                 clock: Callable[[], float] = time.perf_counter, sleep: Callable[[float], None] = time.sleep) -> None:
        if not (period_s > 0.0) or not (0.0 <= spin_s < period_s):
            raise ValueError(f"period_s={period_s!r} must be > 0 and spin_s={spin_s!r} in [0, period_s)")
        self.period_s, self.spin_s = float(period_s), float(spin_s)
        self.clock, self.sleep = clock, sleep
        self.t0: Optional[float] = None
        self.k = 0
        self.overruns = 0

    def start(self, t0: Optional[float] = None) -> float:
        """Set the first deadline (default: now) and return it."""
        self.t0 = self.clock() if t0 is None else float(t0)
        self.k = 0
        self.overruns = 0
        return self.t0

    @property
    def next_deadline_s(self) -> float:
        """The deadline :meth:`wait` will wait for, s on ``clock``."""
        if self.t0 is None:
            raise RuntimeError("Ticker.start() first")
        return self.t0 + self.k * self.period_s

    def wait(self) -> float:
        """Wait for the next deadline; returns the clock time at which it was reached."""
        deadline = self.next_deadline_s
        now = self.clock()
        if now > deadline + self.period_s:          # more than one period late: skip the missed ticks
            missed = int((now - deadline) / self.period_s)
            self.overruns += missed
            self.k += missed
            deadline = self.next_deadline_s
        remaining = deadline - now - self.spin_s
        if remaining > 0.0:
            self.sleep(remaining)
        while True:
            now = self.clock()
            if now >= deadline:
                break
        self.k += 1
        return now
