import math

import numpy as np
import pytest
from autopilot_helpers import new_autopilot, run_for, run_until

from sitl.autopilot.commander import Autopilot, AutopilotParams
from sitl.autopilot.flight_modes import validate_setpoint
from sitl.contract.layout import R_ACC, R_JERK, R_POS, R_VEL
from sitl.contract.modes import LandedState, Mode
from sitl.model.config import Payload, load_config
from sitl.reference.trajectories import Circle
from sitl.sim.vehicle import Vehicle


@pytest.fixture
def autopilot():
    return new_autopilot(1)




def altitude(ap: Autopilot) -> float:
    return -ap.vehicle.x[4]


def test_boots_in_hold_disarmed_on_the_ground(autopilot):
    assert autopilot.mode is Mode.HOLD and not autopilot.armed
    assert autopilot.landed_state is LandedState.ON_GROUND
    run_for(autopilot, 1.0)
    assert altitude(autopilot) == 0.0


def test_px4_mode_encoding():
    assert Mode.HOLD.custom_mode == 0x03040000
    assert Mode.OFFBOARD.custom_mode == 0x00060000
    assert Mode.from_px4(4, 4) is Mode.MISSION and Mode.from_px4(3, 7) is Mode.POSITION
    assert Mode.from_px4(4, 9) is None and Mode.from_px4(9, 0) is None
    # PX4's px4_custom_mode.h: POSCTL's sub mode 1 is the orbit (QGroundControl shows it as Orbit).
    assert Mode.ORBIT.custom_mode == (3 << 16) | (1 << 24) and Mode.from_px4(3, 1) is Mode.ORBIT


def test_armed_in_hold_on_the_ground_stays_down(autopilot):
    assert autopilot.arm().accepted
    run_for(autopilot, 3.0)
    assert altitude(autopilot) == 0.0
    assert autopilot.landed_state is LandedState.ON_GROUND


def test_takeoff_hold_land_and_auto_disarm(autopilot):
    assert autopilot.arm().accepted
    assert autopilot.takeoff(None).accepted
    assert autopilot.mode is Mode.TAKEOFF and autopilot.landed_state is LandedState.TAKEOFF
    assert run_until(autopilot, lambda: autopilot.mode is Mode.HOLD, 10.0)
    assert autopilot.landed_state is LandedState.IN_AIR
    run_for(autopilot, 2.0)
    assert altitude(autopilot) == pytest.approx(2.5, abs=0.05)
    assert not autopilot.disarm().accepted  # in the air
    assert autopilot.land().accepted
    assert autopilot.landed_state is LandedState.LANDING
    assert run_until(autopilot, lambda: autopilot.landed_state is LandedState.ON_GROUND, 15.0)
    touchdown = autopilot.t_s
    assert run_until(autopilot, lambda: not autopilot.armed, 5.0)
    assert autopilot.t_s - touchdown == pytest.approx(2.0, abs=0.05)
    assert not autopilot.vehicle.crashed
    assert any("Landed" in m for m in autopilot.messages)


def test_takeoff_repeated_during_climb_does_not_restart(autopilot):
    autopilot.arm()
    autopilot.takeoff(3.0)
    run_for(autopilot, 1.0)
    path = autopilot.guidance.path
    assert autopilot.takeoff(3.0).accepted
    assert autopilot.guidance.path is path


def test_takeoff_altitude_out_of_range_is_refused(autopilot):
    autopilot.arm()
    for bad in (float("nan"), -1.0, 1e4):
        outcome = autopilot.takeoff(bad)
        assert not outcome.accepted and "Takeoff denied" in outcome.message
    assert autopilot.mode is Mode.HOLD


def test_preflight_auto_disarm(autopilot):
    autopilot.arm()
    assert run_until(autopilot, lambda: not autopilot.armed, 12.0)
    assert autopilot.t_s == pytest.approx(10.0, abs=0.05)


def test_takeoff_asked_for_disarmed_waits_for_the_arming(autopilot):
    """QGroundControl's PX4 takeoff: NAV_TAKEOFF (or the mode menu's Takeoff) while disarmed, then ARM."""
    assert autopilot.takeoff(3.0).accepted
    assert autopilot.mode is Mode.TAKEOFF and not autopilot.armed
    run_for(autopilot, 2.0)
    assert altitude(autopilot) == 0.0 and autopilot.landed_state is LandedState.ON_GROUND
    assert autopilot.arm().accepted
    assert run_until(autopilot, lambda: autopilot.mode is Mode.HOLD, 12.0)
    assert altitude(autopilot) == pytest.approx(3.0, abs=0.1)
    # The mode menu's route: Takeoff first (the parameter's altitude), then ARM.
    other = new_autopilot(2)
    assert other.set_mode(Mode.TAKEOFF).accepted and not other.armed
    assert other.arm().accepted
    assert run_until(other, lambda: other.mode is Mode.HOLD, 12.0)
    assert altitude(other) == pytest.approx(other.params.takeoff_altitude_m, abs=0.1)


