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

from sitl.contract.layout import rotor_thrust_vectors
from sitl.contract.status_bits import SAT_ROTOR_SPEED, SAT_TILT_ANGLE, SAT_TILT_RATE
from sitl.jit import kernel
from sitl.model.dynamics import P_CT, P_THRUST_MAX, P_THRUST_MIN, P_TILT_MAX, P_TILT_RATE

_split = kernel(rotor_thrust_vectors)
"""The contract's split of u1..u4 into the two rotors' thrust vectors, compiled (one copy of the rule)."""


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
def _rotor_command(vertical, horizontal, tilt_prev, dt, p, cmd, k, force):
    """One rotor: speed and tilt for the thrust vector (vertical, horizontal), within the limits.

    Writes ``cmd[k]`` (speed), ``cmd[k + 2]`` (tilt) and the thrust vector it gives into ``force``;
    returns the saturation bits.
    """
    ct = p[P_CT]
    flags = 0
    thrust = np.sqrt(vertical * vertical + horizontal * horizontal)
    tilt = np.arctan2(horizontal, vertical) if thrust > 0.0 else tilt_prev
    tilt_max = p[P_TILT_MAX]
    clipped = False
    if tilt > tilt_max:
        tilt, clipped, flags = tilt_max, True, flags | SAT_TILT_ANGLE
    elif tilt < -tilt_max:
        tilt, clipped, flags = -tilt_max, True, flags | SAT_TILT_ANGLE
    rate = p[P_TILT_RATE]
    if rate > 0.0 and dt > 0.0:
        step = rate * dt
        if tilt > tilt_prev + step:
            tilt, clipped, flags = tilt_prev + step, True, flags | SAT_TILT_RATE
        elif tilt < tilt_prev - step:
            tilt, clipped, flags = tilt_prev - step, True, flags | SAT_TILT_RATE
    if clipped or thrust == 0.0:
        cos_tilt, sin_tilt = np.cos(tilt), np.sin(tilt)
        # Thrust along the clipped direction that best matches the requested vector.
        thrust = max(vertical * cos_tilt + horizontal * sin_tilt, 0.0)
    else:
        cos_tilt, sin_tilt = vertical / thrust, horizontal / thrust
    if thrust > p[P_THRUST_MAX]:
        thrust, flags = p[P_THRUST_MAX], flags | SAT_ROTOR_SPEED
    elif thrust < p[P_THRUST_MIN]:
        thrust, flags = p[P_THRUST_MIN], flags | SAT_ROTOR_SPEED
    cmd[k] = np.sqrt(thrust / ct)
    cmd[k + 2] = tilt
    force[0] = thrust * cos_tilt
    force[1] = thrust * sin_tilt
    return flags


@kernel
def allocate(u, tilt_prev, dt, p, cmd, u_applied):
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
    u_applied : (4,) array, out
        The u1..u4 those commands produce (eqs. 38-41).

    Returns
    -------
    int
        Saturation bit mask (``SAT_*``), 0 when nothing was clipped.
    """
    v_right, h_right, v_left, h_left = _split(u[0], u[1], u[2], u[3])
    # Attitude first: shift the collective so that the roll differential u2 survives saturation.
    f_max, f_min = p[P_THRUST_MAX], p[P_THRUST_MIN]
    top = np.sqrt(max(f_max * f_max - max(h_right * h_right, h_left * h_left), 0.0))
    flags = 0
    excess = max(v_right, v_left) - top
    if excess > 0.0:
        v_right -= excess
        v_left -= excess
        flags |= SAT_ROTOR_SPEED
    shortfall = f_min - min(v_right, v_left)
    if shortfall > 0.0:
        lift = min(shortfall, max(top - max(v_right, v_left), 0.0))
        v_right += lift
        v_left += lift
        flags |= SAT_ROTOR_SPEED
    right, left = u_applied[0:2], u_applied[2:4]
    flags |= _rotor_command(v_right, h_right, tilt_prev[0], dt, p, cmd, 0, right)
    flags |= _rotor_command(v_left, h_left, tilt_prev[1], dt, p, cmd, 1, left)
    vr, hr, vl, hl = right[0], right[1], left[0], left[1]
    u_applied[0], u_applied[1] = vr + vl, vr - vl
    u_applied[2], u_applied[3] = hr + hl, hr - hl
    return flags


def rotor_commands(u: np.ndarray, p: np.ndarray, tilt_prev: np.ndarray | None = None,
                   dt: float = 0.0) -> tuple[np.ndarray, np.ndarray, int]:
    """Rotor speeds, tilt angles and saturation mask for ``u``; NumPy-facing wrapper of :func:`allocate`.

    Returns ``(omega[2], tilt[2], flags)`` ordered (right, left).
    """
    cmd = np.empty(4)
    prev = np.zeros(2) if tilt_prev is None else np.asarray(tilt_prev, float)
    flags = allocate(np.asarray(u, float), prev, float(dt), np.asarray(p, float), cmd, np.empty(4))
    return cmd[:2].copy(), cmd[2:].copy(), int(flags)


def virtual_inputs(omega: np.ndarray, tilt: np.ndarray, ct: float) -> np.ndarray:
    """u1..u4 [N] from rotor speeds (right, left) and tilt angles (right, left) [rad]."""
    u = np.empty(4)
    mix(float(omega[0]), float(omega[1]), float(tilt[0]), float(tilt[1]), float(ct), u)
    return u
