"""The paper's printed linear model, the Jacobian of our nonlinear model at hover, and their differences.

The printed model (paper eq. "bicopterlinear") is reproduced verbatim by :func:`paper_matrices`, in the
paper's coordinates (altitude states z-up, see :mod:`sitl.model.frames`). :func:`hover_jacobian`
differentiates :func:`sitl.model.dynamics.derivative` numerically at hover (u1 = m g, everything else zero),
in NED. :func:`compare_with_paper` names every entry where the two disagree once the paper's z-up
altitude states are mapped to NED.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from sitl.contract.layout import N_INPUTS, N_STATES, STATE_NAMES
from sitl.model.config import VehicleParams
from sitl.model.dynamics import state_derivative
from sitl.model.frames import PAPER_TO_NED


@dataclass(frozen=True)
class LinearModel:
    """Continuous-time state space ``x_dot = A x + B u``, ``y = C x + D u``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def ss(self) -> control.StateSpace:
        return control.ss(self.A, self.B, self.C, self.D)


def paper_matrices(vehicle: VehicleParams) -> LinearModel:
    """A, B, C, D exactly as printed in the paper (paper coordinates: z-up altitude deviation model)."""
    g, m = vehicle.gravity_m_s2, vehicle.mass_kg
    A = np.zeros((N_STATES, N_STATES))
    for i in range(0, N_STATES, 2):
        A[i, i + 1] = 1.0
    A[1, 8] = -g
    A[3, 6] = g
    B = np.zeros((N_STATES, N_INPUTS))
    B[5, 0] = 1.0 / m
    B[7, 1] = vehicle.arm_length_m / vehicle.ixx_kg_m2
    B[9, 2] = vehicle.rotor_height_m / vehicle.iyy_kg_m2
    B[11, 3] = vehicle.arm_length_m / vehicle.izz_kg_m2
    return LinearModel(A, B, np.eye(N_STATES), np.zeros((N_STATES, N_INPUTS)))


def paper_matrices_ned(vehicle: VehicleParams) -> LinearModel:
    """The printed model with its altitude states mapped to NED (B[5, 0] becomes -1/m)."""
    lm = paper_matrices(vehicle)
    S = PAPER_TO_NED
    return LinearModel(S @ lm.A @ S, S @ lm.B, lm.C, lm.D)


def hover_jacobian(plant_row: np.ndarray, step: float = 1e-6) -> LinearModel:
    """Central-difference Jacobian of the nonlinear model at hover, in NED.

    Parameters
    ----------
    plant_row : array
        Packed plant parameters (:func:`sitl.model.dynamics.plant_row`).
    step : float
        Finite-difference step. The model is a polynomial in u and trigonometric in x, so 1e-6 gives
        about ten correct digits.
    """
    m, g = plant_row[0], plant_row[1]
    x0 = np.zeros(N_STATES)
    u0 = np.array([m * g, 0.0, 0.0, 0.0])
    A = np.empty((N_STATES, N_STATES))
    B = np.empty((N_STATES, N_INPUTS))
    for j in range(N_STATES):
        dx = np.zeros(N_STATES)
        dx[j] = step
        A[:, j] = (state_derivative(x0 + dx, u0, plant_row) - state_derivative(x0 - dx, u0, plant_row)) / (2 * step)
    for j in range(N_INPUTS):
        du = np.zeros(N_INPUTS)
        du[j] = step
        B[:, j] = (state_derivative(x0, u0 + du, plant_row) - state_derivative(x0, u0 - du, plant_row)) / (2 * step)
    return LinearModel(A, B, np.eye(N_STATES), np.zeros((N_STATES, N_INPUTS)))


def ranks(model: LinearModel) -> tuple[int, int]:
    """Ranks of the controllability and observability matrices (python-control ``ctrb``/``obsv``)."""
    return (
        int(np.linalg.matrix_rank(control.ctrb(model.A, model.B))),
        int(np.linalg.matrix_rank(control.obsv(model.A, model.C))),
    )


@dataclass(frozen=True)
class Difference:
    matrix: str
    row: int
    col: int
    printed: float
    jacobian: float
    explanation: str


_EXPLANATIONS = {
    ("B", 1, 2): "the linearisation drops the direct -cos(theta) cos(psi) u3 / m force term of x_ddot",
}


def compare_with_paper(vehicle: VehicleParams, plant_row: np.ndarray, rtol: float = 1e-6) -> list[Difference]:
    """Every entry where the printed model (mapped to NED) and our hover Jacobian disagree.

    The sign of B[5, 0] agrees only after the mapping: printed, it is +1/m (z-up), while the paper's own
    text linearises z_ddot = g - u1/m (z-down). That difference is the frame, not the physics, and is
    reported by :func:`printed_b50_sign_note`; entries listed here remain different in either frame.
    """
    printed = paper_matrices_ned(vehicle)
    jac = hover_jacobian(plant_row)
    found = []
    for name in ("A", "B"):
        P, J = getattr(printed, name), getattr(jac, name)
        for r, c in zip(*np.nonzero(~np.isclose(P, J, rtol=rtol, atol=1e-9)), strict=True):
            why = _EXPLANATIONS.get((name, int(r), int(c)), "unexplained")
            found.append(Difference(name, int(r), int(c), float(P[r, c]), float(J[r, c]), why))
    return found


def printed_b50_sign_note(vehicle: VehicleParams) -> str:
    """Why the printed B[5, 0] = +1/m disagrees with the text's z equation."""
    m = vehicle.mass_kg
    return (
        f"printed B[5,0] = +1/m = {1 / m:+.4f} (z-up deviation model about u1 = m g); the text's "
        f"z_ddot = g - u1/m is z-down, whose Jacobian is -1/m = {-1 / m:+.4f}. Mapping the altitude states "
        f"to NED ({STATE_NAMES[4]}, {STATE_NAMES[5]} flipped) makes them agree."
    )


TEXT_TYPOS = (
    "linearised text: psi_dot = x11 should read x12 (the printed A has A[10, 11] = 1, which is right)",
    "eq. 3w44: the u3 terms of x_ddot and y_ddot have inconsistent signs (no effect at psi = 0)",
)
