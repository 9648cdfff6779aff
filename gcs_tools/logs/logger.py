"""`bicopter-gcs log`: record a vehicle's telemetry, losing nothing the link delivered.

MAVLink: every frame received is written to a standard .tlog (:class:`~gcs_tools.logs.tlog.TlogWriter`,
flushed every 0.5 s, so a SIGKILL loses at most that much), and optionally to one tidy CSV per message
type. Sequence numbers are followed per (system, component): a gap is counted as lost frames. A vehicle
restart (its clock jumping back) is not a loss: the log carries on, and a STATUSTEXT from the logger's own
identity (255/190) is written into the .tlog at that point, so that the gap is recorded where it is.
Zenoh: every sample of ``bicopter/**`` as one JSON line (decoded for the known keys), beside the .tlog.
SIGINT and SIGTERM stop it cleanly (everything flushed and synced).
"""

from __future__ import annotations

import base64
import csv
import json
import struct
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.client.link import GCS_COMPONENT_ID, GCS_SYSTEM_ID, GcsLink, log
from gcs_tools.logs.tlog import TlogWriter
from sitl.contract.wire import RESTART_JUMP_S, pack_frame
from sitl.contract.zenoh_keys import (
    BATTERY,
    BATTERY_FORMAT,
    EVERY_KEY,
    INPUT,
    INPUT_FORMAT,
    STATE_FORMAT,
    STATE_SERIES,
    WIND,
    WIND_FORMAT,
)
from sitl.util.arguments import stop_on_signals
from sitl.util.faults import FaultLog

HEARTBEAT_PERIOD_S = 1.0


@dataclass
class LoggerSettings:
    """What `bicopter-gcs log` was asked for; ``connect`` None records Zenoh only."""

    connect: str | None
    out: Path
    csv_dir: Path | None = None
    zenoh: str | None = None
    duration_s: float | None = None
    flush_period_s: float = 0.5


@dataclass
class LogSummary:
    out: Path
    frames: int = 0
    lost: dict[tuple[int, int], int] = field(default_factory=dict)
    received: dict[tuple[int, int], int] = field(default_factory=dict)
    restarts: int = 0
    bad_data: int = 0
    zenoh_samples: int = 0
    zenoh_out: Path | None = None

    def describe(self) -> str:
        lines = [f"log {self.out}: {self.frames} frames, {self.bad_data} bad datagrams, "
                 f"{self.restarts} vehicle restart(s)"]
        for source in sorted(self.received):
            lines.append(f"  source {source[0]}/{source[1]}: {self.received[source]} frames received, "
                         f"{self.lost.get(source, 0)} lost (sequence gaps)")
        if self.zenoh_out is not None:
            lines.append(f"  zenoh {self.zenoh_out}: {self.zenoh_samples} samples")
        return "\n".join(lines)


