"""One class per flight mode, as PX4's navigator has them: ``enter`` when the mode is asked for (its
own checks, its path), ``tick`` every control period while it is the mode, ``reference`` for the loop.

PX4 conventions (contract sections 5, 12 and 13): Hold and Position hold where the vehicle is (there are
no sticks in a SITL); Takeoff climbs over the current x/y to the takeoff altitude, then holds; Land
descends over the current x/y (the autopilot disarms after touchdown); RTL climbs to the return altitude
if lower, flies home and lands; Offboard flies the latest valid setpoint and falls back to Hold when
setpoints stop; Mission hands the vehicle to the :class:`~sitl.autopilot.mission_executor.MissionExecutor`.
Modes change the autopilot only through its small interface: ``switch`` (the mode bookkeeping),
``announce``, ``guidance`` and ``landed_state``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sitl.autopilot.guidance import GROUND_HOLD_DEPTH_M
from sitl.contract.layout import R_ACC, R_JERK, R_POS, R_VEL, R_YAW, REF_SIZE
from sitl.contract.modes import LandedState, MissionState, Mode
from sitl.contract.offboard import setpoint_problem

if TYPE_CHECKING:
    from sitl.autopilot.navigator import Autopilot


@dataclass(frozen=True)
class Outcome:
    """What a request did: accepted or not, and the STATUSTEXT to say about it."""

    accepted: bool
    message: str = ""


@dataclass(frozen=True)
class Setpoint:
    """A validated offboard setpoint (NED); None where a field is not used."""

    position_m: tuple[float, float, float] | None
    velocity_m_s: tuple[float, float, float] | None
    yaw_rad: float | None
    received_s: float
    acceleration_m_s2: tuple[float, float, float] | None = None


def validate_setpoint(position, velocity, yaw, now_s: float, acceleration=None) -> tuple[Setpoint | None, str]:
    """The setpoint, or None and the reason it is refused (:func:`sitl.contract.offboard.setpoint_problem`)."""
    why = setpoint_problem(position, velocity, yaw, acceleration)
    if why:
        return None, why
    return Setpoint(None if position is None else tuple(map(float, position)),
                    None if velocity is None else tuple(map(float, velocity)),
                    None if yaw is None else float(yaw), now_s,
                    None if acceleration is None else tuple(map(float, acceleration))), ""


def _jerk_between(previous: Setpoint | None, latest: Setpoint, longest_s: float) -> np.ndarray:
    """Slope of the acceleration between two setpoints less than ``longest_s`` apart (else zero)."""
    if previous is None or previous.acceleration_m_s2 is None or latest.acceleration_m_s2 is None:
        return np.zeros(3)
    dt = latest.received_s - previous.received_s
    if not 0 < dt <= longest_s:
        return np.zeros(3)
    return (np.asarray(latest.acceleration_m_s2) - np.asarray(previous.acceleration_m_s2)) / dt


class FlightMode:
    """A mode's hooks; the default reference is the guidance path."""

    mode: Mode

    def __init__(self, autopilot: Autopilot) -> None:
        self.ap = autopilot

    def enter(self) -> Outcome:
        raise NotImplementedError

    def tick(self) -> None:
        """Once per control period while this is the mode (after the vehicle stepped)."""

    def reference(self) -> np.ndarray:
        return self.ap.guidance.reference()


class Hold(FlightMode):
    """Hold where the vehicle is."""

    mode = Mode.HOLD

    def enter(self) -> Outcome:
        self.ap.switch(self.mode)
        self.ap.guidance.hold_here()
        return self.ap.say(f"Mode {self.mode.name}")


class Position(Hold):
    """POSCTL: holds position (no sticks in a SITL)."""

    mode = Mode.POSITION


class Takeoff(FlightMode):
    """Climb over the current x/y to the takeoff altitude, then hold."""

    mode = Mode.TAKEOFF

    def enter(self, altitude_m: float | None = None) -> Outcome:
        ap = self.ap
        if not ap.armed:
            return ap.refuse("Takeoff denied: disarmed")
        altitude = ap.params.takeoff_altitude_m if altitude_m is None else altitude_m
        if not math.isfinite(altitude) or not 0.5 <= altitude <= ap.params.max_altitude_m:
            return ap.refuse(f"Takeoff denied: altitude {altitude:g} m out of range")
        if ap.mode is Mode.TAKEOFF:
            return Outcome(True, "takeoff in progress")
        here = ap.position()
        ap.switch(self.mode)
        if ap.landed_state is LandedState.ON_GROUND:
            ap.landed_state = LandedState.TAKEOFF
        ap.guidance.fly_to(np.array([here[0], here[1], -altitude]), ap.params.climb_speed_m_s)
        return ap.say(f"Takeoff to {altitude:.1f} m")

    def tick(self) -> None:
        if self.ap.guidance.done():
            self.ap.switch(Mode.HOLD)
            self.ap.say("Takeoff complete")


