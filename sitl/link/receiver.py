"""The vehicle's MAVLink input: read every link, check signing and addressing, route each message to its
handler, and keep every fault a message causes inside one boundary (:meth:`Receiver.dispatch`).

Replies go to the sender's address on the link the request came on. Ground stations' heartbeats
(MAV_TYPE_GCS) feed the link-loss failsafe (:mod:`sitl.autopilot.failsafe`).

The interface as clients see it: docs/reference/mavlink.md (tests/test_docs.py checks it against this
module's table).
"""

from __future__ import annotations

import logging
import time
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from sitl.link.commands import ack_to
from sitl.link.log_protocol import LOG_MESSAGES
from sitl.link.udp import UdpLink

if TYPE_CHECKING:
    from sitl.link.server import VehicleServer

log = logging.getLogger("bicopter-sitl")
FAULT_TEXT_PERIOD_S = 1.0
PARAM_ERROR_READ_FAIL = 8  # MAV_PARAM_ERROR_READ_FAIL (newer than pymavlink's enum): "the request failed"
PARAM_MESSAGES = {"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"}
MISSION_MESSAGES = {"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
                    "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT"}
COMMAND_MESSAGES = {"COMMAND_LONG", "COMMAND_INT"}


class Receiver:
    """Input of one :class:`~sitl.link.server.VehicleServer`: ``routes`` maps a message type to
    ``(handler(msg, link, addr), addressed)``; an addressed message for another system or component is
    counted and dropped."""

    def __init__(self, server: VehicleServer) -> None:
        self.server = server
        s = server
        setpoint = (lambda msg, link, addr: s.setpoints.position_target(msg), True)
        self.routes = {
            "HEARTBEAT": (self._heartbeat, False),
            **{kind: (s.commands.handle, True) for kind in COMMAND_MESSAGES},
            "SET_POSITION_TARGET_LOCAL_NED": setpoint, "SET_POSITION_TARGET_GLOBAL_INT": setpoint,
            "SET_ATTITUDE_TARGET": (lambda msg, link, addr: s.setpoints.attitude_target(msg), True),
            "SET_MODE": (lambda msg, link, addr: s.setpoints.set_mode(msg), True),
            "MANUAL_CONTROL": (self._manual_control, False),
            "RC_CHANNELS_OVERRIDE": (self._manual_control, False),
            "FOLLOW_TARGET": (lambda msg, link, addr: s.setpoints.follow_target(msg), False),
            **{kind: (lambda msg, link, addr: s.missions.handle(msg, link, addr), True) for kind in MISSION_MESSAGES},
            **{kind: (lambda msg, link, addr: s.params.handle(msg, link, addr), True) for kind in PARAM_MESSAGES},
            "PING": (self._ping, False),
            "TIMESYNC": (self._timesync, False),
            "FILE_TRANSFER_PROTOCOL": (self._ftp, True),
            "SERIAL_CONTROL": (lambda msg, link, addr: s.shell.handle(msg, link, addr), True),
            **{kind: (lambda msg, link, addr: s.logs.handle(msg, link, addr), True) for kind in LOG_MESSAGES},
        }
        self._last_fault_text_wall = -float("inf")

    def poll(self) -> int:
        """Read and handle everything waiting on every link; returns the number of messages handled."""
        server = self.server
        handled = 0
        pacing, signing, t_s = server.pacing, server.signing, server.autopilot.t_s
        now = time.monotonic()
        for link in server.links:
            for msg, addr in link.receive(now):
                if signing is not None and not signing.accept(msg):
                    continue  # dropped: no effect, no answer
                handled += 1
                if pacing is not None and pacing.take(msg, link, addr, t_s, now, server.autopilot.armed):
                    continue
                self.dispatch(msg, link, addr)
        if pacing is not None:
            for held in pacing.due(t_s):
                self.dispatch(held.msg, held.link, held.addr)
            server.announce_pacing()
        return handled

    def dispatch(self, msg, link: UdpLink, addr: tuple[str, int]) -> None:
        """Handle one received message; nothing it raises gets past here.

        One message must never stop the vehicle: a fault is counted per message type, logged with its
        traceback the first time for that type, answered where the protocol has an answer (so that the
        sender does not wait for a timeout) and announced by a STATUSTEXT at most once a second.
        """
        try:
            self.handle(msg, link, addr)
        except Exception as exc:  # noqa: BLE001 - the isolation boundary: every fault is counted and answered
            self._handler_fault(msg, exc, link, addr)

    def handle(self, msg, link: UdpLink, addr: tuple[str, int]) -> None:
        """Route one received message (unknown types are ignored, as PX4 ignores them)."""
        route = self.routes.get(msg.get_type())
        if route is None:
            return
        handler, addressed = route
        if addressed and not self.addressed_to_us(msg):
            return
        handler(msg, link, addr)

    def addressed_to_us(self, msg) -> bool:
        system = getattr(msg, "target_system", 0)
        component = getattr(msg, "target_component", 0)
        ours = system in (0, self.server.sysid) and component in (0, 1)
        if not ours:
            self.server.counters.foreign_target += 1
        return ours

    # ---------------------------------------------------------------- faults
    def _handler_fault(self, msg, exc: Exception, link: UdpLink, addr) -> None:
        server, kind = self.server, msg.get_type()
        server.faults.record(kind, exc, msg)
        try:
            self._answer_fault(msg, kind, link, addr)
        except Exception:  # noqa: BLE001 - a message too broken to answer is left unanswered
            log.debug("could not answer the faulty %s", kind, exc_info=True)
        now = time.monotonic()
        if now - self._last_fault_text_wall >= FAULT_TEXT_PERIOD_S:
            self._last_fault_text_wall = now
            server.statustext(f"Internal error on {kind}: {type(exc).__name__} ({server.faults.total})",
                              mavlink.MAV_SEVERITY_ERROR)

    @staticmethod
    def _answer_fault(msg, kind: str, link: UdpLink, addr) -> None:
        """The protocol's own "failed" answer to a message whose handling raised."""
        if kind in COMMAND_MESSAGES:
            ack_to(msg, mavlink.MAV_RESULT_FAILED, link, addr)
        elif kind in MISSION_MESSAGES:
            mission_type = getattr(msg, "mission_type", 0)
            link.send(mavlink.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                          mavlink.MAV_MISSION_ERROR, mission_type), addr)
        elif kind in PARAM_MESSAGES:
            param_id = getattr(msg, "param_id", b"")
            link.send(mavlink.MAVLink_param_error_message(
                msg.get_srcSystem(), msg.get_srcComponent(), param_id if isinstance(param_id, bytes) else
                str(param_id).encode(), getattr(msg, "param_index", -1), PARAM_ERROR_READ_FAIL), addr)

    # ---------------------------------------------------------------- small handlers
    def _heartbeat(self, msg, link: UdpLink, addr) -> None:
        if msg.type == mavlink.MAV_TYPE_GCS:
            self.server.autopilot.failsafes.gcs_heartbeat()

    def _manual_control(self, msg, link: UdpLink, addr) -> None:
        target = msg.target if msg.get_type() == "MANUAL_CONTROL" else msg.target_system
        if target in (0, self.server.sysid):
            self.server.setpoints.manual_control(msg)
        else:
            self.server.counters.foreign_target += 1

    @staticmethod
    def _ping(msg, link: UdpLink, addr) -> None:
        if msg.target_system == 0 and msg.target_component == 0:
            link.send(mavlink.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                                   msg.get_srcComponent()), addr)

    def _timesync(self, msg, link: UdpLink, addr) -> None:
        """TIMESYNC as PX4's ``mavlink_timesync.cpp`` answers it: a request (``tc1`` 0) gets ``tc1`` = the
        vehicle's clock [ns since boot: sim time, in lockstep too] and the request's ``ts1``, at once, so
        that MAVROS and MAVSDK can estimate the offset and the round trip. A TIMESYNC with ``tc1`` set answers
        someone's request; the vehicle makes none, so it is ignored."""
        if msg.tc1 == 0:
            now_ns = round(self.server.autopilot.t_s * 1e9)
            link.send(mavlink.MAVLink_timesync_message(now_ns, msg.ts1), addr)

    def _ftp(self, msg, link: UdpLink, addr) -> None:
        if self.server.ftp is not None:
            self.server.ftp.handle(msg, link, addr)
        else:
            self._ftp_nak(msg, link, addr)

    @staticmethod
    def _ftp_nak(msg, link: UdpLink, addr) -> None:
        """A vehicle without storage: every FTP request gets a NAK (FileNotFound for the opens and the create,
        UnknownCommand for the rest) so that a client stops waiting."""
        request = bytes(msg.payload)
        if len(request) < 12 or request[3] in (128, 129):
            return
        seq = (int.from_bytes(request[0:2], "little") + 1) & 0xFFFF
        opcode = request[3]
        error = 10 if opcode in (4, 6, 11) else 7
        payload = bytearray(251)
        payload[0:2] = seq.to_bytes(2, "little")
        payload[2] = request[2]
        payload[3], payload[4], payload[5], payload[12] = 129, 1, opcode, error
        link.send(mavlink.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                                 list(payload)), addr)
