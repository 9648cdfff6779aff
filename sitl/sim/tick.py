"""The closed-loop tick shared by the offline simulator, the batch runner, the SITL and the tests.

One call of :func:`closed_loop_step` is one control period::

    sensors -> reference -> estimator (correct) -> control law -> actuator limits
            -> integrators -> estimator (predict) -> battery (power, sag, thrust limit) -> air (wind)
            -> physics (RK4 substeps, drag, ground contact)

Every piece it calls lives in its own module (dynamics, actuators, sensors, estimator, controller);
this is the only place they are wired together. :func:`run_kernel` repeats it over a reference
trajectory for N vehicles in parallel (one thread per vehicle chunk, one noise stream per vehicle), so a
batch and N single runs give the same numbers bit for bit.

The kernels take a few named structures (NamedTuples, which numba passes as tuples of references: the
arrays in them are updated in place): :class:`Plant` (the physics of one vehicle),
:class:`~sitl.control.controller.Gains` (the controller), :class:`VehicleState` (what carries over from
tick to tick), :class:`Noise` (its random stream) and :class:`TickOutputs` (what a tick reports);
:func:`run_kernel` takes a :class:`Fleet` and adds :class:`Recording` and :class:`BatchTotals`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import prange

from sitl.contract.layout import N_INPUTS, N_STATES, YAW, Z
from sitl.contract.status_bits import FLAG_COMMAND_FAULT, FLAG_CRASHED, FLAG_LANDED, SATURATED
from sitl.control.controller import (
    CF_CANCEL,
    CF_ESTIMATOR,
    CF_ESTIMATOR_ENDS,
    CF_INTEGRAL,
    CF_LEARN,
    CF_LIMITS,
    CF_MODEL,
    SC_LAGS,
    Gains,
    control_law,
    integrate,
    law_mass,
    reference_state,
    wrap_angle,
)
from sitl.control.estimator import (
    E_TORQUE,
    N_DISTURBANCES,
    N_FILTER,
    correct,
    effectiveness,
    learn_model,
    predict,
)
from sitl.jit import kernel
from sitl.model.actuators import allocate
from sitl.model.battery import BATTERY_STATE_SIZE, battery_step
from sitl.model.dynamics import (
    P_AIR,
    P_G,
    P_INV_MASS,
    P_PROCESS_STD,
    P_ROLL_GAIN,
    P_SENSOR_STD,
    PLANT_ROW_SIZE,
    rk4_step,
)
from sitl.model.failures import (
    F_HELD,
    FAULT_STATE_SIZE,
    actuator_faults,
    imu_monitor,
    sensor_faults,
    sensor_monitor,
)
from sitl.model.sensors import fill_normal
from sitl.model.wind import AIR_STATE_SIZE, air_step

# Rows of the per-vehicle scratch buffer.
B_Y, B_NOISE, B_ERR, B_UFF, B_DIST, B_CMD, B_FLAT, B_MODEL_DIST, B_MISSING, B_RK4 = range(10)
RK4_ROWS = 5
BUFFER_ROWS = B_RK4 + RK4_ROWS


class Plant(NamedTuple):
    """The physics of one vehicle for one control period."""

    row: np.ndarray
    """Packed parameters, limits and noise levels (:func:`sitl.model.dynamics.plant_row`)."""
    substeps: int
    """RK4 steps per control period."""
    dt_s: float
    """Length of one RK4 step [s]."""


class Fleet(NamedTuple):
    """The physics of N vehicles for one control period: a :class:`Plant` per row of ``rows``."""

    rows: np.ndarray
    """(N, PLANT_ROW_SIZE) packed parameters of each vehicle."""
    substeps: int
    """RK4 steps per control period."""
    dt_s: float
    """Length of one RK4 step [s]."""


class VehicleState(NamedTuple):
    """What one vehicle carries from tick to tick (every array updated in place)."""

    x: np.ndarray
    """(12,) true state, NED."""
    xp: np.ndarray
    """(N_FILTER,) the estimator's prediction for the next tick: the 12 states, then the disturbances."""
    xh: np.ndarray
    """(N_FILTER,) scratch: the estimator's corrected state this tick."""
    zi: np.ndarray
    """(3,) position integrals."""
    tilt: np.ndarray
    """(2,) tilt angles applied last tick [rad] (the servos' rate limit starts from them)."""
    buf: np.ndarray
    """(BUFFER_ROWS, 12) scratch (:func:`new_buffer`)."""
    model: np.ndarray
    """(PLANT_ROW_SIZE,) scratch: the flight filter's model of the plant, at the mass learned this tick."""
    air: np.ndarray
    """(AIR_STATE_SIZE,) the air around the vehicle: its clock and turbulence (:mod:`sitl.model.wind`)."""
    battery: np.ndarray
    """(BATTERY_STATE_SIZE,) charge used, voltage, current, energy (:mod:`sitl.model.battery`)."""
    faults: np.ndarray
    """(FAULT_STATE_SIZE,) injected failures and the sensor monitor's judgement (:mod:`sitl.model.failures`)."""


