"""Geofence and rally points from the fence and rally lists (mission types 1 and 2), as PX4 reads them.

Fence items (MAVLink's ``MAV_CMD_NAV_FENCE_*``):

- polygon vertices, inclusion (5001) or exclusion (5002): ``param1`` is the polygon's vertex count,
  repeated on each of its consecutive vertices (at least 3);
- circles, inclusion (5003) or exclusion (5004): ``param1`` is the radius [m];
- a return point (5000), stored and served, not used (PX4's multicopters ignore it too).

The vehicle is inside when it is inside at least one inclusion zone (if there are any) and outside
every exclusion zone: PX4's rule. Fences are horizontal; ``GF_MAX_VER_DIST`` is the ceiling. Rally points
(``MAV_CMD_NAV_RALLY_POINT``, 5100) are where RTL goes when one is closer than home. Geodetic points are
turned into the local frame once, at upload.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl.contract.geodesy import Home
from sitl.contract.mission_items import ACCEPTED, INVALID_PARAM1, UNSUPPORTED, MissionItem

FENCE_RETURN_POINT, FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION = 5000, 5001, 5002
FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION, RALLY_POINT = 5003, 5004, 5100
FENCE_COMMANDS = {FENCE_RETURN_POINT, FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION, FENCE_CIRCLE_INCLUSION,
                  FENCE_CIRCLE_EXCLUSION}


@dataclass(frozen=True)
class Zone:
    """One fence zone in the local frame: a polygon (vertices) or a circle (centre and radius)."""

    inclusion: bool
    vertices: tuple[tuple[float, float], ...] = ()
    centre: tuple[float, float] = (0.0, 0.0)
    radius_m: float = 0.0

    def contains(self, north: float, east: float) -> bool:
        if not self.vertices:
            return math.hypot(north - self.centre[0], east - self.centre[1]) <= self.radius_m
        inside = False  # even-odd ray casting, ray towards +east
        n = len(self.vertices)
        for i in range(n):
            (n1, e1), (n2, e2) = self.vertices[i], self.vertices[(i + 1) % n]
            if (n1 > north) != (n2 > north):
                crossing = e1 + (north - n1) * (e2 - e1) / (n2 - n1)
                if east < crossing:
                    inside = not inside
        return inside


def _local(item: MissionItem, home: Home) -> tuple[float, float]:
    north, east, _ = home.to_ned(item.x * 1e-7, item.y * 1e-7, home.altitude_amsl_m)
    return north, east


def check_fence(items: list[MissionItem]) -> tuple[int, int]:
    """(MISSION_ACK result, seq of the faulty item) of a whole fence list; (ACCEPTED, -1) when it is valid.

    Refused: a command that is not a fence item; a polygon's vertex count below 3, not an integer,
    changing within the polygon, or running past the end of the list; a circle's radius negative or not a
    number (a zero radius is MAVSDK's placeholder for "no circle", which PX4 stores and ignores).
    """
    i = 0
    while i < len(items):
        item = items[i]
        if item.command not in FENCE_COMMANDS:
            return UNSUPPORTED, item.seq
        if item.command in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION):
            count = item.param1
            if not (math.isfinite(count) and count == int(count) and count >= 3) or i + int(count) > len(items):
                return INVALID_PARAM1, item.seq
            for vertex in items[i:i + int(count)]:
                if vertex.command != item.command or vertex.param1 != count:
                    return INVALID_PARAM1, vertex.seq
            i += int(count)
            continue
        if item.command in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION) and not (
                math.isfinite(item.param1) and item.param1 >= 0):
            return INVALID_PARAM1, item.seq  # radius 0 is MAVSDK's "no circle": stored, and no zone
        i += 1
    return ACCEPTED, -1


def check_rally(items: list[MissionItem]) -> tuple[int, int]:
    """(MISSION_ACK result, seq of the faulty item) of a rally list: every item must be a rally point."""
    for item in items:
        if item.command != RALLY_POINT:
            return UNSUPPORTED, item.seq
    return ACCEPTED, -1


class Geofence:
    """The zones of an uploaded fence list, in the local frame of ``home``."""

    def __init__(self, items: list[MissionItem], home: Home) -> None:
        self.zones: list[Zone] = []
        i = 0
        while i < len(items):
            item = items[i]
            if item.command in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION):
                count = int(item.param1)
                vertices = tuple(_local(v, home) for v in items[i:i + count])
                self.zones.append(Zone(item.command == FENCE_POLYGON_INCLUSION, vertices))
                i += count
                continue
            if item.command in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION) and item.param1 > 0:
                self.zones.append(Zone(item.command == FENCE_CIRCLE_INCLUSION, centre=_local(item, home),
                                       radius_m=float(item.param1)))
            i += 1

    def __bool__(self) -> bool:
        return bool(self.zones)

    def breach(self, north: float, east: float) -> str:
        """What the point breaches ("" when it is inside the fence)."""
        inclusions = [z for z in self.zones if z.inclusion]
        if inclusions and not any(z.contains(north, east) for z in inclusions):
            return "outside the fence"
        if any(z.contains(north, east) for z in self.zones if not z.inclusion):
            return "inside an exclusion zone"
        return ""


def rally_points(items: list[MissionItem], home: Home) -> list[tuple[float, float]]:
    """The rally points (north, east) of a rally list."""
    return [_local(item, home) for item in items if item.command == RALLY_POINT]


def return_point(here_ne, home_ne, rally: list[tuple[float, float]]) -> tuple[tuple[float, float], str]:
    """Where RTL goes from ``here_ne`` (north, east) [m] and its name: the nearest of the ``rally`` points when it
    is closer than home (``home_ne``), else home ("launch")."""
    home = (float(home_ne[0]), float(home_ne[1]))
    best, where = home, "launch"
    best_m = float(np.hypot(here_ne[0] - home[0], here_ne[1] - home[1]))
    for i, (north, east) in enumerate(rally):
        distance = float(np.hypot(here_ne[0] - north, here_ne[1] - east))
        if distance < best_m:
            best, best_m, where = (north, east), distance, f"rally point {i}"
    return best, where
