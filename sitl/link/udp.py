"""MAVLink 2 over UDP, PX4 SITL style: one socket per link, a fixed remote, and every peer answered.

Each link binds a fixed local port and sends to a fixed remote (``udp:HOST:PORT``) unprompted, and also
to every peer that has written to it in the last :data:`PEER_TIMEOUT_S` (as PX4 SITL answers its peers), so that
clients that listen (``udpin``) and clients that speak first (``udpout``) both work, several at once.
Each datagram is parsed on its own by a fresh parser: garbage in one can never swallow the next. Parse
failures are counted, never raised. Send errors (nobody listening) are counted and ignored.
"""

from __future__ import annotations

import socket
import time
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from sitl.contract.wire import pack_frame, parse_datagram, receive_datagrams, restamp

PEER_TIMEOUT_S = 20.0
PEER_PURGE_S = 1.0
MAX_DATAGRAM_BYTES = 1472
"""Largest datagram the vehicle bundles frames into: one Ethernet MTU of UDP payload, unfragmented."""


@dataclass
class LinkCounters:
    """What a link has seen and done since start."""

    datagrams: int = 0
    messages: int = 0
    bad_data: int = 0
    frames: int = 0
    sent: int = 0
    send_errors: int = 0
    by_type: dict[str, int] = field(default_factory=dict)




def _resolved(name: str, address: tuple[str, int]) -> tuple[str, int]:
    """``address`` with its host as an IPv4 address: resolved once, not at every datagram."""
    host, port = address
    try:
        return socket.gethostbyname(host), port
    except OSError as exc:
        raise OSError(f"link {name}: cannot resolve the remote host {host!r}: {exc}") from None


