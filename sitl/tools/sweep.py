"""`bicopter-sweep`: Monte Carlo and design sweeps of the closed loop, on Dask.

The work is split into **chunks**, each one call of the batch kernel (:func:`sitl.sim.offline.run_batch`)
for up to ``chunk_vehicles`` vehicles that share a controller design: the grid points that differ
only in payload, and their seeds. A chunk is a pure function of its arguments, and its seeds derive
from the spec (:meth:`~sitl.tools.sweep_spec.SweepSpec.noise_seed`), never from the worker, so the rows are
the same whatever runs them: Dask's synchronous scheduler in this process, an embedded
``LocalCluster`` (one worker process per core, one thread each, the default) or an existing cluster
(``--scheduler tcp://HOST:8786``).

Each finished chunk is written at once (``OUT/chunks/NNNNNN.parquet``, atomically), so an interrupted
sweep keeps what it finished and ``--resume`` flies only the rest; at the end the chunks are joined
into ``runs.parquet`` (one row per vehicle-run, in grid order), ``summary.json`` (quantiles per grid
point, the paired LQG - LQR difference), PNG figures (:mod:`sitl.tools.sweep_plots`) and a table on the
terminal.

Every vehicle flies what the ground station flies over MAVLink (:func:`sitl.tools.paper.flight_reference`:
take-off, the approach leg, the plan) for the circle, the figure-8 and a CSV of targets, or a 2 m altitude
step from the ground; the window is the plan's, its steady part starts one period in (at once for CSV
targets, as ``bicopter-gcs score`` has it; half the run for the step).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from sitl.model.config import SimConfig, WindParams
from sitl.reference.trajectories import AltitudeStep
from sitl.tools.sweep_spec import NOISE_AXES, PLANT_AXES, TOLERANCE_AXES, WIND_AXES, SweepSpec

RUN_COLUMNS = ("point", "seed_index", "seed", "rmse_x_m", "rmse_y_m", "rmse_z_m", "rmse_3d_m", "steady_rmse_x_m",
               "steady_rmse_y_m", "steady_rmse_z_m", "steady_rmse_3d_m", "max_deviation_m", "saturated_fraction",
               "crashed", "crash_time_s")
"""What every row carries besides the axes' values (which come first, in the spec's order)."""
QUANTILES = (0.05, 0.5, 0.95)
SCHEDULER_TIMEOUT_S = 10.0
"""How long to try to reach a Dask scheduler given by address."""


@dataclass(frozen=True)
class Chunk:
    """One task: a controller design (the values of every axis but the payload's and the air's) and its vehicles."""

    index: int
    design: dict
    vehicles: tuple[tuple[int, int, float], ...]
    """(grid point, seed index, payload kg) of each vehicle."""


def chunks(spec: SweepSpec) -> list[Chunk]:
    """The sweep's tasks, in a fixed order."""
    groups: dict[tuple, list[tuple[int, int, float]]] = {}
    designs: dict[tuple, dict] = {}
    for i, point in enumerate(spec.points):
        design = {k: v for k, v in point.items() if k not in PLANT_AXES}
        key = tuple(design.items())
        designs[key] = design
        payload = point.get("payload_kg", _base_payload_kg(spec.base))
        groups.setdefault(key, []).extend((i, k, payload) for k in range(spec.seeds))
    out = []
    for key, vehicles in groups.items():
        for start in range(0, len(vehicles), spec.chunk_vehicles):
            out.append(Chunk(len(out), designs[key], tuple(vehicles[start:start + spec.chunk_vehicles])))
    return out


def _base_payload_kg(base: SimConfig) -> float:
    return base.payload.mass_kg if base.payload.attached else 0.0


