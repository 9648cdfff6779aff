"""The telemetry streams: one small builder per message, each a function of a telemetry snapshot.

A builder takes the vehicle's :class:`~sitl.autopilot.telemetry.Telemetry` of one instant and the
geodetic :class:`~sitl.contract.geodesy.Home` and returns the pymavlink message; nothing here reads the
autopilot or the plant, so every message can be built and checked without a socket. Adding a stream is
one builder, one entry of :data:`BUILDERS` and its default rate in :data:`DEFAULT_RATES_HZ`.

The interface as clients see it: docs/reference/mavlink.md (tests/test_docs.py checks it against this
module's table).
"""

from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import common as mavlink

from sitl.autopilot.telemetry import Telemetry, magnetometer, pwm_outputs
from sitl.contract import offboard
from sitl.contract.failure_units import U_ACCEL, U_BARO, U_GPS, U_GYRO, U_MAG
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
SENSORS_PRESENT = 0x1220FC2F
SENSORS_HEALTH_OK = SENSORS_PRESENT | 0x100000  # plus GEOFENCE, health only
PREARM_CHECK = 0x10000000
CAPABILITIES = (0x8000 | 0x4000 | 0x2000 | 0x1000 | 0x100 | 0x80 | 0x40 | 0x8 | 0x4 | 0x2 | 0x1)
"""MAV_PROTOCOL_CAPABILITY: MISSION_RALLY, MISSION_FENCE, MAVLINK2, PARAM_ENCODE_BYTEWISE (INT32 parameters
travel byte-wise, as PX4's), SET_POSITION_TARGET_GLOBAL_INT, SET_POSITION_TARGET_LOCAL_NED,
SET_ATTITUDE_TARGET, COMMAND_INT, MISSION_INT, PARAM_FLOAT, MISSION_FLOAT (the float MISSION_ITEM is taken
too). QGroundControl downloads fence and rally lists only from a vehicle that announces them."""
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255
ACTUATOR_CHANNELS = 0x1FF  # ACTUATOR_OUTPUT_STATUS: u applied (4), u commanded (4) [N], saturation bits
UNKNOWN_COVARIANCE = [math.nan] + [0.0] * 20
SEA_LEVEL_PA, SEA_LEVEL_K, LAPSE_K_M = 101_325.0, 288.15, 0.0065
HIGHRES_FIELDS = 0x1BFF  # acc, gyro, mag (9 bits), abs pressure, pressure altitude, temperature
G_M_S2 = 9.80665

DEFAULT_RATES_HZ = {
    "HEARTBEAT": 1.0, "SYS_STATUS": 2.0, "GPS_RAW_INT": 5.0, "GLOBAL_POSITION_INT": 20.0,
    "LOCAL_POSITION_NED": 20.0, "ATTITUDE": 20.0, "ATTITUDE_QUATERNION": 10.0, "EXTENDED_SYS_STATE": 2.0,
    "HOME_POSITION": 0.5, "VFR_HUD": 4.0, "SYSTEM_TIME": 1.0, "POSITION_TARGET_LOCAL_NED": 20.0,
    "SIM_STATE": 20.0, "MISSION_CURRENT": 2.0, "ODOMETRY": 10.0, "ACTUATOR_OUTPUT_STATUS": 5.0,
    "HIGHRES_IMU": 0.0, "SCALED_IMU": 0.0, "RAW_IMU": 0.0, "SCALED_PRESSURE": 0.0, "ALTITUDE": 0.0,
    "HIL_STATE_QUATERNION": 0.0, "WIND_COV": 1.0, "BATTERY_STATUS": 1.0, "GPS_GLOBAL_ORIGIN": 0.0,
    "RC_CHANNELS": 5.0, "FLIGHT_INFORMATION": 0.0, "SERVO_OUTPUT_RAW": 1.0, "ATTITUDE_TARGET": 2.0,
    "NAV_CONTROLLER_OUTPUT": 1.0, "ORBIT_EXECUTION_STATUS": 2.0, "ESTIMATOR_STATUS": 0.5, "VIBRATION": 0.1,
}
"""Default stream rates [Hz of sim time], in the order the messages of one instant go out. The IMU,
pressure, altitude and ground-truth messages are off until asked for (SET_MESSAGE_INTERVAL: MAVSDK's
set_rate_imu, set_rate_scaled_imu, set_rate_raw_imu, set_rate_altitude, set_rate_ground_truth), and
GPS_GLOBAL_ORIGIN and FLIGHT_INFORMATION are sent when requested (MAVSDK's ``telemetry.get_gps_global_origin()``,
``info.get_flight_information()``)."""
MESSAGE_IDS = {name: getattr(mavlink, f"MAVLINK_MSG_ID_{name}") for name in DEFAULT_RATES_HZ}
MESSAGE_IDS["AUTOPILOT_VERSION"] = mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
MESSAGE_IDS["COMPONENT_INFORMATION"], MESSAGE_IDS["COMPONENT_METADATA"] = 395, 397  # on request (component_metadata)
NAMES_BY_ID = {v: k for k, v in MESSAGE_IDS.items()}


