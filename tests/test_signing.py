import os

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl.cli import signing_key, sitl_parser
from sitl.contract.wire import parse_datagram
from sitl.link.signing import (
    NEW_STREAM_WINDOW,
    SigningPolicy,
    key_from_file,
    key_from_passphrase,
    timestamp_now,
)


def encoder(key: bytes | None, link_id: int = 1, timestamp: int | None = None, sysid: int = 255):
    enc = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190)
    if key is not None:
        enc.signing.secret_key = key
        enc.signing.sign_outgoing = True
        enc.signing.link_id = link_id
        enc.signing.timestamp = timestamp_now() if timestamp is None else timestamp
    return enc


def arm(enc):
    frame = mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(enc)
    return parse_datagram(frame)[0]


def test_only_signed_fresh_messages_with_our_key_count():
    policy = SigningPolicy.from_passphrase("secret")
    good = encoder(key_from_passphrase("secret"))
    assert policy.accept(arm(good)) and policy.accept(arm(good))
    assert not policy.accept(arm(encoder(None)))
    assert not policy.accept(arm(encoder(key_from_passphrase("wrong"))))
    c = policy.counters
    assert (c.accepted, c.unsigned, c.bad_signature) == (2, 1, 1)


def test_replays_are_dropped():
    policy = SigningPolicy.from_passphrase("secret")
    enc = encoder(key_from_passphrase("secret"))
    first = arm(enc)
    assert policy.accept(first)
    assert not policy.accept(first)
    assert policy.counters.replayed == 1


def test_a_forged_future_timestamp_does_not_lock_out_the_real_stream():
    policy = SigningPolicy.from_passphrase("secret")
    forged = encoder(key_from_passphrase("attacker"), timestamp=timestamp_now() + 10**9)
    assert not policy.accept(arm(forged))
    assert policy.accept(arm(encoder(key_from_passphrase("secret"))))


def test_unsigned_radio_status_passes():
    policy = SigningPolicy.from_passphrase("secret")
    frame = mavlink.MAVLink_radio_status_message(1, 1, 1, 1, 1, 0, 0).pack(encoder(None))
    assert policy.accept(parse_datagram(frame)[0])


def test_outgoing_messages_are_signed_with_increasing_timestamps():
    policy = SigningPolicy.from_passphrase("secret")
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    policy.sign_outgoing(enc)
    receiver = SigningPolicy.from_passphrase("secret")
    for _ in range(3):
        frame = mavlink.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3).pack(enc)
        assert frame[2] & 0x01
        assert receiver.accept(parse_datagram(frame)[0])


def test_a_new_stream_more_than_a_minute_old_is_refused():
    """The replay of issue 12: a validly signed packet recorded minutes ago, sent on a link id the vehicle
    has not seen, must not count; one from a new link within the minute does."""
    policy = SigningPolicy.from_passphrase("secret")
    key = key_from_passphrase("secret")
    old = arm(encoder(key, link_id=7, timestamp=timestamp_now() - 5 * 60 * 100_000))
    for _ in range(1000):
        assert not policy.accept(old)
    assert policy.counters.stale == 1000 and policy.counters.accepted == 0
    assert policy.accept(arm(encoder(key, link_id=8, timestamp=timestamp_now() - NEW_STREAM_WINDOW // 2)))


def test_the_timestamp_survives_a_restart(tmp_path):
    """A vehicle whose clock went back (or that restarted quickly) never signs an older timestamp than it
    already used: the saved one is the floor."""
    state = tmp_path / "state" / "signing-timestamp-1"
    first = SigningPolicy.from_passphrase("secret", state)
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    first.sign_outgoing(enc)
    enc.signing.timestamp += 10**9  # it signed far ahead (a clock that was fast)
    first.save(force=True)
    second = SigningPolicy.from_passphrase("secret", state)
    enc2 = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    second.sign_outgoing(enc2)
    assert enc2.signing.timestamp > enc.signing.timestamp


def test_keys_from_a_file_the_environment_and_the_passphrase(tmp_path, monkeypatch):
    key = bytes(range(32))
    raw, text = tmp_path / "raw.key", tmp_path / "hex.key"
    raw.write_bytes(key)
    text.write_text(key.hex() + "\n")
    for path in (raw, text):
        os.chmod(path, 0o600)
        assert key_from_file(path) == key
    os.chmod(raw, 0o640)
    with pytest.raises(ValueError, match="readable by others"):
        key_from_file(raw)
    short = tmp_path / "short.key"
    short.write_text("abcd")
    os.chmod(short, 0o600)
    with pytest.raises(ValueError, match="64 hex characters"):
        key_from_file(short)
    parser = sitl_parser()
    assert signing_key(parser.parse_args(["--signing-key-file", str(text)])) == key
    assert signing_key(parser.parse_args(["--signing-passphrase", "P"])) == key_from_passphrase("P")
    monkeypatch.setenv("BICOPTER_SIGNING_KEY", key.hex())
    assert signing_key(parser.parse_args([])) == key
    monkeypatch.setenv("BICOPTER_SIGNING_KEY", "not hex")
    with pytest.raises(ValueError, match="BICOPTER_SIGNING_KEY"):
        signing_key(parser.parse_args([]))
    assert "least safe" in parser.format_help()
