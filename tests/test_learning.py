"""The flight filter learns the vehicle it flies, the law flies with what it learned, and the offline flights
fly the offboard setpoint stream by the vehicle's own rule."""

import numpy as np
import pytest
from autopilot_helpers import new_autopilot, run_for

from sitl.contract.layout import R_ACC, R_POS, R_SNAP, R_VEL, REF_SIZE
from sitl.contract.modes import Mode
from sitl.contract.status_bits import FLAG_LANDED
from sitl.control.controller import design
from sitl.control.estimator import E_THRUST, E_TORQUE, N_DISTURBANCES, N_STATES, disturbance_lags
from sitl.model.config import load_config
from sitl.model.dynamics import plant_row
from sitl.model.sensors import AIR_STREAM, rng_states
from sitl.reference.held_setpoints import HeldSetpoints, setpoint_derivatives
from sitl.reference.trajectories import Circle
from sitl.sim import offline as sim
from sitl.sim.tick import Noise, Plant, closed_loop_step, new_outputs, new_state
from sitl.tools.paper import flight_reference


def _fly(controller: str, noise: str = "realistic", trajectory: str = "circle"):
    """The flight-mode row's flight, tick by tick, keeping the filter's whole state at the end."""
    config = load_config(overrides={"payload": {"attached": True}, "noise": {"preset": noise},
                                    "controller": {"estimator": "kalman" if controller == "lqg" else "none"}})
    gains = design(config).gains()
    plant = Plant(plant_row(config.plant_with(config.payload), config.actuators, config.noise, config.wind,
                            config.battery_flown), config.timing.substeps, config.timing.physics_dt_s)
    flight = flight_reference(trajectory, 10.0)
    dt = config.timing.control_dt_s
    refs = flight.sample(np.arange(round(flight.window_s[1] / dt)) * dt)
    state, out = new_state(), new_outputs()
    noise_streams = Noise(rng_states([0]), 0, rng_states([0], AIR_STREAM))
    status = FLAG_LANDED
    for ref in refs:
        status = closed_loop_step(plant, gains, ref, state, noise_streams, status, out)
    return config, state


def test_the_filter_learns_the_payloads_mass_and_inertia_in_a_noisy_circle():
    config, state = _fly("lqg")
    nominal, flown = config.vehicle, config.plant_with(config.payload)
    assert state.xh[E_THRUST] == pytest.approx(nominal.mass_kg / flown.mass_kg - 1.0, abs=0.01)
    for j, axis in enumerate(("ixx_kg_m2", "iyy_kg_m2", "izz_kg_m2")):
        truth = getattr(nominal, axis) / getattr(flown, axis) - 1.0
        tolerance = 0.02 if j < 2 else 0.08  # yaw is barely excited on the circle
        assert state.xh[E_TORQUE + j] == pytest.approx(truth, abs=tolerance), axis


def test_the_lqg_runs_no_integrator_and_the_lqr_all_three():
    _, lqg = _fly("lqg")
    _, lqr = _fly("lqr")
    assert np.all(lqg.zi == 0.0)
    assert np.all(lqr.zi != 0.0)


def test_without_noise_the_lqg_tracks_the_circle_better_than_the_lqr_on_every_axis_and_holds_its_altitude():
    rmse = {}
    for controller in ("lqr", "lqg"):
        config = load_config(overrides={"payload": {"attached": True}, "noise": {"preset": "none"},
                                        "controller": {"estimator": "kalman" if controller == "lqg" else "none"}})
        flight = flight_reference("circle", 10.0)
        result = sim.run(config, flight, flight.window_s[1], steady_from_s=flight.steady_from_s)
        rmse[controller] = result.steady_rmse_m
        steady = result.t_s >= flight.steady_from_s
        if controller == "lqg":  # no vertical offset: the attitude follows the angular accelerations asked for
            assert abs(np.mean(result.truth[steady, 4] - result.reference[steady, 4])) < 5e-4
    assert np.all(rmse["lqg"] < rmse["lqr"]), rmse


def test_on_the_ground_no_disturbance_is_estimated_and_the_vehicle_stays_down():
    ap = new_autopilot(3)
    ap.arm()
    run_for(ap, 4.0)
    assert ap.armed and ap.vehicle.landed
    assert np.all(ap.vehicle.disturbance_estimate == 0.0) and len(ap.vehicle.disturbance_estimate) == N_DISTURBANCES


def test_the_disturbance_lags_are_how_long_the_linear_filter_takes_to_follow_a_step():
    observer = design(load_config()).observer
    dt = load_config().timing.control_dt_s
    lags = disturbance_lags(observer, dt)
    assert lags.shape == (N_DISTURBANCES,) and np.all(lags > 0.0) and np.all(lags < 5.0)
    # Simulated once more for one force and one torque disturbance: at the lag the estimate has just passed 1 - 1/e.
    C = np.eye(N_STATES, observer.F.shape[0])
    for k in (0, 4):
        truth, estimate = np.zeros(observer.F.shape[0]), np.zeros(observer.F.shape[0])
        truth[N_STATES + k] = 1.0
        reached = []
        for _ in range(round(lags[k] / dt) + 2):
            estimate = estimate + observer.M @ (C @ truth - C @ estimate)
            reached.append(estimate[N_STATES + k])
            truth, estimate = observer.F @ truth, observer.F @ estimate
        assert reached[-3] < 1 - np.exp(-1) <= reached[-2]


