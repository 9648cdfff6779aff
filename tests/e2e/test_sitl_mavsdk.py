"""The vehicle against an unchanged MAVSDK-Python 4.x program (see mavsdk_flight.py)."""

import subprocess
import sys
from pathlib import Path

from mavclient import INSTANCE


def run_scenario(name: str) -> None:
    script = Path(__file__).with_name("mavsdk_flight.py")
    done = subprocess.run([sys.executable, str(script), f"udpin://0.0.0.0:{14540 + INSTANCE}", name],
                          capture_output=True, text=True, timeout=200)
    assert done.stdout.strip().splitlines()[-1:] == ["PASS"], done.stdout + done.stderr[-2000:]


def test_mavsdk_plain_disarm_is_answered_and_the_vehicle_lives_on(sitl_process):
    run_scenario("arm_disarm")
    assert sitl_process.poll() is None  # still running


def test_mavsdk_connects_arms_takes_off_lands_and_disarms(sitl_process):
    run_scenario("takeoff_land")


def test_mavsdk_uploads_and_flies_a_mission_with_speed_items(sitl_process):
    run_scenario("mission")


OFFBOARD_SPEEDUP = ("--speedup", "2")
"""MAVSDK streams setpoints at 20 Hz of wall time; the loss timeout (COM_OF_LOSS_T, 0.5 s) is sim time. At
8x a setpoint 62 ms late of wall time is a loss, which one scheduling hiccup on a loaded machine gives;
at 2x it takes 250 ms (docs/reference/lockstep.md: wall-clock clients want --speedup 1)."""


def test_mavsdk_flies_an_offboard_square(start_sitl):
    start_sitl(*OFFBOARD_SPEEDUP)
    run_scenario("offboard_square")


def test_mavsdk_goto_location_and_do_orbit(sitl_process):
    run_scenario("goto_orbit")


def test_mavsdk_offboard_velocity_body_from_the_ground(start_sitl):
    start_sitl(*OFFBOARD_SPEEDUP)
    run_scenario("offboard_velocity_body")


def test_mavsdk_offboard_attitude(start_sitl):
    start_sitl(*OFFBOARD_SPEEDUP)
    run_scenario("offboard_attitude")


def test_mavsdk_offboard_attitude_rate(start_sitl):
    start_sitl(*OFFBOARD_SPEEDUP)
    run_scenario("offboard_attitude_rate")


def test_mavsdk_geofence_upload_and_its_failsafe(sitl_process):
    run_scenario("geofence_breach")


def test_mavsdk_manual_control_in_position_mode(start_sitl):
    start_sitl("--speedup", "1")  # MAVSDK sends a stick only when the program sets one (10 Hz here)
    run_scenario("manual_control")


def test_mavsdk_telemetry_rate_setters(sitl_process):
    run_scenario("telemetry_rates")


def test_mavsdk_imports_a_qgc_plan_with_fence_and_rally_and_flies_it(sitl_process):
    run_scenario("mission_import")


def test_mavsdk_failure_plugin_injects_and_clears_a_gps_failure(sitl_process):
    run_scenario("failure_gps")


def test_mavsdk_refuses_to_arm_with_a_gps_failed_on_the_ground_and_arms_after_ok(sitl_process):
    run_scenario("failure_gps_ground")


def test_mavsdk_rc_status_follows_an_rc_override_transmitter(sitl_process):
    run_scenario("rc_status")


def test_mavsdk_terminate_stops_the_motors_in_the_air_and_latches(sitl_process):
    run_scenario("terminate")


def test_mavsdk_follow_me_keeps_behind_a_moving_target(start_sitl):
    start_sitl("--speedup", "1")  # MAVSDK's reports are on wall time
    run_scenario("follow_me")
