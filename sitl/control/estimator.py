"""State estimators: the paper's continuous Kalman observer and the flight mode's discrete Kalman filter.

Both are run by one compiled update of the form::

    correct:  xh  = xp + M (y - xp)                 (C = I: the sensors measure the full state)
    predict:  xp' = F xh + G_u u + G_y y

* Paper (eqs. 2w57, lqe): ``L = lqe(A, w, C, w, v)`` and the continuous observer
  ``xh_dot = (A - L C) xh + B u + L y``, sampled exactly (zero-order hold) at the control rate:
  ``M = 0`` and ``(F, [G_u, G_y]) = c2d(A - L C, [B, L])``. The control law uses the observer state.
* Flight: a stationary discrete Kalman filter (``dlqe``) on the hover model sampled at the control rate,
  in current-estimate form: ``M = P C^T (C P C^T + R_n)^-1``, ``F = A_d``, ``G_u = B_d``, ``G_y = 0``.
  It runs in deviation coordinates about the reference (state minus reference state, input minus
  feed-forward), which keeps the hover model valid along aggressive trajectories.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from sitl.contract.layout import N_INPUTS, N_STATES
from sitl.jit import kernel
from sitl.model.frames import paper_observer_to_ned
from sitl.model.linear import LinearModel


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


def paper_observer(model: LinearModel, w: float, v: float, dt: float) -> ObserverDesign:
    """The paper's ``L = lqe(A, w I, C, w I, v I)`` observer on the printed model, sampled at ``dt``.

    ``model`` is in the paper's coordinates; the result acts on NED states.
    """
    n = model.A.shape[0]
    L, _, poles = control.lqe(model.A, w * np.eye(n), model.C, w * np.eye(n), v * np.eye(model.C.shape[0]))
    observer = control.ss(model.A - L @ model.C, np.hstack([model.B, L]), np.eye(n), 0)
    sampled = control.c2d(observer, dt, method="zoh")
    F, G_u, G_y = paper_observer_to_ned(sampled.A, sampled.B[:, :N_INPUTS], sampled.B[:, N_INPUTS:])
    return ObserverDesign(np.zeros((n, n)), F, G_u, G_y, np.asarray(poles), np.asarray(L))


def kalman_filter(A_d: np.ndarray, B_d: np.ndarray, process_cov: np.ndarray,
                  sensor_cov: np.ndarray) -> ObserverDesign:
    """Stationary discrete Kalman filter (python-control ``dlqe``) in current-estimate form.

    Parameters
    ----------
    A_d, B_d : arrays
        Sampled NED model.
    process_cov : (12, 12) array
        Covariance of the state increment per control period.
    sensor_cov : (12, 12) array
        Measurement noise covariance (full-state sensor).
    """
    n = A_d.shape[0]
    C = np.eye(n)
    L, P, poles = control.dlqe(A_d, np.eye(n), C, process_cov, sensor_cov)
    M = P @ C.T @ np.linalg.inv(C @ P @ C.T + sensor_cov)
    return ObserverDesign(M, A_d.copy(), B_d.copy(), np.zeros((n, n)), np.asarray(poles), np.asarray(L))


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


def discrete_process_covariance(accel_std: float, angular_accel_std: float, dt: float) -> np.ndarray:
    """Covariance of the state increment over ``dt`` for white accelerations held over ``dt``."""
    q = np.zeros(N_STATES)
    for pos, std in ((0, accel_std), (2, accel_std), (4, accel_std),
                     (6, angular_accel_std), (8, angular_accel_std), (10, angular_accel_std)):
        q[pos] = (0.5 * std * dt * dt) ** 2
        q[pos + 1] = (std * dt) ** 2
    return np.diag(q)
