"""The mission executor: the stored mission, where it is, and what each item asks of the vehicle.

PX4 conventions: a mission started on the ground climbs over the current x/y to
its first item's altitude first; waypoints are reached within their acceptance radius (NAV_ACC_RAD when
the item has none) and held for their hold time; LOITER_UNLIM holds for ever; LAND and RTL items fly
legs and end at touchdown; DO_CHANGE_SPEED changes the horizontal speed of the legs that follow, until
the mission is replaced, restarts or completes, or the vehicle disarms (MPC_XY_CRUISE itself is left
as set); DO_JUMP goes back (or on) to item ``param1`` ``param2`` times (-1: for ever), then the mission
carries on after it, its count kept until the mission is replaced or restarts from its beginning. Leaving
Mission mode pauses an active mission; coming back resumes it at the same item.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from sitl.autopilot.geofence import return_point
from sitl.autopilot.guidance import GROUND_HOLD_DEPTH_M
from sitl.contract.mission_items import (
    DO_CHANGE_SPEED,
    DO_JUMP,
    NAV_LAND,
    NAV_LOITER_TIME,
    NAV_LOITER_UNLIM,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    POSITIONAL,
    MissionItem,
    item_target,
)
from sitl.contract.modes import LandedState, MissionState

if TYPE_CHECKING:
    from sitl.autopilot.commander import Autopilot


class MissionExecutor:
    """The mission of one :class:`Autopilot`, flown item by item through its guidance."""

    def __init__(self, autopilot: Autopilot) -> None:
        self.ap = autopilot
        self.items: list[MissionItem] = []
        self.seq = 0
        self.state = MissionState.NO_MISSION
        self.reached: list[int] = []
        """Sequence numbers of items completed, in order (for MISSION_ITEM_REACHED)."""
        self.speed_override_m_s: float | None = None
        """A DO_CHANGE_SPEED's horizontal speed (mission item or command), flown instead of MPC_XY_CRUISE
        until the mission is replaced, restarts or completes, or the vehicle disarms."""
        self._item_started = False
        self._climbing = False
        self._item_target: np.ndarray | None = None
        self._hold_until: float | None = None
        self._jumps: dict[int, int] = {}
        """Jumps made so far, by the DO_JUMP item's seq."""

    # ---------------------------------------------------------------- requests
    def replace(self, items: list[MissionItem], flying: bool) -> None:
        """A new mission (after a complete upload); one being flown (``flying``) restarts at item 0."""
        self.items = list(items)
        self.seq = 0
        self._jumps.clear()
        self.speed_override_m_s = None
        self._item_started = False
        self.state = MissionState.NOT_STARTED if items else MissionState.NO_MISSION
        if flying and items:
            self.state = MissionState.ACTIVE

    def set_current(self, seq: int) -> bool:
        """DO_SET_MISSION_CURRENT; a complete mission becomes not started."""
        if not 0 <= seq < len(self.items):
            return False
        self.seq = seq
        self._item_started = False
        if self.state is MissionState.COMPLETE:
            self.state = MissionState.NOT_STARTED
        return True

    def start(self, armed: bool) -> None:
        """Mission mode entered: fly from the current item (from the first, after a completed run)."""
        if self.state is MissionState.COMPLETE:
            self.seq = 0
            self._jumps.clear()
            self.speed_override_m_s = None
        self.state = MissionState.ACTIVE if armed else MissionState.NOT_STARTED
        self._item_started = False

    def armed_in_mission_mode(self) -> None:
        """Arming in Mission mode starts the mission, as in PX4."""
        self.state = MissionState.ACTIVE
        self._item_started = False

    def pause(self) -> None:
        """Mission mode left (or the vehicle disarmed): an active mission is paused where it is."""
        if self.state is MissionState.ACTIVE:
            self.state = MissionState.PAUSED

    # ---------------------------------------------------------------- time
    def step(self) -> None:
        """One tick of an active mission."""
        if self.seq >= len(self.items):
            self._complete()
            return
        item = self.items[self.seq]
        if self._climbing:
            if not self.ap.guidance.done():
                return
            self._climbing = False
        if not self._item_started:
            if item.command == DO_JUMP and self._jump(item):
                return
            self._begin(item)
            return
        if self._done(item):
            self.reached.append(item.seq)
            self.seq += 1
            self._item_started = False
            if self.seq >= len(self.items):
                self._complete()

    def _jump(self, item: MissionItem) -> bool:
        """Take the DO_JUMP ``item`` if it has repeats left: True when the mission went to its target."""
        repeat, made = int(item.param2), self._jumps.get(item.seq, 0)
        if 0 <= repeat <= made:
            return False
        self._jumps[item.seq] = made + 1
        self.seq = int(item.param1)
        return True

    def _complete(self) -> None:
        if self.state is not MissionState.COMPLETE:
            self.state = MissionState.COMPLETE
            self.speed_override_m_s = None
            self.seq = max(len(self.items) - 1, 0)
            if self.ap.landed_state is not LandedState.ON_GROUND:
                self.ap.guidance.hold_here()
            self.ap.announce("Mission complete")

    def _begin(self, item: MissionItem) -> None:
        ap, guidance = self.ap, self.ap.guidance
        self._item_started = True
        self._hold_until = None
        here = ap.position()
        on_ground = ap.landed_state is LandedState.ON_GROUND
        if on_ground and item.command in POSITIONAL and item.command not in (NAV_TAKEOFF, NAV_LAND):
            # Started on the ground: climb over here to the item's altitude first (PX4), then fly it.
            target = item_target(item, ap.home, tuple(here))
            ap.landed_state = LandedState.TAKEOFF
            guidance.fly_to(np.array([here[0], here[1], target[2]]), ap.params.climb_speed_m_s)
            self._climbing = True
            self._item_started = False
            return
        if on_ground and item.command == NAV_TAKEOFF:
            ap.landed_state = LandedState.TAKEOFF
        if item.command == NAV_TAKEOFF:
            target = item_target(item, ap.home, tuple(here))
            self._item_target = np.array([here[0], here[1], target[2]])
            guidance.fly_to(self._item_target, ap.params.climb_speed_m_s)
        elif item.command in (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM):
            self._item_target = np.array(item_target(item, ap.home, tuple(here)))
            guidance.fly_to(self._item_target, ap.cruise_speed_m_s)
        elif item.command == NAV_LAND:
            north, east, _ = item_target(item, ap.home, tuple(here))
            guidance.fly_legs([(np.array([north, east, here[2]]), ap.cruise_speed_m_s, False),
                               (np.array([north, east, GROUND_HOLD_DEPTH_M]), ap.params.land_speed_m_s, True)])
        elif item.command == NAV_RETURN_TO_LAUNCH:  # as RTL mode: home, or the nearest rally point
            (north, east), where = return_point(ap.position(), ap.home_ned, ap.rally_points)
            guidance.fly_legs(guidance.return_legs(north, east))
            ap.say(f"Mission: returning to {where}")
        else:
            if item.command == DO_CHANGE_SPEED and item.param2 > 0:
                self.speed_override_m_s = float(item.param2)
            self._item_target = None

    def _done(self, item: MissionItem) -> bool:
        ap = self.ap
        if item.command in (NAV_LAND, NAV_RETURN_TO_LAUNCH):
            return ap.guidance.legs_done()
        if self._item_target is None:
            return True  # DO_ items and items the vehicle cannot execute
        if not ap.guidance.done():
            return False
        radius = item.param2 if item.command == NAV_WAYPOINT and item.param2 > 0 else ap.params.acceptance_radius_m
        if np.linalg.norm(ap.position() - self._item_target) > radius:
            return False
        if item.command == NAV_LOITER_UNLIM:
            return False
        hold = item.param1 if item.command in (NAV_WAYPOINT, NAV_LOITER_TIME) and item.param1 > 0 else 0.0
        if self._hold_until is None:
            self._hold_until = ap.t_s + hold
        return ap.t_s >= self._hold_until
