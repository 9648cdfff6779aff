"""`bicopter-bench`: our closed loop against the tools a user would use instead, on the same scenario.

Scenario: the paper's circle, flight-mode LQG with the payload, default noise, 20 s (``--quick``: 2 s).

* ours: :func:`sitl.sim.run` (compiled RK4 at 1 kHz, controller at 250 Hz), median of several runs;
* ``scipy_rk45``: the same closed loop with the plant integrated by ``scipy.integrate.solve_ivp``
  (RK45, MATLAB ode45's method and default tolerances) over each control period;
* ``python_control``: the same closed loop with the plant as a python-control ``NonlinearIOSystem``
  integrated by ``input_output_response`` over each control period;
* batches of N vehicles (metrics only) for vehicle-seconds per wall-second, each flying at most
  ``batch_vehicle_s`` vehicle-seconds (a 10 000-vehicle batch flies 2 s: more would only repeat it);
* the vehicle process (:func:`sitl_benchmark`): its lockstep speed flying with the default streams while
  a client parses every message, as a ratio to the bare loop's ("ours") measured in the same run;
  real-time tick lateness at 400 Hz control; COMMAND_LONG -> COMMAND_ACK latency;
* a paced flight (:func:`paced_flight_benchmark`): ``bicopter-sitl --paced`` flown by ``bicopter-gcs fly
  circle``, the demo's way, as sim seconds per wall second of the two processes together.

The peers use our controller, estimator, sensors and noise streams (:func:`sitl.sim.tick.autopilot_step`)
and our dynamics (:func:`sitl.model.dynamics.state_derivative`); only the integrator and its driver differ,
so their RMSE shows whether like is compared with like.
"""

from __future__ import annotations

import json
import math
import resource
import shutil
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import control
import numpy as np
from scipy.integrate import solve_ivp

from sitl.contract.layout import N_INPUTS, N_STATES, POSITION
from sitl.contract.status_bits import FLAG_CRASHED, FLAG_LANDED
from sitl.control.controller import design
from sitl.model.config import SimConfig, load_config
from sitl.model.dynamics import P_PROCESS_STD, ground_contact, plant_row, state_derivative
from sitl.model.sensors import AIR_STREAM, fill_normal, rng_states
from sitl.reference.trajectories import Circle
from sitl.sim import offline as sim
from sitl.sim.tick import Noise, autopilot_step, new_outputs, new_state
from sitl.tools.processes import stop

SCHEMA_VERSION = 2
"""Of ``bicopter-bench --json``: 2 added ``schema_version``, ``machine`` and each batch's ``sim_s``."""
DEFAULT_INSTANCE = 15
"""The benchmark's vehicles are instances 15 and 16 (``--instance N``: N and N + 1)."""


@dataclass(frozen=True)
class BenchSettings:
    duration_s: float = 20.0
    peer_duration_s: float = 20.0
    repeats: int = 5
    peer_repeats: int = 3
    batch_sizes: tuple[int, ...] = (1, 100, 10_000)
    batch_vehicle_s: float = 20_000.0
    """Most vehicle-seconds one batch flies (its flight is shortened to fit, never below 1 s)."""
    sitl_sim_s: float = 300.0
    sitl_realtime_s: float = 10.0
    paced_flight_s: float = 10.0
    sitl_acks: int = 100
    lockstep_pairs: int = 2
    """Lockstep runs with and without the flight log, each (alternating, medians compared)."""

    @classmethod
    def quick(cls) -> BenchSettings:
        return cls(duration_s=2.0, peer_duration_s=1.0, repeats=3, peer_repeats=1, batch_sizes=(1, 10, 100),
                   sitl_sim_s=20.0, sitl_realtime_s=1.0, sitl_acks=10, paced_flight_s=2.0,
                   lockstep_pairs=1)

    def batch_duration_s(self, n: int) -> float:
        """How long a batch of ``n`` vehicles flies [s]."""
        return max(1.0, min(self.duration_s, self.batch_vehicle_s / n))


def machine() -> dict:
    """What the figures were measured on: CPU model, cores, and the versions that set the loop's speed."""
    import os
    import platform

    import numba

    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu": model, "cores": cores, "cpu_count": os.cpu_count(), "system": platform.platform(),
            "python": platform.python_version(), "numpy": np.__version__, "numba": numba.__version__,
            "numba_threads": numba.get_num_threads()}


