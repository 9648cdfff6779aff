"""Reference trajectories: position, velocity, acceleration and jerk (NED) and yaw, at any time.

Every trajectory has ``sample(t) -> (len(t), REF_SIZE)`` in the flat-reference layout of
:mod:`sitl.contract.layout` (position, velocity, acceleration, jerk, yaw, yaw rate) and a ``period_s`` (the
time after which a periodic trajectory repeats; the steady-state window starts there). The paper's
trajectories give altitude z = 2 m up, i.e. NED z = -2 (:func:`sitl.contract.layout.altitude_to_ned`).
Numpy only, no numba: the ground station imports it for the paper's circle and figure-8.
"""

from __future__ import annotations

import bisect
import csv
import io
import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from sitl.contract.layout import R_ACC, R_JERK, R_POS, R_SNAP, R_VEL, R_YAW, R_YAW_RATE, REF_SIZE, altitude_to_ned
from sitl.contract.offboard import position_problem
from sitl.reference.held_setpoints import HeldSetpoints


def _blank(t: np.ndarray) -> np.ndarray:
    return np.zeros((np.asarray(t).size, REF_SIZE))


@dataclass(frozen=True)
class Hover:
    """Hold a fixed NED position and yaw."""

    position_ned_m: tuple[float, float, float] = (0.0, 0.0, -2.0)
    yaw_rad: float = 0.0
    period_s: float = 0.0

    def sample(self, t: np.ndarray) -> np.ndarray:
        out = _blank(t)
        out[:, R_POS:R_POS + 3] = self.position_ned_m
        out[:, R_YAW] = self.yaw_rad
        return out


@dataclass(frozen=True)
class AltitudeStep:
    """The paper's first scenario: a step of the altitude reference to ``altitude_m`` at ``step_time_s``.

    Position only: a step has no finite derivatives.
    """

    altitude_m: float = 2.0
    initial_altitude_m: float = 0.0
    step_time_s: float = 0.0
    period_s: float = 0.0

    def sample(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float).reshape(-1)
        out = _blank(t)
        alt = np.where(t >= self.step_time_s, self.altitude_m, self.initial_altitude_m)
        out[:, R_POS + 2] = altitude_to_ned(alt)
        return out


@dataclass(frozen=True)
class Circle:
    """Paper eq. (melingkar): x = -r cos(w t), y = r sin(w t), altitude h, yaw 0 (r = 1.3, w = pi, h = 2)."""

    radius_m: float = 1.3
    omega_rad_s: float = math.pi
    altitude_m: float = 2.0

    @property
    def period_s(self) -> float:
        return 2.0 * math.pi / self.omega_rad_s

    def sample(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float).reshape(-1)
        r, w = self.radius_m, self.omega_rad_s
        c, s = np.cos(w * t), np.sin(w * t)
        out = _blank(t)
        out[:, R_POS], out[:, R_POS + 1] = -r * c, r * s
        out[:, R_POS + 2] = altitude_to_ned(self.altitude_m)
        out[:, R_VEL], out[:, R_VEL + 1] = r * w * s, r * w * c
        out[:, R_ACC], out[:, R_ACC + 1] = r * w**2 * c, -r * w**2 * s
        out[:, R_JERK], out[:, R_JERK + 1] = -r * w**3 * s, -r * w**3 * c
        out[:, R_SNAP], out[:, R_SNAP + 1] = -r * w**4 * c, r * w**4 * s
        return out


