"""Rotor speeds and tilt angles <-> the virtual inputs u1..u4 (paper eqs. 38-41), with limits.

With F = C_T Omega^2 per rotor::

    u1 = F_R cos(g_R) + F_L cos(g_L)      u2 = F_R cos(g_R) - F_L cos(g_L)
    u3 = F_R sin(g_R) + F_L sin(g_L)      u4 = F_R sin(g_R) - F_L sin(g_L)

so each rotor's thrust vector is ``((u1 +- u2) / 2, (u3 +- u4) / 2)`` in (vertical, horizontal) and the
inverse is exact: F = hypot, gamma = atan2. Saturation keeps attitude authority first: when a rotor
would exceed its thrust range, the collective (u1) is shifted so that the roll differential (u2)
survives; then each rotor is clipped (speed to [Omega_min, Omega_max], tilt to +-tilt_max and, when a
servo rate is set, to the reachable range). What was clipped is reported as a bit mask; never silent.
"""

from __future__ import annotations

import numpy as np

from .dynamics import P_CT, P_OMEGA_MAX, P_OMEGA_MIN, P_TILT_MAX, P_TILT_RATE
from .jit import kernel

SAT_ROTOR_SPEED = 4
SAT_TILT_ANGLE = 8
SAT_TILT_RATE = 16
SATURATED = SAT_ROTOR_SPEED | SAT_TILT_ANGLE | SAT_TILT_RATE


@kernel
def mix(omega_right, omega_left, tilt_right, tilt_left, ct, u_out):
    """Virtual inputs u1..u4 [N] from rotor speeds and tilt angles [rad] (eqs. 38-41)."""
    fr = ct * omega_right * omega_right
    fl = ct * omega_left * omega_left
    u_out[0] = fr * np.cos(tilt_right) + fl * np.cos(tilt_left)
    u_out[1] = fr * np.cos(tilt_right) - fl * np.cos(tilt_left)
    u_out[2] = fr * np.sin(tilt_right) + fl * np.sin(tilt_left)
    u_out[3] = fr * np.sin(tilt_right) - fl * np.sin(tilt_left)


@kernel
def _rotor_command(vertical, horizontal, tilt_prev, dt, p, cmd, k):
    ct = p[P_CT]
    flags = 0
    thrust = np.sqrt(vertical * vertical + horizontal * horizontal)
    tilt = np.arctan2(horizontal, vertical) if thrust > 0.0 else tilt_prev
    tilt_max = p[P_TILT_MAX]
    if tilt > tilt_max:
        tilt, flags = tilt_max, flags | SAT_TILT_ANGLE
    elif tilt < -tilt_max:
        tilt, flags = -tilt_max, flags | SAT_TILT_ANGLE
    rate = p[P_TILT_RATE]
    if rate > 0.0 and dt > 0.0:
        step = rate * dt
        if tilt > tilt_prev + step:
            tilt, flags = tilt_prev + step, flags | SAT_TILT_RATE
        elif tilt < tilt_prev - step:
            tilt, flags = tilt_prev - step, flags | SAT_TILT_RATE
    # Thrust along the (possibly clipped) tilt direction that best matches the requested vector.
    thrust = vertical * np.cos(tilt) + horizontal * np.sin(tilt)
    omega = np.sqrt(thrust / ct) if thrust > 0.0 else 0.0
    if omega > p[P_OMEGA_MAX]:
        omega, flags = p[P_OMEGA_MAX], flags | SAT_ROTOR_SPEED
    elif omega < p[P_OMEGA_MIN]:
        omega, flags = p[P_OMEGA_MIN], flags | SAT_ROTOR_SPEED
    cmd[k] = omega
    cmd[k + 2] = tilt
    return flags


@kernel
def allocate(u, tilt_prev, dt, p, cmd):
    """Rotor commands for the virtual input ``u``, within the limits of plant row ``p``.

    Parameters
    ----------
    u : (4,) array
        Requested u1..u4 [N].
    tilt_prev : (2,) array
        Tilt angles [rad] (right, left) applied in the previous control period, for the servo rate limit.
    dt : float
        Control period [s].
    p : plant row
    cmd : (4,) array, out
        ``[omega_right, omega_left, tilt_right, tilt_left]``.

    Returns
    -------
    int
        Saturation bit mask (``SAT_*``), 0 when nothing was clipped.
    """
    v_right, v_left = 0.5 * (u[0] + u[1]), 0.5 * (u[0] - u[1])
    h_right, h_left = 0.5 * (u[2] + u[3]), 0.5 * (u[2] - u[3])
    # Attitude first: shift the collective so that the roll differential u2 survives saturation.
    f_max = p[P_CT] * p[P_OMEGA_MAX] ** 2
    f_min = p[P_CT] * p[P_OMEGA_MIN] ** 2
    top = min(np.sqrt(max(f_max * f_max - h_right * h_right, 0.0)), np.sqrt(max(f_max * f_max - h_left * h_left, 0.0)))
    flags = 0
    excess = max(v_right, v_left) - top
    if excess > 0.0:
        v_right -= excess
        v_left -= excess
        flags |= SAT_ROTOR_SPEED
    shortfall = f_min - min(v_right, v_left)
    if shortfall > 0.0:
        room = max(top - max(v_right, v_left), 0.0)
        lift = min(shortfall, room)
        v_right += lift
        v_left += lift
        flags |= SAT_ROTOR_SPEED
    flags |= _rotor_command(v_right, h_right, tilt_prev[0], dt, p, cmd, 0)
    flags |= _rotor_command(v_left, h_left, tilt_prev[1], dt, p, cmd, 1)
    return flags


def rotor_commands(u: np.ndarray, p: np.ndarray, tilt_prev: np.ndarray | None = None,
                   dt: float = 0.0) -> tuple[np.ndarray, np.ndarray, int]:
    """Rotor speeds, tilt angles and saturation mask for ``u``; NumPy-facing wrapper of :func:`allocate`.

    Returns ``(omega[2], tilt[2], flags)`` ordered (right, left).
    """
    cmd = np.empty(4)
    prev = np.zeros(2) if tilt_prev is None else np.asarray(tilt_prev, float)
    flags = allocate(np.asarray(u, float), prev, float(dt), np.asarray(p, float), cmd)
    return cmd[:2].copy(), cmd[2:].copy(), int(flags)


def virtual_inputs(omega: np.ndarray, tilt: np.ndarray, ct: float) -> np.ndarray:
    """u1..u4 [N] from rotor speeds (right, left) and tilt angles (right, left) [rad]."""
    u = np.empty(4)
    mix(float(omega[0]), float(omega[1]), float(tilt[0]), float(tilt[1]), float(ct), u)
    return u