def chunk_config(base: SimConfig, design: dict) -> SimConfig:
    """The base configuration with a chunk's controller, tolerances and sensor noise."""
    config = base
    if "controller" in design:
        config = replace(config, controller=replace(config.controller, mode="flight",
                                                    estimator="kalman" if design["controller"] == "lqg" else "none"))
    tolerances = {k: design[k] for k in TOLERANCE_AXES if k in design}
    if tolerances:
        config = replace(config, controller=replace(config.controller,
                                                    flight=replace(config.controller.flight, **tolerances)))
    noise = {k: design[k] for k in NOISE_AXES if k in design}
    if noise:
        config = replace(config, noise=replace(config.noise, **noise))
    return config


def point_wind(base: SimConfig, point: dict) -> WindParams:
    """The air of a grid point: the base vehicle's ``[wind]`` with the point's wind axes."""
    changes = {key: float(point[axis]) for axis, key in WIND_AXES.items() if axis in point}
    return replace(base.wind, **changes) if changes else base.wind


def _reference(spec: SweepSpec):
    """(reference, run length, window start, steady start) of what every vehicle flies."""
    if spec.trajectory == "step":
        return AltitudeStep(altitude_m=2.0), spec.duration_s, 0.0, spec.duration_s / 2
    from sitl.tools.paper import flight_reference

    flight = flight_reference(spec.targets if spec.targets is not None else spec.trajectory, spec.duration_s)
    return flight, flight.window_s[1], flight.window_s[0], flight.steady_from_s


def fly_chunk(spec: SweepSpec, chunk: Chunk, threads: int | None = None) -> list[dict]:
    """Fly one chunk with the batch kernel; its rows (axes' values first, then :data:`RUN_COLUMNS`).

    ``threads`` caps numba's threads (a Dask worker with one thread asks for 1).
    """
    from sitl.sim import offline as sim

    if threads is not None:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    config = chunk_config(spec.base, chunk.design)
    reference, length_s, window_s, steady_s = _reference(spec)
    payloads = [replace(spec.base.payload, attached=True, mass_kg=kg) if kg > 0 else None
                for _, _, kg in chunk.vehicles]
    seeds = [spec.noise_seed(point, k) for point, k, _ in chunk.vehicles]
    winds = [point_wind(spec.base, spec.points[point]) for point, _, _ in chunk.vehicles]
    batch = sim.run_batch(config, reference, length_s, len(chunk.vehicles),
                          vary=sim.Variations(seeds=seeds, payloads=payloads, winds=winds),
                          record_every=0, steady_from_s=steady_s, window_from_s=window_s)
    points = spec.points
    rows = []
    for j, (point, k, kg) in enumerate(chunk.vehicles):
        window, steady = batch.window_rmse_m[j], batch.steady_rmse_m[j]
        rows.append({**points[point], "payload_kg": kg, "point": point, "seed_index": k, "seed": seeds[j],
                     "rmse_x_m": float(window[0]), "rmse_y_m": float(window[1]), "rmse_z_m": float(window[2]),
                     "rmse_3d_m": float(np.linalg.norm(window)), "steady_rmse_x_m": float(steady[0]),
                     "steady_rmse_y_m": float(steady[1]), "steady_rmse_z_m": float(steady[2]),
                     "steady_rmse_3d_m": float(np.linalg.norm(steady)),
                     "max_deviation_m": float(batch.max_deviation_m[j]),
                     "saturated_fraction": float(batch.saturated_fraction[j]), "crashed": bool(batch.crashed[j]),
                     "crash_time_s": float(batch.crash_time_s[j]) if batch.crashed[j] else None})
    return rows


def _fly_chunk_on_worker(spec: SweepSpec, chunk: Chunk) -> list[dict]:
    return fly_chunk(spec, chunk, threads=1)


# --------------------------------------------------------------------------- output folder


