"""The commands a pilot flies with (autopilot side): reposition, orbit, sticks, attitude setpoints,
fence and rally. The MAVLink side of each is in tests/e2e/test_sitl_qgc.py."""

import math

import numpy as np
import pytest
from autopilot_helpers import new_autopilot, run_for, run_until

from sitl.autopilot.geofence import (
    FENCE_CIRCLE_EXCLUSION,
    FENCE_POLYGON_INCLUSION,
    RALLY_POINT,
    Geofence,
    check_fence,
)
from sitl.contract.geodesy import Home
from sitl.contract.layout import PITCH, R_YAW, ROLL, YAW, X, Y, Z
from sitl.contract.mission_items import ACCEPTED, INVALID_PARAM1, MissionItem
from sitl.contract.modes import LandedState, Mode
from sitl.contract.offboard import FRAME_BODY_NED, FRAME_BODY_OFFSET_NED, quaternion_to_euler, to_local_ned


def flying(seed=1, height=2.0):
    ap = new_autopilot(seed)
    ap.arm()
    ap.takeoff(height)
    assert run_until(ap, lambda: ap.mode is Mode.HOLD, 12.0)
    return ap


def truth(ap):
    return ap.vehicle.x[[X, Y, Z]]


def test_reposition_flies_there_and_holds_keeping_unset_fields():
    ap = flying()
    assert ap.reposition(3.0, -2.0, None, None, None).accepted
    assert ap.mode is Mode.HOLD
    run_for(ap, 8.0)
    assert np.allclose(truth(ap), (3.0, -2.0, -2.0), atol=0.05)
    # QGroundControl's "change altitude": lat/lon unset keeps the point held, only the altitude changes.
    assert ap.reposition(None, None, -4.0, 1.5, math.pi / 2).accepted
    run_for(ap, 8.0)
    assert np.allclose(truth(ap), (3.0, -2.0, -4.0), atol=0.05)
    assert ap.vehicle.x[YAW] == pytest.approx(math.pi / 2, abs=0.02)


def test_reposition_refusals():
    ap = new_autopilot(1)
    assert not ap.reposition(1.0, 1.0, -2.0).accepted  # on the ground
    ap = flying()
    here = ap.offboard_setpoint(position=tuple(truth(ap)))
    assert here.accepted and ap.set_mode(Mode.OFFBOARD).accepted
    assert not ap.reposition(1.0, 1.0, -2.0, change_mode=False).accepted  # not in Hold, no CHANGE_MODE
    assert not ap.reposition(None, None, 1.0).accepted  # under the ground
    assert ap.reposition(1.0, 1.0, -2.0, change_mode=True).accepted and ap.mode is Mode.HOLD


def test_orbit_circles_the_centre_at_the_speed_asked_for_then_holds():
    ap = flying(height=3.0)
    assert ap.orbit((0.0, 0.0, -3.0), 2.0, 1.0, 0, 1.0).accepted
    assert ap.mode is Mode.ORBIT
    assert run_until(ap, lambda: ap.modes[Mode.ORBIT].path is not None, 15.0)
    radii, speeds, facing = [], [], []
    for _ in range(round(8.0 / ap.vehicle.dt_s)):
        ap.tick()
        x = ap.vehicle.x
        radii.append(math.hypot(x[0], x[2]))
        speeds.append(math.hypot(x[1], x[3]))
        bearing_to_centre = math.atan2(-x[2], -x[0])
        facing.append(abs((x[YAW] - bearing_to_centre + math.pi) % (2 * math.pi) - math.pi))
    assert max(abs(r - 2.0) for r in radii[-300:]) < 0.1
    assert np.mean(speeds[-300:]) == pytest.approx(1.0, abs=0.05)
    assert max(facing[-300:]) < 0.1  # yaw behaviour 0: front to the centre
    assert run_until(ap, lambda: ap.mode is Mode.HOLD, 20.0)  # one orbit asked for
    assert any("Orbit complete" in m for m in ap.messages)


