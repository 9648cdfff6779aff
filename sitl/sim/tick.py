"""The closed-loop tick shared by the offline simulator, the batch runner, the SITL and the tests.

One call of :func:`closed_loop_step` is one control period::

    sensors -> reference -> estimator (correct) -> control law -> actuator limits
            -> integrators -> estimator (predict) -> physics (RK4 substeps, ground contact)

Every piece it calls lives in its own module (dynamics, actuators, sensors, estimator, controller);
this is the only place they are wired together. :func:`run_kernel` repeats it over a reference
trajectory for N vehicles in parallel (one thread per vehicle chunk, one noise stream per vehicle), so a
batch and N single runs give the same numbers bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import prange

from sitl.control.controller import (
    CF_DEVIATION,
    CF_ESTIMATOR,
    CF_ESTIMATOR_ENDS,
    CF_INTEGRAL,
    CF_LIMITS,
    R_ACC,
    control_law,
    integrate,
    reference_state,
    wrap_angle,
)
from sitl.control.estimator import correct, predict
from sitl.jit import kernel
from sitl.model.actuators import SATURATED, allocate
from sitl.model.dynamics import FLAG_CRASHED, FLAG_LANDED, P_PROCESS_STD, P_SENSOR_STD, rk4_step
from sitl.model.frames import N_INPUTS, N_STATES, YAW
from sitl.model.sensors import fill_normal

FLAG_COMMAND_FAULT = 32
"""The control law produced a non-finite command; zero thrust was applied instead."""

# Rows of the per-vehicle scratch buffer.
B_Y, B_NOISE, B_XH, B_ERR, B_UFF, B_DIST, B_CMD, B_DU, B_FLAT, B_PREV_XR, B_PREV_ACC, B_RK4 = range(12)
BUFFER_ROWS = B_RK4 + 5
HAS_PREVIOUS = 3
"""Column of the ``B_PREV_ACC`` row that says the previous reference is valid (0 after arming)."""
JUMP_THRESHOLDS = np.array([0.01, 0.1, 0.01, 0.1, 0.01, 0.1, 0.02, 0.5, 0.02, 0.5, 0.02, 0.5])
"""A reference moving by more than this beyond its own rates in one tick has jumped (NED units)."""


def new_buffer() -> np.ndarray:
    """Scratch memory for one vehicle's :func:`closed_loop_step` calls."""
    return np.zeros((BUFFER_ROWS, N_STATES))


@kernel
def closed_loop_step(p, K, est_index, est_value, cflags, cscal, ref, substeps, dt_phys,
                     x, xp, zi, tilt, rng, rng_index, status, buf, xh_abs, xr, u_cmd, u_app):
    """Advance one vehicle by one control period; return its new status flags.

    Parameters
    ----------
    p : plant row (:func:`sitl.model.dynamics.plant_row`)
    K, est_index, est_value, cflags, cscal : controller arrays (:meth:`ControllerDesign.loop_arrays`)
    ref : (14,) flat reference at this tick (:data:`sitl.contract.layout.REF_SIZE` layout)
    substeps, dt_phys : physics steps per control period and their length [s]
    x : (12,) true state, advanced in place
    xp, zi, tilt : estimator prediction (12,), position integrals (3,), applied tilt angles (2,); in place
    rng, rng_index : generator states and this vehicle's index in them
    status : flags returned by the previous call (landed, crashed)
    buf : scratch (:func:`new_buffer`)
    xh_abs, xr, u_cmd, u_app : outputs: estimate used by the control law, reference state, commanded
        and applied inputs

    Returns
    -------
    int
        Bit mask: ``FLAG_LANDED``, ``FLAG_CRASHED``, ``FLAG_COMMAND_FAULT``, ``SAT_*``.
    """
    flags = autopilot_step(p, K, est_index, est_value, cflags, cscal, ref, x, xp, zi, tilt, rng, rng_index,
                           status, buf, xh_abs, xr, u_cmd, u_app)
    if flags & FLAG_CRASHED:
        return flags
    dist, work = buf[B_DIST], buf[B_RK4:]
    fill_normal(rng, rng_index, p[P_PROCESS_STD:P_PROCESS_STD + N_STATES], dist)
    contact = 0
    for _ in range(substeps):
        contact = rk4_step(x, u_app, dist, p, dt_phys, work)
        if contact & FLAG_CRASHED:
            break
    return flags | contact