class SweepFolder:
    """``OUT``: ``sweep.json`` (the spec's digest and size), ``chunks/`` (one Parquet file per finished chunk)
    and, at the end, ``runs.parquet``, ``summary.json`` (and ``runs.csv`` if asked)."""

    def __init__(self, out: Path, spec: SweepSpec, resume: bool) -> None:
        self.out = Path(out)
        self.chunk_dir = self.out / "chunks"
        manifest = self.out / "sweep.json"
        if manifest.exists():
            try:
                previous = json.loads(manifest.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise SweepError(f"{manifest}: unreadable ({exc}); remove it or choose another --out") from None
            if not resume:
                raise SweepError(f"{self.out} holds a sweep already: pass --resume to finish it, or choose "
                                 "another --out")
            if previous.get("digest") != spec.digest:
                raise SweepError(f"{self.out} holds a different sweep (its spec has changed): choose another --out")
        elif resume and self.chunk_dir.exists():
            raise SweepError(f"{self.out}: no sweep.json to resume from")
        self.chunk_dir.mkdir(parents=True, exist_ok=True)
        manifest.write_text(json.dumps({"digest": spec.digest, "spec": json.loads(spec.text), "source": spec.source,
                                        "runs": spec.runs, "points": len(spec.points)}, indent=2) + "\n")

    def chunk_path(self, index: int) -> Path:
        return self.chunk_dir / f"{index:06d}.parquet"

    def done(self) -> set[int]:
        """Chunks already written (a partly written file never has the final name)."""
        return {int(p.stem) for p in self.chunk_dir.glob("*.parquet") if p.stem.isdigit()}

    def write_chunk(self, index: int, rows: list[dict]) -> None:
        final = self.chunk_path(index)
        partial = final.with_suffix(".partial")
        _write_rows(partial, rows)
        os.replace(partial, final)


class SweepError(RuntimeError):
    """The sweep cannot start or cannot go on (a clear one-line reason)."""


# --------------------------------------------------------------------------- running


@dataclass
class Progress:
    """Done/total vehicle-runs, their rate and the time left, for the terminal."""

    total: int
    done: int = 0
    started_s: float = 0.0
    fresh: int = 0

    def line(self) -> str:
        elapsed = max(time.perf_counter() - self.started_s, 1e-9)
        rate = self.fresh / elapsed
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        eta = f"{left:.0f} s" if np.isfinite(left) else "-"
        return f"{self.done}/{self.total} vehicle-runs ({100 * self.done / self.total:.0f} %), {rate:.0f} runs/s, " \
               f"ETA {eta}"


def _completed(spec: SweepSpec, todo: list[Chunk], scheduler: str | None, workers: int | None,
               say: Callable[[str], None]) -> Iterator[tuple[Chunk, list[dict]]]:
    """Run ``todo`` and yield each chunk with its rows as it finishes."""
    import dask

    if not todo:
        return
    if scheduler == "synchronous":
        for chunk in todo:
            yield chunk, dask.delayed(fly_chunk)(spec, chunk).compute(scheduler="synchronous")
        return
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None)
        client = Client(cluster)
        say(f"Dask LocalCluster: {n} worker processes, 1 thread each")
    else:
        try:
            client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
        except OSError as exc:
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        say(f"Dask scheduler {scheduler}: {len(client.scheduler_info()['workers'])} workers")
    try:
        futures = {client.submit(_fly_chunk_on_worker, spec, chunk, pure=False): chunk for chunk in todo}
        for future in as_completed(futures):
            try:
                rows = future.result()
            except Exception as exc:  # a worker's failure, or a lost worker: the finished chunks are kept
                raise SweepError(f"chunk {futures[future].index} failed: {type(exc).__name__}: {exc}; the "
                                 "finished chunks are kept, --resume retries the rest") from exc
            yield futures[future], rows
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_sweep(spec: SweepSpec, out: Path, *, scheduler: str | None = None, workers: int | None = None,
              resume: bool = False, csv: bool = False, say: Callable[[str], None] = print) -> dict:
    """Fly ``spec`` into ``out`` (see the module docstring); returns the summary written to summary.json.

    ``scheduler``: None for an embedded LocalCluster of ``workers`` processes (default: one per core),
    ``"synchronous"`` for Dask's synchronous scheduler in this process, or a scheduler address.
    """
    folder = SweepFolder(out, spec, resume)
    tasks = chunks(spec)
    done = folder.done()
    todo = [c for c in tasks if c.index not in done]
    progress = Progress(spec.runs, sum(len(c.vehicles) for c in tasks if c.index in done), time.perf_counter())
    say(f"{spec.runs} vehicle-runs ({len(spec.points)} grid points x {spec.seeds} seeds) in {len(tasks)} chunks"
        + (f"; {len(tasks) - len(todo)} done before, resuming" if done else ""))
    last = 0.0
    for chunk, rows in _completed(spec, todo, scheduler, workers, say):
        folder.write_chunk(chunk.index, rows)
        progress.done += len(rows)
        progress.fresh += len(rows)
        if time.perf_counter() - last >= 1.0 or progress.done == progress.total:
            last = time.perf_counter()
            say(progress.line())
    return finish(spec, folder, csv)


