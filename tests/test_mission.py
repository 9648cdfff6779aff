import math

import numpy as np
import pytest
from autopilot_helpers import new_autopilot, run_until

from sitl.contract.geodesy import Home
from sitl.contract.mission_items import (
    ACCEPTED,
    DO_CHANGE_SPEED,
    DO_JUMP,
    INVALID_PARAM1,
    INVALID_PARAM2,
    INVALID_PARAM5_X,
    INVALID_PARAM7,
    NAV_LAND,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    UNSUPPORTED,
    UNSUPPORTED_FRAME,
    MissionItem,
    check_mission,
    item_target,
    validate,
)
from sitl.contract.modes import LandedState, MissionState, Mode

HOME = Home()


def item(seq, command, north=0.0, east=0.0, altitude=2.0, frame=3, p1=0.0, p2=0.0):
    if command in (NAV_WAYPOINT,):
        lat, lon, _ = HOME.to_global(north, east, 0.0)
        x, y = round(lat * 1e7), round(lon * 1e7)
    else:
        x = y = 0
    return MissionItem(seq, frame, command, int(seq == 0), 1, p1, p2, 0.0, math.nan, x, y, altitude)


def test_validation():
    assert validate(item(0, NAV_WAYPOINT, 1.0, 1.0)) == ACCEPTED
    assert validate(item(0, NAV_WAYPOINT, 1.0, 1.0, frame=1)) == UNSUPPORTED_FRAME
    assert validate(item(0, NAV_WAYPOINT, 1.0, 1.0, altitude=math.nan)) == INVALID_PARAM7
    bad = MissionItem(0, 3, NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, 0, 0, 2.0)
    assert validate(bad) == INVALID_PARAM5_X
    assert validate(MissionItem(0, 2, DO_CHANGE_SPEED, 0, 1, 1, 3, -1, 0, 0, 0, 0.0)) == ACCEPTED


def test_item_targets_in_both_altitude_frames():
    wp = item(0, NAV_WAYPOINT, 10.0, -5.0, altitude=3.0)
    n, e, d = item_target(wp, HOME, (0.0, 0.0, 0.0))
    assert (n, e, d) == pytest.approx((10.0, -5.0, -3.0), abs=2e-2)
    amsl = MissionItem(0, 0, NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, wp.x, wp.y, HOME.altitude_amsl_m + 4.0)
    assert item_target(amsl, HOME, (0.0, 0.0, 0.0))[2] == pytest.approx(-4.0)


def square_mission():
    return [item(0, NAV_TAKEOFF, altitude=2.0), item(1, NAV_WAYPOINT, 2.0, 0.0, p2=0.2),
            MissionItem(2, 2, DO_CHANGE_SPEED, 0, 1, 1.0, 1.5, -1.0, 0.0, 0, 0, 0.0),
            item(3, NAV_WAYPOINT, 2.0, 2.0, p1=1.0), item(4, NAV_WAYPOINT, 0.0, 2.0),
            item(5, NAV_LAND)]



def test_mission_from_the_ground_to_landing():
    ap = new_autopilot(4, home=HOME)
    assert not ap.set_mode(Mode.MISSION).accepted  # nothing stored
    ap.set_mission(square_mission())
    assert ap.missions.state is MissionState.NOT_STARTED
    assert ap.arm().accepted
    assert ap.set_mode(Mode.MISSION).accepted and ap.missions.state is MissionState.ACTIVE
    visited, speeds = [], set()
    for _ in range(round(60.0 / ap.vehicle.dt_s)):
        ap.tick()
        speeds.add(ap.cruise_speed_m_s)
        if ap.missions.seq in (1, 3, 4) and ap.missions.seq not in visited:
            visited.append(ap.missions.seq)
        if not ap.armed:
            break
    assert ap.missions.reached == [0, 1, 2, 3, 4, 5]
    assert ap.missions.state is MissionState.COMPLETE and ap.mode is Mode.MISSION
    assert not ap.armed and ap.landed_state is LandedState.ON_GROUND
    assert np.linalg.norm(ap.vehicle.x[[0, 2]] - [0.0, 2.0]) < 0.2
    # The mission's DO_CHANGE_SPEED was flown and ended with it; MPC_XY_CRUISE was never rewritten.
    assert speeds == {2.0, 1.5} and ap.missions.speed_override_m_s is None and ap.params.cruise_speed_m_s == 2.0


def test_mission_pauses_and_resumes():
    ap = new_autopilot(5, home=HOME)
    ap.set_mission(square_mission())
    ap.arm()
    ap.set_mode(Mode.MISSION)
    assert run_until(ap, lambda: ap.missions.seq == 3, 40.0)
    assert ap.set_mode(Mode.HOLD).accepted
    assert ap.missions.state is MissionState.PAUSED
    assert ap.set_mode(Mode.MISSION).accepted
    assert ap.missions.state is MissionState.ACTIVE and ap.missions.seq == 3
    assert run_until(ap, lambda: ap.missions.state is MissionState.COMPLETE, 60.0)


def test_waypoint_mission_started_on_the_ground_climbs_first_and_holds_at_the_end():
    ap = new_autopilot(6, home=HOME)
    ap.set_mission([item(0, NAV_WAYPOINT, 1.0, 1.0, altitude=1.5), item(1, NAV_WAYPOINT, 0.0, 1.0, altitude=1.5)])
    ap.set_mode(Mode.MISSION)
    ap.arm()  # arming in MISSION mode starts it
    assert ap.missions.state is MissionState.ACTIVE
    assert run_until(ap, lambda: ap.missions.state is MissionState.COMPLETE, 40.0)
    for _ in range(250):
        ap.tick()
    assert ap.mode is Mode.MISSION and ap.armed
    assert np.linalg.norm(ap.vehicle.x[[0, 2, 4]] - [0.0, 1.0, -1.5]) < 0.1


