"""What `bicopter-gcs fly` can fly: the paper's trajectories, waypoint files and timed targets.

Two kinds of plan:

- :class:`MissionPlan`: MAVLink mission items, uploaded with the mission protocol and flown by the
  vehicle in Mission mode. From a QGroundControl ``QGC WPL 110`` text file or a ``.plan`` JSON file.
- :class:`OffboardPlan`: a setpoint at every instant, streamed as SET_POSITION_TARGET_LOCAL_NED in
  Offboard mode. ``circle`` and ``figure8`` are the paper's trajectories (:mod:`sitl.control.trajectories`,
  position, velocity and acceleration fed forward), a CSV file holds time-stamped NED targets (held
  from one row to the next). A timed trajectory cannot be a list of waypoints, which the vehicle flies
  stop and go.

Every loader raises :class:`PlanError` with the file and line at fault.
"""

from __future__ import annotations

import csv
import io
import json
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sitl.contract.layout import R_ACC, R_POS, R_VEL, R_YAW
from sitl.contract.mission_items import ACCEPTED, MissionItem, validate
from sitl.contract.offboard import position_problem
from sitl.control.trajectories import Circle, FigureEight

WPL_HEADER = "QGC WPL 110"
FRAME_GLOBAL = 0
NAV_WAYPOINT = 16


class PlanError(Exception):
    """A mission that cannot be flown as given (file and line in the message)."""


@dataclass(frozen=True)
class MissionPlan:
    """Mission items for the vehicle's mission protocol."""

    name: str
    items: list[MissionItem]


@dataclass(frozen=True)
class Setpoint:
    """One offboard setpoint (NED); velocity and acceleration None when not fed forward."""

    position_m: tuple[float, float, float]
    velocity_m_s: tuple[float, float, float] | None
    acceleration_m_s2: tuple[float, float, float] | None
    yaw_rad: float


class OffboardPlan(ABC):
    """A setpoint stream: ``setpoint(t)`` for ``0 <= t <= duration_s`` seconds after the start.

    Parameters
    ----------
    name : str
    duration_s : float
        How long the stream lasts.
    settle_s : float
        Start of the steady-state window (one period for a periodic trajectory).
    """

    def __init__(self, name: str, duration_s: float, settle_s: float) -> None:
        self.name = name
        self.duration_s = duration_s
        self.settle_s = settle_s

    @abstractmethod
    def setpoint(self, t_s: float) -> Setpoint:
        """The setpoint ``t_s`` seconds after the stream started."""

    @property
    def start(self) -> Setpoint:
        return self.setpoint(0.0)

    def describe(self) -> dict:
        """What the score needs to know about the plan (written beside the log)."""
        return {"name": self.name, "kind": "offboard", "duration_s": self.duration_s, "settle_s": self.settle_s}


class TrajectoryPlan(OffboardPlan):
    """One of :mod:`sitl.control.trajectories` flown by offboard setpoints with velocity and acceleration."""

    def __init__(self, name: str, trajectory, duration_s: float) -> None:
        super().__init__(name, duration_s, min(trajectory.period_s, duration_s / 2))
        self.trajectory = trajectory

    def setpoint(self, t_s: float) -> Setpoint:
        ref = self.trajectory.sample(np.array([min(max(t_s, 0.0), self.duration_s)]))[0]
        return Setpoint(_floats(ref[R_POS:R_POS + 3]), _floats(ref[R_VEL:R_VEL + 3]), _floats(ref[R_ACC:R_ACC + 3]),
                        float(ref[R_YAW]))

    def describe(self) -> dict:
        return super().describe() | {"trajectory": type(self.trajectory).__name__,
                                     "parameters": vars(self.trajectory).copy()}


class TargetsPlan(OffboardPlan):
    """Time-stamped NED targets from a CSV file, each held until the next one's time."""

    def __init__(self, name: str, times_s: np.ndarray, positions_m: np.ndarray, yaw_rad: np.ndarray,
                 velocities_m_s: np.ndarray | None) -> None:
        super().__init__(name, float(times_s[-1]), 0.0)
        self.times_s, self.positions_m, self.yaw_rad = times_s, positions_m, yaw_rad
        self.velocities_m_s = velocities_m_s

    def setpoint(self, t_s: float) -> Setpoint:
        i = max(int(np.searchsorted(self.times_s, t_s, side="right")) - 1, 0)
        velocity = None if self.velocities_m_s is None else _floats(self.velocities_m_s[i])
        return Setpoint(_floats(self.positions_m[i]), velocity, None, float(self.yaw_rad[i]))


