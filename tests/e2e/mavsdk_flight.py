"""A MAVSDK-Python 4.x program flying the vehicle: connect, health, arm, takeoff, land, auto-disarm.

Run by test_sitl_mavsdk.py in a subprocess with a timeout (MAVSDK's blocking calls live in executor
threads; a hung one must not hang the test run). Prints one PASS or FAIL line and exits hard.
"""

import asyncio
import os
import sys
import time

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync


async def until(probe, what: str, timeout_s: float):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if await probe():
            return
        await asyncio.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


async def fly(url: str) -> None:
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mavsdk.add_any_connection(url)
    system = await mavsdk.first_autopilot(30.0)
    assert system is not None, "no autopilot discovered"
    telemetry, action = TelemetryAsync(system), ActionAsync(system)

    async def healthy():
        h = await telemetry.health()
        return h.is_global_position_ok and h.is_home_position_ok and h.is_armable and h.is_local_position_ok
    await until(healthy, "health ok", 30)
    await action.set_takeoff_altitude(2.0)
    assert abs(await action.get_takeoff_altitude() - 2.0) < 1e-6
    await action.arm()
    await until(telemetry.armed, "armed", 10)
    await action.takeoff()

    async def at_altitude():
        return abs((await telemetry.position()).relative_altitude_m - 2.0) < 0.15
    await until(telemetry.in_air, "in air", 30)
    await until(at_altitude, "2 m altitude", 30)
    await action.land()

    async def down_and_disarmed():
        return not await telemetry.in_air() and not await telemetry.armed()
    await until(down_and_disarmed, "landed and disarmed", 60)


def main() -> None:
    try:
        asyncio.run(asyncio.wait_for(fly(sys.argv[1]), timeout=150))
    except BaseException as exc:  # noqa: BLE001 - report any failure as one line
        print(f"FAIL {type(exc).__name__}: {exc}", flush=True)
        os._exit(1)
    print("PASS", flush=True)
    os._exit(0)


if __name__ == "__main__":
    main()
