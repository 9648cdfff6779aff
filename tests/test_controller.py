import control
import numpy as np
import pytest

from sitl.control.controller import PAPER_Q_SCALES, design, flat_map, paper_q
from sitl.control.estimator import N_DISTURBANCES, with_disturbances
from sitl.model.config import load_config
from sitl.model.dynamics import plant_row, state_derivative
from sitl.model.frames import PAPER_TO_NED
from sitl.model.linear import hover_jacobian, paper_matrices


def paper_config(**paper):
    estimator = paper.pop("estimator", "none")
    return load_config(overrides={"controller": {"mode": "paper", "estimator": estimator, "paper": paper}})


def sampled(A, B, dt):
    sysd = control.c2d(control.ss(A, B, np.eye(12), 0), dt)
    return sysd.A, sysd.B


def test_q_variants_are_the_papers_table():
    assert np.array_equal(paper_q(1), np.eye(12))
    for variant, scale in ((2, 0.1), (3, 10.0), (4, 300.0), (5, 700.0)):
        assert np.array_equal(paper_q(variant), scale * np.eye(12))
    assert PAPER_Q_SCALES[5] == 700.0


@pytest.mark.parametrize("variant", [1, 2, 3, 4, 5])
def test_paper_lqr_gain_is_python_controls_dlqr(variant):
    config = paper_config(q_variant=variant)
    lm = paper_matrices(config.vehicle)
    A_d, B_d = sampled(lm.A, lm.B, config.timing.control_dt_s)
    K, _, _ = control.dlqr(A_d, B_d, paper_q(variant), 0.001 * np.eye(4))
    assert np.allclose(design(config).K[:, :12], K @ PAPER_TO_NED)


def test_paper_continuous_gain_is_python_controls_lqr_and_is_reported_unstable():
    config = paper_config(discretisation="continuous")
    lm = paper_matrices(config.vehicle)
    K, _, _ = control.lqr(lm.A, lm.B, 700 * np.eye(12), 0.001 * np.eye(4))
    d = design(config)
    assert np.allclose(d.K[:, :12], K @ PAPER_TO_NED)
    assert not d.stable
    assert any("UNSTABLE" in note for note in d.notes)


def test_paper_lqg_uses_lqe_and_lqr_of_a_minus_lc():
    config = paper_config(estimator="kalman")
    lm = paper_matrices(config.vehicle)
    L, _, _ = control.lqe(lm.A, 0.01 * np.eye(12), lm.C, 0.01 * np.eye(12), 10 * np.eye(12))
    d = design(config)
    assert np.allclose(d.observer.L, L)
    A_d, B_d = sampled(lm.A - L @ lm.C, lm.B, config.timing.control_dt_s)
    K, _, _ = control.dlqr(A_d, B_d, 700 * np.eye(12), 0.001 * np.eye(4))
    assert np.allclose(d.K[:, :12], K @ PAPER_TO_NED)
    # The paper's filter is very slow: its poles sit between -0.013 and -0.22 rad/s.
    assert np.max(d.observer.poles.real) > -0.02 and np.min(d.observer.poles.real) > -0.3


def test_separation_lqg_uses_lqr_of_a():
    d = design(paper_config(estimator="kalman", lqg_gain="separation"))
    assert np.allclose(d.K, design(paper_config()).K)


@pytest.mark.parametrize("variant", [1, 2, 3, 4, 5])
@pytest.mark.parametrize(("estimator", "gain"), [("none", "paper"), ("kalman", "paper"), ("kalman", "separation")])
def test_paper_designs_are_stable_when_sampled(variant, estimator, gain):
    d = design(paper_config(q_variant=variant, estimator=estimator, lqg_gain=gain))
    assert d.stable, d.notes


@pytest.mark.parametrize("estimator", ["none", "kalman"])
def test_flight_designs_are_stable(estimator):
    config = load_config(overrides={"controller": {"estimator": estimator}})
    d = design(config)
    assert d.stable
    lm = hover_jacobian(plant_row(config.vehicle, config.actuators, config.noise))
    A_d, B_d = sampled(lm.A, lm.B, config.timing.control_dt_s)
    assert np.max(np.abs(np.linalg.eigvals(A_d - B_d @ d.K[:, :12]))) < 1.0


def test_flight_kalman_gain_is_python_controls_dlqe_on_the_model_with_its_disturbances():
    config = load_config()
    d = design(config)
    dt = config.timing.control_dt_s
    lm = hover_jacobian(plant_row(config.vehicle, config.actuators, config.noise))
    A_f, _ = with_disturbances(*sampled(lm.A, lm.B, dt), dt)
    assert A_f.shape == (12 + N_DISTURBANCES, 12 + N_DISTURBANCES)
    assert np.allclose(d.observer.F, A_f)
    C = np.eye(12, A_f.shape[0])
    assert d.observer.M.shape == (A_f.shape[0], 12)
    # The predictor-form gain python-control returns stabilises the error dynamics, disturbances included.
    assert np.max(np.abs(np.linalg.eigvals(A_f - d.observer.L @ C))) < 1.0


@pytest.mark.parametrize("accel", [(0.0, 0.0, 0.0), (3.0, -2.0, 1.0), (12.8, 0.0, 0.0), (0.0, 12.8, -2.0)])
@pytest.mark.parametrize("yaw", [0.0, 0.7])
def test_flat_map_inverts_the_model(default_config, accel, yaw):
    c = default_config
    p = plant_row(c.vehicle, c.actuators, c.noise)
    out = np.zeros(5)
    flat_map(*accel, 0.0, 0.0, 0.0, yaw, 0.0, 9.81, out)
    x = np.zeros(12)
    x[6], x[8], x[10] = out[1], out[2], yaw
    dx = state_derivative(x, np.array([0.725 * out[0], 0, 0, 0]), p)
    assert np.allclose(dx[[1, 3, 5]], accel, atol=1e-9)


def test_flat_map_rates_are_the_derivative_of_its_angles():
    def angles(t):
        a = (1.3 * np.pi**2 * np.cos(np.pi * t), -1.3 * np.pi**2 * np.sin(np.pi * t), 0.0)
        j = (-1.3 * np.pi**3 * np.sin(np.pi * t), -1.3 * np.pi**3 * np.cos(np.pi * t), 0.0)
        out = np.zeros(5)
        flat_map(*a, *j, 0.2, 0.0, 9.81, out)
        return out
    h = 1e-6
    for t in (0.1, 0.4, 1.3):
        numeric = (angles(t + h)[1:3] - angles(t - h)[1:3]) / (2 * h)
        assert np.allclose(angles(t)[3:5], numeric, rtol=1e-5, atol=1e-6)
