"""`bicopter-gcs compare`: several flights side by side, in the form of the paper's LQR-vs-LQG tables.

Each log is scored against its target over the same kind of window; where a flight is one of the
paper's tracking scenarios (the circle or the figure-8 with the payload, LQR or LQG), the paper's
published x and y RMSE (:data:`sitl.reference.paper_values.PAPER_TRACKING`) stand beside ours. The paper's values come
from its own controller as printed; ours from the flight-mode autopilot: the two are not the same
controller (docs/science/paper.md and ``bicopter-paper``'s report say why), and the table says which is which.
"""

from __future__ import annotations

import json
from pathlib import Path

from gcs_tools.analysis.plot import plot_overlay
from gcs_tools.analysis.score import score
from gcs_tools.logs.flightlog import FlightLog
from sitl.reference.paper_values import PAPER_TRACKING
from sitl.util.tables import text_table


def paper_values(result: dict) -> tuple[float, float] | None:
    """The paper's (x, y) RMSE for this flight's scenario, if it is one of the paper's."""
    payload = result.get("payload_kg") or 0.0
    if payload <= 0:
        return None
    return PAPER_TRACKING.get((result.get("plan"), result.get("controller")))


def compare(flights: list[FlightLog], window: str = "steady", out: Path | None = None) -> dict:
    """Score every flight; with ``out``, also write comparison.json and overlaid plots there."""
    rows = []
    for flight in flights:
        result = score(flight, "target", window)
        paper = paper_values(result)
        rows.append(result | {"name": flight.name, "paper_rmse_m": None if paper is None else
                              {"x": paper[0], "y": paper[1]}})
    comparison = {"window": window, "flights": rows}
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        by_plan: dict[str, list[FlightLog]] = {}
        for flight, row in zip(flights, rows, strict=True):
            by_plan.setdefault(row["plan"] or "flight", []).append(flight)
        comparison["plots"] = [str(p) for plan, group in by_plan.items() for p in plot_overlay(group, out, plan)]
        (out / "comparison.json").write_text(json.dumps(comparison, indent=2))
    return comparison


def comparison_table(comparison: dict) -> str:
    """Side-by-side table: ours per axis and 3D, the paper's x and y where it has them."""
    rows = []
    for r in comparison["flights"]:
        paper = r["paper_rmse_m"]
        est = r["estimator"]
        wind = r.get("wind")
        rows.append([r["name"], r["plan"] or "-", (r["controller"] or "-").upper(),
                     "-" if r["payload_kg"] is None else f"{r['payload_kg']:g}",
                     "-" if wind is None else f"{wind['mean_speed_m_s']:.1f}",
                     "-" if wind is None else f"{max(wind['std_m_s'].values()):.2f}",
                     "-" if r.get("battery") is None else f"{r['battery']['min_voltage_v']:.2f}",
                     r["rmse_m"]["x"], r["rmse_m"]["y"], r["rmse_m"]["z"], r["rmse_m"]["3d"], r["max_deviation_m"],
                     None if est is None else est["position_rmse_m"]["3d"],
                     None if paper is None else paper["x"], None if paper is None else paper["y"]])
    headers = ["log", "plan", "ctrl", "payload [kg]", "wind [m/s]", "wind std [m/s]", "bat min [V]", "RMSE x",
               "RMSE y", "RMSE z", "RMSE 3D", "max dev",
               "est. err 3D", "paper x", "paper y"]
    return (f"tracking RMSE [m], {comparison['window']} window (ours: flight-mode autopilot over MAVLink; "
            "paper: its controller as printed)\n" + text_table(headers, rows))
