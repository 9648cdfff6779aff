"""Follow Me (PX4's AUTO_FOLLOW_TARGET, main mode 4, sub mode 8): fly at a set distance, angle and height
from a moving target that a ground station reports in FOLLOW_TARGET (MAVSDK's ``follow_me`` plugin sends it
once a second while the mode is on; QGroundControl's Follow Me sends its own position).

As PX4's follow-target mode takes its parameters:

- ``FLW_TGT_DST``: the horizontal distance kept from the target [m];
- ``FLW_TGT_FA``: where around the target, relative to its course: 0 in front, 90 to its right, 180
  behind (the default), -90 to its left [deg]; a target slower than :data:`COURSE_MIN_SPEED_M_S` keeps its
  last course (at the start, the course that puts the vehicle where it already is);
- ``FLW_TGT_HT`` and ``FLW_TGT_ALT_M``: the height [m] above home (0, 2D tracking; 1, terrain, is the same
  here: the ground is flat) or above the target (2, 3D tracking);
- ``FLW_TGT_RS``: the responsiveness of the target estimate, 0 (each report taken as it is) to 1 (reports
  hardly move it): each report moves the prediction from the last one by ``1 - FLW_TGT_RS`` of the way;
- ``FLW_TGT_MAX_VEL``: the fastest the vehicle closes on its follow point, on top of the target's own
  velocity [m/s] (the total stays within ``MPC_XY_VEL_MAX``).

The vehicle faces the target. The reference is a :class:`~sitl.autopilot.guidance.SteeredReference`
(jerk- and acceleration-limited, as the sticks of Position mode steer it), so that a jumpy target never
makes the reference jump. Without a report for :data:`TARGET_TIMEOUT_S` the target is lost: the vehicle
brakes and holds where it is, says so, and follows again when reports return.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sitl.autopilot.flight_modes import FlightMode, Outcome
from sitl.autopilot.guidance import SteeredReference, wrap_pi
from sitl.contract.modes import LandedState, Mode

if TYPE_CHECKING:
    from sitl.autopilot.commander import Autopilot

TARGET_TIMEOUT_S = 2.5
"""A target not reported for this long is lost (MAVSDK reports once a second)."""
COURSE_MIN_SPEED_M_S = 0.5
"""Below this horizontal speed a target keeps its last course."""
CLOSING_GAIN_1_S = 1.0
"""The follow point's offset from the reference is closed at this rate, within ``FLW_TGT_MAX_VEL``."""
YAW_GAIN_1_S = 2.0
"""The heading closes on the bearing to the target at this rate, within ``MPC_MAN_Y_MAX``."""
ALTITUDE_3D = 2


@dataclass
class TargetEstimate:
    """The target as the reports have it: NED position and velocity at ``t_s`` (sim time)."""

    position_ned: np.ndarray
    velocity_ned: np.ndarray
    t_s: float

    def at(self, t_s: float) -> np.ndarray:
        """Where the target is predicted at ``t_s``."""
        return self.position_ned + self.velocity_ned * (t_s - self.t_s)


