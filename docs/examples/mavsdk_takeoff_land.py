"""Arm, take off, land with MAVSDK-Python 4.x (listening where the vehicle's API link sends, as for PX4 SITL).

    python docs/examples/mavsdk_takeoff_land.py [udpin://0.0.0.0:14540]
"""

import asyncio
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync

URL = sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540"


async def main():
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mavsdk.add_any_connection(URL)
    action = ActionAsync(await mavsdk.first_autopilot(30.0))
    await action.arm()
    await action.takeoff()
    await asyncio.sleep(10)
    await action.land()
    print("landing")


asyncio.run(main())
