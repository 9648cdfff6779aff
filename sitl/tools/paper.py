"""Reproduction of the paper's tables: ranks, altitude response, circle and figure-8 RMSE.

Everything here is computed from simulations on each call; the only numbers typed in are the paper's
published values, in :data:`PAPER_ALTITUDE` and :data:`PAPER_TRACKING`, labelled as such.

Paper mode is run at :data:`PAPER_RATE_HZ` (physics and control). The paper integrates a continuous
loop with ode45; our loop is sampled, and ``dlqr`` at the control rate (see :mod:`sitl.control.controller`)
approaches the continuous gains as the rate rises: at 10 kHz the altitude gain is within a few per
cent of the continuous ``sqrt(q / r)``, at 250 Hz it is 5x smaller for Q = 700 I. The 250 Hz result
is reported beside, scored and ranked, but it is not eligible as the paper's reading: its gain is not
the paper's design.

The altitude table is scored as the mean relative error over its 25 entries other than overshoot
(:data:`SCORED_KEYS`); overshoot is reported as a difference in percentage points.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from sitl.autopilot.commander import AutopilotParams
from sitl.contract.layout import PITCH, R_POS, ROLL, X, Y, Z
from sitl.control.controller import ControllerDesign, design
from sitl.model.config import SimConfig, load_config
from sitl.model.linear import paper_matrices, ranks
from sitl.reference import step_response
from sitl.reference.held_setpoints import OFFBOARD_SETPOINT_HZ
from sitl.reference.paper_values import PAPER_ALTITUDE, PAPER_TRACKING
from sitl.reference.trajectories import AltitudeStep, Approached, Circle, FigureEight, WaypointPath
from sitl.sim import offline as sim

PAPER_RATE_HZ = 10_000.0
ALTITUDE_DURATION_S = 10.0
STEP_KEYS = ("rise_time_s", "settling_time_s", "settling_min_m", "settling_max_m", "overshoot_pct", "rmse_m")
SCORED_KEYS = tuple(k for k in STEP_KEYS if k != "overshoot_pct")
"""The 25 entries the altitude table is scored on (5 characteristics x 5 Q). Overshoot is left out of the
mean: three of the paper's overshoots are tiny (0.0227, 0.1095, 1.3647 %), so relative errors against
them give any reading without overshoot a fixed floor and punish a real overshoot without bound. It is
reported beside, as a difference in percentage points."""

TRAJECTORIES = {"circle": Circle, "figure8": FigureEight}


@dataclass(frozen=True)
class AltitudeReading:
    """One reading of the paper's altitude scenario: what is flown and how.

    ``gain`` is "lqr" (the paper's ``K = lqr(A, B, Q, R)``; the table's caption says "with LQR control") or
    "lqg" (its LQG gain ``K = lqr(A - L C, B, Q, R)`` applied to the true state, as its text's "u = -K x"
    reads). ``eligible`` is False for a reading whose gain is not the paper's design.
    """

    name: str
    description: str
    trajectory: Callable
    gravity_feedforward: bool
    rate_hz: float = PAPER_RATE_HZ
    reference: str = "position"
    gain: str = "lqr"
    eligible: bool = True
    why_not: str = ""

    @property
    def respects_caption(self) -> bool:
        """The table's caption: "Response characteristics at altitude Bicopter with LQR control"."""
        return self.gain == "lqr"


