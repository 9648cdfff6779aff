import control
import numpy as np
import pytest

from sitl.contract.status_bits import SATURATED
from sitl.control import controller
from sitl.control.controller import design
from sitl.model.config import Payload, load_config
from sitl.model.dynamics import plant_row
from sitl.model.linear import hover_jacobian
from sitl.reference.trajectories import AltitudeStep, Circle, FigureEight, Hover
from sitl.sim import offline as sim
from sitl.tools import paper


def test_same_seed_gives_identical_arrays(payload_config):
    a = sim.run(payload_config, Circle(), 3.0, seed=4)
    b = sim.run(payload_config, Circle(), 3.0, seed=4)
    c = sim.run(payload_config, Circle(), 3.0, seed=5)
    for name in ("truth", "estimate", "u_commanded", "u_applied", "flags"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.truth, c.truth)


def test_batch_equals_single_runs(default_config):
    payloads = [None, Payload(attached=True), Payload(attached=True, mass_kg=0.1, offset_m=(0.0, 0.0, 0.03))]
    seeds = [3, 11, 12]
    x0 = np.zeros((3, 12))
    x0[1, 4] = -1.0
    x0[2, 0] = 0.5
    batch = sim.run_batch(default_config, FigureEight(), 4.0,
                          vary=sim.Variations(seeds=seeds, payloads=payloads, initial_states=x0))
    for i in range(3):
        cfg = load_config(overrides={"payload": {"attached": False}}) if payloads[i] is None else load_config(
            overrides={"payload": {"attached": True, "mass_kg": payloads[i].mass_kg,
                                   "offset_m": list(payloads[i].offset_m)}})
        single = sim.run(cfg, FigureEight(), 4.0, seed=seeds[i], initial_state=x0[i])
        one = batch.vehicle(i)
        for name in ("truth", "estimate", "u_commanded", "u_applied", "flags", "rmse_m", "steady_rmse_m"):
            assert np.array_equal(getattr(one, name), getattr(single, name)), name
    assert not np.array_equal(batch.truth[0], batch.truth[1])


def test_metrics_only_batch_matches_recorded_metrics(payload_config):
    recorded = sim.run_batch(payload_config, Circle(), 3.0, 2)
    bare = sim.run_batch(payload_config, Circle(), 3.0, 2, record_every=0)
    assert np.array_equal(recorded.rmse_m, bare.rmse_m)
    assert bare.truth.shape == (2, 0, 12)


@pytest.mark.parametrize("seed", [0, 1])
def test_flight_mode_tracks_the_figure8_with_payload_and_noise(payload_config, seed):
    result = sim.run(payload_config, FigureEight(), 20.0, seed=seed)
    assert not result.crashed
    assert result.steady_from_s == pytest.approx(8.0)
    assert np.all(result.steady_rmse_m <= 0.02), result.steady_rmse_m


@pytest.mark.parametrize("seed", [0, 1])
def test_flight_mode_recovers_on_the_circle_from_rest_at_the_origin(payload_config, seed):
    # The paper's start: at rest on the ground, 2.4 m from a reference already moving at 4 m/s. The
    # start-up takes some 6 s (the LQG's disturbance estimates settle with it); after it the circle is tight.
    result = sim.run(payload_config, Circle(), 20.0, seed=seed, steady_from_s=8.0)
    assert not result.crashed
    assert np.all(result.steady_rmse_m <= 0.02), result.steady_rmse_m
    assert np.all(result.truth[0] == 0.0)
    assert np.all(result.rmse_m > result.steady_rmse_m)


@pytest.mark.parametrize("payload", [False, True])
@pytest.mark.parametrize("estimator", ["kalman", "none"])
def test_flight_mode_tracks_with_or_without_payload_and_filter(payload, estimator):
    config = load_config(overrides={"payload": {"attached": payload}, "controller": {"estimator": estimator}})
    eight = sim.run(config, FigureEight(), 16.0, seed=3)
    assert np.all(eight.steady_rmse_m <= 0.02), eight.steady_rmse_m
    circle = sim.run(config, Circle(), 12.0, seed=3, steady_from_s=8.0)
    assert np.all(circle.steady_rmse_m <= 0.03), circle.steady_rmse_m


