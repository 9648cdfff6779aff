"""LQR / LQG gain design (python-control) and the compiled control law, in two named modes.

``paper`` — the paper's design, faithfully, weaknesses included:
    printed A, B (paper coordinates, mapped to NED at the end); Q one of the five variants, R = r I;
    LQR ``K = lqr(A, B, Q, R)``; LQG with ``L = lqe(A, w, C, w, v)`` and either the paper's
    ``K = lqr(A - L C, B, Q, R)`` or the separation design ``K = lqr(A, B, Q, R)``; control law
    ``u = -K (x - x_ref)`` with no hover thrust unless ``gravity_feedforward``; inputs applied
    unconstrained as the paper applies them (saturation is still reported).
    Execution is discrete at the control rate. The continuous gains are stiff (R = 0.001 I puts the
    attitude poles at 1e4-1e6 rad/s) and diverge under a zero-order hold at any practical rate, so by
    default (``discretisation = "dlqr"``) the gains are redesigned with ``dlqr`` on the model sampled at
    the control rate, with the same Q and R. This keeps the slow, tracking-relevant closed-loop poles and
    makes the fast ones realisable. ``discretisation = "continuous"`` applies the continuous ``lqr`` gains
    under ZOH; the design then reports itself unstable and the run crashes, as it would.

``flight`` — the SITL's autopilot:
    ``dlqr`` on our own hover Jacobian sampled at the control rate, with Bryson-rule weights and three
    position-integral states; differentially flat feed-forward of thrust, attitude, attitude rates and
    angular accelerations (the torques) from the reference acceleration, jerk and snap, with the thrust
    pointed to make up for the force the feed-forward's tilt (u3) pushes; conditional integration
    (anti-windup) while saturated or landed; inputs limited to what the rotors and servos can do.
    LQR flies it on the measurements with the nominal mass and inertia; the z integrator scales the thrust
    feed-forward (it learns the mass, so payload and mass error are rejected along the whole trajectory,
    not only in hover). LQG puts the Kalman filter of :mod:`sitl.control.estimator` in front of the same
    law: it predicts with the nonlinear model, learns the mass and inertia and estimates the forces and
    torques the model does not know; the law flies with what it learned and cancels every estimated force
    and torque (``cancel_disturbances``, ``learn_model``), so the LQG runs no integrator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import control
import numpy as np

from sitl.contract.layout import (
    N_INPUTS,
    N_STATES,
    PITCH,
    POSITION,
    R_ACC,
    R_JERK,
    R_POS,
    R_SNAP,
    R_VEL,
    R_YAW,
    R_YAW_RATE,
    ROLL,
    YAW,
)
from sitl.control.estimator import (
    E_THRUST,
    E_TORQUE,
    N_DISTURBANCES,
    ObserverDesign,
    discrete_process_covariance,
    disturbance_lags,
    effectiveness,
    kalman_filter,
    paper_observer,
    sparse_update,
    with_disturbances,
)
from sitl.jit import kernel
from sitl.model.config import NoiseParams, SimConfig
from sitl.model.dynamics import (
    P_DRAG,
    P_INV_MASS,
    P_PITCH_GAIN,
    P_ROLL_GAIN,
    P_YAW_GAIN,
    PLANT_ROW_SIZE,
    plant_row,
)
from sitl.model.frames import paper_gain_to_ned, wrap_angle
from sitl.model.linear import hover_jacobian, paper_matrices, paper_matrices_ned

PAPER_Q_SCALES = {2: 0.1, 3: 10.0, 4: 300.0, 5: 700.0}
"""Paper's Table "Variation of weighting of the Q matrix": Q = q I. Variant 1 is Q = C^T C."""

N_INTEGRALS = 3
FF_STEP_S = 1e-3
"""Step of the flat law's numerical derivative of the reference's attitude rates (its angular acceleration) [s]:
short against the reference's time scales (its error is of the order of this step times the snap's rate of
change), long against float64's rounding of the rates."""
N_LIMITS = N_STATES + 3
N_GAIN_COLUMNS = N_STATES + N_INTEGRALS
SC_LAGS = 3 + N_LIMITS
"""Where the flight filter's disturbance lags start in :attr:`Gains.scalars`."""