def test_position_mode_sticks_are_velocities_and_centred_sticks_hold():
    ap = flying()
    assert ap.set_mode(Mode.POSITION).accepted
    start = truth(ap).copy()
    for _ in range(round(3.0 / ap.vehicle.dt_s)):  # full forward stick, yaw 0: north at MPC_VEL_MANUAL
        ap.manual_control(1000, 0, 500, 0)
        ap.tick()
    assert ap.vehicle.x[1] == pytest.approx(ap.params.manual_speed_m_s, abs=0.3)
    for _ in range(round(4.0 / ap.vehicle.dt_s)):  # centred: brake and hold
        ap.manual_control(0, 0, 500, 0)
        ap.tick()
    stopped = truth(ap).copy()
    for _ in range(round(2.0 / ap.vehicle.dt_s)):
        ap.manual_control(0, 0, 500, 0)
        ap.tick()
    assert np.linalg.norm(truth(ap) - stopped) < 0.05
    assert stopped[0] - start[0] > 10.0 and abs(stopped[1] - start[1]) < 0.1
    for _ in range(round(2.0 / ap.vehicle.dt_s)):  # throttle up: climb at MPC_Z_VEL_MAX_UP
        ap.manual_control(0, 0, 1000, 0)
        ap.tick()
    assert -ap.vehicle.x[5] == pytest.approx(ap.params.climb_speed_m_s, abs=0.1)


def test_altitude_mode_tilts_with_the_stick_and_does_not_hold_position():
    ap = flying()
    assert ap.set_mode(Mode.ALTITUDE).accepted
    for _ in range(round(1.5 / ap.vehicle.dt_s)):
        ap.manual_control(0, 1000, 500, 0)  # full right roll
        ap.tick()
    assert ap.vehicle.x[ROLL] == pytest.approx(ap.params.manual_tilt_max_rad, abs=0.03)
    for _ in range(round(1.0 / ap.vehicle.dt_s)):
        ap.manual_control(0, 0, 500, 0)
        ap.tick()
    assert abs(ap.vehicle.x[ROLL]) < 0.02 and ap.vehicle.x[3] > 1.0  # level, still drifting east
    assert -ap.vehicle.x[Z] == pytest.approx(2.0, abs=0.1)  # the throttle stick centred holds altitude


def test_sticks_lost_in_position_mode_trigger_the_rc_loss_failsafe():
    ap = flying()
    ap.set_mode(Mode.POSITION)
    for _ in range(50):
        ap.manual_control(0, 0, 500, 0)
        ap.tick()
    run_for(ap, ap.params.rc_loss_s + 0.1)
    assert ap.mode is Mode.RTL
    assert any("manual control lost" in m for m in ap.messages)


def _override(*pulses):
    """RC_CHANNELS_OVERRIDE as MAVProxy's ``rc`` module sends it: channels 1-8, UINT16_MAX leaves one as it is."""
    from pymavlink.dialects.v20 import common as mavlink

    chans = list(pulses) + [65535] * (8 - len(pulses))
    return mavlink.MAVLink_rc_channels_override_message(1, 1, *chans)


def test_rc_override_flies_position_mode_by_rc_map_and_its_loss_returns():
    """RC_CHANNELS_OVERRIDE is the transmitter: refused under PX4 SITL's default COM_RC_IN_MODE 1 (joystick
    only) and before the sticks are mapped; mapped (MAVProxy's usual 1 roll, 2 pitch, 3 throttle, 4 yaw),
    forward pitch flies north at MPC_VEL_MANUAL; silence for COM_RC_LOSS_T is the manual-control loss."""
    ap = flying()
    assert ap.set_mode(Mode.POSITION).accepted
    refused = ap.rc_override(_override(1500, 2000, 1500, 1500))
    assert not refused.accepted and "COM_RC_IN_MODE 1" in refused.message
    ap.params.rc_in_mode = 0
    assert "RC_MAP_PITCH not set" in ap.rc_override(_override(1500, 2000, 1500, 1500)).message
    ap.params.rc_map_roll, ap.params.rc_map_pitch, ap.params.rc_map_throttle, ap.params.rc_map_yaw = 1, 2, 3, 4
    assert not ap.manual_control(0, 0, 500, 0).accepted  # RC only: the joystick is ignored
    for _ in range(round(3.0 / ap.vehicle.dt_s)):  # pitch channel at 2000 µs: full forward
        assert ap.rc_override(_override(1500, 2000, 1500, 1500)).accepted
        ap.tick()
    assert ap.vehicle.x[1] == pytest.approx(ap.params.manual_speed_m_s, abs=0.3)
    for _ in range(50):  # only the pitch channel changes: the others keep their pulses
        assert ap.rc_override(_override(65535, 1500)).accepted
        ap.tick()
    assert ap.sticks.pitch == 0.0 and ap.sticks.throttle == 0.5
    run_for(ap, ap.params.rc_loss_s + 0.1)
    assert ap.mode is Mode.RTL and any("manual control lost" in m for m in ap.messages)