def test_clearing_the_mission_while_flying_it_holds():
    ap = new_autopilot(7, home=HOME)
    ap.set_mission(square_mission())
    ap.arm()
    ap.set_mode(Mode.MISSION)
    assert run_until(ap, lambda: ap.missions.seq == 1, 20.0)
    ap.set_mission([])
    assert ap.mode is Mode.HOLD and ap.missions.state is MissionState.NO_MISSION


def test_a_float_mission_item_with_an_infinite_latitude_is_refused_not_raised():
    from pymavlink.dialects.v20 import common as mavlink

    from sitl.contract.mission_items import INVALID_PARAM5_X, item_from_message, validate

    msg = mavlink.MAVLink_mission_item_message(1, 1, 0, 3, 16, 0, 1, 0, 0, 0, 0, float("inf"), 8.5, 2.0, 0)
    assert validate(item_from_message(msg)) == INVALID_PARAM5_X
    msg = mavlink.MAVLink_mission_item_message(1, 1, 0, 3, 16, 0, 1, 0, 0, 0, 0, 47.4, float("nan"), 2.0, 0)
    assert validate(item_from_message(msg)) != 0


def jump(seq, target, repeat):
    return MissionItem(seq, 2, DO_JUMP, 0, 1, float(target), float(repeat), 0.0, 0.0, 0, 0, 0.0)


def test_a_do_jump_mission_flies_its_loop_the_repeat_count_more_times_then_goes_on():
    """QGroundControl's Jump item (MAVProxy's ``wp loop``): the waypoints before the DO_JUMP are flown once
    and then once more for a repeat count of 1, each reached again; then the mission goes on to land."""
    ap = new_autopilot(4, home=HOME)
    ap.set_mission([item(0, NAV_TAKEOFF, altitude=2.0), item(1, NAV_WAYPOINT, 2.0, 0.0),
                    item(2, NAV_WAYPOINT, 2.0, 2.0), jump(3, 1, 1), item(4, NAV_LAND)])
    assert ap.arm().accepted and ap.set_mode(Mode.MISSION).accepted
    assert run_until(ap, lambda: not ap.armed, 90.0)
    assert ap.missions.reached == [0, 1, 2, 1, 2, 3, 4]
    assert np.linalg.norm(ap.vehicle.x[[0, 2]] - [2.0, 2.0]) < 0.2  # landed where the loop ended


def test_mission_checks_refuse_what_the_vehicle_cannot_fly():
    """PX4 refuses an item it cannot parse (MAV_MISSION_UNSUPPORTED) instead of skipping it in flight; a
    DO_JUMP needs a whole target and repeat count, to an item of the mission other than itself."""
    roi = MissionItem(1, 3, 195, 0, 1, 0, 0, 0, 0, 473977420, 85455940, 2.0)  # DO_SET_ROI_LOCATION
    takeoff = item(0, NAV_TAKEOFF)
    assert check_mission([takeoff, roi]) == (UNSUPPORTED, 1)
    assert check_mission([takeoff, jump(1, 0, 2)]) == (ACCEPTED, -1)
    assert check_mission([takeoff, jump(1, 2, 2)]) == (INVALID_PARAM1, 1)  # no item 2
    assert check_mission([takeoff, jump(1, 1, 2)]) == (INVALID_PARAM1, 1)  # itself
    assert validate(jump(1, 0.5, 1)) == INVALID_PARAM1 and validate(jump(1, math.nan, 1)) == INVALID_PARAM1
    assert validate(jump(1, 0, -2)) == INVALID_PARAM2 and validate(jump(1, 0, math.inf)) == INVALID_PARAM2
    assert validate(jump(1, 0, -1)) == ACCEPTED  # for ever


def test_a_zero_radius_fence_circle_is_stored_but_makes_no_zone():
    from sitl.autopilot.geofence import FENCE_CIRCLE_INCLUSION, FENCE_POLYGON_INCLUSION, Geofence, check_fence

    corners = [HOME.to_global(n, e, 0.0)[:2] for n, e in ((-5, -5), (5, -5), (5, 5), (-5, 5))]
    polygon = [MissionItem(i, 5, FENCE_POLYGON_INCLUSION, 0, 0, 4.0, 0, 0, 0, round(la * 1e7), round(lo * 1e7), 0.0, 1)
               for i, (la, lo) in enumerate(corners)]
    placeholder = MissionItem(4, 5, FENCE_CIRCLE_INCLUSION, 0, 0, 0.0, 0, 0, 0, 0, 0, 0.0, 1)
    assert check_fence([*polygon, placeholder]) == (ACCEPTED, -1)
    assert check_fence([*polygon, MissionItem(4, 5, FENCE_CIRCLE_INCLUSION, 0, 0, -1.0, 0, 0, 0, 0, 0, 0.0, 1)])[0] \
        == INVALID_PARAM1
    fence = Geofence([*polygon, placeholder], HOME)
    assert len(fence.zones) == 1 and fence.breach(0.0, 0.0) == "" and fence.breach(10.0, 0.0) == "outside the fence"
