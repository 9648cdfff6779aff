"""Sim-time pacing: fixed ticks of simulated time, released at X times wall-clock speed or at once.

The simulation never looks at the wall clock to decide anything; the clock only decides *when* the
next tick may run. Late ticks are run late, never skipped or stretched, so the flight is the same at any
speed-up. :class:`TickClock` measures how late each tick was released and the speed-up achieved.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

WAIT_RESOLUTION_S = 1e-5
"""A tick closer than this to being due is released: no sleep is that precise."""
@dataclass(frozen=True)
class ClockReport:
    """Pacing figures over the recent window."""

    sim_time_s: float
    achieved_speedup: float
    lateness_p50_ms: float
    lateness_p99_ms: float
    lateness_max_ms: float


class TickClock:
    """Release tick k at ``start + k dt / speedup`` of wall time (``speedup`` None or 0: as fast as possible).

    Parameters
    ----------
    dt_s : float
        Sim time per tick.
    speedup : float or None
        Sim seconds per wall second; None or 0 runs lockstep (no waiting).
    now, sleep : callables
        Wall clock and sleep (injectable for tests).
    window : int
        Ticks kept for the lateness statistics.
    """

    def __init__(self, dt_s: float, speedup: float | None = 1.0,
                 now: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
                 window: int = 5000) -> None:
        if not dt_s > 0:
            raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
        self.dt_s = dt_s
        self._now, self._sleep = now, sleep
        self._start = now()
        self.ticks = 0
        self.set_speedup(speedup)
        self._lateness: deque[float] = deque(maxlen=window)
        self._window: deque[tuple[int, float]] = deque(maxlen=window)

    def set_speedup(self, speedup: float | None) -> None:
        """Change the pace from the current tick on (None or 0: as fast as possible). The ticks already run
        are not caught up on: the next one is due now."""
        if speedup is not None and (speedup < 0 or not np.isfinite(speedup)):
            raise ValueError(f"speedup must be >= 0 (0: lockstep), got {speedup!r}")
        self.speedup = speedup or None
        if self.speedup is not None:
            self._start = self._now() - self.ticks * self.dt_s / self.speedup

    @property
    def sim_time_s(self) -> float:
        return self.ticks * self.dt_s

    def due_s(self, tick: int) -> float:
        """Wall time at which ``tick`` may run (paced mode)."""
        return self._start + tick * self.dt_s / self.speedup

    def time_until_due(self) -> float:
        """Seconds until the next tick is due (0 in lockstep or when it is late)."""
        if self.speedup is None:
            return 0.0
        return max(0.0, self.due_s(self.ticks) - self._now())

    def wait(self, service: Callable[[float], None] | None = None) -> None:
        """Block until the next tick is due; ``service(timeout)`` is called to use the wait (e.g. I/O).

        Records how late the tick is released (0 when it is on time).
        """
        remaining = self.time_until_due()
        while remaining > WAIT_RESOLUTION_S:
            if service is not None:
                service(remaining)
            else:
                self._sleep(remaining)
            remaining = self.time_until_due()
        if self.speedup is not None:
            self._lateness.append(max(0.0, self._now() - self.due_s(self.ticks)))

    def tick_done(self, ticks: int = 1) -> None:
        """Record that the due tick ran (or a block of ``ticks`` of them, as fast as possible)."""
        self.ticks += ticks
        self._window.append((self.ticks, self._now()))

    def report(self) -> ClockReport:
        """Achieved speed-up and lateness over the recent window."""
        if len(self._window) >= 2:
            (t0, w0), (t1, w1) = self._window[0], self._window[-1]
            achieved = (t1 - t0) * self.dt_s / (w1 - w0) if w1 > w0 else float("inf")
        else:
            achieved = 0.0
        late = np.asarray(self._lateness) * 1e3 if self._lateness else np.zeros(1)
        return ClockReport(self.sim_time_s, achieved, float(np.percentile(late, 50)),
                           float(np.percentile(late, 99)), float(late.max()))
