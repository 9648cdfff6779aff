"""The vehicle's MAVLink parts without a socket: streams from a telemetry snapshot, the command table,
the stream scheduler."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from autopilot_helpers import new_autopilot, run_for
from pymavlink.dialects.v20 import common as mavlink

from sitl.autopilot.telemetry import snapshot
from sitl.contract.geodesy import Home
from sitl.contract.layout import VX, X, Y, Z
from sitl.contract.mission_items import MissionItem
from sitl.contract.modes import Mode
from sitl.link import streams
from sitl.link.scheduler import StreamScheduler
from sitl.link.server import VehicleServer
from sitl.link.streams import BUILDERS, DEFAULT_RATES_HZ


class RecordingLink:
    """What a UdpLink does for the server's parts, keeping what was sent instead of sending it."""

    def __init__(self):
        self.sent = []
        self.encoder = SimpleNamespace(signing=SimpleNamespace(sign_outgoing=False))

    def send(self, msg, to=None):
        self.sent.append((msg, to))

    def of_type(self, kind):
        return [msg for msg, _ in self.sent if msg.get_type() == kind]


@pytest.fixture(scope="module")
def flying():
    ap = new_autopilot(seed=4)
    ap.arm()
    ap.takeoff(3.0)
    run_for(ap, 5.0)
    return ap


def test_every_stream_is_a_function_of_the_snapshot_and_the_home(flying):
    home = Home()
    t = snapshot(flying)
    encoder = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    for name, build in BUILDERS.items():
        msg = build(t, home)
        if msg is None:  # nothing to say in this mode: only the orbit's status, outside Orbit
            assert name == "ORBIT_EXECUTION_STATUS" and flying.mode is not Mode.ORBIT
            continue
        msg.pack(encoder)  # every field in range
    local = BUILDERS["LOCAL_POSITION_NED"](t, home)
    est = flying.vehicle.estimate
    assert (local.x, local.vx) == pytest.approx((est[X], est[VX]), abs=1e-6)
    sim = BUILDERS["SIM_STATE"](t, home)
    truth_lat, truth_lon, _ = home.to_global(flying.vehicle.x[X], flying.vehicle.x[Y], flying.vehicle.x[Z])
    assert (sim.lat, sim.lon) == pytest.approx((truth_lat, truth_lon), abs=1e-9)
    assert BUILDERS["HEARTBEAT"](t, home).base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    # The snapshot is of one instant: the vehicle flying on does not change what it reports.
    before = BUILDERS["LOCAL_POSITION_NED"](t, home).to_dict()
    run_for(flying, 0.5)
    assert BUILDERS["LOCAL_POSITION_NED"](t, home).to_dict() == before
    assert set(BUILDERS) | {"MISSION_CURRENT"} == set(DEFAULT_RATES_HZ)


def test_the_estimates_messages_carry_the_instant_of_the_sensors_they_come_from(flying):
    """In flight the estimate is the filter's at the start of the last tick, a control period before the truth
    the vehicle has reached: LOCAL_POSITION_NED, ATTITUDE and GLOBAL_POSITION_INT say so, ODOMETRY (the truth)
    and the target carry the instant reached."""
    home, t = Home(), snapshot(flying)
    dt = flying.vehicle.dt_s
    assert t.estimate_t_s == pytest.approx(t.t_s - dt)
    for name in ("LOCAL_POSITION_NED", "ATTITUDE", "ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT"):
        assert BUILDERS[name](t, home).time_boot_ms == round((t.t_s - dt) * 1000), name
    assert BUILDERS["ODOMETRY"](t, home).time_usec == round(t.t_s * 1e6)
    assert BUILDERS["POSITION_TARGET_LOCAL_NED"](t, home).time_boot_ms == round(t.t_s * 1000)
    idle = new_autopilot(seed=5)  # motors off the estimate is the state itself, of the instant reached
    run_for(idle, 0.2)
    assert snapshot(idle).estimate_t_s == pytest.approx(idle.t_s)


