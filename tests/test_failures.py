"""Injected failures reach the estimator and the failsafes through what the sensors deliver; OK clears them."""

import numpy as np
import pytest
from autopilot_helpers import new_autopilot, run_for, run_until

from sitl.contract.layout import X, Z
from sitl.contract.modes import Mode
from sitl.model import failures
from sitl.model.actuators import rotor_commands
from sitl.model.config import load_config


def hovering(estimator: str = "kalman", seed: int = 4):
    ap = new_autopilot(seed, load_config(overrides={"controller": {"estimator": estimator}}))
    ap.arm()
    ap.takeoff(2.5)
    assert run_until(ap, lambda: ap.mode is Mode.HOLD, 20.0)
    run_for(ap, 2.0)
    return ap


def unhealthy(ap, unit) -> bool:
    return bool(ap.vehicle.unhealthy_units & (1 << unit))


def seconds_until(ap, condition, timeout_s=5.0) -> float:
    start = ap.t_s
    assert run_until(ap, condition, timeout_s)
    return ap.t_s - start


@pytest.mark.parametrize("kind", [failures.TYPE_OFF, failures.TYPE_STUCK, failures.TYPE_GARBAGE, failures.TYPE_WRONG])
def test_a_failed_gps_is_found_from_what_it_delivers_and_the_vehicle_lands(kind):
    """Off, stuck, garbage or 5 m wrong: the monitor finds it within 0.2 s of evidence (garbage that now and
    then lands inside the gate, a little later), the failsafe lands, and the filter, which refuses what
    fails its gate, keeps the estimate within a metre while it does; OK clears the health bit again."""
    ap = hovering()
    v = ap.vehicle
    assert not v.unhealthy_units
    v.inject_failure(failures.U_GPS, kind)
    found = seconds_until(ap, lambda: unhealthy(ap, failures.U_GPS), 2.0)
    assert found <= (0.4 if kind == failures.TYPE_GARBAGE else failures.UNHEALTHY_S + 2 * v.dt_s)
    run_for(ap, 0.1)
    assert ap.mode is Mode.LAND and "Failsafe: GPS unhealthy, landing" in ap.messages
    if kind in (failures.TYPE_OFF, failures.TYPE_GARBAGE):
        run_for(ap, 2.0)
        assert np.abs(v.estimate[[X, 2, Z]] - v.x[[X, 2, Z]]).max() < 1.0  # dead reckoning, or the gate
    v.inject_failure(failures.U_GPS, failures.TYPE_OK)
    assert seconds_until(ap, lambda: not unhealthy(ap, failures.U_GPS), 5.0) < 3.0
    assert "GPS healthy again" in ap.messages


def test_a_wrong_gps_is_refused_then_believed_after_a_second_as_the_ekf_resets_onto_it():
    ap = hovering()
    v = ap.vehicle
    v.inject_failure(failures.U_GPS, failures.TYPE_WRONG)
    run_for(ap, 0.5)
    assert abs(v.estimate[X] - v.x[X]) < 0.2  # refused: the estimate stays on the truth
    run_for(ap, 1.5)
    assert v.estimate[X] - v.x[X] == pytest.approx(failures.WRONG_OFFSET[X], abs=0.5)  # reset onto it


@pytest.mark.parametrize(("unit", "kind"), [
    (failures.U_BARO, failures.TYPE_OFF), (failures.U_GYRO, failures.TYPE_GARBAGE),
    (failures.U_MAG, failures.TYPE_STUCK), (failures.U_ACCEL, failures.TYPE_WRONG)])
def test_each_sensor_failure_makes_its_sensor_unhealthy_and_ok_clears_it(unit, kind):
    ap = hovering()
    ap.vehicle.inject_failure(unit, kind)
    assert seconds_until(ap, lambda: unhealthy(ap, unit), 2.0) < 0.5
    assert ap.vehicle.unhealthy_units == 1 << unit  # only that one
    ap.vehicle.inject_failure(unit, failures.TYPE_OK)
    assert seconds_until(ap, lambda: not ap.vehicle.unhealthy_units, 5.0) < 3.5


def test_an_intermittent_gps_stays_unhealthy_instead_of_flapping_and_recovers_a_second_after_ok():
    """Off half of every second: found in its first off half, and unhealthy throughout (it is never clean
    for RECOVER_S), so the failsafe speaks once; after OK it is healthy again once clean for a second."""
    ap = hovering()
    v = ap.vehicle
    v.inject_failure(failures.U_GPS, failures.TYPE_INTERMITTENT)
    assert seconds_until(ap, lambda: unhealthy(ap, failures.U_GPS), 2.0) < 1.0 + failures.UNHEALTHY_S
    for _ in range(round(4.0 / v.dt_s)):
        ap.tick()
        assert unhealthy(ap, failures.U_GPS)
    assert sum("GPS unhealthy" in m for m in ap.messages) == 1
    v.inject_failure(failures.U_GPS, failures.TYPE_OK)
    recovered = seconds_until(ap, lambda: not unhealthy(ap, failures.U_GPS), 5.0)
    assert failures.RECOVER_S <= recovered < failures.RECOVER_S + 1.5


