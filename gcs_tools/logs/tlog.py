"""MAVLink telemetry logs (.tlog): the format QGroundControl, MAVProxy and pymavlink write and read.

A .tlog is a sequence of records, each an 8-byte big-endian timestamp (microseconds since the Unix
epoch, wall clock) followed by one raw MAVLink frame, exactly as it crossed the link (signature
included). :class:`TlogWriter` writes whole records only: it buffers them and flushes at least every
``flush_period_s``, so a killed process loses at most that much, and a full disk truncates the file back
to its last complete record before the error is raised. :func:`read_tlog` reads one back, strictly: a
file cut inside a record or holding something that is not a record is reported, with the offset.
"""

from __future__ import annotations

import contextlib
import os
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

TIMESTAMP = struct.Struct(">Q")
MAGIC_V1, MAGIC_V2 = 0xFE, 0xFD
SIGNED = 0x01
SIGNATURE_LEN = 13
PLAUSIBLE_US = (946_684_800_000_000, 4_102_444_800_000_000)  # 2000-01-01 .. 2100-01-01


class TlogError(Exception):
    """A log that cannot be written or read, with the reason and where."""


class TlogWriter:
    """Append-only .tlog writer that never leaves a partial record behind.

    Parameters
    ----------
    path : str or Path
        The file; created, or truncated unless ``append``.
    flush_period_s : float
        Longest time a record stays in memory before it reaches the operating system.
    append : bool
        Continue an existing log instead of starting a new one.
    """

    def __init__(self, path: str | Path, flush_period_s: float = 0.5, append: bool = False) -> None:
        self.path = Path(path)
        self.flush_period_s = flush_period_s
        try:
            self._file = open(self.path, "ab" if append else "wb")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise TlogError(f"cannot open {self.path} for writing: {exc.strerror}") from None
        self._pending: list[bytes] = []
        self._good_size = self._file.tell()
        self._last_flush = time.monotonic()
        self.records = 0
        self.last_written_us: int | None = None
        self._pending_last_us: int | None = None

    def write(self, frame: bytes, t_us: int | None = None) -> None:
        """Queue one frame with its timestamp (now, by default); flushes when the period has passed."""
        stamp = int(time.time() * 1e6) if t_us is None else t_us
        self._pending.append(TIMESTAMP.pack(stamp) + frame)
        self.records += 1
        self._pending_last_us = stamp
        self.flush_if_due()

    def flush_if_due(self) -> None:
        """Flush if the last flush is ``flush_period_s`` old (call it also when nothing arrives)."""
        if time.monotonic() - self._last_flush >= self.flush_period_s:
            self.flush()

    def flush(self) -> None:
        """Hand every queued record to the operating system; on failure, cut back to whole records."""
        self._last_flush = time.monotonic()
        if not self._pending:
            return
        data = b"".join(self._pending)
        try:
            self._file.write(data)
            self._file.flush()
        except OSError as exc:
            self._truncate_to_good()
            written = "nothing" if self.last_written_us is None else \
                f"everything up to {time.strftime('%H:%M:%S', time.gmtime(self.last_written_us / 1e6))} UTC"
            raise TlogError(f"cannot write {self.path}: {exc.strerror}; the file holds {written}") from None
        self._good_size += len(data)
        self._pending.clear()
        self.last_written_us = self._pending_last_us

    def _truncate_to_good(self) -> None:
        self._pending.clear()
        with contextlib.suppress(OSError):  # the buffer that failed is dropped with the handle
            self._file.close()
        with contextlib.suppress(OSError):  # not a regular file (e.g. /dev/full): nothing to cut back
            os.truncate(self.path, self._good_size)
        self._file = open(os.devnull, "wb")  # noqa: SIM115 - later writes and close() stay harmless

    def close(self) -> None:
        """Flush, sync to disk and close."""
        try:
            self.flush()
        finally:
            with contextlib.suppress(OSError):  # a pipe or device cannot be synced; the data was flushed
                os.fsync(self._file.fileno())
            self._file.close()


@dataclass
class TlogContents:
    """What a .tlog holds: (timestamp [us], message) in file order, and what could not be decoded."""

    records: list[tuple[int, mavlink.MAVLink_message]] = field(default_factory=list)
    undecodable: int = 0
    truncated_at: int | None = None
    """Byte offset of an incomplete last record (a log cut short), or None."""


def frame_length(data: bytes | memoryview, offset: int) -> int:
    """Length of the MAVLink frame starting at ``offset``: 0 if no frame starts there, -1 if cut short."""
    if offset + 3 > len(data):
        return -1
    magic = data[offset]
    if magic == MAGIC_V2:
        return 12 + data[offset + 1] + (SIGNATURE_LEN if data[offset + 2] & SIGNED else 0)
    if magic == MAGIC_V1:
        return 8 + data[offset + 1]
    return 0


class TlogReader:
    """Iterate over a .tlog's (timestamp [us], message) records one at a time (a long log never sits in
    memory decoded); afterwards ``undecodable`` and ``truncated_at`` say what could not be read.

    Raises :class:`TlogError` if the file is missing, empty or not a .tlog.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self.data = self.path.read_bytes()
        except FileNotFoundError:
            raise TlogError(f"{self.path}: no such file") from None
        except OSError as exc:
            raise TlogError(f"cannot read {self.path}: {exc.strerror}") from None
        if not self.data:
            raise TlogError(f"{self.path}: empty file")
        self.undecodable = 0
        self.truncated_at: int | None = None

    def __iter__(self):
        data, path = self.data, self.path
        parser = mavlink.MAVLink(None)
        offset = 0
        while offset < len(data):
            stamp = TIMESTAMP.unpack_from(data, offset)[0] if offset + TIMESTAMP.size <= len(data) else None
            if stamp is not None and not PLAUSIBLE_US[0] <= stamp < PLAUSIBLE_US[1]:
                raise TlogError(f"{path}: not a MAVLink .tlog (no timestamped frame at byte {offset})")
            if stamp is None or offset + TIMESTAMP.size + 1 > len(data):
                self.truncated_at = offset
                return
            start = offset + TIMESTAMP.size
            length = frame_length(data, start)
            if length == 0:
                raise TlogError(f"{path}: not a MAVLink .tlog (no timestamped frame at byte {offset})")
            if length < 0 or start + length > len(data):
                self.truncated_at = offset
                return
            try:
                msg = parser.decode(bytearray(data[start:start + length]))
            except Exception:  # noqa: BLE001 - pymavlink raises assorted errors for bad CRCs and unknown ids
                self.undecodable += 1
            else:
                yield stamp, msg
            offset = start + length


def read_tlog(path: str | Path) -> TlogContents:
    """Read a whole .tlog; raises :class:`TlogError` if it is missing, empty or not a .tlog.

    A file cut inside its last record reads back up to that record and reports ``truncated_at``.
    """
    reader = TlogReader(path)
    records = list(reader)
    return TlogContents(records, reader.undecodable, reader.truncated_at)