def _floats(values) -> tuple[float, float, float]:
    return tuple(float(v) for v in values)


def paper_trajectory(name: str, duration_s: float, scale: float = 1.0, altitude_m: float = 2.0) -> TrajectoryPlan:
    """The paper's ``circle`` (r = 1.3 m, pi rad/s) or ``figure8`` (1 m, pi/4 and pi/2 rad/s), scaled."""
    if not (duration_s > 0 and scale > 0 and altitude_m > 0) or not all(map(math.isfinite, (duration_s, scale,
                                                                                           altitude_m))):
        raise PlanError("duration, scale and altitude must be positive and finite")
    if name == "circle":
        trajectory = Circle(radius_m=1.3 * scale, altitude_m=altitude_m)
    elif name == "figure8":
        trajectory = FigureEight(amplitude_x_m=scale, amplitude_y_m=scale, altitude_m=altitude_m)
    else:
        raise PlanError(f"unknown trajectory {name!r} (circle or figure8)")
    return TrajectoryPlan(name, trajectory, duration_s)


def load_plan(spec: str, duration_s: float = 20.0, scale: float = 1.0, altitude_m: float = 2.0):
    """``circle``, ``figure8``, or a file (QGC WPL 110, ``.plan`` JSON, CSV of targets) -> a plan."""
    if spec in ("circle", "figure8"):
        return paper_trajectory(spec, duration_s, scale, altitude_m)
    path = Path(spec)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise PlanError(f"{spec}: no such file (and not 'circle' or 'figure8')") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanError(f"{spec}: cannot read: {exc}") from None
    if text.lstrip().startswith("QGC WPL"):
        return load_wpl(text, spec)
    if path.suffix == ".plan" or text.lstrip().startswith("{"):
        return load_qgc_plan(text, spec)
    if path.suffix == ".csv":
        return load_targets_csv(text, spec)
    raise PlanError(f"{spec}: not a QGC WPL 110 file, a .plan file or a .csv of targets")