def test_the_imu_and_barometer_messages_of_one_instant_share_one_sensor_reading(flying, monkeypatch):
    home, names = Home(), ("HIGHRES_IMU", "SCALED_IMU", "RAW_IMU", "SCALED_PRESSURE")
    alone = {name: BUILDERS[name](snapshot(flying), home).to_dict() for name in names}
    calls = []
    model = streams._imu_model
    monkeypatch.setattr(streams, "_imu_model", lambda *a: calls.append(a) or model(*a))
    t = snapshot(flying)
    assert {name: BUILDERS[name](t, home).to_dict() for name in names} == alone
    assert len(calls) == 1


def command(cmd, *params):
    p = list(params) + [0.0] * (7 - len(params))
    msg = mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p)
    msg._header = SimpleNamespace(srcSystem=245, srcComponent=190)
    return msg


def test_the_command_table_answers_each_command_once_and_an_unknown_one_unsupported():
    ap = new_autopilot(seed=5)
    link = RecordingLink()
    server = VehicleServer(ap, [link], sysid=1, home=Home())
    sender = ("127.0.0.1", 1)
    server.receiver.dispatch(command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1), link, sender)
    server.receiver.dispatch(command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4, 7), link, sender)  # no such AUTO sub mode
    server.receiver.dispatch(command(31999), link, sender)
    server.receiver.dispatch(command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, math.nan), link, sender)  # no arm, no disarm
    acks = [(a.command, a.result) for a in link.of_type("COMMAND_ACK")]
    assert acks == [(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_ACCEPTED),
                    (mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_RESULT_DENIED),
                    (31999, mavlink.MAV_RESULT_UNSUPPORTED),
                    (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_DENIED)]
    assert all(to == sender for msg, to in link.sent if msg.get_type() == "COMMAND_ACK")
    assert ap.armed and server.counters.commands == 4 and server.counters.unsupported_commands == 1
    assert any("Mode change denied" in s.text for s in link.of_type("STATUSTEXT"))
    assert link.of_type("HEARTBEAT")  # the arming went out at once


def test_the_origin_and_home_requests_are_answered_to_the_requester():
    """MAVSDK's ``telemetry.get_gps_global_origin()`` (REQUEST_MESSAGE 49) and the legacy GET_HOME_POSITION
    (410) of older MAVSDK and DroneKit: ACCEPTED, then the message; PX4 answers both."""
    ap = new_autopilot(seed=9)
    link = RecordingLink()
    home = Home(latitude_deg=47.5, longitude_deg=8.25, altitude_amsl_m=500.0)
    server = VehicleServer(ap, [link], sysid=1, home=home)
    sender = ("127.0.0.1", 1)
    server.receiver.dispatch(command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN),
                             link, sender)
    server.receiver.dispatch(command(mavlink.MAV_CMD_GET_HOME_POSITION), link, sender)
    assert [a.result for a in link.of_type("COMMAND_ACK")] == [mavlink.MAV_RESULT_ACCEPTED] * 2
    [(origin, to)] = [(m, to) for m, to in link.sent if m.get_type() == "GPS_GLOBAL_ORIGIN"]
    assert (origin.latitude, origin.longitude, origin.altitude, to) == (475_000_000, 82_500_000, 500_000, sender)
    [(position, to)] = [(m, to) for m, to in link.sent if m.get_type() == "HOME_POSITION"]
    assert (position.latitude, position.longitude, to) == (475_000_000, 82_500_000, sender)


