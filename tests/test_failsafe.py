"""Failsafes on sim time: GCS link loss, geofence, estimator faults, crashes."""

import math

import numpy as np
import pytest
from autopilot_helpers import new_autopilot, run_for, run_until
from pymavlink.dialects.v20 import common as mavlink

from sitl.autopilot.failsafe import SEVERITY_CRITICAL
from sitl.contract.modes import LandedState, Mode
from sitl.model.config import load_config
from sitl.process.runtime import Sitl, SitlSettings


@pytest.fixture
def autopilot():
    return new_autopilot(2)


def fly_up(ap, height=2.0, heartbeats=True):
    ap.arm()
    ap.takeoff(height)
    for _ in range(round(20.0 / ap.vehicle.dt_s)):
        if heartbeats and ap.vehicle.ticks % 250 == 0:
            ap.failsafes.gcs_heartbeat()
        ap.tick()
        if ap.mode is Mode.HOLD:
            return
    raise AssertionError("takeoff did not complete")


def said(ap, text):
    return [(m, s) for m, s in zip(ap.messages, ap.severities, strict=True) if text in m]


def test_gcs_link_loss_holds_then_lands_on_sim_time(autopilot):
    ap = autopilot
    ap.params.gcs_loss_action = 1  # hold, then land (PX4's default is 0: off)
    fly_up(ap)
    ap.failsafes.gcs_heartbeat()
    last = ap.t_s
    ap.offboard_setpoint(position=(1.0, 0.0, -2.0), yaw=0.0)
    assert ap.set_mode(Mode.POSITION).accepted
    assert run_until(ap, lambda: bool(said(ap, "GCS link lost")), 12.0)
    assert ap.t_s - last == pytest.approx(ap.params.gcs_loss_s, abs=ap.vehicle.dt_s * 1.01)
    assert ap.mode is Mode.HOLD and said(ap, "GCS link lost")[0][1] == SEVERITY_CRITICAL
    held_from = ap.t_s
    assert run_until(ap, lambda: ap.mode is Mode.LAND, 25.0)
    assert ap.t_s - held_from == pytest.approx(ap.params.gcs_loss_land_s, abs=ap.vehicle.dt_s * 1.01)
    assert run_until(ap, lambda: not ap.armed, 30.0)
    assert ap.landed_state is LandedState.ON_GROUND


def test_a_returning_link_hands_control_back(autopilot):
    ap = autopilot
    ap.params.gcs_loss_action = 1
    fly_up(ap)
    ap.failsafes.gcs_heartbeat()
    assert run_until(ap, lambda: bool(said(ap, "GCS link lost")), 12.0)
    run_for(ap, 5.0)
    ap.failsafes.gcs_heartbeat()
    assert said(ap, "GCS link regained")
    for _ in range(round(30.0 / ap.vehicle.dt_s)):  # well past the land timeout: no landing now
        if ap.vehicle.ticks % 250 == 0:
            ap.failsafes.gcs_heartbeat()
        ap.tick()
    assert ap.mode is Mode.HOLD and ap.armed and -ap.vehicle.x[4] > 1.5
    assert ap.return_to_launch().accepted  # the ground station commands again


def test_no_ground_station_no_link_failsafe(autopilot):
    ap = autopilot
    ap.params.gcs_loss_action = 1
    fly_up(ap, heartbeats=False)
    run_for(ap, 15.0)
    assert ap.mode is Mode.HOLD and not said(ap, "GCS link")


def test_link_loss_does_not_interrupt_a_return(autopilot):
    ap = autopilot
    ap.params.rtl_return_altitude_m = 30.0  # a long climb: the link is lost on the way
    ap.params.gcs_loss_action = 1
    fly_up(ap)
    ap.failsafes.gcs_heartbeat()
    assert ap.return_to_launch().accepted
    assert run_until(ap, lambda: bool(said(ap, "GCS link lost")), 12.0)
    assert said(ap, "continuing RTL") and ap.mode is Mode.RTL
    run_for(ap, 25.0)
    assert ap.mode is Mode.RTL


def test_link_loss_action_off_and_rtl(autopilot):
    ap = autopilot
    ap.params.gcs_loss_action = 2
    fly_up(ap)
    ap.failsafes.gcs_heartbeat()
    assert run_until(ap, lambda: ap.mode is Mode.RTL, 12.0)
    assert said(ap, "GCS link lost, returning")
    other = new_autopilot(2)  # NAV_DLL_ACT's default, PX4's: off
    assert other.params.gcs_loss_action == 0
    fly_up(other)
    run_for(other, 12.0)
    assert other.mode is Mode.HOLD and not said(other, "GCS link lost")


def test_geofence_radius_breach_returns_below_the_ceiling(autopilot):
    ap = autopilot
    ap.params.gcs_loss_action = 0  # the test stands in for the ground station, without heartbeats
    ap.params.fence_max_radius_m = 3.0
    ap.params.fence_max_altitude_m = 4.0
    ap.params.rtl_return_altitude_m = 10.0  # above the ceiling: the RTL must not climb there
    fly_up(ap)
    target = (5.0, 0.0, -2.0)
    for _ in range(round(8.0 / ap.vehicle.dt_s)):
        if ap.vehicle.ticks % 12 == 0:
            ap.offboard_setpoint(position=target, yaw=0.0)
        if ap.mode is not Mode.OFFBOARD and not said(ap, "Geofence"):
            ap.set_mode(Mode.OFFBOARD)
        ap.tick()
        if ap.mode is Mode.RTL:
            break
    assert ap.mode is Mode.RTL
    breach = said(ap, "Geofence breached")
    assert len(breach) == 1 and "m from home): returning" in breach[0][0] and breach[0][1] == SEVERITY_CRITICAL
    assert math.hypot(ap.vehicle.estimate[0], ap.vehicle.estimate[2]) == pytest.approx(3.0, abs=0.1)
    highest = 0.0
    for _ in range(round(30.0 / ap.vehicle.dt_s)):
        ap.tick()
        highest = max(highest, -ap.vehicle.x[4])
    assert not ap.armed and highest < 3.3  # home, landed, never above the ceiling minus the margin (+ overshoot)
    assert math.hypot(ap.vehicle.x[0], ap.vehicle.x[2]) < 0.3


