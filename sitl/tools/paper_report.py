"""`bicopter-paper`: run the reproduction, print the tables, write results.json, report.md and figures."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import date
from importlib import resources
from pathlib import Path
from string import Template

import control
import numpy as np

from sitl import __version__
from sitl.contract.tables import markdown_table, text_table
from sitl.control.controller import PAPER_Q_SCALES, design, paper_q
from sitl.control.trajectories import Circle, FigureEight
from sitl.model.config import load_config
from sitl.model.linear import paper_matrices
from sitl.sim import offline as sim
from sitl.tools import paper
from sitl.tools.paper_plots import altitude_figure, tracking_figures

STEP_LABELS = ("rise time [s]", "settling time [s]", "settling min [m]", "settling max [m]", "overshoot [%]",
               "RMSE [m]")


@dataclass
class Reproduction:
    """Everything `bicopter-paper` computed; ``results`` is what goes into results.json."""

    results: dict
    tables: dict[str, str] = field(default_factory=dict)
    facts: dict = field(default_factory=dict)
    figures: list[Path] = field(default_factory=list)


def _design_facts() -> dict:
    """Closed-form facts about the paper's design, computed from the printed model."""
    vehicle = load_config().vehicle
    lm = paper_matrices(vehicle)
    slowest = {}
    for q in range(1, 6):
        _, _, poles = control.lqr(lm.A, lm.B, paper_q(q), 0.001 * np.eye(4))
        slowest[q] = float(np.min(np.abs(poles)))
    K, _, poles = control.lqr(lm.A, lm.B, paper_q(5), 0.001 * np.eye(4))
    closed = control.ss(lm.A - lm.B @ K, lm.B @ K[:, [0]], np.eye(12)[[0]], 0)
    gain = complex(closed(1j * math.pi))
    t = np.linspace(0, 40, 40001)
    circle, eight = Circle().sample(t), FigureEight().sample(t)
    return {
        "slowest_pole_rad_s": slowest,
        "fastest_pole_q5_rad_s": float(np.max(np.abs(poles))),
        "lateral_gain_at_pi": abs(gain),
        "lateral_phase_at_pi_deg": math.degrees(math.atan2(gain.imag, gain.real)),
        "reference_rms_circle_m": float(np.sqrt(np.mean(circle[:, 0] ** 2))),
        "reference_rms_figure8_m": (float(np.sqrt(np.mean(eight[:, 0] ** 2))),
                                    float(np.sqrt(np.mean(eight[:, 1] ** 2)))),
    }


