"""Retransmission timeouts from measured round trips, for the request-reply protocols on both sides.

Jacobson and Karels' estimator, as TCP uses it: a smoothed round trip and its mean deviation, the
timeout their sum with four deviations, clamped. Only round trips of requests sent once are measured
(Karn's rule), so a retransmission never shortens the timeout by a stale answer. On loopback the
timeout falls to its floor in a few exchanges; over a slow radio it grows to fit.
"""

from __future__ import annotations


class RetryTimer:
    """Retransmission timeout [s] that follows the link's round-trip time.

    Parameters
    ----------
    initial_s : float
        Timeout before the first measurement.
    minimum_s, maximum_s : float
        Its bounds.
    """

    def __init__(self, initial_s: float = 0.5, minimum_s: float = 0.02, maximum_s: float = 1.5) -> None:
        self.minimum_s, self.maximum_s = minimum_s, maximum_s
        self.timeout_s = initial_s
        self.smoothed_s: float | None = None
        self.deviation_s = 0.0

    def sample(self, round_trip_s: float) -> None:
        """Take one measured round trip of a request that was sent once."""
        if round_trip_s < 0:
            return
        if self.smoothed_s is None:
            self.smoothed_s, self.deviation_s = round_trip_s, round_trip_s / 2
        else:
            self.deviation_s += 0.25 * (abs(round_trip_s - self.smoothed_s) - self.deviation_s)
            self.smoothed_s += 0.125 * (round_trip_s - self.smoothed_s)
        self.timeout_s = min(max(self.smoothed_s + 4 * self.deviation_s, self.minimum_s), self.maximum_s)
