"""The vehicle against what QGroundControl's PX4 plugin sends (qgc_px4.py): connect, takeoff, go to,
change altitude, orbit, the mode menu, start mission, RTL, land, the joystick, and the fence."""

import json
import math
import struct
import time
import zlib

import pytest
from ftp_client import FtpClient
from mavclient import API_PORT, SYSID
from qgc_px4 import NAN, QgcClient, component_metadata_replies, custom_mode, m, param_number, setup_needed

HOME_LAT, HOME_LON, HOME_AMSL = 47.397742, 8.545594, 488.0
QGC_TIMEOUT_S = 3.0  # QGroundControl's wait for each answer of its connect sequence


def to_global(north, east):
    lat = HOME_LAT + math.degrees(north / 6378137.0)
    lon = HOME_LON + math.degrees(east / (6378137.0 * math.cos(math.radians(HOME_LAT))))
    return lat, lon


def local(client):
    return client.wait("LOCAL_POSITION_NED", lambda p: p.get_srcSystem() == SYSID)


@pytest.fixture
def qgc(sitl_process):
    c = QgcClient()
    c.heartbeat(30.0)
    yield c
    c.conn.close()


def crc32_px4(data: bytes, crc: int) -> int:
    """The table-free CRC-32 step QGroundControl chains over its parameter cache (no inversions)."""
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc


def test_qgc_connect_sequence_is_answered_within_its_timeouts(qgc):
    # InitialConnectStateMachine: AUTOPILOT_VERSION, standard modes, component metadata, protocol version.
    requests = [(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION), (m.MAV_CMD_REQUEST_MESSAGE, 435),
                (m.MAV_CMD_REQUEST_MESSAGE, 397), (m.MAV_CMD_REQUEST_MESSAGE, 395),
                (m.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1), (m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_HOME_POSITION)]
    answers = {m.MAVLINK_MSG_ID_AUTOPILOT_VERSION: "AUTOPILOT_VERSION", m.MAVLINK_MSG_ID_HOME_POSITION: "HOME_POSITION"}
    results, replies = {}, {}
    for command, param in requests:
        started = time.monotonic()
        qgc.command(command, param, 0.0)
        ack = qgc.wait("COMMAND_ACK", lambda a, c=command: a.command == c, QGC_TIMEOUT_S)
        results[(command, param)] = ack.result
        if command == m.MAV_CMD_REQUEST_MESSAGE and param in answers:
            replies[param] = qgc.wait(answers[param], timeout=QGC_TIMEOUT_S)
        assert time.monotonic() - started < QGC_TIMEOUT_S
    assert results[(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION)] == m.MAV_RESULT_ACCEPTED
    version = replies[m.MAVLINK_MSG_ID_AUTOPILOT_VERSION]
    fence_and_rally = m.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | m.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    assert version.capabilities & fence_and_rally == fence_and_rally
    assert version.flight_sw_version >> 24 == 1 and (version.flight_sw_version >> 16) & 0xFF >= 4  # QGC: >= 1.4
    for unsupported in ((m.MAV_CMD_REQUEST_MESSAGE, 435), (m.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1)):
        assert results[unsupported] == m.MAV_RESULT_UNSUPPORTED  # what QGC falls back from
    # Component metadata (QGC's ComponentInformationManager): COMPONENT_METADATA (and the older
    # COMPONENT_INFORMATION) point at the general file over MAVLink FTP, which points at the parameters'.
    assert results[(m.MAV_CMD_REQUEST_MESSAGE, 397)] == results[(m.MAV_CMD_REQUEST_MESSAGE, 395)] == \
        m.MAV_RESULT_ACCEPTED
    metadata, information = component_metadata_replies(qgc)
    assert metadata["uri"] == information["general_metadata_uri"] == "mftp://[;comp=1]/etc/component_general.json"
    files = FtpClient(API_PORT)
    general_bytes = files.download(metadata["uri"].removeprefix("mftp://[;comp=1]"))
    assert zlib.crc32(general_bytes) == metadata["file_crc"] == information["general_metadata_file_crc"]
    (parameter_type,) = [t for t in json.loads(general_bytes)["metadataTypes"] if t["type"] == 1]
    parameter_bytes = files.download(parameter_type["uri"].removeprefix("mftp://[;comp=1]"))
    assert zlib.crc32(parameter_bytes) == parameter_type["fileCrc"]
    documented = {p["name"]: p for p in json.loads(parameter_bytes)["parameters"]}
    assert results[(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_HOME_POSITION)] == m.MAV_RESULT_ACCEPTED
    assert replies[m.MAVLINK_MSG_ID_HOME_POSITION].altitude == round(HOME_AMSL * 1000)

    # Parameters: _HASH_CHECK first, then the list; the hash is QGC's CRC over its cache.
    qgc.conn.mav.param_request_list_send(SYSID, 1)
    first = qgc.wait("PARAM_VALUE", timeout=QGC_TIMEOUT_S)
    assert first.param_id == "_HASH_CHECK" and first.param_type == m.MAV_PARAM_TYPE_UINT32
    values = {}
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and len(values) < first.param_count:
        p = qgc.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if p is not None and p.param_id != "_HASH_CHECK":
            values[p.param_id] = p
    assert len(values) == first.param_count
    crc = 0
    for name in sorted(values):
        crc = crc32_px4(struct.pack("<f", values[name].param_value), crc32_px4(name.encode(), crc))
    assert struct.unpack("<I", struct.pack("<f", first.param_value))[0] == crc
    # Vehicle Setup: every component complete, so QGC neither opens it nor reports missing parameters.
    numbers = {name: param_number(p) for name, p in values.items()}
    # Every parameter QGC downloaded is documented, with the type it travels as and its range and default.
    assert set(documented) == set(values)
    cruise = documented["MPC_XY_CRUISE"]
    assert (cruise["type"], cruise["units"], cruise["min"], cruise["max"], cruise["default"]) == \
        ("Float", "m/s", 0.1, 10.0, pytest.approx(numbers["MPC_XY_CRUISE"]))
    assert cruise["group"] == "Multicopter Position Control" and cruise["shortDesc"]
    assert documented["NAV_DLL_ACT"]["type"] == "Int32" and documented["SYS_AUTOSTART"]["readOnly"]
    assert setup_needed(numbers) == []
    assert setup_needed({**numbers, "COM_RC_IN_MODE": 0})[:2] == ["Radio", "missing RC_MAP_MODE_SW"]  # RC needs setup
    assert setup_needed({k: v for k, v in numbers.items() if k != "CAL_MAG0_ID"}) == ["missing CAL_MAG0_ID", "Sensors"]
    # A second connect with that cache: the hash written back is taken silently (no PARAM_ERROR). That it
    # stops the list is tested in-process (tests/test_parameters.py): here the list is sent faster than
    # the write-back can arrive.
    qgc.conn.mav.param_request_list_send(SYSID, 1)
    hashed = qgc.wait("PARAM_VALUE", lambda p: p.param_id == "_HASH_CHECK", QGC_TIMEOUT_S)
    assert hashed.param_value == first.param_value
    qgc.conn.mav.param_set_send(SYSID, 1, b"_HASH_CHECK", hashed.param_value, m.MAV_PARAM_TYPE_UINT32)
    assert qgc.conn.recv_match(type="PARAM_ERROR", blocking=True, timeout=1.0) is None

    # Mission, fence and rally downloads (the capabilities announce all three).
    for mission_type in (0, 1, 2):
        qgc.conn.mav.mission_request_list_send(SYSID, 1, mission_type)
        count = qgc.wait("MISSION_COUNT", lambda c, t=mission_type: c.mission_type == t, QGC_TIMEOUT_S)
        assert count.count == 0
    status = qgc.wait("SYS_STATUS")
    assert status.onboard_control_sensors_present & m.MAV_SYS_STATUS_PREARM_CHECK

    # The EKF and vibration widgets (QGC's VehicleEstimatorStatusFactGroup and VehicleVibrationFactGroup read
    # ESTIMATOR_STATUS and VIBRATION): on the ground, a full solution inside its gates, a live vibration.
    qgc.command(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_ESTIMATOR_STATUS, 0.0)
    ekf = qgc.wait("ESTIMATOR_STATUS", timeout=QGC_TIMEOUT_S)
    assert ekf.flags & m.ESTIMATOR_POS_HORIZ_ABS and ekf.flags & m.ESTIMATOR_ATTITUDE
    assert not ekf.flags & m.ESTIMATOR_CONST_POS_MODE and 0 < ekf.pos_horiz_ratio < 1
    qgc.command(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_VIBRATION, 0.0)
    vibration = qgc.wait("VIBRATION", timeout=QGC_TIMEOUT_S)
    assert vibration.vibration_y > 0 and vibration.vibration_z > 0 and vibration.clipping_0 == 0