def reproduce(out_dir: Path, modes: tuple[str, ...] = ("paper", "flight"), duration_s: float = 10.0,
              seed: int = 0, progress: Callable[[str], None] = print) -> Reproduction:
    """Run every table and figure of the reproduction into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    results: dict = {"version": __version__, "paper_rate_hz": paper.PAPER_RATE_HZ, "duration_s": duration_s,
                     "seed": seed, "ranks": paper.linear_ranks()}
    rep = Reproduction(results)
    progress(f"ranks: controllability {results['ranks']['controllability']}, "
             f"observability {results['ranks']['observability']}")

    tables = {}
    for reading in paper.ALTITUDE_READINGS:
        progress(f"altitude table, reading '{reading.name}' (5 runs at {reading.rate_hz:g} Hz)")
        tables[reading.name] = paper.altitude_table(reading)
    best = min(tables.values(), key=lambda t: t.mean_relative_error)
    results["altitude_reading"] = best.reading.name
    results["altitude_mean_rel_error"] = best.mean_relative_error
    results["altitude_readings"] = {name: {"description": t.reading.description,
                                           "mean_rel_error": t.mean_relative_error}
                                    for name, t in tables.items()}
    results["altitude_step"] = [{k: v for k, v in row.items() if k != "crashed"} for row in best.rows]
    rep.figures.append(altitude_figure(best.series, out_dir / "altitude_responses.png",
                                       f"Altitude response, five Q variants (reading: {best.reading.name})"))
    rep.tables["altitude"] = _altitude_table_rows(best)
    results["altitude_missing_thrust_over_weight"] = _missing_thrust(best)

    results["tracking"] = []
    results["tracking_alternatives"] = []
    for mode in modes:
        for trajectory in ("circle", "figure8"):
            runs = {}
            for controller in ("lqr", "lqg"):
                progress(f"{mode} mode: {trajectory}, {controller.upper()} with payload, {duration_s:g} s")
                row, run = paper.tracking_run(mode, trajectory, controller, duration_s, seed)
                results["tracking"].append(row)
                runs[controller] = run
            if mode == "paper":
                for reading in ("separation", "no_observer"):
                    progress(f"paper mode: {trajectory}, LQG reading '{reading}'")
                    row, _ = paper.tracking_run(mode, trajectory, "lqg", duration_s, seed, lqg_reading=reading)
                    results["tracking_alternatives"].append(row)
                results["tracking_alternatives"].append(_lqr_without_payload(trajectory, duration_s, seed))
            title = f"{mode} mode, {'circle' if trajectory == 'circle' else 'figure-8'}, LQR vs LQG with payload"
            rep.figures += tracking_figures(runs, out_dir / f"{mode}_{trajectory}", title)
    rep.facts = _design_facts()
    results["design_facts"] = rep.facts
    results["claims"] = _claims(results)
    return rep


def _missing_thrust(table: paper.AltitudeTable) -> dict[str, list[float]]:
    """Thrust short of holding 2 m, over the weight: (2 - plateau) K_z / (m g), ours and the paper's.

    Ours uses the altitude gain of the design flown and the final altitude; the paper's uses the
    continuous gain sqrt(q / r) of its lqr design and its settling max.
    """
    weight = load_config().vehicle.hover_thrust_n
    ours, theirs = [], []
    for row in table.rows:
        q = row["q_variant"]
        k_z = -design(paper.paper_config(table.reading.rate_hz, q, reference=table.reading.reference)).K[0, 4]
        final = table.series[q][1][-1]
        ours.append(float((2.0 - final) * k_z / weight))
        scale = 1.0 if q == 1 else PAPER_Q_SCALES[q]
        theirs.append(float((2.0 - row["paper"]["settling_max_m"]) * math.sqrt(scale / 0.001) / weight))
    return {"ours": ours, "paper": theirs}


def _lqr_without_payload(trajectory: str, duration_s: float, seed: int) -> dict:
    """The paper-mode LQR run without the payload, to measure what the payload changes."""
    config = paper.paper_config(seed=seed)
    bare = sim.run(config, paper.TRAJECTORIES[trajectory](), duration_s,
                   record_every=max(1, round(config.timing.control_hz / 1000.0)))
    return paper.tracking_row("paper", trajectory, "lqr", bare, payload=False, reading="no payload")


def _altitude_table_rows(table: paper.AltitudeTable) -> str:
    headers = ["characteristic"] + [f"Q{q} ours" if i == 0 else f"Q{q} paper"
                                    for q in range(1, 6) for i in range(2)]
    rows = []
    for key, label in zip(paper.STEP_KEYS, STEP_LABELS, strict=True):
        cells = [label]
        for row in table.rows:
            cells += [row[key], row["paper"][key]]
        rows.append(cells)
    return headers, rows


def _claims(results: dict) -> dict:
    """Which of the paper's claims our numbers support, decided from the numbers."""
    rows = {(r["mode"], r["trajectory"], r["controller"]): r for r in results["tracking"]}
    claims = {}
    for mode in ("paper", "flight"):
        if (mode, "circle", "lqr") not in rows:
            continue
        lqg_better = {f"{traj}_{axis}": rows[(mode, traj, "lqg")][f"rmse_{axis}_m"]
                      < rows[(mode, traj, "lqr")][f"rmse_{axis}_m"]
                      for traj in ("circle", "figure8") for axis in ("x", "y")}
        claims[f"{mode}_lqg_beats_lqr"] = lqg_better
    payload_rows = [r for r in results.get("tracking_alternatives", []) if r.get("reading") == "no payload"]
    if payload_rows:
        effect = {}
        for bare in payload_rows:
            loaded = rows[("paper", bare["trajectory"], "lqr")]
            effect[bare["trajectory"]] = max(abs(loaded[f"rmse_{a}_m"] - bare[f"rmse_{a}_m"]) for a in "xy")
        claims["paper_lqr_payload_effect_m"] = effect
    return claims


