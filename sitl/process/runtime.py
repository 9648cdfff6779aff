"""`bicopter-sitl`: the real-time (or faster) MAVLink vehicle process.

One loop, one thread: wait for the next tick (servicing the sockets meanwhile), handle what arrived,
advance the autopilot and the vehicle by one control period, send what is due. In lockstep the wait is
empty and the loop runs as fast as it can; the flight is the same either way, because every decision
is taken on sim time.
"""

from __future__ import annotations

import faulthandler
import logging
import os
import select
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from sitl.autopilot.commander import Autopilot
from sitl.contract.geodesy import Home
from sitl.contract.layout import X, Y
from sitl.contract.wire import API_PORT, API_REMOTE_PORT, GCS_PORT, GCS_REMOTE_PORT, parse_address
from sitl.contract.zenoh_keys import default_config
from sitl.link.component_metadata import write_metadata
from sitl.link.ftp import FtpService
from sitl.link.pacing import DEFAULT_GRACE_S, Pacing, PacingState
from sitl.link.server import VehicleServer
from sitl.link.signing import SigningPolicy, default_timestamp_file
from sitl.link.udp import UdpLink
from sitl.link.zenoh_telemetry import ZenohTelemetry, load_config_file
from sitl.logger.flight_log import WRITE_TIMEOUT_S, FlightLogger
from sitl.logger.log_store import LogStore
from sitl.model.config import SimConfig
from sitl.process.clock import TickClock
from sitl.sim.vehicle import MAX_BLOCK_TICKS, Vehicle

log = logging.getLogger("bicopter-sitl")
STATUS_PERIOD_S = 5.0
REBOOT_SILENCE_S = 1.0
"""Wall time a reboot keeps the vehicle silent (a PX4 board takes a few seconds; a ground station sees
the heartbeats stop, then a vehicle whose boot time and sequence numbers start again)."""


@dataclass(frozen=True)
class RunSummary:
    """How a run went, for scripts (``bicopter-sitl --summary FILE`` writes it as JSON)."""

    sim_s: float
    wall_s: float
    ticks: int
    lateness_p99_ms: float
    lateness_max_ms: float
    message_faults: int
    """Received messages whose handling raised (each answered and counted; see VehicleServer.dispatch)."""
    waiting_s: float = 0.0
    """Wall time spent waiting for a pacing client (``--paced``): at the start, at each grant reached."""

    @property
    def speedup(self) -> float:
        """Sim time per wall second of running (waiting for a pacer excluded)."""
        running = self.wall_s - self.waiting_s
        return self.sim_s / running if running > 0 else float("inf")

    def as_dict(self) -> dict:
        return {**asdict(self), "speedup": self.speedup}


@dataclass
class SitlSettings:
    """What the command line decides (see ``bicopter-sitl --help``)."""

    speedup: float | None = 1.0
    """Sim seconds per wall second (None: as fast as possible); with ``paced``, the pace once a pacer is lost."""
    paced: bool = False
    """Client-paced lockstep (:mod:`sitl.link.pacing`)."""
    pace_grace_s: float = DEFAULT_GRACE_S
    instance: int = 0
    sysid: int | None = None
    outs: list[str] = field(default_factory=list)
    listens: list[str] = field(default_factory=list)
    remote_host: str = "127.0.0.1"
    home: Home = field(default_factory=Home)
    seed: int | None = None
    duration_s: float | None = None
    zenoh: bool = True
    zenoh_config: Path | None = None
    zenoh_rate_hz: float = 20.0
    signing_key: bytes | None = None
    """32-byte MAVLink signing key (None: signing off)."""
    signing_timestamp_file: Path | None = None
    """Where the signing timestamp survives restarts (None: :func:`sitl.link.signing.default_timestamp_file`)."""
    max_block_ticks: int = MAX_BLOCK_TICKS
    """Longest block of ticks run in one call when not paced by the wall clock (1: tick by tick)."""
    storage_dir: Path | None = None
    """The vehicle's storage, what MAVLink FTP shows as ``/`` (PX4's SD card): None for
    :func:`default_storage_dir`."""
    log_dir: Path | None = None
    """Where the ULog flight logs go (:mod:`sitl.logger.flight_log`); None: ``log`` in the storage."""
    flight_log: bool = True
    """Write flight logs (as ``SDLOG_MODE`` says); False: none (the logs already there are still listed)."""

    @property
    def system_id(self) -> int:
        return self.instance + 1 if self.sysid is None else self.sysid

    @property
    def storage(self) -> Path:
        return self.storage_dir if self.storage_dir is not None else default_storage_dir(self.instance)

    @property
    def logs(self) -> Path:
        return self.log_dir if self.log_dir is not None else self.storage / "log"


