"""MAVLink 2 message signing, vehicle side, to the letter of the signing spec.

Off by default (MAVSDK 4.1 cannot sign). The 32-byte key comes from a file (32 raw bytes or 64 hex
characters, readable by its owner only), an environment variable (64 hex characters) or a passphrase
(sha256 of it, as MAVProxy makes it; the least safe: a command line is visible to every local user).
Everything the vehicle sends is signed with a timestamp in 10 us units since 2015-01-01 that never goes
backwards, not even across restarts: it is the largest of the clock, every timestamp accepted and the
one saved in the timestamp file (written at least once a minute and at exit), as the spec asks.

Incoming messages are accepted only with a valid signature and a timestamp newer than the last one
accepted on their (link id, system, component) stream; a stream not seen before is accepted only if its
timestamp is at most one minute behind the vehicle's own (so a recorded packet replayed on a new link id
is refused). The stream's timestamp is recorded only after the signature verified, so a forged packet
with a future timestamp cannot lock the real sender out (pymavlink's own check records it first).
Unsigned RADIO_STATUS is let through, as ArduPilot does. Every drop is counted by reason.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
import time
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

EPOCH_2015 = 1420070400
SIGNATURE_BLOCK = 13
MAVLINK2_MAGIC = 0xFD
INCOMPAT_SIGNED = 0x01
NEW_STREAM_WINDOW = 60 * 100_000
"""A stream not seen before may be at most one minute (in 10 us units) behind the vehicle's timestamp."""
SAVE_PERIOD_S = 60.0
KEY_ENVIRONMENT = "BICOPTER_SIGNING_KEY"


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte secret key MAVProxy derives from a passphrase."""
    return hashlib.sha256(passphrase.encode()).digest()


def key_from_hex(text: str, source: str) -> bytes:
    """A key written as 64 hex characters."""
    text = text.strip()
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != 32:
        raise ValueError(f"{source}: a signing key is 64 hex characters (32 bytes)")
    return key


def key_from_file(path: Path) -> bytes:
    """The key in ``path``: 32 raw bytes or 64 hex characters. Refused if group or others may read it."""
    try:
        mode = path.stat().st_mode
        data = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"signing key file {path}: {exc.strerror}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ValueError(f"signing key file {path} is readable by others (mode {stat.S_IMODE(mode):04o}); "
                         f"chmod 600 it")
    if len(data) == 32:
        return data
    return key_from_hex(data.decode(errors="replace"), f"signing key file {path}")


def key_from_environment() -> bytes | None:
    """The key in ``$BICOPTER_SIGNING_KEY`` (64 hex characters), or None when it is not set."""
    text = os.environ.get(KEY_ENVIRONMENT)
    return None if not text else key_from_hex(text, f"${KEY_ENVIRONMENT}")


def timestamp_now() -> int:
    """Signing timestamp: 10 us units since 2015-01-01 UTC."""
    return int((time.time() - EPOCH_2015) * 1e5)


@dataclass
class SigningCounters:
    accepted: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replayed: int = 0
    stale: int = 0
    """New streams whose timestamp was more than a minute behind the vehicle's."""

    @property
    def dropped(self) -> int:
        return self.unsigned + self.bad_signature + self.replayed + self.stale


class SigningPolicy:
    """Signs what the vehicle sends and decides which received messages count.

    Parameters
    ----------
    key : bytes
        The 32-byte secret key.
    timestamp_file : Path, optional
        Where the signing timestamp is kept across restarts (created if missing).
    """

    def __init__(self, key: bytes, timestamp_file: Path | None = None) -> None:
        if len(key) != 32:
            raise ValueError("a signing key is 32 bytes")
        self.key = key
        self._streams: dict[tuple[int, int, int], int] = {}
        self.counters = SigningCounters()
        self.timestamp_file = timestamp_file
        self._encoders: list[mavlink.MAVLink] = []
        self._newest = max(timestamp_now(), self._load_timestamp())
        self._saved_at = -SAVE_PERIOD_S

    @classmethod
    def from_passphrase(cls, passphrase: str, timestamp_file: Path | None = None) -> SigningPolicy:
        if not passphrase:
            raise ValueError("signing passphrase must not be empty")
        return cls(key_from_passphrase(passphrase), timestamp_file)

    def _load_timestamp(self) -> int:
        if self.timestamp_file is None:
            return 0
        try:
            return int(self.timestamp_file.read_text().strip() or 0)
        except FileNotFoundError:
            return 0
        except (OSError, ValueError) as exc:
            raise ValueError(f"signing timestamp file {self.timestamp_file}: unreadable ({exc})") from None

    @property
    def timestamp(self) -> int:
        """The vehicle's signing timestamp now: the clock, what it sent and what it accepted, whichever is newest."""
        newest = max(self._newest, timestamp_now(), *(e.signing.timestamp for e in self._encoders))
        self._newest = newest
        return newest

    def save(self, force: bool = False) -> None:
        """Write the timestamp to the timestamp file (at most once a minute unless ``force``)."""
        now = time.monotonic()
        if self.timestamp_file is None or (not force and now - self._saved_at < SAVE_PERIOD_S):
            return
        self._saved_at = now
        self.timestamp_file.parent.mkdir(parents=True, exist_ok=True)
        temporary = self.timestamp_file.with_suffix(".tmp")
        temporary.write_text(f"{self.timestamp + 1}\n")
        os.replace(temporary, self.timestamp_file)

    def sign_outgoing(self, encoder: mavlink.MAVLink, link_id: int = 0) -> None:
        """Make ``encoder`` sign every message it packs."""
        encoder.signing.secret_key = self.key
        encoder.signing.sign_outgoing = True
        encoder.signing.link_id = link_id
        encoder.signing.timestamp = max(encoder.signing.timestamp, self.timestamp + 1)
        self._encoders.append(encoder)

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
        last = self._streams.get(stream)
        if last is None and timestamp < self.timestamp - NEW_STREAM_WINDOW:
            self.counters.stale += 1
            return False
        if last is not None and timestamp <= last:
            self.counters.replayed += 1
            return False
        self._streams[stream] = timestamp
        self._newest = max(self._newest, timestamp)
        self.counters.accepted += 1
        return True

    def summary(self) -> str:
        """For the log: everything counted."""
        c = self.counters
        return (f"Signing: {c.accepted} ok, dropped {c.unsigned} unsigned {c.bad_signature} bad {c.replayed} replay "
                f"{c.stale} stale")

    def status_text(self) -> str:
        """For a STATUSTEXT (50 characters): the drops by reason."""
        c = self.counters
        return f"Sign drops: {c.unsigned} unsig {c.bad_signature} key {c.replayed} replay {c.stale} old"[:50]


def default_timestamp_file(sysid: int) -> Path:
    """``$XDG_STATE_HOME/bicopter-sitl/signing-timestamp-SYSID`` (``~/.local/state`` without XDG)."""
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "bicopter-sitl" / f"signing-timestamp-{sysid}"