def finish(spec: SweepSpec, folder: SweepFolder, csv: bool) -> dict:
    """Join the chunks into runs.parquet (grid order), write summary.json (and runs.csv); return the summary."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = [pq.read_table(folder.chunk_path(c.index)) for c in chunks(spec)]
    table = pa.concat_tables(tables).sort_by([("point", "ascending"), ("seed_index", "ascending")])
    pq.write_table(table, folder.out / "runs.parquet")
    if csv:
        import pyarrow.csv as pcsv

        pcsv.write_csv(table, folder.out / "runs.csv")
    from sitl.tools.sweep_plots import figures, paired_differences

    rows = table.to_pylist()
    summary = summarise(spec, rows)
    summary["lqg_minus_lqr"] = paired_differences(spec, rows)
    summary["figures"] = [p.name for p in figures(spec, rows, summary["lqg_minus_lqr"], folder.out)]
    (folder.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def summarise(spec: SweepSpec, rows: list[dict]) -> dict:
    """Per grid point: the axes' values, runs, crash rate, mean saturated fraction and quantiles of the RMSEs."""
    by_point: dict[int, list[dict]] = {}
    for row in rows:
        by_point.setdefault(row["point"], []).append(row)
    points = []
    for i, point in enumerate(spec.points):
        mine = by_point.get(i, [])
        entry = {"point": i, **point, "runs": len(mine),
                 "crash_rate": float(np.mean([r["crashed"] for r in mine])) if mine else None,
                 "saturated_fraction_mean": float(np.mean([r["saturated_fraction"] for r in mine])) if mine else None}
        for metric in ("steady_rmse_3d_m", "rmse_3d_m", "max_deviation_m"):
            values = np.array([r[metric] for r in mine], dtype=float)
            entry[metric] = {f"q{round(100 * q):02d}": float(np.quantile(values, q)) for q in QUANTILES} \
                if len(values) else None
        points.append(entry)
    return {"spec": json.loads(spec.text), "runs": len(rows), "quantiles": list(QUANTILES), "points": points}


def summary_table(spec: SweepSpec, summary: dict, limit: int = 40) -> tuple[list[str], list[list]]:
    """Headers and rows for the terminal: one row per grid point (at most ``limit``)."""
    names = list(spec.axes)
    headers = ["point", *names, "runs", "steady 3D p05", "p50", "p95", "max dev p95", "crashed", "saturated"]
    rows = []
    for entry in summary["points"][:limit]:
        steady, dev = entry["steady_rmse_3d_m"], entry["max_deviation_m"]
        rows.append([entry["point"], *[entry[n] for n in names], entry["runs"], steady["q05"], steady["q50"],
                     steady["q95"], dev["q95"], f"{100 * entry['crash_rate']:.0f} %",
                     f"{100 * entry['saturated_fraction_mean']:.1f} %"])
    return headers, rows


