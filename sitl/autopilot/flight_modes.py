"""One class per flight mode, as PX4's navigator has them: ``enter`` when the mode is asked for (its
own checks, its path), ``tick`` every control period while it is the mode, ``reference`` for the loop.

PX4 conventions: Hold holds where the vehicle is, or flies to where a
DO_REPOSITION sends it and holds there; Position and Altitude hold too until MANUAL_CONTROL sticks
arrive, then fly them as PX4 does (Position: sticks are velocities, centred sticks brake and hold;
Altitude: roll/pitch sticks tilt the vehicle, which then drifts, the throttle stick is a climb rate);
Orbit circles a centre (DO_ORBIT); Takeoff climbs over the current x/y to the takeoff altitude, then
holds (asked for while disarmed on the ground, it waits for the arming, as PX4's does); Land descends
over the current x/y (the autopilot disarms after touchdown); RTL climbs to the return altitude if
lower, flies home (or to the nearest rally point) and lands; Offboard flies the latest valid setpoint
(position, velocity, acceleration, or attitude and thrust) and falls back to Hold when setpoints stop;
Mission hands the vehicle to the :class:`~sitl.autopilot.mission_executor.MissionExecutor`. Modes
change the autopilot only through its small interface: ``switch`` (the mode bookkeeping),
``announce``, ``guidance`` and ``landed_state``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sitl.autopilot.arming_checks import prearm_failure
from sitl.autopilot.geofence import return_point
from sitl.autopilot.guidance import GROUND_HOLD_DEPTH_M, SteeredReference, wrap_pi
from sitl.contract.layout import PITCH, R_ACC, R_JERK, R_POS, R_VEL, R_YAW, R_YAW_RATE, REF_SIZE, ROLL, VELOCITY, YAW
from sitl.contract.modes import LandedState, MissionState, Mode
from sitl.contract.offboard import attitude_problem, setpoint_problem
from sitl.reference.held_setpoints import extrapolate_setpoint, setpoint_derivatives
from sitl.reference.trajectories import Orbit as OrbitPath

if TYPE_CHECKING:
    from sitl.autopilot.commander import Autopilot

VELOCITY_INDEX = np.array(VELOCITY)
ANGLE_INDEX = np.array([ROLL, PITCH, YAW])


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
    yaw_rate_rad_s: float | None = None
    """Heading rate, when the yaw is not given (MAVSDK's body-velocity setpoints turn this way)."""
    attitude_rad: tuple[float, float, float] | None = None
    """Roll, pitch, yaw (ZYX) of an attitude setpoint (SET_ATTITUDE_TARGET), with ``thrust``."""
    body_rates_rad_s: tuple[float, float, float] | None = None
    """Roll, pitch and yaw rates of a rate setpoint (SET_ATTITUDE_TARGET), with ``thrust``."""
    thrust: float | None = None
    """Collective thrust, 0 to 1 of the rotors' maximum (an attitude or rate setpoint)."""

    @property
    def is_attitude(self) -> bool:
        return self.thrust is not None


def validate_setpoint(position, velocity, yaw, now_s: float, acceleration=None,
                      yaw_rate=None) -> tuple[Setpoint | None, str]:
    """The setpoint, or None and the reason it is refused (:func:`sitl.contract.offboard.setpoint_problem`)."""
    why = setpoint_problem(position, velocity, yaw, acceleration, yaw_rate)
    if why:
        return None, why
    return Setpoint(None if position is None else tuple(map(float, position)),
                    None if velocity is None else tuple(map(float, velocity)),
                    None if yaw is None else float(yaw), now_s,
                    None if acceleration is None else tuple(map(float, acceleration)),
                    None if yaw is not None or yaw_rate is None else float(yaw_rate)), ""


def validate_attitude_setpoint(attitude, body_rates, thrust: float, now_s: float) -> tuple[Setpoint | None, str]:
    """An attitude or body-rate setpoint, or None and the reason it is refused
    (:func:`sitl.contract.offboard.attitude_problem`)."""
    why = attitude_problem(attitude, body_rates, thrust)
    if why:
        return None, why
    return Setpoint(None, None, None if attitude is None else float(attitude[2]), now_s,
                    attitude_rad=None if attitude is None else tuple(map(float, attitude)),
                    body_rates_rad_s=None if body_rates is None else tuple(map(float, body_rates)),
                    thrust=float(thrust)), ""


def acceleration_of_attitude(roll: float, pitch: float, yaw: float, specific_thrust_m_s2: float,
                             gravity_m_s2: float) -> np.ndarray:
    """NED acceleration that a thrust (per unit mass) along body -z gives at a ZYX attitude, gravity included.

    The inverse of the controller's flat map: flying this acceleration as the reference, the flat map
    asks for exactly this attitude and thrust.
    """
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw),
                              math.sin(yaw))
    body_z = np.array([cr * sp * cy + sr * sy, cr * sp * sy - sr * cy, cr * cp])
    return np.array([0.0, 0.0, gravity_m_s2]) - specific_thrust_m_s2 * body_z


