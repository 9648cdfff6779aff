"""The path a mode flies: a minimum-jerk reference from where the vehicle is to where the mode wants it.

Every mode's reference is a :class:`~sitl.reference.trajectories.WaypointPath` (a single point to hold,
a target to fly to, or a sequence of legs such as RTL's climb, cruise and descent), so that the closed
loop always flies a smooth, feasible reference. On the ground a held point aims below the ground, so
that thrust stays below weight and the vehicle stays down. Positions here are NED 3-vectors
``[north, east, down]`` (not states).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from sitl.contract.layout import R_ACC, R_JERK, R_POS, R_VEL, R_YAW, R_YAW_RATE, REF_SIZE
from sitl.contract.modes import LandedState
from sitl.reference.trajectories import WaypointPath

if TYPE_CHECKING:
    from sitl.autopilot.commander import Autopilot

ROI_MIN_DISTANCE_M = 1.0
"""Nearer than this (horizontally) to the ROI, the heading is held rather than pointed."""
GROUND_HOLD_DEPTH_M = 0.5
"""Landing and holding on the ground aim this far below the ground, so that thrust stays below weight."""


def wrap_pi(angle_rad: float) -> float:
    """An angle in [-pi, pi) (headings of references and commands)."""
    return (angle_rad + np.pi) % (2 * np.pi) - np.pi


STEER_TIME_CONSTANT_S = 0.5
"""How fast a steered reference's velocity closes on the velocity asked for (before the limits)."""
STEER_JERK_M_S3 = 5.0
"""The steered reference's jerk limit: its acceleration (so the attitude) ramps, never steps."""


class SteeredReference:
    """A reference steered by velocity commands (the sticks of Position and Altitude modes).

    Each tick its velocity closes on the command with time constant :data:`STEER_TIME_CONSTANT_S`, the
    acceleration kept within ``accel_m_s2`` and changing at most :data:`STEER_JERK_M_S3`; the position
    integrates the velocity. Centred sticks (a zero command) therefore brake to a stop and hold the
    point where it stopped. It starts from the reference flown when the sticks took over, so the hand-
    over is smooth. On the ground, a reference that is not climbing stays below the ground (as a held
    point does) and a climb starts from the ground.
    """

    def __init__(self, reference: np.ndarray, accel_m_s2: float) -> None:
        self.position = np.array(reference[R_POS:R_POS + 3], dtype=float)
        self.velocity = np.array(reference[R_VEL:R_VEL + 3], dtype=float)
        self.acceleration = np.zeros(3)
        self.jerk = np.zeros(3)
        self.yaw_rad = float(reference[R_YAW])
        self.yaw_rate_rad_s = 0.0
        self.accel_m_s2 = accel_m_s2
        self._ref = np.zeros(REF_SIZE)

    def step(self, velocity_ned: np.ndarray, yaw_rate_rad_s: float, dt: float, landed: bool) -> None:
        if landed and velocity_ned[2] >= 0.0:
            self.position[2] = GROUND_HOLD_DEPTH_M
            self.velocity[:] = 0.0
            self.acceleration[:] = 0.0
            self.jerk[:] = 0.0
            self.yaw_rate_rad_s = 0.0
            return
        if self.position[2] > 0.0:
            self.position[2] = 0.0
        wanted = np.clip((velocity_ned - self.velocity) / STEER_TIME_CONSTANT_S, -self.accel_m_s2, self.accel_m_s2)
        change = np.clip(wanted - self.acceleration, -STEER_JERK_M_S3 * dt, STEER_JERK_M_S3 * dt)
        self.jerk = change / dt
        self.acceleration = self.acceleration + change
        self.position += self.velocity * dt + self.acceleration * (dt * dt / 2)
        self.velocity += self.acceleration * dt
        self.yaw_rate_rad_s = yaw_rate_rad_s
        self.yaw_rad = wrap_pi(self.yaw_rad + yaw_rate_rad_s * dt)

    def reference(self) -> np.ndarray:
        ref = self._ref
        ref[R_POS:R_POS + 3] = self.position
        ref[R_VEL:R_VEL + 3] = self.velocity
        ref[R_ACC:R_ACC + 3] = self.acceleration
        ref[R_JERK:R_JERK + 3] = self.jerk
        ref[R_YAW], ref[R_YAW_RATE] = self.yaw_rad, self.yaw_rate_rad_s
        return ref.copy()


