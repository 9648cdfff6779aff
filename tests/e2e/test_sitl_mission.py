"""The mission protocol against a pymavlink program: upload, download round trip, clear, flight."""

import math
import time

import numpy as np
from mavclient import SYSID
from pymavlink import mavutil

m = mavutil.mavlink
HOME_LAT, HOME_LON = 47.397742, 8.545594


def items():
    def wp(seq, north, east, alt, hold=0.0, radius=0.3, frame=m.MAV_FRAME_GLOBAL_RELATIVE_ALT):
        lat = HOME_LAT + math.degrees(north / 6378137.0)
        lon = HOME_LON + math.degrees(east / (6378137.0 * math.cos(math.radians(HOME_LAT))))
        return (seq, frame, m.MAV_CMD_NAV_WAYPOINT, int(seq == 0), 1, hold, radius, 0.0, math.nan,
                round(lat * 1e7), round(lon * 1e7), alt)
    return [
        (0, m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_CMD_NAV_TAKEOFF, 1, 1, 0.0, 0.0, 0.0, math.nan, 0, 0, 1.5),
        wp(1, 1.5, 0.0, 1.5, hold=0.5),
        (2, m.MAV_FRAME_MISSION, m.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1.0, 1.5, -1.0, 0.0, 0, 0, 0.0),
        wp(3, 1.5, 1.5, 1.5, frame=m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT),
        (4, m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_CMD_NAV_LAND, 0, 1, 0.0, 0.0, 0.0, math.nan, 0, 0, 0.0),
    ]


def upload(client, mission, mission_type=0):
    client.conn.mav.mission_count_send(SYSID, 1, len(mission), mission_type)
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        msg = client.conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True,
                                     timeout=0.2)
        if msg is None:
            continue
        if msg.get_type() == "MISSION_ACK":
            return msg
        assert msg.get_type() == "MISSION_REQUEST_INT", "the vehicle must never use MISSION_REQUEST"
        assert (msg.target_system, msg.target_component) == (245, 190)
        client.conn.mav.mission_item_int_send(SYSID, 1, *mission[msg.seq][:-3], *mission[msg.seq][-3:],
                                              mission_type)
    raise AssertionError("no MISSION_ACK")


def download(client, mission_type=0):
    client.conn.mav.mission_request_list_send(SYSID, 1, mission_type)
    count = client.wait("MISSION_COUNT").count
    got = []
    for seq in range(count):
        client.conn.mav.mission_request_int_send(SYSID, 1, seq, mission_type)
        msg = client.wait("MISSION_ITEM_INT", lambda x, s=seq: x.seq == s)
        got.append(msg)
    client.conn.mav.mission_ack_send(SYSID, 1, 0, mission_type)
    return got


def same(received, sent):
    """Equal as the wire carries them (float32 for params and z), NaN equal to NaN."""
    if isinstance(sent, float):
        return np.float32(received) == np.float32(sent) or (math.isnan(received) and math.isnan(sent))
    return received == sent


def test_upload_download_round_trip_is_bit_identical(client):
    mission = items()
    assert upload(client, mission).type == m.MAV_MISSION_ACCEPTED
    current = client.wait("MISSION_CURRENT", lambda x: x.total == len(mission))
    assert current.mission_state == 2  # NOT_STARTED
    got = download(client)
    fields = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3", "param4",
              "x", "y", "z")
    for sent, msg in zip(mission, got, strict=True):
        for name, value in zip(fields, sent, strict=True):
            if name != "current":
                assert same(getattr(msg, name), value), (name, getattr(msg, name), value)
    client.conn.mav.mission_request_int_send(SYSID, 1, 99, 0)
    assert client.wait("MISSION_ACK").type == m.MAV_MISSION_INVALID_SEQUENCE


def test_clear_and_count_zero(client):
    upload(client, items())
    client.conn.mav.mission_clear_all_send(SYSID, 1, 0)
    assert client.wait("MISSION_ACK").type == m.MAV_MISSION_ACCEPTED
    client.wait("MISSION_CURRENT", lambda x: x.mission_state == 1 and x.total == 65535)
    upload(client, items())
    assert upload(client, []).type == m.MAV_MISSION_ACCEPTED
    client.conn.mav.mission_request_list_send(SYSID, 1, 0)
    assert client.wait("MISSION_COUNT").count == 0