@kernel
def autopilot_step(p, K, est_index, est_value, cflags, cscal, ref, x, xp, zi, tilt, rng, rng_index, status,
                   buf, xh_abs, xr, u_cmd, u_app):
    """The vehicle's side of one control period: sensors, estimator, control law, actuator limits.

    Arguments as :func:`closed_loop_step`; the true state ``x`` is only read (by the sensors). Returns
    the status bits of the command (command fault, saturation) or ``status`` unchanged if crashed.
    """
    y, noise, xh, err = buf[B_Y], buf[B_NOISE], buf[B_XH], buf[B_ERR]
    uff, cmd, du = buf[B_UFF], buf[B_CMD], buf[B_DU, :N_INPUTS]
    flat = buf[B_FLAT, :5]
    m, g, dt = cscal[0], cscal[1], cscal[2]
    reference_state(ref, cflags, m, g, xr, uff, flat)
    if status & FLAG_CRASHED:
        for i in range(N_STATES):
            xh_abs[i] = x[i]
        for i in range(N_INPUTS):
            u_cmd[i] = 0.0
            u_app[i] = 0.0
        return status

    fill_normal(rng, rng_index, p[P_SENSOR_STD:P_SENSOR_STD + N_STATES], noise)
    for i in range(N_STATES):
        y[i] = x[i] + noise[i]

    deviation = cflags[CF_ESTIMATOR] and cflags[CF_DEVIATION]
    if deviation:
        for i in range(N_STATES):
            y[i] -= xr[i]
        y[YAW] = wrap_angle(y[YAW])
        if buf[B_PREV_ACC, HAS_PREVIOUS] > 0.0:
            shift_for_reference_jump(xp, xr, buf[B_PREV_XR], buf[B_PREV_ACC], cscal[2])
    if cflags[CF_ESTIMATOR]:
        correct(est_index, est_value, cflags[CF_ESTIMATOR_ENDS:], xp, y, xh)
        for i in range(N_STATES):
            xh_abs[i] = xh[i] + xr[i] if deviation else xh[i]
    else:
        for i in range(N_STATES):
            xh_abs[i] = y[i]

    control_law(K, cflags, m, g, cscal[3:], ref, xh_abs, xr, uff, zi, err, flat, u_cmd)
    flags = 0
    for i in range(N_INPUTS):
        if not np.isfinite(u_cmd[i]):
            flags |= FLAG_COMMAND_FAULT
    if flags & FLAG_COMMAND_FAULT:
        for i in range(N_INPUTS):
            u_cmd[i] = 0.0
    flags |= allocate(u_cmd, tilt, dt, p, cmd, u_app)
    tilt[0], tilt[1] = cmd[2], cmd[3]
    if not cflags[CF_LIMITS]:  # paper mode: saturation reported, u applied as commanded
        for i in range(N_INPUTS):
            u_app[i] = u_cmd[i]

    if cflags[CF_INTEGRAL] and not (flags & SATURATED) and not (status & FLAG_LANDED):
        integrate(zi, err, cscal[3:], dt)

    if cflags[CF_ESTIMATOR]:
        for i in range(N_INPUTS):
            du[i] = u_app[i] - uff[i] if deviation else u_app[i]
        predict(est_index, est_value, cflags[CF_ESTIMATOR_ENDS:], xh, du, y, xp)
        if deviation:
            for i in range(N_STATES):
                buf[B_PREV_XR, i] = xr[i]
            for axis in range(3):
                buf[B_PREV_ACC, axis] = ref[R_ACC + axis]
            buf[B_PREV_ACC, HAS_PREVIOUS] = 1.0
    return flags


