"""The layouts both sides agree on: the state vector, the inputs, the flat reference, and the frame.

State order (the paper's eqs. 3w32-3w33)::

    x = [x, x_dot, y, y_dot, z, z_dot, phi, phi_dot, theta, theta_dot, psi, psi_dot]

Frame: **NED** (see :mod:`sitl.model.frames` for the conventions and the paper's z-up parts). Inputs
``u = [u1, u2, u3, u4]`` are newtons. The flat reference (what a trajectory gives the control law and an
offboard setpoint is turned into) is position, velocity, acceleration and jerk (NED), yaw and yaw rate, then
the snap (NED), whose flat map is the angular acceleration (zero where a reference has none).

Pure Python: the ground station imports this without numpy or numba.
"""

from __future__ import annotations

N_STATES = 12
N_INPUTS = 4

X, VX, Y, VY, Z, VZ, ROLL, ROLL_RATE, PITCH, PITCH_RATE, YAW, YAW_RATE = range(N_STATES)
POSITION = (X, Y, Z)
VELOCITY = (VX, VY, VZ)
RATES = (ROLL_RATE, PITCH_RATE, YAW_RATE)

STATE_NAMES = (
    "x_m", "vx_m_s", "y_m", "vy_m_s", "z_m", "vz_m_s",
    "roll_rad", "roll_rate_rad_s", "pitch_rad", "pitch_rate_rad_s", "yaw_rad", "yaw_rate_rad_s",
)


# The flat reference: position, velocity, acceleration, jerk (NED, 3 each), yaw, yaw rate, snap (NED, 3).
R_POS, R_VEL, R_ACC, R_JERK, R_YAW, R_YAW_RATE, R_SNAP = 0, 3, 6, 9, 12, 13, 14
REF_SIZE = 17


def altitude_to_ned(altitude_m):
    """NED ``z`` of a point ``altitude_m`` above home (a float or a numpy array)."""
    return -1.0 * altitude_m


def rotor_thrust_vectors(u1, u2, u3, u4):
    """Each rotor's thrust vector from the virtual inputs (the inverse of eqs. 38-41).

    ``u1 = F_R cos g_R + F_L cos g_L``, ``u2 = F_R cos g_R - F_L cos g_L``, ``u3`` and ``u4`` the same with
    the sines: so the right rotor's (vertical, horizontal) thrust is ``((u1 + u2) / 2, (u3 + u4) / 2)`` and
    the left's ``((u1 - u2) / 2, (u3 - u4) / 2)`` [N]; its thrust is their hypot and its tilt their atan2.
    Returns ``(vertical_right, horizontal_right, vertical_left, horizontal_left)``. Plain arithmetic, so
    it takes floats or numpy arrays; the actuators' compiled allocation uses this same function.
    """
    return 0.5 * (u1 + u2), 0.5 * (u3 + u4), 0.5 * (u1 - u2), 0.5 * (u3 - u4)
