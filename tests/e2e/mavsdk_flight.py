"""MAVSDK-Python 4.x programs flying the vehicle, one scenario each (the later ones follow MAVSDK-Python's
example programs: goto.py and do_orbit.py, offboard_velocity_body.py, offboard_attitude.py, the
attitude-rate sender, geofence.py with a breach, manual_control.py, and the telemetry rate setters).

Run by test_sitl_mavsdk.py in a subprocess with a timeout (MAVSDK's blocking calls live in executor
threads; a hung one must not hang the test run). Prints one PASS or FAIL line and exits hard.
"""

import asyncio
import json
import math
import os
import sys
import tempfile
import threading
import time

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError, ActionResult, OrbitYawBehavior
from mavsdk.asyncio.plugins.calibration import CalibrationAsync, CalibrationResult
from mavsdk.asyncio.plugins.component_metadata import ComponentMetadataAsync, MetadataType
from mavsdk.asyncio.plugins.failure import FailureAsync, FailureError, FailureResult, FailureType, FailureUnit
from mavsdk.asyncio.plugins.follow_me import Config as FollowConfig
from mavsdk.asyncio.plugins.follow_me import FollowMeAsync
from mavsdk.asyncio.plugins.follow_me import TargetLocation as FollowTarget
from mavsdk.asyncio.plugins.ftp import FilesystemEntry, FtpAsync, FtpError, FtpResult
from mavsdk.asyncio.plugins.geofence import Circle, FenceType, GeofenceAsync, GeofenceData, Point, Polygon
from mavsdk.asyncio.plugins.info import InfoAsync
from mavsdk.asyncio.plugins.log_files import LogFilesAsync, LogFilesError, LogFilesResult
from mavsdk.asyncio.plugins.manual_control import ManualControlAsync
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.offboard import (
    Attitude,
    AttitudeRate,
    OffboardAsync,
    PositionNedYaw,
    VelocityBodyYawspeed,
)
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.shell import Device as ShellDevice
from mavsdk.asyncio.plugins.shell import ShellAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

HOME_LAT, HOME_LON = 47.397742, 8.545594


async def until(probe, what: str, timeout_s: float):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if await probe():
            return
        await asyncio.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


async def connect(url: str):
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mavsdk.add_any_connection(url)
    system = await mavsdk.first_autopilot(30.0)
    assert system is not None, "no autopilot discovered"
    telemetry = TelemetryAsync(system)

    async def healthy():
        h = await telemetry.health()
        return h.is_global_position_ok and h.is_home_position_ok and h.is_armable and h.is_local_position_ok
    await until(healthy, "health ok", 30)
    return mavsdk, system, telemetry


async def land_and_disarm(action, telemetry) -> None:
    await action.land()

    async def down_and_disarmed():
        return not await telemetry.in_air() and not await telemetry.armed()
    await until(down_and_disarmed, "landed and disarmed", 60)


async def takeoff_land(url: str) -> None:
    _, system, telemetry = await connect(url)
    action = ActionAsync(system)
    await action.set_takeoff_altitude(2.0)
    assert abs(await action.get_takeoff_altitude() - 2.0) < 1e-6
    await action.arm()
    await until(telemetry.armed, "armed", 10)
    await action.takeoff()

    async def at_altitude():
        return abs((await telemetry.position()).relative_altitude_m - 2.0) < 0.15
    await until(telemetry.in_air, "in air", 30)
    await until(at_altitude, "2 m altitude", 30)
    async def first_flight_information():  # MAVSDK 4.1 asks for FLIGHT_INFORMATION until it has one
        async for flight in InfoAsync(system).subscribe_flight_information():
            return flight
    flight = await asyncio.wait_for(first_flight_information(), 10)
    assert flight.flight_uid == 1 and flight.duration_since_arming_ms > flight.duration_since_takeoff_ms > 0, \
        vars(flight)
    await land_and_disarm(action, telemetry)


def waypoint(north: float, east: float) -> MissionItem:
    lat = HOME_LAT + north / 111319.49
    lon = HOME_LON + east / (111319.49 * 0.6764)
    return MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=2.0, speed_m_s=1.5,
                       is_fly_through=False, acceptance_radius_m=0.3, loiter_time_s=0.0,
                       camera_action=MissionItem.CameraAction.NONE, vehicle_action=MissionItem.VehicleAction.NONE)


async def mission(url: str) -> None:
    _, system, telemetry = await connect(url)
    action, missions = ActionAsync(system), MissionAsync(system)
    plan = MissionPlan([waypoint(2, 0), waypoint(2, 2), waypoint(0, 2), waypoint(0, 0)])
    await missions.upload_mission(plan)
    downloaded = await missions.download_mission()
    assert len(downloaded.mission_items) == 4
    await action.arm()
    await missions.start_mission()
    await until(missions.is_mission_finished, "mission finished", 90)
    progress = await missions.mission_progress()
    assert progress.current == progress.total == 4, (progress.current, progress.total)
    await land_and_disarm(action, telemetry)