class Land(FlightMode):
    """Descend over the current x/y (the autopilot disarms after touchdown)."""

    mode = Mode.LAND

    def enter(self) -> Outcome:
        ap = self.ap
        if not ap.armed:
            return ap.refuse("Land denied: disarmed")
        if ap.mode is Mode.LAND:
            return Outcome(True, "landing in progress")
        here = ap.position()
        ap.switch(self.mode)
        if ap.landed_state is not LandedState.ON_GROUND:
            ap.landed_state = LandedState.LANDING
        ap.guidance.fly_to(np.array([here[0], here[1], GROUND_HOLD_DEPTH_M]), ap.params.land_speed_m_s)
        return ap.say("Landing")


class ReturnToLaunch(FlightMode):
    """Climb to the return altitude if lower (never above a ceiling), fly home, land."""

    mode = Mode.RTL

    def enter(self, ceiling_m: float | None = None) -> Outcome:
        ap = self.ap
        if not ap.armed:
            return ap.refuse("RTL denied: disarmed")
        if ap.mode is Mode.RTL:
            return Outcome(True, "returning")
        ap.switch(self.mode)
        ap.guidance.fly_legs(ap.guidance.return_legs(0.0, 0.0, ceiling_m))
        return ap.say("Returning to launch")

    def tick(self) -> None:
        self.ap.guidance.legs_done()


class Offboard(FlightMode):
    """Fly the latest valid setpoint; fall back to Hold when they stop coming (COM_OF_LOSS_T)."""

    mode = Mode.OFFBOARD

    def __init__(self, autopilot: Autopilot) -> None:
        super().__init__(autopilot)
        self.setpoint: Setpoint | None = None
        self._jerk = np.zeros(3)

    def take(self, position=None, velocity=None, yaw=None, acceleration=None) -> Outcome:
        """An offboard setpoint (NED); invalid ones are ignored and do not refresh the stream."""
        setpoint, why = validate_setpoint(position, velocity, yaw, self.ap.t_s, acceleration)
        if setpoint is None:
            return Outcome(False, f"Offboard setpoint ignored: {why}")
        self._jerk = _jerk_between(self.setpoint, setpoint, self.ap.params.offboard_loss_s)
        self.setpoint = setpoint
        return Outcome(True, "")

    def stream_live(self) -> bool:
        """A valid setpoint arrived less than ``offboard_loss_s`` ago."""
        return self.setpoint is not None and self.ap.t_s - self.setpoint.received_s < self.ap.params.offboard_loss_s

    def enter(self) -> Outcome:
        if not self.stream_live():
            return self.ap.refuse("Offboard denied: no setpoint stream")
        self.ap.switch(self.mode)
        self.ap.guidance.hold_here()
        return self.ap.say(f"Mode {self.mode.name}")

    def tick(self) -> None:
        if not self.stream_live():
            self.ap.switch(Mode.HOLD)
            self.ap.guidance.hold_here()
            self.ap.say("Failsafe: offboard setpoints lost, holding")

    def reference(self) -> np.ndarray:
        """The latest setpoint, flown as the trajectory sample it is.

        Position only: held, as PX4 holds it. With velocity (and acceleration) fed forward, the setpoint
        is extrapolated from its arrival to now (at most ``offboard_loss_s``), and the jerk is the slope of
        the last two accelerations: the flat feed-forward needs the attitude rate that jerk gives, and a
        stream at tens of hertz would otherwise fly a staircase.
        """
        ap, sp = self.ap, self.setpoint
        if sp is None:
            return ap.guidance.reference()
        ref = np.zeros(REF_SIZE)
        dt = min(ap.t_s - sp.received_s, ap.params.offboard_loss_s)
        velocity = np.zeros(3) if sp.velocity_m_s is None else np.asarray(sp.velocity_m_s)
        acceleration = np.zeros(3) if sp.acceleration_m_s2 is None else np.asarray(sp.acceleration_m_s2)
        jerk = self._jerk
        if sp.position_m is None:
            ref[R_POS:R_POS + 3] = ap.position() + velocity * ap.vehicle.dt_s
        else:
            ref[R_POS:R_POS + 3] = np.asarray(sp.position_m) + velocity * dt + acceleration * (dt**2 / 2) \
                + jerk * (dt**3 / 6)
        ref[R_VEL:R_VEL + 3] = velocity + acceleration * dt + jerk * (dt**2 / 2)
        ref[R_ACC:R_ACC + 3] = acceleration + jerk * dt
        ref[R_JERK:R_JERK + 3] = jerk
        ref[R_YAW] = ap.guidance.yaw_rad if sp.yaw_rad is None else sp.yaw_rad
        return ref


class MissionMode(FlightMode):
    """Fly the stored mission (:class:`~sitl.autopilot.mission_executor.MissionExecutor`)."""

    mode = Mode.MISSION

    def enter(self) -> Outcome:
        ap = self.ap
        if not ap.missions.items:
            return ap.refuse("Mission denied: no mission stored")
        if not ap.armed and not ap.vehicle.landed:
            return ap.refuse("Mission denied: not armed")
        ap.switch(self.mode)
        ap.missions.start(ap.armed)
        ap.guidance.hold_here()
        return ap.say("Mission started" if ap.armed else "Mode MISSION")

    def tick(self) -> None:
        if self.ap.missions.state is MissionState.ACTIVE:
            self.ap.missions.step()