def test_refusals(autopilot):
    for mode in (Mode.LAND, Mode.RTL, Mode.ORBIT):
        assert not autopilot.set_mode(mode).accepted
    assert not autopilot.set_mode(Mode.OFFBOARD).accepted
    assert not autopilot.set_mode(Mode.MISSION).accepted
    assert autopilot.set_mode(Mode.POSITION).accepted and autopilot.mode is Mode.POSITION


def fly_up(ap: Autopilot, height: float = 2.0) -> None:
    ap.arm()
    ap.takeoff(height)
    assert run_until(ap, lambda: ap.mode is Mode.HOLD, 10.0)


def test_offboard_square_and_setpoint_loss(autopilot):
    fly_up(autopilot)
    here = autopilot.vehicle.estimate[[0, 2, 4]]
    assert autopilot.offboard_setpoint(position=tuple(here), yaw=0.0).accepted
    assert autopilot.set_mode(Mode.OFFBOARD).accepted
    for corner in ((2.0, 0.0), (2.0, 2.0), (0.0, 2.0), (0.0, 0.0)):
        target = (corner[0], corner[1], -2.0)
        for _ in range(round(4.0 / autopilot.vehicle.dt_s)):
            if autopilot.vehicle.ticks % 12 == 0:  # 20 Hz, as MAVSDK streams
                autopilot.offboard_setpoint(position=target, yaw=0.0)
            autopilot.tick()
        assert np.linalg.norm(autopilot.vehicle.x[[0, 2, 4]] - target) < 0.1
        assert autopilot.mode is Mode.OFFBOARD
    # Setpoints stop: Hold within the loss timeout.
    run_for(autopilot, 0.6)
    assert autopilot.mode is Mode.HOLD
    assert any("offboard setpoints lost" in m for m in autopilot.messages)


def test_offboard_setpoint_with_feed_forward_is_flown_as_a_trajectory_sample(autopilot):
    fly_up(autopilot)
    autopilot.offboard_setpoint(position=(0.0, 0.0, -2.0), velocity=(1.0, 0.0, 0.0), yaw=0.0,
                                acceleration=(0.0, 2.0, 0.0))
    assert autopilot.set_mode(Mode.OFFBOARD).accepted
    run_for(autopilot, 0.1)
    ref = autopilot.reference()
    dt = autopilot.t_s - autopilot.offboard.setpoint.received_s
    assert ref[R_POS:R_POS + 3] == pytest.approx([dt, dt**2, -2.0])
    assert ref[R_VEL:R_VEL + 3] == pytest.approx([1.0, 2 * dt, 0.0])
    assert ref[R_ACC:R_ACC + 3] == pytest.approx([0.0, 2.0, 0.0])
    # A second setpoint: the acceleration's slope is the jerk fed forward.
    autopilot.offboard_setpoint(position=(0.1, 0.0, -2.0), velocity=(1.0, 0.0, 0.0), yaw=0.0,
                                acceleration=(0.0, 3.0, 0.0))
    assert autopilot.reference()[R_JERK + 1] == pytest.approx(1.0 / dt)
    autopilot.offboard_setpoint(position=(0.1, 0.0, -2.0), yaw=0.0)  # position only: held, no feed-forward
    run_for(autopilot, 0.1)
    assert autopilot.reference()[R_POS:R_POS + 3] == pytest.approx([0.1, 0.0, -2.0])
    assert not np.any(autopilot.reference()[R_VEL:R_JERK + 3])
    assert not autopilot.offboard_setpoint(position=(0, 0, -2), acceleration=(0, 60.0, 0)).accepted


def test_offboard_circle_at_50_hz_with_feed_forward_tracks_like_the_offline_loop(autopilot):
    circle = Circle()
    fly_up(autopilot)

    def send(t):
        r = circle.sample(np.array([t]))[0]
        autopilot.offboard_setpoint(tuple(r[R_POS:R_POS + 3]), tuple(r[R_VEL:R_VEL + 3]), 0.0,
                                    tuple(r[R_ACC:R_ACC + 3]))

    for _ in range(50):
        send(0.0)
        autopilot.tick()
    assert autopilot.set_mode(Mode.OFFBOARD).accepted
    t0, errors = autopilot.t_s, []
    for k in range(round(6.0 / autopilot.vehicle.dt_s)):
        if k % 5 == 0:  # 50 Hz of a 250 Hz loop
            send(autopilot.t_s - t0)
        autopilot.tick()
        if autopilot.t_s - t0 > 2.0:
            wanted = circle.sample(np.array([autopilot.t_s - t0]))[0][R_POS:R_POS + 3]
            errors.append(autopilot.vehicle.x[[0, 2, 4]] - wanted)
    rmse = np.sqrt(np.mean(np.square(errors), axis=0))
    assert np.all(rmse < 0.08), rmse  # 1.2 m without the jerk, 0.55 m position and velocity only