def scenario_config() -> SimConfig:
    """Flight-mode LQG with the paper's payload and default noise, on an endless battery: the peer
    integrators fly the same autopilot, which does not simulate the battery's sag."""
    return load_config(overrides={"payload": {"attached": True}, "controller": {"estimator": "kalman"},
                                  "battery": {"enabled": False}})


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far [MB]."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _rmse_3d(truth: np.ndarray, reference_positions: np.ndarray) -> float:
    """3D position RMSE of NED states ``truth`` (T, 12) against positions (T, 3)."""
    error = truth[:, list(POSITION)] - reference_positions
    return float(np.sqrt(np.mean(np.sum(error**2, axis=1))))


def peer_run(config: SimConfig, duration_s: float,
             integrate: Callable[[np.ndarray, np.ndarray, np.ndarray, float, float], np.ndarray]) -> float:
    """Fly the scenario with our autopilot and ``integrate(x, u, disturbance, t0, dt) -> x``; return RMSE.

    Ground contact is applied after each period as in our loop; a crash stops the run.
    """
    gains = design(config).gains()
    p = plant_row(config.plant, config.actuators, config.noise)
    dt = config.timing.control_dt_s
    n_ticks = max(1, round(duration_s / dt))
    refs = Circle().sample(np.arange(n_ticks) * dt)
    state, out = new_state(), new_outputs()
    noise = Noise(rng_states([config.noise.seed]), 0, rng_states([config.noise.seed], AIR_STREAM))
    disturbance = np.zeros(N_STATES)
    process_std = p[P_PROCESS_STD:P_PROCESS_STD + N_STATES].copy()
    status = FLAG_LANDED
    truth = np.zeros((n_ticks, N_STATES))
    for k in range(n_ticks):
        truth[k] = state.x
        flags = autopilot_step(p, gains, refs[k], state, noise, status, out)
        if flags & FLAG_CRASHED:
            break
        fill_normal(noise.states, 0, process_std, disturbance)
        state.x[:] = integrate(state.x.copy(), out.u_applied.copy(), disturbance.copy(), k * dt, dt)
        status = flags | ground_contact(state.x, out.u_applied, p)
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


def run_benchmark(settings: BenchSettings, progress: Callable[[str], None] = print,
                  instance: int = DEFAULT_INSTANCE) -> dict:
    """All measurements, in the layout of ``bicopter-bench --json``.

    The batches run before the peers: scipy's and python-control's BLAS threads keep spinning for a while
    after their calls and would take CPU from the batch's threads.
    """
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

    batch = []
    for n in settings.batch_sizes:
        flight_s = settings.batch_duration_s(n)
        progress(f"batch: {n} vehicles x {flight_s:g} s")
        sim.run_batch(config, trajectory, 0.1, n, record_every=0, controller=ctrl)
        start = time.perf_counter()
        out = sim.run_batch(config, trajectory, flight_s, n, record_every=0, controller=ctrl)
        batch_wall = time.perf_counter() - start
        batch.append({"n": n, "sim_s": flight_s, "wall_s": batch_wall,
                      "vehicle_seconds_per_s": n * flight_s / batch_wall, "crashed": int(out.crashed.sum()),
                      "peak_rss_mb": peak_rss_mb()})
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

    sitl = sitl_benchmark(settings.sitl_sim_s, settings.sitl_realtime_s, settings.sitl_acks, instance, progress,
                          settings.lockstep_pairs)
    sitl["lockstep"]["bare_loop_rtf"] = single["rtf"]
    sitl["lockstep"]["fraction_of_bare_loop"] = sitl["lockstep"]["rtf"] / single["rtf"]
    sitl["paced_flight"] = paced_flight_benchmark(settings.paced_flight_s, instance + 1, progress)
    return {"schema_version": SCHEMA_VERSION, "machine": machine(),
            "scenario": "paper circle, flight-mode LQG, payload, default noise, 1 kHz RK4 / 250 Hz control",
            "single": single, "peers": peers, "batch": batch, "sitl": sitl, "peak_rss_mb": peak_rss_mb()}


