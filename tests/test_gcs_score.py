"""Scores of synthetic logs whose answers are known exactly."""

import math

import numpy as np
import pytest
from gcs_logs import SyntheticLog, offset_circle_log
from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.analysis.score import altitude_steps, nearest_on_polyline, score, tracking_window
from gcs_tools.logs.flightlog import FlightLogError, load_flight
from sitl.contract.modes import Mode


def test_constant_offset_has_that_rmse_per_axis_and_3d(tmp_path):
    offset = (0.1, -0.2, 0.05)
    flight = load_flight(offset_circle_log(tmp_path / "c.tlog", offset))
    for window in ("all", "steady"):
        result = score(flight, "target", window)
        for axis, value in zip("xyz", offset, strict=True):
            assert result["rmse_m"][axis] == pytest.approx(abs(value), abs=1e-6)
            assert result["mean_error_m"][axis] == pytest.approx(value, abs=1e-6)
        assert result["rmse_m"]["3d"] == pytest.approx(math.hypot(*offset), abs=1e-6)
        assert result["max_deviation_m"] == pytest.approx(math.hypot(*offset), abs=1e-6)
        assert result["position_source"] == "truth"
    assert score(flight, "target", "all")["time_to_complete_s"] == pytest.approx(8.0, abs=0.03)


def test_the_wind_of_the_log_is_summed_up_over_the_window(tmp_path):
    """WIND_COV of 3 m/s north with a 1 Hz swing of 1 m/s: mean 3, standard deviation 1/sqrt(2); none
    without WIND_COV."""
    flight = load_flight(offset_circle_log(tmp_path / "w.tlog", wind=lambda t: (3.0 + math.sin(2 * math.pi * t),
                                                                                -1.0, 0.0)))
    wind = score(flight, "target", "all")["wind"]
    assert wind["mean_m_s"]["n"] == pytest.approx(3.0, abs=1e-3) and wind["mean_m_s"]["e"] == pytest.approx(-1.0)
    assert wind["std_m_s"]["n"] == pytest.approx(1 / math.sqrt(2), abs=1e-3) and wind["std_m_s"]["e"] < 1e-9
    assert wind["max_speed_m_s"] == pytest.approx(math.hypot(4.0, 1.0), abs=5e-3)  # sampled at 50 Hz
    assert score(load_flight(offset_circle_log(tmp_path / "c.tlog")), "target", "all")["wind"] is None


def test_the_battery_of_the_log_is_summed_up_over_the_window(tmp_path):
    """BATTERY_STATUS of a pack sagging 0.05 V a second from 12.0 V at 8 A: over the 8 s circle the lowest
    voltage is 11.6 V, 8 mAh are drawn, and the remaining charge ends at 82 %; none without BATTERY_STATUS."""
    flight = load_flight(offset_circle_log(tmp_path / "b.tlog", battery=True))
    battery = score(flight, "target", "all")["battery"]
    assert battery["min_voltage_v"] == pytest.approx(11.6, abs=0.01)
    assert battery["mean_current_a"] == pytest.approx(8.0) and battery["used_mah"] == pytest.approx(8.0, abs=1.0)
    assert battery["end_remaining"] == pytest.approx(0.82, abs=0.011)
    assert score(load_flight(offset_circle_log(tmp_path / "c.tlog")), "target", "all")["battery"] is None


def test_windows_come_from_the_modes_or_the_flight_record(tmp_path):
    flight = load_flight(offset_circle_log(tmp_path / "c.tlog"))
    assert tracking_window(flight, "all") == pytest.approx((1.0, 9.0), abs=0.03)
    assert tracking_window(flight, "steady") == pytest.approx((3.0, 9.0), abs=0.03)
    record = {"plan": {"name": "circle"}, "controller": "lqr", "payload_kg": 0.2,
              "tracking_window_s": [2.0, 6.0], "steady_from_s": 4.0}
    flight = load_flight(offset_circle_log(tmp_path / "r.tlog", record=record))
    assert tracking_window(flight, "steady") == (4.0, 6.0)
    result = score(flight, "target", "steady")
    assert result["samples"] == 100 and result["plan"] == "circle" and result["controller"] == "lqr"


def test_mission_reference_measures_distance_to_the_path(tmp_path):
    # A radial offset of 0.1 m from a circle is 0.1 m from the path, whatever the timing.
    offset = 0.1
    path = tmp_path / "radial.tlog"
    log = SyntheticLog(path)
    t = np.arange(0.0, 4.0, 0.02)
    for ti in t:
        on_path = np.array([-1.3 * math.cos(math.pi * ti), 1.3 * math.sin(math.pi * ti), -2.0])
        late = np.array([-1.3 * math.cos(math.pi * (ti - 0.1)), 1.3 * math.sin(math.pi * (ti - 0.1)), -2.0])
        truth = late * (1.3 + offset) / 1.3
        truth[2] = -2.0
        log.sample(ti, Mode.OFFBOARD, True, on_path, truth)
        log.add(mavlink.MAVLink_set_position_target_local_ned_message(
            int(round(ti * 1000)), 1, 1, 1, 0x0DF8, *on_path, 0, 0, 0, 0, 0, 0, 0, 0), ti, from_gcs=True)
    log.sample(4.0, Mode.HOLD, True, (0, 0, -2), (0, 0, -2))
    log.close()
    result = score(load_flight(path), "mission", "all")
    assert result["rmse_m"]["3d"] == pytest.approx(offset, abs=2e-3)  # polyline chords cost < 1 mm
    assert score(load_flight(path), "target", "all")["rmse_m"]["3d"] > 0.3  # late: far from the target in time


