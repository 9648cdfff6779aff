"""The parameter protocol against a pymavlink program."""

import time

import numpy as np
from mavclient import SYSID
from pymavlink import mavutil

from sitl.link.param_protocol import decode_value

m = mavutil.mavlink


def collect_list(client, timeout=10.0):
    client.conn.mav.param_request_list_send(SYSID, 1)
    values, count = {}, None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and (count is None or len(values) < count):
        msg = client.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
        if msg is not None and msg.param_id != "_HASH_CHECK":  # PX4's cache hash (index 65535), first
            count = msg.param_count
            values[msg.param_index] = msg
    return values, count


def test_list_is_complete_and_indexed(client):
    values, count = collect_list(client)
    assert count and sorted(values) == list(range(count))
    assert len({v.param_count for v in values.values()}) == 1
    by_name = {v.param_id: v for v in values.values()}
    sysid = by_name["MAV_SYS_ID"]
    assert sysid.param_type == m.MAV_PARAM_TYPE_INT32
    assert decode_value(sysid.param_value, True) == SYSID
    assert by_name["MIS_TAKEOFF_ALT"].param_value == 2.5


def test_read_by_name_and_index_and_errors(client):
    client.conn.mav.param_request_read_send(SYSID, 1, b"MPC_XY_CRUISE", -1)
    by_name = client.wait("PARAM_VALUE", lambda msg: msg.param_id == "MPC_XY_CRUISE")
    client.conn.mav.param_request_read_send(SYSID, 1, b"", by_name.param_index)
    by_index = client.wait("PARAM_VALUE", lambda msg: msg.param_index == by_name.param_index)
    assert by_index.param_id == "MPC_XY_CRUISE"
    client.conn.mav.param_request_read_send(SYSID, 1, b"NOT_A_PARAM", -1)
    error = client.wait("PARAM_ERROR")
    assert error.error == 1 and error.target_system == 245


def test_set_echoes_exactly_and_refuses_without_changing(client):
    client.conn.mav.param_set_send(SYSID, 1, b"MIS_TAKEOFF_ALT", 3.3, m.MAV_PARAM_TYPE_REAL32)
    echo = client.wait("PARAM_VALUE", lambda msg: msg.param_id == "MIS_TAKEOFF_ALT")
    assert echo.param_value == float(np.float32(3.3)) and echo.param_type == m.MAV_PARAM_TYPE_REAL32
    client.conn.mav.param_set_send(SYSID, 1, b"MIS_TAKEOFF_ALT", float("nan"), m.MAV_PARAM_TYPE_REAL32)
    assert client.wait("PARAM_ERROR").error == 2
    unchanged = client.wait("PARAM_VALUE", lambda msg: msg.param_id == "MIS_TAKEOFF_ALT")
    assert unchanged.param_value == float(np.float32(3.3))
    client.conn.mav.param_set_send(SYSID, 1, b"MAV_SYS_ID", 5.0, m.MAV_PARAM_TYPE_REAL32)
    assert client.wait("PARAM_ERROR").error == 7
    client.conn.mav.param_set_send(SYSID, 1, b"NOT_A_PARAM", 1.0, m.MAV_PARAM_TYPE_REAL32)
    assert client.wait("PARAM_ERROR").error == 1


def test_takeoff_altitude_parameter_is_flown(client):
    client.conn.mav.param_set_send(SYSID, 1, b"MIS_TAKEOFF_ALT", 1.5, m.MAV_PARAM_TYPE_REAL32)
    client.wait("PARAM_VALUE", lambda msg: msg.param_id == "MIS_TAKEOFF_ALT")
    client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
    nan = float("nan")
    client.command(m.MAV_CMD_NAV_TAKEOFF, nan, nan, nan, nan, nan, nan, nan)
    assert client.ack(m.MAV_CMD_NAV_TAKEOFF).result == m.MAV_RESULT_ACCEPTED
    client.wait("LOCAL_POSITION_NED", lambda msg: abs(msg.z + 1.5) < 0.05, timeout=20)