async def offboard_square(url: str) -> None:
    _, system, telemetry = await connect(url)
    action, offboard = ActionAsync(system), OffboardAsync(system)
    await action.set_takeoff_altitude(2.0)
    await action.arm()
    await action.takeoff()

    async def hovering():
        return abs((await telemetry.position()).relative_altitude_m - 2.0) < 0.15
    await until(hovering, "hover at 2 m", 30)
    here = await telemetry.position_velocity_ned()
    await offboard.set_position_ned(PositionNedYaw(here.position.north_m, here.position.east_m, -2.0, 0.0))
    await offboard.start()

    await until(lambda: _mode_is(telemetry, FlightMode.OFFBOARD), "OFFBOARD reported", 3)
    for north, east in ((1.5, 0.0), (1.5, 1.5), (0.0, 1.5), (0.0, 0.0)):
        await offboard.set_position_ned(PositionNedYaw(north, east, -2.0, 0.0))

        async def at_corner(n=north, e=east):
            p = (await telemetry.position_velocity_ned()).position
            return abs(p.north_m - n) < 0.15 and abs(p.east_m - e) < 0.15 and abs(p.down_m + 2.0) < 0.15
        await until(at_corner, f"corner {north}, {east}", 20)
        assert await telemetry.flight_mode() == FlightMode.OFFBOARD
    await offboard.stop()

    await until(lambda: _mode_is(telemetry, FlightMode.HOLD), "HOLD after offboard stop", 5)
    await land_and_disarm(action, telemetry)


async def arm_disarm(url: str) -> None:
    """MAVSDK's plain disarm (COMMAND_LONG ARM_DISARM, param2 NaN), three times: the vehicle answers each
    and is still there to arm again."""
    mavsdk, system, telemetry = await connect(url)  # held: the plugins die with it
    action = ActionAsync(system)
    for _attempt in range(3):
        await action.arm()
        await until(telemetry.armed, "armed", 10)
        await action.disarm()

        async def disarmed():
            return not await telemetry.armed()
        await until(disarmed, "disarmed", 10)


def north_east(north: float, east: float) -> tuple[float, float]:
    return HOME_LAT + math.degrees(north / 6378137.0), HOME_LON + math.degrees(
        east / (6378137.0 * math.cos(math.radians(HOME_LAT))))


async def take_off(action, telemetry, altitude_m: float = 2.5) -> None:
    await action.set_takeoff_altitude(altitude_m)
    await action.arm()
    await action.takeoff()

    async def there():
        return abs((await telemetry.position()).relative_altitude_m - altitude_m) < 0.15
    await until(there, f"{altitude_m} m", 30)


async def near(telemetry, north: float, east: float, down: float, tolerance_m: float = 0.2) -> bool:
    p = (await telemetry.position_velocity_ned()).position
    return math.dist((p.north_m, p.east_m, p.down_m), (north, east, down)) < tolerance_m


async def goto_orbit(url: str) -> None:
    """goto.py then do_orbit.py: goto_location (DO_REPOSITION, via Hold), then do_orbit, then RTL."""
    _, system, telemetry = await connect(url)
    action = ActionAsync(system)
    home = await telemetry.home()
    await take_off(action, telemetry, 3.0)
    lat, lon = north_east(5.0, -3.0)
    await action.goto_location(lat, lon, home.absolute_altitude_m + 4.0, 90.0)
    await until(lambda: near(telemetry, 5.0, -3.0, -4.0), "the go-to point", 30)
    heading = (await telemetry.heading()).heading_deg
    assert abs(heading - 90.0) < 3.0, heading
    assert await telemetry.flight_mode() == FlightMode.HOLD
    centre_lat, centre_lon = north_east(5.0, 0.0)
    await action.do_orbit(3.0, 1.5, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, centre_lat, centre_lon,
                          home.absolute_altitude_m + 4.0)

    async def circling():
        p = await telemetry.position_velocity_ned()
        radius = math.hypot(p.position.north_m - 5.0, p.position.east_m)
        speed = math.hypot(p.velocity.north_m_s, p.velocity.east_m_s)
        return abs(radius - 3.0) < 0.15 and abs(speed - 1.5) < 0.15
    await until(circling, "orbiting at 3 m, 1.5 m/s", 40)
    await action.return_to_launch()
    await until(lambda: near(telemetry, 0.0, 0.0, 0.0, 0.3), "home", 60)


