"""Offboard setpoints as both sides read them: the type masks of SET_POSITION_TARGET_LOCAL_NED /
GLOBAL_INT and SET_ATTITUDE_TARGET, the frames, and the ranges a setpoint must keep to.

Frames (MAVLink's definitions; rotations by the heading only, as PX4 applies them):

- ``MAV_FRAME_LOCAL_NED`` (1): as given.
- ``MAV_FRAME_LOCAL_OFFSET_NED`` (7): the position is an offset from the vehicle, NED.
- ``MAV_FRAME_BODY_NED`` (8): the position is local NED; velocity and acceleration are forward,
  right, down (rotated by the heading).
- ``MAV_FRAME_BODY_OFFSET_NED`` (9) and ``MAV_FRAME_BODY_FRD`` (12): position, velocity and
  acceleration are forward, right, down, the position an offset from the vehicle.

Yaw is a heading (NED, absolute) in every frame; a yaw rate is the heading's rate.

The ground station checks a file of targets with the same rule the vehicle applies to each setpoint, so
that a plan it accepts is one the vehicle flies.
"""

from __future__ import annotations

import math

# POSITION_TARGET_TYPEMASK bits: a set bit means "ignore this field".
POSITION_IGNORED = 0x7
VELOCITY_IGNORED = 0x38
ACCELERATION_IGNORED = 0x1C0
ACCELERATION_IS_FORCE = 0x200
YAW_IGNORED = 0x400
YAW_RATE_IGNORED = 0x800

# ATTITUDE_TARGET_TYPEMASK bits: a set bit means "ignore this field".
BODY_ROLL_RATE_IGNORED, BODY_PITCH_RATE_IGNORED, BODY_YAW_RATE_IGNORED = 0x1, 0x2, 0x4
THRUST_IGNORED, ATTITUDE_IGNORED = 0x40, 0x80
BODY_RATES_IGNORED = 0x7

FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED, FRAME_BODY_NED, FRAME_BODY_OFFSET_NED, FRAME_BODY_FRD = 1, 7, 8, 9, 12
LOCAL_FRAMES = (FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED, FRAME_BODY_NED, FRAME_BODY_OFFSET_NED, FRAME_BODY_FRD)
FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT = 5, 6
GLOBAL_FRAMES = (FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT)

MAX_HORIZONTAL_M = 1000.0
"""|x| and |y| of a setpoint position, NED [m]."""
DOWN_RANGE_M = (-500.0, 10.0)
"""z of a setpoint position, NED [m] (500 m up to 10 m below home)."""
MAX_SPEED_M_S = 20.0
MAX_ACCELERATION_M_S2 = 50.0
MAX_BODY_RATE_RAD_S = 10.0


def _heading(vector, yaw_rad: float):
    """Forward, right, down rotated into north, east, down by the heading."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    f, r, d = vector
    return (c * f - s * r, s * f + c * r, d)


def to_local_ned(frame: int, position, velocity, acceleration, here_ned, yaw_rad: float):
    """(position, velocity, acceleration) of a setpoint in ``frame``, in the local NED frame.

    ``None`` marks a field not used and stays None; ``here_ned`` and ``yaw_rad`` are where the vehicle
    is and its heading (for the offset and body frames). Raises ValueError for a frame not listed in
    the module's docstring.
    """
    if frame not in LOCAL_FRAMES:
        raise ValueError(f"frame {frame} not supported for local setpoints")
    body = frame in (FRAME_BODY_NED, FRAME_BODY_OFFSET_NED, FRAME_BODY_FRD)
    if position is not None:
        if frame in (FRAME_BODY_OFFSET_NED, FRAME_BODY_FRD):
            position = tuple(h + o for h, o in zip(here_ned, _heading(position, yaw_rad), strict=True))
        elif frame == FRAME_LOCAL_OFFSET_NED:
            position = tuple(h + o for h, o in zip(here_ned, position, strict=True))
    if body and velocity is not None:
        velocity = _heading(velocity, yaw_rad)
    if body and acceleration is not None:
        acceleration = _heading(acceleration, yaw_rad)
    return position, velocity, acceleration


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of ZYX Euler angles (roll, pitch, yaw) [rad]: the inverse of :func:`quaternion_to_euler`."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def quaternion_to_euler(q) -> tuple[float, float, float] | None:
    """ZYX roll, pitch, yaw of a quaternion (w, x, y, z), normalised first; None if it is not finite or
    too far from unit length (norm outside [0.5, 1.5]) to be meant as a rotation."""
    if not all(math.isfinite(v) for v in q):
        return None
    norm = math.sqrt(sum(v * v for v in q))
    if not 0.5 <= norm <= 1.5:
        return None
    w, x, y, z = (v / norm for v in q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def attitude_problem(attitude, body_rates, thrust) -> str:
    """Why an attitude or body-rate setpoint is refused ("" when it is not). ``None`` marks a field not used.

    Refused: neither attitude nor rates; a thrust that is not in [0, 1] (collective, of the rotors'
    maximum); an attitude or rate not finite; a rate above 10 rad/s.
    """
    if attitude is None and body_rates is None:
        return "setpoint uses neither attitude nor body rates"
    if thrust is None or not math.isfinite(thrust) or not 0.0 <= thrust <= 1.0:
        return "setpoint thrust not in [0, 1]"
    for name, values in (("attitude", attitude), ("body rates", body_rates)):
        if values is not None and not all(math.isfinite(v) for v in values):
            return f"setpoint {name} not finite"
    if body_rates is not None and max(abs(v) for v in body_rates) > MAX_BODY_RATE_RAD_S:
        return "setpoint body rate above 10 rad/s"
    return ""


def position_problem(position) -> str:
    """Why a setpoint position is out of range ("" when it is not)."""
    x, y, z = position
    if abs(x) > MAX_HORIZONTAL_M or abs(y) > MAX_HORIZONTAL_M or not DOWN_RANGE_M[0] <= z <= DOWN_RANGE_M[1]:
        return "setpoint position out of range"
    return ""


def setpoint_problem(position, velocity, yaw, acceleration=None, yaw_rate=None) -> str:
    """Why an offboard setpoint is refused ("" when it is not). ``None`` marks a field not used.

    Refused: neither position nor velocity used; a used field not finite; a position out of range
    (:func:`position_problem`); a velocity component above 20 m/s; an acceleration component above
    50 m/s^2; |yaw| > 2 pi; a yaw rate not finite or above 10 rad/s.
    """
    if position is None and velocity is None:
        return "setpoint uses neither position nor velocity"
    for name, values in (("position", position), ("velocity", velocity), ("acceleration", acceleration),
                         ("yaw", None if yaw is None else [yaw])):
        if values is not None and not all(math.isfinite(v) for v in values):
            return f"setpoint {name} is not finite"
    if position is not None and position_problem(position):
        return position_problem(position)
    if velocity is not None and max(abs(v) for v in velocity) > MAX_SPEED_M_S:
        return "setpoint velocity above 20 m/s"
    if acceleration is not None and max(abs(a) for a in acceleration) > MAX_ACCELERATION_M_S2:
        return "setpoint acceleration above 50 m/s^2"
    if yaw is not None and abs(yaw) > 2 * math.pi:
        return "setpoint yaw beyond 2 pi"
    if yaw_rate is not None and not (math.isfinite(yaw_rate) and abs(yaw_rate) <= MAX_BODY_RATE_RAD_S):
        return "setpoint yaw rate not finite or above 10 rad/s"
    return ""