class Noise(NamedTuple):
    """A vehicle's random streams."""

    states: np.ndarray
    """Generator states of every vehicle's sensors and process noise (:func:`sitl.model.sensors.rng_states`)."""
    index: int
    """This vehicle's row in them."""
    air: np.ndarray
    """Generator states of every vehicle's air (``rng_states(seeds, AIR_STREAM)``), same rows."""


class TickOutputs(NamedTuple):
    """What one tick reports (written in place)."""

    estimate: np.ndarray
    """(12,) the estimate the control law used."""
    reference: np.ndarray
    """(12,) the reference state."""
    u_commanded: np.ndarray
    """(4,) the control law's input [N]."""
    u_applied: np.ndarray
    """(4,) what the actuators gave [N]."""


class Recording(NamedTuple):
    """What :func:`run_kernel` records of every ``every``-th tick (``every`` 0: nothing)."""

    every: int
    x: np.ndarray
    """(N, R, 12) truth."""
    estimate: np.ndarray
    """(N, R, 12)"""
    reference: np.ndarray
    """(R, 12), of vehicle 0 (all fly the same reference)."""
    u_commanded: np.ndarray
    """(N, R, 4)"""
    u_applied: np.ndarray
    """(N, R, 4)"""
    flags: np.ndarray
    """(N, R) status bits."""
    air: np.ndarray
    """(N, R, 3) the air's velocity the tick flew through, NED [m/s]."""
    battery: np.ndarray
    """(N, R, BATTERY_STATE_SIZE) the battery after the tick (:mod:`sitl.model.battery`)."""


class BatchTotals(NamedTuple):
    """What :func:`run_kernel` sums and keeps per vehicle."""

    steady_from: int
    """First tick of the steady-state window."""
    window_from: int
    """First tick of the tracking window (a flight's plan, after its take-off and approach)."""
    sq_all: np.ndarray
    """(N, 3) sums of squared position errors (truth minus reference) over all ticks."""
    sq_steady: np.ndarray
    """(N, 3) the same from ``steady_from`` on."""
    sq_window: np.ndarray
    """(N, 3) the same from ``window_from`` on."""
    max_deviation: np.ndarray
    """(N,) largest position error (3D) from ``window_from`` on [m]."""
    final_x: np.ndarray
    """(N, 12)"""
    final_status: np.ndarray
    """(N,)"""
    saturated_ticks: np.ndarray
    """(N,)"""
    crash_tick: np.ndarray
    """(N,) first tick with the crash bit, -1 if none."""


def new_buffer() -> np.ndarray:
    """Scratch memory for one vehicle's :func:`closed_loop_step` calls."""
    return np.zeros((BUFFER_ROWS, N_STATES))


def new_state(x0: np.ndarray | None = None, battery: np.ndarray | None = None) -> VehicleState:
    """A vehicle at ``x0`` (default: at rest at the origin) with a fresh estimator and scratch, and ``battery``
    (:func:`sitl.model.battery.new_battery_state`; default: a state that has drawn nothing)."""
    x = np.zeros(N_STATES) if x0 is None else np.array(x0, dtype=float)
    bat = np.zeros(BATTERY_STATE_SIZE) if battery is None else np.array(battery, dtype=float)
    return VehicleState(x, np.zeros(N_FILTER), np.zeros(N_FILTER), np.zeros(3), np.zeros(2), new_buffer(),
                        np.zeros(PLANT_ROW_SIZE), np.zeros(AIR_STATE_SIZE), bat, np.zeros(FAULT_STATE_SIZE))


