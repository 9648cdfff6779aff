"""How the vehicle flies a stream of offboard setpoints between their arrivals: the one rule, shared by the
Offboard mode (:class:`sitl.autopilot.flight_modes.OffboardMode`) and the offline flights that model it
(:class:`HeldSetpoints`), so that a flight scored offline and the same flight over MAVLink see the same
reference.

A setpoint gives a position and, where the ground station sends them, a velocity and an acceleration. The
flat feed-forward needs the jerk (it gives the attitude rates) and the snap (the angular accelerations), and a
stream at tens of hertz held as a staircase would ask for an attitude step at every setpoint, so between two
arrivals the setpoint is extrapolated as a quartic, ``p + v dt + a dt^2 / 2 + j dt^3 / 6 + s dt^4 / 24``, with
the jerk and snap of the parabola through the last three accelerations at their arrival times
(:func:`setpoint_derivatives`: second-order accurate at the latest setpoint, where a two-point slope would be
half a period late). A position-only setpoint is held as it is, as PX4 holds it.
"""

from __future__ import annotations

import numpy as np

from sitl.contract.layout import R_ACC, R_JERK, R_POS, R_SNAP, R_VEL, R_YAW, R_YAW_RATE, REF_SIZE

OFFBOARD_SETPOINT_HZ = 50.0
"""The rate at which ``bicopter-gcs fly`` streams offboard setpoints (its ``--rate`` default)."""


def setpoint_derivatives(times_s, accelerations, longest_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Jerk at the latest of up to three setpoints and the snap, from their accelerations and arrival times.

    ``times_s`` and ``accelerations`` list the setpoints oldest first (an acceleration None where a setpoint has
    none). Only the latest run of setpoints with accelerations, each less than ``longest_s`` after the one
    before, is used (a stream that paused is not extrapolated from): three give the parabola's jerk and snap,
    two the slope (no snap), one or none nothing.
    """
    points: list[tuple[float, np.ndarray]] = []
    for t, a in zip(times_s, accelerations, strict=True):
        if a is None or (points and not 0.0 < t - points[-1][0] <= longest_s):
            points = [] if a is None else [(t, np.asarray(a, float))]
            continue
        points.append((t, np.asarray(a, float)))
    points = points[-3:]
    if len(points) < 2:
        return np.zeros(3), np.zeros(3)
    (t1, a1), (t2, a2) = points[-2], points[-1]
    slope = (a2 - a1) / (t2 - t1)
    if len(points) == 2:
        return slope, np.zeros(3)
    t0, a0 = points[0]
    curvature = (slope - (a1 - a0) / (t1 - t0)) / (t2 - t0)
    return slope + curvature * (t2 - t1), 2.0 * curvature


def extrapolate_setpoint(out: np.ndarray, position, velocity, acceleration, jerk: np.ndarray, snap: np.ndarray,
                         dt_s: float) -> None:
    """Write into ``out`` (the flat reference's position to jerk, and snap) the setpoint ``dt_s`` after its arrival.

    ``velocity`` and ``acceleration`` are None where the setpoint has none (zero); ``position`` None leaves the
    position entries to the caller (a velocity-only setpoint flies from where the vehicle is).
    """
    v = np.zeros(3) if velocity is None else np.asarray(velocity, float)
    a = np.zeros(3) if acceleration is None else np.asarray(acceleration, float)
    if position is not None:
        out[R_POS:R_POS + 3] = (np.asarray(position, float) + v * dt_s + a * (dt_s**2 / 2) + jerk * (dt_s**3 / 6)
                                + snap * (dt_s**4 / 24))
    out[R_VEL:R_VEL + 3] = v + a * dt_s + jerk * (dt_s**2 / 2) + snap * (dt_s**3 / 6)
    out[R_ACC:R_ACC + 3] = a + jerk * dt_s + snap * (dt_s**2 / 2)
    out[R_JERK:R_JERK + 3] = jerk + snap * dt_s
    out[R_SNAP:R_SNAP + 3] = snap


class HeldSetpoints:
    """A trajectory as the vehicle flies it from setpoints streamed at ``rate_hz``: sampled at ``t0 + k / rate``
    (position, velocity, acceleration and yaw, as ``bicopter-gcs fly`` sends them) and extrapolated between
    samples by the Offboard mode's rule. Before ``t0`` the trajectory is flown as it is (the take-off).

    ``position_only(t)`` (optional) says when a sample is a position-only setpoint (the hold at a flight's end).
    """

    period_s = 0.0

    def __init__(self, trajectory, rate_hz: float = OFFBOARD_SETPOINT_HZ, t0_s: float = 0.0,
                 position_only=None) -> None:
        if not rate_hz > 0.0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz!r}")
        self.trajectory, self.rate_hz, self.t0_s = trajectory, float(rate_hz), float(t0_s)
        self.position_only = position_only
        self.period_s = getattr(trajectory, "period_s", 0.0)

    def _held(self, t_s: float) -> bool:
        return self.position_only is not None and bool(self.position_only(t_s))

    def sample(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float).reshape(-1)
        out = self.trajectory.sample(t)
        streamed = t >= self.t0_s
        if not np.any(streamed):
            return out
        period = 1.0 / self.rate_hz
        # The sample each tick flies: the latest sent at or before it (a hair of tolerance for the tick grid).
        k = np.floor((t[streamed] - self.t0_s) * self.rate_hz + 1e-6)
        sent = self.t0_s + k * period
        samples = [self.trajectory.sample(sent - back * period) for back in (2, 1, 0)]
        for row, (i, ts) in enumerate(zip(np.flatnonzero(streamed), sent, strict=True)):
            # The latest three setpoints sent (fewer at the stream's start); position-only ones carry no acceleration.
            times = [ts - back * period for back in (2, 1, 0) if k[row] - back >= 0]
            sampled = [samples[2 - back][row] for back in (2, 1, 0) if k[row] - back >= 0]
            accelerations = [None if self._held(t_s) else r[R_ACC:R_ACC + 3] for t_s, r in zip(times, sampled,
                                                                                                 strict=True)]
            jerk, snap = setpoint_derivatives(times, accelerations, np.inf)
            latest, held = sampled[-1], self._held(ts)
            ref = np.zeros(REF_SIZE)
            extrapolate_setpoint(ref, latest[R_POS:R_POS + 3], None if held else latest[R_VEL:R_VEL + 3],
                                 accelerations[-1], jerk, snap, t[i] - ts)
            ref[R_YAW] = latest[R_YAW]
            ref[R_YAW_RATE] = 0.0  # the ground station sends the yaw, never a yaw rate
            out[i] = ref
        return out