def print_tables(rep: Reproduction, out: Callable[[str], None] = print) -> None:
    """Every table on the terminal, ours beside the paper's."""
    r = rep.results
    out("")
    out(f"Altitude response, reading '{r['altitude_reading']}' "
        f"(mean relative error against the paper {100 * r['altitude_mean_rel_error']:.1f} %)")
    headers, rows = rep.tables["altitude"]
    out(text_table(headers, rows))
    out("")
    out(text_table(["reading", "mean rel. error"], [[name, f"{100 * v['mean_rel_error']:.1f} %"]
                                                    for name, v in r["altitude_readings"].items()]))
    for mode in ("paper", "flight"):
        mode_rows = [row for row in r["tracking"] if row["mode"] == mode]
        if not mode_rows:
            continue
        out("")
        out(f"Tracking RMSE with payload, {mode} mode (whole run; steady = after the first period)")
        out(text_table(
            ["trajectory", "ctrl", "x", "paper x", "y", "paper y", "z", "steady x", "steady y", "crashed"],
            [[row["trajectory"], row["controller"].upper(), row["rmse_x_m"], row["paper_rmse_x_m"],
              row["rmse_y_m"], row["paper_rmse_y_m"], row["rmse_z_m"], row["steady_rmse_x_m"],
              row["steady_rmse_y_m"], row["crashed"]] for row in mode_rows]))
    if r.get("tracking_alternatives"):
        out("")
        out("Paper mode, other readings")
        out(text_table(["trajectory", "ctrl", "reading", "x", "y", "z"],
                       [[row["trajectory"], row["controller"].upper(), row["reading"], row["rmse_x_m"],
                         row["rmse_y_m"], row["rmse_z_m"]] for row in r["tracking_alternatives"]]))


def write_outputs(rep: Reproduction, out_dir: Path, command: str) -> list[Path]:
    """results.json and report.md; returns the files written (figures included)."""
    (out_dir / "results.json").write_text(json.dumps(rep.results, indent=2, default=_json_default) + "\n")
    (out_dir / "report.md").write_text(_report(rep, command))
    return [out_dir / "results.json", out_dir / "report.md", *rep.figures]


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {value!r}")


TEMPLATE = "paper_report.md.tmpl"
"""The report's prose, beside this module: ``$name`` placeholders, and sections after ``%% section NAME``
lines that are filled in only when their runs were made."""


def _template_sections() -> dict[str, str]:
    text = resources.files("sitl.tools").joinpath(TEMPLATE).read_text()
    parts = text.split("%% section ")
    sections = {"main": parts[0]}
    for part in parts[1:]:
        name, _, body = part.partition("\n")
        sections[name.strip()] = body
    return sections