class Guidance:
    """The current path, its legs, and the yaw held along it, for one :class:`Autopilot`."""

    def __init__(self, autopilot: Autopilot) -> None:
        self.ap = autopilot
        self.path: WaypointPath | None = None
        self.yaw_rad = 0.0
        self._legs: list = []
        self._descending = False
        self._ref = np.zeros(REF_SIZE)
        self.roi: np.ndarray | None = None
        """The region of interest the heading points at (DO_SET_ROI_LOCATION), NED; None: the held yaw."""
        self._roi_turn: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def reference(self) -> np.ndarray:
        """The flat reference (14,) of the path at the autopilot's time (a buffer of this guidance's, valid
        until the next call: every caller copies it or uses it at once)."""
        ref = self.path.sample_one(self.ap.t_s, self._ref)
        ref[R_YAW] = self.yaw_rad
        if self.roi is not None:
            self._point_at_roi(ref, self.ap.t_s)
        return ref

    def set_roi(self, roi_ned: np.ndarray | None) -> None:
        """Point the heading at ``roi_ned`` (PX4's ROI in its auto modes), turning onto it at ``MPC_MAN_Y_MAX``
        at most; None goes back to holding the heading it has."""
        t_s = self.ap.t_s
        if roi_ned is None:
            if self.roi is not None:
                self.yaw_rad = float(self.reference()[R_YAW])
            self.roi = None
            return
        current = float(self.reference()[R_YAW])
        self.roi = np.asarray(roi_ned, float)
        bearing = self._bearing(self.path.sample_one(t_s)[R_POS:R_POS + 3], current)[0]
        offset = wrap_pi(current - bearing)
        self._roi_turn = (t_s, offset, abs(offset) / self.ap.params.manual_yaw_rate_rad_s)

    def _bearing(self, position: np.ndarray, fallback: float) -> tuple[float, float]:
        """(bearing from ``position`` to the ROI, its distance) [rad, m]; ``fallback`` within 1 m of it."""
        north, east = self.roi[0] - position[0], self.roi[1] - position[1]
        distance = math.hypot(north, east)
        return (math.atan2(east, north) if distance > ROI_MIN_DISTANCE_M else fallback), distance

    def _point_at_roi(self, ref: np.ndarray, t_s: float) -> None:
        """The heading of ``ref`` at the ROI, from the reference's own position (a function of time, as the
        path is: blocks of ticks stay exact), with the turn onto it ramped out and its rate fed forward."""
        position, velocity = ref[R_POS:R_POS + 3], ref[R_VEL:R_VEL + 3]
        bearing, distance = self._bearing(position, self.yaw_rad)
        rate = 0.0
        if distance > ROI_MIN_DISTANCE_M:
            north, east = self.roi[0] - position[0], self.roi[1] - position[1]
            rate = (east * velocity[0] - north * velocity[1]) / (distance * distance)
        start_s, offset, turn_s = self._roi_turn
        left = 1.0 - (t_s - start_s) / turn_s if turn_s > 0 else 0.0
        if left > 0.0:
            bearing += offset * left
            rate -= offset / turn_s
        ref[R_YAW], ref[R_YAW_RATE] = wrap_pi(bearing), rate

    def fly_to(self, target: np.ndarray, speed_m_s: float, hold_s: float = 0.0) -> None:
        """From where the reference is now (or the vehicle, before any path) to ``target`` (NED)."""
        ap = self.ap
        start = self.path.sample_one(ap.t_s)[R_POS:R_POS + 3] if self.path else ap.position()
        start[2] = min(start[2], 0.0)  # a reference held below the ground (to stay down) leaves from the ground
        self.path = WaypointPath([start, target], speed_m_s=speed_m_s, accel_m_s2=ap.params.accel_m_s2,
                                 hold_s=[0.0, hold_s], start_time_s=ap.t_s)

    def hold_here(self) -> None:
        """Hold the current position; on the ground, aim below it so that the vehicle stays down."""
        here = self.ap.position()
        if self.ap.vehicle.landed:
            here[2] = GROUND_HOLD_DEPTH_M
        self.path = WaypointPath([here], start_time_s=self.ap.t_s)

    def target(self) -> np.ndarray:
        """Where the current path ends (NED): the point a Hold holds or is flying to."""
        return self.path.points[-1].copy() if self.path is not None else self.ap.position()

    def settled(self, t_s: float) -> bool:
        """Is :meth:`reference` the same at every tick from ``t_s`` on (while nothing changes the path)?"""
        return self.path is not None and self.path.settled(t_s)

    def done(self, t_s: float | None = None) -> bool:
        """The path has reached its end (and its hold there) by ``t_s`` (default: now)."""
        t_s = self.ap.t_s if t_s is None else t_s
        return self.path is not None and t_s >= self.path.end_time_s

    def fly_legs(self, legs: list) -> None:
        """Fly ``(target, speed, descending)`` legs one after the other (RTL, mission RTL and LAND items)."""
        self._legs = list(legs)
        self._next_leg()

    def _next_leg(self) -> None:
        target, speed, self._descending = self._legs.pop(0)
        if self._descending and self.ap.landed_state is not LandedState.ON_GROUND:
            self.ap.landed_state = LandedState.LANDING
        self.fly_to(target, speed)

    def legs_done(self) -> bool:
        """Start the next leg when the current one is flown; True once the descent has touched down."""
        on_ground = self.ap.landed_state is LandedState.ON_GROUND
        if self._descending and on_ground:
            return True  # the descent aims below the ground: touchdown ends it
        if not self.done():
            return False
        if self._legs:
            self._next_leg()
            return False
        return on_ground

    def return_legs(self, north: float, east: float, ceiling_m: float | None = None) -> list:
        """Climb over here to the return altitude (if lower), cruise over (north, east), land there."""
        ap = self.ap
        here = ap.position()
        altitude = max(-here[2], ap.params.rtl_return_altitude_m)
        down = -(altitude if ceiling_m is None else min(altitude, ceiling_m))
        return [(np.array([here[0], here[1], down]), ap.params.climb_speed_m_s, False),
                (np.array([north, east, down]), ap.cruise_speed_m_s, False),
                (np.array([north, east, GROUND_HOLD_DEPTH_M]), ap.params.land_speed_m_s, True)]
