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
NAV_LAND, NAV_TAKEOFF, DO_JUMP, DO_CHANGE_SPEED = 21, 22, 177, 178
POSITIONAL = {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF}
MISSION_COMMANDS = POSITIONAL | {NAV_RETURN_TO_LAUNCH, DO_JUMP, DO_CHANGE_SPEED}
"""The mission items the vehicle flies; an upload with any other is refused MAV_MISSION_UNSUPPORTED, as PX4's
``mavlink_mission.cpp`` refuses what it cannot parse (rather than accepting it and skipping it in flight)."""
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
    if item.command == DO_JUMP:
        if not (math.isfinite(item.param1) and item.param1 == int(item.param1) and item.param1 >= 0):
            return INVALID_PARAM1  # the item to jump to
        if not (math.isfinite(item.param2) and item.param2 == int(item.param2) and item.param2 >= -1):
            return INVALID_PARAM2  # the repeat count, -1 for ever
    return ACCEPTED


def check_mission(items: list[MissionItem]) -> tuple[int, int]:
    """(MISSION_ACK result, seq of the faulty item) of a whole mission; (ACCEPTED, -1) when it can be flown.

    Refused: an item the vehicle does not fly (UNSUPPORTED); a DO_JUMP to an item the mission does not have,
    or to itself (INVALID_PARAM1).
    """
    for item in items:
        if item.command not in MISSION_COMMANDS:
            return UNSUPPORTED, item.seq
        if item.command == DO_JUMP and not (0 <= item.param1 < len(items) and int(item.param1) != item.seq):
            return INVALID_PARAM1, item.seq
    return ACCEPTED, -1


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