ALTITUDE_READINGS = (
    AltitudeReading("circle_z", "z channel of the circle-tracking run (x, y follow the circle, position-only "
                    "reference), no gravity feed-forward, LQR gain on the true state", Circle, False),
    AltitudeReading("circle_z_full_reference", "as circle_z with the circle's reference velocities in x_ref "
                    "too (position + velocity reference)", Circle, False, reference="position_velocity"),
    AltitudeReading("circle_z_lqg_gain", "as circle_z with the paper's LQG gain K = lqr(A - L C, B, Q, R) on the "
                    "true state", Circle, False, gain="lqg"),
    AltitudeReading("circle_z_lqg_gain_full_reference", "the paper's LQG gain on the true state, position + "
                    "velocity reference", Circle, False, reference="position_velocity", gain="lqg"),
    AltitudeReading("step", "pure altitude step to 2 m, no gravity feed-forward, LQR gain on the true state",
                    AltitudeStep, False),
    AltitudeReading("step_gravity_ff", "pure altitude step to 2 m with u1 = m g - K (x - x_ref)",
                    AltitudeStep, True),
    AltitudeReading("circle_z_250hz", "as circle_z, run at 250 Hz instead of 10 kHz", Circle, False, 250.0,
                    eligible=False, why_not="its gain is dlqr's at 250 Hz, not the paper's: the altitude gain is "
                    "about 5x below the continuous sqrt(q / r)"),
)

# LQG readings of the tracking scenario (the paper's text admits each): description, gain design, and
# whether the observer is in the loop.
LQG_READINGS = {
    "observer": ("observer in the loop, K = lqr(A - L C, B, Q, R) as printed", "paper", True),
    "separation": ("observer in the loop, K = lqr(A, B, Q, R) (separation principle)", "separation", True),
    "no_observer": ("the text's 'u = -K x': the LQG gain K = lqr(A - L C, B, Q, R) on the true state",
                    "paper", False),
}


def paper_config(rate_hz: float = PAPER_RATE_HZ, q_variant: int = 5, estimator: str = "none",
                 lqg_gain: str = "paper", gravity_feedforward: bool = False, payload: bool = False,
                 seed: int = 0, reference: str = "position", ground: bool = True) -> SimConfig:
    """A paper-mode configuration: noise-free (the paper's w and v are design values), payload optional.

    ``ground`` False removes the ground plane, as the paper's ode45 model has none. Paper mode flies no
    drag (:meth:`~sitl.model.config.SimConfig.plant_with`).
    """
    return load_config(overrides={
        "vehicle": {"ground_contact": ground},
        "timing": {"physics_hz": rate_hz, "control_hz": rate_hz},
        "payload": {"attached": payload},
        "noise": {"preset": "none", "seed": seed},
        "controller": {"mode": "paper", "estimator": estimator, "paper": {
            "q_variant": q_variant, "lqg_gain": lqg_gain, "gravity_feedforward": gravity_feedforward,
            "reference": reference}},
    })


def lqg_gain_on_true_state(config: SimConfig) -> ControllerDesign:
    """The paper's LQG gain ``K = lqr(A - L C, B, Q, R)`` applied to the true state (no observer in the loop).

    ``config`` is a paper-mode LQR configuration (estimator "none"); the gain comes from the same
    configuration with the paper's observer.
    """
    lqg = replace(config, controller=replace(config.controller, estimator="kalman",
                                             paper=replace(config.controller.paper, lqg_gain="paper")))
    state_feedback = design(config)
    return replace(state_feedback, K=design(lqg).K,
                   notes=state_feedback.notes + ("gain of the paper's LQG, no observer",))


def reading_design(reading: AltitudeReading, q_variant: int) -> tuple[SimConfig, ControllerDesign]:
    """Configuration and controller of one altitude run of ``reading``."""
    config = paper_config(reading.rate_hz, q_variant, gravity_feedforward=reading.gravity_feedforward,
                          reference=reading.reference)
    return config, (lqg_gain_on_true_state(config) if reading.gain == "lqg" else design(config))


def step_characteristics(t_s: np.ndarray, altitude_m: np.ndarray, reference_m: float) -> dict[str, float]:
    """Rise time (10-90 %), 2 % settling time, settling min/max, overshoot and RMSE of a step.

    python-control's ``step_info`` on the response data, with the final value taken as the last
    sample (MATLAB's ``stepinfo`` convention for data): rise and settling are measured against where
    the response settles, not against the reference. RMSE is against the reference over the whole run.
    """
    step = step_response.step_characteristics(t_s, altitude_m, 0.0, float(altitude_m[-1]))
    return {
        "rise_time_s": step["rise_time_s"], "settling_time_s": step["settling_time_s"],
        "settling_min_m": step["settling_min"], "settling_max_m": step["settling_max"],
        "overshoot_pct": step["overshoot_pct"],
        "rmse_m": float(np.sqrt(np.mean((altitude_m - reference_m) ** 2))),
    }