class FlightMode:
    """A mode's hooks; the default reference is the guidance path."""

    mode: Mode

    def __init__(self, autopilot: Autopilot) -> None:
        self.ap = autopilot

    def enter(self) -> Outcome:
        raise NotImplementedError

    def on_armed(self) -> None:
        """The vehicle was armed while this is the mode."""

    def tick(self) -> None:
        """Once per control period while this is the mode (after the vehicle stepped)."""

    def reference(self) -> np.ndarray:
        return self.ap.guidance.reference()

    def steady(self, t_s: float) -> bool:
        """Is :meth:`reference` the same at every tick from ``t_s`` on, while the mode is quiet? (A guidance
        path that has reached its end: a block then asks for its reference once.)"""
        return type(self).reference is FlightMode.reference and self.ap.guidance.settled(t_s)

    def quiet_until(self, t_s: float) -> bool:
        """May the ticks up to one ending at ``t_s`` run as one block? True only if :meth:`tick` would do
        nothing at each of them and :meth:`reference` reads nothing the vehicle's ticks change (so that the
        references of the whole block can be asked for first). By default, no: one tick at a time."""
        return False


class Hold(FlightMode):
    """Hold where the vehicle is (PX4's Hold / AUTO_LOITER); DO_REPOSITION moves the point held."""

    mode = Mode.HOLD

    def enter(self) -> Outcome:
        self.ap.switch(self.mode)
        self.ap.guidance.hold_here()
        return self.ap.say(f"Mode {self.mode.name}")

    def quiet_until(self, t_s: float) -> bool:
        return type(self) is Hold  # the guidance path is a function of time; Position and Altitude fly sticks

    def reposition(self, target_ned: np.ndarray, speed_m_s: float, yaw_rad: float | None) -> Outcome:
        """Fly to ``target_ned`` and hold there (the caller checked that the vehicle flies)."""
        ap = self.ap
        if ap.mode is not self.mode:
            ap.switch(self.mode)
        if yaw_rad is not None:
            ap.guidance.yaw_rad = yaw_rad
        ap.guidance.fly_to(target_ned, speed_m_s)
        return ap.say(f"Reposition to {target_ned[0]:.1f} {target_ned[1]:.1f} {-target_ned[2]:.1f} m")


class Position(Hold):
    """POSCTL: hold; with MANUAL_CONTROL sticks, fly them as velocities (PX4's Position mode).

    Pitch and roll sticks are forward and right speeds up to ``MPC_VEL_MANUAL``, rotated by the yaw;
    the throttle stick (centre 0.5) is a climb rate up to ``MPC_Z_VEL_MAX_UP`` / ``MPC_Z_VEL_MAX_DN``;
    the yaw stick a yaw rate up to ``MPC_MAN_Y_MAX``; within ``MPC_HOLD_DZ`` of centre a stick is
    centred. Centred sticks brake to a stop and hold there.
    """

    mode = Mode.POSITION

    def __init__(self, autopilot: Autopilot) -> None:
        super().__init__(autopilot)
        self.steered: SteeredReference | None = None

    def enter(self) -> Outcome:
        ap = self.ap
        if ap.sticks.seen and not ap.sticks.live(ap.t_s):  # PX4 refuses a manual mode without its sticks
            return ap.refuse(f"{self.mode.name.title()} denied: manual control lost")
        self.steered = None
        return super().enter()

    def tick(self) -> None:
        sticks = self.ap.sticks
        if not sticks.live(self.ap.t_s):
            if self.steered is not None:  # sticks gone (the RC-loss failsafe decides what follows): hold
                self.steered = None
                self.ap.guidance.hold_here()
            return
        if self.steered is None:
            self.steered = SteeredReference(self.ap.guidance.reference(), self.ap.params.accel_m_s2)
        self.steered.step(self._velocity(sticks), sticks.yaw_rate_rad_s(self.ap.params), self.ap.vehicle.dt_s,
                          self.ap.vehicle.landed)

    def _velocity(self, sticks) -> np.ndarray:
        p = self.ap.params
        forward, right = sticks.horizontal(p)
        yaw = self.steered.yaw_rad
        return np.array([forward * math.cos(yaw) - right * math.sin(yaw),
                         forward * math.sin(yaw) + right * math.cos(yaw), -sticks.climb_rate_m_s(p)])

    def reference(self) -> np.ndarray:
        return self.ap.guidance.reference() if self.steered is None else self.steered.reference()


