"""When each telemetry stream is due, in sim time (a log of a run is the same at any speed-up)."""

from __future__ import annotations

import heapq
import math

from sitl.link.streams import DEFAULT_RATES_HZ, NAMES_BY_ID

DUE_TOLERANCE_S = 1e-9
"""Sim-time schedules fire at the first tick ending at ``t`` with ``t + DUE_TOLERANCE_S >= due``."""


def ticks_until(due_s: float, ticks: int, dt_s: float, limit: int) -> int:
    """How many ticks to run from tick ``ticks`` until the first one after which a schedule due at
    ``due_s`` fires (its end time ``t = (ticks + m) * dt_s`` reaching ``due_s`` within
    :data:`DUE_TOLERANCE_S`, as the per-tick check reads it); at least 1, at most ``limit``."""
    if due_s == math.inf:
        return limit
    m = max(1, min(limit, math.ceil((due_s - DUE_TOLERANCE_S) / dt_s) - ticks))
    while m > 1 and (ticks + m - 1) * dt_s + DUE_TOLERANCE_S >= due_s:
        m -= 1
    while m < limit and (ticks + m) * dt_s + DUE_TOLERANCE_S < due_s:
        m += 1
    return m


MAX_RATE_HZ = 250.0
"""The fastest a SET_MESSAGE_INTERVAL may make a stream (faster requests get this)."""


class StreamScheduler:
    """The rate of every stream and the queue of their next due times.

    Parameters
    ----------
    t_s : float
        Sim time now (every stream is first due then).
    """

    def __init__(self, t_s: float = 0.0) -> None:
        self.rates_hz = dict(DEFAULT_RATES_HZ)
        self._next_due_s = {name: t_s for name in self.rates_hz}
        self._order = {name: i for i, name in enumerate(self.rates_hz)}
        self._reschedule()

    def set_interval(self, message_id: int, interval_us: float, t_s: float) -> bool:
        """SET_MESSAGE_INTERVAL: ``interval_us`` 0 the default rate, < 0 off, else that period (at most
        :data:`MAX_RATE_HZ`); the stream restarts now, changed or not. False for a message that is no
        stream or an interval that is not a number."""
        name = NAMES_BY_ID.get(message_id)
        if name is None or name not in self.rates_hz or not math.isfinite(interval_us):
            return False
        if interval_us == 0:
            rate = DEFAULT_RATES_HZ[name]
        elif interval_us < 0:
            rate = 0.0
        else:
            rate = min(1e6 / interval_us, MAX_RATE_HZ)
        self._next_due_s[name] = t_s  # a request restarts its stream now, changed or not
        self.set_rates({name: rate}, t_s)
        return True

    def set_rates(self, rates_hz: dict[str, float], t_s: float) -> None:
        """Stream rates [Hz] by message name (0: off), those that change due from ``t_s``, as
        SET_MESSAGE_INTERVAL sets one; the rest keep their schedule."""
        for name, rate in rates_hz.items():
            if self.rates_hz[name] != rate:
                self.rates_hz[name] = rate
                self._next_due_s[name] = t_s
        self._reschedule()

    def _reschedule(self) -> None:
        """The queue of streams by due time (rebuilt when a rate changes)."""
        self._due = [(self._next_due_s[name], self._order[name], name)
                     for name, rate in self.rates_hz.items() if rate > 0]
        heapq.heapify(self._due)
        self.earliest_due_s = self._due[0][0] if self._due else math.inf
        """When the first stream is next due [s of sim time] (inf: every stream off)."""

    def take_due(self, t_s: float) -> list[str]:
        """The streams due at ``t_s``, in the table's order (as always), each rescheduled one period on
        (or to now, if it fell behind)."""
        queue = self._due
        due_now = []
        while queue and t_s + DUE_TOLERANCE_S >= queue[0][0]:
            due_now.append(heapq.heappop(queue))
        names = []
        for _, order, name in sorted(due_now, key=lambda entry: entry[1]):
            self._next_due_s[name] = max(self._next_due_s[name] + 1.0 / self.rates_hz[name], t_s)
            heapq.heappush(queue, (self._next_due_s[name], order, name))
            names.append(name)
        self.earliest_due_s = queue[0][0] if queue else math.inf
        return names
