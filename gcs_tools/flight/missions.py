"""What `bicopter-gcs fly` can fly: the paper's trajectories, waypoint files and timed targets.

Two kinds of plan:

- :class:`MissionPlan`: MAVLink mission items, uploaded with the mission protocol and flown by the
  vehicle in Mission mode. From a QGroundControl ``QGC WPL 110`` text file or a ``.plan`` JSON file.
- :class:`OffboardPlan`: a setpoint at every instant, streamed as SET_POSITION_TARGET_LOCAL_NED in
  Offboard mode. ``circle`` and ``figure8`` are the paper's trajectories (:mod:`sitl.reference.trajectories`,
  position, velocity and acceleration fed forward), a CSV file holds time-stamped NED targets (held
  from one row to the next). A timed trajectory cannot be a list of waypoints, which the vehicle flies
  stop and go.

Every loader raises :class:`PlanError` with the file and line at fault.
"""

from __future__ import annotations

import json
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sitl.contract.layout import R_ACC, R_POS, R_VEL, R_YAW
from sitl.contract.mission_items import ACCEPTED, MissionItem, validate
from sitl.reference.trajectories import Circle, FigureEight, HeldTargets, targets_from_csv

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
    """One of :mod:`sitl.reference.trajectories` flown by offboard setpoints with velocity and acceleration."""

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
    """Time-stamped NED targets from a CSV file, each held until the next one's time
    (:class:`sitl.reference.trajectories.HeldTargets`)."""

    def __init__(self, name: str, targets: HeldTargets) -> None:
        super().__init__(name, targets.duration_s, 0.0)
        self.targets = targets

    def setpoint(self, t_s: float) -> Setpoint:
        t = self.targets
        i = t.index(t_s)
        velocity = None if t.velocities_m_s is None else _floats(t.velocities_m_s[i])
        return Setpoint(_floats(t.positions_m[i]), velocity, None, float(t.yaw_rad[i]))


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
    """A CSV of time-stamped NED targets (:func:`sitl.reference.trajectories.targets_from_csv`) as a plan."""
    try:
        return TargetsPlan(Path(name).stem, targets_from_csv(text, name))
    except ValueError as exc:
        raise PlanError(str(exc)) from None
