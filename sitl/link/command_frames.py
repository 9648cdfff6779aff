"""Where a command points: the location fields of COMMAND_LONG and COMMAND_INT in the local frame.

COMMAND_LONG carries latitude, longitude and altitude in params 5-7 as floats (NaN: unset); COMMAND_INT
carries them as degE7 integers (INT32_MAX: unset) and a frame, as the spec and QGroundControl send them.
"""

from __future__ import annotations

import math

from sitl.contract.geodesy import Home
from sitl.contract.mission_items import INT32_MAX

RELATIVE_FRAMES = (3, 6)
"""MAV_FRAME_GLOBAL_RELATIVE_ALT and its _INT twin: altitudes above home."""
COMMAND_FRAMES = (0, 3, 5, 6)
"""The global frames a COMMAND_INT's location may be in (float and _INT, AMSL and relative)."""


class FieldError(ValueError):
    """A command's field that cannot be taken; the message says which."""


def location(msg, home: Home, frame_relative: bool = True) -> tuple[float | None, float | None, float | None]:
    """The (latitude, longitude, altitude) of a command's params 5-7, None for a field left unset. The
    altitude is AMSL unless a COMMAND_INT's frame is relative to home (3, 6) and ``frame_relative``."""
    if msg.get_type() == "COMMAND_INT":
        lat = None if msg.x == INT32_MAX else msg.x * 1e-7
        lon = None if msg.y == INT32_MAX else msg.y * 1e-7
        z, relative = msg.z, frame_relative and msg.frame in RELATIVE_FRAMES
    else:
        lat = None if math.isnan(msg.param5) else msg.param5
        lon = None if math.isnan(msg.param6) else msg.param6
        z, relative = msg.param7, False
    if lat is not None and not (math.isfinite(lat) and -90 < lat < 90):
        raise FieldError(f"latitude {lat:g} out of range")
    if lon is not None and not (math.isfinite(lon) and -180 <= lon <= 180):
        raise FieldError(f"longitude {lon:g} out of range")
    if math.isnan(z):
        alt = None
    elif not math.isfinite(z):
        raise FieldError("altitude not finite")
    else:
        alt = z + home.altitude_amsl_m if relative else z
    return lat, lon, alt


def local_target(msg, home: Home, frame_relative: bool = True) -> tuple[float | None, float | None, float | None]:
    """A command's location in the local frame (north, east, down), None where unset."""
    if msg.get_type() == "COMMAND_INT" and msg.frame not in COMMAND_FRAMES:
        raise FieldError(f"frame {msg.frame} not supported")
    lat, lon, alt = location(msg, home, frame_relative)
    if (lat is None) != (lon is None):
        raise FieldError("latitude and longitude must be given together")
    north = east = down = None
    if lat is not None:
        north, east, _ = home.to_ned(lat, lon, home.altitude_amsl_m)
    if alt is not None:
        down = home.altitude_amsl_m - alt
    return north, east, down


def altitude_above_home(msg, z: float, home: Home) -> float:
    """NAV_TAKEOFF altitude: COMMAND_INT frames 3/6 are relative, everything else AMSL (PX4)."""
    relative = msg.get_type() == "COMMAND_INT" and msg.frame in RELATIVE_FRAMES
    return z if relative else z - home.altitude_amsl_m
