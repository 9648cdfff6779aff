"""Reproduction of the paper's tables: ranks, altitude response, circle and figure-8 RMSE.

Everything here is computed from simulations on each call; the only numbers typed in are the paper's
published values, in :data:`PAPER_ALTITUDE` and :data:`PAPER_TRACKING`, labelled as such.

Paper mode is run at :data:`PAPER_RATE_HZ` (physics and control). The paper integrates a continuous
loop with ode45; our loop is sampled, and ``dlqr`` at the control rate (see :mod:`sitl.control.controller`)
approaches the continuous gains as the rate rises: at 10 kHz the altitude gain is within a few per
cent of the continuous ``sqrt(q / r)``, at 250 Hz it is 5x smaller for Q = 700 I. The 250 Hz result
is reported beside as an alternative reading.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from sitl.contract.layout import Z
from sitl.contract.paper_values import PAPER_ALTITUDE, PAPER_TRACKING
from sitl.control import step_response
from sitl.control.controller import ControllerDesign, design
from sitl.control.trajectories import AltitudeStep, Circle, FigureEight
from sitl.model.config import SimConfig, load_config
from sitl.model.linear import paper_matrices, ranks
from sitl.sim import offline as sim

PAPER_RATE_HZ = 10_000.0
ALTITUDE_DURATION_S = 10.0
STEP_KEYS = ("rise_time_s", "settling_time_s", "settling_min_m", "settling_max_m", "overshoot_pct", "rmse_m")

# Published values: Table "Response characteristics at altitude Bicopter with LQR control".
# Published values: Tables "RMSE value when following a circular / '8' trajectory ... with inertial
# disturbance" (x, y).
TRAJECTORIES = {"circle": Circle, "figure8": FigureEight}


@dataclass(frozen=True)
class AltitudeReading:
    """One reading of the paper's altitude scenario: what is flown and how."""

    name: str
    description: str
    trajectory: Callable
    gravity_feedforward: bool
    rate_hz: float = PAPER_RATE_HZ
    reference: str = "position"


ALTITUDE_READINGS = (
    AltitudeReading("circle_z", "z channel of the circle-tracking run (x, y follow the circle), "
                    "no gravity feed-forward, paper K on the true state", Circle, False),
    AltitudeReading("step", "pure altitude step to 2 m, no gravity feed-forward, paper K on the true state",
                    AltitudeStep, False),
    AltitudeReading("step_gravity_ff", "pure altitude step to 2 m with u1 = m g - K (x - x_ref)",
                    AltitudeStep, True),
    AltitudeReading("circle_z_full_reference", "as circle_z with the reference velocities in x_ref too",
                    Circle, False, reference="position_velocity"),
    AltitudeReading("circle_z_250hz", "as circle_z, run at 250 Hz instead of 10 kHz", Circle, False, 250.0),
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
                 seed: int = 0, reference: str = "position") -> SimConfig:
    """A paper-mode configuration: noise-free (the paper's w and v are design values), payload optional."""
    return load_config(overrides={
        "timing": {"physics_hz": rate_hz, "control_hz": rate_hz},
        "payload": {"attached": payload},
        "noise": {"preset": "none", "seed": seed},
        "controller": {"mode": "paper", "estimator": estimator, "paper": {
            "q_variant": q_variant, "lqg_gain": lqg_gain, "gravity_feedforward": gravity_feedforward,
            "reference": reference}},
    })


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


def relative_errors(ours: dict[str, float], paper: tuple[float, ...]) -> list[float]:
    """|ours - paper| / |paper| per key; where the paper's value is 0, the absolute difference."""
    return [abs(ours[k] - p) / abs(p) if p != 0 else abs(ours[k] - p) for k, p in zip(STEP_KEYS, paper, strict=True)]


@dataclass
class AltitudeTable:
    reading: AltitudeReading
    rows: list[dict] = field(default_factory=list)
    series: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    @property
    def mean_relative_error(self) -> float:
        errors = [e for row in self.rows for e in relative_errors(row, PAPER_ALTITUDE[row["q_variant"]])]
        return float(np.mean(errors))