def paced_flight_benchmark(duration_s: float, instance: int = DEFAULT_INSTANCE + 1,
                           progress: Callable[[str], None] = print) -> dict:
    """``bicopter-gcs fly circle`` pacing ``bicopter-sitl --paced`` (Zenoh on, as in the demo): sim seconds
    of the flight (from the pacer's first grant to the disarm) per wall second, both processes together."""
    import re
    import subprocess
    import sys

    progress(f"sitl: a paced flight, circle {duration_s:g} s, bicopter-gcs fly pacing bicopter-sitl --paced")
    vehicle = subprocess.Popen([sys.executable, "-m", "sitl", "--paced", "--instance", str(instance),
                                "--log-level", "warning"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               text=True)
    try:
        flight = subprocess.run([sys.executable, "-m", "gcs_tools", "fly", "circle", "--connect",
                                 f"udpin:127.0.0.1:{14540 + instance}", "--duration", f"{duration_s:g}",
                                 "--pacing", "on"], capture_output=True, text=True, timeout=300)
    finally:
        stop(vehicle, timeout_s=10)
    if flight.returncode != 0:
        raise RuntimeError(f"the paced flight failed: {flight.stderr.strip()[-500:]}")
    start = re.search(r"\[\s*([\d.]+) s\] .*paced by this flight from t = ([\d.]+) s", flight.stdout)
    end = re.search(r"\[\s*([\d.]+) s\] landed and disarmed at t = ([\d.]+) s", flight.stdout)
    wall, sim_span = float(end.group(1)) - float(start.group(1)), float(end.group(2)) - float(start.group(2))
    return {"sim_s": sim_span, "wall_s": wall, "rtf": sim_span / wall if wall > 0 else 0.0}


def _take_off_and_release(client, sysid: int, proc) -> None:
    """Pace the waiting vehicle just long enough to arm it and start a 2 m takeoff at t = 0, then release
    it (armed, it runs free)."""
    from pymavlink import mavutil

    lockstep = mavutil.mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
    deadline = time.monotonic() + 60
    answered = False
    while not answered:
        if time.monotonic() > deadline or proc.poll() is not None:
            raise RuntimeError("the benchmark vehicle did not answer the pacing probe")
        client.mav.hil_actuator_controls_send(0, [0.0] * 16, 0, lockstep)
        answered = client.recv_match(type="TIMESYNC", blocking=True, timeout=0.5) is not None
    for command, params in ((400, (1,)), (22, (math.nan, 0, 0, math.nan, math.nan, math.nan, 490.0))):
        client.mav.command_long_send(sysid, 1, command, 0, *params, *([0.0] * (7 - len(params))))
        if client.recv_match(type="COMMAND_ACK", blocking=True, timeout=5) is None:
            raise RuntimeError(f"the benchmark vehicle did not acknowledge command {command}")
    client.mav.hil_actuator_controls_send(0, [0.0] * 16, 0, 0)


def lockstep_run(sim_seconds: float, instance: int, flight_log: bool = True) -> dict:
    """``bicopter-sitl --lockstep`` flying ``sim_seconds`` with every default stream while a pymavlink client
    parses everything it sends, its storage (and flight log, ``flight_log``) in a temporary directory; the
    vehicle's own figures (sim seconds per wall second, its waiting for the client left out)."""
    import subprocess
    import sys

    from pymavlink import mavutil

    sysid = instance + 1
    # Listen where the vehicle's API link sends unprompted (PX4 style), so nothing from the start is missed.
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{14540 + instance}", source_system=245,
                                        source_component=190)
    folder = Path(tempfile.mkdtemp(prefix="bicopter-bench-"))
    summary_file = folder / "summary.json"
    # Paced at first, so that the vehicle waits for the client to arm it and take off at t = 0; released
    # armed, it then runs free, as fast as it can (--lockstep), with the client reading all the while.
    proc = subprocess.Popen([sys.executable, "-m", "sitl", "--paced", "--lockstep", "--instance", str(instance),
                             "--duration", str(sim_seconds), "--no-zenoh", "--log-level", "warning",
                             "--summary", str(summary_file), "--storage-dir", str(folder / "storage"),
                             *([] if flight_log else ["--no-log"])],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    parsed, last_boot_ms = 0, 0
    try:
        _take_off_and_release(client, sysid, proc)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            msg = client.recv_match(blocking=True, timeout=0.5)
            if msg is None:
                if proc.poll() is not None:
                    break
                continue
            parsed += 1
            last_boot_ms = max(last_boot_ms, getattr(msg, "time_boot_ms", 0))
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
        client.close()
    # The vehicle reports its own pace (a lagging client would measure its own lag instead).
    try:
        summary = json.loads(summary_file.read_text())
        logs = len(list((folder / "storage").rglob("*.ulg")))
    except (OSError, ValueError):
        raise RuntimeError(f"the vehicle wrote no summary (exit {proc.returncode}): {(err or '').strip()[-500:]}") \
            from None
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    sim_span, wall = summary["sim_s"], summary["wall_s"] - summary["waiting_s"]
    return {"sim_s": sim_span, "wall_s": wall, "rtf": sim_span / wall if wall > 0 else 0.0,
            "messages_parsed": parsed, "last_time_boot_ms": last_boot_ms, "flight_logs_written": logs}


def sitl_benchmark(sim_seconds: float, realtime_seconds: float, acks: int, instance: int = DEFAULT_INSTANCE,
                   progress: Callable[[str], None] = print, pairs: int = 2) -> dict:
    """The vehicle process: lockstep speed with a parsing client, real-time tick lateness, ACK latency.

    * lockstep: ``bicopter-sitl --lockstep`` flying ``sim_seconds`` with every default stream, while a
      pymavlink client parses everything it sends (:func:`lockstep_run`), ``pairs`` times each with and
      without the flight log, alternating (ABBA): the figures are medians, and their ratio is the log's cost;
    * real time at 400 Hz control (2 kHz physics): release lateness of the ticks;
    * COMMAND_LONG -> COMMAND_ACK round trips over loopback against the real-time vehicle.
    """

    from pymavlink import mavutil

    from sitl.model.config import load_config
    from sitl.process.runtime import Sitl, SitlSettings

    port, sysid = 14580 + instance, instance + 1
    runs: dict[bool, list[dict]] = {True: [], False: []}
    for i in range(2 * pairs):  # with and without the flight log, alternating: the ratio side by side
        flight_log = (i % 2 == 0) == (i // 2 % 2 == 0)
        progress(f"sitl: lockstep, {sim_seconds:g} s flying, default streams, a pymavlink client parsing them, "
                 f"flight log {'on' if flight_log else 'off'}")
        runs[flight_log].append(lockstep_run(sim_seconds, instance, flight_log))
    lockstep = dict(runs[True][-1])
    lockstep["rtf"] = statistics.median(r["rtf"] for r in runs[True])
    lockstep["rtf_without_flight_log"] = statistics.median(r["rtf"] for r in runs[False])
    lockstep["flight_log_ratio"] = lockstep["rtf"] / lockstep["rtf_without_flight_log"]

    progress(f"sitl: real time, 400 Hz control, {realtime_seconds:g} s, {acks} command round trips")
    config = load_config(overrides={"timing": {"physics_hz": 2000.0, "control_hz": 400.0}})
    storage = tempfile.TemporaryDirectory(prefix="bicopter-bench-")
    sitl = Sitl(config, SitlSettings(speedup=1.0, instance=instance, duration_s=realtime_seconds, zenoh=False,
                                     storage_dir=Path(storage.name)))
    client = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=245, source_component=190)
    latencies: list[float] = []
    sent_at: dict[int, float] = {}

    def exchange(tick: int) -> None:
        if tick % 20 == 0 and len(sent_at) < acks:
            client.mav.command_long_send(sysid, 1, 512, len(sent_at), 148, 0, 0, 0, 0, 0, 0)
            sent_at[len(sent_at)] = time.monotonic()
        while client.recv_match(type="COMMAND_ACK", blocking=False) is not None:
            latencies.append(time.monotonic() - sent_at[len(latencies)])

    client.mav.heartbeat_send(6, 8, 0, 0, 0)
    sitl.run(exchange)
    report = sitl.clock.report()
    client.close()
    storage.cleanup()
    return {
        "lockstep": lockstep,
        "realtime_400hz": {"sim_s": realtime_seconds, "lateness_p50_ms": report.lateness_p50_ms,
                           "lateness_p99_ms": report.lateness_p99_ms, "lateness_max_ms": report.lateness_max_ms,
                           "achieved_speedup": report.achieved_speedup},
        "command_ack": {"round_trips": len(latencies),
                        "median_ms": 1e3 * statistics.median(latencies) if latencies else None,
                        "max_ms": 1e3 * max(latencies) if latencies else None},
    }


def text_tables(results: dict) -> list[str]:
    """The benchmark's tables as ``bicopter-bench`` prints them: the scenario and the machine, one vehicle
    against the peers, the batches, the vehicle process."""
    from sitl.util.tables import text_table

    single, peers, m = results["single"], results["peers"], results["machine"]
    head = (f"{results['scenario']}\nmachine: {m['cpu']}, {m['cores']} cores, numba {m['numba']} "
            f"({m['numba_threads']} threads)")
    rows = [["ours (compiled RK4)", single["sim_s"], single["wall_s"], single["rtf"], 1.0, single["rmse_m"]]]
    rows += [[name, peer["sim_s"], peer["wall_s"], peer["rtf"], peer["our_speedup"], peer["rmse_m"]]
             for name, peer in peers.items()]
    one = text_table(["integrator", "sim [s]", "wall [s]", "x real time", "our speed-up", "RMSE 3D [m]"], rows)
    if peers:
        first = next(iter(peers.values()))
        one += f"\n(ours over the peers' {first['sim_s']:g} s: RMSE 3D {first['ours_rmse_same_span_m']:.4f} m)"
    batches = text_table(["vehicles", "flight [s]", "wall [s]", "vehicle-s per s", "crashed", "peak RSS [MB]"],
                         [[b["n"], b["sim_s"], b["wall_s"], b["vehicle_seconds_per_s"], b["crashed"], b["peak_rss_mb"]]
                          for b in results["batch"]])
    lock, rt, ack = results["sitl"]["lockstep"], results["sitl"]["realtime_400hz"], results["sitl"]["command_ack"]
    process = text_table(["vehicle process", "figure"], [
        ["lockstep flying, x real time (client parsing all)", lock["rtf"]],
        ["bare loop (ours above), x real time", lock["bare_loop_rtf"]],
        ["vehicle process / bare loop", lock["fraction_of_bare_loop"]],
        ["lockstep with / without the flight log (side by side)", lock["flight_log_ratio"]],
        ["messages parsed by the client", lock["messages_parsed"]],
        ["paced flight (bicopter-gcs fly + sitl --paced), x real time", results["sitl"]["paced_flight"]["rtf"]],
        ["real time 400 Hz: tick lateness p99 [ms]", rt["lateness_p99_ms"]],
        ["real time 400 Hz: tick lateness max [ms]", rt["lateness_max_ms"]],
        ["COMMAND_LONG -> ACK median [ms]", ack["median_ms"]],
    ])
    return [head, one, batches, process, f"peak RSS {results['peak_rss_mb']:.0f} MB"]


def markdown_report(results: dict, command: str, today: str | None = None) -> str:
    """A results page of one run: when, on what machine and by what command, then the tables printed."""
    import datetime

    m = results["machine"]
    today = today or datetime.date.today().isoformat()
    head, one, batches, process, rss = text_tables(results)
    return f"""# Results: benchmark

Written by `{command} --report FILE` on {today}, on this machine: {m['cpu']}, {m['cores']} cores
({m['cpu_count']} in the machine), {m['system']}, Python {m['python']}, NumPy {m['numpy']}, numba {m['numba']}
with {m['numba_threads']} threads. Absolute figures hold for this machine only; the ratios are measured
side by side in the same run.

The scenario: {results['scenario']}.
"ours" is the compiled closed loop every flight uses; the peers fly the same closed loop (our controller
at 250 Hz) with the plant integrated by `scipy.integrate.solve_ivp` RK45 (the paper's ode45) and by
python-control's `input_output_response`, over each control period. The RMSE is over the whole flight,
from a start at rest at the origin, off the circle.

## One vehicle

```
{one}
```

## Batches (the batch kernel, numba's threads on every core)

```
{batches}
```

## The vehicle process

Lockstep: the vehicle as fast as it goes, a pymavlink client parsing everything it sends; the flight-log
ratio alternates runs with and without the ULog. Paced: `bicopter-gcs fly` pacing `bicopter-sitl --paced`.
Real time: the tick's lateness at 400 Hz of control. ACK: a COMMAND_LONG's round trip on loopback.

```
{process}
```

{rss}.
"""