def test_sticks_out_of_range_are_refused_whole():
    ap = new_autopilot(1)
    for bad in ((2000, 0, 500, 0), (0, math.nan, 500, 0), (0, 0, 500, math.inf)):
        assert not ap.manual_control(*bad).accepted
    assert not ap.sticks.seen


def test_offboard_attitude_setpoint_tilts_the_vehicle_and_it_accelerates_that_way():
    ap = flying()
    hover = ap.vehicle.config.vehicle.mass_kg * 9.81 / ap.vehicle.thrust_max_n
    roll = math.radians(10)
    assert ap.offboard_attitude((roll, 0.0, 0.0), None, hover / math.cos(roll)).accepted
    assert ap.set_mode(Mode.OFFBOARD).accepted
    for _ in range(round(1.5 / ap.vehicle.dt_s)):
        ap.offboard_attitude((roll, 0.0, 0.0), None, hover / math.cos(roll))
        ap.tick()
    assert ap.vehicle.x[ROLL] == pytest.approx(roll, abs=0.02)
    assert ap.vehicle.x[3] > 1.0  # east, as a right roll pushes it
    assert abs(ap.vehicle.x[5]) < 0.3  # the thrust asked for holds the altitude roughly


def test_offboard_body_rate_setpoint_turns_the_heading():
    ap = flying()
    hover = ap.vehicle.config.vehicle.mass_kg * 9.81 / ap.vehicle.thrust_max_n
    ap.offboard_attitude(None, (0.0, 0.0, 0.5), hover)
    assert ap.set_mode(Mode.OFFBOARD).accepted
    for _ in range(round(2.0 / ap.vehicle.dt_s)):
        ap.offboard_attitude(None, (0.0, 0.0, 0.5), hover)
        ap.tick()
    assert ap.vehicle.x[YAW] == pytest.approx(1.0, abs=0.1)
    assert abs(ap.vehicle.x[PITCH]) < 0.05


def test_attitude_setpoints_that_cannot_be_flown_are_refused():
    ap = new_autopilot(1)
    for attitude, rates, thrust in (((0, 0, 0), None, 1.5), ((0, math.nan, 0), None, 0.5),
                                    (None, (0, 0, 20.0), 0.5), (None, None, 0.5), ((0, 0, 0), None, None)):
        assert not ap.offboard_attitude(attitude, rates, thrust).accepted


def test_offboard_yaw_rate_setpoint_turns_while_flying_a_velocity():
    ap = flying()
    ap.offboard_setpoint(velocity=(0.0, 0.0, 0.0), yaw_rate=0.5)
    ap.set_mode(Mode.OFFBOARD)
    for _ in range(round(2.0 / ap.vehicle.dt_s)):
        ap.offboard_setpoint(velocity=(0.0, 0.0, 0.0), yaw_rate=0.5)
        ap.tick()
    assert ap.vehicle.x[YAW] == pytest.approx(1.0, abs=0.1)