def test_bad_items_are_refused_and_the_stored_mission_kept(client):
    upload(client, items())
    bad = items()
    bad[1] = bad[1][:-1] + (math.nan,)
    assert upload(client, bad).type == m.MAV_MISSION_INVALID_PARAM7
    frame = items()
    frame[1] = (1, m.MAV_FRAME_BODY_FRD) + frame[1][2:]
    assert upload(client, frame).type == m.MAV_MISSION_UNSUPPORTED_FRAME
    assert len(download(client)) == len(items())


def test_fence_list_is_stored_separately(client):
    fence = [(0, m.MAV_FRAME_GLOBAL, m.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 0, 1, 50.0, 0.0, 0.0, 0.0,
              round(HOME_LAT * 1e7), round(HOME_LON * 1e7), 0.0)]
    assert upload(client, fence, mission_type=1).type == m.MAV_MISSION_ACCEPTED
    assert len(download(client, 1)) == 1
    client.conn.mav.mission_request_list_send(SYSID, 1, 0)
    assert client.wait("MISSION_COUNT").count == 0


def test_mission_flown_from_the_ground_to_landing(client):
    upload(client, items())
    client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
    client.command(m.MAV_CMD_DO_SET_MODE, 1, 4, 4)
    assert client.ack(m.MAV_CMD_DO_SET_MODE).result == m.MAV_RESULT_ACCEPTED
    reached = []
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and len(reached) < 5:
        msg = client.conn.recv_match(type="MISSION_ITEM_REACHED", blocking=True, timeout=0.2)
        if msg is not None and msg.seq not in reached:
            reached.append(msg.seq)
    assert reached == [0, 1, 2, 3, 4]
    client.wait("MISSION_CURRENT", lambda x: x.mission_state == 5)
    client.wait("HEARTBEAT", lambda x: not x.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED, timeout=10)


def test_an_unsupported_item_is_refused_and_a_do_jump_mission_flies_its_loop_twice(client):
    """PX4's ``mavlink_mission.cpp`` answers an item it cannot fly with MAV_MISSION_UNSUPPORTED (here
    DO_SET_ROI_LOCATION, as QGroundControl's ROI item sends it); QGroundControl's Jump item (DO_JUMP to item 1,
    repeat 1) makes the vehicle reach waypoints 1 and 2 twice (MISSION_ITEM_REACHED), then land."""
    takeoff, wp1, wp2 = items()[0], items()[1], items()[3]
    roi = (1, m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_CMD_DO_SET_ROI_LOCATION, 0, 1, 0.0, 0.0, 0.0, 0.0, wp1[9],
           wp1[10], 1.5)
    assert upload(client, [takeoff, roi]).type == m.MAV_MISSION_UNSUPPORTED
    jump = (3, m.MAV_FRAME_MISSION, m.MAV_CMD_DO_JUMP, 0, 1, 1.0, 1.0, 0.0, 0.0, 0, 0, 0.0)
    land = (4, *items()[4][1:])
    mission = [takeoff, (1, *wp1[1:]), (2, *wp2[1:]), jump, land]
    assert upload(client, mission).type == m.MAV_MISSION_ACCEPTED
    client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
    client.command(m.MAV_CMD_MISSION_START, 0, 0)
    assert client.ack(m.MAV_CMD_MISSION_START).result == m.MAV_RESULT_ACCEPTED
    reached = []
    while 4 not in reached:
        reached.append(client.wait("MISSION_ITEM_REACHED", timeout=60).seq)
    assert reached == [0, 1, 2, 1, 2, 3, 4]


def test_a_fence_with_a_zero_radius_circle_placeholder_is_stored_and_its_polygon_alone_governs(client):
    """A polygon plus an inclusion circle of radius 0 at 0°, 0° (the "no circle" placeholder earlier MAVSDK
    geofence examples upload; MAVSDK 4.1 refuses to send it itself): PX4 stores the list and the circle makes
    no zone, so arming at home inside the polygon works and the download returns all five items."""
    lat, lon = round(HOME_LAT * 1e7), round(HOME_LON * 1e7)
    polygon = [(i, m.MAV_FRAME_GLOBAL_INT, m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, int(i == 0), 0, 4.0, 0.0,
                0.0, 0.0, lat + dx, lon + dy, 0.0)
               for i, (dx, dy) in enumerate(((-500, -700), (500, -700), (500, 700), (-500, 700)))]
    placeholder = (4, m.MAV_FRAME_GLOBAL_INT, m.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0.0)
    assert upload(client, polygon + [placeholder], 1).type == m.MAV_MISSION_ACCEPTED
    assert [item.command for item in download(client, 1)] == [5001] * 4 + [5003]
    client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)  # home is inside the polygon, outside the "circle"
    assert client.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