def test_geofence_ceiling_breach(autopilot):
    ap = autopilot
    ap.params.gcs_loss_action = 0
    ap.params.fence_max_altitude_m = 3.0
    fly_up(ap, height=2.0)
    assert ap.takeoff(5.0).accepted if ap.mode is not Mode.TAKEOFF else True
    assert run_until(ap, lambda: ap.mode is Mode.RTL, 10.0)
    assert said(ap, "m high): returning") and -ap.vehicle.estimate[4] == pytest.approx(3.0, abs=0.1)


def test_a_broken_estimate_is_replaced_by_dead_reckoning_and_the_vehicle_lands(autopilot):
    ap = autopilot
    fly_up(ap)
    before = ap.vehicle.estimate.copy()
    ap.vehicle._xp[:] = np.nan  # the filter's state blows up
    ap.tick()
    assert ap.vehicle.estimator_faults == 1
    assert np.all(np.isfinite(ap.vehicle.estimate))
    assert ap.vehicle.estimate[[0, 2, 4]] == pytest.approx(before[[0, 2, 4]], abs=0.05)
    assert said(ap, "Estimator fault: dead reckoning, landing") and ap.mode is Mode.LAND
    for _ in range(round(20.0 / ap.vehicle.dt_s)):
        ap.tick()
        assert np.all(np.isfinite(ap.vehicle.estimate)) and np.all(np.isfinite(ap.vehicle.x))
    assert not ap.armed and ap.landed_state is LandedState.ON_GROUND and not ap.vehicle.crashed


def test_a_crash_is_announced_and_stops_the_motors(autopilot):
    ap = autopilot
    fly_up(ap, height=6.0)
    assert ap.disarm(force=True).accepted  # motors killed at 6 m: a fall, then a hard touchdown
    assert run_until(ap, lambda: ap.vehicle.crashed, 5.0)
    ap.tick()
    crash = said(ap, "CRASH detected")
    assert len(crash) == 1 and crash[0][1] == SEVERITY_CRITICAL
    assert not ap.armed and np.all(np.isfinite(ap.vehicle.x)) and not ap.arm().accepted


def lost_link_tick(speedup: float, instance: int) -> tuple[int, int]:
    """Ticks of the link-loss hold and of the landing, with heartbeats until 6 s of sim time."""
    sitl = Sitl(load_config(), SitlSettings(speedup=speedup, instance=instance, duration_s=40.0, seed=5, zenoh=False))
    ap = sitl.autopilot
    ap.params.gcs_loss_action = 1  # hold, then land
    ticks = {}

    def timeline(tick: int) -> None:
        t = tick * sitl.clock.dt_s
        if t < 6.0 and tick % 250 == 0:
            ap.failsafes.gcs_heartbeat()
        if tick == 50:
            ap.arm()
            ap.takeoff(2.0)
        if said(ap, "GCS link lost") and "hold" not in ticks:
            ticks["hold"] = tick
        if ap.mode is Mode.LAND and "land" not in ticks:
            ticks["land"] = tick

    sitl.run(timeline)
    return ticks["hold"], ticks["land"]


def test_failsafe_timings_are_the_same_at_any_speedup(lane):
    lockstep = lost_link_tick(0.0, instance=lane.instance(0))
    paced = lost_link_tick(100.0, instance=lane.instance(1))
    assert lockstep == paced
    assert lockstep[0] * 0.004 == pytest.approx(5.0 + 10.0, abs=0.01)  # last heartbeat at 5 s
    assert (lockstep[1] - lockstep[0]) * 0.004 == pytest.approx(20.0, abs=0.01)


def test_no_nan_reaches_a_telemetry_field_after_an_estimator_fault(autopilot):
    from sitl.contract.geodesy import Home
    from sitl.link.server import VehicleServer
    from sitl.link.streams import DEFAULT_RATES_HZ

    ap = autopilot
    fly_up(ap)
    server = VehicleServer(ap, [], sysid=1, home=Home())
    ap.vehicle._xp[:] = np.inf
    for _ in range(3):
        ap.tick()
        for name in [*DEFAULT_RATES_HZ, "AUTOPILOT_VERSION"]:
            msg = server.build(name)
            if msg is None:  # a stream with nothing to say in this mode
                assert name == "ORBIT_EXECUTION_STATUS"
                continue
            msg.pack(mavlink.MAVLink(None))  # packs: every integer field in range
            for field in msg.get_fieldnames():
                if "covariance" in field:  # MAVLink's "unknown" is a NaN in the first element, by definition
                    continue
                value = getattr(msg, field)
                for v in value if isinstance(value, list) else [value]:
                    assert not isinstance(v, float) or math.isfinite(v), (name, field, v)
