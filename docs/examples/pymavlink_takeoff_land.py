"""Arm, take off, hover, land: a pymavlink program against bicopter-sitl (or PX4 SITL).

    python docs/examples/pymavlink_takeoff_land.py [udpout:127.0.0.1:14580]
"""

import math
import sys
import time

from pymavlink import mavutil

url = sys.argv[1] if len(sys.argv) > 1 else "udpout:127.0.0.1:14580"  # the vehicle's API port
vehicle = mavutil.mavlink_connection(url, source_system=245, source_component=190)
m = mavutil.mavlink


def wait(kind, condition=lambda msg: True, timeout_s=30.0):
    """The next `kind` message that meets `condition`, saying hello once a second (udpout writes first)."""
    deadline, hello = time.monotonic() + timeout_s, 0.0
    while time.monotonic() < deadline:
        if time.monotonic() >= hello:
            vehicle.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hello = time.monotonic() + 1.0
        msg = vehicle.recv_match(type=kind, blocking=True, timeout=0.2)
        if msg is not None and condition(msg):
            return msg
    raise SystemExit(f"no {kind} within {timeout_s} s")


def command(cmd, *params):
    vehicle.mav.command_long_send(vehicle.target_system, 1, cmd, 0, *(list(params) + [0.0] * (7 - len(params))))
    ack = wait("COMMAND_ACK", lambda msg: msg.command == cmd, 5.0)
    if ack.result != m.MAV_RESULT_ACCEPTED:
        raise SystemExit(f"{m.enums['MAV_CMD'][cmd].name} refused: {ack.result}")


heartbeat = wait("HEARTBEAT", lambda msg: msg.autopilot == m.MAV_AUTOPILOT_PX4)
vehicle.target_system = heartbeat.get_srcSystem()
print(f"vehicle {vehicle.target_system}, custom mode {heartbeat.custom_mode:#x}")
command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
command(m.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7)  # NaN: the default take-off altitude (MIS_TAKEOFF_ALT)
position = wait("LOCAL_POSITION_NED", lambda msg: msg.z < -2.4)
print(f"up: {-position.z:.2f} m")
command(m.MAV_CMD_NAV_LAND)
wait("HEARTBEAT", lambda msg: not msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED, 60.0)
print("landed and disarmed")
