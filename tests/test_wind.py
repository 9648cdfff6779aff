"""The air: drag, steady wind, the 1-cosine gust and Dryden turbulence, in the shared closed loop."""

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.signal import welch

from sitl.contract.layout import PITCH, ROLL, VZ, X, Y, Z
from sitl.model.config import ConfigError, WindParams, load_config
from sitl.model.dynamics import plant_row, rk4_step
from sitl.model.wind import dryden_psd, dryden_scales, gust_factor, sample_air
from sitl.reference.trajectories import FigureEight, Hover
from sitl.sim import offline as sim


def _still_config(**wind):
    return load_config(overrides={"noise": {"preset": "none"}, "wind": wind})


def test_wind_directions_are_where_it_blows_from_and_the_air_moves_the_other_way():
    assert WindParams(speed_m_s=5.0, from_deg=0.0).steady_ned_m_s == pytest.approx((-5.0, 0.0, 0.0))
    assert WindParams(speed_m_s=5.0, from_deg=90.0).steady_ned_m_s == pytest.approx((0.0, -5.0, 0.0), abs=1e-12)
    assert WindParams(speed_m_s=2.0, from_deg=180.0, elevation_deg=90.0).steady_ned_m_s == pytest.approx(
        (0.0, 0.0, -2.0), abs=1e-12)  # an updraft moves the air up: negative down
    for bad in ({"from_deg": 361.0}, {"elevation_deg": -91.0}, {"gust_rise_s": 0.0}, {"speed_m_s": -1.0}):
        with pytest.raises(ConfigError, match="wind"):
            load_config(overrides={"wind": bad})


def test_drag_gives_the_analytic_terminal_speed_of_a_fall():
    """Falling with the motors off and no ground, the quadratic drag stops the acceleration at
    sqrt(m g / (1/2 rho C_D A))."""
    c = load_config()
    p = plant_row(replace(c.vehicle, ground_contact=False), c.actuators, c.noise, c.wind)
    x, work = np.zeros(12), np.zeros((5, 12))
    for _ in range(60_000):
        rk4_step(x, np.zeros(4), np.zeros(12), p, 1e-3, work)
    terminal = math.sqrt(c.vehicle.mass_kg * 9.81 / (0.5 * 1.225 * c.vehicle.drag_area_m2))
    assert x[VZ] == pytest.approx(terminal, rel=1e-4)


@pytest.mark.parametrize("estimator", ["none", "kalman"])
@pytest.mark.parametrize(("from_deg", "axis", "sign"), [(0.0, PITCH, -1.0), (90.0, ROLL, 1.0)])
def test_a_steady_wind_gives_the_drag_equilibrium_tilt(estimator, from_deg, axis, sign):
    """Hovering in an 8 m/s wind, the vehicle leans into it by atan(D / m g), D = 1/2 rho C_D A W^2, and
    comes back to its position (LQR: the x, y integrators, slowly: 1.4 cm off after 20 s; LQG: the
    force-disturbance estimate the law cancels).
    From the north the air moves south and the thrust must point north: pitch down (negative); from the
    east, roll right (positive)."""
    config = load_config(overrides={"noise": {"preset": "none"}, "controller": {"estimator": estimator},
                                    "wind": {"speed_m_s": 8.0, "from_deg": from_deg}})
    x0 = np.zeros(12)
    x0[Z] = -2.0
    run = sim.run(config, Hover(), 40.0, initial_state=x0)
    last = run.t_s >= 37.0
    drag_n = 0.5 * 1.225 * config.vehicle.drag_area_m2 * 8.0**2
    expected = sign * math.atan(drag_n / (config.vehicle.mass_kg * 9.81))
    assert np.mean(run.truth[last, axis]) == pytest.approx(expected, rel=0.02)
    offset = np.abs(run.truth[last][:, [X, Y, Z]] - np.array([0.0, 0.0, -2.0])).max()
    assert offset < 0.01


