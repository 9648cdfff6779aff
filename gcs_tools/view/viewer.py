"""`bicopter-gcs view`: watch flights in 3D and as time series, live or from a log, on Rerun.

Sources (one of):

* ``LOG.tlog``: a flight log replayed on its own clock: every series is sent whole, on the ``vehicle_time``
  timeline, so the viewer can play it at the vehicle's speed or be scrubbed.
* ``--zenoh ENDPOINT`` (repeatable): the ``bicopter/<sysid>/**`` key space of every vehicle reachable there,
  live. Zenoh peers do not route for each other, so give each vehicle's endpoint (a swarm of instances
  0..2: ``tcp/127.0.0.1:7447``, ``:7448``, ``:7449``) or one router's.
* ``--connect URL``: the MAVLink streams a vehicle sends (what `bicopter-gcs fly` raises), live. The
  default, ``udpin:0.0.0.0:14550``, is the port a PX4-style vehicle sends its ground-station traffic to,
  so the view listens beside a `bicopter-gcs fly` on 14540 without a word to the vehicle. On ``udpout``
  the view sends a heartbeat a second so that the vehicle answers; a vehicle then counts it as a ground
  station (its link-loss failsafe included).

Where it goes (any together): ``--web`` serves the web viewer (its page on ``--port``, the data on
``--grpc-port`` on 127.0.0.1 only; Rerun's page server takes no bind address and listens on every interface,
but it serves only the viewer's HTML, JavaScript and WebAssembly); ``--save FILE.rrd`` writes a recording;
``--spawn`` (the default when neither of the other two is given) starts Rerun's desktop viewer, its data port
on 127.0.0.1 only. A replay without ``--web`` sends the log and exits (the desktop viewer, a process of its
own, keeps what it got); otherwise the view runs until SIGINT/SIGTERM or ``--duration``. A viewer that stops
taking the data before the end (its window closed, or it could not start) is said on stderr, and the exit
status is 1 unless a ``--save`` recording holds it all.

The view is a client like any other: it talks to vehicles over MAVLink and Zenoh only, and reads logs.
Rerun's viewers collect usage analytics unless ``rerun analytics disable`` was run once on the machine.
"""

from __future__ import annotations

import math
import os
import socket
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs_tools.defaults import DEFAULT_CONNECT, VIEW_GRPC_PORT, VIEW_LIVE_WINDOW_S, VIEW_TRAIL_S, VIEW_WEB_PORT
from gcs_tools.logs.flightlog import COLUMNS, load_flight, vehicle_row, vehicle_time
from sitl.contract import layout
from sitl.contract import zenoh_keys as zk
from sitl.contract.mission_items import POSITIONAL, item_target
from sitl.util.arguments import stop_on_signals

APPLICATION_ID = "bicopter-gcs-view"
BATCH_PERIOD_S = 0.5
"""A live view draws what arrived every this many wall seconds (MAVLink is read as it comes): fewer, larger
chunks are what a viewer ingests fast (at 0.1 s the web viewer in a software-rendered browser fell a minute
behind a real-time flight)."""
RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024
FLUSH_TIMEOUT_S = 10.0
"""The longest the view waits on the way out for its sinks to take the last data."""
PROGRESS_PERIOD_S = 5.0
HEARTBEAT_PERIOD_S = 1.0
TRUTH_ORDER = [layout.X, layout.Y, layout.Z, layout.VX, layout.VY, layout.VZ, layout.ROLL, layout.PITCH, layout.YAW,
               layout.ROLL_RATE, layout.PITCH_RATE, layout.YAW_RATE]
"""A Zenoh state sample (the paper's state order) as the truth columns of :data:`gcs_tools.logs.flightlog.COLUMNS`."""
REFERENCE_ORDER = [layout.X, layout.Y, layout.Z, layout.VX, layout.VY, layout.VZ, layout.YAW]


class ViewError(Exception):
    """The view cannot start (a busy port, no display, no Rerun)."""


@dataclass
class ViewSettings:
    log: Path | None = None
    zenoh: list[str] = field(default_factory=list)
    connect: str | None = None
    web: bool = False
    port: int = VIEW_WEB_PORT
    grpc_port: int = VIEW_GRPC_PORT
    save: Path | None = None
    spawn: bool = False
    duration_s: float | None = None
    vehicle_file: Path | None = None
    trail_s: float = VIEW_TRAIL_S
    window_s: float | None = None
    """Seconds of plot before the time cursor; None: VIEW_LIVE_WINDOW_S live, the whole flight for a replay."""
    allow_truncated: bool = False