async def offboard_velocity_body(url: str) -> None:
    """offboard_velocity_body.py, its durations shortened: armed on the ground, offboard, climb while
    turning clockwise, turn back, fly a circle forward and one sideways, stop."""
    _, system, telemetry = await connect(url)
    action, offboard = ActionAsync(system), OffboardAsync(system)
    await action.arm()
    await offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
    await offboard.start()
    start_heading = (await telemetry.heading()).heading_deg
    await offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, -1.0, 60.0))
    await asyncio.sleep(1.5)
    turned = ((await telemetry.heading()).heading_deg - start_heading) % 360
    assert 30.0 < turned < 300.0, turned  # clockwise, at 60 deg/s of sim time
    assert (await telemetry.position()).relative_altitude_m > 1.0
    await offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, -60.0))
    await asyncio.sleep(1.5)
    await offboard.set_velocity_body(VelocityBodyYawspeed(2.0, 0.0, 0.0, 30.0))
    await asyncio.sleep(1.0)
    v = (await telemetry.position_velocity_ned()).velocity
    assert abs(math.hypot(v.north_m_s, v.east_m_s) - 2.0) < 0.3, v  # forward at 2 m/s, whatever the heading
    await offboard.set_velocity_body(VelocityBodyYawspeed(0.0, -2.0, 0.0, 30.0))
    await asyncio.sleep(1.0)
    await offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
    await asyncio.sleep(1.0)
    assert await telemetry.flight_mode() == FlightMode.OFFBOARD
    await leave_offboard(offboard, action, telemetry)


async def _mode_is(telemetry, mode) -> bool:
    return await telemetry.flight_mode() == mode


async def _turned_past(turned, degrees: float) -> bool:
    return degrees < await turned() < 180.0


async def leave_offboard(offboard, action, telemetry) -> None:
    """offboard.stop() (the vehicle holds), then land and disarm."""
    await offboard.stop()
    await until(lambda: _mode_is(telemetry, FlightMode.HOLD), "HOLD after offboard stop", 5)
    await land_and_disarm(action, telemetry)


async def hovering_for_attitude(url: str):
    """Connected, hovering at 3 m, with the vehicle's hover thrust (MPC_THR_HOVER) read for the setpoints.
    The Mavsdk instance is returned too: the caller must hold it, its plugins die with it."""
    mavsdk, system, telemetry = await connect(url)
    action, offboard = ActionAsync(system), OffboardAsync(system)
    hover = await ParamAsync(system).get_param_float("MPC_THR_HOVER")
    await take_off(action, telemetry, 3.0)
    return mavsdk, telemetry, action, offboard, hover


async def offboard_attitude(url: str) -> None:
    """offboard_attitude.py with this vehicle's hover thrust (MPC_THR_HOVER, 0.36: the example's 60 % is
    1.7 times its weight): roll 20 deg one way, then the other, then level, then stop."""
    _, telemetry, action, offboard, hover = await hovering_for_attitude(url)
    await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, hover))
    await offboard.start()
    for roll in (20.0, -20.0):
        await offboard.set_attitude(Attitude(roll, 0.0, 0.0, hover / math.cos(math.radians(roll))))
        await asyncio.sleep(0.5)
        measured = (await telemetry.attitude_euler()).roll_deg
        assert abs(measured - roll) < 3.0, (roll, measured)
    await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, hover))
    await asyncio.sleep(0.5)
    assert abs((await telemetry.attitude_euler()).roll_deg) < 3.0
    assert await telemetry.flight_mode() == FlightMode.OFFBOARD
    await leave_offboard(offboard, action, telemetry)


async def offboard_attitude_rate(url: str) -> None:
    """The attitude-rate sender: body rates with the hover thrust; a yaw rate turns the heading."""
    _, telemetry, action, offboard, hover = await hovering_for_attitude(url)
    await offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 0.0, hover))
    await offboard.start()
    start = (await telemetry.heading()).heading_deg

    async def turned() -> float:
        return ((await telemetry.heading()).heading_deg - start) % 360
    await offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 45.0, hover))
    await until(lambda: _turned_past(turned, 40.0), "the heading turning clockwise", 10)
    await offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 0.0, hover))
    await asyncio.sleep(0.5)
    stopped = await turned()
    await asyncio.sleep(0.5)
    assert 40.0 < stopped < 180.0 and abs(await turned() - stopped) < 2.0, stopped  # a zero rate holds it
    assert await telemetry.flight_mode() == FlightMode.OFFBOARD
    await leave_offboard(offboard, action, telemetry)


