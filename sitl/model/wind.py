"""The air the vehicle flies through: steady wind, a 1-cosine gust and Dryden turbulence, one control period at a time.

:func:`air_step` runs once per control period in the shared closed loop (offline, batch and SITL alike),
before the physics, and writes the air's velocity into the plant row (``P_AIR``), where the drag of
:mod:`sitl.model.dynamics` reads it. The air's velocity is the sum of

- the **steady wind** (``P_WIND``: :attr:`~sitl.model.config.WindParams.steady_ned_m_s`);
- one **discrete gust** (MIL-F-8785C's 1-cosine shape, in time): ``A/2 (1 - cos(pi s / T))`` for the
  rise time ``T`` after its start, then ``A`` for the hold time, then the mirror fall;
- **Dryden turbulence** with MIL-F-8785C's low-altitude scales and intensities, for the vehicle's true
  altitude ``h`` (held within 10..1000 ft, where the low-altitude model is defined)::

      L_w = h,  L_u = L_v = h / (0.177 + 0.000823 h)^1.2     (h in ft; the ratio is the same in metres)
      sigma_w = 0.1 W20,  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4

  in the axes of the mean wind (u along its horizontal direction, north if there is none; v to its
  right, horizontal; w down), as the standard defines them at low altitude. The spectra, in temporal
  frequency omega [rad/s] with tau = L / V (one-sided, each integrating to sigma^2)::

      Phi_u(omega) = sigma_u^2 (2 tau / pi) / (1 + (tau omega)^2)
      Phi_v(omega) = sigma_v^2 (tau / pi) (1 + 3 (tau omega)^2) / (1 + (tau omega)^2)^2      (w alike)

  ``V`` is the vehicle's speed through the mean wind (Taylor's frozen turbulence: the vehicle flies
  through a field that the mean wind carries along), at least :data:`MIN_AIRSPEED_M_S`, so that a
  vehicle hovering in still mean air sees the field pass slowly rather than not at all.

The shaping filters are realised as ``H(s) = p^2 (1 + sqrt(3) tau s) / (s + p)^2`` (p = 1/tau, and its
first stage ``p / (s + p)`` for u) and **discretised exactly** over a control period (the transition
matrix and the covariance of the integrated white noise in closed form), in states scaled so that their
stationary covariance does not depend on ``tau``: a change of airspeed changes the time scale of the
turbulence, never its intensity. They start from a draw of that stationary distribution, so a run has no
quiet start-up. Their white noise comes from the vehicle's own air stream
(:data:`sitl.model.sensors.AIR_STREAM` of its seed): a batch equals N single runs, and turbulence on or
off leaves the sensor noise as it was.
"""

from __future__ import annotations

import math

import numpy as np

from sitl.contract.layout import VX, VY, VZ, Z
from sitl.jit import kernel
from sitl.model.dynamics import P_AIR, P_GUST, P_GUST_HOLD, P_GUST_RISE, P_GUST_START, P_W20, P_WIND
from sitl.model.sensors import AIR_STREAM, normal_pair, rng_states

FT_M = 0.3048
MIN_ALTITUDE_M = 10.0 * FT_M
MAX_ALTITUDE_M = 1000.0 * FT_M
"""The low-altitude model's range (10..1000 ft); the scales and intensities are taken at the nearest end outside it."""
MIN_AIRSPEED_M_S = 1.0
"""Slowest speed the turbulence field passes the vehicle at (hover in still mean air)."""
SQRT3 = math.sqrt(3.0)

# The air's state: its clock, whether the turbulence has started, and two scaled filter states per axis (u, v, w).
A_T, A_STARTED, A_FILTER = 0, 1, 2
AIR_STATE_SIZE = A_FILTER + 6


def new_air_state() -> np.ndarray:
    """The air at sim time 0, turbulence not yet started."""
    return np.zeros(AIR_STATE_SIZE)


@kernel
def gust_factor(t, start, rise, hold):
    """The 1-cosine gust's fraction of its amplitude at sim time ``t`` [s]."""
    s = t - start
    if s <= 0.0:
        return 0.0
    if s < rise:
        return 0.5 * (1.0 - np.cos(np.pi * s / rise))
    s -= rise
    if s < hold:
        return 1.0
    s -= hold
    if s < rise:
        return 0.5 * (1.0 + np.cos(np.pi * s / rise))
    return 0.0


@kernel
def dryden_scales(altitude_m, w20):
    """MIL-F-8785C low altitude: ``(L_uv, L_w, sigma_uv, sigma_w)`` [m, m, m/s, m/s] at ``altitude_m``."""
    h = min(max(altitude_m, MIN_ALTITUDE_M), MAX_ALTITUDE_M)
    base = 0.177 + 0.000823 * (h / FT_M)
    sigma_w = 0.1 * w20
    return h / base**1.2, h, sigma_w / base**0.4, sigma_w