def test_flight_lqg_estimate_holds_at_53_degrees_of_tilt(payload_config):
    """On the paper's circle (1.3 g of lateral acceleration) with the unknown payload, the filter's model
    (nonlinear, with its disturbance estimates) still holds: its position estimate is several times closer
    to the truth than the measurement, and unbiased."""
    flight = paper.flight_reference("circle", 10.0)
    result = sim.run(payload_config, flight, flight.window_s[1], steady_from_s=flight.steady_from_s)
    k = result.t_s >= flight.steady_from_s
    error = result.estimate[k][:, [0, 2, 4]] - result.truth[k][:, [0, 2, 4]]
    assert np.all(np.sqrt(np.mean(error**2, axis=0)) < 0.25 * payload_config.noise.position_std_m)
    assert np.all(np.abs(np.mean(error, axis=0)) < 0.05 * payload_config.noise.position_std_m)


def test_flight_lqg_is_offset_free_against_a_steady_lateral_force_without_lateral_integrators():
    """Linearised at hover: a constant force along x or y leaves no position offset, because the filter
    estimates it and the law cancels it (the LQG integrates z only); the LQG without cancellation,
    with its x and y integrators switched off, keeps an offset: the cancellation is what removes it."""
    for cancel, offset_free in ((True, True), (False, False)):
        config = load_config(overrides={"controller": {"flight": {"cancel_disturbances": cancel}}})
        d = design(config)
        dt = config.timing.control_dt_s
        lm = hover_jacobian(plant_row(config.vehicle, config.actuators, config.noise))
        sysd = control.c2d(control.ss(lm.A, lm.B, np.eye(12), 0), dt)
        A_d, B_d = np.asarray(sysd.A), np.asarray(sysd.B)
        cancellation = controller.cancellation(d.K, d.model_row, config.vehicle.gravity_m_s2) if cancel else None
        A = controller.closed_loop_matrix(A_d, B_d, d.K, d.observer, (2,), dt, cancellation)
        assert np.max(np.abs(np.linalg.eigvals(A))) < 1.0
        for axis in (0, 1):
            force = np.zeros(A.shape[0])
            force[2 * axis + 1] = dt * 0.5  # 0.5 m/s^2 on the true vehicle's velocity
            force[2 * axis] = 0.5 * dt * dt * 0.5
            steady = np.linalg.solve(np.eye(A.shape[0]) - A, force)
            assert (abs(steady[2 * axis]) < 1e-6) == offset_free, (cancel, axis, steady[2 * axis])


def test_flight_lqg_estimate_is_better_than_the_raw_measurement(payload_config):
    result = sim.run(payload_config, Hover(), 10.0)
    k = result.t_s > 5.0
    estimate_error = np.std(result.estimate[k][:, [0, 2, 4]] - result.truth[k][:, [0, 2, 4]], axis=0)
    assert np.all(estimate_error < 0.5 * payload_config.noise.position_std_m)


def test_a_saturating_command_is_reported(default_config):
    result = sim.run(default_config, AltitudeStep(altitude_m=40.0), 2.0)
    assert result.saturated.any() and result.saturated_fraction > 0
    assert np.all(result.u_applied[result.saturated][:, 0] <= result.u_commanded[result.saturated][:, 0] + 1e-9)
    assert ((result.flags & SATURATED) != 0).sum() == result.saturated.sum()


def test_paper_mode_reports_saturation_but_applies_u_unconstrained():
    config = load_config(overrides={"noise": {"preset": "none"},
                                    "controller": {"mode": "paper", "estimator": "none"}})
    result = sim.run(config, AltitudeStep(), 2.0)
    assert result.saturated.any()
    assert np.array_equal(result.u_applied, result.u_commanded)


def test_continuous_paper_gain_under_zoh_crashes_finitely():
    config = load_config(overrides={"noise": {"preset": "none"}, "controller": {
        "mode": "paper", "estimator": "none", "paper": {"discretisation": "continuous"}}})
    result = sim.run(config, AltitudeStep(), 2.0)
    assert result.crashed and result.crash_time_s < 0.1
    assert np.all(np.isfinite(result.truth)) and np.all(np.isfinite(result.u_applied))


