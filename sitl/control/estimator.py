"""State estimators: the paper's continuous Kalman observer and the flight mode's Kalman filter.

Both correct with one compiled update, ``xh = xp + M (y - xp[:12])`` (C = I: the sensors measure the
full state), and differ in how they predict.

* Paper (eqs. 2w57, lqe): ``L = lqe(A, w, C, w, v)`` and the continuous observer
  ``xh_dot = (A - L C) xh + B u + L y``, sampled exactly (zero-order hold) at the control rate:
  ``M = 0`` and ``(F, [G_u, G_y]) = c2d(A - L C, [B, L])``, predicting ``xp' = F xh + G_u u + G_y y``
  (:func:`predict`). The control law uses the observer state.
* Flight: a Kalman filter whose model holds along the whole trajectory, not only in hover, and learns the
  vehicle it flies. Its design choices, each for a measured reason (the figures: ``docs/science/paper.md``):

  - it **predicts with the nonlinear model**: the plant's own equations and ground contact
    (:func:`sitl.model.dynamics.rk4_step`, one RK4 step per control period), the nominal vehicle's
    parameters at the mass and inertia it has learned, driven by the inputs the actuators actually gave
    (:func:`sitl.sim.tick.predict_with_model`). A filter predicting with the hover model has the wrong
    accelerations at the paper's circle (1.3 g lateral, 53 deg of tilt), lags, and made the LQG track worse
    than the LQR on raw measurements;
  - it **estimates what the model does not know** as six random-walk disturbances beside the 12 states
    (:data:`N_DISTURBANCES`): accelerations along x, y, z and angular accelerations about the three axes
    (wind, a centre of gravity off the axis, and a payload until it is learned). With them the estimate is
    unbiased where the model is not. Random walks, not Dryden's coloured spectra: the sweeps of
    ``sitl/tools/sweep_turbulence_*.toml`` show the LQG ahead of the LQR at every turbulence level with them,
    and a mean-reverting disturbance would leave a steady wind's force partly unestimated (no integrator
    would remove the offset), while a wind state to hold it is not observable through quadratic drag at hover;
  - it **learns the mass and inertia** (:func:`learn_model`): the part of the disturbances proportional to
    what the thrust and each torque give is fitted by recursive least squares as their effectiveness and
    moved into the model. A payload's weight and inertia (2.8-6.2 times the airframe's) scale with the
    inputs; as disturbances they rotate with the thrust and follow the torques around the circle, which a
    random walk only chases. Learned, they are predicted without lag, and the law can meet them;
  - the gain is stationary: ``dlqe`` on the hover model with the disturbances appended
    (:func:`with_disturbances`), in current-estimate form ``M = P C^T (C P C^T + R_n)^-1``. Only the gain
    is designed at hover; the prediction is nonlinear, so a gain a little off optimal costs variance, not
    bias. Measured along the circle (offline, payload, default noise) the estimate's error is within the
    hover design's steady-state standard deviation (position 1.9-2.3 mm against 2.0, attitude 1.0 against
    1.4 mrad): the sensors, not the linearisation, bound it, so no gain is re-linearised along the
    trajectory. It is cheap, as a batch of 10 000 vehicles needs: a sparse 18 x 12 gain and no covariance
    propagation per tick. Its linear ``F`` and ``G_u`` serve the design's stability check at hover and
    :func:`disturbance_lags`;
  - its noise levels (``model_*_std`` in ``[controller.flight]``) cover what the learned model still gets
    wrong; they were chosen from a grid on the circle and figure-8 with the payload in still air and checked
    in Dryden turbulence and a steady wind, never against the paper's figures.

  The flight law (:func:`sitl.control.controller.control_law`) cancels every force and torque the filter
  estimates and flies with the learned mass and inertia (certainty equivalence: a disturbance the input
  can match is best met by the input that undoes it). That makes every axis offset-free without
  integrators, so the LQG runs none. The LQR (no filter) flies the same law on the measurements, with
  the nominal mass and inertia and its three position integrators.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from sitl.contract.layout import N_INPUTS, N_STATES
from sitl.jit import kernel
from sitl.model.dynamics import P_INV_MASS, P_ROLL_GAIN
from sitl.model.frames import paper_observer_to_ned
from sitl.model.linear import LinearModel

N_DISTURBANCES = 6
"""Disturbances the flight filter estimates beside the 12 states: accelerations along x, y, z (NED, m/s^2),
then angular accelerations about roll, pitch, yaw (rad/s^2). Disturbance k adds to the derivative of
state 2 k + 1 (a velocity or an angular rate)."""
E_THRUST = N_STATES + N_DISTURBANCES
"""Index in the flight filter's state of the thrust's learned effectiveness, as its deviation from the nominal
model's: ``m_nom / m - 1`` (0: the nominal mass; a payload of a quarter of it: -0.2)."""
E_TORQUE = E_THRUST + 1
"""The three torques' learned effectiveness (roll, pitch, yaw), as deviations: ``I_nom / I - 1`` per axis."""
E_ENERGY = E_TORQUE + 3
"""The four least-squares fits' discounted regressor energy (thrust, then roll, pitch, yaw)."""
N_LEARNED = 4
E_REGRESSOR = E_ENERGY + N_LEARNED
"""The fits' regressors as the disturbance estimates see them (:func:`learn_model`): the thrust's acceleration
vector (x, y, z), then the three torques' angular accelerations, each passed through its disturbance's lag."""
N_FILTER = E_REGRESSOR + N_DISTURBANCES
"""Length of the estimator's state: the vehicle's 12, the disturbances, then what the model learns (unused by
the paper's observer and the LQR): the effectiveness of thrust and torques, their fits' energy and regressors."""

