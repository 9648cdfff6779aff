"""The autopilot on sim time: arming, the mode in charge, landed state and auto-disarm.

Like PX4's commander and navigator: :class:`Autopilot` owns what every mode shares (arming, the landed
state, announcements, auto-disarm) and hands the reference to the mode in charge, one small class per
mode (:mod:`sitl.autopilot.flight_modes`). The pre-arm checks live in :mod:`sitl.autopilot.arming_checks`,
the landed state and the auto-disarm timers in :mod:`sitl.autopilot.land_detector`; missions have an
executor of their own (:mod:`sitl.autopilot.mission_executor`), paths a guidance
(:mod:`sitl.autopilot.guidance`), and the failsafes (:mod:`sitl.autopilot.failsafe`) act through one narrow
call, :meth:`Autopilot.request_mode`.
Boot in Hold, disarmed. All timers run on the vehicle's sim time: the same command timeline gives the
same flight at any speed-up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from sitl.autopilot.arming_checks import prearm_failure
from sitl.autopilot.calibration import Calibration
from sitl.autopilot.failsafe import SEVERITY_CRITICAL, Failsafes
from sitl.autopilot.flight_modes import (
    Altitude,
    FlightMode,
    Hold,
    Land,
    MissionMode,
    Offboard,
    Orbit,
    Outcome,
    Position,
    ReturnToLaunch,
    Takeoff,
)
from sitl.autopilot.follow_target import FollowTarget
from sitl.autopilot.geofence import Geofence, rally_points
from sitl.autopilot.guidance import Guidance
from sitl.autopilot.land_detector import LandDetector
from sitl.autopilot.mission_executor import MissionExecutor
from sitl.autopilot.sticks import JOYSTICK, RC, StickInput, source_refused
from sitl.contract.geodesy import Home
from sitl.contract.layout import POSITION, R_POS, Z
from sitl.contract.mission_items import MissionItem
from sitl.contract.modes import LandedState, MissionState, Mode
from sitl.contract.offboard import position_problem
from sitl.contract.parameters import MAX_ALTITUDE_M, default
from sitl.sim.vehicle import Vehicle

POSITION_INDEX = np.array(POSITION)
"""Where north, east and down sit in the state (indexing with an array, not a new list every tick)."""
SEVERITY_INFO = 6


@dataclass
class AutopilotParams:
    """Parameters of the mode logic, SI units. Each field but ``max_altitude_m`` is a parameter: its PX4 name,
    range, unit and default are declared in :mod:`sitl.contract.parameters` (``autopilot.<field>``)."""

    takeoff_altitude_m: float = default("MIS_TAKEOFF_ALT")
    cruise_speed_m_s: float = default("MPC_XY_CRUISE")
    climb_speed_m_s: float = default("MPC_Z_VEL_MAX_UP")
    land_speed_m_s: float = default("MPC_LAND_SPEED")
    accel_m_s2: float = default("MPC_ACC_HOR")
    rtl_return_altitude_m: float = default("RTL_RETURN_ALT")
    acceptance_radius_m: float = default("NAV_ACC_RAD")
    disarm_land_s: float = default("COM_DISARM_LAND")
    disarm_preflight_s: float = default("COM_DISARM_PRFLT")
    offboard_loss_s: float = default("COM_OF_LOSS_T")
    gcs_loss_action: int = default("NAV_DLL_ACT")
    gcs_loss_s: float = default("COM_DL_LOSS_T")
    gcs_loss_land_s: float = default("BIC_DLL_LAND_T")
    fence_action: int = default("GF_ACTION")
    fence_max_radius_m: float = default("GF_MAX_HOR_DIST")
    fence_max_altitude_m: float = default("GF_MAX_VER_DIST")
    max_altitude_m: float = MAX_ALTITUDE_M
    """Takeoff, RTL and reposition altitudes above this are refused [m]."""
    descent_speed_m_s: float = default("MPC_Z_VEL_MAX_DN")
    manual_speed_m_s: float = default("MPC_VEL_MANUAL")
    manual_tilt_max_rad: float = default("MPC_MAN_TILT_MAX")
    manual_yaw_rate_rad_s: float = default("MPC_MAN_Y_MAX")
    stick_dead_zone: float = default("MPC_HOLD_DZ")
    tilt_max_rad: float = default("MPC_TILTMAX_AIR")
    rc_loss_s: float = default("COM_RC_LOSS_T")
    rc_loss_action: int = default("NAV_RCL_ACT")
    max_speed_m_s: float = default("MPC_XY_VEL_MAX")
    battery_low: float = default("BAT_LOW_THR")
    battery_critical: float = default("BAT_CRIT_THR")
    battery_emergency: float = default("BAT_EMERGEN_THR")
    failure_injection: int = default("SYS_FAILURE_EN")
    low_battery_action: int = default("COM_LOW_BAT_ACT")
    follow_height_m: float = default("FLW_TGT_HT")
    follow_distance_m: float = default("FLW_TGT_DST")
    follow_angle_deg: float = default("FLW_TGT_FA")
    follow_responsiveness: float = default("FLW_TGT_RS")
    follow_altitude_mode: int = default("FLW_TGT_ALT_M")
    follow_max_speed_m_s: float = default("FLW_TGT_MAX_VEL")
    rc_in_mode: int = default("COM_RC_IN_MODE")
    log_mode: int = default("SDLOG_MODE")
    cal_gyro_x_off: float = default("CAL_GYRO0_XOFF")
    cal_gyro_y_off: float = default("CAL_GYRO0_YOFF")
    cal_gyro_z_off: float = default("CAL_GYRO0_ZOFF")
    cal_acc_x_off: float = default("CAL_ACC0_XOFF")
    cal_acc_y_off: float = default("CAL_ACC0_YOFF")
    cal_acc_z_off: float = default("CAL_ACC0_ZOFF")
    cal_acc_x_scale: float = default("CAL_ACC0_XSCALE")
    cal_acc_y_scale: float = default("CAL_ACC0_YSCALE")
    cal_acc_z_scale: float = default("CAL_ACC0_ZSCALE")
    cal_mag_x_off: float = default("CAL_MAG0_XOFF")
    cal_mag_y_off: float = default("CAL_MAG0_YOFF")
    cal_mag_z_off: float = default("CAL_MAG0_ZOFF")
    cal_mag_x_scale: float = default("CAL_MAG0_XSCALE")
    cal_mag_y_scale: float = default("CAL_MAG0_YSCALE")
    cal_mag_z_scale: float = default("CAL_MAG0_ZSCALE")
    board_x_off_deg: float = default("SENS_BOARD_X_OFF")
    board_y_off_deg: float = default("SENS_BOARD_Y_OFF")
    rc_map_roll: int = default("RC_MAP_ROLL")
    rc_map_pitch: int = default("RC_MAP_PITCH")
    rc_map_yaw: int = default("RC_MAP_YAW")
    rc_map_throttle: int = default("RC_MAP_THROTTLE")


class Autopilot:
    """The autopilot of one vehicle; :meth:`tick` advances vehicle and modes by one control period.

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
        self.home = home or Home()
        self.mode = Mode.HOLD
        self.land_detector = LandDetector(self.params)
        self.messages: list[str] = []
        self.severities: list[int] = []
        """MAV_SEVERITY of each message (6, INFO, unless a failsafe says otherwise)."""
        self.guidance = Guidance(self)
        self.missions = MissionExecutor(self)
        self.offboard = Offboard(self)
        self.sticks = StickInput(self.params)
        self.terminated = False
        """A flight termination happened (latched until the vehicle reboots)."""
        self.rally_points: list[tuple[float, float]] = []
        """Rally points (north, east) [m]; RTL goes to the nearest when it is closer than home."""
        self.geofence = Geofence([], self.home)
        """The uploaded fence (mission type 1), enforced by the geofence failsafe."""
        self.home_ned = np.zeros(3)
        """Home in the local frame (DO_SET_HOME moves it; the local frame's origin stays)."""
        self.modes: dict[Mode, FlightMode] = {
            Mode.HOLD: Hold(self), Mode.POSITION: Position(self), Mode.ALTITUDE: Altitude(self),
            Mode.ORBIT: Orbit(self), Mode.TAKEOFF: Takeoff(self), Mode.LAND: Land(self),
            Mode.RTL: ReturnToLaunch(self), Mode.OFFBOARD: self.offboard, Mode.MISSION: MissionMode(self),
            Mode.FOLLOW: FollowTarget(self)}
        self.guidance.hold_here()
        self.failsafes = Failsafes(self)
        self.calibration = Calibration(self)

    # ---------------------------------------------------------------- state
    @property
    def t_s(self) -> float:
        return self.vehicle.t_s

    @property
    def armed(self) -> bool:
        return self.vehicle.armed

    def position(self) -> np.ndarray:
        """Where the autopilot believes it is (the estimate), NED [north, east, down]."""
        return self.vehicle.estimate[POSITION_INDEX]

    @property
    def cruise_speed_m_s(self) -> float:
        """The horizontal speed of the legs flown now: a DO_CHANGE_SPEED's, else MPC_XY_CRUISE."""
        override = self.missions.speed_override_m_s
        return self.params.cruise_speed_m_s if override is None else override

    @property
    def landed_state(self) -> LandedState:
        """MAVLink's landed state (:class:`~sitl.autopilot.land_detector.LandDetector`; the modes set the
        takeoff and landing states)."""
        return self.land_detector.state

    @landed_state.setter
    def landed_state(self, value: LandedState) -> None:
        self.land_detector.state = value

    def announce(self, message: str, severity: int = SEVERITY_INFO) -> None:
        """Queue a STATUSTEXT (MAV_SEVERITY ``severity``)."""
        self.messages.append(message)
        self.severities.append(severity)

    def say(self, message: str) -> Outcome:
        self.announce(message)
        return Outcome(True, message)

    def refuse(self, message: str) -> Outcome:
        self.announce(message)
        return Outcome(False, message)

    def reference(self) -> np.ndarray:
        """The flat reference (14,) the closed loop flies now."""
        return self.modes[self.mode].reference()

    def switch(self, mode: Mode) -> None:
        """Make ``mode`` the mode in charge (the modes' own bookkeeping; requests go through :meth:`set_mode`).

        Leaving an active mission pauses it (as PX4 does).
        """
        if self.mode is Mode.MISSION and mode is not Mode.MISSION:
            self.missions.pause()
        self.mode = mode

    # ---------------------------------------------------------------- requests
    def arm(self) -> Outcome:
        """Arm if the pre-arm checks pass (idempotent when already armed)."""
        if self.armed:
            return Outcome(True, "already armed")
        failure = prearm_failure(self)
        if failure:
            return self.refuse(f"Arming denied: {failure}")
        self.guidance.hold_here()
        self.vehicle.arm(self.reference())
        self.land_detector.armed(self.t_s)
        outcome = self.say("Armed")
        self.modes[self.mode].on_armed()
        return outcome

    def disarm(self, force: bool = False, reason: str = "by request") -> Outcome:
        """Disarm; in the air only with ``force`` (MAVLink's 21196 kill)."""
        if not self.armed:
            return Outcome(True, "already disarmed")
        if not force and self.landed_state is not LandedState.ON_GROUND:
            return self.refuse("Disarming denied: not landed")
        self.vehicle.disarm()
        self.missions.speed_override_m_s = None
        self.land_detector.disarmed()
        if self.mode is not Mode.MISSION:  # a finished mission stays reported as MISSION, COMPLETE
            self.switch(Mode.HOLD)
        else:
            self.missions.pause()
        self.guidance.hold_here()
        return self.say(f"Disarmed ({reason})")

    def setpoint_position(self) -> np.ndarray:
        """The point the mode is flying to (NED): the end of the guidance path in the modes that fly one, the
        reference itself in the others (sticks, offboard, orbit, follow)."""
        if type(self.modes[self.mode]).reference is FlightMode.reference:
            return self.guidance.target()
        return self.reference()[R_POS:R_POS + 3].copy()

    def orbit_status(self) -> tuple[np.ndarray, float] | None:
        """The circle being orbited (centre NED, radius [m], + clockwise), or None when not in Orbit."""
        orbit = self.modes[Mode.ORBIT]
        if self.mode is not Mode.ORBIT or orbit.centre_ned is None:
            return None
        return orbit.centre_ned.copy(), math.copysign(orbit.radius_m, orbit.speed_m_s or 1.0)

    def gripper(self, release: bool) -> Outcome:
        """DO_GRIPPER (and actuator 1 of DO_SET_ACTUATOR): the payload's gripper releases the payload or
        holds it again, as ``BIC_PAYLOAD`` 0 / 1 does, in flight too (the gains do not change: the payload is
        a disturbance the flight controller rejects)."""
        v = self.vehicle
        if v.payload.attached != release:
            return Outcome(True, "")  # already so
        v.set_payload(replace(v.payload, attached=not release))
        return self.say("Payload released" if release else "Payload held")

    def set_roi(self, roi_ned: np.ndarray | None) -> Outcome:
        """DO_SET_ROI_LOCATION / DO_SET_ROI_NONE: in the modes that fly the guidance path (Hold, Mission,
        Takeoff, Land, RTL) the heading points at the ROI, as PX4's navigator points it in its auto modes."""
        self.guidance.set_roi(roi_ned)
        if roi_ned is None:
            return self.say("ROI cleared")
        return self.say(f"ROI at {roi_ned[0]:.1f} {roi_ned[1]:.1f} m")

    def follow_target_report(self, position_ned, velocity_ned=None) -> None:
        """A FOLLOW_TARGET's target position (NED) and velocity (None: not reported), for Follow mode."""
        self.modes[Mode.FOLLOW].report(position_ned, velocity_ned)

    def terminate(self) -> Outcome:
        """DO_FLIGHTTERMINATION (MAVSDK's ``action.terminate()``): the motors stop at once, in the air too, and
        stay stopped; arming is refused until the vehicle reboots, as PX4's flight termination is latched."""
        self.terminated = True
        if self.armed:
            self.disarm(force=True, reason="flight termination")
        self.announce("Flight termination active", SEVERITY_CRITICAL)
        return Outcome(True, "Flight termination active")

    def set_mode(self, mode: Mode) -> Outcome:
        """Switch mode as DO_SET_MODE asks; refusals follow the contract (section 5)."""
        if mode is self.mode:
            return Outcome(True, "")
        if mode in (Mode.LAND, Mode.RTL) and not self.armed:
            return self.refuse(f"{mode.name.title()} denied: disarmed")
        return self.modes[mode].enter()

    def request_mode(self, mode: Mode, reason: str, severity: int, ceiling_m: float | None = None) -> Outcome:
        """A failsafe's one call: announce ``reason`` and ask for ``mode`` (RTL below ``ceiling_m``)."""
        self.announce(reason, severity)
        if mode is Mode.RTL:
            return self.return_to_launch(ceiling_m)
        if mode is Mode.LAND:
            return self.land()
        return self.set_mode(mode)

    def takeoff(self, altitude_m: float | None) -> Outcome:
        """Climb over the current x/y to ``altitude_m`` above home (None: the takeoff parameter)."""
        return self.modes[Mode.TAKEOFF].enter(altitude_m)

    def land(self) -> Outcome:
        """Descend over the current x/y, then disarm after touchdown."""
        return self.modes[Mode.LAND].enter()

    def return_to_launch(self, ceiling_m: float | None = None) -> Outcome:
        """Climb to the return altitude if lower (never above ``ceiling_m``), fly home, land."""
        return self.modes[Mode.RTL].enter(ceiling_m)

    def flying(self) -> bool:
        return self.armed and self.landed_state in (LandedState.IN_AIR, LandedState.TAKEOFF)

    def reposition(self, north=None, east=None, down=None, speed_m_s=None, yaw_rad=None,
                   change_mode: bool = True) -> Outcome:
        """DO_REPOSITION / DO_CHANGE_ALTITUDE: fly to a point and hold there (PX4's Hold).

        ``None`` keeps a coordinate: that of the point held when already holding, else where the
        vehicle is. Without ``change_mode`` the command acts only in Hold (as in PX4). ``speed_m_s``
        None is the cruise speed.
        """
        if not self.flying():
            return self.refuse("Reposition denied: not flying")
        if not change_mode and self.mode is not Mode.HOLD:
            return self.refuse(f"Reposition denied: in {self.mode.name}, not HOLD")
        keep = self.guidance.target() if self.mode is Mode.HOLD else self.position()
        target = np.array([keep[0] if north is None else north, keep[1] if east is None else east,
                           keep[2] if down is None else down])
        if -target[2] > self.params.max_altitude_m or target[2] > 0.0:
            return self.refuse(f"Reposition denied: altitude {-target[2]:.1f} m out of range")
        if position_problem(target):  # the offboard setpoints' range: 1 km from home
            return self.refuse("Reposition denied: too far from home")
        speed = self.cruise_speed_m_s if speed_m_s is None else speed_m_s
        return self.modes[Mode.HOLD].reposition(target, speed, yaw_rad)

    def orbit(self, centre_ned, radius_m: float, speed_m_s: float, yaw_behaviour: int, turns: float) -> Outcome:
        """DO_ORBIT about ``centre_ned`` (its fields validated by the caller; the centre must lie within
        the offboard setpoints' range, 1 km from home)."""
        if position_problem(centre_ned):
            return self.refuse("Orbit denied: centre too far from home")
        return self.modes[Mode.ORBIT].enter(centre_ned, radius_m, speed_m_s, yaw_behaviour, turns)

    def manual_control(self, x: float, y: float, z: float, r: float, source: str = JOYSTICK) -> Outcome:
        """Sticks as MANUAL_CONTROL's axes (flown in Position and Altitude modes), from the joystick or the RC
        transmitter (:mod:`sitl.autopilot.sticks`), if ``COM_RC_IN_MODE`` takes that source."""
        refused = source_refused(source, self.params.rc_in_mode)
        if refused:
            return Outcome(False, f"Manual control ignored: {refused}")
        first = not self.sticks.seen
        why = self.sticks.take(x, y, z, r, self.t_s)
        if why:
            return Outcome(False, f"Manual control ignored: {why}")
        if first:
            self.announce("Manual control input received")
        self.failsafes.sticks_received()
        return Outcome(True, "")

    def rc_override(self, msg) -> Outcome:
        """RC_CHANNELS_OVERRIDE: the transmitter's channels, flown as sticks by ``RC_MAP_*``."""
        refused = source_refused(RC, self.params.rc_in_mode)
        if refused:
            return Outcome(False, f"RC input ignored: {refused}")
        axes = self.sticks.take_rc(msg, self.t_s)
        if isinstance(axes, str):
            return Outcome(False, f"RC input ignored: {axes}")
        return self.manual_control(*axes, source=RC)

    def offboard_setpoint(self, position=None, velocity=None, yaw=None, acceleration=None, yaw_rate=None) -> Outcome:
        """Take an offboard setpoint (NED); invalid ones are ignored and do not refresh the stream."""
        return self.offboard.take(position, velocity, yaw, acceleration, yaw_rate)

    def offboard_attitude(self, attitude=None, body_rates=None, thrust: float = 0.0) -> Outcome:
        """Take an attitude (roll, pitch, yaw) or body-rate setpoint with a collective thrust in [0, 1]."""
        return self.offboard.take_attitude(attitude, body_rates, thrust)

    def change_speed(self, speed_m_s: float) -> None:
        """DO_CHANGE_SPEED (validated by the caller: 0 < speed <= MAX_SPEED_M_S)."""
        self.missions.speed_override_m_s = float(speed_m_s)

    def set_mission(self, items: list[MissionItem]) -> None:
        """Replace the mission (after a complete upload); a mission being flown restarts at item 0."""
        flying = self.mode is Mode.MISSION and self.missions.state is MissionState.ACTIVE
        self.missions.replace(items, flying)
        if flying and not items:
            self.switch(Mode.HOLD)
            self.guidance.hold_here()

    def set_fence(self, items: list[MissionItem]) -> None:
        """A complete, validated fence list (:func:`sitl.autopilot.geofence.check_fence`) replaces the fence."""
        self.geofence = Geofence(items, self.home)

    def set_rally(self, items: list[MissionItem]) -> None:
        """A complete, validated rally list replaces the rally points."""
        self.rally_points = rally_points(items, self.home)

    def set_current_item(self, seq: int) -> bool:
        """DO_SET_MISSION_CURRENT; a complete mission becomes not started."""
        return self.missions.set_current(seq)

    # ---------------------------------------------------------------- time
    def tick(self) -> None:
        """Advance the vehicle one control period and the mode logic with it."""
        self.advance(1)

    def advance(self, n: int) -> int:
        """Advance up to ``n`` control periods as one block (``n`` from :meth:`block_ticks`); returns the
        ticks run. The references of the block's ticks are asked for first, one tick at a time and in
        order, as the ticks would ask; the vehicle runs them in one call (ending early where a tick
        lands, takes off, crashes or breaks the estimate); the mode logic and the failsafes run after
        the last tick, having nothing to do at the others. The same flight as ``n`` calls of :meth:`tick`."""
        v = self.vehicle
        if n == 1:
            v.step(self.reference())
        else:
            refs, first = v.block_refs, v.ticks
            if self.modes[self.mode].steady(self.t_s):
                refs[:n] = self.reference()
            else:
                try:
                    for i in range(n):
                        v.ticks = first + i  # the time the reference is asked at: that tick's
                        refs[i] = self.reference()
                finally:
                    v.ticks = first
            n = v.advance(refs, n)
        self._update_landed_state()
        self.modes[self.mode].tick()
        self.failsafes.check()
        self._auto_disarm()
        self.calibration.tick()
        return n

    def block_ticks(self, limit: int) -> int:
        """How many of the next ``limit`` ticks may run as one block (at least 1): as many as the mode, the
        landed-state logic, the failsafes and the auto-disarm have nothing to do at the ticks before the
        block's last (their timeouts are monotonic in time: a binary search finds the last quiet one)."""
        if limit <= 1:
            return 1
        if self._quiet_until(limit):
            return limit
        if not self._quiet_until(2):
            return 1
        quiet, loud = 2, limit
        while loud - quiet > 1:
            middle = (quiet + loud) // 2
            quiet, loud = (middle, loud) if self._quiet_until(middle) else (quiet, middle)
        return quiet

    def _quiet_until(self, n: int) -> bool:
        """Nothing to do at the end of each of the next ``n - 1`` ticks (the checks before a block's last)."""
        t = (self.vehicle.ticks + n - 1) * self.vehicle.dt_s  # the end of the n-1st tick, as t_s will read then
        return (not self.calibration.active and self.modes[self.mode].quiet_until(t)
                and self.land_detector.quiet(self.vehicle.landed)
                and not self.land_detector.disarm_due(self.armed, t) and self.failsafes.quiet_until(t))

    def _update_landed_state(self) -> None:
        if self.land_detector.update(self.vehicle.landed, -self.vehicle.estimate[Z], self.t_s):
            self.say("Landed")

    def _auto_disarm(self) -> None:
        why = self.land_detector.disarm_due(self.armed, self.t_s)
        if why:
            self.disarm(reason=why)