def test_flight_information_tells_the_flight_on_the_vehicles_clock():
    """FLIGHT_INFORMATION as MAVSDK's ``info.get_flight_information()`` asks for it (REQUEST_MESSAGE, and the
    older MAV_CMD_REQUEST_FLIGHT_INFORMATION): times since boot, as MAVLink defines its misnamed fields; the
    flight counter rises at each arming, which clears the takeoff and landing of the flight before."""
    ap = new_autopilot(seed=9)
    link = RecordingLink()
    server = VehicleServer(ap, [link], sysid=1, home=Home())
    sender = ("127.0.0.1", 1)
    server.receiver.dispatch(command(mavlink.MAV_CMD_REQUEST_FLIGHT_INFORMATION), link, sender)
    [before] = link.of_type("FLIGHT_INFORMATION")
    assert (before.arming_time_utc, before.takeoff_time_utc, before.flight_uuid, before.landing_time) == (0, 0, 0, 0)
    run_for(ap, 1.0)
    assert ap.arm().accepted and ap.takeoff(2.0).accepted
    run_for(ap, 6.0)
    assert ap.land().accepted
    run_for(ap, 10.0)
    server.receiver.dispatch(command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_FLIGHT_INFORMATION),
                             link, sender)
    first = link.of_type("FLIGHT_INFORMATION")[-1]
    assert first.arming_time_utc == 1_000_000 and 1_000_000 < first.takeoff_time_utc < 4_000_000
    assert first.flight_uuid == 1 and first.takeoff_time_utc / 1000 < first.landing_time <= first.time_boot_ms
    assert ap.arm().accepted
    server.receiver.dispatch(command(mavlink.MAV_CMD_REQUEST_FLIGHT_INFORMATION), link, sender)
    second = link.of_type("FLIGHT_INFORMATION")[-1]
    assert second.flight_uuid == 2 and (second.takeoff_time_utc, second.landing_time) == (0, 0)
    assert second.arming_time_utc == round(ap.t_s * 1e6)


def test_a_handler_that_raises_is_answered_failed_and_counted(monkeypatch):
    ap = new_autopilot(seed=6)
    link = RecordingLink()
    server = VehicleServer(ap, [link], sysid=1, home=Home())

    def broken(request):
        raise RuntimeError("planted")

    monkeypatch.setitem(server.commands.table, mavlink.MAV_CMD_NAV_LAND, broken)
    server.receiver.dispatch(command(mavlink.MAV_CMD_NAV_LAND), link, ("127.0.0.1", 1))
    assert [a.result for a in link.of_type("COMMAND_ACK")] == [mavlink.MAV_RESULT_FAILED]
    assert server.faults.total == 1


def test_a_timesync_request_is_answered_with_the_vehicles_clock_and_a_reply_is_not():
    """What MAVROS's ``sys_time`` plugin and MAVSDK's ``timesync.cpp`` send: TIMESYNC with ``tc1`` 0 and their
    own clock in ``ts1``; PX4 (``mavlink_timesync.cpp``) answers ``tc1`` = its boot time [ns], ``ts1`` echoed."""
    ap = new_autopilot(seed=7)
    run_for(ap, 1.5)
    link = RecordingLink()
    server = VehicleServer(ap, [link], sysid=1, home=Home())
    sender = ("127.0.0.1", 1)
    request = mavlink.MAVLink_timesync_message(0, 1_700_000_000_123_456_789)
    request._header = SimpleNamespace(srcSystem=1, srcComponent=240)
    server.receiver.dispatch(request, link, sender)
    [(reply, to)] = [(m, to) for m, to in link.sent if m.get_type() == "TIMESYNC"]
    assert (reply.tc1, reply.ts1, to) == (round(ap.t_s * 1e9), 1_700_000_000_123_456_789, sender)
    assert reply.tc1 == 1_500_000_000
    server.receiver.dispatch(mavlink.MAVLink_timesync_message(5, 6), link, sender)  # someone's reply: not ours
    assert len(link.of_type("TIMESYNC")) == 1


def test_mission_set_current_moves_the_current_item_and_refuses_one_outside_the_mission():
    """pymavlink's ``waypoint_set_current_send`` (MAVProxy's ``wp set``): MISSION_SET_CURRENT, which PX4's
    ``mavlink_mission.cpp`` takes as DO_SET_MISSION_CURRENT and answers with MISSION_CURRENT, or with a
    critical STATUSTEXT for an item outside the mission."""
    ap = new_autopilot(seed=8)
    home = Home()
    lat, lon, _ = home.to_global(3.0, 0.0, 0.0)
    ap.set_mission([MissionItem(seq, 3, 16, int(seq == 0), 1, 0.0, 0.0, 0.0, math.nan, round(lat * 1e7),
                                round(lon * 1e7), 2.0 + seq) for seq in range(3)])
    link = RecordingLink()
    server = VehicleServer(ap, [link], sysid=1, home=home)
    set_current = mavlink.MAVLink_mission_set_current_message(1, 1, 2)
    set_current._header = SimpleNamespace(srcSystem=245, srcComponent=190)
    server.receiver.dispatch(set_current, link, ("127.0.0.1", 1))
    assert ap.missions.seq == 2 and [m.seq for m in link.of_type("MISSION_CURRENT")] == [2]
    server.receiver.dispatch(mavlink.MAVLink_mission_set_current_message(1, 1, 3), link, ("127.0.0.1", 1))
    server.flush_messages()
    assert ap.missions.seq == 2 and len(link.of_type("MISSION_CURRENT")) == 1
    [text] = [s for s in link.of_type("STATUSTEXT") if "set current" in s.text]
    assert text.severity == mavlink.MAV_SEVERITY_CRITICAL and "no item 3" in text.text


