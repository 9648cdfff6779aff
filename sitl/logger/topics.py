"""What the flight log records: one :class:`Topic` per ULog message, each a function of one recorded instant.

Where a quantity has a PX4 uORB topic, the topic and its fields carry PX4's names and units, so that Flight
Review, PlotJuggler and pyulog scripts written for PX4 logs read ours (``vehicle_local_position.x``,
``vehicle_attitude.q``, ``battery_status.voltage_v``...). What PX4 has no topic for is under ``bicopter_*``:
the true state, the estimate with the filter's disturbances, the control inputs and the tilt angles.

The estimate's "angular velocity" and the gyro's rates are the model's Euler angle rates (the paper's
states), as the MAVLink streams report them. Every message's ``timestamp`` is the instant it was logged (the
truth's); the estimate's topics carry PX4's ``timestamp_sample`` too: the instant the estimate is for, when its
sensors were read, a control period earlier in flight (as the MAVLink streams stamp it).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sitl.autopilot.telemetry import Telemetry, pwm_outputs
from sitl.contract import offboard
from sitl.contract.failure_units import U_BARO, U_GPS
from sitl.contract.flight_log_topics import (
    ACTUATOR_OUTPUTS,
    ANGULAR_VELOCITY,
    ARMING_STATE_ARMED,
    ARMING_STATE_STANDBY,
    ATTITUDE,
    BATTERY,
    CONTROL,
    ESTIMATE,
    GLOBAL_POSITION,
    LOCAL_POSITION,
    SENSOR_COMBINED,
    SETPOINT,
    STATE_FIELDS,
    STATUS,
    TRUTH,
)
from sitl.contract.geodesy import Home
from sitl.contract.layout import N_STATES, PITCH, PITCH_RATE, ROLL, ROLL_RATE, VX, VY, VZ, YAW, YAW_RATE, X, Y, Z
from sitl.contract.modes import Mode, nav_state

ULOG_TYPES = {"uint64_t": "<u8", "uint32_t": "<u4", "int32_t": "<i4", "uint8_t": "u1", "bool": "u1",
              "float": "<f4", "double": "<f8"}
"""ULog field types and the numpy types their samples are kept in."""



@dataclass(frozen=True)
class Topic:
    """One logged ULog message: its fields after ``timestamp`` and how a snapshot fills them.

    ``fields`` are ``(ulog type, name, count)``, count 0 for a scalar; ``sample(telemetry, home)`` returns
    the values in that order, an array field as a sequence of its ``count`` values.
    """

    name: str
    fields: tuple[tuple[str, str, int], ...]
    rate_hz: float
    sample: Callable[[Telemetry, Home], tuple]

    @property
    def dtype(self) -> np.dtype:
        """The samples' numpy layout, ``timestamp`` [µs since boot] first."""
        return np.dtype([("timestamp", "<u8")] + [(name, ULOG_TYPES[kind], (count,)) if count else
                                                  (name, ULOG_TYPES[kind]) for kind, name, count in self.fields])

    @property
    def format(self) -> str:
        """The ULog format definition, ``name:uint64_t timestamp;float x;...``."""
        parts = [f"{kind}[{count}] {name};" if count else f"{kind} {name};" for kind, name, count in self.fields]
        return f"{self.name}:uint64_t timestamp;" + "".join(parts)


def _floats(*names: str) -> tuple[tuple[str, str, int], ...]:
    return tuple(("float", name, 0) for name in names)


def _local_position(t: Telemetry, home: Home) -> tuple:
    e, gps_ok = t.estimate, not t.unhealthy_units & (1 << U_GPS)
    baro_ok = not t.unhealthy_units & (1 << U_BARO)
    _, std, _ = t.estimator
    return (t.estimate_t_us, e[X], e[Y], e[Z], e[VX], e[VY], e[VZ], e[YAW], gps_ok, baro_ok, gps_ok, gps_ok,
            home.latitude_deg, home.longitude_deg, home.altitude_amsl_m, math.hypot(std[X], std[Y]), std[Z])


def _attitude(t: Telemetry, home: Home) -> tuple:
    e = t.estimate
    return t.estimate_t_us, offboard.euler_to_quaternion(e[ROLL], e[PITCH], e[YAW])


def _angular_velocity(t: Telemetry, home: Home) -> tuple:
    e = t.estimate
    return t.estimate_t_us, (e[ROLL_RATE], e[PITCH_RATE], e[YAW_RATE])


def _sensor_combined(t: Telemetry, home: Home) -> tuple:
    y = t.measurement
    dt_us = round(t.dt_s * 1e6)
    return (y[ROLL_RATE], y[PITCH_RATE], y[YAW_RATE]), dt_us, 0, t.specific_force, dt_us


