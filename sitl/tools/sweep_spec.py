"""The sweep specification (`bicopter-sweep SPEC.toml`): what to fly, the axes, and the grid they make.

A spec is a TOML file::

    vehicle = "my_vehicle.toml"   # optional: the base vehicle file, relative to the spec (default: packaged)
    trajectory = "circle"         # circle | figure8 | step | a CSV of t, x, y, z NED targets (relative to the spec)
    duration_s = 10.0             # the plan's length (circle and figure-8: at least two periods are flown;
                                  # a CSV's own last time sets its length)
    seeds = 8                     # noise seeds per grid point
    seed = 0                      # base of the seeds (optional)

    [axes]                        # every axis optional; a list, or a range
    payload_kg = [0.0, 0.1, 0.2]
    position_std_m = { linspace = [0.005, 0.04, 4] }   # numpy.linspace(start, stop, num)
    velocity_std_m_s = { geomspace = [0.01, 0.1, 3] }   # numpy.geomspace(start, stop, num)
    angle_std_rad = { logspace = [-3, -2, 3] }          # numpy.logspace(start, stop, num): 10^start .. 10^stop
    turbulence_w20_m_s = [0.0, 7.7, 15.4, 23.1]         # Dryden: none, light, moderate, severe
    controller = ["lqr", "lqg"]

Axes: ``payload_kg`` (the paper's 8 cm cube at that mass; 0 = none), the four sensor-noise standard
deviations (``position_std_m``, ``velocity_std_m_s``, ``angle_std_rad``, ``rate_std_rad_s``), the flight
mode's Bryson tolerances (:data:`TOLERANCE_AXES`, i.e. its Q and R), the air (:data:`WIND_AXES`: the
steady wind's speed and direction, the Dryden turbulence's W20, the gust's amplitude; ``[wind]`` of the
vehicle file), and ``controller``. An axis not
given keeps the base vehicle's value. The grid is every combination of the axes' values, times
``seeds``. Every mistake is refused with a message naming the key.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sitl.model.config import ConfigError, SimConfig, load_config, read_toml
from sitl.reference.trajectories import HeldTargets, targets_from_csv

TRAJECTORY_NAMES = ("circle", "figure8", "step")
NOISE_AXES = ("position_std_m", "velocity_std_m_s", "angle_std_rad", "rate_std_rad_s")
TOLERANCE_AXES = ("position_m", "velocity_m_s", "angle_rad", "rate_rad_s", "yaw_rad", "yaw_rate_rad_s",
                  "thrust_n", "roll_n", "pitch_n", "yaw_n")
"""Flight-mode Bryson tolerances (``[controller.flight]``): Q_ii = 1 / tolerance^2, R_jj = 1 / scale^2."""
WIND_AXES = {"wind_speed_m_s": "speed_m_s", "wind_from_deg": "from_deg", "turbulence_w20_m_s": "turbulence_w20_m_s",
             "gust_m_s": "gust_m_s"}
"""Axes of the air, and the ``[wind]`` key (:class:`~sitl.model.config.WindParams`) each sets."""
PLANT_AXES = ("payload_kg", *WIND_AXES)
"""Axes that change the vehicle or its air, not the controller: vehicles of one design differ in them."""
AXES = ("payload_kg", *NOISE_AXES, *TOLERANCE_AXES, *WIND_AXES, "controller")
CONTROLLERS = ("lqr", "lqg")
TOP_KEYS = {"vehicle", "trajectory", "duration_s", "seeds", "seed", "chunk_vehicles", "axes"}
GRID_LIMIT = 100_000
"""Vehicle-runs a spec may ask for without ``--force``."""
DEFAULT_CHUNK_VEHICLES = 64
"""Vehicles per task: each task is one call of the batch kernel."""


class SpecError(ValueError):
    """A sweep specification is unreadable, has an unknown key or an impossible value."""


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: the base configuration, what is flown, and the axes' values in the spec's order."""

    source: str
    base: SimConfig
    trajectory: str
    duration_s: float
    seeds: int
    seed: int
    chunk_vehicles: int
    axes: dict[str, tuple]
    text: str
    """The spec's canonical form (JSON), which :attr:`digest` is taken of."""
    targets: HeldTargets | None = None
    """The CSV's targets when ``trajectory`` is a CSV file (read once, shipped to the workers with the spec)."""
    targets_path: str | None = None

    @property
    def digest(self) -> str:
        """SHA-256 of the canonical spec: a resumed sweep must be the same sweep."""
        return hashlib.sha256(self.text.encode()).hexdigest()

    @property
    def points(self) -> list[dict]:
        """Every grid point, in a fixed order: the axes' values, one combination each."""
        names = list(self.axes)
        return [dict(zip(names, values, strict=True)) for values in itertools.product(*self.axes.values())]

    def noise_seed(self, point: int, k: int) -> int:
        """The noise seed of seed ``k`` at grid point ``point``: ``seed + j * seeds + k``, where ``j`` numbers the
        point without its controller. LQR and LQG at the same other values fly the same noise (common random
        numbers), so their differences are paired."""
        names = [n for n in self.axes if n != "controller"]
        values = self.points[point]
        j = 0
        for name in names:
            j = j * len(self.axes[name]) + self.axes[name].index(values[name])
        return self.seed + j * self.seeds + k

    @property
    def runs(self) -> int:
        """Vehicle-runs in the sweep: grid points times seeds."""
        return math.prod(len(v) for v in self.axes.values()) * self.seeds