def default_storage_dir(instance: int) -> Path:
    """``$XDG_STATE_HOME/bicopter-sitl/instance-N`` (``~/.local/state`` without XDG): a vehicle's storage by
    default, one per instance, as each PX4 SITL instance has a root file system of its own."""
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "bicopter-sitl" / f"instance-{instance}"


def open_links(settings: SitlSettings, signing: SigningPolicy | None = None) -> list[UdpLink]:
    """PX4 SITL's two links (API and GCS, ports offset by the instance), plus --out and --listen links.

    Each link has an encoder of its own, so that its sequence numbers count its own frames (a MAVLink
    channel, as in PX4): a receiver on one link sees no gaps that the other link's traffic made.
    """
    def encoder() -> mavlink.MAVLink:
        enc = mavlink.MAVLink(None, srcSystem=settings.system_id, srcComponent=1)
        if signing is not None:
            signing.sign_outgoing(enc, link_id=len(links))
        return enc

    n = settings.instance
    links: list[UdpLink] = []
    try:
        links.append(UdpLink("api", ("0.0.0.0", API_PORT + n), (settings.remote_host, API_REMOTE_PORT + n), encoder()))
        links.append(UdpLink("gcs", ("0.0.0.0", GCS_PORT + n), (settings.remote_host, GCS_REMOTE_PORT), encoder()))
        for i, text in enumerate(settings.outs):
            links.append(UdpLink(f"out{i}", ("0.0.0.0", 0), parse_address(text), encoder()))
        for i, text in enumerate(settings.listens):
            links.append(UdpLink(f"listen{i}", parse_address(text), None, encoder()))
    except (OSError, ValueError):
        for link in links:
            link.close()
        raise
    return links