def test_paper_lqr_altitude_plateaus_below_the_reference_without_gravity_feedforward():
    config = load_config(overrides={"noise": {"preset": "none"},
                                    "controller": {"mode": "paper", "estimator": "none"}})
    result = sim.run(config, AltitudeStep(), 10.0)
    k_z = -result.design.K[0, 4]  # thrust per metre of altitude error
    assert -result.truth[-1, 4] == pytest.approx(2.0 - 0.725 * 9.81 / k_z, abs=1e-3)
    with_ff = load_config(overrides={"noise": {"preset": "none"}, "controller": {
        "mode": "paper", "estimator": "none", "paper": {"gravity_feedforward": True}}})
    assert -sim.run(with_ff, AltitudeStep(), 10.0).truth[-1, 4] == pytest.approx(2.0, abs=1e-3)


def test_paper_dlqr_approaches_the_continuous_gain_as_the_rate_rises():
    gains = []
    for rate in (250.0, 2500.0, 20000.0):
        config = load_config(overrides={"timing": {"physics_hz": rate, "control_hz": rate},
                                        "controller": {"mode": "paper", "estimator": "none"}})
        gains.append(-design(config).K[0, 4])
    assert gains[0] < gains[1] < gains[2] < np.sqrt(700 / 0.001)
    assert gains[2] == pytest.approx(np.sqrt(700 / 0.001), rel=0.05)


def test_reference_below_ground_keeps_the_vehicle_landed(default_config):
    result = sim.run(default_config, Hover((0.0, 0.0, 1.0)), 2.0)
    assert np.all(result.truth[:, 4] <= 0.0)
    assert not result.crashed
    assert np.all(result.flags[-10:] & 1)


def test_bad_arguments_are_refused(default_config):
    with pytest.raises(ValueError, match="duration"):
        sim.run(default_config, Hover(), float("nan"))
    with pytest.raises(ValueError, match="initial_states"):
        sim.run(default_config, Hover(), 1.0, initial_state=np.full(12, np.nan))
    with pytest.raises(ValueError, match="seeds"):
        sim.run_batch(default_config, Hover(), 1.0, 2, vary=sim.Variations(seeds=[1]))


def test_every_output_of_the_batch_kernel_is_written(default_config):
    """The final state is the state one tick after the last recorded one (numba once dropped a write
    into an array reached through a tuple inside the parallel loop: it came back all zeros)."""
    dt = default_config.timing.control_dt_s
    short = sim.run_batch(default_config, Circle(), 2.0, n=2, record_every=1)
    longer = sim.run_batch(default_config, Circle(), 2.0 + dt, n=2, record_every=1)
    assert np.array_equal(short.final_state, longer.truth[:, -1])
    assert np.all(short.final_state[:, 4] < -0.5)  # airborne: not a blank array
    for name in ("truth", "estimate", "u_commanded", "u_applied", "rmse_m", "steady_rmse_m"):
        assert np.any(getattr(short, name) != 0), name
    assert np.all(np.isnan(short.crash_time_s)) and np.any(short.reference[-1] != 0)


def test_the_tracking_window_rmse_and_largest_deviation_match_the_recorded_series(payload_config):
    batch = sim.run_batch(payload_config, Circle(), 4.0, n=2, record_every=1, window_from_s=1.5)
    assert batch.window_from_s == pytest.approx(1.5)
    inside = batch.t_s >= batch.window_from_s - 1e-12
    for v in range(2):
        error = batch.truth[v][inside][:, [0, 2, 4]] - batch.reference[inside][:, [0, 2, 4]]
        assert np.allclose(batch.window_rmse_m[v], np.sqrt(np.mean(error**2, axis=0)), rtol=1e-12)
        assert batch.max_deviation_m[v] == pytest.approx(np.max(np.linalg.norm(error, axis=1)), rel=1e-12)
    assert np.all(batch.window_rmse_m < batch.rmse_m)  # the start-up is outside the window
