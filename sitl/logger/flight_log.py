"""The vehicle's ULog flight log, as PX4's logger keeps it: one ``.ulg`` per flight under a log directory.

``SDLOG_MODE`` decides when a log is recorded, as in PX4: 0 (default) from arming to disarming, 1 from
boot until the first disarming (then from arming to disarming), 2 from boot to shutdown, -1 never.

While recording, the vehicle's vectors of the step (:mod:`sitl.logger.records`) are copied into a row at the
fastest topic's rate, :data:`FRAME_RATE_HZ` (the loop is not stopped for the log: in lockstep a block of
ticks ends at the streams' due times, and the log samples at the first step end at or after each point of
its grid); the parameters at the start, every later change of one (timestamped) and the STATUSTEXTs are
kept beside them. The ULog topics (:data:`sitl.logger.topics.TOPICS`) are derived from the rows when the
log is written.

The file is written by pyulog's ``ULog.write_ulog`` when the recording ends, on a thread of its own, to a
temporary name that is renamed when complete, so that the log list never shows half a file. A failed
write (a full disk) is announced once as a STATUSTEXT, and logging stops for the rest of the run; the
flight is never held up by the log. A row is about 800 bytes: an hour at 50 Hz is some 140 MB.

Files are ``<log dir>/<YYYY-MM-DD>/<HH_MM_SS>.ulg`` (UTC at the start, PX4's layout), a suffix added if
two start within the same second (a vehicle in lockstep flies faster than the clock).
"""

from __future__ import annotations

import contextlib
import datetime
import logging
import queue
import struct
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pyulog import ULog

from sitl import __version__
from sitl.autopilot.failsafe import SEVERITY_WARNING
from sitl.contract.geodesy import Home
from sitl.contract.parameters import PARAMETERS
from sitl.logger.records import FRAME_SIZE, Constants, Frame, record
from sitl.logger.topics import TOPICS, Topic

log = logging.getLogger("bicopter-sitl")

LOG_NONE, LOG_ARMED, LOG_BOOT_TO_DISARM, LOG_BOOT_TO_SHUTDOWN = -1, 0, 1, 2
"""``SDLOG_MODE`` values."""
CHUNK_SAMPLES = 4096
WRITE_TIMEOUT_S = 30.0
"""How long closing the process waits for a log still being written."""
FRAME_RATE_HZ = max(topic.rate_hz for topic in TOPICS)
"""How often a row is recorded (the fastest topic's rate); slower topics take the row at or after each point
of their own grid."""
INTEGER_PARAMETERS = frozenset(p.name for p in PARAMETERS if p.integer)


class FrameBuffer:
    """The recorded rows (:mod:`sitl.logger.records`), in chunks (appending never copies what is kept)."""

    def __init__(self) -> None:
        self.chunks: list[np.ndarray] = []
        self._rows = np.empty((CHUNK_SAMPLES, FRAME_SIZE))
        self._n = 0

    def next_row(self) -> np.ndarray:
        """The row to record the next sample into."""
        if self._n == CHUNK_SAMPLES:
            self.chunks.append(self._rows)
            self._rows = np.empty((CHUNK_SAMPLES, FRAME_SIZE))
            self._n = 0
        self._n += 1
        return self._rows[self._n - 1]

    def rows(self) -> np.ndarray:
        return np.concatenate([*self.chunks, self._rows[:self._n]])

    def __len__(self) -> int:
        return CHUNK_SAMPLES * len(self.chunks) + self._n


@dataclass
class Recording:
    """One log being recorded."""

    started_utc: datetime.datetime
    start_us: int
    parameters: dict[str, float]
    constants: Constants
    frames: FrameBuffer = field(default_factory=FrameBuffer)
    next_due_s: float = 0.0
    messages: list[tuple[int, int, str]] = field(default_factory=list)
    """(MAV_SEVERITY, timestamp [µs], text)."""
    parameter_changes: list[tuple[int, str, float]] = field(default_factory=list)


@dataclass(frozen=True)
class _DataSet:
    """The attributes pyulog's writer reads of one topic's data (``ULog.Data``)."""

    multi_id: int
    msg_id: int
    name: str
    field_data: list
    timestamp_idx: int
    data: dict


