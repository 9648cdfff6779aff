"""MAVLink on the wire, as both sides read it: addresses, and datagrams parsed without trust.

Each datagram is parsed on its own by a fresh parser, so that garbage in one can never swallow the next;
whatever pymavlink raises on hostile bytes becomes a BAD_DATA entry.
"""

from __future__ import annotations

import errno
import socket
from collections.abc import Iterator

from pymavlink.dialects.v20 import common as mavlink

MAX_DATAGRAM = 65535

API_PORT, GCS_PORT = 14580, 18570
"""The vehicle's own UDP ports at instance 0, PX4 SITL's: the API link (MAVSDK, MAVROS) and the GCS link
(QGroundControl). Instance N listens on each + N."""
API_REMOTE_PORT, GCS_REMOTE_PORT = 14540, 14550
"""Where the two links send unprompted: MAVSDK's default listening port (+ N) and QGroundControl's."""
INSTANCE_ENV = "BICOPTER_INSTANCE"
"""Environment variable naming the vehicle's instance where no ``--instance`` is given: a container's
health check and the vehicle in it read the same one."""


def parse_address(text: str) -> tuple[str, int]:
    """``udp:HOST:PORT`` (or ``HOST:PORT``) -> (host, port), with a clear error for anything else."""
    body = text[4:] if text.startswith("udp:") else text
    host, sep, port = body.rpartition(":")
    if not sep or not host:
        raise ValueError(f"expected udp:HOST:PORT, got {text!r}")
    try:
        number = int(port)
    except ValueError:
        raise ValueError(f"port must be a number in {text!r}") from None
    if not 0 < number < 65536:
        raise ValueError(f"port out of range in {text!r}")
    return host, number


def parse_datagram(data: bytes) -> list:
    """The messages of one datagram, parsed by a fresh parser (bad bytes become BAD_DATA entries)."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    try:
        return parser.parse_buffer(data) or []
    except Exception:  # noqa: BLE001 - pymavlink raises assorted errors on hostile input; count it as bad data
        return [mavlink.MAVLink_bad_data(data, "unparseable datagram")]


def pack_frame(msg, encoder: mavlink.MAVLink) -> bytes:
    """``msg`` as one frame from ``encoder``'s system and component, with the encoder's next sequence number.

    pymavlink's ``pack()`` stamps the current sequence number but leaves advancing it to ``send()``,
    which a program writing its own sockets does not call: without this every frame would carry the
    same number, and a receiver could not count what it lost.
    """
    frame = msg.pack(encoder)
    encoder.seq = (encoder.seq + 1) % 256
    return frame


def restamp(frame: bytes, seq: int, crc_extra: int) -> bytes:
    """An unsigned MAVLink 2 ``frame`` with sequence number ``seq`` instead of its own, its checksum
    recomputed: one message encoded once, sent on several links that each count their own frames."""
    if frame[0] != mavlink.PROTOCOL_MARKER_V2 or frame[2] & mavlink.MAVLINK_IFLAG_SIGNED:
        raise ValueError("restamp takes unsigned MAVLink 2 frames only")
    body = bytearray(frame[:-2])
    body[4] = seq
    crc = mavlink.x25crc(body[1:] + bytes((crc_extra,)))
    return bytes(body) + crc.crc.to_bytes(2, "little")


RESTART_JUMP_S = 5.0
"""A vehicle whose ``time_boot_ms`` goes back by more than this has restarted (not reordered frames)."""


def receive_datagrams(sock: socket.socket) -> Iterator[tuple[bytes, tuple[str, int]]]:
    """Every datagram waiting on a non-blocking UDP socket, with its sender, until none is left.

    An ICMP "port unreachable" from an earlier send (nobody listening yet at a udpout address) is
    skipped; any other socket error is the caller's.
    """
    while True:
        try:
            yield sock.recvfrom(MAX_DATAGRAM)
        except BlockingIOError:
            return
        except OSError as exc:
            if exc.errno not in (errno.ECONNREFUSED, errno.ECONNRESET):
                raise