@dataclass
class ViewSummary:
    samples: dict[int, int] = field(default_factory=dict)
    """Samples drawn per vehicle (sysid)."""
    url: str | None = None
    saved: Path | None = None
    viewer_lost: str | None = None
    """Why a viewer stopped taking the data before the end (None: every viewer took all of it)."""

    def describe(self) -> str:
        vehicles = ", ".join(f"vehicle {s}: {n} samples" for s, n in sorted(self.samples.items())) or "no vehicle"
        return f"view: {vehicles}" + (f"; recording {self.saved}" if self.saved else "")


def _import_rerun():
    try:
        import rerun as rr
    except ImportError:
        raise ViewError("the view needs Rerun: pip install -e '.[view]' (rerun-sdk)") from None
    return rr


def _check_port(port: int, what: str) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        try:
            probe.bind(("127.0.0.1", port))
        except OSError as exc:
            raise ViewError(f"cannot serve the {what} on 127.0.0.1:{port}: {exc.strerror}") from None


class View:
    """A recording, its sinks and its scene (see the module docstring)."""

    def __init__(self, settings: ViewSettings, say=print) -> None:
        rr = _import_rerun()
        from gcs_tools.view.scene import Airframe, Scene, blueprint

        self.rr, self.settings, self.say = rr, settings, say
        self._blueprint = blueprint
        self._seen: set[int] = set()
        try:
            airframe = Airframe.from_vehicle_file(settings.vehicle_file)
        except ValueError as exc:
            raise ViewError(str(exc)) from None
        spawn = settings.spawn or not (settings.web or settings.save)
        if settings.web:
            _check_port(settings.port, "web viewer")
            _check_port(settings.grpc_port, "viewer's data (gRPC)")
        if spawn and sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                               or os.environ.get("WAYLAND_DISPLAY")):
            raise ViewError("no display for the desktop viewer: use --web (a browser) or --save FILE.rrd")
        name = settings.log.name if settings.log else "live"
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{APPLICATION_ID}-{name}-{os.getpid()}")
        self.summary = ViewSummary(saved=settings.save)
        sinks = []
        if settings.save is not None:
            settings.save.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(settings.save)))
        grpc_url = f"rerun+http://127.0.0.1:{settings.grpc_port}/proxy"
        if settings.web:
            sinks.append(rr.GrpcServerSink(bind_ip="127.0.0.1", port=settings.grpc_port))
        if spawn:
            # The desktop viewer listens for data on a port of its own (beside the web viewer's, with --web).
            viewer_port = settings.grpc_port + 1 if settings.web else settings.grpc_port
            try:
                # Not rr.spawn: that one asks whether a global recording is enabled, and with none (there is
                # no rr.init here) it logs "Rerun is disabled" and starts nothing; and it binds 0.0.0.0.
                rr.Viewer.spawn(port=viewer_port, detach_process=True, executable_path=_viewer_executable(),
                                extra_args=["--bind", "127.0.0.1"])
            except Exception as exc:  # noqa: BLE001 - rerun raises what the process start raised
                raise ViewError(f"cannot start Rerun's desktop viewer: {exc}") from None
            sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{viewer_port}/proxy"))
        try:
            rr.set_sinks(*sinks, recording=self.rec)
        except RuntimeError as exc:  # e.g. the --save path is a directory or cannot be written
            raise ViewError(f"cannot start the view's outputs: {exc}") from None
        self.rec.send_recording_name(name)
        if settings.web:
            rr.serve_web_viewer(web_port=settings.port, open_browser=False, connect_to=grpc_url)
            self.summary.url = web_url(settings.port, grpc_url)
            say(f"web viewer: {self.summary.url}")
        self.window_s = settings.window_s if settings.window_s is not None or settings.log else VIEW_LIVE_WINDOW_S
        self.scene = Scene(self.rec, airframe, trail_s=settings.trail_s, on_new_vehicle=self._new_vehicle)
        self.rec.send_blueprint(blueprint([], self.window_s))

    def _new_vehicle(self, sysids: list[int]) -> None:
        self.rec.send_blueprint(self._blueprint(sysids, self.window_s))
        new = sorted(set(sysids) - self._seen)
        self._seen |= set(sysids)
        self.say(f"vehicle {', '.join(map(str, new))} appeared ({len(sysids)} in view)")

    def close(self) -> None:
        self.summary.samples = {s: t.samples for s, t in self.scene.tracks.items()}
        try:
            self.rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except RuntimeError as exc:  # a viewer that went away (its window closed, or it could not start)
            self.summary.viewer_lost = str(exc).splitlines()[0]
        self.rec.disconnect()

    # -- sources -------------------------------------------------------------------------------------------

    def replay(self, path: Path) -> None:
        """Send a whole .tlog (see :func:`gcs_tools.logs.flightlog.load_flight`)."""
        flight = load_flight(path, allow_truncated=self.settings.allow_truncated)
        sysid = flight.sysid
        self.scene.track(sysid)
        # The truth first: the estimator error is drawn against it.
        for name in ("truth", *(n for n in COLUMNS if n != "truth")):
            series = flight.series[name]
            self.scene.send(sysid, name, series.t_s, series.values)
        for t_s, text in flight.statustexts:
            self.scene.event(sysid, t_s, text)
        if flight.home is not None and flight.mission:
            here, points, labels = (0.0, 0.0, 0.0), [], []
            for seq, item in enumerate(flight.mission):
                if item.command in POSITIONAL:  # a take-off or landing at lat = lon = 0 is where the last one was
                    here = item_target(item, flight.home, here)
                    points.append(here)
                    labels.append(f"{seq}")
            self.scene.mission(points, labels)
        self.scene.advance()
        self.say(f"replayed {path}: {sum(len(s) for s in flight.series.values())} samples of vehicle {sysid}, "
                 f"{flight.flown.t_s[0] if len(flight.flown) else 0:.1f}-"
                 f"{flight.flown.t_s[-1] if len(flight.flown) else 0:.1f} s of its clock")

    def live_zenoh(self, endpoints: list[str], stop: threading.Event) -> None:
        """Draw the ``bicopter/<sysid>/**`` samples of every vehicle reachable at ``endpoints`` until stopped."""
        import zenoh

        from gcs_tools.logs.logger import decode_zenoh
        from sitl.contract.zenoh_keys import client_config

        queue: deque = deque()
        try:
            session = zenoh.open(client_config(*endpoints))
        except Exception as exc:  # noqa: BLE001 - zenoh reports every failure as its own ZError
            raise ViewError(f"zenoh: cannot open a session to {', '.join(endpoints)}: {exc}") from None
        subscriber = session.declare_subscriber(
            zk.EVERY_SERIES, lambda sample: queue.append((str(sample.key_expr), bytes(sample.payload.to_bytes()))))
        self.say(f"listening on zenoh {', '.join(endpoints)} ({zk.EVERY_SERIES})")
        modes: dict[int, tuple] = {}
        try:
            def collect(deadline: float) -> None:
                stop.wait(max(deadline - time.monotonic(), 0.0))  # Zenoh's own thread fills the queue meanwhile
                self._drain_zenoh(queue, decode_zenoh, modes)

            self._loop(stop, collect)
        finally:
            subscriber.undeclare()
            session.close()

    def _drain_zenoh(self, queue: deque, decode, modes: dict) -> None:
        batch: dict[tuple[int, str], list] = {}
        while queue:
            key, payload = queue.popleft()
            parts = key.split("/")
            if len(parts) != 3 or not parts[1].isdigit():
                continue
            sysid, leaf = int(parts[1]), parts[2]
            value = decode(key, payload)
            if leaf == zk.STATUS:
                if isinstance(value, dict) and isinstance(value.get("t_s"), int | float):
                    state = (value.get("mode"), value.get("armed"))
                    if modes.get(sysid) != state:
                        modes[sysid] = state
                        armed = "armed" if state[1] else "disarmed"
                        self.scene.event(sysid, float(value["t_s"]), f"{state[0]}, {armed}")
                continue
            if not isinstance(value, list) or not all(isinstance(v, float) for v in value):
                continue
            for name, row in _zenoh_rows(leaf, value):
                batch.setdefault((sysid, name), []).append(row)
        self._send_batch(batch)

    def live_mavlink(self, url: str, stop: threading.Event) -> None:
        """Draw the MAVLink streams of every vehicle heard on ``url`` until stopped."""
        from gcs_tools.client.link import GcsLink

        link = GcsLink(url)
        # Bursts while a batch is drawn wait in the socket: a few MB of it (the default, about 200 kB, holds
        # a few hundred datagrams: a quarter of a second of a fast vehicle's streams).
        link.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        self.say(f"listening on MAVLink {url}")
        clocks: dict[int, float] = {}
        state = {"next_heartbeat": 0.0}

        def collect(deadline: float) -> None:
            """Read every datagram as it comes until ``deadline``, then draw them as one batch."""
            batch: dict[tuple[int, str], list] = {}
            while True:
                if not link.endpoint.listen and time.monotonic() >= state["next_heartbeat"]:
                    link.heartbeat()
                    state["next_heartbeat"] = time.monotonic() + HEARTBEAT_PERIOD_S
                left = deadline - time.monotonic()
                for msg in link.receive(min(max(left, 0.0), 0.05)):
                    read(msg, batch)
                if left <= 0 or stop.is_set():
                    break
            self._send_batch(batch)

        def read(msg, batch: dict) -> None:
            if msg.get_srcComponent() != 1 or msg.get_srcSystem() == link.encoder.srcSystem:
                return
            sysid = msg.get_srcSystem()
            stamp = vehicle_time(msg)
            if stamp is not None:
                clocks[sysid] = stamp
            t = clocks.get(sysid)
            if t is None:
                return
            if msg.get_type() == "STATUSTEXT":
                text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
                self.scene.event(sysid, t, text.rstrip("\x00"))
                return
            row = vehicle_row(msg)
            if row is not None:
                batch.setdefault((sysid, row[0]), []).append((t, *row[1]))

        try:
            self._loop(stop, collect)
        finally:
            link.close()

    def _send_batch(self, batch: dict[tuple[int, str], list]) -> None:
        # The truth first (the estimator error is drawn against it), then the rest, then the paths.
        for (sysid, name), rows in sorted(batch.items(), key=lambda item: item[0][1] != "truth"):
            data = np.asarray(rows, dtype=float)
            order = np.argsort(data[:, 0], kind="stable")
            self.scene.send(sysid, name, data[order, 0], data[order, 1:])
        if batch:
            self.scene.advance()

    def _loop(self, stop: threading.Event, collect) -> None:
        """``collect(deadline)`` gathers a batch until the wall-clock deadline and draws it, every BATCH_PERIOD_S,
        until stopped or ``--duration``; a last batch on the way out."""
        start = time.monotonic()
        next_progress = start + PROGRESS_PERIOD_S
        end = math.inf if self.settings.duration_s is None else start + self.settings.duration_s
        while not stop.is_set() and time.monotonic() < end:
            collect(min(time.monotonic() + BATCH_PERIOD_S, end))
            if time.monotonic() >= next_progress:
                next_progress += PROGRESS_PERIOD_S
                counts = ", ".join(f"vehicle {s}: {t.samples} samples, t={t.last_t_s:.1f} s"
                                   for s, t in sorted(self.scene.tracks.items()))
                self.say(counts or "no vehicle heard yet")
        collect(time.monotonic())

    def serve(self, stop: threading.Event) -> None:
        """Keep the viewers' data served until stopped (a replay on --web or --spawn)."""
        start = time.monotonic()
        while not stop.is_set():
            if self.settings.duration_s is not None and time.monotonic() - start >= self.settings.duration_s:
                break
            stop.wait(0.2)


