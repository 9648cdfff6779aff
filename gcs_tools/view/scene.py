"""What `bicopter-gcs view` shows, on Rerun: each flight series as entities of a 3D scene and of time series.

One entity tree per vehicle (``v`` = ``vehicle_<sysid>``), on the ``vehicle_time`` timeline (seconds of the
vehicle's clock, so that a replay can be scrubbed and a live view shows the vehicle's time, not ours)::

    world                             NED, as MAVLink's local frame: x north, y east, z down (rr.ViewCoordinates
                                      FRD); axes N, E, D labelled; home at the origin; mission waypoints
    world/v/body                      the truth: position and attitude (ZYX Euler angles as a quaternion)
    world/v/body/airframe             the two arms and the hub (static; arm length and rotor height from the
                                      vehicle file)
    world/v/body/rotor_right|left     each rotor, tilted by its servo angle; its child ``thrust`` is the
                                      rotor's thrust vector, THRUST_M_PER_N metres per newton
    world/v/estimate                  the estimate (position, attitude), a second airframe beside the truth
    world/v/reference                 the reference point being flown
    world/v/path/truth|estimate|reference   the last ``trail_s`` seconds behind, redrawn ``frame_hz`` a second
    world/v/path/ahead                the reference of the next ``ahead_s`` seconds (replays: a live view has no
                                      future reference to show)
    plots/v/position/x|y|z/reference|estimate|truth     [m]
    plots/v/attitude/roll|pitch|yaw/estimate|truth      [deg]
    plots/v/inputs/u1..u4/commanded|applied             [N]
    plots/v/saturation/saturated      1 while an actuator limit clipped the command (the status mask over
                                      MAVLink; commanded != applied on Zenoh, which has no mask)
    plots/v/estimator_error/x|y|z|norm                  estimate - truth [m], at the estimate's times
    plots/v/wind/n|e|d                [m/s]  the air's velocity (bicopter-sitl's WIND_COV: the simulated air)
    plots/v/battery/voltage_v|current_a
    events/v                          mode and arming changes, STATUSTEXT

The rotor drawing: the right rotor at body ``(0, +L, -h)``, the left at ``(0, -L, -h)`` (FRD), each thrust
``F (-sin g, 0, -cos g)`` in body axes, i.e. the horizontal part along -x as the paper's x equation moves the
vehicle (``x_ddot = -c_theta c_psi u3 / m`` at level attitude). The paper's rotational equations are decoupled
double integrators, not rigid-body torques, so the picture makes no claim about which side's thrust rolls the
vehicle which way. Non-finite rows are left out of the 3D scene (they stay in the plots, as gaps).

Every series arrives as columns (:meth:`Scene.send`): a replay sends each whole series once, a live view
sends what arrived since its last batch. The same code draws both.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from gcs_tools.defaults import VIEW_TRAIL_S
from gcs_tools.logs.flightlog import COLUMNS, Series
from sitl.contract.layout import rotor_thrust_vectors
from sitl.contract.modes import mode_name
from sitl.contract.offboard import euler_to_quaternion
from sitl.contract.wire import RESTART_JUMP_S

TIMELINE = "vehicle_time"
AHEAD_S = 3.0
FRAME_HZ = 10.0
THRUST_M_PER_N = 0.05
"""Arrow length per newton of rotor thrust: hover (about 3.6 N a rotor) draws 18 cm."""
ROTOR_RADIUS_M = 0.1
TRUTH_RGB = (255, 140, 0)
ESTIMATE_RGB = (0, 170, 255)
REFERENCE_RGB = (40, 200, 90)
AHEAD_RGB = (150, 240, 170)
AIRFRAME_RGB = (70, 70, 70)
THRUST_RGB = (230, 40, 40)
AXIS_NAMES = ("x", "y", "z")
SERIES_STYLE = {"truth": (TRUTH_RGB, "truth"), "estimate": (ESTIMATE_RGB, "estimate"),
                "reference": (REFERENCE_RGB, "reference"), "applied": (TRUTH_RGB, "applied"),
                "commanded": (ESTIMATE_RGB, "commanded")}
ESTIMATE_SLACK_S = 0.0015
"""The truth matched to an estimate: the latest at or before the estimate's time plus this (one tick's rounding)."""


@dataclass(frozen=True)
class Airframe:
    """The drawing's dimensions: arm length L and rotor height h above the centre of gravity [m]."""

    arm_length_m: float = 0.225
    rotor_height_m: float = 0.042

    @classmethod
    def from_vehicle_file(cls, path: Path | None = None) -> Airframe:
        """The ``[vehicle]`` dimensions of a vehicle file (bicopter-sitl's TOML); the package's defaults file
        when ``path`` is None. Read as data: the ground station loads none of the simulator's code."""
        if path is None:
            import sitl

            path = Path(sitl.__file__).parent / "model" / "defaults" / "vehicle.toml"
        try:
            table = tomllib.loads(Path(path).read_text()).get("vehicle", {})
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise ValueError(f"vehicle file {path}: {exc}") from None
        values = {}
        for key in ("arm_length_m", "rotor_height_m"):
            value = table.get(key, getattr(cls, key))
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
                raise ValueError(f"vehicle file {path}: [vehicle] {key} must be a finite number >= 0, got {value!r}")
            values[key] = float(value)
        return cls(**values)

    def rotor_positions(self) -> dict[str, tuple[float, float, float]]:
        """Body FRD position of each rotor's centre."""
        return {"right": (0.0, self.arm_length_m, -self.rotor_height_m),
                "left": (0.0, -self.arm_length_m, -self.rotor_height_m)}