def test_the_setpoint_derivatives_are_the_parabola_through_the_last_three_accelerations():
    times = [0.0, 0.03, 0.05]  # uneven arrivals
    jerk, snap = np.array([1.0, -2.0, 0.5]), np.array([3.0, 0.0, -4.0])
    accelerations = [jerk * t + snap * t * t / 2 for t in times]
    got_jerk, got_snap = setpoint_derivatives(times, accelerations, 1.0)
    assert got_jerk == pytest.approx(jerk + snap * times[-1]) and got_snap == pytest.approx(snap)
    # Two: the slope; a gap longer than allowed, or a setpoint without acceleration, starts afresh.
    assert setpoint_derivatives(times[1:], accelerations[1:], 1.0)[0] == pytest.approx(
        (accelerations[2] - accelerations[1]) / 0.02)
    assert np.all(setpoint_derivatives(times, accelerations, 0.021)[1] == 0.0)
    assert np.all(setpoint_derivatives(times, [accelerations[0], None, accelerations[2]], 1.0)[0] == 0.0)


class _Shifted:
    """A trajectory started at ``t0_s``."""

    def __init__(self, trajectory, t0_s: float) -> None:
        self.trajectory, self.t0_s = trajectory, t0_s

    def sample(self, t):
        return self.trajectory.sample(np.asarray(t, float) - self.t0_s)


def test_the_offboard_mode_flies_a_50_hz_stream_as_the_offline_flights_model_it():
    ap = new_autopilot(2)
    circle = Circle()
    ap.arm()
    ap.takeoff(2.0)
    run_for(ap, 6.0)

    def send(t_plan: float) -> None:
        r = circle.sample(np.array([t_plan]))[0]
        ap.offboard_setpoint(tuple(r[R_POS:R_POS + 3]), tuple(r[R_VEL:R_VEL + 3]), 0.0, tuple(r[R_ACC:R_ACC + 3]))

    send(0.0)
    assert ap.set_mode(Mode.OFFBOARD).accepted
    t0 = ap.t_s
    model = HeldSetpoints(_Shifted(circle, t0), 50.0, t0)
    compared = 0
    for k in range(round(2.0 / ap.vehicle.dt_s)):
        if k % 5 == 0:
            send(ap.t_s - t0)
        if k >= 10:  # from the third setpoint of the stream on, both have three to fit
            flown = ap.reference()
            assert flown.shape == (REF_SIZE,)
            assert flown[:R_SNAP + 3] == pytest.approx(model.sample(np.array([ap.t_s]))[0], abs=1e-9)
            compared += 1
        ap.tick()
    assert compared > 400
    assert np.any(ap.reference()[R_SNAP:R_SNAP + 3] != 0.0)  # the stream's snap reaches the law


def test_paired_seeds_put_the_lqg_ahead_of_the_lqr_on_every_axis_of_the_circle():
    from sitl.tools.paper import flight_seeds

    result = flight_seeds("circle", 10.0, [3, 4, 5])
    assert result["seeds"] == [3, 4, 5]
    for axis in ("x", "y", "z", "3d"):
        a = result["axes"][axis]
        assert len(a["lqr_m"]) == len(a["lqg_m"]) == 3
        assert a["lqg_minus_lqr"]["mean_m"] == pytest.approx(np.mean(np.subtract(a["lqg_m"], a["lqr_m"])))
        low, high = a["lqg_minus_lqr"]["ci95_m"]  # three seeds: a wide interval about a negative mean
        assert low < a["lqg_minus_lqr"]["mean_m"] < min(high, 0.0), axis
        assert a["lqg_better"] == 3, axis


def test_a_switch_between_lqg_and_lqr_in_flight_hands_the_learned_mass_over():
    from dataclasses import replace

    from sitl.control.controller import law_mass

    config = load_config(overrides={"payload": {"attached": True}})
    ap = new_autopilot(6, config)
    ap.arm()
    ap.takeoff(2.0)
    run_for(ap, 8.0)
    v = ap.vehicle
    learned = law_mass(v._gains, v._zi, v._xh[N_STATES:])
    assert learned == pytest.approx(v.mass_kg, rel=0.01)  # the filter learned the payload's mass
    lqr = replace(config, controller=replace(config.controller, estimator="none"))
    assert v.set_controller(lqr)
    assert law_mass(v._gains, v._zi, v._xh[N_STATES:]) == pytest.approx(learned, rel=1e-9)
    altitude = -v.x[4]
    run_for(ap, 1.0)
    assert abs(-v.x[4] - altitude) < 0.05  # no sag while an integrator would learn the mass again
    assert v.set_controller(config)
    ap.tick()
    assert law_mass(v._gains, v._zi, v._xh[N_STATES:]) == pytest.approx(v.mass_kg, rel=0.02)


def test_a_filter_restart_in_flight_keeps_a_sound_learned_model_and_drops_a_broken_one():
    from sitl.control.controller import law_mass

    ap = new_autopilot(7, load_config(overrides={"payload": {"attached": True}}))
    ap.arm()
    ap.takeoff(2.0)
    run_for(ap, 8.0)
    v = ap.vehicle
    v._xp[:N_STATES] = np.nan  # the state blows up; what was learned does not
    ap.tick()
    assert v.estimator_faults == 1
    assert law_mass(v._gains, v._zi, v._xh[N_STATES:]) == pytest.approx(v.mass_kg, rel=0.02)
    v._xp[:] = np.nan  # now everything
    ap.tick()
    assert v.estimator_faults == 2
    ap.tick()
    assert law_mass(v._gains, v._zi, v._xh[N_STATES:]) == pytest.approx(v.config.vehicle.mass_kg, rel=0.02)