LEARN_HORIZON_S = (2.0, 1.0)
"""Memory of the effectiveness fits [s]: thrust (the mass), then torques (the inertia). Long against the
filter's own disturbance time constants (tenths of a second), so that the fits take only what persists; short
against a flight, so that a payload picked up or dropped is learned within a few seconds."""
LEARN_FLOOR = (1.0, 5.0)
"""Excitation below which a fit learns slowly [m/s^2, rad/s^2]: its regressor's energy is floored at this
acceleration held over its horizon, so that hovering (no torque asked for) cannot turn sensor noise into
inertia."""
EFFECTIVENESS_RANGE = (-0.9, 3.0)
"""Bounds of a learned deviation: the model's effectiveness stays within 0.1..4 times the nominal one."""


@dataclass(frozen=True)
class ObserverDesign:
    """Gains of the generic observer update, acting on NED states."""

    M: np.ndarray
    F: np.ndarray
    G_u: np.ndarray
    G_y: np.ndarray
    poles: np.ndarray
    """Continuous observer poles [rad/s] (paper) or discrete ones (flight)."""
    L: np.ndarray
    """The Kalman gain as python-control returns it (continuous ``lqe`` or predictor-form ``dlqe``)."""
    state_std: np.ndarray
    """(12,) standard deviation of the estimate's error the design expects in steady state, NED state order
    (the square root of the error covariance's diagonal: the paper observer's ``lqe`` covariance, the flight
    filter's after its correction): what ESTIMATOR_STATUS reports as the position accuracy."""


def paper_observer(model: LinearModel, w: float, v: float, dt: float) -> ObserverDesign:
    """The paper's ``L = lqe(A, w I, C, w I, v I)`` observer on the printed model, sampled at ``dt``.

    ``model`` is in the paper's coordinates; the result acts on NED states.
    """
    n = model.A.shape[0]
    L, P, poles = control.lqe(model.A, w * np.eye(n), model.C, w * np.eye(n), v * np.eye(model.C.shape[0]))
    observer = control.ss(model.A - L @ model.C, np.hstack([model.B, L]), np.eye(n), 0)
    sampled = control.c2d(observer, dt, method="zoh")
    F, G_u, G_y = paper_observer_to_ned(sampled.A, sampled.B[:, :N_INPUTS], sampled.B[:, N_INPUTS:])
    std = np.sqrt(np.abs(np.diag(P)))  # the z-up flip changes signs of covariances, not variances
    return ObserverDesign(np.zeros((n, n)), F, G_u, G_y, np.asarray(poles), np.asarray(L), std)