def entry_errors(ours: dict[str, float], paper: tuple[float, ...]) -> dict[str, float]:
    """Each scored entry's relative error |ours - paper| / |paper| (:data:`SCORED_KEYS`; none of the paper's
    values there is 0), and the overshoot's difference ours - paper in percentage points."""
    published = dict(zip(STEP_KEYS, paper, strict=True))
    errors = {k: abs(ours[k] - published[k]) / abs(published[k]) for k in SCORED_KEYS}
    errors["overshoot_pct"] = ours["overshoot_pct"] - published["overshoot_pct"]
    return errors


def table_score(rows: list[dict]) -> float:
    """Mean relative error over the scored entries of an altitude table's rows (25 for the five Q)."""
    return float(np.mean([row["errors"][k] for row in rows for k in SCORED_KEYS]))


@dataclass
class AltitudeTable:
    reading: AltitudeReading
    rows: list[dict] = field(default_factory=list)
    series: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    k_z: dict[int, float] = field(default_factory=dict)
    """Altitude gain of the design flown, per Q [N/m]."""

    @property
    def mean_relative_error(self) -> float:
        """The table's score: mean relative error over its 25 scored entries (:data:`SCORED_KEYS`)."""
        return table_score(self.rows)

    @property
    def overshoot_difference_pts(self) -> list[float]:
        """Overshoot, ours minus the paper's, per Q [percentage points]."""
        return [row["errors"]["overshoot_pct"] for row in self.rows]


def altitude_table(reading: AltitudeReading, duration_s: float = ALTITUDE_DURATION_S) -> AltitudeTable:
    """The five-Q altitude table under one reading, with each entry's error and the vehicle's tilt."""
    table = AltitudeTable(reading)
    for q in range(1, 6):
        config, controller = reading_design(reading, q)
        record = max(1, round(reading.rate_hz / 1000.0))
        result = sim.run(config, reading.trajectory(), duration_s, record_every=record, controller=controller)
        altitude = -result.truth[:, Z]
        row = {"q_variant": q, **step_characteristics(result.t_s, altitude, 2.0), "crashed": result.crashed}
        row["paper"] = dict(zip(STEP_KEYS, PAPER_ALTITUDE[q], strict=True))
        row["errors"] = entry_errors(row, PAPER_ALTITUDE[q])
        tilt = np.degrees(np.arccos(np.clip(np.cos(result.truth[:, ROLL]) * np.cos(result.truth[:, PITCH]), -1, 1)))
        row["tilt_max_deg"] = float(np.max(tilt))
        row["tilt_mean_deg"] = float(np.mean(tilt[result.t_s >= duration_s / 2]))
        table.rows.append(row)
        table.series[q] = (result.t_s, altitude)
        table.k_z[q] = float(-controller.K[0, Z])
    return table


def rank_readings(tables: dict[str, AltitudeTable]) -> list[str]:
    """Reading names from the best score to the worst."""
    return sorted(tables, key=lambda name: tables[name].mean_relative_error)