@kernel
def _filter_step(z, k, r, rng, i):
    """Advance scaled filter pair ``z[k], z[k + 1]`` by ``r = dt / tau`` (exact for white noise input)."""
    a = np.exp(-r)
    e2 = np.exp(-2.0 * r)
    q11 = -0.5 * np.expm1(-2.0 * r)
    q12 = 0.25 * (1.0 - e2 * (1.0 + 2.0 * r))
    q22 = 0.25 * (1.0 - e2 * (1.0 + 2.0 * r + 2.0 * r * r))
    l11 = np.sqrt(q11)
    l21 = q12 / l11 if l11 > 0.0 else 0.0
    l22 = np.sqrt(max(q22 - l21 * l21, 0.0))
    n1, n2 = normal_pair(rng, i)
    z1, z2 = z[k], z[k + 1]
    z[k] = a * z1 + l11 * n1
    z[k + 1] = a * (r * z1 + z2) + l21 * n1 + l22 * n2


@kernel
def _filter_start(z, k, rng, i):
    """Draw filter pair ``z[k], z[k + 1]`` from its stationary distribution (covariance [[1/2, 1/4], [1/4, 1/4]])."""
    n1, n2 = normal_pair(rng, i)
    z[k] = np.sqrt(0.5) * n1
    z[k + 1] = np.sqrt(0.125) * n1 + np.sqrt(0.125) * n2


@kernel
def air_step(p, air, rng, i, dt, x):
    """The air's velocity for this control period into ``p[P_AIR:P_AIR + 3]``; advance the air by ``dt``.

    Parameters
    ----------
    p : plant row (its wind settings are read, its ``P_AIR`` entries written)
    air : (AIR_STATE_SIZE,) the air's state, advanced in place
    rng, i : the air's generator states and this vehicle's row in them (drawn only with turbulence on)
    dt : control period [s]
    x : (12,) the vehicle's true state (its altitude sets the turbulence scales, its velocity the airspeed)
    """
    t = air[A_T]
    f = gust_factor(t, p[P_GUST_START], p[P_GUST_RISE], p[P_GUST_HOLD])
    wn, we, wd = p[P_WIND], p[P_WIND + 1], p[P_WIND + 2]
    an, ae, ad = wn + f * p[P_GUST], we + f * p[P_GUST + 1], wd + f * p[P_GUST + 2]
    if p[P_W20] > 0.0:
        z = air[A_FILTER:]
        if air[A_STARTED] == 0.0:
            for k in (0, 2, 4):
                _filter_start(z, k, rng, i)
            air[A_STARTED] = 1.0
        l_uv, l_w, s_uv, s_w = dryden_scales(-x[Z], p[P_W20])
        rx, ry, rz = x[VX] - wn, x[VY] - we, x[VZ] - wd
        speed = max(np.sqrt(rx * rx + ry * ry + rz * rz), MIN_AIRSPEED_M_S)
        # The values are those of the period's start; then the filters move on to the next period's.
        u_g = s_uv * np.sqrt(2.0) * z[0]
        v_g = s_uv * (SQRT3 * z[2] + (1.0 - SQRT3) * z[3])
        w_g = s_w * (SQRT3 * z[4] + (1.0 - SQRT3) * z[5])
        _filter_step(z, 0, dt * speed / l_uv, rng, i)
        _filter_step(z, 2, dt * speed / l_uv, rng, i)
        _filter_step(z, 4, dt * speed / l_w, rng, i)
        horizontal = np.sqrt(wn * wn + we * we)
        cu, su = (wn / horizontal, we / horizontal) if horizontal > 0.0 else (1.0, 0.0)
        an += cu * u_g - su * v_g
        ae += su * u_g + cu * v_g
        ad += w_g
    p[P_AIR], p[P_AIR + 1], p[P_AIR + 2] = an, ae, ad
    air[A_T] = t + dt


@kernel
def _sample(p, air, rng, dt, x, out):
    for k in range(out.shape[0]):
        air_step(p, air, rng, 0, dt, x)
        out[k, 0], out[k, 1], out[k, 2] = p[P_AIR], p[P_AIR + 1], p[P_AIR + 2]


def sample_air(row: np.ndarray, n_ticks: int, dt_s: float, x: np.ndarray, seed: int = 0) -> np.ndarray:
    """The air's velocity (n_ticks, 3) NED met by a vehicle held at state ``x``, from plant row ``row``."""
    p = np.array(row, dtype=float)
    out = np.empty((int(n_ticks), 3))
    _sample(p, new_air_state(), rng_states([seed], stream=AIR_STREAM), float(dt_s), np.asarray(x, float), out)
    return out


def dryden_psd(f_hz: np.ndarray, sigma_m_s: float, scale_m: float, airspeed_m_s: float,
               longitudinal: bool) -> np.ndarray:
    """Dryden's one-sided PSD [(m/s)^2/Hz] at ``f_hz``: of u (``longitudinal``) or of v and w."""
    tau = scale_m / airspeed_m_s
    x = (2.0 * np.pi * np.asarray(f_hz, float) * tau) ** 2
    # Phi(f) = 2 pi Phi(omega) at omega = 2 pi f.
    if longitudinal:
        return sigma_m_s**2 * 4.0 * tau / (1.0 + x)
    return sigma_m_s**2 * 2.0 * tau * (1.0 + 3.0 * x) / (1.0 + x) ** 2