class CsvTables:
    """One CSV per message type: ``time_unix_s, sysid, compid`` and the message's fields (arrays spread)."""

    def __init__(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.folder = folder
        self._writers: dict[str, tuple] = {}

    def write(self, msg: mavlink.MAVLink_message, t_unix_s: float) -> None:
        kind = msg.get_type()
        entry = self._writers.get(kind)
        values = [getattr(msg, name) for name in msg.get_fieldnames()]
        if entry is None:
            handle = open(self.folder / f"{kind}.csv", "w", newline="")  # noqa: SIM115 - closed in close()
            writer = csv.writer(handle)
            header = ["time_unix_s", "sysid", "compid"]
            for name, value in zip(msg.get_fieldnames(), values, strict=True):
                header += [f"{name}_{i}" for i in range(len(value))] if isinstance(value, list) else [name]
            writer.writerow(header)
            entry = self._writers[kind] = (handle, writer)
        row = [f"{t_unix_s:.6f}", msg.get_srcSystem(), msg.get_srcComponent()]
        for value in values:
            if isinstance(value, list):
                row += value
            elif isinstance(value, bytes):
                row.append(value.decode(errors="replace").rstrip("\x00"))
            else:
                row.append(value)
        entry[1].writerow(row)

    def flush(self) -> None:
        for handle, _ in self._writers.values():
            handle.flush()

    def close(self) -> None:
        for handle, _ in self._writers.values():
            handle.close()


def decode_zenoh(key: str, payload: bytes):
    """The value of a bicopter Zenoh sample: floats for the state, input, wind and battery keys, JSON for the
    others."""
    leaf = key.rsplit("/", 1)[-1]
    try:
        if leaf in STATE_SERIES:
            return list(struct.unpack(STATE_FORMAT, payload))
        if leaf == INPUT:
            return list(struct.unpack(INPUT_FORMAT, payload))
        if leaf == WIND:
            return list(struct.unpack(WIND_FORMAT, payload))
        if leaf == BATTERY:
            return list(struct.unpack(BATTERY_FORMAT, payload))
        return json.loads(payload)
    except (struct.error, ValueError, RecursionError):  # RecursionError: JSON nested beyond Python's limit
        return {"payload_b64": base64.b64encode(payload).decode()}


class ZenohRecorder:
    """Subscribes to ``bicopter/**`` and writes each sample as a JSON line."""

    def __init__(self, endpoint: str, path: Path) -> None:
        import zenoh

        from sitl.contract.zenoh_keys import client_config

        self.path = path
        self._queue: deque = deque()
        self._file = open(path, "w")  # noqa: SIM115 - closed in close()
        self.samples = 0
        try:
            self.session = zenoh.open(client_config(endpoint))
        except Exception as exc:  # noqa: BLE001 - zenoh reports every failure as its own ZError
            self._file.close()
            raise OSError(f"zenoh: cannot open a session to {endpoint}: {exc}") from None
        self.subscriber = self.session.declare_subscriber(EVERY_KEY, self._on_sample)

    def _on_sample(self, sample) -> None:
        self._queue.append((time.time(), str(sample.key_expr), bytes(sample.payload.to_bytes())))

    def drain(self) -> None:
        while self._queue:
            t, key, payload = self._queue.popleft()
            self._file.write(json.dumps({"time_unix_s": round(t, 6), "key": key,
                                         "value": decode_zenoh(key, payload)}) + "\n")
            self.samples += 1
        self._file.flush()

    def close(self) -> None:
        self.subscriber.undeclare()
        self.session.close()
        self.drain()
        self._file.close()


class Recorder:
    """The logger's state: the .tlog, CSVs, Zenoh, and the per-source accounting."""

    def __init__(self, settings: LoggerSettings, say) -> None:
        self.settings = settings
        self.say = say
        self.summary = LogSummary(settings.out)
        self.link = GcsLink(settings.connect) if settings.connect else None
        self.writer = None
        self.csv = None
        self.zenoh = None
        try:
            if self.link is not None:
                self.writer = TlogWriter(settings.out, settings.flush_period_s)
                self.csv = CsvTables(settings.csv_dir) if settings.csv_dir else None
            if settings.zenoh:
                self.summary.zenoh_out = settings.out.with_name(settings.out.stem + ".zenoh.jsonl")
                self.zenoh = ZenohRecorder(settings.zenoh, self.summary.zenoh_out)
        except BaseException:
            self.close()
            raise
        self._clock: dict[tuple[int, int], float] = {}
        self._gap_since_timed: dict[tuple[int, int], int] = {}
        self._lost_seen: dict[tuple[int, int], int] = {}
        self._encoder = mavlink.MAVLink(None, srcSystem=GCS_SYSTEM_ID, srcComponent=GCS_COMPONENT_ID)
        self.faults = FaultLog(log, "recording")
        """Received messages whose CSV row or accounting raised, by type (each is in the .tlog all the same)."""
        if self.link is not None:
            self.link.listeners.append(self._on_frame)

    def _on_frame(self, frame: bytes, msg, sent: bool) -> None:
        if sent:
            return  # our own heartbeats (udpout) are not part of the vehicle's stream
        now = time.time()
        self.writer.write(frame, int(now * 1e6))  # a write that fails (full disk) stops the logger, loudly
        self.summary.frames += 1
        try:
            self._account(msg, now)
        except OSError:
            raise
        except Exception as exc:  # noqa: BLE001 - one odd message is counted; the .tlog already holds it
            self.faults.record(msg.get_type(), exc, msg)

    def _account(self, msg, now: float) -> None:
        """The CSV row and the per-source clock and gap accounting of one received message."""
        if self.csv is not None:
            self.csv.write(msg, now)
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        stats = self.link.stats.sources[source]
        frame_gap = stats.lost - self._lost_seen.get(source, 0)
        self._gap_since_timed[source] = self._gap_since_timed.get(source, 0) + frame_gap
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None:
            t = boot_ms / 1000.0
            previous = self._clock.get(source)
            self._clock[source] = t
            if previous is not None and t + RESTART_JUMP_S < previous:
                stats.lost -= self._gap_since_timed[source]  # the sequence restarted with the vehicle: not loss
                self._restarted(source, previous, t)
            self._gap_since_timed[source] = 0
        self._lost_seen[source] = stats.lost

    def _restarted(self, source: tuple[int, int], before_s: float, after_s: float) -> None:
        """Say so, and record the gap in the log itself."""
        self.summary.restarts += 1
        self.say(f"vehicle {source[0]}/{source[1]} restarted (its clock went from {before_s:.1f} s to "
                 f"{after_s:.1f} s); the log continues")
        text = f"logger: {source[0]}/{source[1]} restarted at t={before_s:.1f}s"
        note = mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_NOTICE, text.encode()[:50])
        self.writer.write(pack_frame(note, self._encoder))

    def run(self, stop: threading.Event) -> LogSummary:
        start = time.monotonic()
        next_heartbeat = 0.0
        while not stop.is_set():
            if self.settings.duration_s is not None and time.monotonic() - start >= self.settings.duration_s:
                break
            if self.link is not None:
                if not self.link.endpoint.listen and time.monotonic() >= next_heartbeat:
                    self.link.heartbeat()  # udpout: be a peer the vehicle sends to
                    next_heartbeat = time.monotonic() + HEARTBEAT_PERIOD_S
                self.link.receive(0.1)
                self.writer.flush_if_due()
                if self.csv is not None:
                    self.csv.flush()
            else:
                stop.wait(0.1)
            if self.zenoh is not None:
                self.zenoh.drain()
        return self.summary

    def close(self) -> None:
        if self.link is not None:
            self.summary.received = {s: st.received for s, st in self.link.stats.sources.items()}
            self.summary.lost = {s: st.lost for s, st in self.link.stats.sources.items()}
            self.summary.bad_data = self.link.stats.bad_data
            self.link.close()
        if self.zenoh is not None:
            self.zenoh.close()
            self.summary.zenoh_samples = self.zenoh.samples
        if self.csv is not None:
            self.csv.close()
        if self.writer is not None:
            self.writer.close()


def record(settings: LoggerSettings, say=print, stop: threading.Event | None = None) -> LogSummary:
    """Record until ``stop`` is set, SIGINT/SIGTERM arrive, or ``settings.duration_s`` has passed."""
    stop = stop or threading.Event()
    stop_on_signals(stop, "bicopter-gcs log")
    recorder = Recorder(settings, say)
    where = settings.connect or f"zenoh {settings.zenoh}"
    say(f"recording {where} -> {settings.out if settings.connect else recorder.summary.zenoh_out}")
    try:
        recorder.run(stop)
    finally:
        recorder.close()
    return recorder.summary