async def geofence_breach(url: str) -> None:
    """geofence.py (an inclusion polygon about home, here about 11 m square) plus an exclusion circle,
    then a go-to beyond the fence: the geofence failsafe returns the vehicle."""
    _, system, telemetry = await connect(url)
    action, fence = ActionAsync(system), GeofenceAsync(system)
    corners = [north_east(n, e) for n, e in ((-5.5, -5.5), (5.5, -5.5), (5.5, 5.5), (-5.5, 5.5))]
    polygon = Polygon([Point(lat, lon) for lat, lon in corners], FenceType.INCLUSION)
    hole_lat, hole_lon = north_east(-3.0, -3.0)
    await fence.upload_geofence(GeofenceData([polygon], [Circle(Point(hole_lat, hole_lon), 1.0,
                                                                FenceType.EXCLUSION)]))
    downloaded = await fence.download_geofence()
    assert len(downloaded.polygons) == 1 and len(downloaded.circles) == 1
    home = await telemetry.home()
    await take_off(action, telemetry, 2.0)
    lat, lon = north_east(15.0, 0.0)
    await action.goto_location(lat, lon, home.absolute_altitude_m + 2.0, 0.0)
    await until(lambda: _mode_is(telemetry, FlightMode.RETURN_TO_LAUNCH), "RTL from the fence failsafe", 20)
    p = (await telemetry.position_velocity_ned()).position
    assert p.north_m < 8.0, p
    await until(lambda: near(telemetry, 0.0, 0.0, 0.0, 0.3), "home", 60)


async def manual_control(url: str) -> None:
    """manual_control.py: sticks before arming, take off, start_position_control, then inputs (here a
    fixed list, not random ones: forward, right, climb, centred) at 10 Hz."""
    _, system, telemetry = await connect(url)
    action, manual = ActionAsync(system), ManualControlAsync(system)
    await manual.set_manual_control_input(0.0, 0.0, 0.5, 0.0)
    await take_off(action, telemetry, 2.5)
    await manual.set_manual_control_input(0.0, 0.0, 0.5, 0.0)
    await manual.start_position_control()
    await until(lambda: _mode_is(telemetry, FlightMode.POSCTL), "POSCTL reported", 3)
    start = (await telemetry.position_velocity_ned()).position
    for x, y, z, r in [(0.5, 0.0, 0.5, 0.0)] * 20 + [(0.0, 0.5, 0.5, 0.0)] * 20 + [(0.0, 0.0, 1.0, 0.0)] * 10 \
            + [(0.0, 0.0, 0.5, 0.0)] * 20:
        await manual.set_manual_control_input(x, y, z, r)
        await asyncio.sleep(0.1)
    end = (await telemetry.position_velocity_ned()).position
    assert end.north_m - start.north_m > 1.0 and end.east_m - start.east_m > 1.0 and end.down_m < start.down_m - 0.3, (
        start, end)
    assert await telemetry.flight_mode() == FlightMode.POSCTL, await telemetry.flight_mode()
    # The program ends; its sticks stop: the RC-loss failsafe brings the vehicle home.
    await until(lambda: _mode_is(telemetry, FlightMode.RETURN_TO_LAUNCH), "RTL after the sticks stop", 10)


async def telemetry_rates(url: str) -> None:
    """The telemetry rate setters, and the values they bring (at rest on the ground)."""
    _, system, telemetry = await connect(url)
    await telemetry.set_rate_imu(20.0)
    await telemetry.set_rate_scaled_imu(10.0)
    await telemetry.set_rate_raw_imu(10.0)
    await telemetry.set_rate_ground_truth(10.0)
    await telemetry.set_rate_altitude(10.0)
    for setter in (telemetry.set_rate_position, telemetry.set_rate_attitude_euler, telemetry.set_rate_odometry,
                   telemetry.set_rate_home, telemetry.set_rate_landed_state, telemetry.set_rate_gps_info,
                   telemetry.set_rate_attitude_quaternion, telemetry.set_rate_actuator_output_status,
                   telemetry.set_rate_position_velocity_ned, telemetry.set_rate_fixedwing_metrics):
        await setter(10.0)
    await asyncio.sleep(1.0)
    imu = await telemetry.imu()
    assert abs(imu.acceleration_frd.down_m_s2 + 9.81) < 0.05, imu
    assert abs(imu.magnetic_field_frd.down_gauss - 0.43) < 0.05, imu
    scaled, raw = await telemetry.scaled_imu(), await telemetry.raw_imu()
    assert abs(scaled.acceleration_frd.down_m_s2 + 9.81) < 0.05, scaled
    # RAW_IMU has no units of its own; MAVSDK passes the numbers through. The vehicle sends milli-g and
    # milligauss in it, as ArduPilot does (with the sensors' noise: they run on the ground too).
    assert abs(raw.acceleration_frd.down_m_s2 + 1000) <= 5 and abs(raw.magnetic_field_frd.down_gauss - 430) <= 10, raw
    truth = await telemetry.ground_truth()
    assert abs(truth.latitude_deg - HOME_LAT) < 1e-6 and abs(truth.absolute_altitude_m - 488.0) < 0.01, truth
    altitude = await telemetry.altitude()
    assert abs(altitude.altitude_amsl_m - 488.0) < 0.05, altitude
    await telemetry.set_rate_battery(2.0)
    await asyncio.sleep(0.5)
    battery = await telemetry.battery()  # BATTERY_STATUS: a full 3S pack at rest
    assert 12.5 < battery.voltage_v < 12.7 and battery.remaining_percent > 99.0, battery
    version = await InfoAsync(system).get_version()
    assert version.flight_sw_major == 1, version
    origin = await telemetry.get_gps_global_origin()  # REQUEST_MESSAGE for GPS_GLOBAL_ORIGIN
    assert abs(origin.latitude_deg - HOME_LAT) < 1e-6 and abs(origin.altitude_m - 488.0) < 0.01, origin