# Control-law flags (int array).
CF_FLAT, CF_ESTIMATOR, CF_MODEL, CF_GRAVITY_FF, CF_REF_VELOCITY, CF_INTEGRAL, CF_LIMITS, CF_CANCEL, CF_LEARN = range(9)
N_FLAGS = 9
CF_ESTIMATOR_ENDS = N_FLAGS  # then 4 entries: see ControllerDesign.gains


def paper_q(variant: int, C: np.ndarray | None = None) -> np.ndarray:
    """Q of the paper's variant 1..5 (variant 1 is ``C^T C``; with the paper's C = I it is I)."""
    if variant == 1:
        C = np.eye(N_STATES) if C is None else C
        return C.T @ C
    if variant not in PAPER_Q_SCALES:
        raise ValueError(f"Q variant must be 1..5, got {variant}")
    return PAPER_Q_SCALES[variant] * np.eye(N_STATES)


class Gains(NamedTuple):
    """A controller design as the compiled loop reads it (:meth:`ControllerDesign.gains`)."""

    K: np.ndarray
    """(4, 15) state-feedback gain on [x - xr, position integrals]."""
    est_index: np.ndarray
    """The observer's matrices, sparse (:func:`sitl.control.estimator.sparse_update`): indices ..."""
    est_value: np.ndarray
    """... and values."""
    flags: np.ndarray
    """The control-law flags (``CF_*``), then where each observer matrix ends in ``est_index``."""
    scalars: np.ndarray
    """Nominal mass [kg], gravity [m/s^2], control period [s], then the law's limits (:data:`N_LIMITS`), then the
    flight filter's disturbance lags [s] (from :data:`SC_LAGS`)."""
    model: np.ndarray
    """The estimator's model of the plant (:func:`sitl.model.dynamics.plant_row` of the nominal vehicle), for
    the flight filter's prediction; zeros when the estimator predicts with its linear matrices."""


@dataclass(frozen=True)
class ControllerDesign:
    """Everything the compiled loop needs from a controller design, plus what to report about it."""

    mode: str
    estimator: str
    K: np.ndarray
    """(4, 15) gain on ``[x - x_ref, position integrals]`` (NED)."""
    observer: ObserverDesign | None
    flags: np.ndarray
    nominal_mass_kg: float
    gravity_m_s2: float
    dt_s: float
    spectral_radius: float
    """Largest closed-loop pole magnitude of the sampled linear loop (plant + estimator + integrators)."""
    notes: tuple[str, ...]
    limits: np.ndarray = field(default_factory=lambda: np.zeros(N_LIMITS))
    """Bounds of the control law: per-state error (0: none), tan(largest tilt), largest downward
    acceleration, and the speed error below which the integrators run (see :func:`integrate`)."""
    model_row: np.ndarray = field(default_factory=lambda: np.zeros(PLANT_ROW_SIZE))
    """The nominal plant row the flight filter predicts with (:attr:`Gains.model`)."""
    disturbance_lags_s: np.ndarray = field(default_factory=lambda: np.zeros(N_DISTURBANCES))
    """How fast the flight filter's disturbance estimates follow a model error
    (:func:`sitl.control.estimator.disturbance_lags`; zeros without that filter)."""

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def gains(self) -> Gains:
        """The design as the compiled loop reads it (:func:`sitl.sim.tick.closed_loop_step`)."""
        est_index, est_value, ends = sparse_update(self.observer)
        scalars = np.concatenate([[self.nominal_mass_kg, self.gravity_m_s2, self.dt_s], self.limits,
                                  self.disturbance_lags_s])
        flags = np.concatenate([self.flags, ends])
        return Gains(np.ascontiguousarray(self.K, dtype=float), est_index, est_value, flags, scalars,
                     np.ascontiguousarray(self.model_row, dtype=float))


