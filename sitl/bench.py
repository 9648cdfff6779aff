"""`bicopter-bench`: our closed loop against the tools a user would use instead, on the same scenario.

Scenario: the paper's circle, flight-mode LQG with the payload, default noise, 20 s (``--quick``: 2 s).

* ours: :func:`sitl.sim.run` (compiled RK4 at 1 kHz, controller at 250 Hz), median of several runs;
* ``scipy_rk45``: the same closed loop with the plant integrated by ``scipy.integrate.solve_ivp``
  (RK45, MATLAB ode45's method and default tolerances) over each control period;
* ``python_control``: the same closed loop with the plant as a python-control ``NonlinearIOSystem``
  integrated by ``input_output_response`` over each control period;
* batches of N vehicles (metrics only) for vehicle-seconds per wall-second.

The peers use our controller, estimator, sensors and noise streams (:func:`sitl.loop.autopilot_step`)
and our dynamics (:func:`sitl.dynamics.state_derivative`); only the integrator and its driver differ,
so their RMSE shows whether like is compared with like.
"""

from __future__ import annotations

import resource
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

import control
import numpy as np
from scipy.integrate import solve_ivp

from . import sim
from .controller import design
from .dynamics import FLAG_CRASHED, P_PROCESS_STD, ground_contact, plant_row, state_derivative
from .frames import N_INPUTS, N_STATES
from .loop import autopilot_step, new_buffer
from .params import SimConfig, load_config
from .sensors import fill_normal, rng_states
from .trajectories import Circle


@dataclass(frozen=True)
class BenchSettings:
    duration_s: float = 20.0
    peer_duration_s: float = 20.0
    repeats: int = 5
    peer_repeats: int = 3
    batch_sizes: tuple[int, ...] = (1, 100, 10_000)

    @classmethod
    def quick(cls) -> BenchSettings:
        return cls(duration_s=2.0, peer_duration_s=1.0, repeats=3, peer_repeats=1, batch_sizes=(1, 10, 100))


def scenario_config() -> SimConfig:
    """Flight-mode LQG with the paper's payload and default noise."""
    return load_config(overrides={"payload": {"attached": True}, "controller": {"estimator": "kalman"}})


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far [MB]."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _rmse_3d(truth: np.ndarray, reference_positions: np.ndarray) -> float:
    """3D position RMSE of NED states ``truth`` (T, 12) against positions (T, 3)."""
    error = truth[:, [0, 2, 4]] - reference_positions
    return float(np.sqrt(np.mean(np.sum(error**2, axis=1))))


def peer_run(config: SimConfig, duration_s: float,
             integrate: Callable[[np.ndarray, np.ndarray, np.ndarray, float, float], np.ndarray]) -> float:
    """Fly the scenario with our autopilot and ``integrate(x, u, disturbance, t0, dt) -> x``; return RMSE.

    Ground contact is applied after each period as in our loop; a crash stops the run.
    """
    ctrl = design(config)
    K, est_index, est_value, cflags, cscal = ctrl.loop_arrays()
    p = plant_row(config.plant, config.actuators, config.noise)
    dt = config.timing.control_dt_s
    n_ticks = max(1, round(duration_s / dt))
    refs = Circle().sample(np.arange(n_ticks) * dt)
    x = np.zeros(N_STATES)
    xp, zi, tilt = np.zeros(N_STATES), np.zeros(3), np.zeros(2)
    rng = rng_states([config.noise.seed])
    buf = new_buffer()
    xh, xr, u_cmd, u_app = np.zeros(N_STATES), np.zeros(N_STATES), np.zeros(N_INPUTS), np.zeros(N_INPUTS)
    disturbance = np.zeros(N_STATES)
    process_std = p[P_PROCESS_STD:P_PROCESS_STD + N_STATES].copy()
    status = 1
    truth = np.zeros((n_ticks, N_STATES))
    for k in range(n_ticks):
        truth[k] = x
        flags = autopilot_step(p, K, est_index, est_value, cflags, cscal, refs[k], x, xp, zi, tilt, rng, 0,
                               status, buf, xh, xr, u_cmd, u_app)
        if flags & FLAG_CRASHED:
            break
        fill_normal(rng, 0, process_std, disturbance)
        x = integrate(x, u_app.copy(), disturbance.copy(), k * dt, dt)
        status = flags | ground_contact(x, u_app, p)
    return _rmse_3d(truth, refs[:, :3])