def test_body_frames_rotate_by_the_heading():
    here, yaw = (1.0, 2.0, -3.0), math.pi / 2  # facing east
    p, v, a = to_local_ned(FRAME_BODY_NED, (5.0, 5.0, -3.0), (1.0, 0.0, 0.0), None, here, yaw)
    assert p == (5.0, 5.0, -3.0) and np.allclose(v, (0.0, 1.0, 0.0)) and a is None
    p, v, _ = to_local_ned(FRAME_BODY_OFFSET_NED, (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), None, here, yaw)
    assert np.allclose(p, (1.0, 3.0, -3.0)) and np.allclose(v, (-1.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        to_local_ned(3, None, (1.0, 0.0, 0.0), None, here, yaw)
    roll, pitch, heading = quaternion_to_euler((math.cos(0.25), 0.0, 0.0, math.sin(0.25)))
    assert (roll, pitch) == pytest.approx((0.0, 0.0)) and heading == pytest.approx(0.5)
    assert quaternion_to_euler((0.0, 0.0, 0.0, 0.0)) is None


def fence_items(home: Home, corners_m, command=FENCE_POLYGON_INCLUSION):
    items = []
    for seq, (north, east) in enumerate(corners_m):
        lat, lon, _ = home.to_global(north, east, 0.0)
        items.append(MissionItem(seq, 5, command, 0, 1, float(len(corners_m)), 0.0, 0.0, 0.0, round(lat * 1e7),
                                 round(lon * 1e7), 0.0, 1))
    return items


def test_geofence_polygon_and_exclusion_circle():
    home = Home()
    square = fence_items(home, [(-6, -6), (-6, 6), (6, 6), (6, -6)])
    lat, lon, _ = home.to_global(2.0, 2.0, 0.0)
    hole = MissionItem(4, 5, FENCE_CIRCLE_EXCLUSION, 0, 1, 1.0, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7),
                       0.0, 1)
    assert check_fence(square + [hole]) == (ACCEPTED, -1)
    fence = Geofence(square + [hole], home)
    assert fence.breach(0.0, 0.0) == ""
    assert fence.breach(7.0, 0.0) == "outside the fence"
    assert fence.breach(2.2, 2.2) == "inside an exclusion zone"
    assert check_fence(square[:2]) == (INVALID_PARAM1, 0)  # a polygon of 4 with 2 vertices


def test_fence_breach_by_an_offboard_setpoint_returns_the_vehicle():
    ap = flying()
    ap.set_fence(fence_items(ap.home, [(-6, -6), (-6, 6), (6, 6), (6, -6)]))
    target = (16.0, 0.0, -2.0)  # 10 m outside the 6 m square
    ap.offboard_setpoint(position=target)
    ap.set_mode(Mode.OFFBOARD)
    for _ in range(round(10.0 / ap.vehicle.dt_s)):
        if ap.mode is Mode.OFFBOARD:
            ap.offboard_setpoint(position=target)
        ap.tick()
    assert ap.mode in (Mode.RTL, Mode.LAND) or ap.landed_state is LandedState.ON_GROUND
    assert any("Geofence breached (outside the fence)" in m for m in ap.messages)
    assert max(abs(ap.vehicle.x[X]), abs(ap.vehicle.x[Y])) < 8.0


def test_rtl_goes_to_the_nearest_rally_point_when_closer_than_home():
    ap = flying()
    lat, lon, _ = ap.home.to_global(8.0, 0.0, 0.0)
    ap.set_rally([MissionItem(0, 6, RALLY_POINT, 0, 1, 0.0, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), 10.0,
                              2)])
    ap.reposition(6.0, 0.0, -2.0)
    run_for(ap, 6.0)
    assert ap.return_to_launch().message == "Returning to rally point 0"
    assert run_until(ap, lambda: ap.landed_state is LandedState.ON_GROUND, 40.0)
    assert ap.vehicle.x[X] == pytest.approx(8.0, abs=0.1)


def test_a_manual_mode_is_refused_once_its_sticks_are_lost():
    """PX4 refuses Position without its sticks; before any stick it holds, as a SITL without RC does."""
    ap = flying()
    assert ap.set_mode(Mode.POSITION).accepted and ap.set_mode(Mode.HOLD).accepted  # no sticks ever: holds
    ap.manual_control(0, 0, 500, 0)
    run_for(ap, ap.params.rc_loss_s + 0.1)
    outcome = ap.set_mode(Mode.ALTITUDE)
    assert not outcome.accepted and "manual control lost" in outcome.message
    ap.manual_control(0, 0, 500, 0)
    assert ap.set_mode(Mode.ALTITUDE).accepted


