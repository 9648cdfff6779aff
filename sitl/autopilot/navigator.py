"""The autopilot's flight modes on sim time: what reference the closed loop flies, and when modes end.

PX4 conventions (see ``shared/mavlink/CONTRACT.md`` sections 5, 12 and 13): boot in Hold, disarmed;
Takeoff climbs over the current x/y to the takeoff altitude and then holds; Land descends over the
current x/y, and the vehicle disarms ``disarm_land_s`` after touchdown; RTL climbs to the return
altitude if lower, flies home and lands; Offboard flies the latest valid setpoint and falls back to
Hold when setpoints stop; Position (POSCTL) holds position, there being no sticks in a SITL.

Every transition is a minimum-jerk path (:class:`sitl.control.trajectories.WaypointPath`) from where the
vehicle is to where the mode wants it, so the closed loop always flies a smooth, feasible reference.
All timers run on the vehicle's sim time: the same command timeline gives the same flight at any
speed-up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl.autopilot.failsafe import Failsafes
from sitl.autopilot.vehicle import Vehicle
from sitl.contract.geodesy import Home
from sitl.contract.layout import POSITION
from sitl.contract.mission_items import (
    DO_CHANGE_SPEED,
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
from sitl.contract.modes import LandedState, MissionState, Mode
from sitl.contract.offboard import setpoint_problem
from sitl.control.controller import R_ACC, R_JERK, R_POS, R_VEL, R_YAW, REF_SIZE
from sitl.control.trajectories import WaypointPath

GROUND_HOLD_DEPTH_M = 0.5
"""Landing and holding on the ground aim this far below the ground, so that thrust stays below weight."""
AIRBORNE_ALTITUDE_M = 0.3
SEVERITY_INFO = 6
"""Above this altitude (estimated) a vehicle that left the ground counts as in the air."""


@dataclass
class AutopilotParams:
    """Parameters of the mode logic (PX4 names in the comments). Units SI."""

    takeoff_altitude_m: float = 2.5         # MIS_TAKEOFF_ALT
    cruise_speed_m_s: float = 2.0           # MPC_XY_CRUISE
    climb_speed_m_s: float = 1.0            # MPC_Z_VEL_MAX_UP
    land_speed_m_s: float = 0.7             # MPC_LAND_SPEED
    accel_m_s2: float = 2.0                 # MPC_ACC_HOR
    rtl_return_altitude_m: float = 5.0      # RTL_RETURN_ALT
    acceptance_radius_m: float = 0.3        # NAV_ACC_RAD
    disarm_land_s: float = 2.0              # COM_DISARM_LAND
    disarm_preflight_s: float = 10.0        # COM_DISARM_PRFLT
    offboard_loss_s: float = 0.5            # COM_OF_LOSS_T
    gcs_loss_action: int = 1                # NAV_DLL_ACT: 0 off, 1 hold then land, 2 RTL, 3 land
    gcs_loss_s: float = 10.0                # COM_DL_LOSS_T
    gcs_loss_land_s: float = 20.0           # BIC_DLL_LAND_T: time held after a link loss before landing
    fence_action: int = 3                   # GF_ACTION: 0 none, 1 warn, 2 hold, 3 RTL, 5 land
    fence_max_radius_m: float = 0.0         # GF_MAX_HOR_DIST (0: off)
    fence_max_altitude_m: float = 0.0       # GF_MAX_VER_DIST (0: off)
    max_altitude_m: float = 120.0           # takeoff altitudes above this are refused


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


class Autopilot:
    """Mode state machine of one vehicle; :meth:`tick` advances vehicle and modes by one control period.

    Parameters
    ----------
    vehicle : Vehicle
    params : AutopilotParams, optional
    home : Home, optional
        Geodetic origin of the local frame, for mission items.
    """

    def __init__(self, vehicle: Vehicle, params: AutopilotParams | None = None, home: Home | None = None) -> None:
        self.vehicle = vehicle
        self.params = params or AutopilotParams()
        self.mode = Mode.HOLD
        self.landed_state = LandedState.ON_GROUND
        self.messages: list[str] = []
        self.severities: list[int] = []
        """MAV_SEVERITY of each message (6, INFO, unless a failsafe says otherwise)."""
        self._path: WaypointPath | None = None
        self._yaw = 0.0
        self._armed_at_s: float | None = None
        self._touchdown_s: float | None = None
        self._setpoint: Setpoint | None = None
        self._setpoint_jerk = np.zeros(3)
        self._legs: list = []
        self._descending = False
        self.home = home or Home()
        self.mission: list[MissionItem] = []
        self.mission_seq = 0
        self.mission_state = MissionState.NO_MISSION
        self.reached: list[int] = []
        """Sequence numbers of mission items completed, in order (for MISSION_ITEM_REACHED)."""
        self._item_started = False
        self._climbing = False
        self._item_target: np.ndarray | None = None
        self._hold_until: float | None = None
        self.speed_override_m_s: float | None = None
        """A DO_CHANGE_SPEED's horizontal speed (mission item or command), flown instead of MPC_XY_CRUISE
        until the mission is replaced, restarts or completes, or the vehicle disarms; the parameter
        itself is left as it was set (PX4 does the same)."""
        self._hold_here()
        self.failsafes = Failsafes(self)

    # ---------------------------------------------------------------- state
    @property
    def t_s(self) -> float:
        return self.vehicle.t_s

    @property
    def armed(self) -> bool:
        return self.vehicle.armed

    @property
    def cruise_speed_m_s(self) -> float:
        """The horizontal speed of the legs flown now: a DO_CHANGE_SPEED's, else MPC_XY_CRUISE."""
        return self.params.cruise_speed_m_s if self.speed_override_m_s is None else self.speed_override_m_s

    def change_speed(self, speed_m_s: float) -> None:
        """DO_CHANGE_SPEED (validated by the caller: 0 < speed <= MAX_SPEED_M_S)."""
        self.speed_override_m_s = float(speed_m_s)

    def _position(self) -> np.ndarray:
        """Where the autopilot believes it is (the estimate), NED."""
        return self.vehicle.estimate[list(POSITION)]

    def announce(self, message: str, severity: int = SEVERITY_INFO) -> None:
        """Queue a STATUSTEXT (MAV_SEVERITY ``severity``)."""
        self.messages.append(message)
        self.severities.append(severity)

    def _say(self, message: str) -> Outcome:
        self.announce(message)
        return Outcome(True, message)

    def _refuse(self, message: str) -> Outcome:
        self.announce(message)
        return Outcome(False, message)

    def reference(self) -> np.ndarray:
        """The flat reference (14,) the closed loop flies now."""
        if self.mode is Mode.OFFBOARD and self._setpoint is not None:
            return self._setpoint_reference()
        ref = self._path.sample_one(self.t_s)
        ref[R_YAW] = self._yaw
        return ref

    def _setpoint_reference(self) -> np.ndarray:
        """Offboard: the latest setpoint, flown as the trajectory sample it is.

        Position only: held, as PX4 holds it. With velocity (and acceleration) fed forward, the setpoint
        is extrapolated from its arrival to now (at most ``offboard_loss_s``), and the jerk is the slope of
        the last two accelerations: the flat feed-forward needs the attitude rate that jerk gives, and a
        stream at tens of hertz would otherwise fly a staircase.
        """
        sp = self._setpoint
        ref = np.zeros(REF_SIZE)
        dt = min(self.t_s - sp.received_s, self.params.offboard_loss_s)
        velocity = np.zeros(3) if sp.velocity_m_s is None else np.asarray(sp.velocity_m_s)
        acceleration = np.zeros(3) if sp.acceleration_m_s2 is None else np.asarray(sp.acceleration_m_s2)
        jerk = self._setpoint_jerk
        if sp.position_m is None:
            ref[R_POS:R_POS + 3] = self._position() + velocity * self.vehicle.dt_s
        else:
            ref[R_POS:R_POS + 3] = np.asarray(sp.position_m) + velocity * dt + acceleration * (dt**2 / 2) \
                + jerk * (dt**3 / 6)
        ref[R_VEL:R_VEL + 3] = velocity + acceleration * dt + jerk * (dt**2 / 2)
        ref[R_ACC:R_ACC + 3] = acceleration + jerk * dt
        ref[R_JERK:R_JERK + 3] = jerk
        ref[R_YAW] = self._yaw if sp.yaw_rad is None else sp.yaw_rad
        return ref

    def _fly_to(self, target: np.ndarray, speed_m_s: float, hold_s: float = 0.0) -> None:
        start = self._path.sample_one(self.t_s)[R_POS:R_POS + 3] if self._path else self._position()
        start[2] = min(start[2], 0.0)  # a reference held below the ground (to stay down) leaves from the ground
        self._path = WaypointPath([start, target], speed_m_s=speed_m_s, accel_m_s2=self.params.accel_m_s2,
                                  hold_s=[0.0, hold_s], start_time_s=self.t_s)

    def _hold_here(self) -> None:
        """Hold the current position; on the ground, aim below it so that the vehicle stays down."""
        here = self._position()
        if self.vehicle.landed:
            here[2] = GROUND_HOLD_DEPTH_M
        self._path = WaypointPath([here], start_time_s=self.t_s)

    def _path_done(self) -> bool:
        return self._path is not None and self.t_s >= self._path.end_time_s

    # ---------------------------------------------------------------- requests
    def prearm_failure(self) -> str:
        """Why an ARM command would fail now ("" when it would succeed, as it does when already armed)."""
        if self.armed:
            return ""
        if self.vehicle.crashed:
            return "vehicle crashed"
        if not self.vehicle.landed:
            return "not on the ground"
        if self.mode not in (Mode.HOLD, Mode.POSITION, Mode.MISSION, Mode.OFFBOARD):
            return f"not in mode {self.mode.name}"
        return ""

    def arm(self) -> Outcome:
        """Arm if the pre-arm checks pass (idempotent when already armed)."""
        if self.armed:
            return Outcome(True, "already armed")
        failure = self.prearm_failure()
        if failure:
            return self._refuse(f"Arming denied: {failure}")
        self._hold_here()
        self.vehicle.arm(self.reference())
        self._armed_at_s = self.t_s
        if self.mode is Mode.MISSION and self.mission:
            self.mission_state = MissionState.ACTIVE  # arming in MISSION mode starts it, as in PX4
            self._item_started = False
        return self._say("Armed")

    def disarm(self, force: bool = False, reason: str = "by request") -> Outcome:
        """Disarm; in the air only with ``force`` (MAVLink's 21196 kill)."""
        if not self.armed:
            return Outcome(True, "already disarmed")
        if not force and self.landed_state is not LandedState.ON_GROUND:
            return self._refuse("Disarming denied: not landed")
        self.vehicle.disarm()
        self.speed_override_m_s = None
        self._armed_at_s = None
        self._touchdown_s = None
        if self.mode is not Mode.MISSION:  # a finished mission stays reported as MISSION, COMPLETE
            self._enter(Mode.HOLD)
        elif self.mission_state is MissionState.ACTIVE:
            self.mission_state = MissionState.PAUSED
        self._hold_here()
        return self._say(f"Disarmed ({reason})")

    def set_mode(self, mode: Mode) -> Outcome:
        """Switch mode as DO_SET_MODE asks; refusals follow the contract (section 5)."""
        if mode is self.mode:
            return Outcome(True, "")
        if mode in (Mode.LAND, Mode.RTL, Mode.TAKEOFF) and not self.armed:
            return self._refuse(f"{mode.name.title()} denied: disarmed")
        if mode is Mode.OFFBOARD and not self.offboard_stream_live():
            return self._refuse("Offboard denied: no setpoint stream")
        if mode is Mode.TAKEOFF:
            return self.takeoff(None)
        if mode is Mode.LAND:
            return self.land()
        if mode is Mode.RTL:
            return self.return_to_launch()
        if mode is Mode.MISSION:
            return self._start_mission()
        self._enter(mode)
        self._hold_here()
        return self._say(f"Mode {mode.name}")

    def takeoff(self, altitude_m: float | None) -> Outcome:
        """Climb over the current x/y to ``altitude_m`` above home (None: the takeoff parameter)."""
        if not self.armed:
            return self._refuse("Takeoff denied: disarmed")
        altitude = self.params.takeoff_altitude_m if altitude_m is None else altitude_m
        if not math.isfinite(altitude) or not 0.5 <= altitude <= self.params.max_altitude_m:
            return self._refuse(f"Takeoff denied: altitude {altitude:g} m out of range")
        if self.mode is Mode.TAKEOFF:
            return Outcome(True, "takeoff in progress")
        here = self._position()
        self._enter(Mode.TAKEOFF)
        if self.landed_state is LandedState.ON_GROUND:
            self.landed_state = LandedState.TAKEOFF
        self._fly_to(np.array([here[0], here[1], -altitude]), self.params.climb_speed_m_s)
        return self._say(f"Takeoff to {altitude:.1f} m")

    def land(self) -> Outcome:
        """Descend over the current x/y, then disarm after touchdown."""
        if not self.armed:
            return self._refuse("Land denied: disarmed")
        if self.mode is Mode.LAND:
            return Outcome(True, "landing in progress")
        here = self._position()
        self._enter(Mode.LAND)
        if self.landed_state is not LandedState.ON_GROUND:
            self.landed_state = LandedState.LANDING
        self._fly_to(np.array([here[0], here[1], GROUND_HOLD_DEPTH_M]), self.params.land_speed_m_s)
        return self._say("Landing")

    def return_to_launch(self, ceiling_m: float | None = None) -> Outcome:
        """Climb to the return altitude if lower (never above ``ceiling_m``), fly home, land."""
        if not self.armed:
            return self._refuse("RTL denied: disarmed")
        if self.mode is Mode.RTL:
            return Outcome(True, "returning")
        self._enter(Mode.RTL)
        self._fly_legs(self._return_legs(0.0, 0.0, ceiling_m))
        return self._say("Returning to launch")

    def _return_legs(self, north: float, east: float, ceiling_m: float | None = None) -> list:
        """Climb over here to the return altitude (if lower), cruise over (north, east), land there."""
        here = self._position()
        altitude = max(-here[2], self.params.rtl_return_altitude_m)
        down = -(altitude if ceiling_m is None else min(altitude, ceiling_m))
        return [(np.array([here[0], here[1], down]), self.params.climb_speed_m_s, False),
                (np.array([north, east, down]), self.cruise_speed_m_s, False),
                (np.array([north, east, GROUND_HOLD_DEPTH_M]), self.params.land_speed_m_s, True)]

    def _fly_legs(self, legs: list) -> None:
        """Fly ``(target, speed, descending)`` legs one after the other (RTL, mission RTL and LAND items)."""
        self._legs = list(legs)
        self._next_leg()

    def _next_leg(self) -> None:
        target, speed, self._descending = self._legs.pop(0)
        if self._descending and self.landed_state is not LandedState.ON_GROUND:
            self.landed_state = LandedState.LANDING
        self._fly_to(target, speed)

    def _legs_done(self) -> bool:
        """Start the next leg when the current one is flown; True once the descent has touched down."""
        if self._descending and self.landed_state is LandedState.ON_GROUND:
            return True  # the descent aims below the ground: touchdown ends it
        if not self._path_done():
            return False
        if self._legs:
            self._next_leg()
            return False
        return self.landed_state is LandedState.ON_GROUND

    def offboard_setpoint(self, position=None, velocity=None, yaw=None, acceleration=None) -> Outcome:
        """Take an offboard setpoint (NED); invalid ones are ignored and do not refresh the stream."""
        setpoint, why = validate_setpoint(position, velocity, yaw, self.t_s, acceleration)
        if setpoint is None:
            return Outcome(False, f"Offboard setpoint ignored: {why}")
        self._setpoint_jerk = _jerk_between(self._setpoint, setpoint, self.params.offboard_loss_s)
        self._setpoint = setpoint
        return Outcome(True, "")

    def offboard_stream_live(self) -> bool:
        """A valid setpoint arrived less than ``offboard_loss_s`` ago."""
        return self._setpoint is not None and self.t_s - self._setpoint.received_s < self.params.offboard_loss_s


    # ---------------------------------------------------------------- missions
    def _enter(self, mode: Mode) -> None:
        """Change mode; leaving an active mission pauses it (contract section 10.5)."""
        if self.mode is Mode.MISSION and mode is not Mode.MISSION and self.mission_state is MissionState.ACTIVE:
            self.mission_state = MissionState.PAUSED
        self.mode = mode

    def set_mission(self, items: list[MissionItem]) -> None:
        """Replace the mission (after a complete upload); a mission being flown restarts at item 0."""
        self.mission = list(items)
        self.mission_seq = 0
        self.speed_override_m_s = None
        self._item_started = False
        flying = self.mode is Mode.MISSION and self.mission_state is MissionState.ACTIVE
        self.mission_state = MissionState.NOT_STARTED if items else MissionState.NO_MISSION
        if flying and items:
            self.mission_state = MissionState.ACTIVE
        elif flying:
            self._enter(Mode.HOLD)
            self._hold_here()

    def set_current_item(self, seq: int) -> bool:
        """DO_SET_MISSION_CURRENT; a complete mission becomes not started."""
        if not 0 <= seq < len(self.mission):
            return False
        self.mission_seq = seq
        self._item_started = False
        if self.mission_state is MissionState.COMPLETE:
            self.mission_state = MissionState.NOT_STARTED
        return True

    def _start_mission(self) -> Outcome:
        if not self.mission:
            return self._refuse("Mission denied: no mission stored")
        if not self.armed and not self.vehicle.landed:
            return self._refuse("Mission denied: not armed")
        if self.mission_state is MissionState.COMPLETE:
            self.mission_seq = 0
            self.speed_override_m_s = None
        self._enter(Mode.MISSION)
        self.mission_state = MissionState.ACTIVE if self.armed else MissionState.NOT_STARTED
        self._item_started = False
        self._hold_here()
        return self._say("Mission started" if self.armed else "Mode MISSION")

    def _mission_step(self) -> None:
        if self.mission_seq >= len(self.mission):
            self._mission_complete()
            return
        item = self.mission[self.mission_seq]
        if self._climbing:
            if not self._path_done():
                return
            self._climbing = False
        if not self._item_started:
            self._begin_item(item)
            return
        if self._item_done(item):
            self.reached.append(item.seq)
            self.mission_seq += 1
            self._item_started = False
            if self.mission_seq >= len(self.mission):
                self._mission_complete()

    def _mission_complete(self) -> None:
        if self.mission_state is not MissionState.COMPLETE:
            self.mission_state = MissionState.COMPLETE
            self.speed_override_m_s = None
            self.mission_seq = max(len(self.mission) - 1, 0)
            if self.landed_state is not LandedState.ON_GROUND:
                self._hold_here()
            self._say("Mission complete")

    def _begin_item(self, item: MissionItem) -> None:
        self._item_started = True
        self._hold_until = None
        here = self._position()
        on_ground = self.landed_state is LandedState.ON_GROUND
        if on_ground and item.command in POSITIONAL and item.command not in (NAV_TAKEOFF, NAV_LAND):
            # Started on the ground: climb over here to the item's altitude first (PX4), then fly it.
            target = item_target(item, self.home, tuple(here))
            self.landed_state = LandedState.TAKEOFF
            self._fly_to(np.array([here[0], here[1], target[2]]), self.params.climb_speed_m_s)
            self._climbing = True
            self._item_started = False
            return
        if on_ground and item.command == NAV_TAKEOFF:
            self.landed_state = LandedState.TAKEOFF
        if item.command == NAV_TAKEOFF:
            target = item_target(item, self.home, tuple(here))
            self._item_target = np.array([here[0], here[1], target[2]])
            self._fly_to(self._item_target, self.params.climb_speed_m_s)
        elif item.command in (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM):
            self._item_target = np.array(item_target(item, self.home, tuple(here)))
            self._fly_to(self._item_target, self.cruise_speed_m_s)
        elif item.command == NAV_LAND:
            north, east, _ = item_target(item, self.home, tuple(here))
            self._fly_legs([(np.array([north, east, here[2]]), self.cruise_speed_m_s, False),
                            (np.array([north, east, GROUND_HOLD_DEPTH_M]), self.params.land_speed_m_s, True)])
        elif item.command == NAV_RETURN_TO_LAUNCH:
            self._fly_legs(self._return_legs(0.0, 0.0))
        else:
            if item.command == DO_CHANGE_SPEED and item.param2 > 0:
                self.change_speed(item.param2)
            self._item_target = None

    def _item_done(self, item: MissionItem) -> bool:
        if item.command in (NAV_LAND, NAV_RETURN_TO_LAUNCH):
            return self._legs_done()
        if self._item_target is None:
            return True  # DO_ items and items the vehicle cannot execute
        if not self._path_done():
            return False
        radius = item.param2 if item.command == NAV_WAYPOINT and item.param2 > 0 else self.params.acceptance_radius_m
        if np.linalg.norm(self._position() - self._item_target) > radius:
            return False
        if item.command == NAV_LOITER_UNLIM:
            return False
        hold = item.param1 if item.command in (NAV_WAYPOINT, NAV_LOITER_TIME) and item.param1 > 0 else 0.0
        if self._hold_until is None:
            self._hold_until = self.t_s + hold
        return self.t_s >= self._hold_until

    # ---------------------------------------------------------------- time
    def tick(self) -> None:
        """Advance the vehicle one control period and the mode logic with it."""
        self.vehicle.step(self.reference())
        self._update_landed_state()
        if self.mode is Mode.OFFBOARD and not self.offboard_stream_live():
            self._enter(Mode.HOLD)
            self._hold_here()
            self._say("Failsafe: offboard setpoints lost, holding")
        elif self.mode is Mode.TAKEOFF and self._path_done():
            self._enter(Mode.HOLD)
            self._say("Takeoff complete")
        elif self.mode is Mode.RTL:
            self._legs_done()
        elif self.mode is Mode.MISSION and self.mission_state is MissionState.ACTIVE:
            self._mission_step()
        self.failsafes.check()
        self._auto_disarm()

    def _update_landed_state(self) -> None:
        on_ground = self.vehicle.landed
        if on_ground and self.landed_state in (LandedState.IN_AIR, LandedState.LANDING):
            self.landed_state = LandedState.ON_GROUND
            self._touchdown_s = self.t_s
            self._say("Landed")
        elif not on_ground and self.landed_state in (LandedState.ON_GROUND, LandedState.TAKEOFF) \
                and -self._position()[2] > AIRBORNE_ALTITUDE_M:
            self.landed_state = LandedState.IN_AIR
            self._touchdown_s = None

    def _auto_disarm(self) -> None:
        if not self.armed:
            return
        if self._touchdown_s is not None and self.t_s - self._touchdown_s >= self.params.disarm_land_s:
            self.disarm(reason="landed")
        elif self.landed_state is LandedState.ON_GROUND and self._touchdown_s is None \
                and self._armed_at_s is not None and self.t_s - self._armed_at_s >= self.params.disarm_preflight_s:
            self.disarm(reason="no takeoff")