def test_qgc_takeoff_goto_change_altitude_orbit_mode_menu_and_rtl(qgc):
    qgc.guided_takeoff(3.0, HOME_AMSL)
    qgc.wait_mode("TAKEOFF")
    qgc.wait("GLOBAL_POSITION_INT", lambda p: abs(p.relative_alt - 3000) < 150, 30)
    qgc.wait_mode("LOITER", 15)

    lat, lon = to_global(4.0, 0.0)
    ack = qgc.goto(lat, lon, HOME_AMSL + 3.0)
    assert ack.result == m.MAV_RESULT_ACCEPTED
    qgc.wait("LOCAL_POSITION_NED", lambda p: abs(p.x - 4.0) < 0.1 and abs(p.y) < 0.1 and abs(p.z + 3.0) < 0.1, 30)
    qgc.wait_mode("LOITER")

    assert qgc.change_altitude(HOME_AMSL + 5.0).result == m.MAV_RESULT_ACCEPTED
    qgc.wait("LOCAL_POSITION_NED", lambda p: abs(p.z + 5.0) < 0.1, 30)
    here = local(qgc)
    assert abs(here.x - 4.0) < 0.2 and abs(here.y) < 0.2  # the position was kept

    centre_lat, centre_lon = to_global(1.0, 0.0)
    assert qgc.orbit(centre_lat, centre_lon, 2.0, HOME_AMSL + 5.0).result == m.MAV_RESULT_ACCEPTED
    qgc.wait_mode("ORBIT")
    qgc.wait("LOCAL_POSITION_NED", lambda p: abs(math.hypot(p.x - 1.0, p.y) - 2.0) < 0.15 and math.hypot(p.vx, p.vy)
             > 0.5, 40)

    # The mode menu: SET_MODE, no ACK; the heartbeat shows it, a refusal says why.
    qgc.set_flight_mode("LOITER")
    qgc.wait_mode("LOITER")
    qgc.set_flight_mode("POSCTL")
    qgc.wait_mode("POSCTL")
    qgc.set_flight_mode("ACRO")
    text = qgc.wait("STATUSTEXT", lambda t: "Mode change denied" in t.text)
    assert "0x00050000" in text.text
    assert qgc.heartbeat().custom_mode == custom_mode("POSCTL")

    qgc.set_flight_mode("RTL")
    qgc.wait_mode("RTL")
    qgc.wait("HEARTBEAT", lambda h: h.get_srcSystem() == SYSID and not h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED, 90)
    home = local(qgc)
    assert math.hypot(home.x, home.y) < 0.3


def upload(qgc, items, mission_type=0):
    qgc.conn.mav.mission_count_send(SYSID, 1, len(items), mission_type)
    while True:
        msg = qgc.conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=5)
        assert msg is not None, "the upload stalled"
        if msg.get_type() == "MISSION_ACK":
            return msg
        assert (msg.target_system, msg.target_component) == (255, 190)
        qgc.conn.mav.mission_item_int_send(SYSID, 1, msg.seq, *items[msg.seq], mission_type)


def waypoint(north, east, alt):
    lat, lon = to_global(north, east)
    return (m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, m.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.3, 0.0, NAN,
            round(lat * 1e7), round(lon * 1e7), alt)


def test_qgc_start_mission_then_land_from_the_mode_menu(qgc):
    mission = [(m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, m.MAV_CMD_NAV_TAKEOFF, 0, 1, 0.0, 0.0, 0.0, NAN, 0, 0, 2.0),
               waypoint(2.0, 0.0, 2.0), waypoint(2.0, 2.0, 2.0),
               (m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, m.MAV_CMD_NAV_LOITER_UNLIM, *waypoint(0.0, 2.0, 2.0)[2:])]
    assert upload(qgc, mission).type == m.MAV_MISSION_ACCEPTED
    # startMission: the mode first, then ARM.
    qgc.set_flight_mode("MISSION")
    qgc.wait_mode("MISSION")
    qgc.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    assert qgc.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
    qgc.wait("MISSION_ITEM_REACHED", lambda r: r.seq == 2, 60)
    qgc.set_flight_mode("LAND")
    qgc.wait_mode("LAND")
    qgc.wait("EXTENDED_SYS_STATE", lambda s: s.landed_state == m.MAV_LANDED_STATE_ON_GROUND, 40)


