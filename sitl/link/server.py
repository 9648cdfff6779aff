"""The vehicle's MAVLink services: heartbeat and modes, commands, offboard setpoints, sticks, telemetry streams.

Follows ``shared/mavlink/CONTRACT.md`` (PX4 conventions). Replies go to the sender's address on the
link the request came on; streams go to every link's remote and peers. Stream periods are sim time (a
log of a run is the same at any speed-up); the heartbeat is also sent at least once a second of wall
time, so that clients never see a silent vehicle while the simulation is slow or paused.

Ground stations' heartbeats (MAV_TYPE_GCS) feed the link-loss failsafe (:mod:`sitl.autopilot.failsafe`).
"""

from __future__ import annotations

import heapq
import logging
import math
import time
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from sitl.autopilot.failsafe import UNIT_NAMES
from sitl.autopilot.guidance import wrap_pi
from sitl.autopilot.navigator import Autopilot
from sitl.autopilot.parameter_table import ParameterTable
from sitl.contract import offboard
from sitl.contract.faults import FaultLog
from sitl.contract.fields import param_int
from sitl.contract.geodesy import Home
from sitl.contract.layout import (
    PITCH,
    PITCH_RATE,
    R_ACC,
    R_POS,
    R_VEL,
    R_YAW,
    ROLL,
    ROLL_RATE,
    VX,
    VY,
    VZ,
    YAW,
    YAW_RATE,
    X,
    Y,
    Z,
)
from sitl.contract.mission_items import INT32_MAX, MAX_SPEED_M_S
from sitl.contract.modes import Mode
from sitl.contract.status_bits import SATURATED
from sitl.link.clock import DUE_TOLERANCE_S, ticks_until
from sitl.link.mission_protocol import MissionService
from sitl.link.pacing import Pacing
from sitl.link.param_protocol import ParamService
from sitl.link.signing import SigningPolicy
from sitl.link.udp import UdpLink
from sitl.model import failures
from sitl.model.wind import dryden_scales

log = logging.getLogger("bicopter-sitl")
MAV_TYPE_QUADROTOR = 2
MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_STATE_STANDBY, MAV_STATE_ACTIVE = 3, 4
UINT16_MAX, INT16_MAX = 65535, 32767
HEALTH_BITS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO, mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
               mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG, mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
               mavlink.MAV_SYS_STATUS_SENSOR_GPS, *(mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS,) * 4)
"""SYS_STATUS health bit of each unit of :mod:`sitl.model.failures` (U_*); rotors and servos share one."""
FAILURE_TYPE_NAMES = ("ok", "off", "stuck", "garbage", "wrong", "slow", "delayed", "intermittent")


def failure_units(unit: int, instance: int) -> tuple[int, ...]:
    """Our units (U_*) for a MAV_CMD_INJECT_FAILURE unit and instance (0: all; motors and servos 1 right, 2 left);
    () for a unit this vehicle does not have."""
    sensors = {mavlink.FAILURE_UNIT_SENSOR_GYRO: failures.U_GYRO, mavlink.FAILURE_UNIT_SENSOR_ACCEL: failures.U_ACCEL,
               mavlink.FAILURE_UNIT_SENSOR_MAG: failures.U_MAG, mavlink.FAILURE_UNIT_SENSOR_BARO: failures.U_BARO,
               mavlink.FAILURE_UNIT_SENSOR_GPS: failures.U_GPS}
    if unit in sensors:
        return (sensors[unit],) if instance in (0, 1) else ()
    pairs = {mavlink.FAILURE_UNIT_SYSTEM_MOTOR: (failures.U_MOTOR_RIGHT, failures.U_MOTOR_LEFT),
             mavlink.FAILURE_UNIT_SYSTEM_SERVO: (failures.U_SERVO_RIGHT, failures.U_SERVO_LEFT)}
    if unit in pairs and instance <= 2:
        return pairs[unit] if instance == 0 else (pairs[unit][instance - 1],)
    return ()
SENSORS_PRESENT = 0x1220FC2F
SENSORS_HEALTH_OK = SENSORS_PRESENT | 0x100000  # plus GEOFENCE, health only (contract section 7)
PREARM_CHECK = 0x10000000
CAPABILITIES = (0x8000 | 0x4000 | 0x2000 | 0x100 | 0x80 | 0x40 | 0x8 | 0x4)
"""MAV_PROTOCOL_CAPABILITY: MISSION_RALLY, MISSION_FENCE, MAVLINK2, SET_POSITION_TARGET_GLOBAL_INT,
SET_POSITION_TARGET_LOCAL_NED, SET_ATTITUDE_TARGET, COMMAND_INT, MISSION_INT (QGroundControl downloads
fence and rally lists only from a vehicle that announces them)."""
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255
FORCE_DISARM_MAGIC = 21196
ACTUATOR_CHANNELS = 0x1FF  # ACTUATOR_OUTPUT_STATUS: u applied (4), u commanded (4) [N], saturation bits
UNKNOWN_COVARIANCE = [math.nan] + [0.0] * 20
WALL_HEARTBEAT_S = 1.0
SIGNING_REPORT_S = 10.0
FAULT_TEXT_PERIOD_S = 1.0
PARAM_ERROR_READ_FAIL = 8  # MAV_PARAM_ERROR_READ_FAIL (newer than pymavlink's enum): "the request failed"
PARAM_MESSAGES = {"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"}
REPOSITION_CHANGE_MODE = 1  # MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
MAGNETIC_FIELD_NED_GAUSS = (0.21, 0.0, 0.43)
"""Earth's field [gauss] the magnetometer of HIGHRES_IMU measures (about that of PX4 SITL's default home)."""
SEA_LEVEL_PA, SEA_LEVEL_K, LAPSE_K_M = 101_325.0, 288.15, 0.0065
HIGHRES_FIELDS = 0x1BFF  # acc, gyro, mag (9 bits), abs pressure, pressure altitude, temperature
MISSION_MESSAGES = {"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
                    "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL"}

# Default stream rates [Hz of sim time] (contract section 6).
DEFAULT_RATES_HZ = {
    "HEARTBEAT": 1.0, "SYS_STATUS": 2.0, "GPS_RAW_INT": 5.0, "GLOBAL_POSITION_INT": 20.0,
    "LOCAL_POSITION_NED": 20.0, "ATTITUDE": 20.0, "ATTITUDE_QUATERNION": 10.0, "EXTENDED_SYS_STATE": 2.0,
    "HOME_POSITION": 0.5, "VFR_HUD": 4.0, "SYSTEM_TIME": 1.0, "POSITION_TARGET_LOCAL_NED": 20.0,
    "SIM_STATE": 20.0, "MISSION_CURRENT": 2.0, "ODOMETRY": 10.0, "ACTUATOR_OUTPUT_STATUS": 5.0,
    "HIGHRES_IMU": 0.0, "SCALED_IMU": 0.0, "RAW_IMU": 0.0, "SCALED_PRESSURE": 0.0, "ALTITUDE": 0.0,
    "HIL_STATE_QUATERNION": 0.0, "WIND_COV": 1.0, "BATTERY_STATUS": 1.0,
}
"""The IMU, pressure, altitude and ground-truth messages are off until asked for (SET_MESSAGE_INTERVAL:
MAVSDK's set_rate_imu, set_rate_scaled_imu, set_rate_raw_imu, set_rate_altitude, set_rate_ground_truth)."""
SENSOR_MESSAGES = {"HIGHRES_IMU", "SCALED_IMU", "RAW_IMU", "SCALED_PRESSURE"}
MESSAGE_IDS = {name: getattr(mavlink, f"MAVLINK_MSG_ID_{name}") for name in DEFAULT_RATES_HZ}
MESSAGE_IDS["AUTOPILOT_VERSION"] = mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
NAMES_BY_ID = {v: k for k, v in MESSAGE_IDS.items()}