def new_outputs() -> TickOutputs:
    return TickOutputs(np.zeros(N_STATES), np.zeros(N_STATES), np.zeros(N_INPUTS), np.zeros(N_INPUTS))


@kernel
def closed_loop_step(plant, gains, ref, state, noise, status, out):
    """Advance one vehicle by one control period; return its new status flags.

    Parameters
    ----------
    plant : Plant
    gains : Gains (:meth:`sitl.control.controller.ControllerDesign.gains`)
    ref : (14,) flat reference at this tick (:data:`sitl.contract.layout.REF_SIZE` layout)
    state : VehicleState, advanced in place
    noise : Noise
    status : flags returned by the previous call (landed, crashed)
    out : TickOutputs, written

    Returns
    -------
    int
        Bit mask of :mod:`sitl.contract.status_bits`.
    """
    flags = autopilot_step(plant.row, gains, ref, state, noise, status, out)
    if flags & FLAG_CRASHED:
        return flags
    dist, work = state.buf[B_DIST], state.buf[B_RK4:]
    fill_normal(noise.states, noise.index, plant.row[P_PROCESS_STD:P_PROCESS_STD + N_STATES], dist)
    battery_step(plant.row, state.battery, out.u_applied, plant.dt_s * plant.substeps)
    air_step(plant.row, state.air, noise.air, noise.index, plant.dt_s * plant.substeps, state.x)
    contact = 0
    for _ in range(plant.substeps):
        contact = rk4_step(state.x, out.u_applied, dist, plant.row, plant.dt_s, work)
        if contact & FLAG_CRASHED:
            break
    imu_monitor(state.faults, state.x, state.buf[B_Y], plant.row[P_G], plant.dt_s * plant.substeps)
    return flags | contact


@kernel
def autopilot_step(p, gains, ref, state, noise, status, out):
    """The vehicle's side of one control period: sensors, estimator, control law, actuator limits.

    ``p`` is the plant row (the sensors' noise levels and the actuators' limits); the other arguments as
    :func:`closed_loop_step`. The true state is only read (by the sensors). Returns the status bits of
    the command (command fault, saturation), or ``status`` unchanged if crashed.
    """
    x, xp, xh, zi, tilt, buf = state.x, state.xp, state.xh, state.zi, state.tilt, state.buf
    xh_abs, xr, u_cmd, u_app = out.estimate, out.reference, out.u_commanded, out.u_applied
    cflags, cscal = gains.flags, gains.scalars
    y, noise_row, err = buf[B_Y], buf[B_NOISE], buf[B_ERR]
    ym = noise_row  # the noise row, once used, holds the measurement as the estimator compares it
    uff, cmd = buf[B_UFF], buf[B_CMD]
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

    std = p[P_SENSOR_STD:P_SENSOR_STD + N_STATES]
    fill_normal(noise.states, noise.index, std, noise_row)
    for i in range(N_STATES):
        y[i] = x[i] + noise_row[i]
    # Injected sensor failures change what is delivered; the monitor judges it (sitl.model.failures).
    faults, missing = state.faults, buf[B_MISSING]
    sensor_faults(faults, y, missing, noise.states, noise.index, dt)

    if cflags[CF_ESTIMATOR]:
        # The flight filter refuses what fails its gate; the paper's observer, as printed, has no gate.
        sensor_monitor(faults, y, xp, missing, std, dt, cflags[CF_MODEL] != 0)
        # The yaw innovation is wrapped, so that an estimate and a measurement a turn apart agree. A channel
        # with no data, or refused at the gate, corrects nothing: the prediction stands in for it.
        for i in range(N_STATES):
            ym[i] = y[i]
        ym[YAW] = xp[YAW] + wrap_angle(y[YAW] - xp[YAW])
        for i in range(N_STATES):
            if missing[i] != 0.0:
                ym[i] = xp[i]
        correct(gains.est_index, gains.est_value, cflags[CF_ESTIMATOR_ENDS:], xp, ym, xh)
        if cflags[CF_MODEL] and status & FLAG_LANDED:
            # On the ground the vehicle rests on its skids whatever force or torque acts: no disturbance can be
            # told, and a random walk left to the sensor noise would drift, and the law would cancel it.
            for i in range(N_STATES, N_STATES + N_DISTURBANCES):
                xh[i] = 0.0
        elif cflags[CF_LEARN]:  # u_app is still the input of the period just ended
            learn_model(xh, u_app, gains.model, dt, cscal[SC_LAGS:])
        for i in range(N_STATES):
            xh_abs[i] = xh[i]
    else:
        sensor_monitor(faults, y, faults[F_HELD:F_HELD + N_STATES], missing, std, dt, False)
        for i in range(N_STATES):
            xh_abs[i] = y[i]

    control_law(gains, ref, xr, uff, xh_abs, xh[N_STATES:], zi, err, flat, u_cmd)
    flags = 0
    for i in range(N_INPUTS):
        if not np.isfinite(u_cmd[i]):
            flags |= FLAG_COMMAND_FAULT
    if flags & FLAG_COMMAND_FAULT:
        for i in range(N_INPUTS):
            u_cmd[i] = 0.0
    flags |= allocate(u_cmd, tilt, dt, p, cmd, u_app)
    if not cflags[CF_LIMITS]:  # paper mode: saturation reported, u applied as commanded
        for i in range(N_INPUTS):
            u_app[i] = u_cmd[i]
    actuator_faults(faults, u_app, tilt, dt, cmd[2:4])  # a rotor off or degraded, a servo stuck or slow
    tilt[0], tilt[1] = cmd[2], cmd[3]

    mass = law_mass(gains, zi, xh[N_STATES:])
    if cflags[CF_INTEGRAL] and not (flags & SATURATED) and not (status & FLAG_LANDED):
        # Cancelling the estimated lateral forces makes x and y offset-free: only z integrates (the mass), and
        # nothing once the filter learns the mass.
        integrate(zi, err, cscal[3:], dt, 3 if cflags[CF_LEARN] else 2 if cflags[CF_CANCEL] else 0)

    if cflags[CF_ESTIMATOR]:
        if cflags[CF_MODEL]:
            predict_with_model(gains.model, mass, xh, u_app, dt, state.model, buf[B_MODEL_DIST], buf[B_RK4:], xp)
        else:
            predict(gains.est_index, gains.est_value, cflags[CF_ESTIMATOR_ENDS:], xh, u_app, ym, xp)
    return flags