def test_the_scheduler_gives_each_stream_at_its_rate_in_the_tables_order():
    scheduler = StreamScheduler()
    counts = dict.fromkeys(DEFAULT_RATES_HZ, 0)
    order = list(DEFAULT_RATES_HZ)
    for k in range(1000):  # 10 s at 100 Hz
        names = scheduler.take_due(k * 0.01)
        assert names == sorted(names, key=order.index)
        for name in names:
            counts[name] += 1
    assert counts == {name: round(10 * rate) for name, rate in DEFAULT_RATES_HZ.items()}
    assert scheduler.set_interval(mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, 1e4, 10.0)  # 100 Hz from now
    assert scheduler.take_due(10.0) == ["HEARTBEAT", "SYS_STATUS", "GPS_RAW_INT", "GLOBAL_POSITION_INT",
                                        "LOCAL_POSITION_NED", "ATTITUDE", "ATTITUDE_QUATERNION",
                                        "EXTENDED_SYS_STATE", "HOME_POSITION", "VFR_HUD", "SYSTEM_TIME",
                                        "POSITION_TARGET_LOCAL_NED", "SIM_STATE", "MISSION_CURRENT", "ODOMETRY",
                                        "ACTUATOR_OUTPUT_STATUS", "HIGHRES_IMU", "WIND_COV", "BATTERY_STATUS",
                                        "RC_CHANNELS", "SERVO_OUTPUT_RAW", "ATTITUDE_TARGET",
                                        "NAV_CONTROLLER_OUTPUT", "ORBIT_EXECUTION_STATUS", "ESTIMATOR_STATUS",
                                        "VIBRATION"]
    assert scheduler.take_due(10.01) == ["HIGHRES_IMU"]
    assert not scheduler.set_interval(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 1e4, 10.0)  # on request only
    assert not scheduler.set_interval(mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, math.nan, 10.0)


def test_an_upload_waits_for_a_slow_sender_and_gives_up_on_a_gone_one():
    """The vehicle re-asks at the measured round trip, but cancels only after its retries and the
    protocol's timeout of silence (PX4's 5 s): a ground station busy for a few seconds is waited for."""
    from sitl.link.mission_protocol import MAX_TRIES, PROTOCOL_TIMEOUT_S, MissionService

    clock = [0.0]
    link = RecordingLink()
    service = MissionService(new_autopilot(seed=7), lambda msg: None, now=lambda: clock[0])
    service.retry.timeout_s = service.retry.minimum_s  # as after a fast round trip: MAX_TRIES in half a second
    count = mavlink.MAVLink_mission_count_message(1, 1, 2, 0)
    count._header = SimpleNamespace(srcSystem=245, srcComponent=190)
    service.handle(count, link, ("127.0.0.1", 1))
    for _ in range(4 * MAX_TRIES):  # far more re-asks than MAX_TRIES, within the timeout
        clock[0] += 0.5 * PROTOCOL_TIMEOUT_S / (4 * MAX_TRIES)
        service.service()
    assert service.upload_in_progress and not link.of_type("MISSION_ACK")
    item = mavlink.MAVLink_mission_item_int_message(1, 1, 0, 6, 16, 0, 1, 0, 0.5, 0, 0, 473977420, 85455940, 2.0, 0)
    item._header = count._header
    service.handle(item, link, ("127.0.0.1", 1))  # the slow sender answers: the transfer goes on
    assert service.upload_in_progress and link.of_type("MISSION_REQUEST_INT")[-1].seq == 1
    while service.upload_in_progress and clock[0] < 60:
        clock[0] += 0.05
        service.service()
    assert [a.type for a in link.of_type("MISSION_ACK")] == [mavlink.MAV_MISSION_OPERATION_CANCELLED]
    cancel_due_s = 0.5 * PROTOCOL_TIMEOUT_S + PROTOCOL_TIMEOUT_S  # the timeout after the item's arrival
    assert cancel_due_s <= clock[0] < cancel_due_s + 0.5