def test_without_a_filter_an_off_gps_holds_its_last_value_and_is_found():
    ap = hovering(estimator="none")
    v = ap.vehicle
    v.inject_failure(failures.U_GPS, failures.TYPE_OFF)
    run_for(ap, 0.02)
    held = v.measurement[X]
    run_for(ap, 0.1)
    assert v.measurement[X] == held and v.estimate[X] == held
    assert seconds_until(ap, lambda: unhealthy(ap, failures.U_GPS), 1.0) < 0.3


def test_a_degraded_rotor_gives_half_its_thrust_and_an_off_one_brings_the_vehicle_down():
    ap = hovering()
    v = ap.vehicle
    v.inject_failure(failures.U_MOTOR_RIGHT, failures.TYPE_WRONG)
    run_for(ap, 0.004)
    omega, tilt, _ = rotor_commands(v.u_commanded, v._plant, v._tilt)
    asked = v._plant[7] * omega[0] ** 2
    given = np.hypot(0.5 * (v.u_applied[0] + v.u_applied[1]), 0.5 * (v.u_applied[2] + v.u_applied[3]))
    assert given == pytest.approx(failures.DEGRADED_THRUST * asked, rel=1e-6)
    assert unhealthy(ap, failures.U_MOTOR_RIGHT)
    run_for(ap, 0.1)
    assert ap.mode is Mode.LAND
    other = hovering(seed=5)
    other.vehicle.inject_failure(failures.U_MOTOR_LEFT, failures.TYPE_OFF)
    assert run_until(other, lambda: other.vehicle.crashed or other.vehicle.landed, 10.0)
    assert other.vehicle.crashed  # one rotor cannot hold a bicopter up


def test_a_stuck_tilt_servo_holds_its_angle_and_a_slow_one_turns_at_its_rate():
    ap = hovering()
    v = ap.vehicle
    ap.vehicle.inject_failure(failures.U_SERVO_RIGHT, failures.TYPE_STUCK)
    run_for(ap, 0.004)
    stuck = v._tilt[0]
    for _ in range(50):
        run_for(ap, 0.004)
        assert v._tilt[0] == stuck
    v.inject_failure(failures.U_SERVO_RIGHT, failures.TYPE_SLOW)
    previous = v._tilt.copy()
    for _ in range(200):
        run_for(ap, 0.004)
        assert abs(v._tilt[0] - previous[0]) <= failures.SLOW_SERVO_RAD_S * 0.004 + 1e-12
        previous = v._tilt.copy()
    v.inject_failure(failures.U_SERVO_RIGHT, failures.TYPE_OK)
    run_for(ap, 0.01)
    assert not unhealthy(ap, failures.U_SERVO_RIGHT)


def test_a_gps_failed_on_the_ground_is_reported_and_refuses_arming_until_it_is_ok():
    """PX4's health and arming checks run whatever the arming state: a GPS switched off before take-off is
    unhealthy in SYS_STATUS, GPS_RAW_INT loses its fix, and ARM is refused saying why; OK brings it back."""
    from sitl.autopilot.telemetry import snapshot
    from sitl.contract.geodesy import Home
    from sitl.link.streams import HEALTH_BITS, gps_raw_int, sys_status

    ap = new_autopilot(3)
    run_for(ap, 1.0)
    home = Home()
    assert gps_raw_int(snapshot(ap), home).fix_type == 3 and gps_raw_int(snapshot(ap), home).satellites_visible == 12
    ap.vehicle.inject_failure(failures.U_GPS, failures.TYPE_OFF)
    run_for(ap, 1.0)
    assert unhealthy(ap, failures.U_GPS) and not ap.armed
    t = snapshot(ap)
    assert not sys_status(t, home).onboard_control_sensors_health & HEALTH_BITS[failures.U_GPS]
    fix = gps_raw_int(t, home)
    assert (fix.fix_type, fix.satellites_visible) == (1, 0)
    outcome = ap.arm()
    assert not outcome.accepted and outcome.message == "Arming denied: GPS unhealthy" and not ap.armed
    ap.vehicle.inject_failure(failures.U_GPS, failures.TYPE_OK)
    run_for(ap, 2.0)
    assert not unhealthy(ap, failures.U_GPS)
    assert gps_raw_int(snapshot(ap), home).fix_type == 3
    assert ap.arm().accepted and ap.armed


def test_the_sensors_are_noisy_on_the_ground_as_a_real_imu_at_rest():
    """Disarmed, the IMU is not a constant: the gyro reads its noise around zero, the accelerometer
    gravity's reaction at the measured attitude (MAVSDK's highres_imu example read exactly 0 and -g)."""
    from sitl.autopilot.telemetry import snapshot
    from sitl.contract.geodesy import Home
    from sitl.link.streams import highres_imu

    ap = new_autopilot(5)
    samples = []
    for _ in range(200):
        run_for(ap, 0.02)
        m = highres_imu(snapshot(ap), Home())
        samples.append((m.xgyro, m.ygyro, m.zgyro, m.xacc, m.yacc, m.zacc))
    s = np.array(samples)
    assert not ap.armed
    assert np.all(s.std(axis=0) > 0) and len(np.unique(s[:, 0])) == len(s)
    assert np.all(np.abs(s[:, :3].mean(axis=0)) < 3 * s[:, :3].std(axis=0))
    assert s[:, 5].mean() == pytest.approx(-9.80665, abs=0.05)