class FollowTarget(FlightMode):
    """PX4's Follow Me: see the module docstring."""

    mode = Mode.FOLLOW

    def __init__(self, autopilot: Autopilot) -> None:
        super().__init__(autopilot)
        self.target: TargetEstimate | None = None
        self.course_rad: float | None = None
        self.steered: SteeredReference | None = None
        self._lost = False

    # ---------------------------------------------------------------- the target
    def report(self, position_ned: np.ndarray, velocity_ned: np.ndarray | None) -> None:
        """A FOLLOW_TARGET: where the target is now and, if it said, how fast it moves (else the velocity
        is estimated from the reports)."""
        t_s, keep = self.ap.t_s, self.ap.params.follow_responsiveness
        position = np.asarray(position_ned, float)
        old = self.target
        if old is not None and t_s <= old.t_s:  # a second report in one tick: the newer position, same velocity
            velocity = old.velocity_ned if velocity_ned is None else np.asarray(velocity_ned, float)
            self.target = TargetEstimate(position, velocity, t_s)
        elif old is None or t_s - old.t_s > TARGET_TIMEOUT_S:
            velocity = np.zeros(3) if velocity_ned is None else np.asarray(velocity_ned, float)
            self.target = TargetEstimate(position, velocity, t_s)
        else:
            predicted = old.at(t_s)
            measured_velocity = ((position - old.position_ned) / (t_s - old.t_s) if velocity_ned is None
                                 else np.asarray(velocity_ned, float))
            self.target = TargetEstimate(predicted + (1.0 - keep) * (position - predicted),
                                         old.velocity_ned + (1.0 - keep) * (measured_velocity - old.velocity_ned),
                                         t_s)
        v = self.target.velocity_ned
        if math.hypot(v[0], v[1]) >= COURSE_MIN_SPEED_M_S:
            self.course_rad = math.atan2(v[1], v[0])

    def live(self) -> bool:
        return self.target is not None and self.ap.t_s - self.target.t_s <= TARGET_TIMEOUT_S

    # ---------------------------------------------------------------- the mode
    def enter(self) -> Outcome:
        ap = self.ap
        if not ap.armed or ap.landed_state is LandedState.ON_GROUND:
            return ap.refuse("Follow denied: not flying")
        ap.switch(self.mode)
        self.steered = SteeredReference(ap.guidance.reference(), ap.params.accel_m_s2)
        self.course_rad = None
        self._lost = False
        return ap.say("Mode FOLLOW" + ("" if self.live() else ": waiting for the target"))

    def follow_point(self) -> tuple[np.ndarray, np.ndarray]:
        """Where the vehicle should be now, and the target's position there."""
        ap, p = self.ap, self.ap.params
        target = self.target.at(ap.t_s)
        if self.course_rad is None:  # the course that puts the vehicle where it is
            here = self.steered.position
            bearing = math.atan2(here[1] - target[1], here[0] - target[0])
            self.course_rad = bearing - math.radians(p.follow_angle_deg)
        angle = self.course_rad + math.radians(p.follow_angle_deg)
        base = target[2] if p.follow_altitude_mode == ALTITUDE_3D else ap.home_ned[2]
        point = np.array([target[0] + p.follow_distance_m * math.cos(angle),
                          target[1] + p.follow_distance_m * math.sin(angle), base - p.follow_height_m])
        return point, target

    def tick(self) -> None:
        ap, p = self.ap, self.ap.params
        if self.steered is None:
            return
        velocity, yaw_rate = np.zeros(3), 0.0
        if self.live():
            if self._lost:
                self._lost = False
                ap.say("Follow target found")
            point, target = self.follow_point()
            closing = CLOSING_GAIN_1_S * (point - self.steered.position)
            speed = float(np.linalg.norm(closing))
            if speed > p.follow_max_speed_m_s:
                closing *= p.follow_max_speed_m_s / speed
            carried = self.target.velocity_ned.copy()
            if p.follow_altitude_mode != ALTITUDE_3D:
                carried[2] = 0.0
            velocity = carried + closing
            horizontal = math.hypot(velocity[0], velocity[1])
            if horizontal > p.max_speed_m_s:
                velocity[:2] *= p.max_speed_m_s / horizontal
            to_target = target[:2] - self.steered.position[:2]
            if math.hypot(*to_target) > 0.5:
                error = wrap_pi(math.atan2(to_target[1], to_target[0]) - self.steered.yaw_rad)
                yaw_rate = float(np.clip(YAW_GAIN_1_S * error, -p.manual_yaw_rate_rad_s, p.manual_yaw_rate_rad_s))
        elif self.target is not None and not self._lost:
            self._lost = True
            ap.announce("Follow target lost, holding")
        self.steered.step(velocity, yaw_rate, ap.vehicle.dt_s, ap.vehicle.landed)

    def reference(self) -> np.ndarray:
        return self.ap.guidance.reference() if self.steered is None else self.steered.reference()