def _axis_values(name: str, value) -> tuple:
    where = f"axes.{name}"
    if isinstance(value, dict):
        if len(value) != 1 or next(iter(value)) not in ("linspace", "geomspace", "logspace"):
            raise SpecError(f"{where}: a range is one of {{linspace, geomspace, logspace = [start, stop, num]}}")
        kind, args = next(iter(value.items()))
        if (not isinstance(args, list) or len(args) != 3
                or not all(isinstance(a, int | float) and not isinstance(a, bool) for a in args)):
            raise SpecError(f"{where}.{kind}: expected [start, stop, num]")
        start, stop, num = args
        if not (isinstance(num, int) and num >= 1) or not (math.isfinite(start) and math.isfinite(stop)):
            raise SpecError(f"{where}.{kind}: num must be a whole number >= 1 and start, stop finite")
        if kind == "geomspace" and (start <= 0 or stop <= 0):
            raise SpecError(f"{where}.geomspace: start and stop must be > 0")
        values = tuple(float(v) for v in getattr(np, kind)(start, stop, num))
    elif isinstance(value, list):
        values = tuple(value)
    else:
        raise SpecError(f"{where}: expected a list of values or a range table, got {value!r}")
    if not values:
        raise SpecError(f"{where}: empty axis")
    if name == "controller":
        bad = [v for v in values if v not in CONTROLLERS]
        if bad:
            raise SpecError(f"{where}: unknown controller {bad[0]!r}; choose from {', '.join(CONTROLLERS)}")
        return values
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise SpecError(f"{where}: every value must be a finite number, got {v!r}")
        if name in TOLERANCE_AXES and v <= 0:
            raise SpecError(f"{where}: a tolerance must be > 0, got {v!r}")
        if v < 0:
            raise SpecError(f"{where}: must be >= 0, got {v!r}")
        if name == "wind_from_deg" and v > 360:
            raise SpecError(f"{where}: a direction is in [0, 360] degrees, got {v!r}")
    if len(set(values)) != len(values):
        raise SpecError(f"{where}: repeated values")
    return tuple(float(v) for v in values)


def load_spec(path: str | Path, force: bool = False) -> SweepSpec:
    """Read and validate a spec file (see the module docstring).

    Raises
    ------
    SpecError
        With a message naming the file and the key at fault; a grid over :data:`GRID_LIMIT` vehicle-runs
        is refused unless ``force``.
    """
    path = Path(path)
    try:
        tree = read_toml(path)
    except ConfigError as exc:
        raise SpecError(str(exc)) from None
    try:
        return _build(path, tree, force)
    except SpecError as exc:
        raise SpecError(f"{path}: {exc}") from None


def _build(path: Path, tree: dict, force: bool) -> SweepSpec:
    unknown = sorted(set(tree) - TOP_KEYS)
    if unknown:
        raise SpecError(f"unknown key '{unknown[0]}'")
    axes_tree = tree.get("axes", {})
    if not isinstance(axes_tree, dict):
        raise SpecError("'axes' must be a table")
    unknown = [k for k in axes_tree if k not in AXES]
    if unknown:
        raise SpecError(f"unknown key 'axes.{unknown[0]}'; the axes are {', '.join(AXES)}")
    trajectory = tree.get("trajectory", "circle")
    targets = targets_path = None
    if isinstance(trajectory, str) and trajectory.endswith(".csv"):
        targets_path = path.parent / trajectory
        try:
            targets = targets_from_csv(targets_path.read_text(), str(targets_path))
        except OSError as exc:
            raise SpecError(f"trajectory: cannot read {targets_path}: {exc}") from None
        except ValueError as exc:
            raise SpecError(f"trajectory: {exc}") from None
    elif trajectory not in TRAJECTORY_NAMES:
        raise SpecError(f"trajectory: {trajectory!r} is not one of {', '.join(TRAJECTORY_NAMES)} or a .csv file")
    duration = tree.get("duration_s", 10.0)
    if isinstance(duration, bool) or not isinstance(duration, int | float) or not (
            math.isfinite(duration) and duration > 0):
        raise SpecError(f"duration_s: must be a number > 0, got {duration!r}")
    integers = {}
    for key, default, low in (("seeds", 1, 1), ("seed", 0, 0), ("chunk_vehicles", DEFAULT_CHUNK_VEHICLES, 1)):
        value = tree.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise SpecError(f"{key}: must be a whole number >= {low}, got {value!r}")
        integers[key] = value
    vehicle = tree.get("vehicle")
    try:
        if vehicle is None:
            base = load_config()
        elif isinstance(vehicle, str):
            base = load_config(path.parent / vehicle)
        else:
            raise SpecError(f"vehicle: expected a file name, got {vehicle!r}")
    except ConfigError as exc:
        raise SpecError(f"vehicle: {exc}") from None
    axes = {name: _axis_values(name, value) for name, value in axes_tree.items()}
    if not axes:
        axes = {"controller": ("lqg" if base.controller.estimator == "kalman" else "lqr",)}
    base_digest = hashlib.sha256(repr(base).encode()).hexdigest()  # the vehicle file's content, not its name
    csv_digest = None if targets_path is None else hashlib.sha256(targets_path.read_bytes()).hexdigest()
    spec_text = json.dumps({"trajectory": trajectory, "targets": csv_digest, "duration_s": float(duration), **integers,
                            "vehicle": base_digest, "axes": {k: list(v) for k, v in axes.items()}})
    spec = SweepSpec(str(path), base, trajectory, float(duration), integers["seeds"], integers["seed"],
                     integers["chunk_vehicles"], axes, spec_text, targets,
                     None if targets_path is None else str(targets_path))
    if spec.runs > GRID_LIMIT and not force:
        raise SpecError(f"the grid is {spec.runs} vehicle-runs, more than {GRID_LIMIT}: pass --force to run it")
    return spec
