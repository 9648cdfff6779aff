"""Offline closed-loop runs: one vehicle with full time series, or N vehicles at once.

Both go through :func:`sitl.sim.tick.run_kernel` (and so through the one closed-loop step); ``run`` is a
batch of one. A batch shares the trajectory and the controller design (made on the nominal vehicle)
and gives every vehicle its own payload, noise seed and initial state.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sitl.contract.layout import N_INPUTS, N_STATES
from sitl.contract.status_bits import FLAG_CRASHED, SATURATED
from sitl.control.controller import ControllerDesign, design
from sitl.model.battery import BATTERY_STATE_SIZE, new_battery_state
from sitl.model.config import Payload, SimConfig, WindParams
from sitl.model.dynamics import PLANT_ROW_SIZE, plant_row
from sitl.model.sensors import AIR_STREAM, rng_states
from sitl.sim.tick import BatchTotals, Fleet, Recording, run_kernel


@dataclass(frozen=True)
class _Recorded:
    """What a single run and a batch both report (a batch with a leading vehicle axis): the time series and the
    position RMSE over the run and from ``steady_from_s``."""

    t_s: np.ndarray
    truth: np.ndarray
    estimate: np.ndarray
    reference: np.ndarray
    u_commanded: np.ndarray
    u_applied: np.ndarray
    flags: np.ndarray
    rmse_m: np.ndarray
    steady_rmse_m: np.ndarray
    steady_from_s: float


@dataclass(frozen=True)
class RunResult(_Recorded):
    """Time series of one vehicle, sampled every ``record_every`` control ticks.

    Attributes
    ----------
    t_s : (R,) times [s]
    truth, estimate, reference : (R, 12) NED states (see :mod:`sitl.model.frames`); ``estimate`` is what the
        control law used (the Kalman estimate for LQG, the measurement for LQR)
    u_commanded, u_applied : (R, 4) inputs [N]
    flags : (R,) status bit masks (landed, crashed, saturation)
    rmse_m, steady_rmse_m : (3,) position RMSE [m] (x, y, z) over the run and from ``steady_from_s``
    air_m_s : (R, 3) the air's velocity each recorded tick flew through, NED [m/s] (:mod:`sitl.model.wind`)
    battery : (R, 4) charge used [C], voltage [V], current [A], energy drawn [J] after each recorded tick
        (:mod:`sitl.model.battery`)
    """

    crashed: bool
    crash_time_s: float | None
    saturated_fraction: float
    design: ControllerDesign
    air_m_s: np.ndarray
    battery: np.ndarray

    @property
    def saturated(self) -> np.ndarray:
        """(R,) True where the actuator allocation clipped the command."""
        return (self.flags & SATURATED) != 0


@dataclass(frozen=True)
class BatchResult(_Recorded):
    """Per-vehicle outcomes of a batch; time series (leading axis N) only when recorded."""

    window_rmse_m: np.ndarray
    """(N, 3) position RMSE from ``window_from_s`` on."""
    window_from_s: float
    max_deviation_m: np.ndarray
    """(N,) largest 3D position error from ``window_from_s`` on."""
    final_state: np.ndarray
    crashed: np.ndarray
    crash_time_s: np.ndarray
    saturated_fraction: np.ndarray
    design: ControllerDesign
    air_m_s: np.ndarray
    """(N, R, 3) the air's velocity, NED [m/s]."""
    battery: np.ndarray
    """(N, R, 4) the battery (:attr:`RunResult.battery`)."""

    def vehicle(self, i: int) -> RunResult:
        """Vehicle ``i`` as a :class:`RunResult`."""
        return RunResult(
            self.t_s, self.truth[i], self.estimate[i], self.reference, self.u_commanded[i], self.u_applied[i],
            self.flags[i], self.rmse_m[i], self.steady_rmse_m[i], self.steady_from_s, bool(self.crashed[i]),
            None if np.isnan(self.crash_time_s[i]) else float(self.crash_time_s[i]),
            float(self.saturated_fraction[i]), self.design, self.air_m_s[i], self.battery[i],
        )