def kalman_filter(A_d: np.ndarray, B_d: np.ndarray, process_cov: np.ndarray,
                  sensor_cov: np.ndarray) -> ObserverDesign:
    """Stationary discrete Kalman filter (python-control ``dlqe``) in current-estimate form.

    Parameters
    ----------
    A_d, B_d : arrays
        Sampled NED model of the filter's states: the 12 of the vehicle, then any disturbance states
        (:func:`with_disturbances`).
    process_cov : array
        Covariance of the filter state's increment per control period.
    sensor_cov : (12, 12) array
        Measurement noise covariance (full-state sensor: the filter's first 12 states are measured).
    """
    n = A_d.shape[0]
    C = np.eye(N_STATES, n)
    L, P, poles = control.dlqe(A_d, np.eye(n), C, process_cov, sensor_cov)
    M = P @ C.T @ np.linalg.inv(C @ P @ C.T + sensor_cov)
    corrected = (np.eye(n) - M @ C) @ P
    std = np.sqrt(np.abs(np.diag(corrected)[:N_STATES]))
    return ObserverDesign(M, A_d.copy(), B_d.copy(), np.zeros((n, N_STATES)), np.asarray(poles), np.asarray(L), std)


def with_disturbances(A_d: np.ndarray, B_d: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The sampled model with the :data:`N_DISTURBANCES` disturbances (random walks) appended.

    Disturbance k adds to the derivative of state 2 k + 1, as a force or torque the model does not know
    would: a payload's weight or inertia, a mis-learned mass, the servos' tilt force, drag. Held over a
    period it moves that state by ``dt d`` and the one before it (a position or an angle) by
    ``dt^2 / 2 d``.
    """
    n = N_STATES + N_DISTURBANCES
    A = np.eye(n)
    A[:N_STATES, :N_STATES] = A_d
    for k in range(N_DISTURBANCES):
        A[2 * k, N_STATES + k] = 0.5 * dt * dt
        A[2 * k + 1, N_STATES + k] = dt
    B = np.vstack([B_d, np.zeros((N_DISTURBANCES, B_d.shape[1]))])
    return A, B


def sparse_update(design: ObserverDesign | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The observer's nonzero gains for the loop: ``(index (nnz, 2), value (nnz,), ends (4,))``.

    Entries of M, F, G_u and G_y follow each other in that order; ``ends[j]`` is one past the last entry
    of matrix j. The matrices are sparse (the model decouples into four loops), so the loop multiplies
    only their nonzero entries; none is dropped.
    """
    index, value, ends = [], [], []
    if design is not None:
        for matrix in (design.M, design.F, design.G_u, design.G_y):
            rows, cols = np.nonzero(matrix)
            index.extend(zip(rows, cols, strict=True))
            value.extend(matrix[rows, cols])
            ends.append(len(value))
    else:
        ends = [0, 0, 0, 0]
    return (np.array(index, dtype=np.int64).reshape(-1, 2), np.array(value, dtype=float),
            np.array(ends, dtype=np.int64))


@kernel
def correct(index, value, ends, xp, y, xh):
    """``xh = xp + M (y - xp)``."""
    for i in range(xp.shape[0]):
        xh[i] = xp[i]
    for k in range(ends[0]):
        xh[index[k, 0]] += value[k] * (y[index[k, 1]] - xp[index[k, 1]])


@kernel
def predict(index, value, ends, xh, u, y, xp):
    """``xp = F xh + G_u u + G_y y``."""
    for i in range(xp.shape[0]):
        xp[i] = 0.0
    for k in range(ends[0], ends[1]):
        xp[index[k, 0]] += value[k] * xh[index[k, 1]]
    for k in range(ends[1], ends[2]):
        xp[index[k, 0]] += value[k] * u[index[k, 1]]
    for k in range(ends[2], ends[3]):
        xp[index[k, 0]] += value[k] * y[index[k, 1]]


def discrete_process_covariance(accel_std: float, angular_accel_std: float, dt: float,
                                disturbance_rate_std: tuple[float, float] | None = None) -> np.ndarray:
    """Covariance of the state increment over ``dt`` for white accelerations held over ``dt``.

    With ``disturbance_rate_std`` (translational [m/s^3], angular [rad/s^3]), the :data:`N_DISTURBANCES`
    disturbance states follow, each a random walk whose rate of change has that standard deviation.
    """
    q = np.zeros(N_STATES)
    for pos, std in ((0, accel_std), (2, accel_std), (4, accel_std),
                     (6, angular_accel_std), (8, angular_accel_std), (10, angular_accel_std)):
        q[pos] = (0.5 * std * dt * dt) ** 2
        q[pos + 1] = (std * dt) ** 2
    if disturbance_rate_std is not None:
        linear, angular = disturbance_rate_std
        q = np.concatenate([q, np.repeat(np.square([linear * dt, angular * dt]), N_DISTURBANCES // 2)])
    return np.diag(q)


@kernel
def learn_model(xf, u, model, dt, lag_s):
    """Move the persistent part of the flight filter's disturbance estimates into its model (in place on ``xf``).

    The filter's six disturbances explain what the model got wrong, driven by the inputs ``u`` the actuators
    gave. Part of that error is proportional to those inputs: a payload's mass scales every acceleration the
    thrust gives, its inertia every angular acceleration a torque gives. Such an error rotates with the thrust
    around the circle and follows the torques at the trajectory's frequency, which a random-walk disturbance
    only chases, late. So each is fitted by recursive least squares (forgetting over
    :data:`LEARN_HORIZON_S`) as an effectiveness, ``a = (1 + e) a_nominal(u)``: the disturbance estimate
    regressed on what the nominal model's inputs give. The estimate follows a model error with its own lag
    (``lag_s``, one time constant per disturbance, :func:`disturbance_lags`), so the regressor is passed
    through the same first-order lag first: fitted against the input of now, a sinusoidal error's estimate
    would be taken as partly out of phase, and the fit would swing around the circle instead of settling.
    What is learned leaves the disturbance (the lagged regressor times the step: the disturbance estimate of
    the error that remains), and the model predicts with it from the next period on.

    Thrust: the regressor is the acceleration vector the thrust (u1 and the tilt force u3) gives at the
    estimated attitude with the nominal mass; at hover it points up, so a steady vertical disturbance is
    taken for mass, as an altitude integrator would take it. Torques: the angular acceleration each of u2,
    u3, u4 gives through the nominal inertia; with no torque asked for (hover) nothing is learned. ``model``
    is the nominal plant row; ``xf`` the corrected filter state (:data:`N_FILTER`).
    """
    for i in range(E_THRUST):
        if not np.isfinite(xf[i]):  # a broken estimate teaches nothing (the vehicle restarts its filter on it)
            return
    keep = (1.0 - dt / LEARN_HORIZON_S[0], 1.0 - dt / LEARN_HORIZON_S[1])
    sphi, cphi = np.sin(xf[6]), np.cos(xf[6])
    sth, cth = np.sin(xf[8]), np.cos(xf[8])
    spsi, cpsi = np.sin(xf[10]), np.cos(xf[10])
    thrust, tilt = u[0] * model[P_INV_MASS], u[2] * model[P_INV_MASS]
    r, d = E_REGRESSOR, N_STATES
    _lag(xf, r, -(sphi * spsi + cphi * sth * cpsi) * thrust - cth * cpsi * tilt, dt, lag_s[0])
    _lag(xf, r + 1, -(-sphi * cpsi + cphi * sth * spsi) * thrust + cth * spsi * tilt, dt, lag_s[1])
    _lag(xf, r + 2, -cphi * cth * thrust - sth * tilt, dt, lag_s[2])
    ax, ay, az = xf[r], xf[r + 1], xf[r + 2]
    energy = keep[0] * xf[E_ENERGY] + ax * ax + ay * ay + az * az
    xf[E_ENERGY] = energy
    floor = LEARN_FLOOR[0] ** 2 * LEARN_HORIZON_S[0] / dt
    step = (ax * xf[d] + ay * xf[d + 1] + az * xf[d + 2]) / max(energy, floor)
    step = _bounded_step(xf, E_THRUST, step)
    xf[d] -= step * ax
    xf[d + 1] -= step * ay
    xf[d + 2] -= step * az
    floor = LEARN_FLOOR[1] ** 2 * LEARN_HORIZON_S[1] / dt
    for j in range(3):
        _lag(xf, r + 3 + j, u[j + 1] * model[P_ROLL_GAIN + j], dt, lag_s[3 + j])
        a = xf[r + 3 + j]
        energy = keep[1] * xf[E_ENERGY + 1 + j] + a * a
        xf[E_ENERGY + 1 + j] = energy
        step = _bounded_step(xf, E_TORQUE + j, a * xf[d + 3 + j] / max(energy, floor))
        xf[d + 3 + j] -= step * a


@kernel
def _lag(xf, i, value, dt, tau):
    """``xf[i]`` follows ``value`` through a first-order lag of time constant ``tau`` [s] (0: none)."""
    if tau <= dt:
        xf[i] = value
    else:
        xf[i] += (value - xf[i]) * (1.0 - np.exp(-dt / tau))


def disturbance_lags(design: ObserverDesign, dt: float, settle_s: float = 5.0) -> np.ndarray:
    """(N_DISTURBANCES,) how fast the flight filter's disturbance estimates follow a model error [s].

    The linear filter (its ``F``, ``G_u`` and current-estimate gain ``M``) tracks a plant that its own model
    matches but for a unit step of one disturbance; the time its estimate takes to reach 1 - 1/e of the step is
    that disturbance's lag (:func:`learn_model` passes its regressor through the same).
    """
    n = design.F.shape[0]
    C = np.eye(N_STATES, n)
    # The error (plant minus estimate) after each correction follows e' = (I - M C) F e from (I - M C) e0; the
    # step's own disturbance stays 1 in the plant, so the estimate of it is 1 - e. In the eigenbasis of the
    # error's transition every tick of the settling time is evaluated at once.
    correct_ = np.eye(n) - design.M @ C
    values, vectors = np.linalg.eig(correct_ @ design.F)
    e0 = correct_[:, N_STATES:N_STATES + N_DISTURBANCES]
    coefficients = np.linalg.solve(vectors, e0)  # (n, 6)
    ticks = np.arange(round(settle_s / dt))
    powers = values[None, :] ** ticks[:, None]  # (T, n)
    rows = vectors[N_STATES:N_STATES + N_DISTURBANCES]  # (6, n): each disturbance's row
    error = np.real(np.einsum("tj,dj,jd->td", powers, rows, coefficients))  # (T, 6)
    followed = 1.0 - error >= 1.0 - np.exp(-1.0)
    return np.where(followed.any(axis=0), np.argmax(followed, axis=0) * dt, settle_s)


@kernel
def effectiveness(learned, i):
    """``1 +`` the learned deviation ``learned[i]`` (an index into the filter state, or into its part after the 12
    states): the factor the model and the law fly with. A deviation that is not finite (a filter state that blew
    up, before the vehicle restarts it) counts as none, so that no inverse of it reaches the loop."""
    e = learned[i]
    return 1.0 + e if np.isfinite(e) else 1.0


@kernel
def _bounded_step(xf, i, step):
    """Add ``step`` to the learned deviation ``xf[i]`` within :data:`EFFECTIVENESS_RANGE`; return what was added
    (nothing for a step that is not finite: an input that overflowed)."""
    if not np.isfinite(step):
        return 0.0
    new = min(EFFECTIVENESS_RANGE[1], max(EFFECTIVENESS_RANGE[0], xf[i] + step))
    step = new - xf[i]
    xf[i] = new
    return step
