"""Offboard setpoints as both sides read them: SET_POSITION_TARGET_LOCAL_NED's type mask and the ranges
a setpoint must keep to (contract section 12).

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

MAX_HORIZONTAL_M = 1000.0
"""|x| and |y| of a setpoint position, NED [m]."""
DOWN_RANGE_M = (-500.0, 10.0)
"""z of a setpoint position, NED [m] (500 m up to 10 m below home)."""
MAX_SPEED_M_S = 20.0
MAX_ACCELERATION_M_S2 = 50.0


def position_problem(position) -> str:
    """Why a setpoint position is out of range ("" when it is not)."""
    x, y, z = position
    if abs(x) > MAX_HORIZONTAL_M or abs(y) > MAX_HORIZONTAL_M or not DOWN_RANGE_M[0] <= z <= DOWN_RANGE_M[1]:
        return "setpoint position out of range"
    return ""


def setpoint_problem(position, velocity, yaw, acceleration=None) -> str:
    """Why an offboard setpoint is refused ("" when it is not). ``None`` marks a field not used.

    Refused: neither position nor velocity used; a used field not finite; a position out of range
    (:func:`position_problem`); a velocity component above 20 m/s; an acceleration component above
    50 m/s^2; |yaw| > 2 pi.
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
    return ""