def write_report(spec: SweepSpec, summary: dict, out: Path, command: str, seconds: float) -> Path:
    """report.md in the sweep's folder: a results page naming the command, the date and the machine, with the
    spec, the table per grid point, the paired LQG - LQR difference and the figures."""
    import datetime

    from sitl.tools.bench import machine
    from sitl.util.tables import markdown_table

    m = machine()
    headers, rows = summary_table(spec, summary, limit=len(summary["points"]))
    paired = summary.get("lqg_minus_lqr")
    lines = [f"# Results: sweep of {spec.trajectory}", "",
             f"Written by `{command}` on {datetime.date.today().isoformat()}, on this machine: {m['cpu']}, "
             f"{m['cores']} cores, {m['system']}, Python {m['python']}, numba {m['numba']}. "
             f"{summary['runs']} vehicle-runs in {seconds:.0f} s of wall time; every row of `runs.parquet` "
             "beside this page is one of them.", "", "The spec, as the sweep read it:", "", "```json",
             json.dumps(json.loads(spec.text), indent=1), "```", "",
             "## Steady RMSE 3D per grid point [m]", "", markdown_table(headers, rows), ""]
    if paired and paired["all"]["ci95_m"]:
        low, high = paired["all"]["ci95_m"]
        lines += ["## LQG - LQR, paired", "", f"Steady RMSE 3D, LQG minus LQR over the same seeds and points "
                  f"({paired['all']['n']} pairs): {paired['all']['mean_m']:+.4f} m, 95 % confidence interval of "
                  f"the mean {low:+.4f} .. {high:+.4f} m.", ""]
        points = [q for q in paired["points"] if q["ci95_m"]]
        if paired["axes"] and points:
            lines += ["Per point of the other axes (mean and 95 % interval of the paired difference) [m]:", "",
                      markdown_table([*paired["axes"], "pairs", "LQG - LQR", "95 % interval"],
                                     [[*(q[a] for a in paired["axes"]), q["n"], f"{q['mean_m']:+.4f}",
                                       f"{q['ci95_m'][0]:+.4f} .. {q['ci95_m'][1]:+.4f}"] for q in points]), ""]
    if summary["figures"]:
        lines += ["## Figures", ""] + [f"![{name}]({name})" for name in summary["figures"]] + [""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path


# --------------------------------------------------------------------------- benchmark


def bench(runs: int, workers: int | None = None, duration_s: float = 4.0,
          say: Callable[[str], None] = print) -> dict:
    """Vehicle-seconds per wall second of the same ``runs`` vehicles (the circle with the payload, LQG):

    - ``batch``: one call of the batch kernel in this process, numba on every core;
    - ``sweep_N``: the sweep's chunks on a LocalCluster of N one-thread workers (N = ``workers``, default one
      per core, and 1), each chunk written to Parquet as the sweep writes it.

    Cluster start-up and compilation are left out: every worker flies a small chunk first.
    """
    import tempfile

    import numba
    from distributed import Client, LocalCluster, as_completed, wait

    from sitl.model.config import load_config
    from sitl.sim import offline as sim
    from sitl.tools.sweep_spec import DEFAULT_CHUNK_VEHICLES, SweepSpec

    cores = workers or os.cpu_count() or 1
    base = load_config()
    per_chunk = DEFAULT_CHUNK_VEHICLES  # as a spec that does not say
    axes = {"payload_kg": (0.2,), "controller": ("lqg",)}
    spec = SweepSpec("bench", base, "circle", duration_s, runs, 0, per_chunk, axes,
                     json.dumps({"bench": runs, "duration_s": duration_s, "chunk": per_chunk}))
    tasks = chunks(spec)
    reference, length_s, window_s, steady_s = _reference(spec)
    vehicle_s = runs * length_s
    config = chunk_config(base, tasks[0].design)
    payloads = [replace(base.payload, attached=True, mass_kg=0.2)] * runs
    seeds = [spec.noise_seed(0, k) for k in range(runs)]
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    sim.run_batch(config, reference, length_s, 2, vary=sim.Variations(seeds=seeds[:2], payloads=payloads[:2]),
                  record_every=0)
    start = time.perf_counter()
    sim.run_batch(config, reference, length_s, runs, vary=sim.Variations(seeds=seeds, payloads=payloads),
                  record_every=0, steady_from_s=steady_s, window_from_s=window_s)
    results = {"runs": runs, "vehicle_s": vehicle_s, "chunks": len(tasks), "chunk_vehicles": per_chunk,
               "numba_threads": numba.get_num_threads(), "batch": vehicle_s / (time.perf_counter() - start)}
    say(f"batch kernel, {results['numba_threads']} numba threads: {results['batch']:.0f} vehicle-s/s")
    for n in sorted({cores, 1}, reverse=True):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None)
        with tempfile.TemporaryDirectory() as tmp, cluster, Client(cluster) as client:
            warm = Chunk(-1, tasks[0].design, tasks[0].vehicles[:1])
            wait([client.submit(_fly_chunk_on_worker, spec, warm, pure=False, workers=[w])
                  for w in client.scheduler_info()["workers"]])
            folder = Path(tmp)
            start = time.perf_counter()
            futures = [client.submit(_fly_chunk_on_worker, spec, chunk, pure=False) for chunk in tasks]
            for future in as_completed(futures):
                rows = future.result()
                _write_rows(folder / f"{len(list(folder.iterdir())):06d}.parquet", rows)
            results[f"sweep_{n}"] = vehicle_s / (time.perf_counter() - start)
        say(f"sweep on a LocalCluster of {n} one-thread workers: {results[f'sweep_{n}']:.0f} vehicle-s/s")
    results["sweep_over_batch"] = results[f"sweep_{cores}"] / results["batch"]
    results["scaling"] = results[f"sweep_{cores}"] / results["sweep_1"] if cores > 1 else 1.0
    results["workers"] = cores
    return results