@kernel
def predict_with_model(nominal, mass, xh, u, dt, model, dist, work, xp):
    """The flight filter's prediction: ``xp`` = ``xh`` carried one control period by the nonlinear model.

    The model is the plant's own equations and ground contact (:func:`sitl.model.dynamics.rk4_step`, one
    RK4 step of ``dt``) with the nominal parameters ``nominal`` (a plant row) at the learned ``mass``,
    driven by the inputs ``u`` the actuators gave and by the estimated disturbances (``xh[12:]``: forces
    and torques as accelerations and angular accelerations, held over the period: random walks).
    ``model`` (a plant row), ``dist`` (12,) and ``work`` are scratch.
    A step that would diverge leaves the states where they were.
    """
    for i in range(nominal.shape[0]):
        model[i] = nominal[i]
    model[P_INV_MASS] = 1.0 / mass
    for j in range(3):  # the inertia learned (zero deviations unless the filter learns the model)
        model[P_ROLL_GAIN + j] = nominal[P_ROLL_GAIN + j] * effectiveness(xh, E_TORQUE + j)
    for i in range(N_STATES):
        dist[i] = 0.0
    for k in range(N_DISTURBANCES):
        dist[2 * k + 1] = xh[N_STATES + k]
    for i in range(xh.shape[0]):
        xp[i] = xh[i]
    rk4_step(xp[:N_STATES], u, dist, model, dt, work)