def _broadcast(values, n: int, name: str) -> list:
    if values is None:
        return [None] * n
    values = list(values)
    if len(values) != n:
        raise ValueError(f"{name}: expected {n} entries, got {len(values)}")
    return values


@dataclass(frozen=True)
class Variations:
    """What differs between a batch's vehicles: one entry per vehicle in each field given, None for the
    configuration's own for all."""

    seeds: Sequence[int] | None = None
    """Noise seed per vehicle (default ``config.noise.seed + i``)."""
    payloads: Sequence[Payload | None] | None = None
    """Payload per vehicle (default ``config.payload``); None in it means no payload."""
    initial_states: np.ndarray | None = None
    """(n, 12) initial NED states (default: at rest at the origin, on the ground)."""
    winds: Sequence[WindParams] | None = None
    """The air per vehicle (default ``config.wind``); its turbulence draws from each vehicle's seed."""

    def count(self) -> int | None:
        """The number of vehicles the first field given has (None if none is)."""
        return next((len(v) for v in (self.seeds, self.payloads, self.initial_states, self.winds)
                     if v is not None), None)


def run_batch(config: SimConfig, trajectory, duration_s: float, n: int | None = None, *,
              vary: Variations | None = None, record_every: int = 1, steady_from_s: float | None = None,
              controller: ControllerDesign | None = None, window_from_s: float = 0.0) -> BatchResult:
    """Fly ``n`` vehicles along ``trajectory`` for ``duration_s`` seconds.

    Parameters
    ----------
    config : SimConfig
        Vehicle, limits, noise levels, timing and controller settings shared by all vehicles.
    trajectory : object with ``sample(t)`` and ``period_s`` (:mod:`sitl.reference.trajectories`)
    duration_s : float
        Simulated time.
    n : int, optional
        Number of vehicles; defaults to the length of the fields of ``vary``, else 1.
    vary : Variations, optional
        Seeds, payloads, initial states and winds per vehicle (default: the configuration's for all, with
        seeds ``config.noise.seed + i``).
    record_every : int
        Keep every k-th control tick in the time series; 0 keeps none (metrics only).
    steady_from_s : float, optional
        Start of the steady-state window (default: one period of the trajectory).
    controller : ControllerDesign, optional
        A precomputed design for ``config`` (default: designed here).
    window_from_s : float
        Start of the tracking window (a flight's plan, after its take-off and approach): its RMSE and
        largest deviation are kept too.
    """
    if not np.isfinite(duration_s) or duration_s <= 0:
        raise ValueError(f"duration_s must be a positive number, got {duration_s!r}")
    vary = vary or Variations()
    seeds, payloads, initial_states, winds = vary.seeds, vary.payloads, vary.initial_states, vary.winds
    if n is None:
        n = vary.count() or 1
    if n < 1:
        raise ValueError("a batch needs at least one vehicle")
    record_every = int(record_every)
    if record_every < 0:
        raise ValueError("record_every must be >= 0")
    ctrl = controller if controller is not None else design(config)
    plants = np.empty((n, PLANT_ROW_SIZE))
    payload_list = [config.payload] * n if payloads is None else _broadcast(payloads, n, "payloads")
    wind_list = [config.wind] * n if winds is None else _broadcast(winds, n, "winds")
    for i, (payload, wind) in enumerate(zip(payload_list, wind_list, strict=True)):
        plants[i] = plant_row(config.plant_with(payload), config.actuators, config.noise, wind, config.battery_flown)
    battery0 = np.array([new_battery_state(row, config.battery.charge_start) for row in plants])
    seed_list = list(seeds) if seeds is not None else [config.noise.seed + i for i in range(n)]
    if len(seed_list) != n:
        raise ValueError(f"seeds: expected {n} entries, got {len(seed_list)}")
    x0 = np.zeros((n, N_STATES)) if initial_states is None else np.array(initial_states, dtype=float, ndmin=2)
    if x0.shape != (n, N_STATES) or not np.all(np.isfinite(x0)):
        raise ValueError(f"initial_states must be a finite ({n}, {N_STATES}) array")

    dt = config.timing.control_dt_s
    n_ticks = max(1, round(duration_s / dt))
    t = np.arange(n_ticks) * dt
    refs = np.ascontiguousarray(trajectory.sample(t))
    if not np.all(np.isfinite(refs)):
        raise ValueError("the trajectory produced non-finite references")
    period = getattr(trajectory, "period_s", 0.0) or 0.0
    steady_from = period if steady_from_s is None else steady_from_s
    steady_tick = min(n_ticks - 1, max(0, round(steady_from / dt)))
    if not np.isfinite(window_from_s):
        raise ValueError(f"window_from_s must be finite, got {window_from_s!r}")
    window_tick = min(n_ticks - 1, max(0, round(window_from_s / dt)))
    n_rec = 0 if record_every == 0 else -(-n_ticks // record_every)
    record = Recording(record_every, np.zeros((n, n_rec, N_STATES)), np.zeros((n, n_rec, N_STATES)),
                       np.zeros((n_rec, N_STATES)), np.zeros((n, n_rec, N_INPUTS)), np.zeros((n, n_rec, N_INPUTS)),
                       np.zeros((n, n_rec), dtype=np.int64), np.zeros((n, n_rec, 3)),
                       np.zeros((n, n_rec, BATTERY_STATE_SIZE)))
    totals = BatchTotals(steady_tick, window_tick, np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n),
                         np.zeros((n, N_STATES)), np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64),
                         np.zeros(n, dtype=np.int64))
    fleet = Fleet(plants, config.timing.substeps, config.timing.physics_dt_s)
    run_kernel(fleet, ctrl.gains(), refs, x0, battery0, rng_states(seed_list), rng_states(seed_list, AIR_STREAM),
               record, totals)
    crashed = (totals.final_status & FLAG_CRASHED) != 0
    return BatchResult(
        t_s=t[::record_every] if record_every else np.zeros(0),
        truth=record.x, estimate=record.estimate, reference=record.reference, u_commanded=record.u_commanded,
        u_applied=record.u_applied, flags=record.flags,
        rmse_m=np.sqrt(totals.sq_all / n_ticks), steady_rmse_m=np.sqrt(totals.sq_steady / (n_ticks - steady_tick)),
        steady_from_s=steady_tick * dt, window_rmse_m=np.sqrt(totals.sq_window / (n_ticks - window_tick)),
        window_from_s=window_tick * dt, max_deviation_m=totals.max_deviation, final_state=totals.final_x,
        crashed=crashed,
        crash_time_s=np.where(totals.crash_tick >= 0, totals.crash_tick * dt, np.nan),
        saturated_fraction=totals.saturated_ticks / n_ticks, design=ctrl, air_m_s=record.air,
        battery=record.battery,
    )


def run(config: SimConfig, trajectory, duration_s: float, *, seed: int | None = None,
        initial_state: np.ndarray | None = None, record_every: int = 1, steady_from_s: float | None = None,
        controller: ControllerDesign | None = None) -> RunResult:
    """Fly one vehicle (``config.payload`` attached if it is) and return its time series.

    See :func:`run_batch` for the parameters; ``seed`` defaults to ``config.noise.seed``.
    """
    start = None if initial_state is None else np.asarray(initial_state)[None, :]
    batch = run_batch(config, trajectory, duration_s, 1,
                      vary=Variations(seeds=[config.noise.seed if seed is None else seed], initial_states=start),
                      record_every=record_every, steady_from_s=steady_from_s, controller=controller)
    return batch.vehicle(0)
