"""Signing on: unsigned and wrong-key commands have no effect, signed ones do (pymavlink client)."""

import hashlib
import re
import time

from mavclient import API_PORT, SYSID, Client
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as v2

m = mavutil.mavlink
PASSPHRASE = "bicopter test key"


def armed(client):
    hb = client.wait("HEARTBEAT", lambda x: x.get_srcSystem() == SYSID)
    return bool(hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)


def no_ack(client, seconds=1.0):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if client.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1) is not None:
            return False
    return True


def test_signing_gates_every_command(start_sitl):
    start_sitl("--signing-passphrase", PASSPHRASE)
    client = Client()
    try:
        first = client.wait("HEARTBEAT", lambda x: x.get_srcSystem() == SYSID, timeout=30)
        assert first.get_header().incompat_flags & 0x01  # the vehicle signs
        # Unsigned: ignored, no answer.
        client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert no_ack(client) and not armed(client)
        # Wrong key, on a link id of its own: ignored.
        client.conn.setup_signing(hashlib.sha256(b"not the key").digest(), sign_outgoing=True, link_id=7,
                                  allow_unsigned_callback=lambda *_: True)
        client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert no_ack(client) and not armed(client)
        # The right key: accepted.
        client.conn.setup_signing(hashlib.sha256(PASSPHRASE.encode()).digest(), sign_outgoing=True, link_id=1)
        client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert client.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
        assert armed(client)
        # A replay of an old signed disarm (timestamp rewound): ignored.
        client.conn.mav.signing.timestamp -= 10**6
        client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        assert no_ack(client, 0.4) and armed(client)  # well inside the 10 s (sim) pre-flight auto-disarm
        client.wait("STATUSTEXT", lambda x: x.text.startswith("Sign drops:"), timeout=15)
    finally:
        client.conn.close()


def test_a_minutes_old_signed_packet_replayed_on_a_new_link_id_does_nothing(start_sitl):
    """Issue 12's replay: 1 000 copies each of a validly signed ARM and DO_SET_MODE (Position), recorded
    five minutes ago, sent on link ids the vehicle has never seen. The signing spec refuses a new stream
    more than a minute behind; before, these armed the vehicle and changed its mode."""
    proc = start_sitl("--signing-passphrase", PASSPHRASE)
    key = hashlib.sha256(PASSPHRASE.encode()).digest()
    client = Client()
    try:
        client.wait("HEARTBEAT", lambda x: x.get_srcSystem() == SYSID, timeout=30)
        recorder = v2.MAVLink(None, srcSystem=245, srcComponent=190)  # MAVLink 2: mavutil's may still be 1
        recorder.signing.secret_key, recorder.signing.sign_outgoing = key, True
        recorder.signing.timestamp = int((time.time() - 1420070400 - 300) * 1e5)
        frames = []
        for link_id in range(3, 5):
            recorder.signing.link_id = link_id
            frames.append(v2.MAVLink_command_long_message(SYSID, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0,
                                                          0, 0, 0).pack(recorder))
            frames.append(v2.MAVLink_command_long_message(SYSID, 1, m.MAV_CMD_DO_SET_MODE, 0, 1, 3, 0, 0, 0, 0,
                                                          0).pack(recorder))
        for i in range(1000):
            for frame in frames:
                client.conn.port.sendto(frame, ("127.0.0.1", API_PORT))
            if i % 50 == 0:
                time.sleep(0.005)
        assert no_ack(client, 1.0)
        hb = client.wait("HEARTBEAT", lambda x: x.get_srcSystem() == SYSID)
        assert not hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == (4 << 16) | (3 << 24)
        # The ground station is told of the drops, and of no other reason.
        report = client.wait("STATUSTEXT", lambda x: x.text.startswith("Sign drops:"), timeout=30)
        words = report.text.split()
        counts = {word: int(n) for n, word in zip(words[2::2], words[3::2], strict=False)}
        assert counts["key"] == counts["replay"] == 0, report.text
    finally:
        client.conn.close()
    # Every one of them that reached the vehicle was dropped as stale: the vehicle's own counts, from its exit
    # lines (a burst overflows the socket by as much as the machine is slow, so the number itself varies).
    proc.terminate()
    _, err = proc.communicate(timeout=30)
    received = re.search(r"link api: .* received \d+ messages \(([^)]*)\)", err)
    stale = re.search(r"Signing: \d+ ok, dropped \d+ unsigned (\d+) bad (\d+) replay (\d+) stale", err)
    assert received and stale, err[-2000:]
    by_type = {kind: int(n) for kind, n in (item.rsplit(" ", 1) for item in received.group(1).split(", "))}
    assert 0 < by_type["COMMAND_LONG"] <= 4000, by_type
    assert stale.group(1) == stale.group(2) == "0" and int(stale.group(3)) == by_type["COMMAND_LONG"], \
        (stale.group(0), by_type)


def test_the_vehicle_signing_timestamp_never_goes_back_across_a_restart(start_sitl, tmp_path):
    stamp = tmp_path / "stamp"
    last = 0
    for _run in range(2):
        proc = start_sitl("--signing-passphrase", PASSPHRASE, "--signing-timestamp-file", str(stamp))
        client = Client()
        first = client.wait("HEARTBEAT", lambda x: x.get_srcSystem() == SYSID, timeout=30)
        timestamp = int.from_bytes(first.get_msgbuf()[-12:-6], "little")
        assert timestamp > last
        for _ in range(20):
            client.wait("HEARTBEAT", lambda x: x.get_srcSystem() == SYSID)
        last = int.from_bytes(client.wait("HEARTBEAT").get_msgbuf()[-12:-6], "little")
        proc.terminate()
        proc.wait(10)
        client.conn.close()
        assert int(stamp.read_text()) > last