def _write_rows(path: Path, rows: list[dict]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.Table.from_pylist(rows), path)


# --------------------------------------------------------------------------- parity with the vehicle

API_PORT = 14540
"""Where ``bicopter-sitl --instance N`` sends its API link (PX4 SITL's offboard port), plus N."""
VERIFY_INSTANCE = 7
"""The vehicle instance --verify flies (its ports are offset by it)."""


def verify_points(spec: SweepSpec, k: int) -> list[int]:
    """``k`` grid points spread evenly over the grid (first and last included), in grid order."""
    n = len(spec.points)
    return sorted({round(i) for i in np.linspace(0, n - 1, min(k, n))})


def vehicle_file(spec: SweepSpec, point: int) -> str:
    """A vehicle TOML for grid point ``point`` with seed 0's noise: what ``bicopter-sitl --config`` flies."""
    config = chunk_config(spec.base, {k: v for k, v in spec.points[point].items() if k not in PLANT_AXES})
    kg = spec.points[point].get("payload_kg", _base_payload_kg(spec.base))
    n, f = config.noise, config.controller.flight
    v = config.vehicle
    wind = point_wind(spec.base, spec.points[point])
    lines = ["# written by bicopter-sweep --verify", "[vehicle]",
             *(f"{name} = {getattr(v, name)!r}" for name in ("mass_kg", "gravity_m_s2", "rotor_height_m",
                                                             "arm_length_m", "thrust_coefficient", "ixx_kg_m2",
                                                             "iyy_kg_m2", "izz_kg_m2", "drag_area_m2")),
             "[wind]", *(f"{name} = {getattr(wind, name)!r}" for name in WindParams.__dataclass_fields__),
             "[actuators]", *(f"{name} = {getattr(config.actuators, name)!r}" for name in (
                 "rotor_speed_max", "rotor_speed_min", "tilt_max_rad", "tilt_rate_max_rad_s")),
             "[timing]", f"physics_hz = {config.timing.physics_hz!r}", f"control_hz = {config.timing.control_hz!r}",
             "[payload]", f"attached = {'true' if kg > 0 else 'false'}", f"mass_kg = {kg!r}",
             *(f"{name} = {getattr(config.payload, name)!r}" for name in ("length_m", "width_m", "height_m")),
             "[noise]", "preset = 'none'", f"seed = {spec.noise_seed(point, 0)}",
             *(f"{name} = {getattr(n, name)!r}" for name in ("position_std_m", "velocity_std_m_s", "angle_std_rad",
                                                             "rate_std_rad_s", "process_kinematic_std",
                                                             "process_accel_std_m_s2",
                                                             "process_angular_accel_std_rad_s2")),
             "[controller]", f"estimator = '{config.controller.estimator}'", "[controller.flight]",
             *(f"{name} = {getattr(f, name)!r}" for name in TOLERANCE_AXES)]
    return "\n".join(lines) + "\n"


