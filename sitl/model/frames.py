"""State layout and frame conventions: the one place that says them.

State order (the paper's eqs. 3w32-3w33)::

    x = [x, x_dot, y, y_dot, z, z_dot, phi, phi_dot, theta, theta_dot, psi, psi_dot]

Frame: **NED**, the frame of MAVLink's LOCAL_POSITION_NED. ``x`` north, ``y`` east, ``z`` down, in metres
from home (on the ground, ``z = 0``); ``phi, theta, psi`` are ZYX Euler angles (roll, pitch, yaw) of the
body frame FRD (forward, right, down). The paper's nonlinear model (eq. 3w44) is already written in this
frame: ``z_ddot = g - cos(phi) cos(theta) u1 / m`` is z-down, so the plant needs no conversion and
MAVLink messages carry its states directly.

Two things in the paper are z-up, and are converted here and nowhere else:

* Altitudes. The paper's "z = 2" is 2 m above the ground: ``z_ned = -altitude``
  (:func:`altitude_to_ned`), used by the trajectories.
* The printed linear model. Its ``B[5, 0] = +1/m`` and the absence of gravity in ``A`` make it a
  deviation model about ``u1 = m g`` in altitude coordinates (states 5 and 6 z-up). ``PAPER_TO_NED``
  flips those two states; the paper's gains are designed in the paper's coordinates and mapped with
  :func:`paper_gain_to_ned` / :func:`paper_observer_to_ned`.

Inputs ``u = [u1, u2, u3, u4]`` (eqs. 37-41) are newtons: u1 total vertical thrust (up, along -z body),
u2 roll differential, u3 total horizontal (tilt) force, u4 yaw differential.
"""

from __future__ import annotations

import numpy as np

from sitl.jit import kernel

PAPER_TO_NED = np.diag([1.0, 1, 1, 1, -1, -1, 1, 1, 1, 1, 1, 1])
"""State map between the paper's linear-model coordinates (z up) and NED; it is its own inverse."""


def paper_gain_to_ned(K_paper: np.ndarray) -> np.ndarray:
    """State-feedback gain designed on the paper's linear model, acting on an NED state."""
    return np.asarray(K_paper) @ PAPER_TO_NED


def paper_observer_to_ned(F: np.ndarray, G_u: np.ndarray, G_y: np.ndarray) -> tuple[np.ndarray, ...]:
    """Observer ``xh+ = F xh + G_u u + G_y y`` in paper coordinates, rewritten for NED states."""
    S = PAPER_TO_NED
    return S @ F @ S, S @ G_u, S @ G_y @ S


@kernel
def wrap_angle(a):
    """Angle in [-pi, pi) (compiled: the controller's yaw error, the filter's and the sensor monitor's yaw
    innovation)."""
    if -np.pi <= a < np.pi:
        return a
    return (a + np.pi) % (2.0 * np.pi) - np.pi