def qgc_plan() -> str:
    """A QGroundControl .plan as its Plan view saves one: takeoff, two waypoints, RTL; an inclusion polygon
    and an exclusion circle; one rally point, nearer the last waypoint than home."""
    def item(seq, command, north, east, alt, params=(0, 0, 0, None)):
        lat, lon = north_east(north, east)
        return {"type": "SimpleItem", "autoContinue": True, "command": command, "doJumpId": seq + 1, "frame": 3,
                "params": [*params, lat, lon, alt], "Altitude": alt, "AltitudeMode": 1, "AMSLAltAboveTerrain": None}
    corners = [list(north_east(n, e)) for n, e in ((-8, -8), (8, -8), (8, 8), (-8, 8))]
    return json.dumps({
        "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
        "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 2, "hoverSpeed": 2,
                    "plannedHomePosition": [HOME_LAT, HOME_LON, 488],
                    "items": [item(0, 22, 0, 0, 2.5), item(1, 16, 4, 0, 2.5, (0, 0.3, 0, None)),
                              item(2, 16, 4, 4, 2.5, (0, 0.3, 0, None)),
                              {"type": "SimpleItem", "autoContinue": True, "command": 20, "doJumpId": 4, "frame": 2,
                               "params": [0, 0, 0, 0, 0, 0, 0]}]},
        "geoFence": {"version": 2, "polygons": [{"inclusion": True, "polygon": corners, "version": 1}],
                     "circles": [{"circle": {"center": list(north_east(-4, -4)), "radius": 1.0}, "inclusion": False,
                                  "version": 1}]},
        "rallyPoints": {"version": 2, "points": [[*north_east(5, 5), 10.0]]},
    })


async def mission_import(url: str) -> None:
    """mission_import.py with a plan that has a fence and a rally point too: import, upload all three,
    fly it; the mission's RTL lands at the rally point, which is nearer than home."""
    _, system, telemetry = await connect(url)
    action, raw = ActionAsync(system), MissionRawAsync(system)
    with tempfile.NamedTemporaryFile("w", suffix=".plan", delete=False) as plan_file:
        plan_file.write(qgc_plan())
    imported = await raw.import_qgroundcontrol_mission(plan_file.name)
    os.unlink(plan_file.name)
    assert len(imported.mission_items) == 4 and len(imported.geofence_items) == 5 and len(imported.rally_items) == 1
    await raw.upload_mission(imported.mission_items)
    await raw.upload_geofence(imported.geofence_items)
    await raw.upload_rally_points(imported.rally_items)
    assert len(await raw.download_rallypoints()) == 1 and len(await raw.download_geofence()) == 5
    await action.arm()
    await raw.start_mission()
    await until(lambda: near(telemetry, 5.0, 5.0, 0.0, 0.4), "landed at the rally point", 90)


async def failure_gps(url: str) -> None:
    """The failure plugin as PX4 SITL's users call it: with SYS_FAILURE_EN 0 the injection is refused (MAVSDK
    reports DISABLED if it has read the parameter, else the vehicle's DENIED, which MAVSDK 4.1 gives); set
    to 1, a GPS failure injected in flight turns SYS_STATUS's GPS health off (MAVSDK's global position is
    no longer ok) and the vehicle lands; type OK clears it."""
    _, system, telemetry = await connect(url)
    action, failure, param = ActionAsync(system), FailureAsync(system), ParamAsync(system)
    try:
        await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
        raise AssertionError("injected with SYS_FAILURE_EN 0")
    except FailureError as exc:
        assert exc.result in (FailureResult.DISABLED, FailureResult.DENIED), exc
    await param.set_param_int("SYS_FAILURE_EN", 1)
    await take_off(action, telemetry)
    await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)

    async def gps_unhealthy():
        return not (await telemetry.health()).is_global_position_ok
    await until(gps_unhealthy, "GPS unhealthy in the health report", 10)
    await until(lambda: _mode_is(telemetry, FlightMode.LAND), "the failsafe's Land", 10)
    await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OK, 0)

    async def gps_healthy():
        return (await telemetry.health()).is_global_position_ok
    await until(gps_healthy, "GPS healthy again", 15)