def tracking_setup(mode: str, controller: str, seed: int = 0, lqg_reading: str = "observer",
                   reference: str = "position", ground: bool = True) -> tuple[SimConfig, ControllerDesign]:
    """Configuration and controller of one tracking run, with the payload.

    Paper mode: the paper's design at :data:`PAPER_RATE_HZ`, noise-free, payload as inertia only, the
    ``reference`` ("position" or "position_velocity"), and for LQG one of :data:`LQG_READINGS`; ``ground``
    False removes the ground plane. Flight mode: the SITL's autopilot at its default rates with
    default (realistic) noise and the payload's mass and inertia.
    """
    if mode == "flight":
        config = load_config(overrides={"payload": {"attached": True}, "noise": {"seed": seed},
                                        "controller": {"estimator": "kalman" if controller == "lqg" else "none"}})
        return config, design(config)
    if controller == "lqr":
        config = paper_config(payload=True, seed=seed, reference=reference, ground=ground)
        return config, design(config)
    _, gain, observer_in_loop = LQG_READINGS[lqg_reading]
    if observer_in_loop:
        lqg = paper_config(payload=True, seed=seed, estimator="kalman", lqg_gain=gain, reference=reference,
                           ground=ground)
        return lqg, design(lqg)
    plain = paper_config(payload=True, seed=seed, reference=reference, ground=ground)
    return plain, lqg_gain_on_true_state(plain)


def flight_duration_s(trajectory: str, duration_s: float) -> float:
    """The plan's length in a flight-mode row: at least two periods, so that one full period is steady
    (the demo flies the same: 10 s of circle, 16 s of figure-8)."""
    return max(duration_s, 2.0 * TRAJECTORIES[trajectory]().period_s)


def flight_reference(trajectory, duration_s: float) -> Approached:
    """The reference of a flight-mode row, as ``bicopter-gcs fly`` flies it over MAVLink: take off from the
    ground at home to the plan's altitude (the Takeoff mode's climb at the autopilot's default speed and
    acceleration), then :class:`~sitl.reference.trajectories.Approach` into the plan, streamed as the ground
    station streams it (:data:`~sitl.reference.held_setpoints.OFFBOARD_SETPOINT_HZ` setpoints, each extrapolated
    by the Offboard mode's rule until the next).

    ``trajectory`` is a name of :data:`TRAJECTORIES` (flown for :func:`flight_duration_s`) or a trajectory
    with its own ``duration_s`` (e.g. :class:`~sitl.reference.trajectories.HeldTargets` from a CSV).
    """
    if isinstance(trajectory, str):
        plan, length_s = TRAJECTORIES[trajectory](), flight_duration_s(trajectory, duration_s)
    else:
        plan, length_s = trajectory, trajectory.duration_s
    params = AutopilotParams()
    altitude_ned = float(plan.sample(np.zeros(1))[0, R_POS + 2])
    climb = WaypointPath([[0.0, 0.0, 0.0], [0.0, 0.0, altitude_ned]], speed_m_s=params.climb_speed_m_s,
                         accel_m_s2=params.accel_m_s2)
    return Approached(plan, length_s, climb.points[-1], lead_in=climb, start_time_s=climb.end_time_s,
                      setpoint_hz=OFFBOARD_SETPOINT_HZ)


def tracking_run(mode: str, trajectory: str, controller: str, duration_s: float, seed: int = 0,
                 lqg_reading: str = "observer", reference: str = "position",
                 ground: bool = True) -> tuple[dict, sim.RunResult]:
    """One row of the tracking tables (see :func:`tracking_setup`) and its time series.

    Paper mode flies the paper's trajectory from rest at the origin for ``duration_s``, as the paper
    does. Flight mode flies it as the ground station does (:func:`flight_reference`) and scores the
    plan's window and its steady part, as ``bicopter-gcs score`` does.
    """
    config, controller_design = tracking_setup(mode, controller, seed, lqg_reading, reference, ground)
    record = max(1, round(config.timing.control_hz / 1000.0))
    if mode == "flight":
        flight = flight_reference(trajectory, duration_s)
        result = sim.run(config, flight, flight.window_s[1], record_every=record, controller=controller_design,
                         steady_from_s=flight.steady_from_s)
        row = tracking_row(mode, trajectory, controller, result, payload=True, window_s=flight.window_s)
        return row, result
    result = sim.run(config, TRAJECTORIES[trajectory](), duration_s, record_every=record,
                     controller=controller_design)
    reading = lqg_reading if controller == "lqg" else None
    if reference != "position":
        reading = "full reference" if reading is None else f"{reading}, full reference"
    row = tracking_row(mode, trajectory, controller, result, payload=True, reading=reading)
    row["final_altitude_m"] = float(-result.truth[-1, Z])
    return row, result