def scipy_rk45(p: np.ndarray) -> Callable:
    """Period integrator: ``solve_ivp`` RK45 with its (and ode45's) default tolerances."""
    def integrate(x, u, disturbance, t0, dt):
        sol = solve_ivp(lambda t, s: state_derivative(s, u, p) + disturbance, (t0, t0 + dt), x, method="RK45")
        return sol.y[:, -1].copy()
    return integrate


def python_control(p: np.ndarray) -> Callable:
    """Period integrator: python-control ``input_output_response`` of the plant as a NonlinearIOSystem."""
    plant = control.nlsys(lambda t, x, u, params: state_derivative(x, u[:N_INPUTS], p) + u[N_INPUTS:], None,
                          inputs=N_INPUTS + N_STATES, states=N_STATES, outputs=N_STATES, name="bicopter")

    def integrate(x, u, disturbance, t0, dt):
        inputs = np.concatenate([u, disturbance])
        resp = control.input_output_response(plant, [t0, t0 + dt], np.column_stack([inputs, inputs]), x)
        return np.asarray(resp.states)[:, -1].copy()
    return integrate


def run_benchmark(settings: BenchSettings, progress: Callable[[str], None] = print) -> dict:
    """All measurements, in the layout of ``bicopter-bench --json``."""
    config = scenario_config()
    ctrl = design(config)
    trajectory = Circle()
    progress("compiling / warming up the loop")
    sim.run(config, trajectory, 1.0, controller=ctrl)

    progress(f"ours: {settings.repeats} x {settings.duration_s:g} s")
    walls, result = [], None
    for _ in range(settings.repeats):
        start = time.perf_counter()
        result = sim.run(config, trajectory, settings.duration_s, controller=ctrl)
        walls.append(time.perf_counter() - start)
    wall = statistics.median(walls)
    single = {"wall_s": wall, "rtf": settings.duration_s / wall,
              "rmse_m": float(np.sqrt(np.sum(result.rmse_m**2))),
              "sim_s": settings.duration_s, "peak_rss_mb": peak_rss_mb()}
    same_span = sim.run(config, trajectory, settings.peer_duration_s, controller=ctrl)
    ours_peer_rmse = float(np.sqrt(np.sum(same_span.rmse_m**2)))

    peers = {}
    p = plant_row(config.plant, config.actuators, config.noise)
    for name, make in (("scipy_rk45", scipy_rk45), ("python_control", python_control)):
        progress(f"{name}: {settings.peer_repeats} x {settings.peer_duration_s:g} s")
        peer_walls, rmse = [], float("nan")
        for _ in range(settings.peer_repeats):
            start = time.perf_counter()
            rmse = peer_run(config, settings.peer_duration_s, make(p))
            peer_walls.append(time.perf_counter() - start)
        peer_wall = statistics.median(peer_walls)
        peer_rtf = settings.peer_duration_s / peer_wall
        peers[name] = {"wall_s": peer_wall, "rtf": peer_rtf, "rmse_m": rmse, "sim_s": settings.peer_duration_s,
                       "ours_rmse_same_span_m": ours_peer_rmse, "our_speedup": single["rtf"] / peer_rtf,
                       "peak_rss_mb": peak_rss_mb()}

    batch = []
    for n in settings.batch_sizes:
        progress(f"batch: {n} vehicles x {settings.duration_s:g} s")
        sim.run_batch(config, trajectory, 0.1, n, record_every=0, controller=ctrl)
        start = time.perf_counter()
        out = sim.run_batch(config, trajectory, settings.duration_s, n, record_every=0, controller=ctrl)
        batch_wall = time.perf_counter() - start
        batch.append({"n": n, "wall_s": batch_wall, "vehicle_seconds_per_s": n * settings.duration_s / batch_wall,
                      "crashed": int(out.crashed.sum()), "peak_rss_mb": peak_rss_mb()})
    return {"scenario": "paper circle, flight-mode LQG, payload, default noise, 1 kHz RK4 / 250 Hz control",
            "single": single, "peers": peers, "batch": batch, "peak_rss_mb": peak_rss_mb()}