class Sitl:
    """The vehicle process: vehicle, autopilot, MAVLink server and the tick clock."""

    def __init__(self, config: SimConfig, settings: SitlSettings) -> None:
        self.config = config
        self.settings = settings
        self.vehicle = Vehicle(config, settings.seed)
        self.vehicle.warm_up()
        self.autopilot = Autopilot(self.vehicle, home=settings.home)
        self.signing = None
        if settings.signing_key is not None:
            self.signing = SigningPolicy(settings.signing_key, settings.signing_timestamp_file
                                         or default_timestamp_file(settings.system_id))
        self.pacing = Pacing(config.timing.control_dt_s, settings.pace_grace_s) if settings.paced else None
        etc = settings.storage / "etc"
        try:
            for folder in (etc, settings.logs):
                folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OSError(f"cannot make the vehicle's storage {folder}: {exc.strerror}") from exc
        self.links = open_links(settings, self.signing)
        self.log_store = LogStore(settings.logs)  # the logs on disk are listed whether or not this run writes one
        self.ftp = FtpService(settings.storage, {"log": settings.logs, "etc": etc})
        self.server = VehicleServer(self.autopilot, self.links, settings.system_id, settings.home, self.signing,
                                    self.pacing, self.log_store, self.ftp)
        try:  # from the parameter table as bound: the vehicle file's values are the defaults it documents
            self.server.metadata = write_metadata(etc, self.server.params.table.defaults)
        except OSError as exc:
            for link in self.links:
                link.close()
            raise OSError(f"cannot write the component metadata into {etc}: {exc.strerror}") from exc
        self.clock = TickClock(config.timing.control_dt_s, None if settings.paced else settings.speedup)
        self.flight_log = FlightLogger(settings.logs, settings.home) if settings.flight_log else None
        if self.flight_log is not None:
            self.flight_log.bind(self.autopilot, self.server.params.table)
        self.telemetry = None
        if settings.zenoh:
            try:
                zconfig = (load_config_file(settings.zenoh_config) if settings.zenoh_config
                           else default_config(settings.instance))
                self.telemetry = ZenohTelemetry(self.autopilot, self.server.params.table, settings.system_id,
                                                zconfig, settings.zenoh_rate_hz, self.clock)
            except (OSError, ValueError):
                for link in self.links:
                    link.close()
                raise
        self.stopping = False
        self.stop_watchdog_armed = False
        """Whether faulthandler's watchdog ends the process if it takes too long (after a signal, a dead loop)."""
        self._waiting_s = self._waiting_since = 0.0
        self._shut_down = False
        self.run_summary: RunSummary | None = None

    def _service(self, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` for datagrams and handle them (wall-clock protocol service)."""
        ready, _, _ = select.select([link.sock for link in self.links], [], [], min(timeout_s, 0.05))
        if ready:
            self.server.poll()
        self.server.service_wall_clock()

    def run(self, before_tick: Callable[[int], None] | None = None,
            timeline: dict[int, Callable[[], None]] | None = None) -> None:
        """Run until stopped (SIGINT/SIGTERM, :meth:`stop`) or ``settings.duration_s`` of sim time.

        A command timeline in sim time (scripted runs, the determinism tests): ``before_tick(tick)``, if
        given, runs after the network input of each tick and before the tick itself (and keeps the loop
        tick by tick); ``timeline[tick]()`` runs at just those ticks, with blocks of ticks between them.
        """
        started = time.monotonic()
        next_status = started + STATUS_PERIOD_S
        ticks_limit = None if self.settings.duration_s is None else round(self.settings.duration_s / self.clock.dt_s)
        timeline = dict(timeline or {})
        while not self.stopping and (ticks_limit is None or self.clock.ticks < ticks_limit):
            if time.monotonic() >= next_status:
                next_status += STATUS_PERIOD_S
                self._status_line()
            if self.pacing is not None and not self._paced_tick_may_run():
                self._waiting_s += time.monotonic() - self._waiting_since
                continue
            self.clock.wait(self._service)
            limit = 1 if before_tick is not None else self._block_limit(ticks_limit, timeline)
            action = timeline.pop(self.clock.ticks, None)
            ran = self.step(before_tick, limit, action)
            self.clock.tick_done(ran)
        wall = time.monotonic() - started
        report = self.clock.report()
        self.run_summary = RunSummary(self.clock.sim_time_s, wall, self.clock.ticks, report.lateness_p99_ms,
                                      report.lateness_max_ms, self.server.faults.total, self._waiting_s)
        log.warning("ran %.3f s of sim time in %.3f s of wall time (%.1fx real time%s)", self.clock.sim_time_s, wall,
                    self.run_summary.speedup,
                    f"; {self._waiting_s:.3f} s waiting for a pacer" if self.pacing is not None else "")
        self.shutdown()

    def _block_limit(self, ticks_limit: int | None, timeline: dict) -> int:
        """The most ticks the next step may run as one block, before the step's own input and the
        autopilot have had their say: 1 when paced by the wall clock (every tick has its release time);
        otherwise up to the duration's end and the next timeline entry (the step itself limits it further:
        the pacer's grant and held setpoints, the next stream or Zenoh sample due)."""
        limit = self.settings.max_block_ticks
        if self.clock.speedup is not None or limit <= 1:
            return 1
        k = self.clock.ticks
        if ticks_limit is not None:
            limit = min(limit, ticks_limit - k)
        later = min((tick for tick in timeline if tick > k), default=None) if timeline else None
        if later is not None:
            limit = min(limit, later - k)
        return max(1, limit)  # the pacer's grant and held setpoints: in step, after its input

    def _paced_tick_may_run(self) -> bool:
        """Client-paced lockstep: True when the next tick may run; otherwise wait a little for the pacer
        (telling it once that its grant is reached) and return False."""
        pacing = self.pacing
        self._waiting_since = time.monotonic()
        pace = (self.settings.speedup or None) if pacing.state is PacingState.FREE else None
        if self.clock.speedup != pace:  # a pacer lost or (re)attached: the clock follows
            self.clock.set_speedup(pace)
        if pacing.may_run(self.autopilot.t_s):
            return True
        reached = pacing.reached(self.autopilot.t_s)
        if reached is not None:
            msg, link, addr = reached
            link.send(msg, addr)
        ready, _, _ = select.select([link.sock for link in self.links], [], [], 0.05)
        if ready:
            self.server.poll()  # grants, and the pacer's messages, which act at this tick
        if pacing.check_grace(time.monotonic(), self.autopilot.armed):
            log.warning("pacing client silent for %.1f s: running free", pacing.grace_s)
            self.server.announce_pacing()
        self.server.flush_messages()  # what the commands handled here said, before the next tick
        self.server.heartbeat_if_changed()
        self.server.service_wall_clock()
        return False

    def step(self, before_tick: Callable[[int], None] | None = None, max_ticks: int = 1,
             action: Callable[[], None] | None = None) -> int:
        """One step of the vehicle process, once its time has come: the network input, ``before_tick`` or
        ``action``, up to ``max_ticks`` ticks of the autopilot and the vehicle (as many as nothing happens
        at: :meth:`Autopilot.block_ticks`, and one after an input that has something to announce), then
        every output that is due. Returns the ticks run. The one copy of this sequence (the fuzzers tick
        the vehicle with it too)."""
        self.server.poll()
        if self.server.reboot_requested:
            self.reboot()
        if before_tick is not None:
            before_tick(self.clock.ticks)
        if action is not None:
            action()
        if max_ticks > 1 and self.pacing is not None and self.pacing.state is PacingState.PACED:
            max_ticks = max(1, self.pacing.ticks_allowed(self.vehicle.ticks, max_ticks))  # what this input holds
        n = 1
        if max_ticks > 1 and not self.server.events_pending():
            n = self.server.ticks_until_due(max_ticks)
            if self.telemetry is not None:
                n = self.telemetry.ticks_until_due(n)
            n = self.autopilot.block_ticks(n)
        ran = self.autopilot.advance(n)
        if self.flight_log is not None:
            self.flight_log.update()
        self.server.stream()
        if self.telemetry is not None:
            self.telemetry.publish()
        self.server.service_wall_clock()
        return ran

    def reboot(self) -> None:
        """PREFLIGHT_REBOOT_SHUTDOWN, as a PX4 reboot looks to a ground station, in-process.

        Silent for :data:`REBOOT_SILENCE_S` (what arrives meanwhile is read and dropped), then a new
        vehicle and autopilot at rest where the old one stood, booting in Hold, disarmed, with the boot
        time and every link's sequence numbers starting from zero. What PX4 keeps in flash is kept: the
        parameters, the mission, fence and rally lists. The system id stays (a new MAV_SYS_ID takes effect
        when the process starts again: the Zenoh keys and the links are named by it).
        """
        old_ap, old_server = self.autopilot, self.server
        log.warning("reboot requested: restarting the vehicle state")
        deadline = time.monotonic() + REBOOT_SILENCE_S
        while not self.stopping and time.monotonic() < deadline:
            ready, _, _ = select.select([link.sock for link in self.links], [], [], 0.05)
            for link in self.links:
                if link.sock in ready:
                    link.receive()
        vehicle = Vehicle(old_ap.vehicle.config, self.settings.seed)
        vehicle.x[X], vehicle.x[Y] = old_ap.vehicle.x[X], old_ap.vehicle.x[Y]  # where it stood, on the ground
        vehicle.set_payload(old_ap.vehicle.payload)
        self.vehicle = vehicle
        self.autopilot = Autopilot(vehicle, old_ap.params, self.settings.home)
        self.autopilot.set_mission(list(old_ap.missions.items))
        for link in self.links:
            link.encoder.seq = 0
        self.server = VehicleServer(self.autopilot, self.links, old_server.sysid, self.settings.home, self.signing,
                                    self.pacing, self.log_store, self.ftp, old_server.metadata)
        self.server.params.table.defaults = old_server.params.table.defaults  # what a reset restores: the boot's
        for mission_type, items in old_server.missions.stores.items():
            self.server.missions.stores[mission_type] = list(items)
        self.autopilot.set_fence(self.server.missions.stores[1])
        self.autopilot.set_rally(self.server.missions.stores[2])
        if self.telemetry is not None:
            self.telemetry.rebind(self.autopilot, self.server.params.table)
        if self.flight_log is not None:
            self.flight_log.bind(self.autopilot, self.server.params.table)  # ends the old boot's log
        if self.pacing is not None:
            self.pacing.restart()  # a pacer attaches to the new boot as to a new vehicle
        self.server.service_wall_clock()  # the first heartbeat of the new boot, at once

    def _status_line(self) -> None:
        r = self.clock.report()
        paced = ""
        if self.pacing is not None:
            paced = f", lockstep {self.pacing.state.value}"
            if self.pacing.pacer is not None:
                paced += f" by {self.pacing.pacer[0]}/{self.pacing.pacer[1]} to {self.pacing.grant_s:.2f} s"
        log.info("t=%.1f s sim, speed-up %.1fx, tick lateness p50 %.2f ms p99 %.2f ms max %.2f ms, mode %s%s%s%s",
                 r.sim_time_s, r.achieved_speedup, r.lateness_p50_ms, r.lateness_p99_ms, r.lateness_max_ms,
                 self.autopilot.mode.name, ", armed" if self.autopilot.armed else "", paced,
                 f"; {self.signing.summary()}" if self.signing else "")

    def stop(self, *_args) -> None:
        self.stopping = True

    def shutdown(self) -> None:
        """Disarm, say so, close the links (once; also after the loop died, so each step is guarded)."""
        if self._shut_down:
            return
        self._shut_down = True
        try:
            if self.autopilot.armed:
                self.autopilot.disarm(force=True, reason="shutdown")
            if self.flight_log is not None:
                self.flight_log.update()  # the disarming's message, into the log it ends
            self.server.flush_messages()
            self.server.heartbeat_if_changed()
        except Exception:  # noqa: BLE001 - the links and the Zenoh session are closed whatever state this is in
            log.exception("shutdown: could not disarm and announce it")
        if self.flight_log is not None:
            if self.stop_watchdog_armed and self.flight_log.busy:
                # Stopping by a signal gives the process STOP_GRACE_S; a flight log still being written gets its
                # own bound (a minute of flight takes about a second), then the watchdog's grace again.
                faulthandler.dump_traceback_later(WRITE_TIMEOUT_S + STOP_GRACE_S, exit=True)
            self.flight_log.close()
        if self.signing is not None:
            log.warning("%s", self.signing.summary())
            try:
                self.signing.save(force=True)
            except OSError:
                log.exception("shutdown: could not save the signing timestamp")
        for link in self.links:
            by_type = ", ".join(f"{kind} {n}" for kind, n in sorted(link.counters.by_type.items()))
            log.warning("%s: sent %d frames (sequence numbers), %d datagrams, received %d messages (%s), %d bad",
                        link.describe(), link.counters.frames, link.counters.sent, link.counters.messages,
                        by_type or "none", link.counters.bad_data)
            link.close()
        if self.telemetry is not None:
            self.telemetry.close()


STOP_GRACE_S = 1.0
"""After SIGINT/SIGTERM (or a dead loop), the longest the process takes to end before it is forced."""
EXIT_LOOP_DIED = 70
"""Exit code when the simulation loop raised (EX_SOFTWARE)."""


def install_signal_handlers(sitl: Sitl) -> None:
    """SIGINT/SIGTERM end the process, whatever state its threads are in.

    The first signal asks the loop to stop (it shuts down cleanly within a tick) and arms
    faulthandler's watchdog, a C thread that needs no interpreter lock: if the process has not ended
    within :data:`STOP_GRACE_S`, it prints every thread's stack and exits 1. A second signal ends the
    process at once (exit 128 + signal). The signals are watched by a thread of their own, woken through
    ``signal.set_wakeup_fd``, so that a main thread blocked in a call that never returns to Python is no
    obstacle; the main-thread handler only sets the stop flag.
    """
    reader, writer = socket.socketpair()
    reader.setblocking(True)
    writer.setblocking(False)
    signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
    sitl.signal_sockets = (reader, writer)  # alive as long as the process: the C handler writes to it
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, sitl.stop)

    def watch() -> None:
        received = 0
        while True:
            data = reader.recv(64)
            for signum in data:
                if signum not in (signal.SIGINT, signal.SIGTERM):
                    continue
                received += 1
                sitl.stop()
                if received == 1:
                    print(f"bicopter-sitl: {signal.Signals(signum).name}, stopping (a second signal forces it)",
                          file=sys.stderr, flush=True)
                    faulthandler.dump_traceback_later(STOP_GRACE_S, exit=True)
                    sitl.stop_watchdog_armed = True
                else:
                    print(f"bicopter-sitl: second signal ({signal.Signals(signum).name}): exiting now",
                          file=sys.stderr, flush=True)
                    faulthandler.dump_traceback(all_threads=True)
                    os._exit(128 + signum)

    threading.Thread(target=watch, name="signal-watch", daemon=True).start()


def exit_after_loop_death(sitl: Sitl) -> None:
    """The loop raised: traceback on stderr, best-effort shutdown, exit :data:`EXIT_LOOP_DIED` within a second.

    ``os._exit`` rather than ``sys.exit``: no thread the process still has (Zenoh's among them) can keep
    it alive as a silent zombie, and the watchdog covers a shutdown that hangs.
    """
    traceback.print_exc()
    print("bicopter-sitl: the simulation loop died (traceback above); exiting", file=sys.stderr, flush=True)
    faulthandler.dump_traceback_later(STOP_GRACE_S, exit=True)
    sitl.stop_watchdog_armed = True
    try:
        sitl.shutdown()
    except Exception:  # noqa: BLE001 - exiting anyway
        log.exception("shutdown after the loop died")
    end_process(EXIT_LOOP_DIED)


def end_process(code: int) -> None:
    """Flush the logs and streams and end the process now, without the interpreter's finalization.

    Everything the vehicle owns is closed by :meth:`Sitl.shutdown` before this; tearing down numba,
    SciPy and Zenoh module by module takes most of a second more on a loaded machine and can hang on a
    native thread, which is how a vehicle becomes a process that is alive but silent.
    """
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