def quaternions_xyzw(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(n, 4) quaternions (x, y, z, w), Rerun's order, of ZYX Euler angles [rad]."""
    out = np.empty((len(roll), 4))
    for i, angles in enumerate(zip(roll, pitch, yaw, strict=True)):
        w, x, y, z = euler_to_quaternion(*angles)
        out[i] = x, y, z, w
    return out


def vehicle_entity(sysid: int) -> str:
    return f"vehicle_{sysid}"


@dataclass
class _Track:
    """What the scene keeps of one vehicle: recent samples for its trails and the estimator error."""

    sysid: int
    history: dict[str, Series] = field(default_factory=dict)
    next_frame_s: float | None = None
    last_t_s: float = -math.inf
    series_end_s: dict[str, float] = field(default_factory=dict)
    """The last time of each series: one that starts again well before it is a restart."""
    mode: tuple[int, int] | None = None
    samples: int = 0


class Scene:
    """Draws vehicles' series into a Rerun recording (see the module docstring for the entities).

    Parameters
    ----------
    rec : rerun.RecordingStream
    airframe : Airframe
    trail_s, ahead_s : float
        Seconds of path drawn behind the vehicle and of reference ahead of it.
    frame_hz : float
        How often (per second of vehicle time) the paths are redrawn.
    on_new_vehicle : callable, optional
        Called with the sorted sysids whenever a vehicle appears (the view re-sends its blueprint).
    """

    def __init__(self, rec: rr.RecordingStream, airframe: Airframe = Airframe(), trail_s: float = VIEW_TRAIL_S,
                 ahead_s: float = AHEAD_S, frame_hz: float = FRAME_HZ, on_new_vehicle=None) -> None:
        self.rec = rec
        self.airframe = airframe
        self.trail_s, self.ahead_s, self.frame_period_s = trail_s, ahead_s, 1.0 / frame_hz
        self.on_new_vehicle = on_new_vehicle
        self.tracks: dict[int, _Track] = {}
        rec.log("world", rr.ViewCoordinates.FRD, static=True)
        rec.log("world/axes", rr.Arrows3D(vectors=np.eye(3), colors=[(200, 60, 60), (60, 160, 60), (60, 90, 220)],
                                          labels=["N (x)", "E (y)", "D (z)"], show_labels=True), static=True)
        rec.log("world/home", rr.Points3D([[0.0, 0.0, 0.0]], radii=0.04, colors=[(0, 0, 0)], labels=["home"],
                                          show_labels=True), static=True)

    # -- vehicles ------------------------------------------------------------------------------------------

    def track(self, sysid: int) -> _Track:
        """The vehicle's track; its static entities are logged the first time it is seen."""
        track = self.tracks.get(sysid)
        if track is None:
            track = self.tracks[sysid] = _Track(sysid)
            self._static_vehicle(sysid)
            if self.on_new_vehicle is not None:
                self.on_new_vehicle(sorted(self.tracks))
        return track

    def _static_vehicle(self, sysid: int) -> None:
        rec, v, frame = self.rec, vehicle_entity(sysid), self.airframe
        ring = np.array([[ROTOR_RADIUS_M * math.cos(a), ROTOR_RADIUS_M * math.sin(a), 0.0]
                         for a in np.linspace(0.0, 2 * math.pi, 25)])
        rotors = frame.rotor_positions()
        arms = [np.array([[0.0, 0.0, 0.0], position]) for position in rotors.values()]
        for body, rgb in ((f"world/{v}/body", AIRFRAME_RGB), (f"world/{v}/estimate", ESTIMATE_RGB)):
            rec.log(f"{body}/airframe", rr.LineStrips3D(arms, radii=0.008, colors=[rgb]), static=True)
            rec.log(f"{body}/hub", rr.Boxes3D(half_sizes=[[0.04, 0.03, 0.02]], colors=[rgb]), static=True)
        rec.log(f"world/{v}/body/label", rr.Points3D([[0.0, 0.0, 0.0]], radii=0.001, labels=[f"vehicle {sysid}"],
                                                     show_labels=True), static=True)
        for side in rotors:
            # Only the ring is static: static data would hide the rotor's and the thrust's samples.
            rec.log(f"world/{v}/body/rotor_{side}/ring", rr.LineStrips3D([ring], radii=0.005, colors=[AIRFRAME_RGB]),
                    static=True)
        self._styles(v)

    def _styles(self, v: str) -> None:
        """Colours and names of the lines (static, once per vehicle)."""
        leaves = [(f"plots/{v}/position/{a}/{s}", s) for a in AXIS_NAMES for s in ("reference", "estimate", "truth")]
        leaves += [(f"plots/{v}/attitude/{a}/{s}", s) for a in ("roll", "pitch", "yaw") for s in ("estimate", "truth")]
        leaves += [(f"plots/{v}/inputs/u{k}/{s}", s) for k in range(1, 5) for s in ("commanded", "applied")]
        for path, series in leaves:
            rgb, label = SERIES_STYLE[series]
            name = path.split("/")[-2] + " " + label
            self.rec.log(path, rr.SeriesLines(colors=[rgb], names=[name], widths=[1.5]), static=True)

    # -- series --------------------------------------------------------------------------------------------

    def send(self, sysid: int, name: str, t_s: np.ndarray, values: np.ndarray) -> None:
        """Draw samples of one series (a name and the columns of :data:`gcs_tools.logs.flightlog.COLUMNS`).

        Samples must come in time order per series. A vehicle clock that jumps back (a restart) starts the
        vehicle's paths afresh.
        """
        t_s = np.asarray(t_s, dtype=float)
        values = np.asarray(values, dtype=float).reshape(len(t_s), len(COLUMNS[name]))
        if not len(t_s):
            return
        track = self.track(sysid)
        if t_s[0] + RESTART_JUMP_S < track.series_end_s.get(name, -math.inf):
            track.history.clear()
            track.series_end_s.clear()
            track.next_frame_s = None
            track.mode = None
            track.last_t_s = -math.inf
            self.event(sysid, float(t_s[0]), "the vehicle's clock went back: a restart", level="WARN")
        track.series_end_s[name] = float(t_s[-1])
        track.last_t_s = max(track.last_t_s, float(t_s[-1]))
        track.samples += len(t_s)
        if name in ("truth", "estimate", "attitude", "reference"):
            self._remember(track, name, t_s, values)
        getattr(self, f"_send_{name}")(track, vehicle_entity(sysid), t_s, values)

    def event(self, sysid: int, t_s: float, text: str, level: str = "INFO") -> None:
        self.track(sysid)
        self.rec.send_columns(f"events/{vehicle_entity(sysid)}", indexes=[self._time([t_s])],
                              columns=rr.TextLog.columns(text=[text], level=[level]))

    def mission(self, points_ned: list[tuple[float, float, float]], labels: list[str]) -> None:
        """Mission waypoints (local NED) and the legs between them (static: the plan, not its progress)."""
        if not points_ned:
            return
        points = np.asarray(points_ned, dtype=float)
        self.rec.log("world/mission", rr.Points3D(points, radii=0.05, colors=[(120, 60, 200)], labels=labels,
                                                  show_labels=True), static=True)
        self.rec.log("world/mission/legs", rr.LineStrips3D([points], radii=0.01, colors=[(120, 60, 200)]),
                     static=True)

    def advance(self) -> None:
        """Redraw the paths at every frame time up to each vehicle's latest truth (or estimate) sample."""
        for track in self.tracks.values():
            v = vehicle_entity(track.sysid)
            flown = track.history.get("truth") or track.history.get("estimate")
            if flown is None or not len(flown):
                continue
            if track.next_frame_s is None:
                track.next_frame_s = math.ceil(flown.t_s[0] / self.frame_period_s) * self.frame_period_s
            frames = np.arange(track.next_frame_s, flown.t_s[-1] + 1e-9, self.frame_period_s)
            if not len(frames):
                continue
            track.next_frame_s = float(frames[-1] + self.frame_period_s)
            for name, rgb in (("truth", TRUTH_RGB), ("estimate", ESTIMATE_RGB), ("reference", REFERENCE_RGB)):
                series = track.history.get(name)
                if series is not None and len(series):
                    self._strips(f"world/{v}/path/{name}", frames, series, frames - self.trail_s, frames, rgb)
            reference = track.history.get("reference")
            if reference is not None and len(reference) and reference.t_s[-1] > frames[0]:
                self._strips(f"world/{v}/path/ahead", frames, reference, frames, frames + self.ahead_s, AHEAD_RGB)
            self._forget(track, float(frames[-1]) - self.trail_s - 1.0)

    # -- one method per series -----------------------------------------------------------------------------

    def _send_truth(self, track, v, t, values):
        self._positions(v, "truth", t, values)
        roll, pitch, yaw = (values[:, COLUMNS["truth"].index(a)] for a in ("roll", "pitch", "yaw"))
        self._angles(v, "truth", t, roll, pitch, yaw)
        keep = np.isfinite(values[:, :3]).all(axis=1) & np.isfinite(np.c_[roll, pitch, yaw]).all(axis=1)
        if keep.any():
            self.rec.send_columns(f"world/{v}/body", indexes=[self._time(t[keep])],
                                  columns=rr.Transform3D.columns(translation=values[keep, :3],
                                                                 quaternion=quaternions_xyzw(roll[keep], pitch[keep],
                                                                                             yaw[keep])))

    def _send_estimate(self, track, v, t, values):
        self._positions(v, "estimate", t, values)
        keep = np.isfinite(values[:, :3]).all(axis=1)
        if keep.any():
            self.rec.send_columns(f"world/{v}/estimate", indexes=[self._time(t[keep])],
                                  columns=rr.Transform3D.columns(translation=values[keep, :3]))
        truth = track.history.get("truth")
        if truth is None or not len(truth):
            return
        error = values[:, :3] - truth.at(t, slack_s=ESTIMATE_SLACK_S)[:, :3]
        index = [self._time(t)]
        for k, axis in enumerate(AXIS_NAMES):
            self.rec.send_columns(f"plots/{v}/estimator_error/{axis}", indexes=index,
                                  columns=rr.Scalars.columns(scalars=error[:, k]))
        self.rec.send_columns(f"plots/{v}/estimator_error/norm", indexes=index,
                              columns=rr.Scalars.columns(scalars=np.linalg.norm(error, axis=1)))

    def _send_attitude(self, track, v, t, values):
        roll, pitch, yaw = values[:, 0], values[:, 1], values[:, 2]
        self._angles(v, "estimate", t, roll, pitch, yaw)
        keep = np.isfinite(values[:, :3]).all(axis=1)
        if keep.any():
            self.rec.send_columns(f"world/{v}/estimate", indexes=[self._time(t[keep])],
                                  columns=rr.Transform3D.columns(quaternion=quaternions_xyzw(roll[keep], pitch[keep],
                                                                                             yaw[keep])))

    def _send_reference(self, track, v, t, values):
        self._positions(v, "reference", t, values)
        keep = np.isfinite(values[:, :3]).all(axis=1)
        if keep.any():
            n = int(keep.sum())
            self.rec.send_columns(f"world/{v}/reference", indexes=[self._time(t[keep])],
                                  columns=rr.Points3D.columns(positions=values[keep, :3], radii=np.full(n, 0.03),
                                                              colors=np.tile(REFERENCE_RGB, (n, 1))))

    def _send_inputs(self, track, v, t, values):
        index = [self._time(t)]
        for k in range(4):
            for label, column in (("applied", k), ("commanded", 4 + k)):
                self.rec.send_columns(f"plots/{v}/inputs/u{k + 1}/{label}", indexes=index,
                                      columns=rr.Scalars.columns(scalars=values[:, column]))
        saturated = (np.nan_to_num(values[:, 8], nan=0.0) != 0).astype(float)
        self.rec.send_columns(f"plots/{v}/saturation/saturated", indexes=index,
                              columns=rr.Scalars.columns(scalars=saturated))
        keep = np.isfinite(values[:, :4]).all(axis=1)
        if not keep.any():
            return
        u = values[keep, :4]
        v_right, h_right, v_left, h_left = rotor_thrust_vectors(u[:, 0], u[:, 1], u[:, 2], u[:, 3])
        kept = [self._time(t[keep])]
        rotors = self.airframe.rotor_positions()
        for side, vertical, horizontal in (("right", v_right, h_right), ("left", v_left, h_left)):
            rotor = f"world/{v}/body/rotor_{side}"
            thrust = np.hypot(vertical, horizontal)
            tilt = np.arctan2(horizontal, vertical)
            # The rotor's -z axis turned by the tilt about body y gives (-sin g, 0, -cos g): see the docstring.
            quaternion = np.c_[np.zeros(len(tilt)), np.sin(tilt / 2), np.zeros(len(tilt)), np.cos(tilt / 2)]
            translation = np.tile(rotors[side], (len(tilt), 1))
            self.rec.send_columns(rotor, indexes=kept,
                                  columns=rr.Transform3D.columns(translation=translation, quaternion=quaternion))
            vectors = np.c_[np.zeros(len(thrust)), np.zeros(len(thrust)), -THRUST_M_PER_N * thrust]
            n = len(thrust)
            self.rec.send_columns(f"{rotor}/thrust", indexes=kept,
                                  columns=rr.Arrows3D.columns(vectors=vectors, radii=np.full(n, 0.01),
                                                              colors=np.tile(THRUST_RGB, (n, 1))))

    def _send_wind(self, track, v, t, values):
        index = [self._time(t)]
        for k, axis in enumerate(("n", "e", "d")):
            self.rec.send_columns(f"plots/{v}/wind/{axis}", indexes=index,
                                  columns=rr.Scalars.columns(scalars=values[:, k]))

    def _send_battery(self, track, v, t, values):
        index = [self._time(t)]
        for k, name in ((0, "voltage_v"), (1, "current_a")):
            self.rec.send_columns(f"plots/{v}/battery/{name}", indexes=index,
                                  columns=rr.Scalars.columns(scalars=values[:, k]))

    def _send_modes(self, track, v, t, values):
        for t_s, (custom, armed) in zip(t, values, strict=True):
            mode = (int(custom), int(armed > 0))
            if mode != track.mode:
                track.mode = mode
                self.event(track.sysid, float(t_s), f"{mode_name(mode[0])}, {'armed' if mode[1] else 'disarmed'}")

    def _send_landed(self, track, v, t, values):
        """The landed state shows through the modes and the path; nothing of its own."""

    def _send_setpoints(self, track, v, t, values):
        """What a ground station sent is not the vehicle's; the reference it flew is drawn instead."""

    # -- helpers -------------------------------------------------------------------------------------------

    @staticmethod
    def _time(t_s) -> rr.TimeColumn:
        return rr.TimeColumn(TIMELINE, duration=np.asarray(t_s, dtype=float))

    def _positions(self, v, label, t, values):
        index = [self._time(t)]
        for k, axis in enumerate(AXIS_NAMES):
            self.rec.send_columns(f"plots/{v}/position/{axis}/{label}", indexes=index,
                                  columns=rr.Scalars.columns(scalars=values[:, k]))

    def _angles(self, v, label, t, roll, pitch, yaw):
        index = [self._time(t)]
        for axis, angle in (("roll", roll), ("pitch", pitch), ("yaw", yaw)):
            self.rec.send_columns(f"plots/{v}/attitude/{axis}/{label}", indexes=index,
                                  columns=rr.Scalars.columns(scalars=np.degrees(angle)))

    @staticmethod
    def _remember(track: _Track, name: str, t: np.ndarray, values: np.ndarray) -> None:
        old = track.history.get(name)
        if old is None:
            track.history[name] = Series(COLUMNS[name], t.copy(), values.copy())
        else:
            track.history[name] = Series(COLUMNS[name], np.r_[old.t_s, t], np.vstack([old.values, values]))

    @staticmethod
    def _forget(track: _Track, before_s: float) -> None:
        """Drop samples no path will draw again (a live view runs for hours)."""
        for name, series in track.history.items():
            if len(series) and series.t_s[0] < before_s:
                track.history[name] = series.window(before_s, math.inf)

    def _strips(self, entity, frames, series, starts, ends, rgb):
        strips = []
        for start, end in zip(starts, ends, strict=True):
            lo, hi = np.searchsorted(series.t_s, [start, end], side="right")
            points = series.values[lo:hi, :3]
            strips.append(points[np.isfinite(points).all(axis=1)])
        self.rec.send_columns(entity, indexes=[self._time(frames)],
                              columns=rr.LineStrips3D.columns(strips=strips, radii=np.full(len(strips), 0.006),
                                                              colors=np.tile(rgb, (len(strips), 1))))


def blueprint(sysids: list[int], window_s: float | None = None) -> rrb.Blueprint:
    """The layout: the 3D scene on the left, each vehicle's panels in a tab on the right; with ``window_s``,
    the plots show the last that many seconds before the time cursor (a live view scrolls, and draws less)."""
    ranges = None if window_s is None else rrb.VisibleTimeRange(
        TIMELINE, start=rrb.TimeRangeBoundary.cursor_relative(seconds=-window_s),
        end=rrb.TimeRangeBoundary.cursor_relative())

    def plot(name: str, origin: str, **kwargs) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(name=name, origin=origin, time_ranges=ranges, **kwargs)

    tabs = []
    for sysid in sysids:
        v = vehicle_entity(sysid)
        p = f"/plots/{v}"
        views = [plot(f"{axis} [m]", f"{p}/position/{axis}") for axis in AXIS_NAMES]
        views += [
            plot("attitude [deg]", f"{p}/attitude"),
            plot("u1 [N]", f"{p}/inputs/u1"),
            plot("u2, u3, u4 [N]", f"{p}/inputs",
                 contents=[f"+ {p}/inputs/u2/**", f"+ {p}/inputs/u3/**", f"+ {p}/inputs/u4/**"]),
            plot("saturated", f"{p}/saturation"),
            plot("estimator error [m]", f"{p}/estimator_error"),
            plot("wind [m/s]", f"{p}/wind"),
            plot("battery [V, A]", f"{p}/battery"),
            rrb.TextLogView(name="events", origin=f"/events/{v}"),
        ]
        tabs.append(rrb.Grid(*views, name=f"vehicle {sysid}", grid_columns=3))
    right = rrb.Tabs(*tabs) if len(tabs) > 1 else (tabs[0] if tabs else rrb.TextLogView(origin="/events"))
    # The eye south-west of home and above it, looking at the paper's 2 m altitude; up is -D.
    eye = rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=[-3.5, -4.0, -4.5], look_target=[0.0, 0.0, -1.5],
                            eye_up=[0.0, 0.0, -1.0])
    scene = rrb.Spatial3DView(name="scene (NED: x north, y east, z down)", origin="/world", eye_controls=eye)
    return rrb.Blueprint(rrb.Horizontal(scene, right, column_shares=[2, 3]),
                         collapse_panels=True)