def test_flight_termination_stops_the_motors_in_the_air_and_stays_until_a_reboot():
    """MAVSDK's ``action.terminate()`` (DO_FLIGHTTERMINATION, param1 1) in flight: ACCEPTED, the motors stop at
    once and the vehicle falls, the heartbeat says FLIGHT_TERMINATION, and arming is refused after it."""
    ap = new_autopilot(seed=3)
    link = RecordingLink()
    server = VehicleServer(ap, [link], sysid=1, home=Home())
    sender = ("127.0.0.1", 1)
    assert ap.arm().accepted and ap.takeoff(3.0).accepted
    run_for(ap, 8.0)
    height = -ap.vehicle.x[Z]
    assert height > 2.5
    server.receiver.dispatch(command(mavlink.MAV_CMD_DO_FLIGHTTERMINATION, 0.0), link, sender)  # nothing to undo
    server.receiver.dispatch(command(mavlink.MAV_CMD_DO_FLIGHTTERMINATION, 1.0), link, sender)
    assert [a.result for a in link.of_type("COMMAND_ACK")] == [mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_ACCEPTED]
    assert not ap.armed and "Flight termination active" in ap.messages
    run_for(ap, 0.5)
    assert -ap.vehicle.x[Z] < height - 0.5  # falling
    assert streams.heartbeat(snapshot(ap), Home()).system_status == mavlink.MAV_STATE_FLIGHT_TERMINATION
    refused = ap.arm()
    assert not refused.accepted and "flight terminated" in refused.message


def test_preflight_storage_resets_every_parameter_to_its_default_only_while_disarmed():
    """QGroundControl's "Reset all to firmware's defaults" (PREFLIGHT_STORAGE param1 2): the changed parameters
    return to their defaults and are announced; refused armed; reload and save (0, 1) are accepted."""
    ap = new_autopilot(seed=3)
    link = RecordingLink()
    server = VehicleServer(ap, [link], sysid=1, home=Home())
    sender = ("127.0.0.1", 1)
    table = server.params.table
    table.set("MPC_XY_CRUISE", 3.5)
    table.set("SIM_WIND_SPD", 4.0)
    for action in (0, 1, 5):
        server.receiver.dispatch(command(mavlink.MAV_CMD_PREFLIGHT_STORAGE, action), link, sender)
    assert [a.result for a in link.of_type("COMMAND_ACK")] == [mavlink.MAV_RESULT_ACCEPTED] * 2 + [
        mavlink.MAV_RESULT_UNSUPPORTED]
    assert table.value("MPC_XY_CRUISE") == 3.5
    assert ap.arm().accepted
    server.receiver.dispatch(command(mavlink.MAV_CMD_PREFLIGHT_STORAGE, 2), link, sender)
    assert link.of_type("COMMAND_ACK")[-1].result == mavlink.MAV_RESULT_DENIED and table.value("SIM_WIND_SPD") == 4.0
    assert ap.disarm().accepted
    server.receiver.dispatch(command(mavlink.MAV_CMD_PREFLIGHT_STORAGE, 2), link, sender)
    assert link.of_type("COMMAND_ACK")[-1].result == mavlink.MAV_RESULT_ACCEPTED
    assert table.value("MPC_XY_CRUISE") == 2.0 and table.value("SIM_WIND_SPD") == 0.0
    assert ap.params.cruise_speed_m_s == 2.0 and ap.vehicle.config.wind.speed_m_s == 0.0
    assert {p.param_id for p in link.of_type("PARAM_VALUE")} == {"MPC_XY_CRUISE", "SIM_WIND_SPD"}