def altitude_table(reading: AltitudeReading, duration_s: float = ALTITUDE_DURATION_S) -> AltitudeTable:
    """The five-Q altitude table under one reading."""
    table = AltitudeTable(reading)
    for q in range(1, 6):
        config = paper_config(reading.rate_hz, q, gravity_feedforward=reading.gravity_feedforward,
                              reference=reading.reference)
        record = max(1, round(reading.rate_hz / 1000.0))
        result = sim.run(config, reading.trajectory(), duration_s, record_every=record)
        altitude = -result.truth[:, Z]
        row = {"q_variant": q, **step_characteristics(result.t_s, altitude, 2.0), "crashed": result.crashed}
        row["paper"] = dict(zip(STEP_KEYS, PAPER_ALTITUDE[q], strict=True))
        table.rows.append(row)
        table.series[q] = (result.t_s, altitude)
    return table


def tracking_setup(mode: str, controller: str, seed: int = 0,
                   lqg_reading: str = "observer") -> tuple[SimConfig, ControllerDesign]:
    """Configuration and controller of one tracking run, with the payload.

    Paper mode: the paper's design at :data:`PAPER_RATE_HZ`, noise-free, payload as inertia only, the
    position-only reference, and for LQG one of :data:`LQG_READINGS`. Flight mode: the SITL's autopilot
    at its default rates with default (realistic) noise and the payload's mass and inertia.
    """
    if mode == "flight":
        config = load_config(overrides={"payload": {"attached": True}, "noise": {"seed": seed},
                                        "controller": {"estimator": "kalman" if controller == "lqg" else "none"}})
        return config, design(config)
    if controller == "lqr":
        config = paper_config(payload=True, seed=seed)
        return config, design(config)
    _, gain, observer_in_loop = LQG_READINGS[lqg_reading]
    lqg = paper_config(payload=True, seed=seed, estimator="kalman", lqg_gain=gain)
    if observer_in_loop:
        return lqg, design(lqg)
    plain = paper_config(payload=True, seed=seed)
    state_feedback = design(plain)
    return plain, replace(state_feedback, K=design(lqg).K,
                          notes=state_feedback.notes + ("gain of the paper's LQG, no observer",))


def tracking_run(mode: str, trajectory: str, controller: str, duration_s: float, seed: int = 0,
                 lqg_reading: str = "observer") -> tuple[dict, sim.RunResult]:
    """One row of the tracking tables (see :func:`tracking_setup`) and its time series."""
    config, controller_design = tracking_setup(mode, controller, seed, lqg_reading)
    record = max(1, round(config.timing.control_hz / 1000.0))
    result = sim.run(config, TRAJECTORIES[trajectory](), duration_s, record_every=record,
                     controller=controller_design)
    reading = lqg_reading if (mode == "paper" and controller == "lqg") else None
    return tracking_row(mode, trajectory, controller, result, payload=True, reading=reading), result


def tracking_row(mode: str, trajectory: str, controller: str, result: sim.RunResult, payload: bool,
                 reading: str | None = None) -> dict:
    """A tracking-table row (results.json layout) for a finished run; paper values where it has some."""
    paper_x, paper_y = PAPER_TRACKING.get((trajectory, controller), (None, None)) if payload else (None, None)
    return {
        "mode": mode, "trajectory": trajectory, "controller": controller, "payload": payload,
        "rmse_x_m": float(result.rmse_m[0]), "rmse_y_m": float(result.rmse_m[1]),
        "rmse_z_m": float(result.rmse_m[2]),
        "steady_rmse_x_m": float(result.steady_rmse_m[0]), "steady_rmse_y_m": float(result.steady_rmse_m[1]),
        "steady_rmse_z_m": float(result.steady_rmse_m[2]),
        "paper_rmse_x_m": paper_x, "paper_rmse_y_m": paper_y,
        "crashed": result.crashed, "saturated_fraction": result.saturated_fraction, "reading": reading,
    }


def linear_ranks(config: SimConfig | None = None) -> dict[str, int]:
    """Ranks of the printed model's controllability and observability matrices."""
    c, o = ranks(paper_matrices((config or load_config()).vehicle))
    return {"controllability": c, "observability": o}