def _zenoh_rows(leaf: str, value: list[float]):
    """The flight-log series of one decoded Zenoh sample: (name, (t_s, columns...)) pairs."""
    t_s, rest = value[0], value[1:]
    if leaf == zk.TRUTH and len(rest) == layout.N_STATES:
        yield "truth", (t_s, *(rest[i] for i in TRUTH_ORDER))
    elif leaf == zk.ESTIMATE and len(rest) == layout.N_STATES:
        full = [rest[i] for i in TRUTH_ORDER]
        yield "estimate", (t_s, *full[:6])
        yield "attitude", (t_s, *full[6:])
    elif leaf == zk.REFERENCE and len(rest) == layout.N_STATES:
        yield "reference", (t_s, *(rest[i] for i in REFERENCE_ORDER))
    elif leaf == zk.INPUT and len(rest) == 2 * layout.N_INPUTS:
        commanded, applied = rest[:4], rest[4:]
        clipped = any(abs(c - a) > 1e-9 for c, a in zip(commanded, applied, strict=True))
        yield "inputs", (t_s, *applied, *commanded, float(clipped))
    elif leaf == zk.WIND and len(rest) == 3:
        yield "wind", (t_s, *rest, math.nan, math.nan)
    elif leaf == zk.BATTERY and len(rest) == len(COLUMNS["battery"]):
        yield "battery", (t_s, *rest)