@kernel(parallel=True)
def run_kernel(fleet, gains, refs, x0, battery0, rng, rng_air, record, totals):
    """Fly N vehicles (:class:`Fleet`) along ``refs`` (T, 14) from ``x0`` (N, 12) with batteries ``battery0``
    (N, BATTERY_STATE_SIZE).

    ``gains`` is shared, ``rng`` and ``rng_air`` hold one stream per vehicle; ``record`` (:class:`Recording`) receives
    every ``record.every``-th tick and ``totals`` (:class:`BatchTotals`) the sums and final values.
    """
    plants, substeps, dt_phys = fleet.rows, fleet.substeps, fleet.dt_s
    n_vehicles = plants.shape[0]
    n_ticks = refs.shape[0]
    # Taken out by attribute before the parallel loop. With numba 0.68, inside prange a write into an
    # array reached through a tuple argument lands in a copy, and so does one into an array taken out
    # by unpacking the whole tuple (``a, b = t``); ``t.a`` outside the loop is sound
    # (test_every_output_of_the_batch_kernel_is_written).
    every, steady_from, window_from = record.every, totals.steady_from, totals.window_from
    rec_x, rec_xh, rec_xr = record.x, record.estimate, record.reference
    rec_uc, rec_ua, rec_flags, rec_air = record.u_commanded, record.u_applied, record.flags, record.air
    rec_bat = record.battery
    sq_all, sq_steady, final_x = totals.sq_all, totals.sq_steady, totals.final_x
    sq_window, max_deviation = totals.sq_window, totals.max_deviation
    final_status, saturated_ticks, crash_tick = totals.final_status, totals.saturated_ticks, totals.crash_tick
    K, est_index, est_value, cflags, cscal = gains.K, gains.est_index, gains.est_value, gains.flags, gains.scalars
    model = gains.model
    for v in prange(n_vehicles):
        # Private copies of what every vehicle reads: views of shared arrays update their reference
        # counts atomically on every tick, and threads contending for them halve the throughput.
        plant = Plant(plants[v].copy(), substeps, dt_phys)
        my_refs = refs.copy()
        my_gains = Gains(K.copy(), est_index.copy(), est_value.copy(), cflags.copy(), cscal.copy(), model.copy())
        # The filter starts aligned on the vehicle, as the SITL's does at arming (filled before the tuple is
        # made: a write through the tuple inside prange would land in a copy).
        xp0, faults0 = np.zeros(N_FILTER), np.zeros(FAULT_STATE_SIZE)
        for i in range(N_STATES):
            xp0[i] = x0[v, i]
            faults0[F_HELD + i] = x0[v, i]
        state = VehicleState(x0[v].copy(), xp0, np.zeros(N_FILTER), np.zeros(3), np.zeros(2),
                             np.zeros((BUFFER_ROWS, N_STATES)), np.zeros(PLANT_ROW_SIZE), np.zeros(AIR_STATE_SIZE),
                             battery0[v].copy(), faults0)
        out = TickOutputs(np.zeros(N_STATES), np.zeros(N_STATES), np.zeros(N_INPUTS), np.zeros(N_INPUTS))
        # The vehicle's own generator states, in arrays of its own (written back after the flight): a
        # generator state is written at every draw, and eight vehicles' states share a cache line of the
        # batch's array, which the threads then pass back and forth (a batch took 1.2x as long).
        my_rng, my_rng_air = rng[v:v + 1].copy(), rng_air[v:v + 1].copy()
        noise = Noise(my_rng, 0, my_rng_air)
        x = state.x
        status = FLAG_LANDED if x[Z] >= 0.0 else 0
        crash_tick[v] = -1
        saturated_ticks[v] = 0
        max_deviation[v] = 0.0
        for k in range(n_ticks):
            ref = my_refs[k]
            deviation = 0.0
            for a in range(3):
                e = x[2 * a] - ref[a]
                sq_all[v, a] += e * e
                if k >= steady_from:
                    sq_steady[v, a] += e * e
                if k >= window_from:
                    sq_window[v, a] += e * e
                deviation += e * e
            if k >= window_from and deviation > max_deviation[v] * max_deviation[v]:
                max_deviation[v] = np.sqrt(deviation)
            if every > 0 and k % every == 0:
                rec_x[v, k // every] = x
            status = closed_loop_step(plant, my_gains, ref, state, noise, status, out)
            if status & SATURATED:
                saturated_ticks[v] += 1
            if status & FLAG_CRASHED and crash_tick[v] < 0:
                crash_tick[v] = k
            if every > 0 and k % every == 0:
                r = k // every
                rec_xh[v, r] = out.estimate
                rec_uc[v, r] = out.u_commanded
                rec_ua[v, r] = out.u_applied
                rec_flags[v, r] = status
                for a in range(3):
                    rec_air[v, r, a] = plant.row[P_AIR + a]
                for a in range(BATTERY_STATE_SIZE):
                    rec_bat[v, r, a] = state.battery[a]
                if v == 0:
                    rec_xr[r] = out.reference
        final_x[v] = x
        final_status[v] = status
        rng[v] = my_rng[0]
        rng_air[v] = my_rng_air[0]
