"""How the vehicle flies a stream of offboard setpoints between their arrivals: the one rule, shared by the
Offboard mode (:class:`sitl.autopilot.flight_modes.OffboardMode`) and the offline flights that model it
(:class:`HeldSetpoints`), so that a flight scored offline and the same flight over MAVLink see the same
reference.

A setpoint gives a position and, where the ground station sends them, a velocity and an acceleration. The
flat feed-forward needs the jerk too (it gives the attitude rates), and a stream at tens of hertz held as a
staircase would ask for an attitude step at every setpoint, so between two arrivals the setpoint is
extrapolated as a cubic: ``p + v dt + a dt^2 / 2 + j dt^3 / 6``, with the jerk ``j`` the slope of the last
two accelerations (:func:`setpoint_jerk`). A position-only setpoint is held as it is, as PX4 holds it.
"""

from __future__ import annotations

import numpy as np

from sitl.contract.layout import R_ACC, R_JERK, R_POS, R_VEL, R_YAW, R_YAW_RATE, REF_SIZE

OFFBOARD_SETPOINT_HZ = 50.0
"""The rate at which ``bicopter-gcs fly`` streams offboard setpoints (its ``--rate`` default)."""


def setpoint_jerk(previous_acceleration, latest_acceleration, dt_s: float, longest_s: float) -> np.ndarray:
    """The slope of the acceleration between two setpoints ``dt_s`` apart: zero if either has no acceleration
    (None) or they are not 0 < dt <= ``longest_s`` apart (a stream that paused is not extrapolated from)."""
    if previous_acceleration is None or latest_acceleration is None or not 0.0 < dt_s <= longest_s:
        return np.zeros(3)
    return (np.asarray(latest_acceleration, float) - np.asarray(previous_acceleration, float)) / dt_s


def extrapolate_setpoint(out: np.ndarray, position, velocity, acceleration, jerk: np.ndarray, dt_s: float) -> None:
    """Write into ``out`` (the flat reference's position to jerk) the setpoint ``dt_s`` after its arrival.

    ``velocity`` and ``acceleration`` are None where the setpoint has none (zero); ``position`` None leaves the
    position entries to the caller (a velocity-only setpoint flies from where the vehicle is).
    """
    v = np.zeros(3) if velocity is None else np.asarray(velocity, float)
    a = np.zeros(3) if acceleration is None else np.asarray(acceleration, float)
    if position is not None:
        out[R_POS:R_POS + 3] = np.asarray(position, float) + v * dt_s + a * (dt_s**2 / 2) + jerk * (dt_s**3 / 6)
    out[R_VEL:R_VEL + 3] = v + a * dt_s + jerk * (dt_s**2 / 2)
    out[R_ACC:R_ACC + 3] = a + jerk * dt_s
    out[R_JERK:R_JERK + 3] = jerk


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
        latest = self.trajectory.sample(sent)
        before = self.trajectory.sample(sent - period)
        for row, (i, ts) in enumerate(zip(np.flatnonzero(streamed), sent, strict=True)):
            held = self.position_only is not None and self.position_only(ts)
            previous_held = k[row] == 0 or (self.position_only is not None and self.position_only(ts - period))
            acceleration = None if held else latest[row, R_ACC:R_ACC + 3]
            previous = None if previous_held else before[row, R_ACC:R_ACC + 3]
            jerk = setpoint_jerk(previous, acceleration, period, np.inf)
            ref = np.zeros(REF_SIZE)
            extrapolate_setpoint(ref, latest[row, R_POS:R_POS + 3], None if held else latest[row, R_VEL:R_VEL + 3],
                                 acceleration, jerk, t[i] - ts)
            ref[R_YAW] = latest[row, R_YAW]
            ref[R_YAW_RATE] = 0.0  # the ground station sends the yaw, never a yaw rate
            out[i] = ref
        return out