def _viewer_executable() -> str | None:
    """The ``rerun`` viewer installed beside this Python (a venv's, whether or not it is on PATH); None: PATH's."""
    beside = Path(sys.executable).with_name("rerun.exe" if sys.platform == "win32" else "rerun")
    return str(beside) if beside.is_file() else None


def web_url(web_port: int, grpc_url: str) -> str:
    """The page of the web viewer that opens ``grpc_url``."""
    from urllib.parse import quote

    return f"http://127.0.0.1:{web_port}/?url={quote(grpc_url, safe='')}"


def run_view(settings: ViewSettings, say=print, stop: threading.Event | None = None) -> ViewSummary:
    """Run the view until its source is drawn (a replay to a file) or it is stopped (SIGINT/SIGTERM,
    ``stop``, ``settings.duration_s``)."""
    stop = stop or threading.Event()
    stop_on_signals(stop, "bicopter-gcs view")
    view = View(settings, say)
    try:
        if settings.log is not None:
            view.replay(settings.log)
            if settings.web:
                say("serving the replay until interrupted (Ctrl-C)" if settings.duration_s is None
                    else f"serving the replay for {settings.duration_s:g} s")
                view.serve(stop)
        elif settings.zenoh:
            view.live_zenoh(settings.zenoh, stop)
        else:
            view.live_mavlink(settings.connect or DEFAULT_CONNECT, stop)
    finally:
        view.close()
    return view.summary
