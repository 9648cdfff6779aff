"""A small pymavlink client for the end-to-end tests, and the ports of the vehicle under test."""

import math
import time

from lanes import LANE
from pymavlink import mavutil

INSTANCE = LANE.instance(0)
"""The instance of the vehicle under test: this test process's first (``tests/lanes.py``)."""
API_PORT = 14580 + INSTANCE
SYSID = INSTANCE + 1
NAN = math.nan


class Client:
    """A pymavlink program speaking first to the vehicle's API port (udpout)."""

    def __init__(self, port: int = API_PORT, source_system: int = 245):
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=source_system,
                                               source_component=190)

    def hello(self):
        self.conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def wait(self, kind, condition=lambda m: True, timeout=10.0):
        deadline = time.monotonic() + timeout
        next_hello = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_hello:
                self.hello()
                next_hello = time.monotonic() + 0.5
            msg = self.conn.recv_match(type=kind, blocking=True, timeout=0.1)
            if msg is not None and condition(msg):
                return msg
        raise AssertionError(f"no {kind} matching the condition within {timeout} s")

    def command(self, command, *params, target_system=SYSID):
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(target_system, 1, command, 0, *p)

    def ack(self, command, timeout=5.0):
        return self.wait("COMMAND_ACK", lambda m: m.command == command, timeout)
