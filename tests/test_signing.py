from pymavlink.dialects.v20 import common as mavlink

from sitl.contract.wire import parse_datagram
from sitl.link.signing import SigningPolicy, key_from_passphrase, timestamp_now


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
    policy = SigningPolicy("secret")
    good = encoder(key_from_passphrase("secret"))
    assert policy.accept(arm(good)) and policy.accept(arm(good))
    assert not policy.accept(arm(encoder(None)))
    assert not policy.accept(arm(encoder(key_from_passphrase("wrong"))))
    c = policy.counters
    assert (c.accepted, c.unsigned, c.bad_signature) == (2, 1, 1)


def test_replays_are_dropped():
    policy = SigningPolicy("secret")
    enc = encoder(key_from_passphrase("secret"))
    first = arm(enc)
    assert policy.accept(first)
    assert not policy.accept(first)
    assert policy.counters.replayed == 1


def test_a_forged_future_timestamp_does_not_lock_out_the_real_stream():
    policy = SigningPolicy("secret")
    forged = encoder(key_from_passphrase("attacker"), timestamp=timestamp_now() + 10**9)
    assert not policy.accept(arm(forged))
    assert policy.accept(arm(encoder(key_from_passphrase("secret"))))


def test_unsigned_radio_status_passes():
    policy = SigningPolicy("secret")
    frame = mavlink.MAVLink_radio_status_message(1, 1, 1, 1, 1, 0, 0).pack(encoder(None))
    assert policy.accept(parse_datagram(frame)[0])


def test_outgoing_messages_are_signed_with_increasing_timestamps():
    policy = SigningPolicy("secret")
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    policy.sign_outgoing(enc)
    receiver = SigningPolicy("secret")
    for _ in range(3):
        frame = mavlink.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3).pack(enc)
        assert frame[2] & 0x01
        assert receiver.accept(parse_datagram(frame)[0])