def test_qgc_fence_upload_is_enforced(qgc):
    corners = [(-6, -6), (-6, 6), (6, 6), (6, -6)]
    fence = []
    for north, east in corners:
        lat, lon = to_global(north, east)
        fence.append((m.MAV_FRAME_GLOBAL, m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, 0, 1, 4.0, 0.0, 0.0, 0.0,
                      round(lat * 1e7), round(lon * 1e7), 0.0))
    assert upload(qgc, fence, mission_type=1).type == m.MAV_MISSION_ACCEPTED
    assert upload(qgc, fence[:3], mission_type=1).type == m.MAV_MISSION_INVALID_PARAM1  # 3 of a 4-gon
    qgc.guided_takeoff(2.0, HOME_AMSL)
    qgc.wait_mode("LOITER", 30)
    lat, lon = to_global(16.0, 0.0)  # 10 m beyond the fence
    assert qgc.goto(lat, lon, HOME_AMSL + 2.0).result == m.MAV_RESULT_ACCEPTED
    qgc.wait("STATUSTEXT", lambda t: "Geofence breached (outside the fence)" in t.text, 30)
    qgc.wait_mode("RTL")
    farthest = max(abs(local(qgc).x) for _ in range(5))
    assert farthest < 8.0


@pytest.mark.parametrize("extra", [("--speedup", "2")])
def test_qgc_joystick_flies_position_mode_and_its_loss_returns(start_sitl, extra):
    start_sitl(*extra)
    qgc = QgcClient()
    qgc.heartbeat(30.0)
    qgc.guided_takeoff(2.0, HOME_AMSL)
    qgc.wait_mode("LOITER", 30)
    qgc.sticks(0, 0, 500, 0, 0.5)
    qgc.set_flight_mode("POSCTL")
    qgc.wait_mode("POSCTL")
    start = local(qgc)
    qgc.sticks(500, 0, 500, 0, 2.0)  # half forward stick: north
    moved = local(qgc)
    assert moved.x - start.x > 2.0 and abs(moved.y - start.y) < 0.3 and abs(moved.z - start.z) < 0.2
    qgc.sticks(0, 0, 500, 0, 2.0)
    stopped = local(qgc)
    assert math.hypot(stopped.vx, stopped.vy) < 0.1
    # The joystick stops: the RC-loss failsafe returns the vehicle.
    qgc.wait("STATUSTEXT", lambda t: "manual control lost" in t.text, 5)
    qgc.wait_mode("RTL")
    qgc.conn.close()


def test_qgc_set_home_here_moves_where_rtl_lands(qgc):
    """Vehicle::doSetHome: DO_SET_HOME with param1 0 and the point's latitude, longitude and AMSL altitude."""
    lat, lon = to_global(3.0, -2.0)
    qgc.command(m.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, lat, lon, HOME_AMSL)
    assert qgc.ack(m.MAV_CMD_DO_SET_HOME).result == m.MAV_RESULT_ACCEPTED
    # COMMAND_LONG carries the coordinates as float32: 4e-6 deg (0.4 m) is their resolution here.
    home = qgc.wait("HOME_POSITION", lambda h: abs(h.latitude * 1e-7 - lat) < 1e-5)
    assert abs(home.x - 3.0) < 0.5 and abs(home.y + 2.0) < 0.5
    qgc.guided_takeoff(2.0, HOME_AMSL)
    qgc.wait_mode("LOITER", 30)
    qgc.set_flight_mode("RTL")
    qgc.wait("STATUSTEXT", lambda t: "Returning to launch" in t.text)
    qgc.wait("EXTENDED_SYS_STATE", lambda s: s.landed_state == m.MAV_LANDED_STATE_ON_GROUND, 60)
    here = local(qgc)
    assert math.hypot(here.x - home.x, here.y - home.y) < 0.3


