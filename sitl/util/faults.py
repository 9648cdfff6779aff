"""Counting the faults that an isolation boundary caught, with one log entry per kind.

Every place where one received message (or Zenoh query or sample) is handled, in the vehicle and in
the ground station, catches what the handling raises, so that one bad input never stops the process.
A caught fault must not vanish either: it is counted by kind (the message type), and its traceback is
logged the first time that kind faults, so that a log shows every distinct fault once however often
it repeats.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field


@dataclass
class FaultLog:
    """Faults caught at one boundary, by kind.

    Parameters
    ----------
    logger : logging.Logger
    where : str
        The boundary, for the log line ("handling", "answering the zenoh query", ...).
    """

    logger: logging.Logger
    where: str
    by_kind: dict[str, int] = field(default_factory=dict)

    @property
    def total(self) -> int:
        return sum(self.by_kind.values())

    def record(self, kind: str, exc: BaseException, detail: object = "") -> bool:
        """Count one fault of ``kind``; log it with its traceback if it is the first of its kind.

        Returns True for the first fault of its kind.
        """
        seen = self.by_kind.get(kind, 0)
        self.by_kind[kind] = seen + 1
        if seen == 0:
            self.logger.error("fault while %s %s%s: %s: %s (carrying on; further faults of this kind are only "
                              "counted)", self.where, kind, f" ({detail})" if detail else "", type(exc).__name__,
                              exc, exc_info=exc)
        return seen == 0