@kernel
def shift_for_reference_jump(xp, xr, previous, previous_acc, dt):
    """Re-express the predicted deviation ``xp`` about a reference that jumped since the last tick.

    The filter predicts the deviation from a reference that moves on its own rates (and, for the
    positions, its acceleration). Where the new reference differs from that by more than
    :data:`JUMP_THRESHOLDS` (a new offboard setpoint, a mode change), the vehicle itself did not jump:
    the difference is taken out of the deviation, so that the absolute estimate stays where it was.
    """
    for axis in range(3):
        pos, vel = 2 * axis, 2 * axis + 1
        expected_pos = previous[pos] + dt * previous[vel] + 0.5 * dt * dt * previous_acc[axis]
        expected_vel = previous[vel] + dt * previous_acc[axis]
        for i, expected in ((pos, expected_pos), (vel, expected_vel)):
            jump = xr[i] - expected
            if abs(jump) > JUMP_THRESHOLDS[i]:
                xp[i] -= jump
        angle, rate = 6 + 2 * axis, 7 + 2 * axis
        jump = xr[angle] - (previous[angle] + dt * previous[rate])
        if angle == YAW:
            jump = wrap_angle(jump)
        if abs(jump) > JUMP_THRESHOLDS[angle]:
            xp[angle] -= jump
        jump = xr[rate] - previous[rate]
        if abs(jump) > JUMP_THRESHOLDS[rate]:
            xp[rate] -= jump


@kernel(parallel=True)
def run_kernel(plants, K, est_index, est_value, cflags, cscal, refs, substeps, dt_phys, x0, rng,
               record_every, steady_from, rec_x, rec_xh, rec_xr, rec_u_cmd, rec_u_app, rec_flags,
               sq_all, sq_steady, final_x, final_status, saturated_ticks, crash_tick):
    """Fly N vehicles along ``refs`` (T, 14); record every ``record_every``-th tick; sum squared errors.

    ``sq_all`` / ``sq_steady`` (N, 3) receive the sums of squared position errors (truth minus
    reference) over all ticks and over ticks >= ``steady_from``.
    """
    n_vehicles = plants.shape[0]
    n_ticks = refs.shape[0]
    for v in prange(n_vehicles):
        # Private copies of what every vehicle reads: views of shared arrays update their reference
        # counts atomically on every tick, and threads contending for them halve the throughput.
        p = plants[v].copy()
        my_refs = refs.copy()
        my_K, my_index, my_value = K.copy(), est_index.copy(), est_value.copy()
        my_flags, my_scal = cflags.copy(), cscal.copy()
        x = x0[v].copy()
        xp = np.zeros(N_STATES)
        zi = np.zeros(3)
        tilt = np.zeros(2)
        buf = np.zeros((BUFFER_ROWS, N_STATES))
        xh_abs = np.zeros(N_STATES)
        xr = np.zeros(N_STATES)
        u_cmd = np.zeros(N_INPUTS)
        u_app = np.zeros(N_INPUTS)
        status = FLAG_LANDED if x[4] >= 0.0 else 0
        crash_tick[v] = -1
        saturated_ticks[v] = 0
        for k in range(n_ticks):
            ref = my_refs[k]
            for a in range(3):
                e = x[2 * a] - ref[a]
                sq_all[v, a] += e * e
                if k >= steady_from:
                    sq_steady[v, a] += e * e
            if record_every > 0 and k % record_every == 0:
                r = k // record_every
                rec_x[v, r] = x
            status = closed_loop_step(p, my_K, my_index, my_value, my_flags, my_scal, ref, substeps, dt_phys,
                                      x, xp, zi, tilt, rng, v, status, buf, xh_abs, xr, u_cmd, u_app)
            if status & SATURATED:
                saturated_ticks[v] += 1
            if status & FLAG_CRASHED and crash_tick[v] < 0:
                crash_tick[v] = k
            if record_every > 0 and k % record_every == 0:
                r = k // record_every
                rec_xh[v, r] = xh_abs
                rec_u_cmd[v, r] = u_cmd
                rec_u_app[v, r] = u_app
                rec_flags[v, r] = status
                if v == 0:
                    rec_xr[r] = xr
        final_x[v] = x
        final_status[v] = status
