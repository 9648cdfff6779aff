"""Signing on: unsigned and wrong-key commands have no effect, signed ones do (pymavlink client)."""

import hashlib
import time

from mavclient import SYSID, Client
from pymavlink import mavutil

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