def _report(rep: Reproduction, command: str) -> str:
    """report.md: the template's prose, every number in it from ``rep``."""
    sections = _template_sections()
    r, f = rep.results, rep.facts
    best = r["altitude_reading"]
    readings = r["altitude_readings"]
    headers, rows = rep.tables["altitude"]
    paper_rows = {(row["mode"], row["trajectory"], row["controller"]): row for row in r["tracking"]}
    alt = {(row["trajectory"], row["reading"]): row for row in r["tracking_alternatives"]}
    claims = r["claims"]
    missing = r["altitude_missing_thrust_over_weight"]
    tracking = ""
    for mode in ("paper", "flight"):
        mode_rows = [row for row in r["tracking"] if row["mode"] == mode]
        if mode_rows:
            tracking += f"### {mode} mode\n\n" + markdown_table(
                ["trajectory", "controller", "RMSE x", "paper x", "RMSE y", "paper y", "RMSE z", "steady x",
                 "steady y", "steady z"],
                [[row["trajectory"], row["controller"].upper(), row["rmse_x_m"], row["paper_rmse_x_m"],
                  row["rmse_y_m"], row["paper_rmse_y_m"], row["rmse_z_m"], row["steady_rmse_x_m"],
                  row["steady_rmse_y_m"], row["steady_rmse_z_m"]] for row in mode_rows]) + "\n\n"
    values = {
        "command": command, "version": r["version"], "today": date.today().isoformat(),
        "paper_rate_hz": f"{r['paper_rate_hz']:g}", "fastest_pole": f"{f['fastest_pole_q5_rad_s']:.3g}",
        "controllability": r["ranks"]["controllability"], "observability": r["ranks"]["observability"],
        "best": best, "best_description": readings[best]["description"],
        "mean_rel_error": f"{100 * r['altitude_mean_rel_error']:.1f}",
        "altitude_table": markdown_table(headers, rows),
        "readings_table": markdown_table(["reading", "what is flown", "mean relative error"],
                                         [[name, v["description"], f"{100 * v['mean_rel_error']:.1f} %"]
                                          for name, v in readings.items()]),
        "slowest_poles": ", ".join(f"{v:.3f}" for v in f["slowest_pole_rad_s"].values()),
        "missing_ours": ", ".join(f"{v:.2f}" for v in missing["ours"]),
        "missing_paper": ", ".join(f"{v:.2f}" for v in missing["paper"]),
        "lateral_gain": f"{f['lateral_gain_at_pi']:.2f}", "lateral_phase": f"{f['lateral_phase_at_pi_deg']:.0f}",
        "tilt_deg": f"{math.degrees(math.acos(1 / np.mean(missing['paper'][2:]))):.0f}",
        "tracking_tables": tracking, "paper_mode_section": "", "flight_mode_section": "",
        "figures": "\n".join(f"![{p.stem}]({p.name})" for p in rep.figures),
    }
    if ("paper", "circle", "lqr") in paper_rows:
        lqr_c, lqg_c = paper_rows[("paper", "circle", "lqr")], paper_rows[("paper", "circle", "lqg")]
        wins = claims["paper_lqg_beats_lqr"]
        values["paper_mode_section"] = Template(sections["paper_mode"]).substitute(
            values,
            alternatives_table=markdown_table(
                ["trajectory", "controller", "reading", "RMSE x", "RMSE y", "RMSE z"],
                [[row["trajectory"], row["controller"].upper(), row["reading"], row["rmse_x_m"],
                  row["rmse_y_m"], row["rmse_z_m"]] for row in r["tracking_alternatives"]]),
            lqr_rmse_x=f"{lqr_c['rmse_x_m']:.3f}", lqr_rmse_y=f"{lqr_c['rmse_y_m']:.3f}",
            lqg_rmse_z=f"{lqg_c['rmse_z_m']:.3f}", reference_rms_circle=f"{f['reference_rms_circle_m']:.3f}",
            reference_rms_f8_x=f"{f['reference_rms_figure8_m'][0]:.3f}",
            reference_rms_f8_y=f"{f['reference_rms_figure8_m'][1]:.3f}",
            no_observer_x=f"{alt[('circle', 'no_observer')]['rmse_x_m']:.3f}",
            wins_count=sum(wins.values()), wins_list=", ".join(k for k, v in wins.items() if v) or "none",
            payload_effect=", ".join(f"{v * 1000:.1f} mm ({k})"
                                     for k, v in claims["paper_lqr_payload_effect_m"].items()))
    if ("flight", "circle", "lqr") in paper_rows:
        fc, f8 = paper_rows[("flight", "circle", "lqg")], paper_rows[("flight", "figure8", "lqg")]
        values["flight_mode_section"] = Template(sections["flight_mode"]).substitute(
            circle_steady_mm=f"{1000 * max(fc['steady_rmse_x_m'], fc['steady_rmse_y_m']):.0f}",
            figure8_steady_mm=f"{1000 * max(f8['steady_rmse_x_m'], f8['steady_rmse_y_m']):.0f}")
    return Template(sections["main"]).substitute(values)