def heartbeat(t: Telemetry, home: Home):
    base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if t.armed else 0)
    state = (mavlink.MAV_STATE_FLIGHT_TERMINATION if t.terminated else MAV_STATE_ACTIVE if t.armed
             else MAV_STATE_STANDBY)
    return mavlink.MAVLink_heartbeat_message(MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4, base, t.custom_mode, state, 3)


def battery_fields(t: Telemetry) -> tuple[int, int, int]:
    """(voltage [mV], current [cA], remaining [%]) as SYS_STATUS and BATTERY_STATUS carry them."""
    b = t.battery
    return min(round(b.voltage_v * 1000), 65534), round(b.current_a * 100), round(100 * b.remaining)


def sys_status(t: Telemetry, home: Home):
    health = SENSORS_HEALTH_OK & ~PREARM_CHECK if t.prearm_failure else SENSORS_HEALTH_OK
    unhealthy = t.unhealthy_units
    for unit, bit in enumerate(HEALTH_BITS):
        if unhealthy & (1 << unit):
            health &= ~bit
    present = SENSORS_PRESENT
    rc_present, rc_receiving = t.rc_receiver
    if rc_present:
        present |= mavlink.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
        health |= mavlink.MAV_SYS_STATUS_SENSOR_RC_RECEIVER if rc_receiving else 0
    millivolts, centiamps, percent = battery_fields(t)
    return mavlink.MAVLink_sys_status_message(present, present, health, 0, millivolts, centiamps,
                                              percent, 0, 0, 0, 0, 0, 0)


def battery_status(t: Telemetry, home: Home):
    """BATTERY_STATUS of the one pack: per-cell voltages (the pack's share each; the rest unused), current,
    charge and energy drawn, remaining and PX4's charge state (the failsafe's level)."""
    b = t.battery
    millivolts, centiamps, percent = battery_fields(t)
    cells = min(b.cells, 10)
    per_cell = [round(millivolts / b.cells)] * cells + [UINT16_MAX] * (10 - cells)
    state = (mavlink.MAV_BATTERY_CHARGE_STATE_OK, mavlink.MAV_BATTERY_CHARGE_STATE_LOW,
             mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL, mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY)[b.level]
    remaining_s = 0
    if b.flown and b.current_a > 0.1:
        remaining_s = round(b.remaining * b.capacity_mah * 3.6 / b.current_a)
    return mavlink.MAVLink_battery_status_message(
        0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, INT16_MAX, per_cell, centiamps,
        round(b.used_mah), round(b.energy_j / 100), percent, remaining_s, state, [0, 0, 0, 0],
        mavlink.MAV_BATTERY_MODE_UNKNOWN, 0)