@dataclass(frozen=True)
class FigureEight:
    """Paper eq. (angka8): x = a sin(w_x t), y = b sin(w_y t), altitude h (a = b = 1, w_x = pi/4, w_y = pi/2)."""

    amplitude_x_m: float = 1.0
    amplitude_y_m: float = 1.0
    omega_x_rad_s: float = 0.25 * math.pi
    omega_y_rad_s: float = 0.5 * math.pi
    altitude_m: float = 2.0

    @property
    def period_s(self) -> float:
        """Common period of both axes (8 s for the paper's figure-8)."""
        ratio = Fraction(self.omega_x_rad_s / self.omega_y_rad_s).limit_denominator(1000)
        return 2.0 * math.pi * ratio.numerator / self.omega_x_rad_s

    def sample(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float).reshape(-1)
        out = _blank(t)
        for axis, (a, w) in enumerate(((self.amplitude_x_m, self.omega_x_rad_s),
                                       (self.amplitude_y_m, self.omega_y_rad_s))):
            s, c = np.sin(w * t), np.cos(w * t)
            out[:, R_POS + axis] = a * s
            out[:, R_VEL + axis] = a * w * c
            out[:, R_ACC + axis] = -a * w**2 * s
            out[:, R_JERK + axis] = -a * w**3 * c
            out[:, R_SNAP + axis] = a * w**4 * s
        out[:, R_POS + 2] = altitude_to_ned(self.altitude_m)
        return out


def _cleared(out: np.ndarray) -> np.ndarray:
    out[:] = 0.0
    return out


