"""The vehicle's MAVLink face: one :class:`VehicleServer` per vehicle, made of small parts.

* :mod:`sitl.link.receiver`: reading the links, signing and addressing, the fault boundary, routing;
* :mod:`sitl.link.commands`: COMMAND_LONG / COMMAND_INT, one handler per MAV_CMD;
* :mod:`sitl.link.setpoints`: offboard setpoints, sticks and SET_MODE;
* :mod:`sitl.link.param_protocol`, :mod:`sitl.link.mission_protocol`: the two list protocols;
* :mod:`sitl.link.log_protocol`, :mod:`sitl.link.ftp`, :mod:`sitl.link.shell`: log download, MAVLink
  FTP and the shell;
* :mod:`sitl.link.streams` and :mod:`sitl.link.scheduler`: what each stream says (a function of the
  autopilot's telemetry snapshot) and when it is due;
* this module: the outputs they share (broadcast, STATUSTEXT, the heartbeat) and the order of one step's
  output.

PX4 conventions. Stream periods are sim time (a log of a run is the same at any speed-up); the
heartbeat is also sent at least once a second of wall time, so that clients never see a silent vehicle
while the simulation is slow or paused.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from sitl.autopilot.commander import Autopilot
from sitl.autopilot.parameter_table import ParameterTable
from sitl.autopilot.telemetry import snapshot
from sitl.contract.geodesy import Home
from sitl.link.commands import Commands
from sitl.link.component_metadata import ComponentInformationMessage, ComponentMetadataMessage
from sitl.link.ftp import FtpService
from sitl.link.log_protocol import LogService
from sitl.link.mission_protocol import MissionService
from sitl.link.pacing import Pacing
from sitl.link.param_protocol import ParamService
from sitl.link.receiver import Receiver
from sitl.link.scheduler import StreamScheduler, ticks_until
from sitl.link.setpoints import Setpoints
from sitl.link.shell import Shell
from sitl.link.signing import SigningPolicy
from sitl.link.streams import BUILDERS, autopilot_version
from sitl.link.udp import UdpLink
from sitl.logger.log_store import LogStore
from sitl.util.faults import FaultLog

log = logging.getLogger("bicopter-sitl")
WALL_HEARTBEAT_S = 1.0
SIGNING_REPORT_S = 10.0


@dataclass
class ServerCounters:
    commands: int = 0
    unsupported_commands: int = 0
    foreign_target: int = 0
    setpoints_ignored: int = 0
    manual_ignored: int = 0


class VehicleServer:
    """MAVLink face of one :class:`~sitl.autopilot.commander.Autopilot`.

    Parameters
    ----------
    autopilot : Autopilot
    links : list of UdpLink
    sysid : int
        System id (component id is always 1, MAV_COMP_ID_AUTOPILOT1).
    home : Home
    signing : SigningPolicy, optional
        With one, only validly signed messages are handled (the encoder is expected to sign).
    pacing : Pacing, optional
        Client-paced lockstep: grants go to it, and the pacer's messages act at the tick it says.
    log_store : LogStore, optional
        The flight logs that log download lists and sends (None: a vehicle that keeps none).
    ftp : FtpService, optional
        MAVLink FTP on the vehicle's storage (None: a vehicle without one; every request is refused).
    metadata : (str, int), optional
        The URI and CRC of the general component metadata file in that storage
        (:func:`sitl.link.component_metadata.write_metadata`).
    """

    def __init__(self, autopilot: Autopilot, links: list[UdpLink], sysid: int, home: Home,
                 signing: SigningPolicy | None = None, pacing: Pacing | None = None,
                 log_store: LogStore | None = None, ftp: FtpService | None = None,
                 metadata: tuple[str, int] | None = None) -> None:
        self.autopilot = autopilot
        self.pacing = pacing
        self.links = links
        self.signing = signing
        self._signing_reported = (0, 0)
        self.sysid = sysid
        self.home = home
        self.counters = ServerCounters()
        self.faults = FaultLog(log, "handling")
        """Faults raised while handling a received message, by message type (see :meth:`Receiver.dispatch`)."""
        self.params = ParamService(ParameterTable(autopilot, sysid), self.broadcast)
        self.missions = MissionService(autopilot, self.broadcast)
        self.logs = LogService(log_store)
        self.ftp = ftp
        self.metadata = metadata
        self.shell = Shell(self)
        self.scheduler = StreamScheduler()
        self.commands = Commands(self)
        self.setpoints = Setpoints(self)
        self.receiver = Receiver(self)
        self._last_heartbeat_wall = -math.inf
        self._reported = (self.autopilot.mode, self.autopilot.armed)
        self._messages_sent = 0
        self.boot_wall = time.monotonic()
        self.reboot_requested = False
        """Set by an accepted PREFLIGHT_REBOOT_SHUTDOWN; the process restarts the vehicle state."""

    # ---------------------------------------------------------------- input
    def poll(self) -> int:
        """Read and handle everything waiting on every link; returns the number of messages handled."""
        return self.receiver.poll()

    def announce_pacing(self) -> None:
        """STATUSTEXT for each change of the lockstep's pacer (attached, released, lost)."""
        for text in self.pacing.announcements:
            self.statustext(text, mavlink.MAV_SEVERITY_NOTICE)
        self.pacing.announcements.clear()

    # ---------------------------------------------------------------- streams
    def set_rates(self, rates_hz: dict[str, float]) -> None:
        """Stream rates [Hz] by message name (0: off), those that change due from now, as SET_MESSAGE_INTERVAL
        sets one; the rest keep their schedule."""
        self.scheduler.set_rates(rates_hz, self.autopilot.t_s)

    def build(self, name: str, telemetry=None):
        """The stream message ``name`` (or AUTOPILOT_VERSION) from ``telemetry``, by default the state of now."""
        if name == "AUTOPILOT_VERSION":
            return autopilot_version(self.sysid)
        if name in ("COMPONENT_METADATA", "COMPONENT_INFORMATION"):
            return self._component_metadata(name)
        if name == "MISSION_CURRENT":
            return self.missions.current_message()
        return BUILDERS[name](snapshot(self.autopilot) if telemetry is None else telemetry, self.home)

    def _component_metadata(self, name: str):
        """The general metadata file's URI and CRC (None for a vehicle without storage: nothing to point at)."""
        if self.metadata is None:
            return None
        uri, crc = self.metadata
        boot_ms = round(self.autopilot.t_s * 1000) & 0xFFFFFFFF
        if name == "COMPONENT_METADATA":
            return ComponentMetadataMessage(time_boot_ms=boot_ms, file_crc=crc, uri=uri)
        return ComponentInformationMessage(time_boot_ms=boot_ms, general_metadata_file_crc=crc,
                                           general_metadata_uri=uri, peripherals_metadata_file_crc=0,
                                           peripherals_metadata_uri="")

    def stream(self) -> None:
        """Send every stream that is due at the current sim time, each link's in as few datagrams as they fit."""
        for link in self.links:
            link.bundle()
        try:
            self._stream()
            self.shell.service()
        finally:
            for link in self.links:
                link.flush()

    def _stream(self) -> None:
        """What one step sends: the list protocols' next items, the announcements, a changed heartbeat, then
        every stream due, all from one telemetry snapshot, in the table's order."""
        self.params.pump()
        self.missions.report()
        self.flush_messages()
        self.heartbeat_if_changed()
        self._report_signing()
        names = self.scheduler.take_due(self.autopilot.t_s)
        if not names:
            return
        telemetry = snapshot(self.autopilot)
        for name in names:
            if name == "HEARTBEAT":
                self.send_heartbeat(telemetry)
                continue
            msg = self.build(name, telemetry)
            if msg is not None:  # a stream with nothing to say now (ORBIT_EXECUTION_STATUS outside Orbit)
                self.broadcast(msg)

    def broadcast(self, msg) -> None:
        """To every link (encoded once, each link's own sequence number)."""
        first, *others = self.links
        frame = first.send(msg)
        if first.encoder.signing.sign_outgoing:
            frame = None  # a signed frame cannot be restamped: each link encodes and signs its own
        for link in others:
            if frame is None:
                link.send(msg)
            else:
                link.send_encoded(msg, frame)

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        self.broadcast(mavlink.MAVLink_statustext_message(severity, text[:50].encode()))

    def flush_messages(self) -> None:
        """Send the autopilot's new announcements as STATUSTEXT, with their severities."""
        ap = self.autopilot
        for text, severity in zip(ap.messages[self._messages_sent:], ap.severities[self._messages_sent:],
                                  strict=True):
            self.statustext(text, severity)
        self._messages_sent = len(ap.messages)

    def heartbeat_if_changed(self) -> None:
        """A mode or arming change goes out in a heartbeat at once (as PX4 does)."""
        state = (self.autopilot.mode, self.autopilot.armed)
        if state != self._reported:
            self.send_heartbeat()

    def _report_signing(self) -> None:
        """STATUSTEXT with the signing counts whenever drops happened, at most every 10 s of sim time;
        the signing timestamp saved at least once a minute."""
        if self.signing is None:
            return
        try:
            self.signing.save()
        except OSError as exc:
            self.faults.record("signing timestamp file", exc)
        dropped = self.signing.counters.dropped
        last_dropped, last_time = self._signing_reported
        if dropped != last_dropped and self.autopilot.t_s - last_time >= SIGNING_REPORT_S:
            self._signing_reported = (dropped, self.autopilot.t_s)
            self.statustext(self.signing.status_text(), mavlink.MAV_SEVERITY_WARNING)

    def send_heartbeat(self, telemetry=None) -> None:
        self.broadcast(self.build("HEARTBEAT", telemetry))
        self._reported = (self.autopilot.mode, self.autopilot.armed)
        self._last_heartbeat_wall = time.monotonic()

    def service_wall_clock(self) -> None:
        """Heartbeat at least once a second of wall time, whatever the simulation does; protocol retries; log
        download."""
        self.missions.service()
        self.logs.service()
        if self.ftp is not None:
            self.ftp.service()
        if time.monotonic() - self._last_heartbeat_wall >= WALL_HEARTBEAT_S:
            self.send_heartbeat()

    def events_pending(self) -> bool:
        """Has something happened that :meth:`stream` announces at once (a STATUSTEXT, a mode or arming
        change, mission progress, a parameter list being sent)? Then the next tick runs on its own, so that
        the announcement goes out after the same tick as it would tick by tick."""
        ap = self.autopilot
        return (len(ap.messages) > self._messages_sent or (ap.mode, ap.armed) != self._reported
                or self.params.pending or self.missions.report_pending())

    def ticks_until_due(self, limit: int) -> int:
        """Ticks to run until the first after which a stream (or the signing report) is due; at most ``limit``."""
        v = self.autopilot.vehicle
        due = self.scheduler.earliest_due_s
        if self.signing is not None and self.signing.counters.dropped != self._signing_reported[0]:
            due = min(due, self._signing_reported[1] + SIGNING_REPORT_S)
        return ticks_until(due, v.ticks, v.dt_s, limit)
