"""MAVSDK-Python 4.x programs flying the vehicle: ``takeoff_land`` and ``mission`` scenarios.

Run by test_sitl_mavsdk.py in a subprocess with a timeout (MAVSDK's blocking calls live in executor
threads; a hung one must not hang the test run). Prints one PASS or FAIL line and exits hard.
"""

import asyncio
import os
import sys
import time

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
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

    async def in_offboard():
        return await telemetry.flight_mode() == FlightMode.OFFBOARD
    await until(in_offboard, "OFFBOARD reported", 3)
    for north, east in ((1.5, 0.0), (1.5, 1.5), (0.0, 1.5), (0.0, 0.0)):
        await offboard.set_position_ned(PositionNedYaw(north, east, -2.0, 0.0))

        async def at_corner(n=north, e=east):
            p = (await telemetry.position_velocity_ned()).position
            return abs(p.north_m - n) < 0.15 and abs(p.east_m - e) < 0.15 and abs(p.down_m + 2.0) < 0.15
        await until(at_corner, f"corner {north}, {east}", 20)
        assert await telemetry.flight_mode() == FlightMode.OFFBOARD
    await offboard.stop()

    async def holding():
        return await telemetry.flight_mode() == FlightMode.HOLD
    await until(holding, "HOLD after offboard stop", 5)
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


SCENARIOS = {"arm_disarm": arm_disarm, "takeoff_land": takeoff_land, "mission": mission,
             "offboard_square": offboard_square}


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