async def failure_gps_ground(url: str) -> None:
    """A GPS failed before take-off (PX4's health and arming checks run on the ground): MAVSDK's health report
    loses the global position, ``action.arm()`` is refused, and after type OK the same call arms."""
    _, system, telemetry = await connect(url)
    action, failure, param = ActionAsync(system), FailureAsync(system), ParamAsync(system)
    await param.set_param_int("SYS_FAILURE_EN", 1)

    async def injected() -> bool:  # the plugin checks SYS_FAILURE_EN itself, from its own parameter cache
        try:
            await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
            return True
        except FailureError as exc:
            if exc.result is not FailureResult.DISABLED:
                raise
            return False
    await until(injected, "the failure plugin to see SYS_FAILURE_EN 1", 10)

    async def gps_ok() -> bool:
        return (await telemetry.health()).is_global_position_ok
    await until(lambda: _not(gps_ok), "GPS unhealthy on the ground", 10)
    try:
        await action.arm()
        raise AssertionError("armed with the GPS failed")
    except ActionError as exc:
        assert exc.result is ActionResult.COMMAND_DENIED, exc
    await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OK, 0)
    await until(gps_ok, "GPS healthy again", 15)
    await action.arm()
    await action.disarm()


async def _not(probe) -> bool:
    return not await probe()