class UdpLink:
    """One MAVLink link: a bound UDP socket, an optional fixed remote, and the peers that wrote to it.

    Parameters
    ----------
    name : str
        For log lines and counters ("api", "gcs", ...).
    bind : (host, port)
        Local address; a busy port raises OSError naming it.
    remote : (host, port) or None
        Where to send unprompted; None for a listen-only link. A host name (``host.docker.internal``) is
        resolved once, here: an unknown one raises OSError naming it.
    encoder : pymavlink MAVLink
        This link's encoder: the vehicle's system and component ids, the link's own sequence numbers.
    """

    def __init__(self, name: str, bind: tuple[str, int], remote: tuple[str, int] | None,
                 encoder: mavlink.MAVLink) -> None:
        self.name = name
        self.remote_named = remote
        self.remote = None if remote is None else _resolved(name, remote)
        self.encoder = encoder
        self.peers: dict[tuple[str, int], float] = {}
        self._next_purge = 0.0
        self._bundle: list[bytes] | None = None
        self._bundle_bytes = 0
        self.counters = LinkCounters()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(bind)
        except OSError as exc:
            self.sock.close()
            raise OSError(exc.errno, f"link {name}: cannot bind udp:{bind[0]}:{bind[1]}: {exc.strerror}") from None
        self.sock.setblocking(False)
        self.local = self.sock.getsockname()

    def describe(self) -> str:
        target = f"udp:{self.remote_named[0]}:{self.remote_named[1]}" if self.remote_named else "peers only"
        return f"link {self.name}: udp:{self.local[0]}:{self.local[1]} -> {target}"

    def close(self) -> None:
        self.flush()
        self.sock.close()

    def receive(self, now: float | None = None) -> list[tuple[mavlink.MAVLink_message, tuple[str, int]]]:
        """Every message waiting on the socket, with the address it came from; never raises on bad input."""
        now = time.monotonic() if now is None else now
        out = []
        for data, addr in receive_datagrams(self.sock):
            self.counters.datagrams += 1
            self.peers[addr] = now
            for msg in parse_datagram(data):
                if msg.get_type() == "BAD_DATA":
                    self.counters.bad_data += 1
                    continue
                self.counters.messages += 1
                kind = msg.get_type()
                self.counters.by_type[kind] = self.counters.by_type.get(kind, 0) + 1
                out.append((msg, addr))
        return out

    def live_peers(self, now: float | None = None) -> list[tuple[str, int]]:
        """The peers heard within :data:`PEER_TIMEOUT_S` (the silent ones are dropped at most once a second)."""
        now = time.monotonic() if now is None else now
        if now >= self._next_purge:
            self._next_purge = now + PEER_PURGE_S
            for addr in [a for a, seen in self.peers.items() if now - seen > PEER_TIMEOUT_S]:
                del self.peers[addr]
        return list(self.peers)

    def send(self, msg: mavlink.MAVLink_message, to: tuple[str, int] | None = None) -> bytes:
        """Send to one address, or to the fixed remote and every live peer (one frame, one sequence number);
        returns the frame."""
        data = pack_frame(msg, self.encoder)
        self._send_frame(data, to)
        return data

    def send_encoded(self, msg: mavlink.MAVLink_message, frame: bytes) -> None:
        """Broadcast ``msg``, already encoded by another link of the same vehicle as ``frame``, with this
        link's own next sequence number (no second encoding; a signing link signs its own)."""
        if self.encoder.signing.sign_outgoing:
            self.send(msg)
            return
        frame = restamp(frame, self.encoder.seq, msg.crc_extra)
        self.encoder.seq = (self.encoder.seq + 1) % 256
        self._send_frame(frame, None)

    def _send_frame(self, data: bytes, to: tuple[str, int] | None) -> None:
        self.counters.frames += 1
        if to is None and self._bundle is not None:
            if self._bundle_bytes + len(data) > MAX_DATAGRAM_BYTES:
                self.flush()
                self._bundle = []
            self._bundle.append(data)
            self._bundle_bytes += len(data)
            return
        self.flush()  # what was bundled before this goes before it
        self._send_datagram(data, [to] if to is not None else self._broadcast_targets())

    def _send_datagram(self, data: bytes, targets: list[tuple[str, int]]) -> None:
        for addr in targets:
            try:
                self.sock.sendto(data, addr)
                self.counters.sent += 1
            except OSError:
                self.counters.send_errors += 1

    def bundle(self) -> None:
        """Collect the broadcasts from here on into as few datagrams as they fit (:data:`MAX_DATAGRAM_BYTES`),
        until :meth:`flush`; as PX4 sends a loop's messages, several frames to a datagram (a reply to one
        peer, sent meanwhile, goes after what was collected before it)."""
        if self._bundle is None:
            self._bundle, self._bundle_bytes = [], 0

    def flush(self) -> None:
        """Send what :meth:`bundle` collected, and stop collecting."""
        frames, self._bundle = self._bundle, None
        self._bundle_bytes = 0
        if frames:
            self._send_datagram(b"".join(frames), self._broadcast_targets())

    def _broadcast_targets(self) -> list[tuple[str, int]]:
        targets = self.live_peers()
        if self.remote is not None and self.remote not in targets:
            targets.append(self.remote)
        return targets


BULK_RATE_BYTES_S = 2_000_000
"""How fast a bulk transfer (log download, an FTP burst) sends [bytes per second of wall time]: PX4 SITL's
onboard links run at a few MB/s."""
BULK_BURST_S = 0.05
"""The most one service call of a bulk transfer sends, in seconds' worth of :data:`BULK_RATE_BYTES_S` (about
1 100 small messages: a client's default UDP receive buffer holds them)."""


class SendBudget:
    """What a bulk transfer may send now: :data:`BULK_RATE_BYTES_S` of the wall time since the last call, at most
    :data:`BULK_BURST_S` worth (the vehicle keeps flying while a file goes out)."""

    def __init__(self) -> None:
        self._last = time.monotonic()

    def take(self) -> float:
        """Bytes allowed for this call."""
        now = time.monotonic()
        budget = min(now - self._last, BULK_BURST_S) * BULK_RATE_BYTES_S
        self._last = now
        return budget