@dataclass
class ServerCounters:
    commands: int = 0
    unsupported_commands: int = 0
    foreign_target: int = 0
    setpoints_ignored: int = 0
    manual_ignored: int = 0


class VehicleServer:
    """MAVLink face of one :class:`~sitl.autopilot.navigator.Autopilot`.

    Parameters
    ----------
    autopilot : Autopilot
    links : list of UdpLink
    sysid : int
        System id (component id is always 1, MAV_COMP_ID_AUTOPILOT1).
    home : Home
    signing : SigningPolicy, optional
        With one, only validly signed messages are handled (the encoder is expected to sign).
    pacing : Pacing, optional
        Client-paced lockstep: grants go to it, and the pacer's messages act at the tick it says.
    """

    def __init__(self, autopilot: Autopilot, links: list[UdpLink], sysid: int, home: Home,
                 signing: SigningPolicy | None = None, pacing: Pacing | None = None) -> None:
        self.autopilot = autopilot
        self.pacing = pacing
        self.links = links
        self.signing = signing
        self._signing_reported = (0, 0)
        self.params = ParamService(ParameterTable(autopilot, sysid), self._broadcast)
        self.missions = MissionService(autopilot, self._broadcast)
        self.sysid = sysid
        self.home = home
        self.rates_hz = dict(DEFAULT_RATES_HZ)
        self._next_due_s = {name: 0.0 for name in self.rates_hz}
        self._order = {name: i for i, name in enumerate(self.rates_hz)}
        self._reschedule()
        self._builders = self._builder_table()
        self._last_heartbeat_wall = -math.inf
        self._reported = (self.autopilot.mode, self.autopilot.armed)
        self._messages_sent = 0
        self.counters = ServerCounters()
        self.faults = FaultLog(log, "handling")
        """Faults raised while handling a received message, by message type (see :meth:`dispatch`)."""
        self._last_fault_text_wall = -math.inf
        self.boot_wall = time.monotonic()
        self.reboot_requested = False
        """Set by an accepted PREFLIGHT_REBOOT_SHUTDOWN; the process restarts the vehicle state."""

    # ---------------------------------------------------------------- input
    def poll(self) -> int:
        """Read and handle everything waiting on every link; returns the number of messages handled."""
        handled = 0
        pacing, t_s = self.pacing, self.autopilot.t_s
        now = time.monotonic()
        for link in self.links:
            for msg, addr in link.receive(now):
                if self.signing is not None and not self.signing.accept(msg):
                    continue  # dropped: no effect, no answer
                handled += 1
                if pacing is not None and pacing.take(msg, link, addr, t_s, now, self.autopilot.armed):
                    continue
                self.dispatch(msg, link, addr)
        if pacing is not None:
            for held in pacing.due(t_s):
                self.dispatch(held.msg, held.link, held.addr)
            self.announce_pacing()
        return handled

    def announce_pacing(self) -> None:
        """STATUSTEXT for each change of the lockstep's pacer (attached, released, lost)."""
        for text in self.pacing.announcements:
            self._statustext(text, mavlink.MAV_SEVERITY_NOTICE)
        self.pacing.announcements.clear()

    def dispatch(self, msg, link: UdpLink, addr: tuple[str, int]) -> None:
        """Handle one received message; nothing it raises gets past here.

        One message must never stop the vehicle: a fault is counted per message type, logged with its
        traceback the first time for that type, answered where the protocol has an answer (so that the
        sender does not wait for a timeout) and announced by a STATUSTEXT at most once a second.
        """
        try:
            self.handle(msg, link, addr)
        except Exception as exc:  # noqa: BLE001 - the isolation boundary: every fault is counted and answered
            self._handler_fault(msg, exc, link, addr)

    def _handler_fault(self, msg, exc: Exception, link: UdpLink, addr) -> None:
        kind = msg.get_type()
        self.faults.record(kind, exc, msg)
        try:
            self._answer_fault(msg, kind, link, addr)
        except Exception:  # noqa: BLE001 - a message too broken to answer is left unanswered
            log.debug("could not answer the faulty %s", kind, exc_info=True)
        now = time.monotonic()
        if now - self._last_fault_text_wall >= FAULT_TEXT_PERIOD_S:
            self._last_fault_text_wall = now
            self._statustext(f"Internal error on {kind}: {type(exc).__name__} ({self.faults.total})",
                             mavlink.MAV_SEVERITY_ERROR)

    def _answer_fault(self, msg, kind: str, link: UdpLink, addr) -> None:
        """The protocol's own "failed" answer to a message whose handling raised."""
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._ack(msg, mavlink.MAV_RESULT_FAILED, link, addr)
        elif kind in MISSION_MESSAGES:
            mission_type = getattr(msg, "mission_type", 0)
            link.send(mavlink.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                          mavlink.MAV_MISSION_ERROR, mission_type), addr)
        elif kind in PARAM_MESSAGES:
            param_id = getattr(msg, "param_id", b"")
            link.send(mavlink.MAVLink_param_error_message(
                msg.get_srcSystem(), msg.get_srcComponent(), param_id if isinstance(param_id, bytes) else
                str(param_id).encode(), getattr(msg, "param_index", -1), PARAM_ERROR_READ_FAIL), addr)

    def _addressed_to_us(self, msg) -> bool:
        system = getattr(msg, "target_system", 0)
        component = getattr(msg, "target_component", 0)
        ours = system in (0, self.sysid) and component in (0, 1)
        if not ours:
            self.counters.foreign_target += 1
        return ours

    def handle(self, msg, link: UdpLink, addr: tuple[str, int]) -> None:
        """Dispatch one received message."""
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS:
                self.autopilot.failsafes.gcs_heartbeat()
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            if self._addressed_to_us(msg):
                self._command(msg, link, addr)
        elif kind in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"):
            if self._addressed_to_us(msg):
                self._setpoint(msg)
        elif kind == "SET_ATTITUDE_TARGET":
            if self._addressed_to_us(msg):
                self._attitude_target(msg)
        elif kind == "SET_MODE":
            if self._addressed_to_us(msg):
                self._set_mode_message(msg)
        elif kind == "MANUAL_CONTROL":
            if msg.target in (0, self.sysid):
                self._manual_control(msg)
            else:
                self.counters.foreign_target += 1
        elif kind in MISSION_MESSAGES:
            if self._addressed_to_us(msg):
                self.missions.handle(msg, link, addr)
        elif kind in PARAM_MESSAGES:
            if self._addressed_to_us(msg):
                self.params.handle(msg, link, addr)
        elif kind == "PING":
            if msg.target_system == 0 and msg.target_component == 0:
                link.send(mavlink.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                                       msg.get_srcComponent()), addr)
        elif kind == "FILE_TRANSFER_PROTOCOL" and self._addressed_to_us(msg):
            self._ftp_nak(msg, link, addr)

    # ---------------------------------------------------------------- commands
    def _ack(self, msg, result: int, link: UdpLink, addr) -> None:
        link.send(mavlink.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(),
                                                      msg.get_srcComponent()), addr)

    def _command(self, msg, link: UdpLink, addr) -> None:
        """COMMAND_LONG / COMMAND_INT. Integer-valued parameters go through :func:`param_int` (NaN is
        "unset" and means the default where the command has one; infinities, fractions and values out of
        range are denied), never through ``int()``."""
        self.counters.commands += 1
        ap = self.autopilot
        c = msg.command
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        accepted, denied = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED
        if c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            arm = param_int(p[0])
            if arm == 1:
                outcome = ap.arm()
            elif arm == 0:
                outcome = ap.disarm(force=param_int(p[1], default=0) == FORCE_DISARM_MAGIC)
            else:
                outcome = None
            self._outcome(msg, outcome, link, addr)
        elif c == mavlink.MAV_CMD_DO_SET_MODE:
            base, main, sub = param_int(p[0]), param_int(p[1], low=0, high=255), param_int(p[2], 0, 0, 255)
            known = base is not None and base & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and main is not None
            mode = Mode.from_px4(main, sub) if known and sub is not None else None
            if mode is None:
                self._statustext(f"Mode change denied: {p[1]:g}/{p[2]:g} unknown")
            self._outcome(msg, None if mode is None else ap.set_mode(mode), link, addr)
        elif c == mavlink.MAV_CMD_NAV_TAKEOFF:
            z = msg.z if msg.get_type() == "COMMAND_INT" else msg.param7
            altitude = None if math.isnan(z) else self._altitude_above_home(msg, z)
            self._outcome(msg, ap.takeoff(altitude), link, addr)
        elif c == mavlink.MAV_CMD_NAV_LAND:
            self._outcome(msg, ap.land(), link, addr)
        elif c == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self._outcome(msg, ap.return_to_launch(), link, addr)
        elif c in (mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            wanted = (mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION if c != mavlink.MAV_CMD_REQUEST_MESSAGE
                      else param_int(p[0], low=0, high=0xFFFFFF))
            name = NAMES_BY_ID.get(wanted)
            # A message this vehicle never sends is UNSUPPORTED (QGroundControl then falls back, e.g. from
            # AVAILABLE_MODES to its PX4 plugin's mode list); an id that is no id is DENIED.
            self._ack(msg, accepted if name else denied if wanted is None else mavlink.MAV_RESULT_UNSUPPORTED,
                      link, addr)
            if name:
                link.send(self._build(name), addr)
        elif c == mavlink.MAV_CMD_MISSION_START:
            self._outcome(msg, ap.set_mode(Mode.MISSION) if ap.mission else None, link, addr)
        elif c == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            seq = param_int(p[0])
            ok = seq is not None and ap.set_current_item(seq)
            self._ack(msg, accepted if ok else denied, link, addr)
            self.missions.report(force=True)
        elif c == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            ok = 0 < p[1] <= MAX_SPEED_M_S  # False for NaN
            if ok:
                ap.change_speed(p[1])
            self._ack(msg, accepted if ok else denied, link, addr)
        elif c == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            message_id = param_int(p[0], low=0, high=0xFFFFFF)
            if message_id is not None and message_id not in NAMES_BY_ID:
                self._ack(msg, mavlink.MAV_RESULT_UNSUPPORTED, link, addr)  # e.g. a message this vehicle never sends
            else:
                ok = message_id is not None and self._set_interval(message_id, p[1])
                self._ack(msg, accepted if ok else denied, link, addr)
        elif c == mavlink.MAV_CMD_DO_REPOSITION:
            self._outcome(msg, self._reposition(msg, p), link, addr)
        elif c == mavlink.MAV_CMD_DO_CHANGE_ALTITUDE:
            self._outcome(msg, self._change_altitude(msg, p), link, addr)
        elif c == mavlink.MAV_CMD_DO_ORBIT:
            self._outcome(msg, self._orbit(msg, p), link, addr)
        elif c == mavlink.MAV_CMD_DO_SET_HOME:
            self._outcome(msg, self._set_home(msg, p), link, addr)
        elif c == mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            self._reboot(msg, p, link, addr)
        elif c == mavlink.MAV_CMD_INJECT_FAILURE:
            self._ack(msg, self._inject_failure(p), link, addr)
        else:
            self.counters.unsupported_commands += 1
            self._ack(msg, mavlink.MAV_RESULT_UNSUPPORTED, link, addr)

    # ------------------------------------------------- commands with a position
    def _location(self, msg, frame_relative: bool = True) -> tuple[float | None, float | None, float | None]:
        """The (latitude, longitude, altitude) of a command's params 5-7, None for a field left unset:
        NaN in COMMAND_LONG, INT32_MAX (and NaN altitude) in COMMAND_INT, as the spec and QGroundControl
        send them. The altitude is AMSL unless a COMMAND_INT's frame is relative to home (3, 6) and
        ``frame_relative``."""
        if msg.get_type() == "COMMAND_INT":
            lat = None if msg.x == INT32_MAX else msg.x * 1e-7
            lon = None if msg.y == INT32_MAX else msg.y * 1e-7
            z, relative = msg.z, frame_relative and msg.frame in (3, 6)
        else:
            lat = None if math.isnan(msg.param5) else msg.param5
            lon = None if math.isnan(msg.param6) else msg.param6
            z, relative = msg.param7, False
        if lat is not None and not (math.isfinite(lat) and -90 < lat < 90):
            raise _FieldError(f"latitude {lat:g} out of range")
        if lon is not None and not (math.isfinite(lon) and -180 <= lon <= 180):
            raise _FieldError(f"longitude {lon:g} out of range")
        if math.isnan(z):
            alt = None
        elif not math.isfinite(z):
            raise _FieldError("altitude not finite")
        else:
            alt = z + self.home.altitude_amsl_m if relative else z
        return lat, lon, alt

    def _local_target(self, msg, frame_relative: bool = True) -> tuple[float | None, float | None, float | None]:
        """A command's location in the local frame (north, east, down), None where unset."""
        if msg.get_type() == "COMMAND_INT" and msg.frame not in (0, 3, 5, 6):
            raise _FieldError(f"frame {msg.frame} not supported")
        lat, lon, alt = self._location(msg, frame_relative)
        if (lat is None) != (lon is None):
            raise _FieldError("latitude and longitude must be given together")
        north = east = down = None
        if lat is not None:
            north, east, _ = self.home.to_ned(lat, lon, self.home.altitude_amsl_m)
        if alt is not None:
            down = self.home.altitude_amsl_m - alt
        return north, east, down

    def _reposition(self, msg, p):
        """DO_REPOSITION: speed (param1: -1, 0 or NaN keep the cruise speed), flags (param2), yaw
        (param4 [rad], NaN keeps it), location (params 5-7, unset fields kept)."""
        try:
            north, east, down = self._local_target(msg)
        except _FieldError as why:
            return self.autopilot.refuse(f"Reposition denied: {why}")
        speed = None if math.isnan(p[0]) or p[0] <= 0 else p[0]
        if speed is not None and speed > self.autopilot.params.max_speed_m_s:
            return self.autopilot.refuse(f"Reposition denied: speed {speed:g} m/s above MPC_XY_VEL_MAX")
        flags = param_int(p[1], default=0, low=0)
        if flags is None:
            return self.autopilot.refuse("Reposition denied: bad flags")
        yaw = None if math.isnan(p[3]) else p[3]
        if yaw is not None and not math.isfinite(yaw):
            return self.autopilot.refuse("Reposition denied: yaw not finite")
        if yaw is not None:
            yaw = wrap_pi(yaw)
        return self.autopilot.reposition(north, east, down, speed, yaw, bool(flags & REPOSITION_CHANGE_MODE))

    def _change_altitude(self, msg, p):
        """DO_CHANGE_ALTITUDE: param1 altitude [m], param2 its frame (0 AMSL, 3 relative to home; NaN
        is relative). The vehicle holds at that altitude over where it is (PX4 switches to Hold)."""
        frame = param_int(p[1], default=3)
        if frame not in (0, 3, 5, 6) or not math.isfinite(p[0]):
            return self.autopilot.refuse("Change altitude denied: bad altitude or frame")
        altitude_above_home = p[0] if frame in (3, 6) else p[0] - self.home.altitude_amsl_m
        return self.autopilot.reposition(None, None, -altitude_above_home, None, None, True)

    def _orbit(self, msg, p):
        """DO_ORBIT: radius (param1 [m], > 0 clockwise, < 0 counter-clockwise), tangential speed
        (param2, NaN: the cruise speed), yaw behaviour (param3, NaN: face the centre), orbits (param4,
        NaN or 0: forever), centre (params 5-7; unset: where the vehicle is, at its altitude).

        The altitude is AMSL whatever the COMMAND_INT's frame, as PX4 reads it: MAVSDK's ``do_orbit``
        sends its ``absolute_altitude_m`` in a frame relative to home."""
        ap = self.autopilot
        radius = p[0]
        if not (math.isfinite(radius) and 0.5 <= abs(radius) <= 1000.0):
            return ap.refuse("Orbit denied: radius must be 0.5 to 1000 m")
        speed = ap.cruise_speed_m_s if math.isnan(p[1]) else abs(p[1])
        if not (math.isfinite(speed) and 0.1 <= speed <= ap.params.max_speed_m_s):
            return ap.refuse("Orbit denied: speed out of range")
        behaviour = param_int(p[2], default=0, low=0, high=5)
        turns = 0.0 if math.isnan(p[3]) else p[3]
        if behaviour is None or not (math.isfinite(turns) and turns >= 0):
            return ap.refuse("Orbit denied: bad yaw behaviour or orbit count")
        try:
            north, east, down = self._local_target(msg, frame_relative=False)
        except _FieldError as why:
            return ap.refuse(f"Orbit denied: {why}")
        here = ap.position()
        centre = (here[0] if north is None else north, here[1] if east is None else east,
                  here[2] if down is None else down)
        if -centre[2] > ap.params.max_altitude_m or centre[2] > -0.5:
            return ap.refuse("Orbit denied: altitude out of range")
        return ap.orbit(centre, abs(radius), math.copysign(speed, radius), behaviour, turns)

    def _set_home(self, msg, p):
        """DO_SET_HOME: param1 1 sets home where the vehicle is, else at params 5-7 (the local frame's
        origin stays: home is the point RTL returns to and HOME_POSITION reports)."""
        ap = self.autopilot
        if param_int(p[0], default=0) == 1:
            here = ap.position()
            ap.home_ned = np.array([here[0], here[1], min(here[2], 0.0) if ap.vehicle.landed else here[2]])
        else:
            try:
                north, east, down = self._local_target(msg)
            except _FieldError as why:
                return ap.refuse(f"Set home denied: {why}")
            if north is None or down is None:
                return ap.refuse("Set home denied: no location")
            if offboard.position_problem((north, east, down)):  # the setpoints' range: 1 km, 500 m up
                return ap.refuse("Set home denied: too far from the origin")
            ap.home_ned = np.array([north, east, down])
        self._broadcast(self._build("HOME_POSITION"))
        return ap.say("Home set")

    def _inject_failure(self, p) -> int:
        """MAV_CMD_INJECT_FAILURE (unit, type, instance) as PX4 SITL takes it: denied unless SYS_FAILURE_EN is 1;
        units and types this vehicle does not have are unsupported (:mod:`sitl.model.failures`). Returns the
        MAV_RESULT."""
        ap = self.autopilot
        if ap.params.failure_injection != 1:
            self._statustext("Failure injection denied: SYS_FAILURE_EN is 0", mavlink.MAV_SEVERITY_WARNING)
            return mavlink.MAV_RESULT_DENIED
        unit, kind, instance = param_int(p[0], low=0, high=255), param_int(p[1], low=0, high=255), \
            param_int(p[2], default=0, low=0, high=255)
        if unit is None or kind is None or instance is None:
            return mavlink.MAV_RESULT_DENIED
        targets = failure_units(unit, instance)
        allowed = (failures.MOTOR_TYPES if unit == mavlink.FAILURE_UNIT_SYSTEM_MOTOR else failures.SERVO_TYPES
                   if unit == mavlink.FAILURE_UNIT_SYSTEM_SERVO else failures.SENSOR_TYPES
                   + ((failures.TYPE_INTERMITTENT,) if unit == mavlink.FAILURE_UNIT_SENSOR_GPS else ()))
        if not targets or (kind != failures.TYPE_OK and kind not in allowed):
            self._statustext(f"Failure injection: unit {unit} instance {instance} type {kind} not supported",
                             mavlink.MAV_SEVERITY_WARNING)
            return mavlink.MAV_RESULT_UNSUPPORTED
        for target in targets:
            ap.vehicle.inject_failure(target, kind)
        names = ", ".join(UNIT_NAMES[t] for t in targets)
        text = f"Failure cleared: {names}" if kind == failures.TYPE_OK else \
            f"Failure injected: {names} {FAILURE_TYPE_NAMES[kind]}"
        self._statustext(text, mavlink.MAV_SEVERITY_WARNING)
        return mavlink.MAV_RESULT_ACCEPTED

    def _reboot(self, msg, p, link, addr) -> None:
        """PREFLIGHT_REBOOT_SHUTDOWN: param1 1 reboots the autopilot (only disarmed, as PX4), answered
        first; the process then restarts the vehicle state (:meth:`sitl.link.runtime.Sitl.reboot`).
        Shutdown (2) and the other components' requests have nothing to act on and are unsupported."""
        what = param_int(p[0], default=0)
        if what == 1:
            if self.autopilot.armed:
                self._statustext("Reboot denied: armed")
                self._ack(msg, mavlink.MAV_RESULT_DENIED, link, addr)
                return
            self._ack(msg, mavlink.MAV_RESULT_ACCEPTED, link, addr)
            self._statustext("Rebooting")
            self.reboot_requested = True
        elif what == 0:
            self._ack(msg, mavlink.MAV_RESULT_ACCEPTED, link, addr)  # "do nothing for the autopilot"
        else:
            self._ack(msg, mavlink.MAV_RESULT_UNSUPPORTED, link, addr)

    def _set_mode_message(self, msg) -> None:
        """SET_MODE (QGroundControl's route for PX4): the same rule as DO_SET_MODE, but no ACK exists,
        so a refusal is said in a STATUSTEXT and the next HEARTBEAT shows the mode either way."""
        mode = Mode.from_custom_mode(msg.custom_mode) if msg.base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else None
        if mode is None:
            self._statustext(f"Mode change denied: custom mode 0x{msg.custom_mode:08x} unknown",
                             mavlink.MAV_SEVERITY_WARNING)
        else:
            self.autopilot.set_mode(mode)  # a refusal is announced by the autopilot
        self.flush_messages()
        self._send_heartbeat()

    def _outcome(self, msg, outcome, link: UdpLink, addr) -> None:
        if outcome is None:
            self._ack(msg, mavlink.MAV_RESULT_DENIED, link, addr)
            return
        self._ack(msg, mavlink.MAV_RESULT_ACCEPTED if outcome.accepted else mavlink.MAV_RESULT_DENIED, link, addr)
        self.flush_messages()
        self.heartbeat_if_changed()

    def _altitude_above_home(self, msg, z: float) -> float:
        """NAV_TAKEOFF altitude: COMMAND_INT frames 3/6 are relative, everything else AMSL (PX4)."""
        relative = msg.get_type() == "COMMAND_INT" and msg.frame in (3, 6)
        return z if relative else z - self.home.altitude_amsl_m

    def _set_interval(self, message_id: int, interval_us: float) -> bool:
        name = NAMES_BY_ID.get(message_id)
        if name is None or name == "AUTOPILOT_VERSION" or not math.isfinite(interval_us):
            return False
        if interval_us == 0:
            rate = DEFAULT_RATES_HZ[name]
        elif interval_us < 0:
            rate = 0.0
        else:
            rate = min(1e6 / interval_us, 250.0)
        self._next_due_s[name] = self.autopilot.t_s  # a request restarts its stream now, changed or not
        self.set_rates({name: rate})
        return True

    def set_rates(self, rates_hz: dict[str, float]) -> None:
        """Stream rates [Hz] by message name (0: off), those that change due from now, as SET_MESSAGE_INTERVAL
        sets one; the rest keep their schedule."""
        for name, rate in rates_hz.items():
            if self.rates_hz[name] != rate:
                self.rates_hz[name] = rate
                self._next_due_s[name] = self.autopilot.t_s
        self._reschedule()

    def _reschedule(self) -> None:
        """The queue of streams by due time (rebuilt when a rate changes)."""
        self._due = [(self._next_due_s[name], self._order[name], name)
                     for name, rate in self.rates_hz.items() if rate > 0]
        heapq.heapify(self._due)
        self._earliest_due_s = self._due[0][0] if self._due else math.inf

    def _setpoint(self, msg) -> None:
        """SET_POSITION_TARGET_LOCAL_NED (every frame of :mod:`sitl.contract.offboard`) or _GLOBAL_INT
        (frames 5 and 6), turned into a local NED setpoint."""
        ap = self.autopilot
        mask = msg.type_mask
        position_used = mask & offboard.POSITION_IGNORED != offboard.POSITION_IGNORED
        velocity = None if mask & offboard.VELOCITY_IGNORED == offboard.VELOCITY_IGNORED else (msg.vx, msg.vy, msg.vz)
        accel_used = (mask & offboard.ACCELERATION_IGNORED != offboard.ACCELERATION_IGNORED
                      and not mask & offboard.ACCELERATION_IS_FORCE)
        acceleration = (msg.afx, msg.afy, msg.afz) if accel_used else None
        yaw = None if mask & offboard.YAW_IGNORED else msg.yaw
        yaw_rate = None if mask & offboard.YAW_RATE_IGNORED else msg.yaw_rate
        frame = msg.coordinate_frame
        if msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
            if frame not in offboard.GLOBAL_FRAMES:
                self._setpoint_refused(f"Offboard setpoint ignored: frame {frame} not supported")
                return
            position = None
            if position_used:
                altitude = msg.alt + (self.home.altitude_amsl_m if frame == offboard.FRAME_GLOBAL_RELATIVE_ALT_INT
                                      else 0.0)
                position = self.home.to_ned(msg.lat_int * 1e-7, msg.lon_int * 1e-7, altitude)
        else:
            if frame not in offboard.LOCAL_FRAMES:
                self._setpoint_refused(f"Offboard setpoint ignored: frame {frame} not supported")
                return
            position = (msg.x, msg.y, msg.z) if position_used else None
            position, velocity, acceleration = offboard.to_local_ned(
                frame, position, velocity, acceleration, tuple(ap.position()), float(ap.vehicle.estimate[YAW]))
        outcome = ap.offboard_setpoint(position, velocity, yaw, acceleration, yaw_rate)
        if not outcome.accepted:
            self._setpoint_refused(outcome.message)

    def _attitude_target(self, msg) -> None:
        """SET_ATTITUDE_TARGET: attitude + thrust, or body rates + thrust (MAVSDK's set_attitude and
        set_attitude_rate). A message that ignores the thrust is refused: the vehicle cannot guess it."""
        mask = msg.type_mask
        attitude = None
        if not mask & offboard.ATTITUDE_IGNORED:
            attitude = offboard.quaternion_to_euler(msg.q)
            if attitude is None:
                self._setpoint_refused("Offboard setpoint ignored: quaternion not a rotation")
                return
        rates = None
        if attitude is None and mask & offboard.BODY_RATES_IGNORED != offboard.BODY_RATES_IGNORED:
            rates = tuple(0.0 if mask & bit else value for bit, value in zip(
                (offboard.BODY_ROLL_RATE_IGNORED, offboard.BODY_PITCH_RATE_IGNORED, offboard.BODY_YAW_RATE_IGNORED),
                (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate), strict=True))
        thrust = None if mask & offboard.THRUST_IGNORED else msg.thrust
        outcome = self.autopilot.offboard_attitude(attitude, rates, thrust)
        if not outcome.accepted:
            self._setpoint_refused(outcome.message)

    def _setpoint_refused(self, message: str) -> None:
        self.counters.setpoints_ignored += 1
        if self.counters.setpoints_ignored % 50 == 1:  # rate-limited
            self._statustext(message)

    def _manual_control(self, msg) -> None:
        outcome = self.autopilot.manual_control(msg.x, msg.y, msg.z, msg.r)
        if not outcome.accepted:
            self.counters.manual_ignored += 1
            if self.counters.manual_ignored % 50 == 1:
                self._statustext(outcome.message)

    def _ftp_nak(self, msg, link: UdpLink, addr) -> None:
        request = bytes(msg.payload)
        if len(request) < 12 or request[3] in (128, 129):
            return
        seq = (int.from_bytes(request[0:2], "little") + 1) & 0xFFFF
        opcode = request[3]
        error = 10 if opcode in (4, 6, 11) else 7
        payload = bytearray(251)
        payload[0:2] = seq.to_bytes(2, "little")
        payload[2] = request[2]
        payload[3], payload[4], payload[5], payload[12] = 129, 1, opcode, error
        link.send(mavlink.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                                 list(payload)), addr)

    # ---------------------------------------------------------------- output
    def _broadcast(self, msg) -> None:
        """To every link (encoded once, each link's own sequence number)."""
        first, *others = self.links
        frame = first.send(msg)
        if first.encoder.signing.sign_outgoing:
            frame = None  # a signed frame cannot be restamped: each link encodes and signs its own
        for link in others:
            if frame is None:
                link.send(msg)
            else:
                link.send_encoded(msg, frame)

    def _statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        self._broadcast(mavlink.MAVLink_statustext_message(severity, text[:50].encode()))

    def flush_messages(self) -> None:
        """Send the autopilot's new announcements as STATUSTEXT, with their severities."""
        ap = self.autopilot
        for text, severity in zip(ap.messages[self._messages_sent:], ap.severities[self._messages_sent:],
                                  strict=True):
            self._statustext(text, severity)
        self._messages_sent = len(ap.messages)

    def heartbeat_if_changed(self) -> None:
        """A mode or arming change goes out in a heartbeat at once (contract section 4)."""
        state = (self.autopilot.mode, self.autopilot.armed)
        if state != self._reported:
            self._send_heartbeat()

    def _report_signing(self) -> None:
        """STATUSTEXT with the signing counts whenever drops happened, at most every 10 s of sim time;
        the signing timestamp saved at least once a minute."""
        if self.signing is None:
            return
        try:
            self.signing.save()
        except OSError as exc:
            self.faults.record("signing timestamp file", exc)
        dropped = self.signing.counters.dropped
        last_dropped, last_time = self._signing_reported
        if dropped != last_dropped and self.autopilot.t_s - last_time >= SIGNING_REPORT_S:
            self._signing_reported = (dropped, self.autopilot.t_s)
            self._statustext(self.signing.status_text(), mavlink.MAV_SEVERITY_WARNING)

    def _send_heartbeat(self) -> None:
        self._broadcast(self._build("HEARTBEAT"))
        self._reported = (self.autopilot.mode, self.autopilot.armed)
        self._last_heartbeat_wall = time.monotonic()

    def service_wall_clock(self) -> None:
        """Heartbeat at least once a second of wall time, whatever the simulation does; protocol retries."""
        self.missions.service()
        if time.monotonic() - self._last_heartbeat_wall >= WALL_HEARTBEAT_S:
            self._send_heartbeat()

    def events_pending(self) -> bool:
        """Has something happened that :meth:`stream` announces at once (a STATUSTEXT, a mode or arming
        change, mission progress, a parameter list being sent)? Then the next tick runs on its own, so that
        the announcement goes out after the same tick as it would tick by tick."""
        ap = self.autopilot
        return (len(ap.messages) > self._messages_sent or (ap.mode, ap.armed) != self._reported
                or self.params.pending or self.missions.report_pending())

    def ticks_until_due(self, limit: int) -> int:
        """Ticks to run until the first after which a stream (or the signing report) is due; at most ``limit``."""
        v = self.autopilot.vehicle
        due = self._earliest_due_s
        if self.signing is not None and self.signing.counters.dropped != self._signing_reported[0]:
            due = min(due, self._signing_reported[1] + SIGNING_REPORT_S)
        return ticks_until(due, v.ticks, v.dt_s, limit)

    def stream(self) -> None:
        """Send every stream that is due at the current sim time, each link's in as few datagrams as they fit."""
        for link in self.links:
            link.bundle()
        try:
            self._stream()
        finally:
            for link in self.links:
                link.flush()

    def _stream(self) -> None:
        now = self.autopilot.t_s
        self.params.pump()
        self.missions.report()
        self.flush_messages()
        self.heartbeat_if_changed()
        self._report_signing()
        queue = self._due
        due_now = []
        while queue and now + DUE_TOLERANCE_S >= queue[0][0]:
            due_now.append(heapq.heappop(queue))
        for _, order, name in sorted(due_now, key=lambda entry: entry[1]):  # in the table's order, as always
            self._next_due_s[name] = max(self._next_due_s[name] + 1.0 / self.rates_hz[name], now)
            heapq.heappush(queue, (self._next_due_s[name], order, name))
            if name == "HEARTBEAT":
                self._send_heartbeat()
            else:
                self._broadcast(self._build(name))
        self._earliest_due_s = queue[0][0] if queue else math.inf

    def _build(self, name: str):
        """The stream message ``name`` from the state of now (one small builder per message, :meth:`_builder_table`)."""
        return self._builders[name]()

    def _builder_table(self) -> dict:
        """One small builder per stream message (and AUTOPILOT_VERSION), by name."""
        return {
            "HEARTBEAT": self._heartbeat, "SYS_STATUS": self._sys_status, "GPS_RAW_INT": self._gps_raw_int,
            "GLOBAL_POSITION_INT": self._global_position_int, "LOCAL_POSITION_NED": self._local_position_ned,
            "ATTITUDE": self._attitude, "ATTITUDE_QUATERNION": self._attitude_quaternion,
            "EXTENDED_SYS_STATE": self._extended_sys_state, "HOME_POSITION": self._home_position,
            "ALTITUDE": self._altitude, "HIL_STATE_QUATERNION": self._hil_state_quaternion,
            "VFR_HUD": self._vfr_hud, "SYSTEM_TIME": self._system_time,
            "POSITION_TARGET_LOCAL_NED": self._position_target, "SIM_STATE": self._sim_state,
            "MISSION_CURRENT": self.missions.current_message, "ODOMETRY": self._odometry,
            "ACTUATOR_OUTPUT_STATUS": self._actuator_output_status, "AUTOPILOT_VERSION": self._autopilot_version,
            "WIND_COV": self._wind_cov, "BATTERY_STATUS": self._battery_status,
            **{name: (lambda name=name: self._imu(name, self._boot_ms())) for name in SENSOR_MESSAGES}}

    def _boot_ms(self) -> int:
        return int(self.autopilot.t_s * 1000) & 0xFFFFFFFF

    def _heartbeat(self):
        ap = self.autopilot
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if ap.armed else 0)
        return mavlink.MAVLink_heartbeat_message(MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4, base, ap.mode.custom_mode,
                                                 MAV_STATE_ACTIVE if ap.armed else MAV_STATE_STANDBY, 3)

    def _battery_fields(self) -> tuple[int, int, int]:
        """(voltage [mV], current [cA], remaining [%]) as SYS_STATUS and BATTERY_STATUS carry them."""
        v = self.autopilot.vehicle
        return (min(round(v.battery_voltage_v * 1000), 65534), round(v.battery_current_a * 100),
                round(100 * v.battery_remaining))

    def _sys_status(self):
        health = SENSORS_HEALTH_OK & ~PREARM_CHECK if self.autopilot.prearm_failure() else SENSORS_HEALTH_OK
        unhealthy = self.autopilot.vehicle.unhealthy_units
        for unit, bit in enumerate(HEALTH_BITS):
            if unhealthy & (1 << unit):
                health &= ~bit
        millivolts, centiamps, percent = self._battery_fields()
        return mavlink.MAVLink_sys_status_message(SENSORS_PRESENT, SENSORS_PRESENT, health, 0, millivolts, centiamps,
                                                  percent, 0, 0, 0, 0, 0, 0)

    def _battery_status(self):
        """BATTERY_STATUS of the one pack: per-cell voltages (the pack's share each; the rest unused), current,
        charge and energy drawn, remaining and PX4's charge state (the failsafe's level)."""
        v = self.autopilot.vehicle
        millivolts, centiamps, percent = self._battery_fields()
        cells = v.config.battery.cells
        per_cell = [round(millivolts / cells)] * min(cells, 10) + [UINT16_MAX] * (10 - min(cells, 10))
        state = (mavlink.MAV_BATTERY_CHARGE_STATE_OK, mavlink.MAV_BATTERY_CHARGE_STATE_LOW,
                 mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL,
                 mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY)[self.autopilot.failsafes.battery_level]
        current = v.battery_current_a
        remaining_s = 0
        if v.config.battery_flown.enabled and current > 0.1:
            remaining_s = round(v.battery_remaining * v.config.battery.capacity_mah * 3.6 / current)
        return mavlink.MAVLink_battery_status_message(
            0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, INT16_MAX, per_cell, centiamps,
            round(v.battery_used_mah), round(v.battery_energy_j / 100), percent, remaining_s, state,
            [0, 0, 0, 0], mavlink.MAV_BATTERY_MODE_UNKNOWN, 0)

    def _estimate(self) -> list[float]:
        """The estimate as Python floats (what the messages report of the vehicle's own belief)."""
        return self.autopilot.vehicle.estimate.tolist()

    def _gps_raw_int(self):
        ap, est = self.autopilot, self._estimate()
        lat, lon, alt = self.home.to_global(est[X], est[Y], est[Z])
        speed = math.hypot(est[VX], est[VY])
        return mavlink.MAVLink_gps_raw_int_message(int(ap.t_s * 1e6), 3, round(lat * 1e7), round(lon * 1e7),
                                                   round(alt * 1000), 80, 120, round(speed * 100), 65535, 12)

    def _global_position_int(self):
        ap, est = self.autopilot, self._estimate()
        lat, lon, alt = self.home.to_global(est[X], est[Y], est[Z])
        heading = round(math.degrees(est[YAW]) % 360 * 100)
        return mavlink.MAVLink_global_position_int_message(
            self._boot_ms(), round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
            round((ap.home_ned[2] - est[Z]) * 1000),
            round(est[VX] * 100), round(est[VY] * 100), round(est[VZ] * 100), heading)

    def _local_position_ned(self):
        est = self._estimate()
        return mavlink.MAVLink_local_position_ned_message(self._boot_ms(), est[X], est[Y], est[Z], est[VX], est[VY],
                                                          est[VZ])

    def _attitude(self):
        est = self._estimate()
        return mavlink.MAVLink_attitude_message(self._boot_ms(), est[ROLL], est[PITCH], est[YAW], est[ROLL_RATE],
                                                est[PITCH_RATE], est[YAW_RATE])

    def _attitude_quaternion(self):
        est = self._estimate()
        q = offboard.euler_to_quaternion(est[ROLL], est[PITCH], est[YAW])
        return mavlink.MAVLink_attitude_quaternion_message(self._boot_ms(), *q, est[ROLL_RATE], est[PITCH_RATE],
                                                           est[YAW_RATE])

    def _extended_sys_state(self):
        return mavlink.MAVLink_extended_sys_state_message(0, int(self.autopilot.landed_state))

    def _home_position(self):
        ap = self.autopilot
        h = ap.home_ned
        h_lat, h_lon, h_alt = self.home.to_global(h[0], h[1], h[2])
        return mavlink.MAVLink_home_position_message(
            round(h_lat * 1e7), round(h_lon * 1e7), round(h_alt * 1000), h[0], h[1], h[2],
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(ap.t_s * 1e6))

    def _altitude(self):
        ap, est = self.autopilot, self._estimate()
        amsl = self.home.altitude_amsl_m - est[Z]
        return mavlink.MAVLink_altitude_message(int(ap.t_s * 1e6), amsl, amsl, -est[Z], ap.home_ned[2] - est[Z],
                                                -est[Z], -est[Z])

    def _hil_state_quaternion(self):
        ap, x = self.autopilot, self.autopilot.vehicle.x.tolist()
        t_lat, t_lon, t_alt = self.home.to_global(x[X], x[Y], x[Z])
        speed = math.sqrt(x[VX] ** 2 + x[VY] ** 2 + x[VZ] ** 2)
        force = self._specific_force_mg()
        return mavlink.MAVLink_hil_state_quaternion_message(
            int(ap.t_s * 1e6), offboard.euler_to_quaternion(x[ROLL], x[PITCH], x[YAW]), x[ROLL_RATE], x[PITCH_RATE],
            x[YAW_RATE], round(t_lat * 1e7), round(t_lon * 1e7), round(t_alt * 1000), round(x[VX] * 100),
            round(x[VY] * 100), round(x[VZ] * 100), round(speed * 100), round(speed * 100), *force)

    def _vfr_hud(self):
        v, est = self.autopilot.vehicle, self._estimate()
        _, _, alt = self.home.to_global(est[X], est[Y], est[Z])
        return mavlink.MAVLink_vfr_hud_message(math.hypot(est[VX], est[VY]), math.hypot(est[VX], est[VY]),
                                               round(math.degrees(est[YAW]) % 360),
                                               min(100, round(100 * v.u_applied[0] / v.thrust_max_n)), alt, -est[VZ])

    def _system_time(self):
        return mavlink.MAVLink_system_time_message(int(time.time() * 1e6), self._boot_ms())

    def _position_target(self):
        flat = self.autopilot.reference()  # the reference for now, which the state of now is to be compared with
        return mavlink.MAVLink_position_target_local_ned_message(
            self._boot_ms(), mavlink.MAV_FRAME_LOCAL_NED, 0x0800, *flat[R_POS:R_POS + 3], *flat[R_VEL:R_VEL + 3],
            *flat[R_ACC:R_ACC + 3], flat[R_YAW], 0.0)

    def _sim_state(self):
        x = self.autopilot.vehicle.x.tolist()
        q = offboard.euler_to_quaternion(x[ROLL], x[PITCH], x[YAW])
        t_lat, t_lon, t_alt = self.home.to_global(x[X], x[Y], x[Z])
        return mavlink.MAVLink_sim_state_message(
            *q, x[ROLL], x[PITCH], x[YAW], 0.0, 0.0, 9.81, x[ROLL_RATE], x[PITCH_RATE], x[YAW_RATE], t_lat, t_lon,
            t_alt, 0.0, 0.0, x[VX], x[VY], x[VZ], round(t_lat * 1e7), round(t_lon * 1e7))

    def _odometry(self):
        ap, x = self.autopilot, self.autopilot.vehicle.x.tolist()
        return mavlink.MAVLink_odometry_message(
            int(ap.t_s * 1e6), mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED, x[X], x[Y], x[Z],
            offboard.euler_to_quaternion(x[ROLL], x[PITCH], x[YAW]), x[VX], x[VY], x[VZ], x[ROLL_RATE], x[PITCH_RATE],
            x[YAW_RATE], UNKNOWN_COVARIANCE, UNKNOWN_COVARIANCE, 0, mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100)

    def _actuator_output_status(self):
        v = self.autopilot.vehicle
        outputs = [*v.u_applied.tolist(), *v.u_commanded.tolist(), float(v.status & SATURATED)] + [0.0] * 23
        return mavlink.MAVLink_actuator_output_status_message(int(self.autopilot.t_s * 1e6), ACTUATOR_CHANNELS,
                                                              outputs)

    def _autopilot_version(self):
        return mavlink.MAVLink_autopilot_version_message(CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0,
                                                         [0] * 8, [0] * 8, [0] * 8, 0, 0, self.sysid)

    def _wind_cov(self):
        """WIND_COV: the air the simulator blows (not an estimate: this vehicle has no wind estimator), NED,
        with the Dryden turbulence's variances at the vehicle's altitude (0 without turbulence)."""
        v = self.autopilot.vehicle
        air = v.air_velocity_ned.tolist()
        wind = v.config.wind
        _, _, sigma_uv, sigma_w = dryden_scales(-float(v.x[Z]), wind.turbulence_w20_m_s)
        altitude = self.home.altitude_amsl_m - float(v.x[Z])
        return mavlink.MAVLink_wind_cov_message(int(self.autopilot.t_s * 1e6), *air, sigma_uv**2, sigma_w**2, altitude,
                                                0.0, 0.0)

    def _specific_force(self) -> tuple[float, float, float]:
        """What an accelerometer measures [m/s^2, body frame]: the applied collective thrust per unit mass
        along -z, plus the drag (the model's only forces besides gravity and the ground's)."""
        v = self.autopilot.vehicle
        if not v.armed:
            return (0.0, 0.0, -9.80665)
        x = v.x
        drag = _ned_to_body(v.drag_accel_ned, float(x[ROLL]), float(x[PITCH]), float(x[YAW]))
        return (drag[0], drag[1], drag[2] - float(v.u_applied[0]) / v.mass_kg)

    def _specific_force_mg(self) -> tuple[int, int, int]:
        return tuple(round(a / 9.80665 * 1000) for a in self._specific_force())

    def _imu(self, name: str, boot_ms: int):
        """HIGHRES_IMU, SCALED_IMU, RAW_IMU and SCALED_PRESSURE from the sensor model the estimator reads:
        the gyro is its measured rates; the accelerometer the specific force (:meth:`_specific_force`);
        the magnetometer Earth's field and the barometer the standard atmosphere, both at the measured
        attitude and altitude. RAW_IMU carries the scaled values (milli-g, mrad/s, mgauss): the model has
        no ADC counts."""
        v = self.autopilot.vehicle
        y = v.measurement
        roll, pitch, yaw = y[ROLL], y[PITCH], y[YAW]
        acc = self._specific_force()
        mag = _ned_to_body(MAGNETIC_FIELD_NED_GAUSS, roll, pitch, yaw)
        altitude = self.home.altitude_amsl_m - y[Z]
        temperature_k = SEA_LEVEL_K - LAPSE_K_M * altitude
        pressure_hpa = SEA_LEVEL_PA * (temperature_k / SEA_LEVEL_K) ** 5.2559 / 100.0
        gyro = (y[ROLL_RATE], y[PITCH_RATE], y[YAW_RATE])
        temperature_cdeg = round((temperature_k - 273.15) * 100)
        if name == "HIGHRES_IMU":
            return mavlink.MAVLink_highres_imu_message(int(self.autopilot.t_s * 1e6), *acc, *gyro, *mag, pressure_hpa,
                                                       0.0, altitude, temperature_k - 273.15, HIGHRES_FIELDS, 0)
        if name == "SCALED_PRESSURE":
            return mavlink.MAVLink_scaled_pressure_message(boot_ms, pressure_hpa, 0.0, temperature_cdeg)
        scaled = (*self._specific_force_mg(), *(round(g * 1000) for g in gyro), *(round(m * 1000) for m in mag))
        if name == "RAW_IMU":
            return mavlink.MAVLink_raw_imu_message(int(self.autopilot.t_s * 1e6), *scaled, 0, temperature_cdeg)
        return mavlink.MAVLink_scaled_imu_message(boot_ms, *scaled, temperature_cdeg)


class _FieldError(ValueError):
    """A command's field that cannot be taken; the message says which."""


def _ned_to_body(vector, roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """A NED vector in the body frame of a ZYX attitude."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw),
                              math.sin(yaw))
    n, e, d = vector
    x = cp * cy * n + cp * sy * e - sp * d
    y = (sr * sp * cy - cr * sy) * n + (sr * sp * sy + cr * cy) * e + sr * cp * d
    z = (cr * sp * cy + sr * sy) * n + (cr * sp * sy - sr * cy) * e + cr * cp * d
    return x, y, z