def _rc_sender(api_port: int, stop: threading.Event) -> None:
    """RC_CHANNELS_OVERRIDE at 20 Hz as MAVProxy's ``rc`` module sends it (MAVSDK has no plugin for it)."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{api_port}", source_system=246, source_component=190)
    while not stop.wait(0.05):
        conn.mav.rc_channels_override_send(0, 0, 1500, 1500, 1000, 1500, 65535, 65535, 65535, 65535)
    conn.close()


async def rc_status(url: str) -> None:
    """MAVSDK's ``telemetry.rc_status()``: with RC input taken (COM_RC_IN_MODE 0, the sticks on channels 1-4)
    and a transmitter's RC_CHANNELS_OVERRIDE arriving, the RC is available at full signal; when it stops,
    it is no longer available."""
    _, system, telemetry = await connect(url)
    param = ParamAsync(system)
    for name, value in (("COM_RC_IN_MODE", 0), ("RC_MAP_ROLL", 1), ("RC_MAP_PITCH", 2), ("RC_MAP_THROTTLE", 3),
                        ("RC_MAP_YAW", 4)):
        await param.set_param_int(name, value)
    stop = threading.Event()
    sender = threading.Thread(target=_rc_sender, args=(int(url.rsplit(":", 1)[1]) + 40, stop), daemon=True)
    sender.start()

    async def available() -> bool:
        rc = await telemetry.rc_status()
        return rc.is_available and rc.signal_strength_percent == 100
    await until(available, "the RC available at full signal", 15)
    stop.set()
    sender.join()

    async def lost() -> bool:
        return not (await telemetry.rc_status()).is_available
    await until(lost, "the RC no longer available", 15)


async def terminate(url: str) -> None:
    """``action.terminate()`` in the air: accepted, the motors stop (disarmed) and the vehicle comes down;
    arming is refused afterwards (PX4's termination is latched until a reboot)."""
    _, system, telemetry = await connect(url)
    action = ActionAsync(system)
    await take_off(action, telemetry, 2.5)
    await action.terminate()
    await until(lambda: _not(telemetry.armed), "disarmed by the termination", 5)
    await until(lambda: _not(telemetry.in_air), "down", 15)
    try:
        await action.arm()
        raise AssertionError("armed after a flight termination")
    except ActionError as exc:
        assert exc.result is ActionResult.COMMAND_DENIED, exc


async def follow_me(url: str) -> None:
    """follow_me.py: set_config (FLW_TGT_*), take off, start (Follow mode, PX4's 4/8), then a target running
    north at 2 m/s reported with set_target_location twice a second (the vehicle runs in real time: MAVSDK
    also repeats the last report once a second of wall time); the vehicle keeps the distance behind it at
    the height, and stop() returns it to Hold."""
    _, system, telemetry = await connect(url)
    action, follow = ActionAsync(system), FollowMeAsync(system)
    config = FollowConfig(follow_height_m=8.0, follow_distance_m=4.0, responsiveness=0.1,
                          altitude_mode=FollowConfig.FollowAltitudeMode.CONSTANT, max_tangential_vel_m_s=3.0,
                          follow_angle_deg=180.0)
    await follow.set_config(config)
    await take_off(action, telemetry, 3.0)
    await follow.start()
    await until(lambda: _mode_is(telemetry, FlightMode.FOLLOW_ME), "Follow mode", 10)
    home = await telemetry.home()
    started = time.monotonic()
    north = 0.0
    while time.monotonic() - started < 25:
        north = 2.0 * (time.monotonic() - started)
        lat, lon = north_east(north, 3.0)
        await follow.set_target_location(FollowTarget(lat, lon, home.absolute_altitude_m, 2.0, 0.0, 0.0))
        await asyncio.sleep(0.5)
        p = (await telemetry.position_velocity_ned()).position
        if north > 20.0 and abs(p.north_m - (north - 4.0)) < 2.0 and abs(p.east_m - 3.0) < 1.0 \
                and abs(-p.down_m - 8.0) < 0.5:
            break
    else:
        raise AssertionError(f"not 4 m behind the target at 8 m: {p} with the target {north:.1f} m north")
    await follow.stop()
    await until(lambda: _mode_is(telemetry, FlightMode.HOLD), "Hold after stop()", 10)


async def log_files(url: str) -> None:
    """MAVSDK-Python's log_files example (list, then download the newest) after a flight, then erase_all:
    the file lands where $BICOPTER_LOG_DOWNLOAD says, for the test to compare with the vehicle's own."""
    mavsdk, system, telemetry = await connect(url)  # held: MAVSDK destroys the plugins with it
    action, logs = ActionAsync(system), LogFilesAsync(system)
    await take_off(action, telemetry, 2.0)
    await land_and_disarm(action, telemetry)
    entries = []
    for _attempt in range(20):  # the log is written when the vehicle disarms, off its loop
        try:
            entries = await logs.get_entries()
            break
        except LogFilesError as exc:  # NO_LOGFILES until it is on disk
            assert exc.result == LogFilesResult.NO_LOGFILES, exc
        await asyncio.sleep(0.5)
    assert len(entries) == 1 and entries[0].id == 0 and entries[0].size_bytes > 10_000, entries
    target = os.environ["BICOPTER_LOG_DOWNLOAD"]
    results = [result async for result, _progress in logs.download_log_file(entries[0], target)]
    assert results[-1] == LogFilesResult.SUCCESS, results
    await logs.erase_all_log_files()
    del mavsdk


async def ftp(url: str) -> None:
    """MAVSDK-Python's ftp examples against the vehicle's storage: list /, download a flight log by reads and
    by a burst, upload a file, compare it by CRC, rename, remove, make and remove a directory, and be refused
    outside the root. $BICOPTER_FTP_WORK is the local folder; $BICOPTER_FTP_LOG the log's path under /log."""
    mavsdk, system, _ = await connect(url)  # held: MAVSDK destroys the plugins with it
    files, work = FtpAsync(system), os.environ["BICOPTER_FTP_WORK"]
    root = await files.list_directory("/")
    directories = {e.name for e in root.entries if e.entry_type == FilesystemEntry.EntryType.DIRECTORY}
    assert {"etc", "log"} <= directories, [vars(e) for e in root.entries]
    remote_log = "/log/" + os.environ["BICOPTER_FTP_LOG"]
    for use_burst, folder in ((False, "reads"), (True, "burst")):
        os.makedirs(os.path.join(work, folder), exist_ok=True)  # MAVSDK's burst download does not make it
        results = [r async for r, _progress in files.download(remote_log, os.path.join(work, folder), use_burst)]
        assert results[-1] == FtpResult.SUCCESS, results[-3:]
    local = os.path.join(work, "upload.bin")
    with open(local, "wb") as f:
        f.write(os.urandom(5000))
    await files.create_directory("/uploads")
    results = [r async for r, _progress in files.upload(local, "/uploads")]
    assert results[-1] == FtpResult.SUCCESS, results[-3:]
    assert await files.are_files_identical(local, "/uploads/upload.bin")
    await files.rename("/uploads/upload.bin", "/uploads/kept.bin")
    listed = await files.list_directory("/uploads")
    assert [(e.name, e.size_bytes) for e in listed.entries] == [("kept.bin", 5000)], [vars(e) for e in listed.entries]
    await files.remove_file("/uploads/kept.bin")
    await files.remove_directory("/uploads")
    try:
        await files.remove_file("/../outside.txt")
        raise AssertionError("a path out of the root was not refused")
    except FtpError as exc:
        assert exc.result == FtpResult.FILE_PROTECTED, exc
    del mavsdk


async def component_metadata(url: str) -> None:
    """MAVSDK's component_metadata plugin: COMPONENT_METADATA, the general file and the parameters' over FTP,
    parsed; every parameter of the vehicle is documented with its unit."""
    mavsdk, system, _ = await connect(url)  # held: MAVSDK destroys the plugins with it
    metadata = ComponentMetadataAsync(system)
    await metadata.request_autopilot_component()
    async for update in metadata.subscribe_metadata_available():
        if update.type == MetadataType.PARAMETER:
            documented = json.loads(update.json_metadata)["parameters"]
            break
    names = {p["name"]: p for p in documented}
    assert names["MPC_XY_CRUISE"]["units"] == "m/s" and names["SDLOG_MODE"]["type"] == "Int32", names["SDLOG_MODE"]
    params = await ParamAsync(system).get_all_params()
    assert {p.name for p in params.float_params} | {p.name for p in params.int_params} == set(names)
    del mavsdk


async def shell(url: str) -> None:
    """MAVSDK-Python's shell example: commands typed into the vehicle's console, its answers read back; the
    shell arms, takes off and lands the vehicle as PX4's commander does."""
    mavsdk, system, telemetry = await connect(url)  # held: MAVSDK destroys the plugins with it
    console = ShellAsync(system)
    received: list[str] = []

    async def read():
        async for chunk in console.subscribe_receive():
            received.append(chunk.data)
    reader = asyncio.ensure_future(read())

    async def answered(text: str, timeout_s: float = 10.0) -> str:
        async def seen():
            return text in "".join(received)
        await until(seen, f"{text!r} from the shell", timeout_s)
        return "".join(received)

    # MAVSDK registers the receive subscription on its own thread: an answer that arrives before it is
    # lost. An idempotent first command is repeated until the console's answers are seen (at most 10 s).
    deadline = time.monotonic() + 10.0
    while True:
        await console.send("ver all", ShellDevice.SHELL)
        try:
            out = await answered("Python", 2.0)
            break
        except AssertionError:
            if time.monotonic() > deadline:
                raise
    assert "bicopter-sitl" in out
    await console.send("param set MIS_TAKEOFF_ALT 2.0", ShellDevice.SHELL)
    await answered("MIS_TAKEOFF_ALT: 2.0000")
    await console.send("commander arm", ShellDevice.SHELL)
    await until(telemetry.armed, "armed by the shell", 10)
    await console.send("commander takeoff", ShellDevice.SHELL)
    await until(telemetry.in_air, "in the air", 30)
    await console.send("listener vehicle_local_position -n 2", ShellDevice.SHELL)
    out = await answered("ref_lat", 10)
    await until(lambda: _async_true("".join(received).count("TOPIC: vehicle_local_position") >= 2), "2 samples", 10)
    assert "xy_valid: 1" in out
    await console.send("commander land", ShellDevice.SHELL)

    async def down():
        return not await telemetry.in_air() and not await telemetry.armed()
    await until(down, "landed and disarmed", 60)
    reader.cancel()
    del mavsdk


async def _async_true(value: bool) -> bool:
    return value


async def calibration(url: str) -> None:
    """MAVSDK-Python's calibration example: gyro, accelerometer (its side instructions), magnetometer and level
    horizon, each followed from its progress to SUCCESS; the offsets land in the CAL_* parameters."""
    mavsdk, system, _ = await connect(url)  # held: MAVSDK destroys the plugins with it
    cal, params = CalibrationAsync(system), ParamAsync(system)
    for run in (cal.calibrate_gyro, cal.calibrate_accelerometer, cal.calibrate_magnetometer,
                cal.calibrate_level_horizon):
        progress, texts, results = [], [], []
        async for result, data in run():
            results.append(result)
            if data.has_progress:
                progress.append(data.progress)
            if data.has_status_text:
                texts.append(data.status_text)
        assert results[-1] == CalibrationResult.SUCCESS and progress and progress == sorted(progress), \
            (run.__name__, results[-3:], progress[-3:])
        if run == cal.calibrate_accelerometer:
            assert any("down" in t for t in texts), texts
    scale = await params.get_param_float("CAL_ACC0_ZSCALE")
    assert abs(scale - 1.0) < 0.01 and await params.get_param_float("CAL_GYRO0_XOFF") != 0.0
    del mavsdk


SCENARIOS = {"arm_disarm": arm_disarm, "takeoff_land": takeoff_land, "mission": mission,
             "offboard_square": offboard_square, "goto_orbit": goto_orbit,
             "offboard_velocity_body": offboard_velocity_body, "offboard_attitude": offboard_attitude,
             "offboard_attitude_rate": offboard_attitude_rate, "geofence_breach": geofence_breach,
             "manual_control": manual_control, "telemetry_rates": telemetry_rates, "mission_import": mission_import,
             "failure_gps": failure_gps, "failure_gps_ground": failure_gps_ground, "rc_status": rc_status,
             "terminate": terminate, "follow_me": follow_me, "log_files": log_files,
             "ftp": ftp, "component_metadata": component_metadata, "shell": shell,
             "calibration": calibration}


def main() -> None:
    try:
        asyncio.run(asyncio.wait_for(SCENARIOS[sys.argv[2]](sys.argv[1]), timeout=150))
    except BaseException as exc:  # noqa: BLE001 - report any failure as one line
        print(f"FAIL {type(exc).__name__}: {exc}", flush=True)
        os._exit(1)
    print("PASS", flush=True)
    os._exit(0)


if __name__ == "__main__":
    main()
