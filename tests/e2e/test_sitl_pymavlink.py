"""The vehicle process against a pymavlink program over loopback UDP."""

import math
import socket
import time

import numpy as np
import pytest
from mavclient import API_PORT, NAN, SYSID, Client
from pymavlink import mavutil

from sitl.link import streams
from sitl.link.param_protocol import encode_value

m = mavutil.mavlink
HOME_ALT_M = 488.0


def test_identity_and_default_streams(client):
    hb = client.wait("HEARTBEAT", lambda msg: msg.get_srcSystem() == SYSID)
    assert hb.get_srcComponent() == 1 and hb.autopilot == m.MAV_AUTOPILOT_PX4
    assert hb.custom_mode == 0x03040000 and not hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    for kind in ("SYS_STATUS", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE",
                 "EXTENDED_SYS_STATE", "POSITION_TARGET_LOCAL_NED", "SIM_STATE"):
        client.wait(kind)
    status = client.wait("SYS_STATUS")
    assert status.onboard_control_sensors_health & 0x10000000  # armable
    assert client.wait("EXTENDED_SYS_STATE").landed_state == m.MAV_LANDED_STATE_ON_GROUND


def test_arm_takeoff_land_auto_disarm(client):
    client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
    client.wait("HEARTBEAT", lambda msg: msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
    client.command(m.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
    ack = client.ack(m.MAV_CMD_NAV_TAKEOFF)
    assert ack.result == m.MAV_RESULT_ACCEPTED
    assert ack.target_system == 245 and ack.target_component == 190
    client.wait("HEARTBEAT", lambda msg: msg.custom_mode == 0x02040000)
    client.wait("LOCAL_POSITION_NED", lambda msg: abs(msg.z + 2.5) < 0.1, timeout=20)
    client.wait("EXTENDED_SYS_STATE", lambda msg: msg.landed_state == m.MAV_LANDED_STATE_IN_AIR)
    client.command(m.MAV_CMD_NAV_LAND)
    assert client.ack(m.MAV_CMD_NAV_LAND).result == m.MAV_RESULT_ACCEPTED
    client.wait("EXTENDED_SYS_STATE", lambda msg: msg.landed_state == m.MAV_LANDED_STATE_ON_GROUND, timeout=20)
    client.wait("HEARTBEAT", lambda msg: not msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED, timeout=10)


def test_refusals_and_unknown_commands(client):
    client.command(m.MAV_CMD_NAV_LAND)
    assert client.ack(m.MAV_CMD_NAV_LAND).result == m.MAV_RESULT_DENIED
    client.command(m.MAV_CMD_DO_SET_MODE, 1, 6, 0)  # offboard without setpoints
    assert client.ack(m.MAV_CMD_DO_SET_MODE).result == m.MAV_RESULT_DENIED
    client.wait("STATUSTEXT", lambda msg: "Offboard denied" in msg.text)
    client.command(m.MAV_CMD_DO_SET_MODE, 0, 3, 0)  # custom-mode bit clear
    assert client.ack(m.MAV_CMD_DO_SET_MODE).result == m.MAV_RESULT_DENIED
    client.command(m.MAV_CMD_DO_SET_MODE, 1, 3, 0)  # POSCTL
    assert client.ack(m.MAV_CMD_DO_SET_MODE).result == m.MAV_RESULT_ACCEPTED
    client.wait("HEARTBEAT", lambda msg: msg.custom_mode == 0x00030000)
    client.command(m.MAV_CMD_DO_FENCE_ENABLE, 1)
    assert client.ack(m.MAV_CMD_DO_FENCE_ENABLE).result == m.MAV_RESULT_UNSUPPORTED
    client.command(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert client.ack(m.MAV_CMD_REQUEST_MESSAGE).result == m.MAV_RESULT_ACCEPTED
    version = client.wait("AUTOPILOT_VERSION")
    assert version.capabilities & m.MAV_PROTOCOL_CAPABILITY_MISSION_INT


def test_commands_for_another_system_are_ignored(client):
    client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1, target_system=SYSID + 1)
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        ack = client.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
        assert ack is None
    status = client.wait("HEARTBEAT", lambda msg: msg.get_srcSystem() == SYSID)
    assert not status.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED


def test_garbage_datagrams_do_not_stop_the_vehicle(client):
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    frames = [b"\x00" * 10, b"\xfd\x09\x00\x00\x00\x01\x01" + b"\xff" * 40, b"\xfe" * 300, bytes(range(256)),
              b"\xfd\x05"]
    for i in range(200):
        junk.sendto(frames[i % len(frames)], ("127.0.0.1", API_PORT))
    junk.close()
    client.wait("HEARTBEAT", lambda msg: msg.get_srcSystem() == SYSID)
    client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED


def test_two_clients_on_one_port_are_both_answered(client):
    second = Client()
    try:
        second.wait("HEARTBEAT", lambda msg: msg.get_srcSystem() == SYSID)
        client.wait("HEARTBEAT", lambda msg: msg.get_srcSystem() == SYSID)
    finally:
        second.conn.close()


def takeoff(client, altitude=2.0):
    client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
    client.command(m.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
    assert client.ack(m.MAV_CMD_NAV_TAKEOFF).result == m.MAV_RESULT_ACCEPTED
    client.wait("HEARTBEAT", lambda msg: msg.custom_mode == 0x03040000, timeout=20)  # Hold after takeoff


def setpoint(client, x, y, z):
    client.conn.mav.set_position_target_local_ned_send(0, SYSID, 1, m.MAV_FRAME_LOCAL_NED, 0x09F8, x, y, z,
                                                       0, 0, 0, 0, 0, 0, 0.0, 0)


def test_nan_and_absurd_setpoints_are_ignored_in_flight(client):
    takeoff(client)
    here = client.wait("LOCAL_POSITION_NED")
    for _ in range(3):
        setpoint(client, here.x, here.y, -2.5)
        time.sleep(0.02)
    client.command(m.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    assert client.ack(m.MAV_CMD_DO_SET_MODE).result == m.MAV_RESULT_ACCEPTED
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:  # keep the stream alive with poison only
        setpoint(client, float("nan"), 0.0, -2.0)
        setpoint(client, 5000.0, 0.0, -2.0)
        setpoint(client, here.x, here.y, float("inf"))
        time.sleep(0.03)
    client.wait("STATUSTEXT", lambda msg: "setpoint" in msg.text.lower())
    client.wait("HEARTBEAT", lambda msg: msg.custom_mode == 0x03040000)  # poison does not feed the stream
    pos = client.wait("LOCAL_POSITION_NED")
    assert abs(pos.x - here.x) < 0.3 and abs(pos.y - here.y) < 0.3 and abs(pos.z + 2.5) < 0.3


def test_payload_dropped_on_mid_flight_by_parameter(client):
    takeoff(client, 2.5)
    client.wait("LOCAL_POSITION_NED", lambda msg: abs(msg.z + 2.5) < 0.05, timeout=20)
    client.conn.mav.param_set_send(SYSID, 1, b"BIC_PAYLOAD", encode_value(1, True), m.MAV_PARAM_TYPE_INT32)
    lowest, start = 0.0, time.monotonic()
    while time.monotonic() - start < 3.0:
        msg = client.conn.recv_match(type="SIM_STATE", blocking=True, timeout=0.2)
        if msg is not None:
            lowest = max(lowest, 2.5 - (msg.alt - HOME_ALT_M))  # metres below 2.5 m (truth)
    assert lowest > 0.005  # the unmodelled 0.2 kg pulls it down first
    client.wait("LOCAL_POSITION_NED", lambda msg: abs(msg.z + 2.5) < 0.03, timeout=20)  # then it learns the mass


def test_wind_set_by_parameter_blows_reports_in_wind_cov_and_tilts_the_vehicle(client):
    """SIM_WIND_SPD / SIM_WIND_DIR at run time: WIND_COV reports the air moving west at 8 m/s, and the
    hovering vehicle rolls into the wind from the east by atan(D / m g) (3.2 deg) and holds its place."""
    takeoff(client, 2.5)
    client.wait("LOCAL_POSITION_NED", lambda msg: abs(msg.z + 2.5) < 0.05, timeout=20)
    assert abs(client.wait("WIND_COV").wind_y) < 1e-6
    for name, value in ((b"SIM_WIND_DIR", 90.0), (b"SIM_WIND_SPD", 8.0)):
        client.conn.mav.param_set_send(SYSID, 1, name, value, m.MAV_PARAM_TYPE_REAL32)
        client.wait("PARAM_VALUE", lambda msg, name=name: msg.param_id == name.decode())
    cov = client.wait("WIND_COV", lambda msg: abs(msg.wind_y + 8.0) < 1e-3)
    assert abs(cov.wind_x) < 1e-3 and cov.wind_z == 0.0 and cov.var_horiz == 0.0
    time.sleep(4.0)  # 32 s of sim time at --speedup 8: the LQG's disturbance estimate has settled
    rolls, easts = [], []
    while len(rolls) < 40:
        msg = client.conn.recv_match(type=["ATTITUDE", "LOCAL_POSITION_NED"], blocking=True, timeout=1.0)
        if msg is not None and msg.get_type() == "ATTITUDE":
            rolls.append(msg.roll)
        elif msg is not None:
            easts.append(msg.y)
    drag_n = 0.5 * 1.225 * 0.01 * 8.0**2
    assert np.mean(rolls) == pytest.approx(math.atan(drag_n / (0.725 * 9.81)), rel=0.2)
    assert max(abs(e) for e in easts) < 0.1


def test_battery_status_and_sys_status_report_the_draining_pack(client):
    """In hover the pack draws ~8 A: BATTERY_STATUS and SYS_STATUS agree on its sagging voltage and current,
    the charge drawn grows, and BAT1_CAPACITY set to 100 mAh shows as the remaining charge falling."""
    takeoff(client, 2.5)
    client.wait("LOCAL_POSITION_NED", lambda msg: abs(msg.z + 2.5) < 0.05, timeout=20)
    first = client.wait("BATTERY_STATUS", lambda msg: msg.current_battery > 500)
    status = client.wait("SYS_STATUS")
    assert 6.0 < first.current_battery / 100 < 11.0 and first.voltages[3] == 65535
    assert abs(sum(first.voltages[:3]) - status.voltage_battery) < 200 and 11000 < status.voltage_battery < 12600
    assert first.charge_state == m.MAV_BATTERY_CHARGE_STATE_OK and first.battery_remaining >= 95
    client.conn.mav.param_set_send(SYSID, 1, b"BAT1_CAPACITY", 100.0, m.MAV_PARAM_TYPE_REAL32)
    client.wait("PARAM_VALUE", lambda msg: msg.param_id == "BAT1_CAPACITY")
    later = client.wait("BATTERY_STATUS", lambda msg: msg.current_consumed > first.current_consumed)
    assert abs(later.battery_remaining - 100 * (1 - later.current_consumed / 100)) <= 1  # both rounded
    assert later.battery_remaining < 95


def test_inject_failure_is_denied_until_sys_failure_en_and_turns_the_gps_health_bit_off(client):
    """MAV_CMD_INJECT_FAILURE as a raw client sends it (unused params NaN): DENIED with SYS_FAILURE_EN 0, NaN
    or an unknown unit refused, then a GPS failure clears SYS_STATUS's GPS health bit within a second of
    sim time and OK sets it again."""
    gps_bit = m.MAV_SYS_STATUS_SENSOR_GPS
    client.command(m.MAV_CMD_INJECT_FAILURE, m.FAILURE_UNIT_SENSOR_GPS, m.FAILURE_TYPE_OFF, 0, NAN, NAN, NAN, NAN)
    assert client.ack(m.MAV_CMD_INJECT_FAILURE).result == m.MAV_RESULT_DENIED
    client.conn.mav.param_set_send(SYSID, 1, b"SYS_FAILURE_EN", encode_value(1, True), m.MAV_PARAM_TYPE_INT32)
    client.wait("PARAM_VALUE", lambda msg: msg.param_id == "SYS_FAILURE_EN")
    client.command(m.MAV_CMD_INJECT_FAILURE, NAN, m.FAILURE_TYPE_OFF, 0)
    assert client.ack(m.MAV_CMD_INJECT_FAILURE).result == m.MAV_RESULT_DENIED
    client.command(m.MAV_CMD_INJECT_FAILURE, m.FAILURE_UNIT_SENSOR_OPTICAL_FLOW, m.FAILURE_TYPE_OFF, 0)
    assert client.ack(m.MAV_CMD_INJECT_FAILURE).result == m.MAV_RESULT_UNSUPPORTED
    takeoff(client, 2.5)
    assert client.wait("SYS_STATUS").onboard_control_sensors_health & gps_bit
    client.command(m.MAV_CMD_INJECT_FAILURE, m.FAILURE_UNIT_SENSOR_GPS, m.FAILURE_TYPE_OFF, 0, NAN, NAN, NAN, NAN)
    assert client.ack(m.MAV_CMD_INJECT_FAILURE).result == m.MAV_RESULT_ACCEPTED
    client.wait("STATUSTEXT", lambda msg: "GPS unhealthy, landing" in msg.text)
    client.wait("SYS_STATUS", lambda msg: not msg.onboard_control_sensors_health & gps_bit, timeout=5)
    client.command(m.MAV_CMD_INJECT_FAILURE, m.FAILURE_UNIT_SENSOR_GPS, m.FAILURE_TYPE_OK, 0)
    assert client.ack(m.MAV_CMD_INJECT_FAILURE).result == m.MAV_RESULT_ACCEPTED
    client.wait("SYS_STATUS", lambda msg: msg.onboard_control_sensors_health & gps_bit, timeout=10)


def test_a_gps_failed_on_the_ground_is_reported_and_the_arm_command_is_refused_until_ok(client):
    """The health and arming checks of PX4 (``HealthAndArmingChecks``) on the ground: QGC's failure injection
    or MAVSDK's ``failure.inject(GPS, OFF)`` before take-off clears SYS_STATUS's GPS health bit and the
    pre-arm bit, GPS_RAW_INT reports no fix, and MAV_CMD_COMPONENT_ARM_DISARM is refused with the reason in
    a STATUSTEXT; after OK the fix returns and the same command arms."""
    gps_bit = m.MAV_SYS_STATUS_SENSOR_GPS
    client.conn.mav.param_set_send(SYSID, 1, b"SYS_FAILURE_EN", encode_value(1, True), m.MAV_PARAM_TYPE_INT32)
    client.wait("PARAM_VALUE", lambda msg: msg.param_id == "SYS_FAILURE_EN")
    client.command(m.MAV_CMD_INJECT_FAILURE, m.FAILURE_UNIT_SENSOR_GPS, m.FAILURE_TYPE_OFF, 0, NAN, NAN, NAN, NAN)
    assert client.ack(m.MAV_CMD_INJECT_FAILURE).result == m.MAV_RESULT_ACCEPTED
    status = client.wait("SYS_STATUS", lambda msg: not msg.onboard_control_sensors_health & gps_bit, timeout=5)
    assert not status.onboard_control_sensors_health & streams.PREARM_CHECK
    assert client.wait("GPS_RAW_INT", lambda msg: msg.fix_type < 2).satellites_visible == 0
    client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result != m.MAV_RESULT_ACCEPTED
    client.wait("STATUSTEXT", lambda msg: msg.text == "Arming denied: GPS unhealthy")
    assert not client.wait("HEARTBEAT").base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    client.command(m.MAV_CMD_INJECT_FAILURE, m.FAILURE_UNIT_SENSOR_GPS, m.FAILURE_TYPE_OK, 0)
    assert client.ack(m.MAV_CMD_INJECT_FAILURE).result == m.MAV_RESULT_ACCEPTED
    client.wait("SYS_STATUS", lambda msg: msg.onboard_control_sensors_health & streams.PREARM_CHECK, timeout=10)
    assert client.wait("GPS_RAW_INT").fix_type == 3
    client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