class Altitude(Position):
    """ALTCTL: the throttle stick is a climb rate as in Position; roll and pitch sticks tilt the vehicle
    (up to ``MPC_MAN_TILT_MAX``) and nothing holds it horizontally: centred, it levels and drifts."""

    mode = Mode.ALTITUDE

    def reference(self) -> np.ndarray:
        ref = super().reference()
        ap = self.ap
        if self.steered is None or not ap.sticks.live(ap.t_s):
            return ref
        here, velocity = ap.position(), ap.vehicle.estimate[VELOCITY_INDEX]
        pitch_stick, roll_stick = ap.sticks.tilt(ap.params)
        g = ap.vehicle.config.vehicle.gravity_m_s2
        yaw = self.steered.yaw_rad
        # Horizontal: the vehicle is where it is (a tick ahead, as the reference is for the end of the
        # tick); the stick is the acceleration a tilt gives.
        # The drag at this velocity is taken off: the law adds it back, and asks for the stick's tilt alone.
        forward, right = -g * math.tan(pitch_stick), g * math.tan(roll_stick)
        drag = ap.vehicle.drag_feedforward(velocity)
        ref[R_ACC] = forward * math.cos(yaw) - right * math.sin(yaw) - drag[0]
        ref[R_ACC + 1] = forward * math.sin(yaw) + right * math.cos(yaw) - drag[1]
        dt = ap.vehicle.dt_s
        ref[R_POS:R_POS + 2] = here[:2] + velocity[:2] * dt + ref[R_ACC:R_ACC + 2] * (dt * dt / 2)
        ref[R_VEL:R_VEL + 2] = velocity[:2] + ref[R_ACC:R_ACC + 2] * dt
        ref[R_JERK:R_JERK + 2] = 0.0
        return ref

    def _velocity(self, sticks) -> np.ndarray:
        return np.array([0.0, 0.0, -sticks.climb_rate_m_s(self.ap.params)])


class Takeoff(FlightMode):
    """Climb over the current x/y to the takeoff altitude, then hold.

    Asked for while disarmed on the ground (QGroundControl's takeoff: NAV_TAKEOFF, then ARM; or the mode
    menu, then ARM), the mode is taken and the climb starts when the vehicle is armed, as in PX4.
    """

    mode = Mode.TAKEOFF

    def __init__(self, autopilot: Autopilot) -> None:
        super().__init__(autopilot)
        self.altitude_m: float | None = None
        self._climbing = False

    def enter(self, altitude_m: float | None = None) -> Outcome:
        ap = self.ap
        altitude = ap.params.takeoff_altitude_m if altitude_m is None else altitude_m
        if not math.isfinite(altitude) or not 0.5 <= altitude <= ap.params.max_altitude_m:
            return ap.refuse(f"Takeoff denied: altitude {altitude:g} m out of range")
        if not ap.armed:
            failure = "not on the ground" if not ap.vehicle.landed else prearm_failure(ap, Mode.TAKEOFF)
            if failure:
                return ap.refuse(f"Takeoff denied: {failure}")
            self.altitude_m, self._climbing = altitude, False
            ap.switch(self.mode)
            ap.guidance.hold_here()
            return ap.say(f"Takeoff to {altitude:.1f} m when armed")
        if ap.mode is Mode.TAKEOFF and self._climbing:
            return Outcome(True, "takeoff in progress")
        self.altitude_m = altitude
        ap.switch(self.mode)
        return self._climb()

    def on_armed(self) -> None:
        self._climb()

    def _climb(self) -> Outcome:
        ap, altitude = self.ap, self.altitude_m
        here = ap.position()
        self._climbing = True
        if ap.landed_state is LandedState.ON_GROUND:
            ap.landed_state = LandedState.TAKEOFF
        ap.guidance.fly_to(np.array([here[0], here[1], -altitude]), ap.params.climb_speed_m_s)
        return ap.say(f"Takeoff to {altitude:.1f} m")

    def quiet_until(self, t_s: float) -> bool:
        """Waiting for the arming, or climbing along the guidance path before its end."""
        return not self._climbing or (self.ap.armed and not self.ap.guidance.done(t_s))

    def tick(self) -> None:
        if not self.ap.armed:
            self._climbing = False
        elif self._climbing and self.ap.guidance.done():
            self._climbing = False
            self.ap.switch(Mode.HOLD)
            self.ap.say("Takeoff complete")