def test_the_setpoint_streams_say_what_the_loop_is_asked_for():
    """QGroundControl's and MAVSDK's views of the controller: ATTITUDE_TARGET and NAV_CONTROLLER_OUTPUT carry
    the reference the loop flies, SERVO_OUTPUT_RAW the actuators as PWM, ORBIT_EXECUTION_STATUS the circle,
    only while orbiting (a REQUEST_MESSAGE for it outside Orbit is TEMPORARILY_REJECTED)."""
    ap = new_autopilot(seed=4)
    home = Home()
    link = RecordingLink()
    server = VehicleServer(ap, [link], sysid=1, home=home)
    servo = streams.servo_output_raw(snapshot(ap), home)
    assert (servo.servo1_raw, servo.servo2_raw, servo.servo3_raw, servo.servo4_raw) == (1000, 1000, 1500, 1500)
    assert ap.arm().accepted and ap.takeoff(3.0).accepted
    run_for(ap, 8.0)
    t = snapshot(ap)
    target = streams.attitude_target(t, home)
    hover = ap.vehicle.mass_kg * ap.vehicle.config.vehicle.gravity_m_s2 / ap.vehicle.thrust_max_n
    assert target.thrust == pytest.approx(hover, rel=0.1) and target.q[0] == pytest.approx(1.0, abs=0.01)
    servo = streams.servo_output_raw(t, home)
    assert 1200 < servo.servo1_raw < 2000 and abs(servo.servo1_raw - servo.servo2_raw) < 50
    nav = streams.nav_controller_output(t, home)
    assert nav.wp_dist == 0 and abs(nav.alt_error) < 0.2
    server.receiver.dispatch(command(mavlink.MAV_CMD_REQUEST_MESSAGE,
                                     mavlink.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS), link, ("127.0.0.1", 1))
    assert link.of_type("COMMAND_ACK")[-1].result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert ap.orbit(np.array([5.0, 0.0, -3.0]), 2.0, 1.0, 0, 0.0).accepted
    run_for(ap, 1.0)
    orbit = streams.orbit_execution_status(snapshot(ap), home)
    lat, lon, _ = home.to_global(5.0, 0.0, -3.0)
    assert (orbit.x, orbit.y, orbit.radius) == (round(lat * 1e7), round(lon * 1e7), pytest.approx(2.0))
    nav = streams.nav_controller_output(snapshot(ap), home)
    assert nav.wp_dist <= 5


def test_the_gripper_releases_and_holds_the_payload_by_do_gripper_and_actuator_1():
    """DO_GRIPPER (param2 0 release, 1 grab) and DO_SET_ACTUATOR's actuator 1 drive the payload's gripper, as
    BIC_PAYLOAD does; an actuator with nothing connected, or a value out of [-1, 1], is refused."""
    ap = new_autopilot(seed=2)
    link = RecordingLink()
    server = VehicleServer(ap, [link], sysid=1, home=Home())
    sender = ("127.0.0.1", 1)
    server.params.table.set("BIC_PAYLOAD", 1)
    assert ap.vehicle.payload.attached
    server.receiver.dispatch(command(mavlink.MAV_CMD_DO_GRIPPER, 1, mavlink.GRIPPER_ACTION_RELEASE), link, sender)
    assert not ap.vehicle.payload.attached and "Payload released" in ap.messages
    server.receiver.dispatch(command(mavlink.MAV_CMD_DO_SET_ACTUATOR, -1.0, *[math.nan] * 5, 0), link, sender)
    assert ap.vehicle.payload.attached and server.params.table.value("BIC_PAYLOAD") == 1
    server.receiver.dispatch(command(mavlink.MAV_CMD_DO_SET_ACTUATOR, math.nan, 0.5, *[math.nan] * 4, 0), link,
                             sender)
    server.receiver.dispatch(command(mavlink.MAV_CMD_DO_SET_ACTUATOR, 2.0, *[math.nan] * 5, 0), link, sender)
    server.receiver.dispatch(command(mavlink.MAV_CMD_DO_GRIPPER, 3, 0), link, sender)
    assert [a.result for a in link.of_type("COMMAND_ACK")] == [mavlink.MAV_RESULT_ACCEPTED] * 2 + [
        mavlink.MAV_RESULT_DENIED] * 3
    assert ap.vehicle.payload.attached