class WaypointPath:
    """Rest-to-rest minimum-jerk segments through NED waypoints, for missions.

    Each segment follows the quintic s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (zero velocity and
    acceleration at both ends) and lasts long enough to respect ``speed_m_s`` (peak speed 1.875 D/T)
    and ``accel_m_s2`` (peak acceleration 5.774 D/T^2). The vehicle holds ``hold_s`` at every waypoint.
    Before ``start_time_s`` and after the last waypoint it holds position.

    Parameters
    ----------
    waypoints_ned_m : (K, 3) array_like
        Points to visit, the first being the start.
    speed_m_s, accel_m_s2 : float
        Peak speed and acceleration along a segment.
    hold_s : float or sequence of K floats
        Dwell at each waypoint.
    yaw_rad : float or sequence of K floats
        Yaw held along the segment that leaves each waypoint.
    """

    def __init__(self, waypoints_ned_m, speed_m_s: float = 1.0, accel_m_s2: float = 2.0,
                 hold_s: float | list[float] = 0.0, yaw_rad: float | list[float] = 0.0,
                 start_time_s: float = 0.0) -> None:
        points = np.asarray(waypoints_ned_m, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < 1:
            raise ValueError("waypoints must be a (K, 3) array of NED positions with K >= 1")
        if not np.all(np.isfinite(points)):
            raise ValueError("waypoints must be finite")
        if not (speed_m_s > 0 and accel_m_s2 > 0):
            raise ValueError("speed and acceleration limits must be > 0")
        k = len(points)
        self.points = points
        self.hold_s = np.broadcast_to(np.asarray(hold_s, float), (k,)).copy()
        self.yaw_rad = np.broadcast_to(np.asarray(yaw_rad, float), (k,)).copy()
        if np.any(self.hold_s < 0) or not np.all(np.isfinite(self.hold_s)):
            raise ValueError("hold times must be finite and >= 0")
        lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
        self.durations = np.maximum.reduce([1.875 * lengths / speed_m_s,
                                            np.sqrt(5.7735 * lengths / accel_m_s2),
                                            np.where(lengths > 0, 0.1, 0.0)]) if k > 1 else np.zeros(0)
        # Segment i starts after the hold at waypoint i.
        starts = [start_time_s + self.hold_s[0]]
        for i in range(1, k - 1 + 1):
            starts.append(starts[-1] + self.durations[i - 1] + self.hold_s[i])
        self.segment_start_s = np.asarray(starts[:-1]) if k > 1 else np.zeros(0)
        self.end_time_s = starts[-1]
        self.period_s = 0.0
        self._starts = [float(v) for v in self.segment_start_s]
        self._durations = [float(v) for v in self.durations]
        self._deltas = list(np.diff(points, axis=0))

    def settled(self, t: float) -> bool:
        """Is :meth:`sample_one` the same at every time from ``t`` on (the last point reached, or only one)?"""
        return not self._starts or t >= self._starts[-1] + self._durations[-1]

    def sample_one(self, t: float, out: np.ndarray | None = None) -> np.ndarray:
        """The reference (14,) at one time: the same values as ``sample``, without array overhead.

        The SITL asks for one instant per control tick; this is its cheap path, and with ``out`` (a (14,)
        array, overwritten and returned) it allocates nothing.
        """
        out = np.zeros(REF_SIZE) if out is None else _cleared(out)
        index = bisect.bisect_right(self._starts, t) - 1
        if index < 0:
            out[R_POS:R_POS + 3] = self.points[0]
            out[R_YAW] = self.yaw_rad[0]
            return out
        t0, dur = self._starts[index], self._durations[index]
        if t >= t0 + dur or dur <= 0.0:
            out[R_POS:R_POS + 3] = self.points[index + 1]
            out[R_YAW] = self.yaw_rad[index + 1]
            return out
        tau = (t - t0) / dur
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2 / dur
        dds = 60 * tau * (1 - 3 * tau + 2 * tau**2) / dur**2
        ddds = 60 * (1 - 6 * tau + 6 * tau**2) / dur**3
        dddds = 360 * (2 * tau - 1) / dur**4
        start, delta = self.points[index], self._deltas[index]
        out[R_POS:R_POS + 3] = start + s * delta
        out[R_VEL:R_VEL + 3] = ds * delta
        out[R_ACC:R_ACC + 3] = dds * delta
        out[R_JERK:R_JERK + 3] = ddds * delta
        out[R_SNAP:R_SNAP + 3] = dddds * delta
        out[R_YAW] = self.yaw_rad[index]
        return out

    def sample(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float).reshape(-1)
        out = _blank(t)
        out[:, R_POS:R_POS + 3] = self.points[0]
        out[:, R_YAW] = self.yaw_rad[0]
        for i, (t0, dur) in enumerate(zip(self.segment_start_s, self.durations, strict=True)):
            after = t >= t0
            out[after, R_POS:R_POS + 3] = self.points[i + 1]
            out[after, R_YAW] = self.yaw_rad[i + 1] if i + 1 < len(self.yaw_rad) else self.yaw_rad[-1]
            inside = after & (t < t0 + dur) & (dur > 0)
            if not np.any(inside):
                continue
            tau = (t[inside] - t0) / dur
            delta = self.points[i + 1] - self.points[i]
            s = tau**3 * (10 - 15 * tau + 6 * tau**2)
            ds = 30 * tau**2 * (1 - tau) ** 2 / dur
            dds = 60 * tau * (1 - 3 * tau + 2 * tau**2) / dur**2
            ddds = 60 * (1 - 6 * tau + 6 * tau**2) / dur**3
            dddds = 360 * (2 * tau - 1) / dur**4
            out[inside, R_POS:R_POS + 3] = self.points[i] + s[:, None] * delta
            out[inside, R_VEL:R_VEL + 3] = ds[:, None] * delta
            out[inside, R_ACC:R_ACC + 3] = dds[:, None] * delta
            out[inside, R_JERK:R_JERK + 3] = ddds[:, None] * delta
            out[inside, R_SNAP:R_SNAP + 3] = dddds[:, None] * delta
            out[inside, R_YAW] = self.yaw_rad[i]
        return out


class Orbit:
    """A circle about a centre, entered at rest and spun up smoothly: DO_ORBIT's reference.

    The phase is ``theta(t)`` with angular speed ``omega(t) = omega_f * (3 tau^2 - 2 tau^3)``,
    ``tau = (t - t0) / T`` over the spin-up time ``T`` (zero angular acceleration at both ends, so the
    acceleration, hence the attitude, never steps), then constant. ``T`` keeps the tangential
    acceleration of the spin-up (peak ``1.5 r omega_f / T``) within ``accel_m_s2``. Positive speed turns
    clockwise seen from above (north to east), as DO_ORBIT's positive radius does.

    Parameters
    ----------
    centre_ned_m : (3,) array_like
        Centre (its down component is the orbit's altitude).
    radius_m : float
        > 0.
    speed_m_s : float
        Tangential speed, signed: > 0 clockwise from above.
    start_angle_rad : float
        Bearing of the entry point from the centre (0 north, pi/2 east).
    start_time_s : float
    accel_m_s2 : float
    """

    def __init__(self, centre_ned_m, radius_m: float, speed_m_s: float, start_angle_rad: float = 0.0,
                 start_time_s: float = 0.0, accel_m_s2: float = 2.0) -> None:
        centre = np.asarray(centre_ned_m, dtype=float)
        if centre.shape != (3,) or not np.all(np.isfinite(centre)):
            raise ValueError("the orbit's centre must be a finite NED 3-vector")
        if not (math.isfinite(radius_m) and radius_m > 0 and math.isfinite(speed_m_s) and accel_m_s2 > 0):
            raise ValueError("an orbit needs a radius > 0, a finite speed and an acceleration limit > 0")
        self.centre = centre
        self.radius_m = float(radius_m)
        self.omega_rad_s = float(speed_m_s) / self.radius_m
        self.start_angle_rad = float(start_angle_rad)
        self.start_time_s = float(start_time_s)
        self.spin_up_s = max(1.5 * abs(speed_m_s) / accel_m_s2, 1e-3)
        self.period_s = 2.0 * math.pi / abs(self.omega_rad_s) if self.omega_rad_s else math.inf

    def phase(self, t: float) -> tuple[float, float, float, float]:
        """theta and its first three time derivatives at ``t``."""
        w, big_t = self.omega_rad_s, self.spin_up_s
        elapsed = t - self.start_time_s
        if elapsed <= 0.0:
            return self.start_angle_rad, 0.0, 0.0, 0.0
        if elapsed >= big_t:
            return self.start_angle_rad + w * (big_t / 2 + elapsed - big_t), w, 0.0, 0.0
        tau = elapsed / big_t
        return (self.start_angle_rad + w * big_t * (tau**3 - tau**4 / 2), w * (3 * tau**2 - 2 * tau**3),
                w * (6 * tau - 6 * tau**2) / big_t, w * (6 - 12 * tau) / big_t**2)

    def turns(self, t: float) -> float:
        """Full circles flown since the start (a fraction while under way)."""
        return abs(self.phase(t)[0] - self.start_angle_rad) / (2.0 * math.pi)

    def sample_one(self, t: float, out: np.ndarray | None = None) -> np.ndarray:
        """The reference (14,) at one time (into ``out`` if given, as :meth:`WaypointPath.sample_one`)."""
        th, w, dw, ddw = self.phase(t)
        r, c, s = self.radius_m, math.cos(th), math.sin(th)
        out = np.zeros(REF_SIZE) if out is None else _cleared(out)
        out[R_POS:R_POS + 3] = self.centre + (r * c, r * s, 0.0)
        out[R_VEL:R_VEL + 2] = r * w * -s, r * w * c
        out[R_ACC:R_ACC + 2] = r * (dw * -s - w * w * c), r * (dw * c - w * w * s)
        out[R_JERK:R_JERK + 2] = (r * (ddw * -s - 3 * w * dw * c + w**3 * s),
                                  r * (ddw * c - 3 * w * dw * s - w**3 * c))
        return out

    def sample(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float).reshape(-1)
        return np.array([self.sample_one(v) for v in t]).reshape(len(t), REF_SIZE)


class HeldTargets:
    """Time-stamped NED targets, each held until the next one's time (a CSV of targets: :func:`targets_from_csv`).

    Before the first time the first target holds; velocities, if given, are fed forward with the position
    they belong to; no acceleration. ``duration_s`` is the last target's time.
    """

    period_s = 0.0

    def __init__(self, times_s, positions_ned_m, yaw_rad=None, velocities_m_s=None) -> None:
        self.times_s = np.asarray(times_s, dtype=float)
        self.positions_m = np.asarray(positions_ned_m, dtype=float).reshape(-1, 3)
        self.yaw_rad = np.zeros(len(self.times_s)) if yaw_rad is None else np.asarray(yaw_rad, dtype=float)
        self.velocities_m_s = None if velocities_m_s is None else np.asarray(velocities_m_s, dtype=float)
        self.duration_s = float(self.times_s[-1])

    def index(self, t_s: float) -> int:
        """The target held at ``t_s``."""
        return max(int(np.searchsorted(self.times_s, t_s, side="right")) - 1, 0)

    def sample(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float).reshape(-1)
        i = np.maximum(np.searchsorted(self.times_s, t, side="right") - 1, 0)
        out = _blank(t)
        out[:, R_POS:R_POS + 3] = self.positions_m[i]
        if self.velocities_m_s is not None:
            out[:, R_VEL:R_VEL + 3] = self.velocities_m_s[i]
        out[:, R_YAW] = self.yaw_rad[i]
        return out


def targets_from_csv(text: str, name: str = "targets.csv") -> HeldTargets:
    """A CSV of time-stamped NED targets: columns ``t, x, y, z`` and optionally ``yaw`` and ``vx, vy, vz``.

    ``t`` [s] from the start, increasing from >= 0; ``x, y, z`` [m] NED from home (z negative up), within
    the range the vehicle accepts for a setpoint; ``yaw`` [rad]; velocities [m/s] fed forward.

    Raises
    ------
    ValueError
        Naming the file and line at fault.
    """
    reader = csv.reader(io.StringIO(text))
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise ValueError(f"{name}: empty file") from None
    missing = [c for c in ("t", "x", "y", "z") if c not in header]
    if missing:
        raise ValueError(f"{name}:1: header must name t, x, y, z (missing {', '.join(missing)})")
    has_velocity = all(c in header for c in ("vx", "vy", "vz"))
    rows = []
    for number, row in enumerate(reader, start=2):
        if not row or not "".join(row).strip():
            continue
        where = f"{name}:{number}"
        if len(row) != len(header):
            raise ValueError(f"{where}: expected {len(header)} fields, got {len(row)}")
        values = {}
        for h, v in zip(header, row, strict=True):
            try:
                values[h] = float(v)
            except ValueError:
                raise ValueError(f"{where}: {h} is not a number: {v!r}") from None
        if not all(math.isfinite(v) for v in values.values()):
            raise ValueError(f"{where}: values must be finite")
        if rows and values["t"] <= rows[-1]["t"]:
            raise ValueError(f"{where}: times must increase (t = {values['t']:g} after {rows[-1]['t']:g})")
        if position_problem((values["x"], values["y"], values["z"])):
            raise ValueError(f"{where}: target out of range (|x|, |y| <= 1000 m, -500 <= z <= 10 m NED), "
                             "as the vehicle checks each setpoint")
        rows.append(values)
    if not rows:
        raise ValueError(f"{name}: no targets")
    if rows[0]["t"] < 0:
        raise ValueError(f"{name}:2: times start at t >= 0")
    return HeldTargets([r["t"] for r in rows], [[r["x"], r["y"], r["z"]] for r in rows],
                       [r.get("yaw", 0.0) for r in rows],
                       [[r["vx"], r["vy"], r["vz"]] for r in rows] if has_velocity else None)


class Approach:
    """How a plan is flown from where the vehicle is: the one rule shared by ``bicopter-gcs fly`` (over MAVLink)
    and the offline flight rows of ``bicopter-paper``, so that both score the same window of the same flight.

    A minimum-jerk leg from ``from_ned_m`` to the plan's first point (:data:`SPEED_M_S`,
    :data:`ACCEL_M_S2`), a settle of :data:`SETTLE_S` there, the plan for ``duration_s``, then a hold
    at its end for :data:`HOLD_END_S`. Times are seconds from the start of the leg. The tracking window
    is the plan; its steady part starts ``settle_s`` (one period) into it.
    """

    SPEED_M_S = 1.0
    ACCEL_M_S2 = 1.0
    SETTLE_S = 1.5
    HOLD_END_S = 1.5

    def __init__(self, from_ned_m, start_ned_m, duration_s: float, settle_s: float, yaw_rad: float = 0.0) -> None:
        self.leg = WaypointPath([from_ned_m, start_ned_m], speed_m_s=self.SPEED_M_S, accel_m_s2=self.ACCEL_M_S2,
                                yaw_rad=yaw_rad)
        self.duration_s = float(duration_s)
        self.plan_start_s = self.leg.end_time_s + self.SETTLE_S
        """Start of the plan (and of the tracking window)."""
        self.steady_from_s = self.plan_start_s + settle_s
        """Start of the steady-state window."""
        self.plan_end_s = self.plan_start_s + self.duration_s
        self.end_s = self.plan_end_s + self.HOLD_END_S
        """End of the hold: the whole flight."""

    def plan_time(self, t_s: float) -> float | None:
        """Time into the plan at ``t_s`` (capped at its duration), or None while on the leg or settling."""
        if t_s < self.plan_start_s:
            return None
        return min(t_s - self.plan_start_s, self.duration_s)


class Approached:
    """A trajectory flown the way :class:`Approach` says, as one trajectory (for offline runs).

    ``lead_in`` (a trajectory, e.g. the take-off climb) is flown for its first ``start_time_s`` seconds,
    then the approach begins from ``from_ned_m``. The hold at the end keeps the plan's last position and
    yaw with no velocity or acceleration, as the ground station's last setpoint does. With ``setpoint_hz``
    the approach, plan and hold are flown as the vehicle flies them from ``bicopter-gcs fly``'s offboard
    setpoints at that rate (:class:`~sitl.reference.held_setpoints.HeldSetpoints`), the hold's being
    position-only; without it, as the continuous trajectory.
    """

    period_s = 0.0

    def __init__(self, trajectory, duration_s: float, from_ned_m, lead_in=None, start_time_s: float = 0.0,
                 setpoint_hz: float | None = None) -> None:
        self.trajectory = trajectory
        first = trajectory.sample(np.zeros(1))[0]
        self.approach = Approach(from_ned_m, first[R_POS:R_POS + 3], duration_s,
                                 min(trajectory.period_s, duration_s / 2), float(first[R_YAW]))
        self.lead_in = lead_in
        self.start_time_s = float(start_time_s)
        a = self.approach
        self.steady_from_s = self.start_time_s + a.steady_from_s
        """Start of the steady-state window [s]."""
        self.window_s = (self.start_time_s + a.plan_start_s, self.start_time_s + a.plan_end_s)
        """The plan's span [s]: the tracking window."""
        self.end_s = self.start_time_s + a.end_s
        """End of the flight [s]."""
        self.setpoint_hz = setpoint_hz
        self._held = None if setpoint_hz is None else HeldSetpoints(
            _Continuous(self), setpoint_hz, self.start_time_s,
            position_only=lambda t_s: t_s - self.start_time_s > self.approach.plan_end_s)

    def sample(self, t: np.ndarray) -> np.ndarray:
        if self._held is not None:
            return self._held.sample(t)
        return self.continuous(t)

    def continuous(self, t: np.ndarray) -> np.ndarray:
        """The flight as a continuous trajectory (what the setpoints are samples of)."""
        t = np.asarray(t, float).reshape(-1)
        a = self.approach
        local = t - self.start_time_s
        out = a.leg.sample(np.maximum(local, 0.0))
        if self.lead_in is not None and np.any(local < 0.0):
            out[local < 0.0] = self.lead_in.sample(t[local < 0.0])
        on_plan = local >= a.plan_start_s
        if np.any(on_plan):
            out[on_plan] = self.trajectory.sample(np.minimum(local[on_plan] - a.plan_start_s, a.duration_s))
        holding = local > a.plan_end_s
        out[holding, R_VEL:R_YAW] = 0.0
        out[holding, R_YAW_RATE:] = 0.0
        return out


class _Continuous:
    """An :class:`Approached` flight's continuous trajectory, for its :class:`HeldSetpoints`."""

    def __init__(self, flight: Approached) -> None:
        self.flight = flight

    def sample(self, t: np.ndarray) -> np.ndarray:
        return self.flight.continuous(t)


TRAJECTORIES = {"hover": Hover, "step": AltitudeStep, "circle": Circle, "figure8": FigureEight}