class Land(FlightMode):
    """Descend over the current x/y (the autopilot disarms after touchdown)."""

    mode = Mode.LAND

    def quiet_until(self, t_s: float) -> bool:
        return True  # the descent is a guidance path; touchdown is the vehicle's landed flag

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
        (north, east), where = return_point(ap.position(), ap.home_ned, ap.rally_points)
        ap.guidance.fly_legs(ap.guidance.return_legs(north, east, ceiling_m))
        return ap.say(f"Returning to {where}")

    def tick(self) -> None:
        self.ap.guidance.legs_done()


ORBIT_FACE_CENTRE, ORBIT_HOLD_HEADING, ORBIT_UNCONTROLLED, ORBIT_FACE_TANGENT, ORBIT_RC, ORBIT_UNCHANGED = range(6)
"""ORBIT_YAW_BEHAVIOUR values; RC-controlled (4) and uncontrolled (2) hold the heading here."""


class Orbit(FlightMode):
    """DO_ORBIT: fly to the nearest point of the circle, then around it (PX4's Orbit, main 3 sub 1).

    The approach is a minimum-jerk leg; the circle is :class:`sitl.reference.trajectories.Orbit`, spun up
    smoothly from rest, both flown through the closed loop like every other reference. After ``turns``
    circles (0: forever) the vehicle holds where it is.
    """

    mode = Mode.ORBIT

    def __init__(self, autopilot: Autopilot) -> None:
        super().__init__(autopilot)
        self.centre_ned: np.ndarray | None = None
        self.radius_m = 0.0
        self.speed_m_s = 0.0
        self.yaw_behaviour = ORBIT_FACE_CENTRE
        self.turns = 0.0
        self.path: OrbitPath | None = None
        self._approach_angle = 0.0
        self._ref = np.zeros(REF_SIZE)

    def enter(self, centre_ned=None, radius_m: float = 0.0, speed_m_s: float = 0.0,
              yaw_behaviour: int = ORBIT_FACE_CENTRE, turns: float = 0.0) -> Outcome:
        ap = self.ap
        if centre_ned is None:
            return ap.refuse("Orbit denied: needs DO_ORBIT (a centre and a radius)")
        if not ap.armed or ap.landed_state is LandedState.ON_GROUND:
            return ap.refuse("Orbit denied: not flying")
        self.centre_ned = np.asarray(centre_ned, float)
        self.radius_m, self.speed_m_s = float(radius_m), float(speed_m_s)
        self.yaw_behaviour, self.turns = yaw_behaviour, float(turns)
        here = ap.position()
        offset = here[:2] - self.centre_ned[:2]
        self._approach_angle = math.atan2(offset[1], offset[0]) if np.hypot(*offset) > 1e-6 else 0.0
        entry = self.centre_ned + (self.radius_m * math.cos(self._approach_angle),
                                   self.radius_m * math.sin(self._approach_angle), 0.0)
        ap.switch(self.mode)
        ap.guidance.fly_to(entry, ap.cruise_speed_m_s)
        self.path = None
        direction = "clockwise" if speed_m_s > 0 else "counter-clockwise"
        return ap.say(f"Orbit r={self.radius_m:.1f} m at {abs(speed_m_s):.1f} m/s {direction}")

    def tick(self) -> None:
        ap = self.ap
        if self.path is None:
            if ap.guidance.done():
                self.path = OrbitPath(self.centre_ned, self.radius_m, self.speed_m_s, self._approach_angle,
                                      ap.t_s, ap.params.accel_m_s2)
            return
        if self.turns > 0 and self.path.turns(ap.t_s) >= self.turns:
            ap.switch(Mode.HOLD)
            ap.guidance.hold_here()
            ap.say("Orbit complete, holding")

    def reference(self) -> np.ndarray:
        ap = self.ap
        if self.path is None:
            return ap.guidance.reference()
        ref = self.path.sample_one(ap.t_s, self._ref)
        theta, rate = self.path.phase(ap.t_s)[:2]
        if self.yaw_behaviour == ORBIT_FACE_CENTRE:
            ref[R_YAW], ref[R_YAW_RATE] = wrap_pi(theta + math.pi), rate
        elif self.yaw_behaviour == ORBIT_FACE_TANGENT:
            ref[R_YAW] = wrap_pi(theta + math.copysign(math.pi / 2, self.speed_m_s))
            ref[R_YAW_RATE] = rate
        else:
            ref[R_YAW] = ap.guidance.yaw_rad
        if self.yaw_behaviour in (ORBIT_FACE_CENTRE, ORBIT_FACE_TANGENT):
            ap.guidance.yaw_rad = ref[R_YAW]  # what Hold keeps when the orbit ends
        return ref