def _parameter_value(name: str, value: float) -> int | float:
    """A parameter as a ULog stores it: INT32 ones as ints, the rest as floats."""
    return int(value) if name in INTEGER_PARAMETERS else float(value)


def on_grid(times_s: np.ndarray, rate_hz: float) -> np.ndarray:
    """Indices of the first sample at or after each point of a ``rate_hz`` grid, and of the last sample (a
    topic's samples, from rows recorded at a higher rate)."""
    slot = np.floor(times_s * rate_hz + 1e-6)
    picked = np.flatnonzero(np.diff(slot, prepend=-1.0) > 0)
    if len(times_s) and picked[-1] != len(times_s) - 1:
        picked = np.append(picked, len(times_s) - 1)  # and the last: how the log ends
    return picked


def topic_records(topic: Topic, rows: np.ndarray, constants: Constants, home: Home) -> np.ndarray:
    """The samples of ``topic`` from the recorded ``rows``, at the topic's rate."""
    picked = on_grid(rows[:, 0], topic.rate_hz)
    out = np.empty(len(picked), topic.dtype)
    for n, i in enumerate(picked):
        frame = Frame(rows[i], constants)
        out[n] = (frame.t_us, *topic.sample(frame, home))
    return out


def to_ulog(rec: Recording, home: Home) -> ULog:
    """The recording as a pyulog ``ULog``, ready for its ``write_ulog``."""
    ulog = ULog(None)
    ulog._file_version = 1
    ulog._start_timestamp = rec.start_us
    info = {"sys_name": "bicopter-sitl", "ver_hw": "SITL_BICOPTER", "ver_sw": __version__,
            "sys_os_name": "Linux", "sys_toolchain": "CPython"}
    ulog._msg_info_dict = dict(info)
    ulog._msg_info_dict_types = {k: f"char[{len(v.encode())}]" for k, v in info.items()}
    ulog._msg_info_dict["time_ref_utc"] = 0
    ulog._msg_info_dict_types["time_ref_utc"] = "int32_t"
    ulog._initial_parameters = {name: _parameter_value(name, v) for name, v in rec.parameters.items()}
    ulog._changed_parameters = [(t, name, _parameter_value(name, v)) for t, name, v in rec.parameter_changes]
    ulog._logged_messages = [ULog.MessageLogging(struct.pack("<BQ", ord("0") + severity, t_us) + text.encode(), None)
                             for severity, t_us, text in rec.messages]
    rows = rec.frames.rows()
    for msg_id, topic in enumerate(TOPICS):
        ulog._message_formats[topic.name] = ULog.MessageFormat(topic.format.encode(), None)
        records = topic_records(topic, rows, rec.constants, home)
        fields, data = [ULog._FieldData("timestamp", "uint64_t")], {"timestamp": records["timestamp"]}
        for kind, name, count in topic.fields:
            column = records[name]
            for i in range(count) if count else (None,):
                expanded = name if i is None else f"{name}[{i}]"
                fields.append(ULog._FieldData(expanded, kind))
                data[expanded] = column if i is None else column[:, i]
        ulog._data_list.append(_DataSet(0, msg_id, topic.name, fields, 0, data))
    return ulog