def test_arming_is_refused_outside_the_geofence():
    from sitl.autopilot.geofence import FENCE_CIRCLE_INCLUSION
    from sitl.contract.geodesy import Home
    from sitl.contract.mission_items import MissionItem

    ap = new_autopilot(6)
    lat, lon, _ = Home().to_global(100.0, 0.0, 0.0)  # a 10 m circle 100 m north: home is outside it
    ap.set_fence([MissionItem(0, 0, FENCE_CIRCLE_INCLUSION, 0, 1, 10.0, 0, 0, 0, round(lat * 1e7),
                              round(lon * 1e7), 0.0, 1)])
    outcome = ap.arm()
    assert not outcome.accepted and outcome.message == "Arming denied: outside the fence"
    ap.set_fence([])
    assert ap.arm().accepted


def test_estimator_status_reports_the_gate_the_health_and_the_filters_accuracy():
    """ESTIMATOR_STATUS as PX4's EKF2 fills it (src/modules/mavlink/streams/ESTIMATOR_STATUS.hpp): a healthy
    hover has every solution flag and test ratios below 1; a GPS 5 m wrong is beyond its gate (ratio above 1,
    GPS_GLITCH) before the monitor judges it, then the position is lost (CONST_POS_MODE). The filter's
    accuracy is better than the raw sensor's, which is what an LQR flies on."""
    from pymavlink.dialects.v20 import common as mavlink

    from sitl.autopilot.telemetry import snapshot
    from sitl.contract.geodesy import Home
    from sitl.link.streams import BARO_FLAGS, GPS_FLAGS, estimator_status

    ap = hovering()
    m = estimator_status(snapshot(ap), Home())
    assert m.flags == mavlink.ESTIMATOR_ATTITUDE | GPS_FLAGS | BARO_FLAGS
    assert 0 < m.pos_horiz_ratio < 1 and 0 < m.vel_ratio < 1 and 0 < m.pos_vert_ratio < 1 and m.mag_ratio < 1
    config = ap.vehicle.config.noise
    assert 0 < m.pos_horiz_accuracy < np.hypot(config.position_std_m, config.position_std_m)
    raw = estimator_status(snapshot(hovering("none")), Home())
    assert raw.pos_horiz_accuracy == pytest.approx(np.hypot(config.position_std_m, config.position_std_m), rel=1e-6)
    ap.vehicle.inject_failure(failures.U_GPS, failures.TYPE_WRONG)
    run_for(ap, 0.02)
    glitch = estimator_status(snapshot(ap), Home())
    assert glitch.pos_horiz_ratio > 1 and glitch.flags & mavlink.ESTIMATOR_GPS_GLITCH
    assert run_until(ap, lambda: unhealthy(ap, failures.U_GPS), 1.0)
    lost = estimator_status(snapshot(ap), Home())
    assert lost.flags & mavlink.ESTIMATOR_CONST_POS_MODE and not lost.flags & mavlink.ESTIMATOR_POS_HORIZ_ABS
    assert lost.flags & mavlink.ESTIMATOR_ATTITUDE and lost.flags & mavlink.ESTIMATOR_POS_VERT_ABS


def test_vibration_is_the_imus_own_metric_and_a_hard_touchdown_clips_the_accelerometer():
    """VIBRATION as PX4 fills it (VIBRATION.hpp: x coning, y gyro, z accelerometer, from vehicle_imu's
    filtered sample-to-sample differences): a gyro delivering garbage vibrates by orders of magnitude more
    than a healthy one; the accelerometer reads gravity's reaction standing and clips when the vehicle hits
    the ground."""
    from sitl.autopilot.telemetry import snapshot
    from sitl.contract.geodesy import Home
    from sitl.link.streams import vibration

    ap = hovering()
    quiet = vibration(snapshot(ap), Home())
    assert quiet.vibration_x > 0 and 0 < quiet.vibration_y < 1e-3 and 0 < quiet.vibration_z < 0.05
    assert quiet.clipping_0 == 0
    ap.vehicle.inject_failure(failures.U_GYRO, failures.TYPE_GARBAGE)
    run_for(ap, 0.5)
    assert vibration(snapshot(ap), Home()).vibration_y > 100 * quiet.vibration_y

    ap = new_autopilot(7)
    run_for(ap, 0.5)
    assert ap.vehicle.specific_force.tolist() == pytest.approx([0.0, 0.0, -9.80665], abs=0.3)
    ap.vehicle.x[Z], ap.vehicle.x[5] = -0.5, 4.0  # half a metre up, falling at 4 m/s
    ap.vehicle.status = 0
    run_for(ap, 0.2)
    assert vibration(snapshot(ap), Home()).clipping_0 > 0