class Offboard(FlightMode):
    """Fly the latest valid setpoint; fall back to Hold when they stop coming (COM_OF_LOSS_T)."""

    mode = Mode.OFFBOARD

    def __init__(self, autopilot: Autopilot) -> None:
        super().__init__(autopilot)
        self.setpoint: Setpoint | None = None
        self._jerk, self._snap = np.zeros(3), np.zeros(3)
        self._recent: list[Setpoint] = []  # the last three setpoints taken (their jerk and snap)
        self._rate_attitude = np.zeros(3)
        self._last_acceleration: np.ndarray | None = None

    def take(self, position=None, velocity=None, yaw=None, acceleration=None, yaw_rate=None) -> Outcome:
        """An offboard setpoint (NED); invalid ones are ignored and do not refresh the stream."""
        setpoint, why = validate_setpoint(position, velocity, yaw, self.ap.t_s, acceleration, yaw_rate)
        if setpoint is None:
            return Outcome(False, f"Offboard setpoint ignored: {why}")
        self._recent = [*self._recent[-2:], setpoint]
        self._jerk, self._snap = setpoint_derivatives([sp.received_s for sp in self._recent],
                                                      [sp.acceleration_m_s2 for sp in self._recent],
                                                      self.ap.params.offboard_loss_s)
        self.setpoint = setpoint
        return Outcome(True, "")

    def take_attitude(self, attitude=None, body_rates=None, thrust: float = 0.0) -> Outcome:
        """An attitude (roll, pitch, yaw) or body-rate setpoint with a collective thrust (0 to 1)."""
        setpoint, why = validate_attitude_setpoint(attitude, body_rates, thrust, self.ap.t_s)
        if setpoint is None:
            return Outcome(False, f"Offboard setpoint ignored: {why}")
        self._recent = []  # a position stream after this one starts its derivatives afresh
        if setpoint.body_rates_rad_s is not None and (self.setpoint is None or self.setpoint.body_rates_rad_s is None):
            self._rate_attitude = self.ap.vehicle.estimate[ANGLE_INDEX]  # the rates start from here
        self.setpoint = setpoint
        return Outcome(True, "")

    def stream_live(self, t_s: float | None = None) -> bool:
        """A valid setpoint arrived less than ``offboard_loss_s`` before ``t_s`` (default: now)."""
        t_s = self.ap.t_s if t_s is None else t_s
        return self.setpoint is not None and t_s - self.setpoint.received_s < self.ap.params.offboard_loss_s

    def quiet_until(self, t_s: float) -> bool:
        """A position setpoint (with or without velocity and acceleration) and a heading, or no heading
        change, is a function of time until the stream is lost; attitude, rate, velocity-only and
        yaw-rate setpoints follow the vehicle's estimate tick by tick."""
        sp = self.setpoint
        return (sp is not None and not sp.is_attitude and sp.position_m is not None and sp.yaw_rate_rad_s is None
                and self.stream_live(t_s))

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
        is extrapolated from its arrival to now (at most ``offboard_loss_s``) with the jerk and snap of the last
        three accelerations: the flat feed-forward needs the attitude rates and accelerations they give, and a
        stream at tens of hertz would otherwise fly a staircase (:mod:`sitl.reference.held_setpoints`, the rule
        the offline flights model too).
        """
        ap, sp = self.ap, self.setpoint
        if sp is None:
            return ap.guidance.reference()
        if sp.is_attitude:
            return self._attitude_reference(sp)
        self._last_acceleration = None
        ref = np.zeros(REF_SIZE)
        dt = min(ap.t_s - sp.received_s, ap.params.offboard_loss_s)
        extrapolate_setpoint(ref, sp.position_m, sp.velocity_m_s, sp.acceleration_m_s2, self._jerk, self._snap, dt)
        if sp.position_m is None:
            velocity = np.zeros(3) if sp.velocity_m_s is None else np.asarray(sp.velocity_m_s)
            ref[R_POS:R_POS + 3] = ap.position() + velocity * ap.vehicle.dt_s
        if sp.yaw_rad is not None:
            ap.guidance.yaw_rad = sp.yaw_rad
        elif sp.yaw_rate_rad_s is not None:  # the heading turns at the rate asked for, from where it was
            ap.guidance.yaw_rad = wrap_pi(ap.guidance.yaw_rad + sp.yaw_rate_rad_s * ap.vehicle.dt_s)
            ref[R_YAW_RATE] = sp.yaw_rate_rad_s
        ref[R_YAW] = ap.guidance.yaw_rad
        return ref


    def _attitude_reference(self, sp: Setpoint) -> np.ndarray:
        """An attitude (or integrated body-rate) setpoint as the flat reference that asks for it.

        The position and velocity references are the estimate (no position or velocity feedback: the
        vehicle goes where the attitude takes it, as in PX4's offboard attitude control); the
        acceleration is what the attitude and thrust give (:func:`acceleration_of_attitude`), its
        slope since the last tick the jerk, so that the flat map asks for the attitude and its rates.
        """
        ap, v = self.ap, self.ap.vehicle
        dt = v.dt_s
        if sp.body_rates_rad_s is not None:
            rates = np.asarray(sp.body_rates_rad_s)
            self._rate_attitude = self._rate_attitude + rates * dt
            self._rate_attitude[:2] = np.clip(self._rate_attitude[:2], -ap.params.tilt_max_rad, ap.params.tilt_max_rad)
            self._rate_attitude[2] = wrap_pi(self._rate_attitude[2])
            roll, pitch, yaw = self._rate_attitude
            yaw_rate = rates[2]
        else:
            roll, pitch, yaw = sp.attitude_rad
            roll, pitch = (float(np.clip(a, -ap.params.tilt_max_rad, ap.params.tilt_max_rad)) for a in (roll, pitch))
            yaw_rate = 0.0
        specific_thrust = sp.thrust * v.thrust_max_n / v.config.vehicle.mass_kg
        velocity = v.estimate[VELOCITY_INDEX]
        # What the attitude and thrust give, less the drag, which the law adds back (so it asks for just them).
        acceleration = acceleration_of_attitude(roll, pitch, yaw, specific_thrust, v.config.vehicle.gravity_m_s2) \
            - v.drag_feedforward(velocity)
        ref = np.zeros(REF_SIZE)
        ref[R_POS:R_POS + 3] = ap.position() + velocity * dt + acceleration * (dt * dt / 2)  # a tick ahead
        ref[R_VEL:R_VEL + 3] = velocity + acceleration * dt
        ref[R_ACC:R_ACC + 3] = acceleration
        if self._last_acceleration is not None:
            ref[R_JERK:R_JERK + 3] = (acceleration - self._last_acceleration) / dt
        self._last_acceleration = acceleration
        ref[R_YAW], ref[R_YAW_RATE] = yaw, yaw_rate
        ap.guidance.yaw_rad = yaw  # the heading Hold keeps if the setpoints stop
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

    def on_armed(self) -> None:
        if self.ap.missions.items:
            self.ap.missions.armed_in_mission_mode()

    def tick(self) -> None:
        if self.ap.missions.state is MissionState.ACTIVE:
            self.ap.missions.step()