def _sampled(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    sysd = control.c2d(control.ss(A, B, np.eye(A.shape[0]), 0), dt, method="zoh")
    return np.asarray(sysd.A), np.asarray(sysd.B)


def closed_loop_matrix(A_d: np.ndarray, B_d: np.ndarray, K: np.ndarray, observer: ObserverDesign | None,
                       integrated: tuple[int, ...], dt: float, cancel: np.ndarray | None = None) -> np.ndarray:
    """Transition matrix of sampled plant + estimator + controller, linearised at hover.

    States are ``x``, then the estimator's prediction ``xp`` (its 12 states and any disturbances) if
    there is an estimator, then the integrals of the ``integrated`` axes (0 = x, 1 = y, 2 = z), in the
    compiled loop's order: correct, control, predict, integrate. ``cancel`` (4, N_DISTURBANCES) is the
    input the law adds per unit of estimated disturbance (:func:`cancellation`).
    """
    n = N_STATES
    Kx, Ki = K[:, :n], K[:, n:][:, list(integrated)]
    # The filter's corrected state xf = Fx x + Fp xp; the law uses its first 12 entries: xh = Hx x + Hp xp.
    if observer is None:
        n_f = 0
        Fx, Fp = np.eye(n), np.zeros((n, 0))
    else:
        n_f = observer.F.shape[0]
        Fx, Fp = observer.M, np.eye(n_f) - observer.M @ np.eye(n, n_f)
    Hx, Hp = Fx[:n], Fp[:n]
    # u = Ux x + Up xp + Ui zi
    Ux, Up, Ui = -Kx @ Hx, -Kx @ Hp, -Ki
    if cancel is not None and n_f > n:
        Ux, Up = Ux + cancel @ Fx[n:], Up + cancel @ Fp[n:]
    rows = [np.hstack([A_d + B_d @ Ux, B_d @ Up, B_d @ Ui])]
    if observer is not None:
        o = observer
        rows.append(np.hstack([o.F @ Fx + o.G_u @ Ux + o.G_y, o.F @ Fp + o.G_u @ Up, o.G_u @ Ui]))
    if integrated:
        P = np.zeros((len(integrated), n))
        for row, axis in enumerate(integrated):
            P[row, 2 * axis] = 1.0
        rows.append(np.hstack([dt * P @ Hx, dt * P @ Hp, np.eye(len(integrated))]))
    return np.vstack(rows)


def cancellation(K: np.ndarray, model_row: np.ndarray, g: float, vertical: bool = False) -> np.ndarray:
    """(4, N_DISTURBANCES): the input :func:`control_law` adds per unit of each estimated disturbance, at hover.

    A lateral force disturbance d moves the law's acceleration set-point by -d, i.e. its attitude
    set-point by the tilt d / g, which the attitude gains turn into torque; an angular disturbance is
    met by the torque that undoes it through the nominal model; with ``vertical`` a vertical one by the
    thrust that undoes it (u1 = m (g - a_z)).
    """
    D = np.zeros((N_INPUTS, N_DISTURBANCES))
    if vertical:
        D[0, 2] = 1.0 / model_row[P_INV_MASS]
    D[2, 0] = K[2, PITCH] / g  # x: pitch set-point + d_x / g (NED: x_ddot = -g theta)
    D[1, 1] = -K[1, ROLL] / g  # y: roll set-point - d_y / g (y_ddot = g phi)
    D[1, 3] = -1.0 / model_row[P_ROLL_GAIN]
    D[2, 4] = -1.0 / model_row[P_PITCH_GAIN]
    D[3, 5] = -1.0 / model_row[P_YAW_GAIN]
    return D


def _flags(**on: bool) -> np.ndarray:
    f = np.zeros(N_FLAGS, dtype=np.int64)
    names = {"flat": CF_FLAT, "estimator": CF_ESTIMATOR, "model": CF_MODEL,
             "gravity_ff": CF_GRAVITY_FF, "ref_velocity": CF_REF_VELOCITY, "integral": CF_INTEGRAL,
             "limits": CF_LIMITS, "cancel": CF_CANCEL, "learn": CF_LEARN}
    for name, value in on.items():
        f[names[name]] = int(value)
    return f


def design_paper(config: SimConfig) -> ControllerDesign:
    """The paper's LQR or LQG (see module docstring), executed at the control rate."""
    s = config.controller.paper
    dt = config.timing.control_dt_s
    lm = paper_matrices(config.vehicle)
    Q = paper_q(s.q_variant, lm.C)
    R = s.r_weight * np.eye(N_INPUTS)
    lqg = config.controller.estimator == "kalman"
    observer = paper_observer(lm, s.observer_w, s.observer_v, dt) if lqg else None
    A_design = lm.A
    notes = [f"Q variant {s.q_variant}, R = {s.r_weight:g} I"]
    if lqg:
        notes.append(f"observer L = lqe(A, {s.observer_w:g} I, C, {s.observer_w:g} I, {s.observer_v:g} I), "
                     f"poles {np.min(np.abs(observer.poles.real)):.3g} .. {np.max(np.abs(observer.poles.real)):.3g} "
                     "rad/s (negative real parts)")
        if s.lqg_gain == "paper":
            A_design = lm.A - observer.L @ lm.C
            notes.append("K = lqr(A - L C, B, Q, R), as printed in the paper")
        else:
            notes.append("K = lqr(A, B, Q, R), separation principle")
    A_d, B_d = _sampled(A_design, lm.B, dt)
    if s.discretisation == "dlqr":
        K_paper, _, _ = control.dlqr(A_d, B_d, Q, R)
        notes.append(f"gains by dlqr at the control rate ({config.timing.control_hz:g} Hz): the continuous "
                     "design's fast poles cannot be realised by a sampled loop")
    else:
        K_paper, _, poles = control.lqr(A_design, lm.B, Q, R)
        notes.append(f"continuous lqr gains under a {config.timing.control_hz:g} Hz zero-order hold "
                     f"(fastest continuous pole {np.max(np.abs(poles)):.3g} rad/s)")
    notes.append("gravity fed forward (u1 += m g)" if s.gravity_feedforward
                 else "no hover thrust feed-forward (u = -K (x - x_ref))")
    notes.append(f"reference: {s.reference.replace('_', ' + ')}")
    K = np.zeros((N_INPUTS, N_GAIN_COLUMNS))
    K[:, :N_STATES] = paper_gain_to_ned(np.asarray(K_paper))
    # Stability of the loop as flown: the printed model's true sampled dynamics (NED).
    true_lm = paper_matrices_ned(config.vehicle)
    A_true, B_true = _sampled(true_lm.A, true_lm.B, dt)
    rho = float(np.max(np.abs(np.linalg.eigvals(closed_loop_matrix(A_true, B_true, K, observer, (), dt)))))
    if rho >= 1.0:
        notes.append(f"UNSTABLE as sampled: closed-loop spectral radius {rho:.3g}")
    flags = _flags(estimator=lqg, gravity_ff=s.gravity_feedforward,
                   ref_velocity=s.reference == "position_velocity")
    return ControllerDesign("paper", config.controller.estimator, K, observer, flags, config.vehicle.mass_kg,
                            config.vehicle.gravity_m_s2, dt, rho, tuple(notes))


def _flight_noise(noise: NoiseParams) -> np.ndarray:
    """Sensor covariance for the Kalman design, floored so that a noise-free run still has a filter."""
    floor = (1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-4, 1e-3, 1e-4, 1e-3, 1e-4, 1e-3)
    return np.diag(np.maximum(noise.sensor_std(), floor) ** 2)


def design_flight(config: SimConfig) -> ControllerDesign:
    """The flight controller (see module docstring), designed on the nominal vehicle without payload."""
    s = config.controller.flight
    dt = config.timing.control_dt_s
    # The airframe's drag is known (the filter predicts with it, in still air; the law overcomes it at the
    # reference velocity); the wind is not: its force is one of those the disturbance states estimate.
    # At hover the quadratic drag has no Jacobian, so the gains are those of the model without it.
    nominal = config.vehicle
    model_row = plant_row(nominal, config.actuators, config.noise)
    lm = hover_jacobian(model_row)
    A_d, B_d = _sampled(lm.A, lm.B, dt)
    n = N_STATES
    A_aug = np.zeros((n + N_INTEGRALS, n + N_INTEGRALS))
    A_aug[:n, :n] = A_d
    A_aug[n:, n:] = np.eye(N_INTEGRALS)
    A_aug[n, 0] = A_aug[n + 1, 2] = A_aug[n + 2, 4] = dt
    B_aug = np.vstack([B_d, np.zeros((N_INTEGRALS, N_INPUTS))])
    tolerances = [s.position_m, s.velocity_m_s] * 3 + [s.angle_rad, s.rate_rad_s] * 2 + [s.yaw_rad, s.yaw_rate_rad_s]
    tolerances += [s.horizontal_integral_m_s, s.horizontal_integral_m_s, s.vertical_integral_m_s]
    Q = np.diag(1.0 / np.square(tolerances))
    R = np.diag(1.0 / np.square([s.thrust_n, s.roll_n, s.pitch_n, s.yaw_n]))
    K, _, _ = control.dlqr(A_aug, B_aug, Q, R)
    lqg = config.controller.estimator == "kalman"
    observer = None
    notes = [f"dlqr at {config.timing.control_hz:g} Hz on the hover Jacobian with position integrators, "
             "flat feed-forward, thrust scaled by the z integrator, actuator limits applied"]
    if lqg:
        process = discrete_process_covariance(s.model_accel_std_m_s2, s.model_angular_accel_std_rad_s2, dt,
                                              (s.model_disturbance_rate_std_m_s3,
                                               s.model_angular_disturbance_rate_std_rad_s3))
        A_f, B_f = with_disturbances(A_d, B_d, dt)
        observer = kalman_filter(A_f, B_f, process, _flight_noise(config.noise))
        notes.append("Kalman filter: stationary gain (dlqe on the hover model, current-estimate form), "
                     "prediction by the nonlinear model with the learned mass and the applied inputs")
    cancel = lqg and s.cancel_disturbances
    learn = cancel and s.learn_model
    integrated = () if learn else (2,) if cancel else (0, 1, 2)
    if learn:
        notes.append("the filter learns the thrust's and torques' effectiveness (mass, inertia); the law cancels "
                     "every estimated force and torque and runs no integrator")
    rho = float(np.max(np.abs(np.linalg.eigvals(closed_loop_matrix(
        A_d, B_d, K, observer, integrated, dt,
        cancellation(K, model_row, nominal.gravity_m_s2, learn) if cancel else None)))))
    flags = _flags(flat=True, estimator=lqg, model=lqg, cancel=cancel, learn=learn, gravity_ff=True,
                   ref_velocity=True, integral=True, limits=True)
    limits = np.zeros(N_LIMITS)
    limits[list(POSITION)] = s.position_error_max_m
    limits[[1, 3, 5]] = s.velocity_error_max_m_s
    limits[N_STATES] = np.tan(s.tilt_max_rad)
    limits[N_STATES + 1] = s.descent_accel_max_m_s2
    limits[N_STATES + 2] = s.integral_gate_speed_m_s
    lags = disturbance_lags(observer, dt) if learn else np.zeros(N_DISTURBANCES)
    return ControllerDesign("flight", config.controller.estimator, np.asarray(K), observer, flags,
                            nominal.mass_kg, nominal.gravity_m_s2, dt, rho, tuple(notes), limits, model_row, lags)


def design(config: SimConfig) -> ControllerDesign:
    """Controller for ``config.controller.mode``."""
    if config.controller.mode == "paper":
        return design_paper(config)
    return design_flight(config)


# --------------------------------------------------------------------------- compiled control law
# The reference vector layout (R_POS ... REF_SIZE) lives in sitl.contract.layout.


@kernel
def flat_map(ax, ay, az, jx, jy, jz, psi, dpsi, g, out):
    """Thrust per unit mass, roll, pitch and their rates that produce acceleration ``a`` (NED) at yaw ``psi``.

    The thrust direction (body z, up to sign) is ``g e3 - a`` normalised; roll and pitch are the ZYX
    angles that point the body there, and the rates follow from the jerk ``j``. Writes
    ``out = [thrust / m, roll, pitch, roll_rate, pitch_rate]``; thrust is kept >= 0.1 g.
    """
    fx, fy, fz = -ax, -ay, g - az
    thrust = max(np.sqrt(fx * fx + fy * fy + fz * fz), 0.1 * g)
    zx, zy, zz = fx / thrust, fy / thrust, fz / thrust
    # d/dt of the unit thrust direction from the jerk (f_dot = -j).
    jx, jy, jz = -jx, -jy, -jz
    proj = zx * jx + zy * jy + zz * jz
    dzx, dzy, dzz = (jx - zx * proj) / thrust, (jy - zy * proj) / thrust, (jz - zz * proj) / thrust
    cp, sp = np.cos(psi), np.sin(psi)
    cx, cy, cz = cp * zx + sp * zy, -sp * zx + cp * zy, zz
    dcx = cp * dzx + sp * dzy + dpsi * cy
    dcy = -sp * dzx + cp * dzy - dpsi * cx
    cy = min(1.0, max(-1.0, cy))
    phi = np.arcsin(-cy)
    out[0] = thrust
    out[1] = phi
    out[2] = np.arctan2(cx, cz)
    out[3] = -dcy / max(np.cos(phi), 1e-6)
    out[4] = (cz * dcx - cx * dzz) / max(cx * cx + cz * cz, 1e-12)


@kernel
def reference_state(ref, flags, m, g, xr, uff, flat):
    """Reference state ``xr`` (12,) and feed-forward input ``uff`` (4,) for the flat outputs ``ref``.

    Flat mode maps the reference acceleration and jerk through :func:`flat_map` to thrust, roll,
    pitch and their rates. Otherwise the reference holds the positions (and velocities if asked),
    attitude zero, yaw as given, and u1 = m g or 0. ``flat`` (5,) is scratch.
    """
    for k in range(3):
        xr[2 * k] = ref[R_POS + k]
        xr[2 * k + 1] = ref[R_VEL + k] if flags[CF_REF_VELOCITY] else 0.0
    for k in range(6, 12):
        xr[k] = 0.0
    xr[YAW] = ref[R_YAW]
    xr[YAW + 1] = ref[R_YAW_RATE]
    uff[1] = 0.0
    uff[2] = 0.0
    uff[3] = 0.0
    if not flags[CF_FLAT]:
        uff[0] = m * g if flags[CF_GRAVITY_FF] else 0.0
        return
    flat_map(ref[R_ACC], ref[R_ACC + 1], ref[R_ACC + 2], ref[R_JERK], ref[R_JERK + 1], ref[R_JERK + 2],
             ref[R_YAW], ref[R_YAW_RATE], g, flat)
    xr[ROLL], xr[PITCH], xr[ROLL + 1], xr[PITCH + 1] = flat[1], flat[2], flat[3], flat[4]
    uff[0] = m * flat[0]


@kernel
def _row_sum(K, r, err, zi, first, last, with_integrals):
    acc = 0.0
    for c in range(first, last):
        acc += K[r, c] * err[c]
    if with_integrals:
        for c in range(N_INTEGRALS):
            acc += K[r, N_STATES + c] * zi[c]
    return acc


@kernel
def control_law(gains, ref, xr, uff, xh, dh, zi, err, flat, u):
    """The control input for estimate ``xh`` and reference ``xr`` / ``uff``; writes ``u`` (4,).

    ``gains`` (:class:`Gains`) gives the gain ``K``, the flags, the nominal mass and gravity and the law's
    limits, and the nominal plant row (``model``); ``ref`` is the flat reference row, ``xr`` and ``uff`` its
    state and input (:func:`reference_state`), ``dh`` the filter's disturbance estimates and ``zi`` the
    position integrals.

    Linear (paper) mode: ``u = uff - K [xh - xr, zi]``.

    Flat (flight) mode lifts the same gain through the flat map. The translational columns of K
    (positions, velocities, integrals) define an acceleration correction: u1's as ``-du1 / m``, u2's and
    u3's as the roll and pitch they ask for times g (``dphi = -K_trans e / K_phi``). Reference
    acceleration plus correction goes through :func:`flat_map` to thrust and attitude set-points, which
    the attitude columns of K then track. To first order at hover this is exactly the linear law; at
    50 deg of tilt it still points the thrust where the correction wants it. The z integral scales the
    thrust (it estimates the mass); x and y integrals correct like positions.

    The reference acceleration is raised by the airframe's drag at the reference velocity in still air
    (``model``'s ``P_DRAG`` at the learned mass), so the thrust overcomes it rather than the feedback;
    the drag's jerk is left out of the rate feed-forward (1 % of the circle's jerk).

    With ``CF_CANCEL`` the law also asks for the lateral acceleration and the torque that the filter's
    disturbance estimates ``dh`` (forces along x, y, z, torques about roll, pitch, yaw, as accelerations)
    will not give, the torque through the nominal plant row ``model``; otherwise both are unused.
    ``limits`` (``gains.scalars[3:]``): bound on each state error (0: none), then the
    tangent of the largest tilt and the largest downward acceleration [m/s^2] the law may ask for. ``err`` (12,)
    and ``flat`` (5,) are scratch.
    """
    K, flags, model = gains.K, gains.flags, gains.model
    m, g, limits = gains.scalars[0], gains.scalars[1], gains.scalars[3:]
    for i in range(N_STATES):
        err[i] = xh[i] - xr[i]
        bound = limits[i]
        if bound > 0.0:
            err[i] = min(bound, max(-bound, err[i]))
    err[YAW] = wrap_angle(xh[YAW] - xr[YAW])
    if not flags[CF_FLAT]:
        for r in range(N_INPUTS):
            u[r] = uff[r] - _row_sum(K, r, err, zi, 0, N_STATES, True)
        return
    # Acceleration correction from the translational columns.
    az = _row_sum(K, 0, err, zi, 0, 6, False) / m
    ay = -g * _row_sum(K, 1, err, zi, 0, 6, True) / K[1, ROLL]
    ax = g * _row_sum(K, 2, err, zi, 0, 6, True) / K[2, PITCH]
    mass = law_mass(gains, zi, dh)
    ax += ref[R_ACC]
    ay += ref[R_ACC + 1]
    az += ref[R_ACC + 2]
    dx, dy, dz = drag_feedforward(model, mass, ref[R_VEL], ref[R_VEL + 1], ref[R_VEL + 2])
    ax += dx
    ay += dy
    az += dz
    # The torques for the angular accelerations the reference asks for: the flat rates' derivative along the
    # reference (acceleration, jerk and yaw carried FF_STEP_S ahead by jerk, snap and yaw rate), through the
    # nominal inertia. Without them the attitude lags the feed-forward by the error the torque needs, which at
    # the circle's tilt tips the thrust off its direction: a steady vertical offset no integrator removes.
    h = FF_STEP_S
    flat_map(ref[R_ACC] + h * ref[R_JERK], ref[R_ACC + 1] + h * ref[R_JERK + 1],
             ref[R_ACC + 2] + h * ref[R_JERK + 2], ref[R_JERK] + h * ref[R_SNAP], ref[R_JERK + 1] + h * ref[R_SNAP + 1],
             ref[R_JERK + 2] + h * ref[R_SNAP + 2], ref[R_YAW] + h * ref[R_YAW_RATE], ref[R_YAW_RATE], g, flat)
    ff_roll = (flat[3] - xr[ROLL + 1]) / h / model[P_ROLL_GAIN]
    ff_pitch = (flat[4] - xr[PITCH + 1]) / h / model[P_PITCH_GAIN]
    # u3 pitches the vehicle by tilting both rotors, which also pushes it along its own x axis (the model's u3
    # terms). The thrust is pointed to make up for what the feed-forward's u3 pushes (the feedback's is left
    # to the feedback: compensating it too would close a loop through the attitude gain).
    tilt = ff_pitch / mass
    if flags[CF_LEARN]:
        tilt /= effectiveness(dh, E_TORQUE - N_STATES + 1)
    c_pitch = np.cos(xh[PITCH])
    ax += c_pitch * np.cos(xh[YAW]) * tilt
    ay -= c_pitch * np.sin(xh[YAW]) * tilt
    az += np.sin(xh[PITCH]) * tilt
    if flags[CF_CANCEL]:  # ask for the lateral acceleration the estimated force disturbances will not give
        ax -= dh[0]
        ay -= dh[1]
        if flags[CF_LEARN]:  # and the vertical one: the mass is the filter's, no integrator learns it
            az -= dh[2]
    az = min(az, limits[N_STATES + 1])
    # Limit the tilt the correction may ask for.
    tan_max = limits[N_STATES]
    horizontal = np.sqrt(ax * ax + ay * ay)
    allowed = tan_max * (g - az)
    if horizontal > allowed:
        ax *= allowed / horizontal
        ay *= allowed / horizontal
    flat_map(ax, ay, az, ref[R_JERK], ref[R_JERK + 1], ref[R_JERK + 2], ref[R_YAW], ref[R_YAW_RATE], g, flat)
    err[ROLL] = xh[ROLL] - flat[1]
    err[PITCH] = xh[PITCH] - flat[2]
    u[0] = mass * flat[0] - _row_sum(K, 0, err, zi, 6, N_STATES, False)
    u[1] = -_row_sum(K, 1, err, zi, 6, N_STATES, False)
    u[2] = -_row_sum(K, 2, err, zi, 6, N_STATES, False)
    u[3] = -_row_sum(K, 3, err, zi, 0, N_STATES, True)
    u[1] += ff_roll
    u[2] += ff_pitch
    if flags[CF_CANCEL]:  # and torque against the estimated torque disturbances, through the nominal model
        u[1] -= dh[3] / model[P_ROLL_GAIN]
        u[2] -= dh[4] / model[P_PITCH_GAIN]
        u[3] -= dh[5] / model[P_YAW_GAIN]
    if flags[CF_LEARN]:  # torques the vehicle's learned inertia needs for the angular accelerations asked for
        for j in range(3):
            u[j + 1] /= effectiveness(dh, E_TORQUE - N_STATES + j)


@kernel
def drag_feedforward(model, mass, vx, vy, vz):
    """The acceleration (NED) [m/s^2] the thrust must add to overcome the airframe's drag at velocity ``v`` in
    still air: ``model``'s ``1/2 rho C_D A`` over ``mass``, times ``|v| v``. The flat law adds it to the
    reference acceleration; modes whose reference acceleration is what an attitude gives (Altitude's
    sticks, offboard attitude) take it off theirs, so that the law asks for just that attitude."""
    k = model[P_DRAG] / mass * np.sqrt(vx * vx + vy * vy + vz * vz)
    return k * vx, k * vy, k * vz


@kernel
def law_mass(gains, zi, dh):
    """The mass the flight law and filter fly with [kg]: the filter's learned one (``CF_LEARN``: the nominal
    over the thrust's learned effectiveness, ``dh`` being the filter state after the 12 states) or the one the
    z integrator implies (:func:`learned_mass`)."""
    m = gains.scalars[0]
    if gains.flags[CF_LEARN]:
        return m / effectiveness(dh, E_THRUST - N_STATES)
    return learned_mass(gains.K, zi, m, gains.scalars[1])


@kernel
def learned_mass(K, zi, m, g):
    """The mass the z integrator has learned [kg]: the nominal ``m`` plus what its thrust correction implies
    (the integral's share of u1 over g), at least a quarter of ``m``. The flat law scales its thrust by it
    and the flight filter predicts with it."""
    return max(m - K[0, N_STATES + 2] * zi[2] / g, 0.25 * m)


@kernel
def integrate(zi, err, limits, dt, first):
    """Position integrators from axis ``first`` (0 = x, 1 = y, 2 = z) on, run only near the reference
    (conditional integration, no wind-up).

    Axis k integrates its position error (as clipped by the law) while that error is inside its bound
    and its velocity error is below the gate ``limits[N_STATES + 2]``: a start far from the reference,
    or a reference that jumps, is left to the proportional terms.
    """
    gate = limits[N_STATES + 2]
    for k in range(first, N_INTEGRALS):
        bound = limits[2 * k]
        near = bound == 0.0 or abs(err[2 * k]) < bound
        slow = gate == 0.0 or abs(err[2 * k + 1]) < gate
        if near and slow:
            zi[k] += dt * err[2 * k]
