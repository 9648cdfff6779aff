import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sitl.contract.layout import PITCH, ROLL, VX, VZ, YAW, Z
from sitl.contract.status_bits import FLAG_CRASHED, FLAG_LANDED
from sitl.model.dynamics import plant_row, rk4_step, state_derivative


@pytest.fixture
def p(default_config):
    c = default_config
    return plant_row(c.vehicle, c.actuators, c.noise)


def hover_input(p):
    return np.array([p[0] * p[1], 0.0, 0.0, 0.0])


def test_hover_is_an_equilibrium(p):
    x = np.zeros(12)
    x[Z] = -2.0
    assert np.allclose(state_derivative(x, hover_input(p), p), 0.0)


def test_without_thrust_it_falls_at_g_in_ned(p):
    dx = state_derivative(np.zeros(12), np.zeros(4), p)
    assert dx[VZ] == pytest.approx(9.81)


def test_pitch_up_accelerates_backwards_like_the_linear_model(p):
    x = np.zeros(12)
    x[PITCH] = 0.01
    dx = state_derivative(x, hover_input(p), p)
    assert dx[VX] == pytest.approx(-9.81 * np.sin(0.01), rel=1e-9)
    x = np.zeros(12)
    x[ROLL] = 0.01
    assert state_derivative(x, hover_input(p), p)[3] == pytest.approx(9.81 * np.sin(0.01), rel=1e-9)


def test_rotational_accelerations_match_eq_3w43(p):
    dx = state_derivative(np.zeros(12), np.array([0.0, 1e-3, 2e-3, 3e-3]), p)
    assert dx[7] == pytest.approx(0.225 / 0.116e-3 * 1e-3)
    assert dx[9] == pytest.approx(0.042 / 0.0408e-3 * 2e-3)
    assert dx[11] == pytest.approx(0.225 / 0.105e-3 * 3e-3)


def test_rk4_matches_a_tight_reference_solution(p):
    x0 = np.zeros(12)
    x0[Z] = -5.0
    x0[7] = 0.3
    u = np.array([8.0, 0.0, 1e-4, -2e-5])
    ref = solve_ivp(lambda t, x: state_derivative(x, u, p), (0, 1.0), x0, rtol=1e-12, atol=1e-12).y[:, -1]
    x = x0.copy()
    work = np.zeros((5, 12))
    for _ in range(1000):
        rk4_step(x, u, np.zeros(12), p, 1e-3, work)
    assert np.max(np.abs(x - ref)) < 1e-9


def test_never_falls_through_the_ground_and_reports_landed(p):
    x = np.zeros(12)
    work = np.zeros((5, 12))
    for _ in range(2000):
        flags = rk4_step(x, np.zeros(4), np.zeros(12), p, 1e-3, work)
        assert x[Z] <= 0.0
    assert flags & FLAG_LANDED and not flags & FLAG_CRASHED
    assert np.all(x == 0.0)


def test_without_a_ground_plane_the_vehicle_falls_through_z_0(default_config):
    """The paper's ode45 model has no ground: ``vehicle.ground_contact = false`` removes ours."""
    from dataclasses import replace

    c = default_config
    p = plant_row(replace(c.vehicle, ground_contact=False, drag_area_m2=0.0), c.actuators, c.noise)  # in vacuum
    x = np.zeros(12)
    work = np.zeros((5, 12))
    for _ in range(1000):
        flags = rk4_step(x, np.zeros(4), np.zeros(12), p, 1e-3, work)
        assert flags == 0  # never landed, never a crash
    assert x[Z] == pytest.approx(0.5 * 9.81, rel=1e-6) and x[VZ] == pytest.approx(9.81, rel=1e-6)


def test_thrust_above_weight_lifts_off(p):
    x = np.zeros(12)
    work = np.zeros((5, 12))
    flags = 0
    for _ in range(200):
        flags = rk4_step(x, np.array([9.0, 0, 0, 0]), np.zeros(12), p, 1e-3, work)
    assert x[Z] < 0.0 and flags == 0


def test_hard_touchdown_is_a_crash(p):
    x = np.zeros(12)
    x[Z], x[VZ] = -1.0, 6.0
    work = np.zeros((5, 12))
    flags = 0
    for _ in range(1000):
        flags |= rk4_step(x, np.zeros(4), np.zeros(12), p, 1e-3, work)
    assert flags & FLAG_CRASHED
    assert x[Z] == 0.0


def test_tilted_touchdown_is_a_crash(p):
    x = np.zeros(12)
    x[Z], x[VZ], x[ROLL] = -0.01, 0.5, 1.3
    work = np.zeros((5, 12))
    flags = 0
    for _ in range(10):
        flags |= rk4_step(x, np.zeros(4), np.zeros(12), p, 1e-2, work)
    assert flags & FLAG_CRASHED


def test_divergence_is_reported_and_the_state_stays_finite(p):
    x = np.zeros(12)
    x[Z] = -10.0
    work = np.zeros((5, 12))
    flags = rk4_step(x, np.array([1e300, 1e300, 1e300, 1e300]), np.zeros(12), p, 1e-3, work)
    assert flags & FLAG_CRASHED
    assert np.all(np.isfinite(x)) and x[Z] == -10.0


def test_yaw_is_free_while_landed(p):
    x = np.zeros(12)
    x[YAW] = 1.0
    work = np.zeros((5, 12))
    rk4_step(x, np.zeros(4), np.zeros(12), p, 1e-3, work)
    assert x[YAW] == 1.0
