"""State estimators: the paper's continuous Kalman observer and the flight mode's Kalman filter.

Both correct with one compiled update, ``xh = xp + M (y - xp[:12])`` (C = I: the sensors measure the
full state), and differ in how they predict.

* Paper (eqs. 2w57, lqe): ``L = lqe(A, w, C, w, v)`` and the continuous observer
  ``xh_dot = (A - L C) xh + B u + L y``, sampled exactly (zero-order hold) at the control rate:
  ``M = 0`` and ``(F, [G_u, G_y]) = c2d(A - L C, [B, L])``, predicting ``xp' = F xh + G_u u + G_y y``
  (:func:`predict`). The control law uses the observer state.
* Flight: a Kalman filter whose model holds along the whole trajectory, not only in hover. The earlier
  filter predicted with the hover model; at the paper's circle (1.3 g of lateral acceleration, 53 deg of
  tilt) that model's accelerations are wrong, the filter lagged, and the LQG tracked worse than the LQR
  on raw measurements. Now:

  - it **predicts with the nonlinear model**: the plant's own equations and ground contact
    (:func:`sitl.model.dynamics.rk4_step`, one RK4 step per control period), the nominal vehicle's
    parameters at the mass the z integrator has learned, driven by the inputs the actuators actually
    gave (:func:`sitl.sim.tick.predict_with_model`). The model is right at any tilt, so the filter may
    trust it: measurement noise is averaged over many ticks instead of passed on;
  - it **estimates what the model does not know** as six random-walk disturbances beside the 12 states
    (:data:`N_DISTURBANCES`): accelerations along x, y, z and angular accelerations about the three
    axes. An unknown payload shows up in them (its weight in z until the mass is learned, its inertia as
    torque the nominal model over-predicts: 2.8-6.2 times the airframe's), as would wind or a centre of
    gravity off the axis. With them the estimate is unbiased where the model is not;
  - the gain is stationary: ``dlqe`` on the hover model with the disturbances appended
    (:func:`with_disturbances`), in current-estimate form ``M = P C^T (C P C^T + R_n)^-1``. Only the
    gain is designed at hover; the prediction is nonlinear, so a gain a little off optimal costs
    variance, not bias. It is cheap, as a batch of 10 000 vehicles needs: a sparse 18 x 12 gain and no
    covariance propagation per tick (an EKF would re-linearise and propagate its covariance every
    tick). Its linear ``F`` and ``G_u`` serve only the design's stability check at hover.

  The flight law (:func:`sitl.control.controller.control_law`) cancels the lateral force and the torque
  disturbances the filter estimates (certainty equivalence: a disturbance the input can match is
  best met by the input that undoes it). That makes x and y offset-free without integrators, so the
  LQG runs only the z integrator, which keeps learning the mass the model predicts with; the vertical
  force estimate is not cancelled, as it would hide the mass from that integrator. The LQR (no filter)
  is unchanged: measurement into the same law, all three integrators.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from sitl.contract.layout import N_INPUTS, N_STATES
from sitl.jit import kernel
from sitl.model.frames import paper_observer_to_ned
from sitl.model.linear import LinearModel

N_DISTURBANCES = 6
"""Disturbances the flight filter estimates beside the 12 states: accelerations along x, y, z (NED, m/s^2),
then angular accelerations about roll, pitch, yaw (rad/s^2). Disturbance k adds to the derivative of
state 2 k + 1 (a velocity or an angular rate)."""
N_FILTER = N_STATES + N_DISTURBANCES
"""Length of the estimator's state: the vehicle's 12, then the disturbances (unused by the paper's observer)."""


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
