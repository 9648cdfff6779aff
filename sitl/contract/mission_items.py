"""Mission items as MAVLink stores them, their validation, and what each one asks the vehicle to do.

Items are kept exactly as uploaded (MISSION_ITEM_INT fields, NaN kept), so that a download returns them
bit for bit; :func:`item_target` turns a positional item into a local NED target using home.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.contract.geodesy import Home
from sitl.contract.parameters import maximum

NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH = 16, 17, 19, 20
NAV_LAND, NAV_TAKEOFF, DO_CHANGE_SPEED = 21, 22, 178
POSITIONAL = {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF}
FRAME_GLOBAL, FRAME_MISSION, FRAME_GLOBAL_RELATIVE_ALT = 0, 2, 3
FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT = 5, 6
GLOBAL_FRAMES = {FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT}
RELATIVE_FRAMES = {FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT}
CAPACITY = 1000
MAX_SPEED_M_S = maximum("MPC_XY_CRUISE")
"""Largest DO_CHANGE_SPEED the vehicle takes (the range of MPC_XY_CRUISE)."""

# MAV_MISSION_RESULT values.
ACCEPTED, ERROR, UNSUPPORTED_FRAME, UNSUPPORTED, NO_SPACE = 0, 1, 2, 3, 4
INVALID_PARAM1, INVALID_PARAM2 = 6, 7
INVALID_PARAM5_X, INVALID_PARAM6_Y, INVALID_PARAM7, INVALID_SEQUENCE, OPERATION_CANCELLED = 10, 11, 12, 13, 15


@dataclass(frozen=True)
class MissionItem:
    """One item, as MISSION_ITEM_INT carries it (x, y in degrees x 1e7)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0


def validate(item: MissionItem) -> int:
    """ACCEPTED, or the MISSION_ACK error for an item the vehicle cannot take."""
    if item.command in POSITIONAL:
        if item.frame not in GLOBAL_FRAMES:
            return UNSUPPORTED_FRAME
        if not -900_000_000 <= item.x <= 900_000_000:
            return INVALID_PARAM5_X
        if not -1_800_000_000 <= item.y <= 1_800_000_000:
            return INVALID_PARAM6_Y
        if item.x == 0 and item.y == 0 and item.command not in (NAV_TAKEOFF, NAV_LAND):
            return INVALID_PARAM5_X
        if not math.isfinite(item.z):
            return INVALID_PARAM7
    if item.command in (NAV_WAYPOINT, NAV_LOITER_TIME) and math.isinf(item.param1):
        return INVALID_PARAM1  # hold time; NaN is unset (no hold)
    if item.command == NAV_WAYPOINT and math.isinf(item.param2):
        return INVALID_PARAM2  # acceptance radius; NaN is unset (NAV_ACC_RAD)
    if item.command == DO_CHANGE_SPEED and item.param2 > MAX_SPEED_M_S:
        return INVALID_PARAM2  # NaN or <= 0 is "no change"; +inf is refused here
    return ACCEPTED


def item_target(item: MissionItem, home: Home, here_ned: tuple[float, float, float]) -> tuple[float, float, float]:
    """Local NED target of a positional item; lat = lon = 0 (takeoff, land) means "here"."""
    if item.x == 0 and item.y == 0:
        north, east = here_ned[0], here_ned[1]
    else:
        north, east, _ = home.to_ned(item.x * 1e-7, item.y * 1e-7, home.altitude_amsl_m)
    down = -item.z if item.frame in RELATIVE_FRAMES else home.altitude_amsl_m - item.z
    return north, east, down


INT32_MAX = 2**31 - 1


def item_from_message(msg) -> MissionItem:
    """A stored item from MISSION_ITEM_INT (exact) or MISSION_ITEM (degrees converted to deg x 1e7)."""
    if msg.get_type() == "MISSION_ITEM":
        x, y = _degrees_e7(msg.x), _degrees_e7(msg.y)
    else:
        x, y = msg.x, msg.y
    return MissionItem(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1, msg.param2,
                       msg.param3, msg.param4, x, y, msg.z, msg.mission_type)


def _degrees_e7(degrees: float) -> int:
    """Degrees x 1e7 as MISSION_ITEM_INT carries them; a non-finite or absurd value becomes one that
    validation refuses (found by bicopter-fuzz: an infinite latitude used to raise here)."""
    if not math.isfinite(degrees) or abs(degrees) > 180.0:
        return INT32_MAX
    return round(degrees * 1e7)