def verify(spec: SweepSpec, out: Path, k: int, say: Callable[[str], None] = print) -> list[dict]:
    """Fly ``k`` grid points (seed 0) through a real ``bicopter-sitl --paced`` and ``bicopter-gcs fly``, score
    them with ``bicopter-gcs score`` and return them beside the sweep's own rows; writes verify.json.

    The sweep flies the same take-off, approach and plan offline; over MAVLink the setpoints are 50 Hz
    samples without jerk and the noise is drawn on another timeline, so one seed's two figures differ.
    """
    import subprocess
    import sys

    import pyarrow.parquet as pq

    from sitl.tools.processes import stop

    if spec.trajectory == "step":
        raise SweepError("--verify flies the circle, the figure-8 and CSV targets (bicopter-gcs fly has no "
                         "altitude step)")
    mission = spec.targets_path or spec.trajectory
    runs = {(r["point"], r["seed_index"]): r for r in pq.read_table(out / "runs.parquet").to_pylist()}
    folder = out / "verify"
    folder.mkdir(exist_ok=True)
    results = []
    for point in verify_points(spec, k):
        config_path = folder / f"point_{point:05d}.toml"
        config_path.write_text(vehicle_file(spec, point))
        log = folder / f"point_{point:05d}.tlog"
        say(f"verify: grid point {point} through bicopter-sitl and bicopter-gcs fly")
        vehicle = subprocess.Popen([sys.executable, "-m", "sitl", "--paced", "--config", str(config_path),
                                    "--instance", str(VERIFY_INSTANCE), "--no-zenoh", "--log-level", "warning",
                                    "--log-dir", str(folder / "vehicle_logs")],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            fly = subprocess.run([sys.executable, "-m", "gcs_tools", "fly", mission, "--connect",
                                  f"udpin:127.0.0.1:{API_PORT + VERIFY_INSTANCE}", "--duration",
                                  f"{spec.duration_s:g}", "--log", str(log), "--pacing", "on"],
                                 capture_output=True, text=True, timeout=600)
            if fly.returncode != 0:
                raise SweepError(f"--verify: bicopter-gcs fly failed on grid point {point}: "
                                 f"{(fly.stderr or fly.stdout).strip().splitlines()[-1:]}")
        finally:
            stop(vehicle)
        scored = subprocess.run([sys.executable, "-m", "gcs_tools", "score", str(log), "--json"],
                                capture_output=True, text=True, timeout=120)
        if scored.returncode != 0:
            raise SweepError(f"--verify: bicopter-gcs score failed on {log}: {scored.stderr.strip()}")
        sitl = json.loads(scored.stdout)["rmse_m"]
        offline = runs[(point, 0)]
        results.append({**spec.points[point], "point": point, "seed": spec.noise_seed(point, 0),
                        **{f"offline_steady_rmse_{a}_m": offline[f"steady_rmse_{a}_m"] for a in ("x", "y", "z", "3d")},
                        **{f"sitl_steady_rmse_{a}_m": sitl[a] for a in ("x", "y", "z", "3d")}, "log": str(log)})
    (out / "verify.json").write_text(json.dumps(results, indent=2) + "\n")
    return results