def _number(text: str, where: str, what: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise PlanError(f"{where}: {what} is not a number: {text!r}") from None


def _item(seq: int, frame: int, command: int, params: list[float], autocontinue: int, where: str) -> MissionItem:
    """A mission item from file values (latitude and longitude in degrees), validated as the vehicle will."""
    lat, lon = (v if math.isfinite(v) else 0.0 for v in params[4:6])  # QGC leaves them empty on DO_ items
    item = MissionItem(seq, frame, command, 1 if seq == 0 else 0, autocontinue, *params[:4],
                       round(lat * 1e7), round(lon * 1e7), params[6])
    result = validate(item)
    if result != ACCEPTED:
        raise PlanError(f"{where}: the vehicle would refuse this item (MAV_MISSION_RESULT {result}: "
                        f"frame {frame}, command {command}, lat {lat}, lon {lon}, alt {params[6]})")
    return item


def load_wpl(text: str, name: str = "mission") -> MissionPlan:
    """A QGroundControl ``QGC WPL 110`` file: a header line, then one tab-separated item per line.

    Columns: index, current, frame, command, param1..4, latitude, longitude, altitude, autocontinue.
    A first row in frame 0 (absolute) with command 16 is the home position QGroundControl and ArduPilot
    write there: it is not uploaded (PX4 has no home item).
    """
    lines = text.splitlines()
    if not lines or not lines[0].strip().startswith(WPL_HEADER):
        raise PlanError(f"{name}:1: expected the header {WPL_HEADER!r}")
    items: list[MissionItem] = []
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = line.strip().split("\t") if "\t" in line else line.split()
        where = f"{name}:{number}"
        if len(fields) != 12:
            raise PlanError(f"{where}: expected 12 tab-separated fields, got {len(fields)}")
        try:
            frame, command, autocontinue = int(fields[2]), int(fields[3]), int(fields[11])
        except ValueError:
            raise PlanError(f"{where}: frame, command and autocontinue must be integers") from None
        params = [_number(f, where, f"field {i + 5}") for i, f in enumerate(fields[4:11])]
        if not items and number == 2 and frame == FRAME_GLOBAL and command == NAV_WAYPOINT:
            continue  # the home row
        items.append(_item(len(items), frame, command, params, autocontinue, where))
    if not items:
        raise PlanError(f"{name}: no mission items")
    return MissionPlan(Path(name).stem, items)


def load_qgc_plan(text: str, name: str = "mission") -> MissionPlan:
    """A QGroundControl ``.plan`` file (JSON): the SimpleItems of ``mission.items``, in order."""
    try:
        plan = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlanError(f"{name}:{exc.lineno}: not valid JSON: {exc.msg}") from None
    if not isinstance(plan, dict) or plan.get("fileType") != "Plan" or not isinstance(plan.get("mission"), dict):
        raise PlanError(f"{name}: not a QGroundControl plan (fileType 'Plan' with a 'mission')")
    raw = plan["mission"].get("items")
    if not isinstance(raw, list) or not raw:
        raise PlanError(f"{name}: the plan has no mission items")
    items: list[MissionItem] = []
    for index, entry in enumerate(raw):
        where = f"{name}: mission item {index + 1}"
        if not isinstance(entry, dict) or entry.get("type") != "SimpleItem":
            kind = entry.get("complexItemType", entry.get("type")) if isinstance(entry, dict) else type(entry).__name__
            raise PlanError(f"{where}: only SimpleItem is supported, got {kind!r}")
        params = entry.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise PlanError(f"{where}: 'params' must be a list of 7 values")
        try:
            values = [math.nan if p is None else float(p) for p in params]
            frame, command = int(entry["frame"]), int(entry["command"])
        except (KeyError, TypeError, ValueError, OverflowError):  # OverflowError: int() of a JSON 1e999
            raise PlanError(f"{where}: needs integer 'frame' and 'command' and numeric params") from None
        items.append(_item(len(items), frame, command, values, int(bool(entry.get("autoContinue", True))), where))
    return MissionPlan(Path(name).stem, items)


def load_targets_csv(text: str, name: str = "targets.csv") -> TargetsPlan:
    """A CSV of time-stamped NED targets: columns ``t, x, y, z`` and optionally ``yaw`` and ``vx, vy, vz``.

    ``t`` [s] from the start of the stream, increasing; ``x, y, z`` [m] NED from home (z negative up);
    ``yaw`` [rad]; velocities [m/s] fed forward. Each row is held until the next row's time.
    """
    reader = csv.reader(io.StringIO(text))
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise PlanError(f"{name}: empty file") from None
    missing = [c for c in ("t", "x", "y", "z") if c not in header]
    if missing:
        raise PlanError(f"{name}:1: header must name t, x, y, z (missing {', '.join(missing)})")
    has_velocity = all(c in header for c in ("vx", "vy", "vz"))
    rows = []
    for number, row in enumerate(reader, start=2):
        if not row or not "".join(row).strip():
            continue
        where = f"{name}:{number}"
        if len(row) != len(header):
            raise PlanError(f"{where}: expected {len(header)} fields, got {len(row)}")
        values = {h: _number(v, where, h) for h, v in zip(header, row, strict=True)}
        if not all(math.isfinite(v) for v in values.values()):
            raise PlanError(f"{where}: values must be finite")
        if rows and values["t"] <= rows[-1]["t"]:
            raise PlanError(f"{where}: times must increase (t = {values['t']:g} after {rows[-1]['t']:g})")
        if position_problem((values["x"], values["y"], values["z"])):
            raise PlanError(f"{where}: target out of range (|x|, |y| <= 1000 m, -500 <= z <= 10 m NED), "
                            "as the vehicle checks each setpoint")
        rows.append(values)
    if not rows:
        raise PlanError(f"{name}: no targets")
    if rows[0]["t"] < 0:
        raise PlanError(f"{name}:2: times start at t >= 0")
    times = np.array([r["t"] for r in rows])
    positions = np.array([[r["x"], r["y"], r["z"]] for r in rows])
    yaw = np.array([r.get("yaw", 0.0) for r in rows])
    velocities = np.array([[r["vx"], r["vy"], r["vz"]] for r in rows]) if has_velocity else None
    return TargetsPlan(Path(name).stem, times, positions, yaw, velocities)