class FlightLogger:
    """Records the vehicle's flights as ULog files under ``log_dir``; call :meth:`update` after every step.

    Parameters
    ----------
    log_dir : Path
    home : Home
        The geodetic home the global topics are computed from.
    """

    def __init__(self, log_dir: Path, home: Home) -> None:
        self.log_dir = Path(log_dir)
        self.home = home
        self.recording: Recording | None = None
        self.failed: str | None = None
        """Why logging stopped (a write failed), or None."""
        self.written: list[Path] = []
        self._boot = True
        self._autopilot = None
        self._params = None
        self._messages_seen = 0
        self._errors: queue.SimpleQueue[str] = queue.SimpleQueue()
        self._writers: list[threading.Thread] = []

    def bind(self, autopilot, params) -> None:
        """Follow ``autopilot`` and its parameter table (at start, and after a reboot: a new boot)."""
        self.finish()
        if self._params is not None and self._on_parameter in self._params.listeners:
            self._params.listeners.remove(self._on_parameter)
        self._autopilot, self._params = autopilot, params
        params.listeners.append(self._on_parameter)
        self._messages_seen = len(autopilot.messages)
        self._boot = True

    # ------------------------------------------------------------------ recording
    def update(self) -> None:
        """Start or end the recording as ``SDLOG_MODE`` says, and take the samples that are due."""
        ap = self._autopilot
        while not self._errors.empty():
            self.failed = self._errors.get()
            ap.announce(f"Logging stopped: {self.failed}"[:50], SEVERITY_WARNING)
        mode = ap.params.log_mode
        if self.recording is None:
            if self.failed is None and mode != LOG_NONE and (ap.armed or (self._boot and mode >= LOG_BOOT_TO_DISARM)):
                self._start()
        elif not ap.armed and mode != LOG_BOOT_TO_SHUTDOWN and (mode == LOG_NONE or self._was_armed):
            self._take(self.recording, force=True)  # the disarmed instant ends the log
            self.finish()
        self._boot = False
        rec = self.recording
        if rec is None:
            self._messages_seen = len(ap.messages)  # what is said while nothing is recorded is not kept
            return
        self._was_armed = self._was_armed or ap.armed
        self._take(rec)

    def _take(self, rec: Recording, force: bool = False) -> None:
        """Record a row if one is due (or ``force``), and the new STATUSTEXTs."""
        ap = self._autopilot
        t_s = ap.t_s
        if force or t_s + 1e-9 >= rec.next_due_s:
            record(rec.frames.next_row(), ap)
            rec.next_due_s = (int(t_s * FRAME_RATE_HZ + 1e-6) + 1) / FRAME_RATE_HZ  # the next point of the grid
        new = ap.messages[self._messages_seen:]
        if new:
            t_us = round(t_s * 1e6)
            rec.messages.extend((sev, t_us, text) for sev, text in zip(ap.severities[self._messages_seen:], new,
                                                                       strict=True))
            self._messages_seen = len(ap.messages)

    def _start(self) -> None:
        ap = self._autopilot
        self._was_armed = ap.armed
        params = {p.name: self._params.value(p.name) for p in PARAMETERS}
        self.recording = Recording(datetime.datetime.now(datetime.UTC), round(ap.t_s * 1e6), params, Constants.of(ap))

    def _on_parameter(self, name: str, value: float) -> None:
        if self.recording is not None:
            self.recording.parameter_changes.append((round(self._autopilot.t_s * 1e6), name, value))

    def finish(self) -> None:
        """End the recording (if any) and write it, on a thread of its own."""
        rec, self.recording = self.recording, None
        if rec is None or not len(rec.frames):
            return
        writer = threading.Thread(target=self._write, args=(rec,), name="ulog-writer", daemon=True)
        writer.start()
        self._writers = [w for w in self._writers if w.is_alive()] + [writer]

    @property
    def busy(self) -> bool:
        """A log is being recorded or written."""
        return self.recording is not None or any(w.is_alive() for w in self._writers)

    def close(self) -> None:
        """End the recording and wait (at most :data:`WRITE_TIMEOUT_S`) for every log to be on disk."""
        self.finish()
        deadline = time.monotonic() + WRITE_TIMEOUT_S
        for writer in self._writers:
            writer.join(max(0.0, deadline - time.monotonic()))

    # ------------------------------------------------------------------ writing
    def _path_for(self, started: datetime.datetime) -> Path:
        day = self.log_dir / started.strftime("%Y-%m-%d")
        stem = started.strftime("%H_%M_%S")
        path, n = day / f"{stem}.ulg", 1
        while path.exists() or path in self.written:
            path, n = day / f"{stem}_{n}.ulg", n + 1
        return path

    def _write(self, rec: Recording) -> None:
        path = self._path_for(rec.started_utc)
        self.written.append(path)
        partial = path.with_suffix(".ulg.tmp")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            to_ulog(rec, self.home).write_ulog(str(partial))
            partial.replace(path)
            log.warning("flight log written: %s", path)
        except OSError as exc:
            self.written.remove(path)
            log.error("flight log %s could not be written: %s", path, exc)
            with contextlib.suppress(OSError):
                partial.unlink(missing_ok=True)
            self._errors.put(exc.strerror or type(exc).__name__)

