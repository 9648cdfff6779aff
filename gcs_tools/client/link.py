"""The ground station's MAVLink link: one UDP socket, a connection URL, sequence-gap accounting.

URLs follow pymavlink and MAVSDK: ``udpin:HOST:PORT`` listens there and answers whoever wrote last (the
vehicle sends to 14550 and 14540 unprompted, PX4 SITL style); ``udpout:HOST:PORT`` speaks first to that
address (the vehicle answers every peer). ``udpin://`` and ``udpout://`` (MAVSDK's spelling) are accepted.
Every datagram is parsed by a fresh parser (:func:`sitl.contract.wire.parse_datagram`), so garbage never
swallows the next datagram, and every frame received or sent goes to the listeners (the .tlog recorder).
"""

from __future__ import annotations

import logging
import select
import socket
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from sitl.contract.wire import pack_frame, parse_address, parse_datagram, receive_datagrams

log = logging.getLogger("bicopter-gcs")

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = 190  # MAV_COMP_ID_MISSIONPLANNER, as QGroundControl and MAVProxy


class LinkError(Exception):
    """A link that cannot be opened or used (bad URL, busy port)."""


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection URL."""

    listen: bool
    host: str
    port: int

    def __str__(self) -> str:
        return f"{'udpin' if self.listen else 'udpout'}:{self.host}:{self.port}"


def parse_url(text: str) -> Endpoint:
    """``udpin:HOST:PORT`` / ``udpout:HOST:PORT`` (or with ``://``) -> :class:`Endpoint`."""
    scheme, sep, rest = text.partition(":")
    if scheme not in ("udpin", "udpout") or not sep:
        raise LinkError(f"connection must be udpin:HOST:PORT or udpout:HOST:PORT, got {text!r}")
    try:
        host, port = parse_address(rest.removeprefix("//"))
    except ValueError as exc:
        raise LinkError(f"connection must be {scheme}:HOST:PORT: {exc}") from None
    return Endpoint(scheme == "udpin", host, port)


@dataclass
class SourceStats:
    """Frames seen from one (system, component) and the sequence numbers that never arrived."""

    received: int = 0
    lost: int = 0
    last_seq: int | None = None

    def update(self, seq: int) -> int:
        """Count one frame; returns how many frames its sequence number says were lost just before it."""
        self.received += 1
        gap = 0 if self.last_seq is None else (seq - self.last_seq - 1) % 256
        self.last_seq = seq
        self.lost += gap
        return gap


@dataclass
class LinkStats:
    datagrams: int = 0
    bad_data: int = 0
    sent: int = 0
    send_errors: int = 0
    sources: dict[tuple[int, int], SourceStats] = field(default_factory=dict)

    @property
    def lost(self) -> int:
        return sum(s.lost for s in self.sources.values())

    @property
    def received(self) -> int:
        return sum(s.received for s in self.sources.values())


Listener = Callable[[bytes, "mavlink.MAVLink_message | None", bool], None]


class GcsLink:
    """A UDP MAVLink link of the ground station.

    Parameters
    ----------
    url : str
        ``udpin:HOST:PORT`` or ``udpout:HOST:PORT``.
    system_id, component_id : int
        Our identity (a ground station: 255/190 by default).
    """

    def __init__(self, url: str, system_id: int = GCS_SYSTEM_ID, component_id: int = GCS_COMPONENT_ID) -> None:
        self.endpoint = parse_url(url)
        self.encoder = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.stats = LinkStats()
        self.listeners: list[Listener] = []
        self.peer: tuple[str, int] | None = None if self.endpoint.listen else (self.endpoint.host, self.endpoint.port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if self.endpoint.listen:
            try:
                self.sock.bind((self.endpoint.host, self.endpoint.port))
            except OSError as exc:
                self.sock.close()
                raise LinkError(f"cannot listen on {self.endpoint}: {exc.strerror}") from None
        self.sock.setblocking(False)

    def close(self) -> None:
        self.sock.close()

    def fileno(self) -> int:
        return self.sock.fileno()

    def receive(self, timeout_s: float = 0.0) -> list[mavlink.MAVLink_message]:
        """Every message waiting (after waiting up to ``timeout_s`` for the first); never raises on bad data."""
        if timeout_s > 0:
            select.select([self.sock], [], [], timeout_s)
        out = []
        for data, addr in receive_datagrams(self.sock):
            self.stats.datagrams += 1
            if self.endpoint.listen:
                self.peer = addr
            for msg in parse_datagram(data):
                if msg.get_type() == "BAD_DATA":
                    self.stats.bad_data += 1
                    continue
                source = (msg.get_srcSystem(), msg.get_srcComponent())
                stats = self.stats.sources.get(source)
                if stats is None:
                    stats = self.stats.sources[source] = SourceStats()
                stats.update(msg.get_seq())
                frame = bytes(msg.get_msgbuf())
                self._notify(frame, msg, False)
                out.append(msg)
        return out

    def send(self, msg: mavlink.MAVLink_message) -> bool:
        """Pack and send to the peer; False if there is none yet (udpin before the vehicle spoke)."""
        if self.peer is None:
            return False
        frame = pack_frame(msg, self.encoder)
        try:
            self.sock.sendto(frame, self.peer)
            self.stats.sent += 1
        except OSError:
            self.stats.send_errors += 1
            return False
        self._notify(frame, msg, True)
        return True

    def _notify(self, frame: bytes, msg, sent: bool) -> None:
        """Give one frame to every listener (a listener that cannot write, e.g. on a full disk, raises to the
        caller, which reports it; listeners isolate their own per-message work)."""
        for listener in self.listeners:
            listener(frame, msg, sent)

    def heartbeat(self) -> bool:
        """A GCS heartbeat (MAV_TYPE_GCS, autopilot INVALID)."""
        return self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                                           0, 0, mavlink.MAV_STATE_ACTIVE, 3))
