"""Log download, the vehicle's side, as PX4's ``mavlink_log_handler.cpp`` serves it.

* LOG_REQUEST_LIST ``start..end`` lists the logs (:class:`~sitl.logger.log_store.LogStore`), ids from 0,
  one LOG_ENTRY each, clamped to the logs there are; with none, one LOG_ENTRY with ``num_logs`` 0 (what
  MAVSDK and QGroundControl take for "no logs"). The list is taken at the request, and the ids of later
  LOG_REQUEST_DATA refer to it.
* LOG_REQUEST_DATA ``id, ofs, count`` sends the bytes ``ofs .. ofs + count`` (to the end of the file at
  most) as LOG_DATA of 90 bytes, the last one shorter; at or past the end, one LOG_DATA of count 0. A new
  request replaces the transfer under way (a client re-requests what it lost).
* LOG_REQUEST_END stops the transfer; LOG_ERASE removes every log.

Data goes out at up to :data:`sitl.link.udp.BULK_RATE_BYTES_S` of wall time, in bursts from
:meth:`LogService.service`, which the server calls whatever the simulation does (the vehicle keeps flying
while a log downloads).
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass
from typing import BinaryIO

from pymavlink.dialects.v20 import common as mavlink

from sitl.link.udp import SendBudget, UdpLink
from sitl.logger.log_store import LogEntry, LogStore

log = logging.getLogger("bicopter-sitl")
LOG_DATA_LEN = 90
LOG_MESSAGES = {"LOG_REQUEST_LIST", "LOG_REQUEST_DATA", "LOG_ERASE", "LOG_REQUEST_END"}


@dataclass
class Transfer:
    """A log being sent: what is left of the request."""

    log_id: int
    file: BinaryIO
    offset: int
    remaining: int
    link: UdpLink
    addr: tuple[str, int]


class LogService:
    """The log handler of one vehicle; ``store`` None: a vehicle that keeps no logs (the list is empty)."""

    def __init__(self, store: LogStore | None) -> None:
        self.store = store
        self.listed: list[LogEntry] = []
        self._listing: deque = deque()
        self._transfer: Transfer | None = None
        self._budget = SendBudget()

    @property
    def pending(self) -> bool:
        return bool(self._listing) or self._transfer is not None

    def handle(self, msg, link: UdpLink, addr: tuple[str, int]) -> None:
        kind = msg.get_type()
        if kind == "LOG_REQUEST_LIST":
            self._request_list(msg.start, msg.end, link, addr)
        elif kind == "LOG_REQUEST_DATA":
            self._request_data(msg.id, msg.ofs, msg.count, link, addr)
        elif kind == "LOG_ERASE":
            self._end()
            removed = self.store.erase_all() if self.store is not None else 0
            self.listed = []
            log.warning("LOG_ERASE: %d logs removed", removed)
        elif kind == "LOG_REQUEST_END":
            self._end()

    def _request_list(self, start: int, end: int, link: UdpLink, addr) -> None:
        self.listed = self.store.entries() if self.store is not None else []
        self._listing.clear()
        count = len(self.listed)
        if count == 0:
            self._listing.append((mavlink.MAVLink_log_entry_message(0, 0, 0, 0, 0), link, addr))
            return
        first, last = min(start, count - 1), min(end, count - 1)
        for i in range(first, last + 1):
            entry = self.listed[i]
            self._listing.append((mavlink.MAVLink_log_entry_message(i, count, last, entry.time_utc & 0xFFFFFFFF,
                                                                    min(entry.size, 0xFFFFFFFF)), link, addr))

    def _request_data(self, log_id: int, offset: int, count: int, link: UdpLink, addr) -> None:
        if not self.listed:  # PX4 ignores a data request before any list; taking the list now costs nothing
            self.listed = self.store.entries() if self.store is not None else []
        if log_id >= len(self.listed):
            return
        entry = self.listed[log_id]
        if self._transfer is not None and self._transfer.log_id != log_id:
            self._end()
        try:
            file = self._transfer.file if self._transfer is not None else entry.path.open("rb")
        except OSError as exc:
            log.warning("log %d (%s) cannot be read: %s", log_id, entry.path, exc)
            return
        remaining = max(0, min(count, entry.size - offset))
        self._transfer = Transfer(log_id, file, offset, remaining, link, addr)

    def _end(self) -> None:
        if self._transfer is not None:
            self._transfer.file.close()
        self._transfer = None

    def service(self) -> None:
        """Send the listing and the next burst of log data."""
        budget = self._budget.take()
        while self._listing:
            msg, link, addr = self._listing.popleft()
            link.send(msg, addr)
        t = self._transfer
        while t is not None and budget > 0:
            n = min(LOG_DATA_LEN, t.remaining)
            try:
                t.file.seek(t.offset)
                data = t.file.read(n)
            except OSError as exc:
                log.warning("log %d: read failed: %s", t.log_id, exc)
                data = b""
            t.link.send(mavlink.MAVLink_log_data_message(t.log_id, t.offset, len(data),
                                                         list(data.ljust(LOG_DATA_LEN, b"\0"))), t.addr)
            budget -= LOG_DATA_LEN
            t.offset += len(data)
            t.remaining -= len(data)
            if len(data) < LOG_DATA_LEN or t.remaining == 0:
                self._end()
                t = None
