"""MAV_CMD_INJECT_FAILURE as PX4 SITL takes it: MAVLink's failure units and types onto the vehicle's own.

The vehicle's units and what each can suffer are :mod:`sitl.contract.failure_units`'; this module only maps
MAVLink's numbering onto them and says what was done.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from sitl.contract import failure_units as failures
from sitl.contract.failure_units import UNIT_NAMES
from sitl.contract.fields import param_int

if TYPE_CHECKING:
    from sitl.link.server import VehicleServer

FAILURE_TYPE_NAMES = ("ok", "off", "stuck", "garbage", "wrong", "slow", "delayed", "intermittent")
SENSOR_UNITS = {mavlink.FAILURE_UNIT_SENSOR_GYRO: failures.U_GYRO, mavlink.FAILURE_UNIT_SENSOR_ACCEL: failures.U_ACCEL,
                mavlink.FAILURE_UNIT_SENSOR_MAG: failures.U_MAG, mavlink.FAILURE_UNIT_SENSOR_BARO: failures.U_BARO,
                mavlink.FAILURE_UNIT_SENSOR_GPS: failures.U_GPS}
ACTUATOR_UNITS = {mavlink.FAILURE_UNIT_SYSTEM_MOTOR: (failures.U_MOTOR_RIGHT, failures.U_MOTOR_LEFT),
                  mavlink.FAILURE_UNIT_SYSTEM_SERVO: (failures.U_SERVO_RIGHT, failures.U_SERVO_LEFT)}
"""Motors and servos: instance 1 the right one, 2 the left."""


def failure_units(unit: int, instance: int) -> tuple[int, ...]:
    """Our units (U_*) for a MAV_CMD_INJECT_FAILURE unit and instance (0: all; motors and servos 1 right, 2 left);
    () for a unit this vehicle does not have."""
    if unit in SENSOR_UNITS:
        return (SENSOR_UNITS[unit],) if instance in (0, 1) else ()
    if unit in ACTUATOR_UNITS and instance <= 2:
        pair = ACTUATOR_UNITS[unit]
        return pair if instance == 0 else (pair[instance - 1],)
    return ()


def allowed_types(unit: int) -> tuple[int, ...]:
    """The failure types a MAVLink unit can be given (besides OK, which clears)."""
    if unit == mavlink.FAILURE_UNIT_SYSTEM_MOTOR:
        return failures.MOTOR_TYPES
    if unit == mavlink.FAILURE_UNIT_SYSTEM_SERVO:
        return failures.SERVO_TYPES
    return failures.SENSOR_TYPES + ((failures.TYPE_INTERMITTENT,) if unit == mavlink.FAILURE_UNIT_SENSOR_GPS else ())


def inject(server: VehicleServer, p: list[float]) -> int:
    """Params 1-3 (unit, type, instance): denied unless SYS_FAILURE_EN is 1; units and types this vehicle
    does not have are unsupported. Says what it did in a STATUSTEXT; returns the MAV_RESULT."""
    ap = server.autopilot
    if ap.params.failure_injection != 1:
        server.statustext("Failure injection denied: SYS_FAILURE_EN is 0", mavlink.MAV_SEVERITY_WARNING)
        return mavlink.MAV_RESULT_DENIED
    unit, kind, instance = param_int(p[0], low=0, high=255), param_int(p[1], low=0, high=255), \
        param_int(p[2], default=0, low=0, high=255)
    if unit is None or kind is None or instance is None:
        return mavlink.MAV_RESULT_DENIED
    targets = failure_units(unit, instance)
    if not targets or (kind != failures.TYPE_OK and kind not in allowed_types(unit)):
        server.statustext(f"Failure injection: unit {unit} instance {instance} type {kind} not supported",
                          mavlink.MAV_SEVERITY_WARNING)
        return mavlink.MAV_RESULT_UNSUPPORTED
    for target in targets:
        ap.vehicle.inject_failure(target, kind)
    names = ", ".join(UNIT_NAMES[t] for t in targets)
    text = f"Failure cleared: {names}" if kind == failures.TYPE_OK else \
        f"Failure injected: {names} {FAILURE_TYPE_NAMES[kind]}"
    server.statustext(text, mavlink.MAV_SEVERITY_WARNING)
    return mavlink.MAV_RESULT_ACCEPTED
