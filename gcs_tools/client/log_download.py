"""Log download from the ground station's side (LOG_REQUEST_LIST / LOG_REQUEST_DATA), as QGroundControl's
log download and MAVSDK's log_files do it: the list, then each log in chunks of 90-byte bins, the bins a
chunk lost asked for again, until the file is whole.

``bicopter-gcs logs list`` and ``bicopter-gcs logs download`` (:mod:`gcs_tools.apps.cli`) are this module
on a :class:`~gcs_tools.client.session.VehicleSession`.
"""

from __future__ import annotations

import datetime
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.client.protocol import ACK_TIMEOUT_S, RETRIES, GcsError

if TYPE_CHECKING:
    from gcs_tools.client.session import VehicleSession

BIN = 90
"""Bytes of one LOG_DATA."""
CHUNK_BINS = 512
"""Bins asked for in one LOG_REQUEST_DATA (46 kB): what the client waits for before asking again."""


@dataclass(frozen=True)
class LogEntry:
    id: int
    size: int
    time_utc: int

    @property
    def date(self) -> str:
        return datetime.datetime.fromtimestamp(self.time_utc, datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


class LogDownloadClient:
    """The vehicle's flight logs, through its session."""

    def __init__(self, session: VehicleSession) -> None:
        self.session = session

    def entries(self) -> list[LogEntry]:
        """LOG_REQUEST_LIST, with retries for entries the list lost; [] when the vehicle has none."""
        s = self.session
        found: dict[int, LogEntry] = {}
        total = None
        for _ in range(RETRIES):
            missing = [i for i in range(total or 0) if i not in found]
            start, end = (0, 0xFFFF) if total is None else (min(missing), max(missing))
            s.link.send(mavlink.MAVLink_log_request_list_message(s.state.sysid, 1, start, end))
            deadline = time.monotonic() + ACK_TIMEOUT_S
            while time.monotonic() < deadline:
                for msg in s.pump(0.02):
                    if msg.get_type() != "LOG_ENTRY":
                        continue
                    if msg.num_logs == 0:
                        return []
                    total = msg.num_logs
                    found[msg.id] = LogEntry(msg.id, msg.size, msg.time_utc)
                    deadline = time.monotonic() + ACK_TIMEOUT_S
                if total is not None and len(found) >= total:
                    return [found[i] for i in sorted(found)]
        raise GcsError(f"log list: {len(found)} of {total if total is not None else '?'} entries after "
                       f"{RETRIES} tries")

    def download(self, entry: LogEntry, path: Path, progress: Callable[[str], None] | None = None) -> int:
        """The log ``entry`` into ``path``, byte for byte; returns its size. Each chunk is asked for until every
        one of its bins has arrived (a chunk's lost bins are asked for as one range)."""
        s = self.session
        data = bytearray(entry.size)
        received = [False] * ((entry.size + BIN - 1) // BIN)
        next_report = 0.0
        for first in range(0, len(received), CHUNK_BINS):
            last = min(first + CHUNK_BINS, len(received))
            tries = 0
            while not all(received[first:last]):
                lost = [i for i in range(first, last) if not received[i]]
                offset, end = lost[0] * BIN, min((lost[-1] + 1) * BIN, entry.size)
                tries += 1
                if tries > RETRIES * 4:
                    raise GcsError(f"log {entry.id}: no data at byte {offset} after {tries - 1} requests")
                s.link.send(mavlink.MAVLink_log_request_data_message(s.state.sysid, 1, entry.id, offset,
                                                                     end - offset))
                deadline = time.monotonic() + ACK_TIMEOUT_S
                while time.monotonic() < deadline and not all(received[first:last]):
                    for msg in s.pump(0.02):
                        if msg.get_type() != "LOG_DATA" or msg.id != entry.id or msg.count == 0:
                            continue
                        if msg.ofs % BIN or msg.ofs + msg.count > entry.size:
                            continue
                        data[msg.ofs:msg.ofs + msg.count] = bytes(msg.data[:msg.count])
                        received[msg.ofs // BIN] = True
                        deadline = time.monotonic() + ACK_TIMEOUT_S
            if progress is not None and time.monotonic() >= next_report:
                next_report = time.monotonic() + 1.0
                progress(f"log {entry.id}: {min(last * BIN, entry.size)} / {entry.size} bytes")
        s.link.send(mavlink.MAVLink_log_request_end_message(s.state.sysid, 1))
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(bytes(data))
        return entry.size