def gps_raw_int(t: Telemetry, home: Home):
    """The receiver's fix: 3D with 12 satellites while the monitor finds the GPS healthy; no fix and no
    satellites once it does not (a GPS failed off, garbage or intermittent, in flight or on the ground)."""
    est = t.estimate
    lat, lon, alt = home.to_global(est[X], est[Y], est[Z])
    speed = math.hypot(est[VX], est[VY])
    if t.unhealthy_units & (1 << U_GPS):
        fix, eph, epv, satellites = mavlink.GPS_FIX_TYPE_NO_FIX, UINT16_MAX, UINT16_MAX, 0
    else:
        fix, eph, epv, satellites = mavlink.GPS_FIX_TYPE_3D_FIX, 80, 120, 12
    return mavlink.MAVLink_gps_raw_int_message(t.t_us, fix, round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
                                               eph, epv, round(speed * 100), 65535, satellites)


def global_position_int(t: Telemetry, home: Home):
    est = t.estimate
    lat, lon, alt = home.to_global(est[X], est[Y], est[Z])
    heading = round(math.degrees(est[YAW]) % 360 * 100)
    return mavlink.MAVLink_global_position_int_message(
        t.estimate_boot_ms, round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
        round((t.home_ned[2] - est[Z]) * 1000), round(est[VX] * 100), round(est[VY] * 100), round(est[VZ] * 100),
        heading)


def local_position_ned(t: Telemetry, home: Home):
    est = t.estimate
    return mavlink.MAVLink_local_position_ned_message(t.estimate_boot_ms, est[X], est[Y], est[Z], est[VX], est[VY],
                                                      est[VZ])


def attitude(t: Telemetry, home: Home):
    est = t.estimate
    return mavlink.MAVLink_attitude_message(t.estimate_boot_ms, est[ROLL], est[PITCH], est[YAW], est[ROLL_RATE],
                                            est[PITCH_RATE], est[YAW_RATE])


def attitude_quaternion(t: Telemetry, home: Home):
    est = t.estimate
    q = offboard.euler_to_quaternion(est[ROLL], est[PITCH], est[YAW])
    return mavlink.MAVLink_attitude_quaternion_message(t.estimate_boot_ms, *q, est[ROLL_RATE], est[PITCH_RATE],
                                                       est[YAW_RATE])


def extended_sys_state(t: Telemetry, home: Home):
    return mavlink.MAVLink_extended_sys_state_message(0, t.landed_state)