def test_the_heading_of_an_attitude_setpoint_is_kept_when_the_setpoints_stop():
    ap = flying()
    hover = ap.vehicle.config.vehicle.mass_kg * 9.81 / ap.vehicle.thrust_max_n
    ap.offboard_attitude((0.0, 0.0, 1.0), None, hover)
    ap.set_mode(Mode.OFFBOARD)
    for _ in range(round(2.0 / ap.vehicle.dt_s)):
        ap.offboard_attitude((0.0, 0.0, 1.0), None, hover)
        ap.tick()
    run_for(ap, 2.0)  # lost: Hold
    assert ap.mode is Mode.HOLD and ap.vehicle.x[YAW] == pytest.approx(1.0, abs=0.05)


def test_follow_mode_keeps_the_distance_behind_a_moving_target_faces_it_and_holds_when_it_is_lost():
    """PX4's Follow Me (4/8) with FLW_TGT_DST 4, FLW_TGT_HT 3, the default angle (180: behind): a target
    walking north at 1 m/s, reported each second as MAVSDK does, is followed 4 m behind at 3 m, the vehicle
    facing it; reports stopping for 2.5 s make it brake and hold, saying so."""
    ap = flying(height=3.0)
    assert not new_autopilot(2).set_mode(Mode.FOLLOW).accepted  # on the ground: refused
    ap.params.follow_distance_m, ap.params.follow_height_m = 4.0, 3.0
    assert ap.set_mode(Mode.FOLLOW).accepted and ap.mode is Mode.FOLLOW
    for k in range(30):
        ap.follow_target_report(np.array([1.0 * k, 5.0, 0.0]), (1.0, 0.0, 0.0))
        run_for(ap, 1.0)
    x = ap.vehicle.x
    assert (x[X], x[Y], -x[Z]) == pytest.approx((30.0 - 4.0, 5.0, 3.0), abs=0.3)  # the target is at 30 now
    assert abs(x[YAW]) < 0.05 and x[1] == pytest.approx(1.0, abs=0.1)  # facing north, at its speed
    run_for(ap, 5.0)
    assert "Follow target lost, holding" in ap.messages and ap.mode is Mode.FOLLOW
    assert math.hypot(ap.vehicle.x[1], ap.vehicle.x[3]) < 0.05


def test_follow_target_reports_without_a_velocity_are_differenced_and_filtered():
    """A FOLLOW_TARGET without the velocity bit (QGroundControl's Follow Me sends positions): the velocity is
    estimated from successive reports, the estimate moving 1 - FLW_TGT_RS of the way at each."""
    ap = flying()
    ap.params.follow_responsiveness = 0.5
    assert ap.set_mode(Mode.FOLLOW).accepted
    follow = ap.modes[Mode.FOLLOW]
    for k in range(20):
        ap.follow_target_report(np.array([0.0, 2.0 * k, 0.0]))
        run_for(ap, 1.0)
    assert follow.target.velocity_ned == pytest.approx((0.0, 2.0, 0.0), abs=0.01)
    assert follow.course_rad == pytest.approx(math.pi / 2)


def test_a_roi_points_the_heading_at_it_in_hold_while_the_vehicle_moves_and_none_keeps_the_heading():
    """DO_SET_ROI_LOCATION as QGroundControl's "ROI" sends it, in Hold: the vehicle turns onto the ROI at
    MPC_MAN_Y_MAX at most and keeps pointing at it while a reposition carries it north; DO_SET_ROI_NONE
    keeps the heading it has."""
    ap = flying()
    assert ap.set_roi(np.array([0.0, -10.0, 0.0])).accepted
    run_for(ap, 0.5)
    assert ap.reference()[R_YAW] == pytest.approx(-math.pi / 4, abs=0.05)  # half way at 90 deg/s
    run_for(ap, 1.5)
    assert ap.vehicle.x[YAW] == pytest.approx(-math.pi / 2, abs=0.03)
    assert ap.reposition(8.0, 0.0, None, 1.0, None, True).accepted
    run_for(ap, 20.0)
    x = ap.vehicle.x
    assert x[X] == pytest.approx(8.0, abs=0.1)
    assert x[YAW] == pytest.approx(math.atan2(-10.0 - x[Y], 0.0 - x[X]), abs=0.03)  # still at the ROI
    held = x[YAW]
    assert ap.set_roi(None).accepted
    assert ap.reposition(0.0, 0.0, None, 1.0, None, True).accepted
    run_for(ap, 20.0)
    assert ap.vehicle.x[YAW] == pytest.approx(held, abs=0.03)