def test_offboard_velocity_setpoint(autopilot):
    fly_up(autopilot)
    autopilot.offboard_setpoint(velocity=(0.5, 0.0, 0.0))
    autopilot.set_mode(Mode.OFFBOARD)
    start = autopilot.vehicle.x[0]
    for _ in range(round(2.0 / autopilot.vehicle.dt_s)):
        if autopilot.vehicle.ticks % 12 == 0:
            autopilot.offboard_setpoint(velocity=(0.5, 0.0, 0.0))
        autopilot.tick()
    assert autopilot.vehicle.x[1] == pytest.approx(0.5, abs=0.1)
    assert autopilot.vehicle.x[0] - start > 0.6


def test_invalid_setpoints_are_ignored_and_do_not_feed_the_stream(autopilot):
    fly_up(autopilot)
    autopilot.offboard_setpoint(position=(0.0, 0.0, -2.0))
    autopilot.set_mode(Mode.OFFBOARD)
    for bad in ({"position": (float("nan"), 0.0, -2.0)}, {"position": (5000.0, 0.0, -2.0)},
                {"position": (0.0, 0.0, 50.0)}, {"velocity": (30.0, 0.0, 0.0)}, {},
                {"position": (0.0, 0.0, -2.0), "yaw": 7.0}):
        assert not autopilot.offboard_setpoint(**bad).accepted
    for _ in range(round(0.6 / autopilot.vehicle.dt_s)):
        autopilot.offboard_setpoint(position=(math.inf, 0.0, -2.0))
        autopilot.tick()
    assert autopilot.mode is Mode.HOLD
    assert abs(autopilot.vehicle.x[0]) < 0.1


def test_validate_setpoint_accepts_good_ones():
    sp, why = validate_setpoint((1.0, 2.0, -3.0), None, 0.5, 1.0)
    assert sp is not None and why == "" and sp.position_m == (1.0, 2.0, -3.0)


def test_rtl_climbs_flies_home_lands_and_disarms(autopilot):
    fly_up(autopilot)
    autopilot.offboard_setpoint(position=(3.0, 1.0, -2.0))
    autopilot.set_mode(Mode.OFFBOARD)
    for _ in range(round(5.0 / autopilot.vehicle.dt_s)):
        if autopilot.vehicle.ticks % 12 == 0:
            autopilot.offboard_setpoint(position=(3.0, 1.0, -2.0))
        autopilot.tick()
    assert autopilot.return_to_launch().accepted
    peak = 0.0
    for _ in range(round(25.0 / autopilot.vehicle.dt_s)):
        autopilot.tick()
        peak = max(peak, altitude(autopilot))
        if not autopilot.armed:
            break
    assert not autopilot.armed
    assert peak == pytest.approx(AutopilotParams().rtl_return_altitude_m, abs=0.1)
    assert np.linalg.norm(autopilot.vehicle.x[[0, 2]]) < 0.1


def test_payload_attached_mid_flight_is_rejected_by_the_integrator(autopilot):
    fly_up(autopilot)
    autopilot.vehicle.set_payload(Payload(attached=True))
    run_for(autopilot, 1.0)
    dip = altitude(autopilot)
    run_for(autopilot, 6.0)
    assert dip < 2.0 - 0.01
    assert altitude(autopilot) == pytest.approx(2.0, abs=0.03)
    autopilot.vehicle.set_payload(Payload(attached=False))
    run_for(autopilot, 6.0)
    assert altitude(autopilot) == pytest.approx(2.0, abs=0.03)


def test_same_commands_same_flight():
    def flight():
        ap = new_autopilot(9)
        fly_up(ap)
        ap.land()
        run_for(ap, 3.0)
        return ap.vehicle.x.copy(), ap.vehicle.ticks
    (a, ta), (b, tb) = flight(), flight()
    assert ta == tb and np.array_equal(a, b)


def test_warm_up_leaves_the_vehicle_untouched():
    vehicle = Vehicle(load_config(), seed=2)
    before = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in vehicle.__dict__.items()}
    vehicle.warm_up()
    for key, value in before.items():
        now = vehicle.__dict__[key]
        assert np.array_equal(now, value) if isinstance(value, np.ndarray) else now == value, key