def test_nearest_point_on_a_polyline():
    line = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 10.0, 0.0]])
    points = np.array([[5.0, 1.0, 0.0], [11.0, 5.0, 0.0], [-3.0, 0.0, 0.0]])
    assert nearest_on_polyline(points, line) == pytest.approx(np.array([[5, 0, 0], [10, 5, 0], [0, 0, 0]]))


def test_estimator_error_is_estimate_minus_truth(tmp_path):
    flight = load_flight(offset_circle_log(tmp_path / "e.tlog", estimate_offset=(0.0, 0.03, -0.04)))
    est = score(flight, "target", "all")["estimator"]["position_rmse_m"]
    assert est["x"] == pytest.approx(0.0, abs=1e-6)
    assert est["y"] == pytest.approx(0.03, abs=1e-6)
    assert est["3d"] == pytest.approx(0.05, abs=1e-6)


def test_an_estimate_is_compared_with_the_truth_of_the_instant_it_is_stamped_for(tmp_path):
    """The vehicle stamps its estimate a tick before the truth it sends beside it: an estimate that is exactly the
    truth of its own instant scores no error, where holding the truth's last sample would show the tick's travel
    (16 mm at the circle's 4.1 m/s)."""
    from sitl.contract.offboard import euler_to_quaternion

    log = SyntheticLog(tmp_path / "stamps.tlog")
    w, r = np.pi, 1.3
    for t in np.arange(1.0, 7.0, 0.02):
        log.add(mavlink.MAVLink_heartbeat_message(2, 12, 129, Mode.OFFBOARD.custom_mode, 4, 3), t)
        log.add(mavlink.MAVLink_extended_sys_state_message(0, 2), t)
        truth = (-r * np.cos(w * t), r * np.sin(w * t), -2.0)
        velocity = (r * w * np.sin(w * t), r * w * np.cos(w * t), 0.0)
        log.add(mavlink.MAVLink_position_target_local_ned_message(round(t * 1000), 1, 0x0800, *truth, *velocity,
                                                                  0, 0, 0, 0, 0), t)
        log.add(mavlink.MAVLink_odometry_message(
            round(t * 1e6), 1, 1, *truth, euler_to_quaternion(0, 0, 0), *velocity, 0, 0, 0,
            [math.nan] + [0.0] * 20, [math.nan] + [0.0] * 20, 0, mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100), t)
        te = t - 0.004  # the estimate: the state of a tick earlier, stamped so
        log.add(mavlink.MAVLink_local_position_ned_message(round(te * 1000), -r * np.cos(w * te), r * np.sin(w * te),
                                                           -2.0, 0, 0, 0), t)
    log.close()
    est = score(load_flight(tmp_path / "stamps.tlog"), "target", "all")["estimator"]["position_rmse_m"]
    assert est["3d"] < 5e-5


def test_takeoff_step_characteristics_match_python_control(tmp_path):
    import control

    path = tmp_path / "takeoff.tlog"
    log = SyntheticLog(path)
    t = np.arange(0.0, 8.0, 0.02)
    altitude = 2.0 * (1 - np.exp(-t / 0.8))
    log.sample(0.0, Mode.HOLD, False, (0, 0, 0.5), (0, 0, 0))
    for ti, h in zip(t, altitude, strict=True):
        log.sample(ti + 0.02, Mode.TAKEOFF, True, (0, 0, -2.0), (0, 0, -h), landed=3 if h < 0.3 else 2)
    log.sample(8.02, Mode.HOLD, True, (0, 0, -2.0), (0, 0, -2.0))
    log.close()
    steps = altitude_steps(load_flight(path))
    assert len(steps) == 1 and steps[0]["kind"] == "takeoff"
    expected = control.step_info(altitude, T=t, yfinal=2.0)
    assert steps[0]["rise_time_s"] == pytest.approx(expected["RiseTime"], abs=0.021)
    assert steps[0]["settling_time_s"] == pytest.approx(expected["SettlingTime"], abs=0.021)
    assert steps[0]["rise_time_s"] == pytest.approx(0.8 * math.log(9), abs=0.03)  # 10-90 % of a first-order lag
    assert steps[0]["to_m"] == pytest.approx(2.0)
    assert steps[0]["overshoot_pct"] == pytest.approx(0.0)


def test_a_log_without_a_tracking_phase_is_refused(tmp_path):
    path = tmp_path / "ground.tlog"
    log = SyntheticLog(path)
    for ti in np.arange(0.0, 2.0, 0.02):
        log.sample(ti, Mode.HOLD, False, (0, 0, 0), (0, 0, 0))
    log.close()
    with pytest.raises(FlightLogError, match="no Mission or Offboard"):
        score(load_flight(path))


def test_a_step_the_log_ends_right_after_has_no_rise_time_rather_than_a_crash():
    import math

    from sitl.reference.step_response import step_characteristics

    t = np.linspace(0.0, 0.2, 11)
    step = step_characteristics(t, np.full(11, 2.0) + 0.001 * t, 2.0, 3.0)  # it has barely begun
    assert math.isnan(step["rise_time_s"]) and math.isnan(step["settling_time_s"])
    assert step["settling_min"] == pytest.approx(2.0) and step["peak"] == pytest.approx(2.0002)