def test_dryden_turbulence_has_the_standards_intensities_and_spectra():
    """Moderate turbulence (W20 = 30 kt) met at 10 ft by a vehicle at rest in a 10 m/s wind from the north,
    8000 s of it: the sampled variance of each axis is sigma^2 within 10 % (its own scatter is 2.4 % on u,
    whose correlation time is 2.3 s), and Welch's PSD, averaged over eight log-spaced bands from 0.1 to
    10 Hz, is within 15 % of Dryden's in every band (the estimate's scatter: 3 % in the lowest band)."""
    w20, speed, dt = 15.4, 10.0, 0.004
    wind = WindParams(speed_m_s=speed, from_deg=0.0, turbulence_w20_m_s=w20)
    c = load_config()
    row = plant_row(c.vehicle, c.actuators, c.noise, wind)
    x = np.zeros(12)
    x[Z] = -3.048
    air = sample_air(row, 2_000_000, dt, x, seed=3)
    gusts = air - np.array(wind.steady_ned_m_s)
    gusts[:, 0] *= -1.0  # u is along the air's motion (south here), v to its right (west), w down
    gusts[:, 1] *= -1.0
    l_uv, l_w, s_uv, s_w = dryden_scales(3.048, w20)
    assert s_w == pytest.approx(0.1 * w20)
    assert l_w == pytest.approx(3.048)
    bands = np.geomspace(0.1, 10.0, 9)
    for k, (sigma, scale, longitudinal) in enumerate(((s_uv, l_uv, True), (s_uv, l_uv, False), (s_w, l_w, False))):
        series = gusts[:, k]
        assert np.var(series) == pytest.approx(sigma**2, rel=0.10), k
        f, pxx = welch(series, fs=1.0 / dt, nperseg=2**14)
        analytic = dryden_psd(f, sigma, scale, speed, longitudinal)
        for lo, hi in zip(bands[:-1], bands[1:], strict=True):
            inside = (f >= lo) & (f < hi)
            assert np.mean(pxx[inside]) / np.mean(analytic[inside]) == pytest.approx(1.0, abs=0.15), (k, lo)


def test_the_gust_rises_holds_and_falls_as_one_minus_cosine_in_the_loop():
    config = _still_config(gust_m_s=3.0, gust_from_deg=90.0, gust_start_s=1.0, gust_rise_s=0.5, gust_hold_s=1.0)
    run = sim.run(config, Hover(), 4.0)
    expected = np.array([gust_factor(t, 1.0, 0.5, 1.0) for t in run.t_s]) * -3.0  # from the east: moving west
    assert np.allclose(run.air_m_s[:, 1], expected, atol=1e-12)
    assert np.allclose(run.air_m_s[:, [0, 2]], 0.0)
    assert gust_factor(1.25, 1.0, 0.5, 1.0) == pytest.approx(0.5)
    assert gust_factor(2.0, 1.0, 0.5, 1.0) == 1.0
    assert gust_factor(3.1, 1.0, 0.5, 1.0) == 0.0


def test_a_batch_in_turbulence_equals_n_single_runs_and_leaves_the_sensor_noise_alone():
    """Each vehicle's turbulence comes from its own seed's air stream: vehicles with different winds in
    one batch fly what they fly alone; and turning the turbulence on leaves the sensor noise as it was."""
    config = load_config(overrides={"payload": {"attached": True}})
    winds = [WindParams(turbulence_w20_m_s=7.7), WindParams(speed_m_s=4.0, from_deg=45.0, turbulence_w20_m_s=15.4),
             WindParams(gust_m_s=2.0, gust_start_s=1.0)]
    seeds = [5, 6, 7]
    batch = sim.run_batch(config, FigureEight(), 3.0, vary=sim.Variations(seeds=seeds, winds=winds))
    for i, wind in enumerate(winds):
        single = sim.run(replace(config, wind=wind), FigureEight(), 3.0, seed=seeds[i])
        one = batch.vehicle(i)
        for name in ("truth", "estimate", "u_applied", "air_m_s", "rmse_m"):
            assert np.array_equal(getattr(one, name), getattr(single, name)), (i, name)
    still = sim.run(config, FigureEight(), 3.0, seed=seeds[0])
    assert not np.array_equal(still.truth, batch.truth[0])
    # The first tick flies from the same state: its estimate is the same measurement, noise and all.
    assert np.array_equal(still.estimate[0], batch.estimate[0, 0])