def flight_seeds(trajectory: str, duration_s: float, seeds: list[int]) -> dict:
    """A flight-mode row's LQR and LQG flown on each of ``seeds``, paired (both fly each seed's noise).

    Per axis (x, y, z, 3D): each controller's steady RMSE per seed and its mean, the mean LQG - LQR difference
    with its 95 % interval (:func:`sitl.tools.sweep_plots.mean_interval`), and on how many seeds the LQG was
    better. One batch per controller.
    """
    from sitl.tools.sweep_plots import mean_interval

    flight = flight_reference(trajectory, duration_s)
    rmse = {}
    for controller in ("lqr", "lqg"):
        config, controller_design = tracking_setup("flight", controller, seeds[0])
        batch = sim.run_batch(config, flight, flight.window_s[1], vary=sim.Variations(seeds=list(seeds)),
                              record_every=0, steady_from_s=flight.steady_from_s, controller=controller_design)
        per_axis = np.asarray(batch.steady_rmse_m)
        rmse[controller] = np.column_stack([per_axis, np.sqrt(np.sum(per_axis**2, axis=1))])
    axes = {}
    for i, axis in enumerate(("x", "y", "z", "3d")):
        lqr, lqg = rmse["lqr"][:, i], rmse["lqg"][:, i]
        axes[axis] = {"lqr_m": lqr.tolist(), "lqg_m": lqg.tolist(), "lqr_mean_m": float(lqr.mean()),
                      "lqg_mean_m": float(lqg.mean()), "lqg_minus_lqr": mean_interval(lqg - lqr),
                      "lqg_better": int(np.sum(lqg < lqr))}
    return {"trajectory": trajectory, "seeds": list(seeds), "axes": axes}


def tracking_row(mode: str, trajectory: str, controller: str, result: sim.RunResult, payload: bool,
                 reading: str | None = None, window_s: tuple[float, float] | None = None) -> dict:
    """A tracking-table row (results.json layout) for a finished run; paper values where it has some.

    ``window_s`` limits the whole-run RMSE to that span (a flight's plan, without its take-off and
    approach); the steady RMSE is from ``result.steady_from_s`` to the end of the run.
    """
    paper_x, paper_y = PAPER_TRACKING.get((trajectory, controller), (None, None)) if payload else (None, None)
    rmse = result.rmse_m
    if window_s is not None:
        inside = (result.t_s >= window_s[0]) & (result.t_s < window_s[1])
        error = result.truth[inside][:, [X, Y, Z]] - result.reference[inside][:, [X, Y, Z]]
        rmse = np.sqrt(np.mean(error**2, axis=0))
    steady = result.steady_rmse_m
    return {
        "mode": mode, "trajectory": trajectory, "controller": controller, "payload": payload,
        "rmse_x_m": float(rmse[0]), "rmse_y_m": float(rmse[1]), "rmse_z_m": float(rmse[2]),
        "steady_rmse_x_m": float(steady[0]), "steady_rmse_y_m": float(steady[1]),
        "steady_rmse_z_m": float(steady[2]), "steady_rmse_3d_m": float(np.linalg.norm(steady)),
        "paper_rmse_x_m": paper_x, "paper_rmse_y_m": paper_y,
        "crashed": result.crashed, "saturated_fraction": result.saturated_fraction, "reading": reading,
    }


def linear_ranks(config: SimConfig | None = None) -> dict[str, int]:
    """Ranks of the printed model's controllability and observability matrices."""
    c, o = ranks(paper_matrices((config or load_config()).vehicle))
    return {"controllability": c, "observability": o}