def _global_position(t: Telemetry, home: Home) -> tuple:
    e = t.estimate
    lat, lon, alt = home.to_global(e[X], e[Y], e[Z])
    _, std, _ = t.estimator
    return t.estimate_t_us, lat, lon, alt, math.hypot(std[X], std[Y]), std[Z]


def _status(t: Telemetry, home: Home) -> tuple:
    mode = Mode.from_custom_mode(t.custom_mode)
    arming = ARMING_STATE_ARMED if t.armed else ARMING_STATE_STANDBY
    return nav_state(mode), arming, t.terminated, t.unhealthy_units, t.landed_state


def _battery(t: Telemetry, home: Home) -> tuple:
    b = t.battery
    return b.voltage_v, b.current_a, b.used_mah, b.remaining, b.cells, b.level, b.energy_j / 3600.0


def _actuator_outputs(t: Telemetry, home: Home) -> tuple:
    pwm = pwm_outputs(t)
    return len(pwm), (*pwm, *([0.0] * (16 - len(pwm))))


def _setpoint(t: Telemetry, home: Home) -> tuple:
    r = t.reference_state
    return r[X], r[Y], r[Z], r[VX], r[VY], r[VZ], r[YAW]


def _truth(t: Telemetry, home: Home) -> tuple:
    return tuple(t.truth)


def _estimate(t: Telemetry, home: Home) -> tuple:
    return (*t.estimate, t.disturbance_estimate)


def _control(t: Telemetry, home: Home) -> tuple:
    applied, commanded, saturation = t.actuators
    (omega_r, omega_l, tilt_r, tilt_l), _, _ = t.rotor_commands
    return applied, commanded, (omega_r, omega_l), (tilt_r, tilt_l), saturation


TOPICS = (
    Topic(LOCAL_POSITION,
          (("uint64_t", "timestamp_sample", 0), *_floats("x", "y", "z", "vx", "vy", "vz", "heading"),
           ("bool", "xy_valid", 0), ("bool", "z_valid", 0), ("bool", "v_xy_valid", 0), ("bool", "v_z_valid", 0),
           ("double", "ref_lat", 0), ("double", "ref_lon", 0), ("float", "ref_alt", 0), *_floats("eph", "epv")),
          50.0, _local_position),
    Topic(ATTITUDE, (("uint64_t", "timestamp_sample", 0), ("float", "q", 4)), 50.0, _attitude),
    Topic(ANGULAR_VELOCITY, (("uint64_t", "timestamp_sample", 0), ("float", "xyz", 3)), 50.0,
          _angular_velocity),
    Topic(SENSOR_COMBINED, (("float", "gyro_rad", 3), ("uint32_t", "gyro_integral_dt", 0),
                              ("int32_t", "accelerometer_timestamp_relative", 0), ("float", "accelerometer_m_s2", 3),
                              ("uint32_t", "accelerometer_integral_dt", 0)), 50.0, _sensor_combined),
    Topic(GLOBAL_POSITION, (("uint64_t", "timestamp_sample", 0), ("double", "lat", 0),
                                      ("double", "lon", 0), *_floats("alt", "eph", "epv")), 10.0, _global_position),
    Topic(SETPOINT, _floats("x", "y", "z", "vx", "vy", "vz", "yaw"), 50.0, _setpoint),
    Topic(STATUS, (("uint8_t", "nav_state", 0), ("uint8_t", "arming_state", 0),
                             ("bool", "flight_terminated", 0), ("uint32_t", "unhealthy_units", 0),
                             ("uint8_t", "landed_state", 0)), 5.0, _status),
    Topic(BATTERY, (*_floats("voltage_v", "current_a", "discharged_mah", "remaining"),
                             ("uint8_t", "cell_count", 0), ("uint8_t", "warning", 0), ("float", "discharged_wh", 0)),
          2.0, _battery),
    Topic(ACTUATOR_OUTPUTS, (("uint32_t", "noutputs", 0), ("float", "output", 16)), 10.0, _actuator_outputs),
    Topic(TRUTH, _floats(*STATE_FIELDS), 50.0, _truth),
    Topic(ESTIMATE, (*_floats(*STATE_FIELDS), ("float", "disturbance", N_STATES // 2)), 50.0, _estimate),
    Topic(CONTROL, (("float", "u_applied", 4), ("float", "u_commanded", 4), ("float", "rotor_speed", 2),
                               ("float", "tilt", 2), ("uint32_t", "saturation", 0)), 50.0, _control),
)
"""Every logged topic, with its rate [Hz of sim time] (PX4's default logger profile logs at 10-100 Hz)."""