def home_position(t: Telemetry, home: Home):
    h = t.home_ned
    h_lat, h_lon, h_alt = home.to_global(h[0], h[1], h[2])
    return mavlink.MAVLink_home_position_message(round(h_lat * 1e7), round(h_lon * 1e7), round(h_alt * 1000), h[0],
                                                 h[1], h[2], [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, t.t_us)


def gps_global_origin(t: Telemetry, home: Home):
    """The geodetic origin of the local frame (PX4: the estimator's reference point), which DO_SET_HOME does not
    move; AMSL altitude [mm]."""
    return mavlink.MAVLink_gps_global_origin_message(round(home.latitude_deg * 1e7), round(home.longitude_deg * 1e7),
                                                     round(home.altitude_amsl_m * 1000), t.t_us)


def altitude(t: Telemetry, home: Home):
    est = t.estimate
    amsl = home.altitude_amsl_m - est[Z]
    return mavlink.MAVLink_altitude_message(t.t_us, amsl, amsl, -est[Z], t.home_ned[2] - est[Z], -est[Z], -est[Z])


def hil_state_quaternion(t: Telemetry, home: Home):
    x = t.truth
    t_lat, t_lon, t_alt = home.to_global(x[X], x[Y], x[Z])
    speed = math.sqrt(x[VX] ** 2 + x[VY] ** 2 + x[VZ] ** 2)
    return mavlink.MAVLink_hil_state_quaternion_message(
        t.t_us, offboard.euler_to_quaternion(x[ROLL], x[PITCH], x[YAW]), x[ROLL_RATE], x[PITCH_RATE], x[YAW_RATE],
        round(t_lat * 1e7), round(t_lon * 1e7), round(t_alt * 1000), round(x[VX] * 100), round(x[VY] * 100),
        round(x[VZ] * 100), round(speed * 100), round(speed * 100), *specific_force_mg(t))


def vfr_hud(t: Telemetry, home: Home):
    est = t.estimate
    _, _, alt = home.to_global(est[X], est[Y], est[Z])
    applied = t.actuators[0]
    return mavlink.MAVLink_vfr_hud_message(math.hypot(est[VX], est[VY]), math.hypot(est[VX], est[VY]),
                                           round(math.degrees(est[YAW]) % 360),
                                           min(100, round(100 * applied[0] / t.thrust_max_n)), alt, -est[VZ])


def system_time(t: Telemetry, home: Home):
    return mavlink.MAVLink_system_time_message(int(time.time() * 1e6), t.boot_ms)


def position_target_local_ned(t: Telemetry, home: Home):
    flat = t.reference  # the reference for now, which the state of now is to be compared with
    return mavlink.MAVLink_position_target_local_ned_message(
        t.boot_ms, mavlink.MAV_FRAME_LOCAL_NED, 0x0800, *flat[R_POS:R_POS + 3], *flat[R_VEL:R_VEL + 3],
        *flat[R_ACC:R_ACC + 3], flat[R_YAW], 0.0)


def sim_state(t: Telemetry, home: Home):
    x = t.truth
    q = offboard.euler_to_quaternion(x[ROLL], x[PITCH], x[YAW])
    t_lat, t_lon, t_alt = home.to_global(x[X], x[Y], x[Z])
    return mavlink.MAVLink_sim_state_message(
        *q, x[ROLL], x[PITCH], x[YAW], 0.0, 0.0, 9.81, x[ROLL_RATE], x[PITCH_RATE], x[YAW_RATE], t_lat, t_lon,
        t_alt, 0.0, 0.0, x[VX], x[VY], x[VZ], round(t_lat * 1e7), round(t_lon * 1e7))


def odometry(t: Telemetry, home: Home):
    x = t.truth
    return mavlink.MAVLink_odometry_message(
        t.t_us, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED, x[X], x[Y], x[Z],
        offboard.euler_to_quaternion(x[ROLL], x[PITCH], x[YAW]), x[VX], x[VY], x[VZ], x[ROLL_RATE], x[PITCH_RATE],
        x[YAW_RATE], UNKNOWN_COVARIANCE, UNKNOWN_COVARIANCE, 0, mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100)


def actuator_output_status(t: Telemetry, home: Home):
    applied, commanded, saturated = t.actuators
    outputs = [*applied, *commanded, float(saturated)] + [0.0] * 23
    return mavlink.MAVLink_actuator_output_status_message(t.t_us, ACTUATOR_CHANNELS, outputs)


def wind_cov(t: Telemetry, home: Home):
    """WIND_COV: the air the simulator blows (not an estimate: this vehicle has no wind estimator), NED,
    with the Dryden turbulence's variances at the vehicle's altitude (0 without turbulence)."""
    air, sigma_uv, sigma_w = t.air
    altitude_amsl = home.altitude_amsl_m - t.truth[Z]
    return mavlink.MAVLink_wind_cov_message(t.t_us, *air, sigma_uv**2, sigma_w**2, altitude_amsl, 0.0, 0.0)


def specific_force_mg(t: Telemetry) -> tuple[int, int, int]:
    return tuple(round(a / G_M_S2 * 1000) for a in t.specific_force)


def _imu_readings(t: Telemetry, home: Home):
    """What the IMU and barometer messages share (computed once per snapshot, however many of them are sent):
    the sensor model the estimator reads. The gyro is its measured rates; the accelerometer the specific
    force; the magnetometer Earth's field and the barometer the standard atmosphere, both at the measured
    attitude and altitude."""
    return t.derived("imu", lambda: _imu_model(t.measurement, home))


def _imu_model(y: list[float], home: Home):
    mag = magnetometer(y)
    altitude_amsl = home.altitude_amsl_m - y[Z]
    temperature_k = SEA_LEVEL_K - LAPSE_K_M * altitude_amsl
    pressure_hpa = SEA_LEVEL_PA * (temperature_k / SEA_LEVEL_K) ** 5.2559 / 100.0
    gyro = (y[ROLL_RATE], y[PITCH_RATE], y[YAW_RATE])
    return gyro, mag, altitude_amsl, temperature_k, pressure_hpa


def highres_imu(t: Telemetry, home: Home):
    gyro, mag, altitude_amsl, temperature_k, pressure_hpa = _imu_readings(t, home)
    return mavlink.MAVLink_highres_imu_message(t.t_us, *t.specific_force, *gyro, *mag, pressure_hpa, 0.0,
                                               altitude_amsl, temperature_k - 273.15, HIGHRES_FIELDS, 0)


def scaled_pressure(t: Telemetry, home: Home):
    _, _, _, temperature_k, pressure_hpa = _imu_readings(t, home)
    return mavlink.MAVLink_scaled_pressure_message(t.boot_ms, pressure_hpa, 0.0, round((temperature_k - 273.15) * 100))


def _scaled_imu_fields(t: Telemetry, home: Home) -> tuple[list[int], int]:
    """The IMU in milli-g, mrad/s and mgauss (RAW_IMU carries these too: the model has no ADC counts), and
    the temperature [cdegC]."""
    gyro, mag, _, temperature_k, _ = _imu_readings(t, home)
    scaled = [*specific_force_mg(t), *(round(g * 1000) for g in gyro), *(round(m * 1000) for m in mag)]
    return scaled, round((temperature_k - 273.15) * 100)


def scaled_imu(t: Telemetry, home: Home):
    scaled, temperature_cdeg = _scaled_imu_fields(t, home)
    return mavlink.MAVLink_scaled_imu_message(t.boot_ms, *scaled, temperature_cdeg)


def raw_imu(t: Telemetry, home: Home):
    scaled, temperature_cdeg = _scaled_imu_fields(t, home)
    return mavlink.MAVLink_raw_imu_message(t.t_us, *scaled, 0, temperature_cdeg)


def autopilot_version(sysid: int):
    """AUTOPILOT_VERSION (on request only): capabilities, flight software version, and the system id as uid."""
    return mavlink.MAVLink_autopilot_version_message(CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8,
                                                     [0] * 8, 0, 0, sysid)


def servo_output_raw(t: Telemetry, home: Home):
    """SERVO_OUTPUT_RAW: :func:`pwm_outputs` on servos 1-4, the rest unused (0)."""
    return mavlink.MAVLink_servo_output_raw_message(t.t_us & 0xFFFFFFFF, 0, *pwm_outputs(t), 0, 0, 0, 0)


def attitude_target(t: Telemetry, home: Home):
    """ATTITUDE_TARGET: the attitude and body rates the closed loop was asked for at the last tick (the
    reference state's, from the flat map) and the collective thrust commanded, 0..1 of the rotors' maximum."""
    r = t.reference_state
    _, commanded, _ = t.actuators
    thrust = min(max(commanded[0] / t.thrust_max_n, 0.0), 1.0) if t.armed else 0.0
    q = offboard.euler_to_quaternion(r[ROLL], r[PITCH], r[YAW])
    return mavlink.MAVLink_attitude_target_message(t.boot_ms, 0, q, r[ROLL_RATE], r[PITCH_RATE], r[YAW_RATE], thrust)


def nav_controller_output(t: Telemetry, home: Home):
    """NAV_CONTROLLER_OUTPUT as PX4's multicopter fills it: the attitude the loop was asked for [deg], the
    heading asked for and the bearing to the point being flown to [deg], its horizontal distance [m] and
    the altitude error to it [m] (positive: below it); no airspeed or cross-track here (0)."""
    r, est, target = t.reference_state, t.estimate, t.setpoint_position
    north, east = target[0] - est[X], target[1] - est[Y]
    distance = math.hypot(north, east)
    bearing = round(math.degrees(math.atan2(east, north))) if distance > 0.01 else round(math.degrees(est[YAW]))
    return mavlink.MAVLink_nav_controller_output_message(
        math.degrees(r[ROLL]), math.degrees(r[PITCH]), round(math.degrees(r[YAW])), bearing,
        min(round(distance), UINT16_MAX), est[Z] - target[2], 0.0, 0.0)


def orbit_execution_status(t: Telemetry, home: Home):
    """ORBIT_EXECUTION_STATUS while orbiting (QGroundControl draws the circle from it): the centre in global
    coordinates (AMSL) and the radius, positive clockwise; None (nothing sent) in any other mode."""
    if t.orbit is None:
        return None
    centre, radius = t.orbit
    lat, lon, alt = home.to_global(*centre)
    return mavlink.MAVLink_orbit_execution_status_message(t.t_us, radius, mavlink.MAV_FRAME_GLOBAL, round(lat * 1e7),
                                                          round(lon * 1e7), alt)


def flight_information(t: Telemetry, home: Home):
    """FLIGHT_INFORMATION (on request: MAVSDK's ``info.get_flight_information()``) of the current or last flight,
    as MAVLink defines its misnamed fields: arming and takeoff times [µs since boot] (0 until they happen;
    takeoff and landing are cleared at arming), the flight's number since boot as its "uuid", the landing
    [ms since boot]."""
    f = t.flight

    def since_boot(event_s: float | None, scale: float) -> int:
        return 0 if event_s is None else round(event_s * scale)
    return mavlink.MAVLink_flight_information_message(t.boot_ms, since_boot(f.armed_s, 1e6),
                                                      since_boot(f.takeoff_s, 1e6), f.number,
                                                      since_boot(f.landing_s, 1e3) & 0xFFFFFFFF)


def rc_channels(t: Telemetry, home: Home):
    """The RC transmitter's channels as RC_CHANNELS_OVERRIDE last set them (unset ones UINT16_MAX); ``chancount``
    up to the highest channel set, 0 without a transmitter; ``rssi`` 100 while its input is live, else 0
    (MAVSDK's ``rc_status``)."""
    pulses, live = t.rc
    count = max((i + 1 for i, pulse in enumerate(pulses) if pulse), default=0)
    return mavlink.MAVLink_rc_channels_message(t.boot_ms, count, *(pulse or UINT16_MAX for pulse in pulses),
                                               100 if live else 0)


GPS_FLAGS = (mavlink.ESTIMATOR_VELOCITY_HORIZ | mavlink.ESTIMATOR_VELOCITY_VERT | mavlink.ESTIMATOR_POS_HORIZ_REL
             | mavlink.ESTIMATOR_POS_HORIZ_ABS | mavlink.ESTIMATOR_PRED_POS_HORIZ_REL
             | mavlink.ESTIMATOR_PRED_POS_HORIZ_ABS)
"""ESTIMATOR_STATUS solution flags a healthy GPS gives: velocities and the horizontal position (relative and
absolute, now and predicted)."""
BARO_FLAGS = mavlink.ESTIMATOR_POS_VERT_ABS | mavlink.ESTIMATOR_POS_VERT_AGL
"""What a healthy barometer gives: the altitude, and (the ground being flat at home's altitude) the height
above it."""


def estimator_status(t: Telemetry, home: Home):
    """ESTIMATOR_STATUS as PX4's EKF2 reports it: solution flags from the sensors' health, the largest test
    ratio of each group of channels (velocities; north and east; down; heading: above 1 the group is
    beyond its gate), and the horizontal and vertical accuracy the estimator design expects with every
    sensor delivering (so a lost GPS shows in the flags, CONST_POS_MODE, not in the accuracy). No range
    finder and no airspeed sensor: their ratios are 0."""
    ratios, std, _ = t.estimator
    unhealthy = t.unhealthy_units
    ok = {unit: not unhealthy & (1 << unit) for unit in (U_GPS, U_BARO, U_ACCEL, U_GYRO, U_MAG)}
    flags = mavlink.ESTIMATOR_ATTITUDE if ok[U_ACCEL] and ok[U_GYRO] and ok[U_MAG] else 0
    flags |= GPS_FLAGS if ok[U_GPS] else mavlink.ESTIMATOR_CONST_POS_MODE
    flags |= BARO_FLAGS if ok[U_BARO] else 0
    flags |= 0 if ok[U_ACCEL] else mavlink.ESTIMATOR_ACCEL_ERROR
    position_ratio = max(ratios[X], ratios[Y])
    if ok[U_GPS] and position_ratio > 1.0:
        flags |= mavlink.ESTIMATOR_GPS_GLITCH  # beyond the gate, refused, not yet judged unhealthy
    return mavlink.MAVLink_estimator_status_message(
        t.t_us, flags, max(ratios[VX], ratios[VY], ratios[VZ]), position_ratio, ratios[Z], ratios[YAW], 0.0, 0.0,
        math.hypot(std[X], std[Y]), std[Z])


def vibration(t: Telemetry, home: Home):
    """VIBRATION as PX4 fills it (not as the message's text reads): x the gyro's coning metric, y its
    vibration, z the accelerometer's vibration; clipping_0 the one accelerometer's clipped samples (all
    axes), the other two IMUs absent."""
    metrics, clipping = t.vibration
    return mavlink.MAVLink_vibration_message(t.t_us, *metrics, sum(clipping), 0, 0)


BUILDERS = {
    "HEARTBEAT": heartbeat, "SYS_STATUS": sys_status, "GPS_RAW_INT": gps_raw_int,
    "GLOBAL_POSITION_INT": global_position_int, "LOCAL_POSITION_NED": local_position_ned, "ATTITUDE": attitude,
    "ATTITUDE_QUATERNION": attitude_quaternion, "EXTENDED_SYS_STATE": extended_sys_state,
    "HOME_POSITION": home_position, "VFR_HUD": vfr_hud, "SYSTEM_TIME": system_time,
    "POSITION_TARGET_LOCAL_NED": position_target_local_ned, "SIM_STATE": sim_state, "ODOMETRY": odometry,
    "ACTUATOR_OUTPUT_STATUS": actuator_output_status, "HIGHRES_IMU": highres_imu, "SCALED_IMU": scaled_imu,
    "RAW_IMU": raw_imu, "SCALED_PRESSURE": scaled_pressure, "ALTITUDE": altitude,
    "HIL_STATE_QUATERNION": hil_state_quaternion, "WIND_COV": wind_cov, "BATTERY_STATUS": battery_status,
    "GPS_GLOBAL_ORIGIN": gps_global_origin, "RC_CHANNELS": rc_channels, "FLIGHT_INFORMATION": flight_information,
    "SERVO_OUTPUT_RAW": servo_output_raw, "ATTITUDE_TARGET": attitude_target,
    "NAV_CONTROLLER_OUTPUT": nav_controller_output, "ORBIT_EXECUTION_STATUS": orbit_execution_status,
    "ESTIMATOR_STATUS": estimator_status, "VIBRATION": vibration,
}
"""Every stream but MISSION_CURRENT (the mission protocol's own) by name: ``builder(telemetry, home)``."""

