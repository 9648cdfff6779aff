"""MAVLink 2 message signing, vehicle side (contract section 14).

Off by default (MAVSDK 4.1 cannot sign). With a passphrase, the key is sha256(passphrase), as MAVProxy
makes it; everything the vehicle sends is signed (a timestamp in 10 us units since 2015-01-01 that never
goes backwards), and incoming messages are accepted only with a valid signature and a timestamp newer
than the last one accepted on their (link id, system, component) stream. The stream's timestamp is
recorded only after the signature verified, so a forged packet with a future timestamp cannot lock the
real sender out (pymavlink's own check records it first). Unsigned RADIO_STATUS is let through, as
ArduPilot does. Every drop is counted by reason.
"""

from __future__ import annotations

import hashlib
import hmac
import time
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

EPOCH_2015 = 1420070400
SIGNATURE_BLOCK = 13
MAVLINK2_MAGIC = 0xFD
INCOMPAT_SIGNED = 0x01


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte secret key MAVProxy derives from a passphrase."""
    return hashlib.sha256(passphrase.encode()).digest()


def timestamp_now() -> int:
    """Signing timestamp: 10 us units since 2015-01-01 UTC."""
    return int((time.time() - EPOCH_2015) * 1e5)


@dataclass
class SigningCounters:
    accepted: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replayed: int = 0

    @property
    def dropped(self) -> int:
        return self.unsigned + self.bad_signature + self.replayed


class SigningPolicy:
    """Signs what the vehicle sends and decides which received messages count."""

    def __init__(self, passphrase: str) -> None:
        if not passphrase:
            raise ValueError("signing passphrase must not be empty")
        self.key = key_from_passphrase(passphrase)
        self._streams: dict[tuple[int, int, int], int] = {}
        self.counters = SigningCounters()

    def sign_outgoing(self, encoder: mavlink.MAVLink, link_id: int = 0) -> None:
        """Make ``encoder`` sign every message it packs."""
        encoder.signing.secret_key = self.key
        encoder.signing.sign_outgoing = True
        encoder.signing.link_id = link_id
        encoder.signing.timestamp = max(encoder.signing.timestamp, timestamp_now())

    def accept(self, msg) -> bool:
        """True if ``msg`` is signed with our key and is not a replay (or is an unsigned RADIO_STATUS)."""
        frame = bytes(msg.get_msgbuf())
        signed = len(frame) > SIGNATURE_BLOCK + 12 and frame[0] == MAVLINK2_MAGIC and frame[2] & INCOMPAT_SIGNED
        if not signed:
            if msg.get_msgId() == mavlink.MAVLINK_MSG_ID_RADIO_STATUS:
                return True
            self.counters.unsigned += 1
            return False
        link_id = frame[-SIGNATURE_BLOCK]
        timestamp = int.from_bytes(frame[-12:-6], "little")
        expected = hashlib.sha256(self.key + frame[:-6]).digest()[:6]
        if not hmac.compare_digest(frame[-6:], expected):
            self.counters.bad_signature += 1
            return False
        stream = (link_id, msg.get_srcSystem(), msg.get_srcComponent())
        if timestamp <= self._streams.get(stream, -1):
            self.counters.replayed += 1
            return False
        self._streams[stream] = timestamp
        self.counters.accepted += 1
        return True

    def summary(self) -> str:
        """For the log: everything counted."""
        c = self.counters
        return f"Signing: {c.accepted} ok, dropped {c.unsigned} unsigned {c.bad_signature} bad {c.replayed} replay"

    def status_text(self) -> str:
        """For a STATUSTEXT (50 characters): the drops by reason."""
        c = self.counters
        return f"Sign drops: {c.unsigned} unsigned {c.bad_signature} key {c.replayed} replay"[:50]
