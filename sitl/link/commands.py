"""COMMAND_LONG and COMMAND_INT: one small handler per MAV_CMD, in one table (:meth:`Commands.table`).

A handler takes the :class:`Request` and answers it with exactly one COMMAND_ACK (through
:meth:`Commands.ack` or :meth:`Commands.outcome`). Integer-valued parameters go through
:func:`~sitl.contract.fields.param_int` (NaN is "unset" and means the default where the command has one;
infinities, fractions and values out of range are denied), never through ``int()``. A command that is
not in the table is UNSUPPORTED. Adding a command is one handler and one table entry.

The interface as clients see it: docs/reference/mavlink.md (tests/test_docs.py checks it against this
module's table).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from sitl.autopilot.calibration import ACCEL, GYRO, LEVEL, MAG
from sitl.autopilot.flight_modes import Outcome
from sitl.autopilot.guidance import wrap_pi
from sitl.contract import offboard
from sitl.contract.fields import param_int
from sitl.contract.mission_items import MAX_SPEED_M_S
from sitl.contract.modes import Mode
from sitl.link import failure_command
from sitl.link.command_frames import FieldError, altitude_above_home, local_target
from sitl.link.streams import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, NAMES_BY_ID
from sitl.link.udp import UdpLink

if TYPE_CHECKING:
    from sitl.link.server import VehicleServer

FORCE_DISARM_MAGIC = 21196
LEGACY_REQUESTS = {mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                   mavlink.MAV_CMD_GET_HOME_POSITION: mavlink.MAVLINK_MSG_ID_HOME_POSITION,
                   mavlink.MAV_CMD_REQUEST_FLIGHT_INFORMATION: mavlink.MAVLINK_MSG_ID_FLIGHT_INFORMATION}
"""The commands that ask for one message each, from before REQUEST_MESSAGE (older MAVSDK, MAVROS, DroneKit)."""
REPOSITION_CHANGE_MODE = 1  # MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
ACCEPTED, DENIED, UNSUPPORTED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_UNSUPPORTED


@dataclass
class Request:
    """One received command: the message, its params 1-4, and where the answer goes."""

    msg: object
    p: list[float]
    link: UdpLink
    addr: tuple[str, int]


class Commands:
    """The vehicle's command handlers, by MAV_CMD, over the server's autopilot and outputs."""

    def __init__(self, server: VehicleServer) -> None:
        self.server = server
        self.table = {
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM: self.arm_disarm,
            mavlink.MAV_CMD_DO_SET_MODE: self.set_mode,
            mavlink.MAV_CMD_NAV_TAKEOFF: self.takeoff,
            mavlink.MAV_CMD_NAV_LAND: lambda r: self.outcome(r, self.server.autopilot.land()),
            mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda r: self.outcome(r, self.server.autopilot.return_to_launch()),
            mavlink.MAV_CMD_REQUEST_MESSAGE: self.request_message,
            mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self.request_message,
            mavlink.MAV_CMD_GET_HOME_POSITION: self.request_message,
            mavlink.MAV_CMD_REQUEST_FLIGHT_INFORMATION: self.request_message,
            mavlink.MAV_CMD_MISSION_START: self.mission_start,
            mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: self.set_mission_current,
            mavlink.MAV_CMD_DO_CHANGE_SPEED: self.change_speed,
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: self.set_message_interval,
            mavlink.MAV_CMD_DO_REPOSITION: lambda r: self.outcome(r, self.reposition(r)),
            mavlink.MAV_CMD_DO_CHANGE_ALTITUDE: lambda r: self.outcome(r, self.change_altitude(r)),
            mavlink.MAV_CMD_DO_ORBIT: lambda r: self.outcome(r, self.orbit(r)),
            mavlink.MAV_CMD_DO_SET_HOME: lambda r: self.outcome(r, self.set_home(r)),
            mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: self.reboot,
            mavlink.MAV_CMD_INJECT_FAILURE: lambda r: self.ack(r, failure_command.inject(self.server, r.p)),
            mavlink.MAV_CMD_DO_FLIGHTTERMINATION: self.flight_termination,
            mavlink.MAV_CMD_DO_SET_ROI_LOCATION: lambda r: self.outcome(r, self.roi(r)),
            mavlink.MAV_CMD_DO_GRIPPER: lambda r: self.outcome(r, self.gripper(r)),
            mavlink.MAV_CMD_DO_SET_ACTUATOR: lambda r: self.outcome(r, self.set_actuator(r)),
            mavlink.MAV_CMD_DO_SET_ROI_NONE: lambda r: self.outcome(r, self.server.autopilot.set_roi(None)),
            mavlink.MAV_CMD_PREFLIGHT_STORAGE: self.preflight_storage,
            mavlink.MAV_CMD_PREFLIGHT_CALIBRATION: self.preflight_calibration,
        }
        """{MAV_CMD: handler(request)}."""

    # ---------------------------------------------------------------- answers
    def handle(self, msg, link: UdpLink, addr) -> None:
        """Answer one COMMAND_LONG or COMMAND_INT addressed to this vehicle."""
        self.server.counters.commands += 1
        request = Request(msg, [msg.param1, msg.param2, msg.param3, msg.param4], link, addr)
        handler = self.table.get(msg.command)
        if handler is None:
            self.server.counters.unsupported_commands += 1
            self.ack(request, UNSUPPORTED)
            return
        handler(request)

    @staticmethod
    def ack(r: Request, result: int) -> None:
        ack_to(r.msg, result, r.link, r.addr)

    def outcome(self, r: Request, outcome) -> None:
        """ACCEPTED or DENIED as the autopilot's :class:`Outcome` says (None: DENIED), then what it announced
        and the heartbeat if the mode or the arming changed."""
        if outcome is None:
            self.ack(r, DENIED)
            return
        self.ack(r, ACCEPTED if outcome.accepted else DENIED)
        self.server.flush_messages()
        self.server.heartbeat_if_changed()

    # ---------------------------------------------------------------- handlers
    def arm_disarm(self, r: Request) -> None:
        ap, arm = self.server.autopilot, param_int(r.p[0])
        if arm == 1:
            outcome = ap.arm()
        elif arm == 0:
            outcome = ap.disarm(force=param_int(r.p[1], default=0) == FORCE_DISARM_MAGIC)
        else:
            outcome = None
        self.outcome(r, outcome)

    def set_mode(self, r: Request) -> None:
        """DO_SET_MODE: base mode with CUSTOM_MODE_ENABLED, PX4 main mode (param2) and sub mode (param3)."""
        p = r.p
        base, main, sub = param_int(p[0]), param_int(p[1], low=0, high=255), param_int(p[2], 0, 0, 255)
        known = base is not None and base & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and main is not None
        mode = Mode.from_px4(main, sub) if known and sub is not None else None
        if mode is None:
            self.server.statustext(f"Mode change denied: {p[1]:g}/{p[2]:g} unknown")
        self.outcome(r, None if mode is None else self.server.autopilot.set_mode(mode))

    def takeoff(self, r: Request) -> None:
        msg = r.msg
        z = msg.z if msg.get_type() == "COMMAND_INT" else msg.param7
        altitude = None if math.isnan(z) else altitude_above_home(msg, z, self.server.home)
        self.outcome(r, self.server.autopilot.takeoff(altitude))

    def request_message(self, r: Request) -> None:
        """REQUEST_MESSAGE (and the older REQUEST_AUTOPILOT_CAPABILITIES and GET_HOME_POSITION): acknowledged,
        then the message to the requester alone. A message this vehicle never sends is UNSUPPORTED
        (QGroundControl then falls back, e.g. from AVAILABLE_MODES to its PX4 plugin's mode list); an id that is
        no id is DENIED; one with nothing to say now (ORBIT_EXECUTION_STATUS outside Orbit) is TEMPORARILY_REJECTED."""
        command = r.msg.command
        wanted = (LEGACY_REQUESTS[command] if command in LEGACY_REQUESTS
                  else param_int(r.p[0], low=0, high=0xFFFFFF))
        name = NAMES_BY_ID.get(wanted)
        msg = self.server.build(name) if name else None
        if name and msg is None:
            self.ack(r, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)
            return
        self.ack(r, ACCEPTED if name else DENIED if wanted is None else UNSUPPORTED)
        if msg is not None:
            r.link.send(msg, r.addr)

    def mission_start(self, r: Request) -> None:
        ap = self.server.autopilot
        self.outcome(r, ap.set_mode(Mode.MISSION) if ap.missions.items else None)

    def set_mission_current(self, r: Request) -> None:
        seq = param_int(r.p[0])
        ok = seq is not None and self.server.autopilot.set_current_item(seq)
        self.ack(r, ACCEPTED if ok else DENIED)
        self.server.missions.report(force=True)

    def change_speed(self, r: Request) -> None:
        speed = r.p[1]
        ok = 0 < speed <= MAX_SPEED_M_S  # False for NaN
        if ok:
            self.server.autopilot.change_speed(speed)
        self.ack(r, ACCEPTED if ok else DENIED)

    def set_message_interval(self, r: Request) -> None:
        message_id = param_int(r.p[0], low=0, high=0xFFFFFF)
        if message_id is not None and message_id not in NAMES_BY_ID:
            self.ack(r, UNSUPPORTED)  # e.g. a message this vehicle never sends
            return
        server = self.server
        ok = message_id is not None and server.scheduler.set_interval(message_id, r.p[1], server.autopilot.t_s)
        self.ack(r, ACCEPTED if ok else DENIED)

    def roi(self, r: Request):
        """DO_SET_ROI_LOCATION: the ROI at params 5-7 (COMMAND_INT x, y, z), latitude and longitude required
        (the altitude, unused by the heading, may be unset); param1, the gimbal, is not used (none here)."""
        ap = self.server.autopilot
        try:
            north, east, down = local_target(r.msg, self.server.home)
        except FieldError as exc:
            return ap.refuse(f"ROI denied: {exc}")
        if north is None:
            return ap.refuse("ROI denied: needs a latitude and a longitude")
        if math.hypot(north, east) > offboard.MAX_HORIZONTAL_M:
            return ap.refuse("ROI denied: too far from home")
        return ap.set_roi(np.array([north, east, 0.0 if down is None else down]))

    def gripper(self, r: Request):
        """DO_GRIPPER: param1 the gripper (NaN, 0 or 1: the payload's, the only one), param2 0 release,
        1 grab (MAV_GRIPPER_ACTIONS), as PX4's payload deliverer takes it."""
        ap = self.server.autopilot
        instance, action = param_int(r.p[0], default=1, low=0, high=1), param_int(r.p[1], low=0, high=1)
        if instance is None or action is None:
            return ap.refuse("Gripper denied: no such gripper or action")
        return ap.gripper(release=action == mavlink.GRIPPER_ACTION_RELEASE)

    def set_actuator(self, r: Request):
        """DO_SET_ACTUATOR (PX4's "Peripheral via Actuator Set"): set 0 (param7) actuator 1 (param1) is the
        payload's gripper, > 0 releases and < 0 holds (0 and NaN leave it); actuators 2-6 have nothing
        connected and must be NaN or 0."""
        ap, msg = self.server.autopilot, r.msg
        long = msg.get_type() == "COMMAND_LONG"  # COMMAND_INT's x and y are integers: no actuator values
        index = param_int(msg.param7 if long else msg.z, default=0, low=0, high=0)
        values = [*r.p, msg.param5 if long else math.nan, msg.param6 if long else math.nan]
        if index is None or any(math.isinf(v) or abs(v) > 1.0 for v in values if not math.isnan(v)):
            return ap.refuse("Actuator denied: set 0 only, values in [-1, 1]")
        if any(not math.isnan(v) and v != 0.0 for v in values[1:]):
            return ap.refuse("Actuator denied: only actuator 1 (the payload gripper) is connected")
        if math.isnan(values[0]) or values[0] == 0.0:
            return Outcome(True, "")
        return ap.gripper(release=values[0] > 0.0)

    def flight_termination(self, r: Request) -> None:
        """DO_FLIGHTTERMINATION: param1 > 0.5 terminates (the motors stop and stay stopped until a reboot), as
        PX4's commander takes it; param1 below 0.5 has nothing to undo (PX4 cannot undo a termination)."""
        p1 = r.p[0]
        if not math.isfinite(p1) or p1 < 0:
            self.ack(r, DENIED)
            return
        self.outcome(r, self.server.autopilot.terminate() if p1 > 0.5 else None)

    def preflight_calibration(self, r: Request) -> None:
        """PREFLIGHT_CALIBRATION as PX4's commander takes it (:mod:`sitl.autopilot.calibration`): param1 1 gyro,
        param2 1 magnetometer, param5 1 (or 4, PX4's quick) accelerometer, 2 level horizon; every param 0
        (or NaN: unset) cancels. ACCEPTED, then the ``[cal]`` messages; TEMPORARILY_REJECTED armed or while one runs;
        UNSUPPORTED for the calibrations there is nothing of to calibrate (barometer, RC, airspeed, ESCs)."""
        m = r.msg
        tail = (m.param5, m.param6, m.param7) if m.get_type() == "COMMAND_LONG" else (float(m.x), float(m.y), m.z)
        p = [0.0 if math.isnan(v) else v for v in (*r.p, *tail)]  # unset (MAVSDK's NaN) is "not this one"
        calibration = self.server.autopilot.calibration
        if all(v == 0.0 for v in p):
            calibration.cancel()
            self.ack(r, ACCEPTED)
            return
        kinds = [kind for index, values, kind in ((0, (1.0,), GYRO), (1, (1.0,), MAG), (4, (1.0, 4.0), ACCEL),
                                                  (4, (2.0,), LEVEL)) if p[index] in values]
        others = [v for i, v in enumerate(p) if i not in (0, 1, 4) and v != 0.0]
        if len(kinds) != 1 or others:
            self.ack(r, UNSUPPORTED)
            return
        refused = calibration.start(kinds[0])
        self.ack(r, mavlink.MAV_RESULT_TEMPORARILY_REJECTED if refused else ACCEPTED)
        if refused:
            self.server.statustext(f"[cal] calibration refused: {refused}", mavlink.MAV_SEVERITY_WARNING)

    def preflight_storage(self, r: Request) -> None:
        """PREFLIGHT_STORAGE, param1: 0 reload and 1 save the parameters (the vehicle's memory is its storage:
        both are accepted and change nothing), 2 reset every parameter to its default (QGroundControl's
        "Reset all to firmware's defaults"), only while disarmed, as PX4; the others are unsupported."""
        action = param_int(r.p[0], low=0, high=255)
        if action in (0, 1):
            self.ack(r, ACCEPTED)
        elif action == 2:
            server = self.server
            if server.autopilot.armed:
                server.statustext("Parameter reset denied: armed")
                self.ack(r, DENIED)
                return
            changed = server.params.reset_to_defaults()
            self.ack(r, ACCEPTED)
            server.statustext(f"Parameters reset to defaults ({changed} changed)")
        else:
            self.ack(r, DENIED if action is None else UNSUPPORTED)

    def reboot(self, r: Request) -> None:
        """PREFLIGHT_REBOOT_SHUTDOWN: param1 1 reboots the autopilot (only disarmed, as PX4), answered
        first; the process then restarts the vehicle state (:meth:`sitl.process.runtime.Sitl.reboot`).
        Shutdown (2) and the other components' requests have nothing to act on and are unsupported."""
        server, what = self.server, param_int(r.p[0], default=0)
        if what == 1:
            if server.autopilot.armed:
                server.statustext("Reboot denied: armed")
                self.ack(r, DENIED)
                return
            self.ack(r, ACCEPTED)
            server.statustext("Rebooting")
            server.reboot_requested = True
        elif what == 0:
            self.ack(r, ACCEPTED)  # "do nothing for the autopilot"
        else:
            self.ack(r, UNSUPPORTED)

    # ------------------------------------------------- commands with a position
    def reposition(self, r: Request):
        """DO_REPOSITION: speed (param1: -1, 0 or NaN keep the cruise speed), flags (param2), yaw
        (param4 [rad], NaN keeps it), location (params 5-7, unset fields kept)."""
        ap, p = self.server.autopilot, r.p
        try:
            north, east, down = local_target(r.msg, self.server.home)
        except FieldError as why:
            return ap.refuse(f"Reposition denied: {why}")
        speed = None if math.isnan(p[0]) or p[0] <= 0 else p[0]
        if speed is not None and speed > ap.params.max_speed_m_s:
            return ap.refuse(f"Reposition denied: speed {speed:g} m/s above MPC_XY_VEL_MAX")
        flags = param_int(p[1], default=0, low=0)
        if flags is None:
            return ap.refuse("Reposition denied: bad flags")
        yaw = None if math.isnan(p[3]) else p[3]
        if yaw is not None and not math.isfinite(yaw):
            return ap.refuse("Reposition denied: yaw not finite")
        if yaw is not None:
            yaw = wrap_pi(yaw)
        return ap.reposition(north, east, down, speed, yaw, bool(flags & REPOSITION_CHANGE_MODE))

    def change_altitude(self, r: Request):
        """DO_CHANGE_ALTITUDE: param1 altitude [m], param2 its frame (0 AMSL, 3 relative to home; NaN
        is relative). The vehicle holds at that altitude over where it is (PX4 switches to Hold)."""
        ap, p = self.server.autopilot, r.p
        frame = param_int(p[1], default=3)
        if frame not in (0, 3, 5, 6) or not math.isfinite(p[0]):
            return ap.refuse("Change altitude denied: bad altitude or frame")
        altitude_above = p[0] if frame in (3, 6) else p[0] - self.server.home.altitude_amsl_m
        return ap.reposition(None, None, -altitude_above, None, None, True)

    def orbit(self, r: Request):
        """DO_ORBIT: radius (param1 [m], > 0 clockwise, < 0 counter-clockwise), tangential speed
        (param2, NaN: the cruise speed), yaw behaviour (param3, NaN: face the centre), orbits (param4,
        NaN or 0: forever), centre (params 5-7; unset: where the vehicle is, at its altitude).

        The altitude is AMSL whatever the COMMAND_INT's frame, as PX4 reads it: MAVSDK's ``do_orbit``
        sends its ``absolute_altitude_m`` in a frame relative to home."""
        ap, p = self.server.autopilot, r.p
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
            north, east, down = local_target(r.msg, self.server.home, frame_relative=False)
        except FieldError as why:
            return ap.refuse(f"Orbit denied: {why}")
        here = ap.position()
        centre = (here[0] if north is None else north, here[1] if east is None else east,
                  here[2] if down is None else down)
        if -centre[2] > ap.params.max_altitude_m or centre[2] > -0.5:
            return ap.refuse("Orbit denied: altitude out of range")
        return ap.orbit(centre, abs(radius), math.copysign(speed, radius), behaviour, turns)

    def set_home(self, r: Request):
        """DO_SET_HOME: param1 1 sets home where the vehicle is, else at params 5-7 (the local frame's
        origin stays: home is the point RTL returns to and HOME_POSITION reports)."""
        server = self.server
        ap = server.autopilot
        if param_int(r.p[0], default=0) == 1:
            here = ap.position()
            ap.home_ned = np.array([here[0], here[1], min(here[2], 0.0) if ap.vehicle.landed else here[2]])
        else:
            try:
                north, east, down = local_target(r.msg, server.home)
            except FieldError as why:
                return ap.refuse(f"Set home denied: {why}")
            if north is None or down is None:
                return ap.refuse("Set home denied: no location")
            if offboard.position_problem((north, east, down)):  # the setpoints' range: 1 km, 500 m up
                return ap.refuse("Set home denied: too far from the origin")
            ap.home_ned = np.array([north, east, down])
        server.broadcast(server.build("HOME_POSITION"))
        return ap.say("Home set")


def ack_to(msg, result: int, link: UdpLink, addr) -> None:
    """COMMAND_ACK of ``msg`` with ``result``, to its sender."""
    link.send(mavlink.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(),
                                                  msg.get_srcComponent()), addr)
