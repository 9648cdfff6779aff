"""The vehicle's failure units and failure types: what MAV_CMD_INJECT_FAILURE can break, and how.

The vocabulary the model's failures (:mod:`sitl.model.failures`), the autopilot's health checks and the
command that injects them share. Types are MAVLink's FAILURE_TYPE values; units are this vehicle's own
(five sensors, two rotors, two tilt servos), numbered as the health bits the failsafes report.
"""

from __future__ import annotations

# FAILURE_TYPE values (MAVLink common.xml).
TYPE_OK, TYPE_OFF, TYPE_STUCK, TYPE_GARBAGE, TYPE_WRONG, TYPE_SLOW, TYPE_DELAYED, TYPE_INTERMITTENT = range(8)
# The units this vehicle has: five sensors, two rotors, two tilt servos.
U_GYRO, U_ACCEL, U_MAG, U_BARO, U_GPS, U_MOTOR_RIGHT, U_MOTOR_LEFT, U_SERVO_RIGHT, U_SERVO_LEFT = range(9)
N_SENSORS, N_UNITS = 5, 9
SENSOR_TYPES = (TYPE_OFF, TYPE_STUCK, TYPE_GARBAGE, TYPE_WRONG)
"""What every sensor can be made to do; the GPS can also be INTERMITTENT."""
MOTOR_TYPES = (TYPE_OFF, TYPE_WRONG)
SERVO_TYPES = (TYPE_STUCK, TYPE_SLOW)
UNIT_NAMES = ("gyro", "accelerometer", "magnetometer", "barometer", "GPS", "right rotor", "left rotor",
              "right tilt servo", "left tilt servo")
"""The units (U_*), as the announcements name them."""


def unit_names(mask: int) -> list[str]:
    """The names of the units whose bit is set in ``mask`` (bit k: unit k), in the units' order."""
    return [name for unit, name in enumerate(UNIT_NAMES) if mask & (1 << unit)]
