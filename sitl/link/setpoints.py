"""What a client steers with: offboard setpoints, sticks (MANUAL_CONTROL, RC_CHANNELS_OVERRIDE) and SET_MODE,
turned into the autopilot's requests. None of these has an answer in MAVLink: a refusal is said in a STATUSTEXT (at most
one in :data:`REFUSAL_EVERY`, a stream of bad setpoints must not become a stream of texts)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from sitl.contract import offboard
from sitl.contract.layout import YAW
from sitl.contract.modes import Mode
from sitl.link.streams import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

if TYPE_CHECKING:
    from sitl.link.server import VehicleServer

REFUSAL_EVERY = 50
FOLLOW_VELOCITY = 2
"""FOLLOW_TARGET's ``est_capabilities`` bit for a velocity (bit 0 is the position, 2 acceleration...)."""


class Setpoints:
    """The handlers of SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT, SET_ATTITUDE_TARGET, MANUAL_CONTROL, SET_MODE."""

    def __init__(self, server: VehicleServer) -> None:
        self.server = server

    def position_target(self, msg) -> None:
        """SET_POSITION_TARGET_LOCAL_NED (every frame of :mod:`sitl.contract.offboard`) or _GLOBAL_INT
        (frames 5 and 6), turned into a local NED setpoint."""
        ap, home = self.server.autopilot, self.server.home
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
                self._refused(f"Offboard setpoint ignored: frame {frame} not supported")
                return
            position = None
            if position_used:
                altitude = msg.alt + (home.altitude_amsl_m if frame == offboard.FRAME_GLOBAL_RELATIVE_ALT_INT else 0.0)
                position = home.to_ned(msg.lat_int * 1e-7, msg.lon_int * 1e-7, altitude)
        else:
            if frame not in offboard.LOCAL_FRAMES:
                self._refused(f"Offboard setpoint ignored: frame {frame} not supported")
                return
            position = (msg.x, msg.y, msg.z) if position_used else None
            position, velocity, acceleration = offboard.to_local_ned(
                frame, position, velocity, acceleration, tuple(ap.position()), float(ap.vehicle.estimate[YAW]))
        outcome = ap.offboard_setpoint(position, velocity, yaw, acceleration, yaw_rate)
        if not outcome.accepted:
            self._refused(outcome.message)

    def attitude_target(self, msg) -> None:
        """SET_ATTITUDE_TARGET: attitude + thrust, or body rates + thrust (MAVSDK's set_attitude and
        set_attitude_rate). A message that ignores the thrust is refused: the vehicle cannot guess it."""
        mask = msg.type_mask
        attitude = None
        if not mask & offboard.ATTITUDE_IGNORED:
            attitude = offboard.quaternion_to_euler(msg.q)
            if attitude is None:
                self._refused("Offboard setpoint ignored: quaternion not a rotation")
                return
        rates = None
        if attitude is None and mask & offboard.BODY_RATES_IGNORED != offboard.BODY_RATES_IGNORED:
            rates = tuple(0.0 if mask & bit else value for bit, value in zip(
                (offboard.BODY_ROLL_RATE_IGNORED, offboard.BODY_PITCH_RATE_IGNORED, offboard.BODY_YAW_RATE_IGNORED),
                (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate), strict=True))
        thrust = None if mask & offboard.THRUST_IGNORED else msg.thrust
        outcome = self.server.autopilot.offboard_attitude(attitude, rates, thrust)
        if not outcome.accepted:
            self._refused(outcome.message)

    def _refused(self, message: str) -> None:
        counters = self.server.counters
        counters.setpoints_ignored += 1
        if counters.setpoints_ignored % REFUSAL_EVERY == 1:
            self.server.statustext(message)

    def manual_control(self, msg) -> None:
        """MANUAL_CONTROL (the joystick) or RC_CHANNELS_OVERRIDE (the transmitter): sticks."""
        ap = self.server.autopilot
        if msg.get_type() == "RC_CHANNELS_OVERRIDE":
            outcome = ap.rc_override(msg)
        else:
            outcome = ap.manual_control(msg.x, msg.y, msg.z, msg.r)
        if not outcome.accepted:
            counters = self.server.counters
            counters.manual_ignored += 1
            if counters.manual_ignored % REFUSAL_EVERY == 1:
                self.server.statustext(outcome.message)

    def follow_target(self, msg) -> None:
        """FOLLOW_TARGET (MAVSDK's ``follow_me``, QGroundControl's Follow Me): the target's position (lat, lon
        in degrees x 1e7, altitude AMSL) and, when ``est_capabilities`` has its velocity bit and the values are
        numbers, its NED velocity; for Follow mode (:mod:`sitl.autopilot.follow_target`)."""
        if not (-900_000_000 <= msg.lat <= 900_000_000 and -1_800_000_000 <= msg.lon <= 1_800_000_000
                and math.isfinite(msg.alt) and abs(msg.alt) < 1e5):
            self._refused("Follow target ignored: position out of range")
            return
        position = self.server.home.to_ned(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt)
        velocity = None
        if msg.est_capabilities & FOLLOW_VELOCITY and all(math.isfinite(v) and abs(v) < 100.0 for v in msg.vel):
            velocity = tuple(float(v) for v in msg.vel)
        self.server.autopilot.follow_target_report(position, velocity)

    def set_mode(self, msg) -> None:
        """SET_MODE (QGroundControl's route for PX4): the same rule as DO_SET_MODE, but no ACK exists,
        so a refusal is said in a STATUSTEXT and the next HEARTBEAT shows the mode either way."""
        server = self.server
        mode = Mode.from_custom_mode(msg.custom_mode) if msg.base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else None
        if mode is None:
            server.statustext(f"Mode change denied: custom mode 0x{msg.custom_mode:08x} unknown",
                              mavlink.MAV_SEVERITY_WARNING)
        else:
            server.autopilot.set_mode(mode)  # a refusal is announced by the autopilot
        server.flush_messages()
        server.send_heartbeat()