def test_qgc_reboot_looks_like_a_px4_reboot_and_keeps_what_px4_keeps(qgc):
    """Vehicle::rebootVehicle: PREFLIGHT_REBOOT_SHUTDOWN param1 1. Denied armed; disarmed, ACCEPTED, then
    silence, then a vehicle booting again (boot time and sequence numbers from zero) with its parameters
    and mission."""
    qgc.conn.mav.param_set_send(SYSID, 1, b"MIS_TAKEOFF_ALT", 3.5, m.MAV_PARAM_TYPE_REAL32)
    qgc.wait("PARAM_VALUE", lambda p: p.param_id == "MIS_TAKEOFF_ALT" and p.param_value == 3.5)
    assert upload(qgc, [waypoint(2.0, 0.0, 2.0), waypoint(2.0, 2.0, 2.0)]).type == m.MAV_MISSION_ACCEPTED
    qgc.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    assert qgc.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
    qgc.command(m.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1.0)
    assert qgc.ack(m.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN).result == m.MAV_RESULT_DENIED
    qgc.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)
    assert qgc.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
    before = qgc.wait("SYSTEM_TIME", lambda t: t.get_srcSystem() == SYSID and t.time_boot_ms >= 3000)
    qgc.command(m.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1.0)
    assert qgc.ack(m.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN).result == m.MAV_RESULT_ACCEPTED
    accepted_at = time.monotonic()
    while True:  # the first heartbeat of the new boot: its link's sequence numbers start again
        hb = qgc.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=3.0)
        assert hb is not None, "the vehicle did not come back"
        if hb.get_srcSystem() == SYSID and hb.get_seq() < 5:
            break
    assert time.monotonic() - accepted_at > 0.7  # silent, as a board rebooting is
    after = qgc.wait("SYSTEM_TIME", lambda t: t.get_srcSystem() == SYSID)
    assert after.time_boot_ms < before.time_boot_ms
    assert not hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == custom_mode("LOITER")
    qgc.conn.mav.param_request_read_send(SYSID, 1, b"MIS_TAKEOFF_ALT", -1)
    assert qgc.wait("PARAM_VALUE", lambda p: p.param_id == "MIS_TAKEOFF_ALT").param_value == 3.5
    qgc.conn.mav.mission_request_list_send(SYSID, 1, 0)
    assert qgc.wait("MISSION_COUNT", lambda c: c.mission_type == 0).count == 2


def test_change_altitude_command_and_a_global_setpoint(qgc):
    """DO_CHANGE_ALTITUDE (param1 altitude, param2 frame: 3 relative) and SET_POSITION_TARGET_GLOBAL_INT
    (MAVSDK's offboard set_position_global), both from a pymavlink program."""
    qgc.guided_takeoff(2.0, HOME_AMSL)
    qgc.wait_mode("LOITER", 30)
    qgc.command(m.MAV_CMD_DO_CHANGE_ALTITUDE, 4.0, m.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    assert qgc.ack(m.MAV_CMD_DO_CHANGE_ALTITUDE).result == m.MAV_RESULT_ACCEPTED
    qgc.wait("LOCAL_POSITION_NED", lambda p: abs(p.z + 4.0) < 0.1, 30)
    lat, lon = to_global(3.0, 1.0)
    position_only = 0b110111111000  # velocity, acceleration, yaw and yaw rate ignored
    deadline = time.monotonic() + 30
    sent, reached, mode = 0, False, None
    # A stream at the pace the vehicle's messages come; the mode is asked for once it flows. The mode is read
    # from a heartbeat that comes while it still flows: once it stops, the offboard failsafe holds 0.5 s of
    # sim time later (62 ms at --speedup 8), before a loaded machine reads the next heartbeat.
    while time.monotonic() < deadline:
        qgc.conn.mav.set_position_target_global_int_send(0, SYSID, 1, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                         position_only, round(lat * 1e7), round(lon * 1e7), 4.0,
                                                         0, 0, 0, 0, 0, 0, 0, 0)
        sent += 1
        if sent % 25 == 5:
            qgc.conn.mav.set_mode_send(SYSID, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_SAFETY_ARMED,
                                       custom_mode("OFFBOARD"))
        msg = qgc.conn.recv_match(type=["LOCAL_POSITION_NED", "HEARTBEAT"], blocking=True, timeout=0.02)
        if msg is None:
            continue
        if msg.get_type() == "HEARTBEAT":
            if msg.get_srcSystem() == SYSID and reached:
                mode = msg.custom_mode
                break
        elif math.dist((msg.x, msg.y, msg.z), (3.0, 1.0, -4.0)) < 0.1:
            reached = True
    else:
        raise AssertionError("no heartbeat after reaching the setpoint" if reached else "the setpoint was not reached")
    assert mode == custom_mode("OFFBOARD")
