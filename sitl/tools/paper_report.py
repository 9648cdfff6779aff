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
from sitl.control.controller import PAPER_Q_SCALES, paper_q
from sitl.model.config import load_config
from sitl.model.linear import paper_matrices
from sitl.reference.trajectories import Circle, FigureEight
from sitl.sim import offline as sim
from sitl.tools import paper
from sitl.tools.paper_plots import altitude_figure, tracking_figures
from sitl.util.tables import markdown_table, text_table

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
    # x's response to its reference at the circle's pi rad/s: position-only reference (x_ref in the
    # position entry), and the full reference (x_ref and its rate s x_ref in the velocity entry).
    closed = control.ss(lm.A - lm.B @ K, lm.B @ K[:, [0, 1]], np.eye(12)[[0]], 0)
    response = closed(1j * math.pi)  # (1 output, 2 inputs)
    position_only = complex(response[0, 0])
    full = position_only + 1j * math.pi * complex(response[0, 1])
    t = np.linspace(0, 40, 40001)
    circle, eight = Circle().sample(t), FigureEight().sample(t)
    return {
        "slowest_pole_rad_s": slowest,
        "fastest_pole_q5_rad_s": float(np.max(np.abs(poles))),
        "lateral_gain_at_pi": abs(position_only),
        "lateral_phase_at_pi_deg": math.degrees(math.atan2(position_only.imag, position_only.real)),
        "lateral_gain_at_pi_full_reference": abs(full),
        "lateral_phase_at_pi_full_reference_deg": math.degrees(math.atan2(full.imag, full.real)),
        "reference_rms_circle_m": float(np.sqrt(np.mean(circle[:, 0] ** 2))),
        "reference_rms_figure8_m": (float(np.sqrt(np.mean(eight[:, 0] ** 2))),
                                    float(np.sqrt(np.mean(eight[:, 1] ** 2)))),
    }


def _reading_results(tables: dict[str, paper.AltitudeTable], ranking: list[str]) -> dict:
    out = {}
    for name, table in tables.items():
        r = table.reading
        out[name] = {
            "description": r.description, "gain": r.gain, "reference": r.reference, "rate_hz": r.rate_hz,
            "gravity_feedforward": r.gravity_feedforward, "eligible": r.eligible, "why_not": r.why_not or None,
            "respects_caption": r.respects_caption, "mean_rel_error": table.mean_relative_error,
            "rank": ranking.index(name) + 1, "overshoot_difference_pts": table.overshoot_difference_pts,
            "tilt_max_deg": max(row["tilt_max_deg"] for row in table.rows),
            "q2_rise_time_s": table.rows[1]["rise_time_s"], "q2_settling_time_s": table.rows[1]["settling_time_s"],
            "rows": [{k: v for k, v in row.items() if k != "crashed"} for row in table.rows],
        }
    return out


def reproduce(out_dir: Path, modes: tuple[str, ...] = ("paper", "flight"), duration_s: float = 10.0,
              seed: int = 0, progress: Callable[[str], None] = print, seeds: int = 8) -> Reproduction:
    """Run every table and figure of the reproduction into ``out_dir``; flight mode also on ``seeds`` seeds from
    ``seed`` on (:func:`sitl.tools.paper.flight_seeds`)."""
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
    ranking = paper.rank_readings(tables)
    eligible = [name for name in ranking if tables[name].reading.eligible]
    headline = next(name for name in eligible if tables[name].reading.respects_caption)
    best = tables[headline]
    results["altitude_metric"] = ("mean relative error |ours - paper| / |paper| over the 25 entries other than "
                                  "overshoot (rise time, settling time, settling min, settling max, RMSE; five Q); "
                                  "overshoot reported as ours - paper in percentage points")
    results["altitude_reading"] = headline
    results["altitude_mean_rel_error"] = best.mean_relative_error
    results["altitude_best_eligible_reading"] = eligible[0]
    results["altitude_ranking"] = ranking
    results["altitude_readings"] = _reading_results(tables, ranking)
    results["altitude_step"] = results["altitude_readings"][headline]["rows"]
    rep.figures.append(altitude_figure(best.series, out_dir / "altitude_responses.png",
                                       f"Altitude response, five Q variants (reading: {headline})"))
    if eligible[0] != headline:
        rep.figures.append(altitude_figure(tables[eligible[0]].series, out_dir / "altitude_responses_best.png",
                                           f"Altitude response, five Q variants (reading: {eligible[0]})"))
    rep.tables["altitude"] = _altitude_table_rows(best)
    results["altitude_missing_thrust_over_weight"] = {name: _missing_thrust(t) for name, t in tables.items()}

    results["tracking"] = []
    results["tracking_alternatives"] = []
    for mode in modes:
        for trajectory in ("circle", "figure8"):
            runs = {}
            for controller in ("lqr", "lqg"):
                what = ("from rest at the origin, " if mode == "paper" else "after take-off and the approach leg, ")
                progress(f"{mode} mode: {trajectory}, {controller.upper()} with payload, {what}"
                         f"{duration_s if mode == 'paper' else paper.flight_duration_s(trajectory, duration_s):g} s")
                row, run = paper.tracking_run(mode, trajectory, controller, duration_s, seed)
                results["tracking"].append(row)
                runs[controller] = run
            if mode == "paper":
                for controller, reading, reference, ground in (
                        ("lqg", "separation", "position", True), ("lqg", "no_observer", "position", True),
                        ("lqr", "observer", "position_velocity", True),
                        ("lqg", "no_observer", "position_velocity", True),
                        ("lqg", "observer", "position_velocity", True), ("lqg", "observer", "position", False)):
                    label = f"{controller.upper()} {reading if controller == 'lqg' else ''}".strip()
                    progress(f"paper mode: {trajectory}, {label}, {reference.replace('_', ' + ')} reference"
                             + ("" if ground else ", no ground"))
                    row, _ = paper.tracking_run(mode, trajectory, controller, duration_s, seed, lqg_reading=reading,
                                                reference=reference, ground=ground)
                    if not ground:
                        row["reading"] = f"{row['reading']}, no ground"
                    results["tracking_alternatives"].append(row)
                results["tracking_alternatives"].append(_lqr_without_payload(trajectory, duration_s, seed))
            title = f"{mode} mode, {'circle' if trajectory == 'circle' else 'figure-8'}, LQR vs LQG with payload"
            rep.figures += tracking_figures(runs, out_dir / f"{mode}_{trajectory}", title)
    if "flight" in modes:
        results["flight_seeds"] = []
        for trajectory in ("circle", "figure8"):
            progress(f"flight mode: {trajectory}, LQR and LQG with payload on seeds {seed}..{seed + seeds - 1}")
            results["flight_seeds"].append(paper.flight_seeds(trajectory, duration_s, list(range(seed, seed + seeds))))
    rep.facts = _design_facts()
    results["design_facts"] = rep.facts
    if "paper" in modes:
        results["tracking_verdicts"] = _tracking_verdicts(results, duration_s)
    results["claims"] = _claims(results)
    return rep


MATCH_TOLERANCE = 0.10
"""A paper value counts as reproduced by a reading, or as what a motionless vehicle scores, within 10 %."""


def _motionless_rms(trajectory: str, duration_s: float) -> tuple[float, float]:
    """x and y RMSE of a vehicle that never moves, over the paper-mode run."""
    dt = 1.0 / paper.PAPER_RATE_HZ
    ref = paper.TRAJECTORIES[trajectory]().sample(np.arange(round(duration_s / dt)) * dt)
    return float(np.sqrt(np.mean(ref[:, 0] ** 2))), float(np.sqrt(np.mean(ref[:, 1] ** 2)))


def _tracking_verdicts(results: dict, duration_s: float) -> list[dict]:
    """For each of the paper's eight tracking values: every paper-mode reading of that controller beside it,
    the nearest, and what a motionless vehicle scores; decided from the numbers (:data:`MATCH_TOLERANCE`)."""
    rows = [r for r in results["tracking"] + results["tracking_alternatives"]
            if r["mode"] == "paper" and r["payload"]]
    verdicts = []
    for (trajectory, controller), published in paper.PAPER_TRACKING.items():
        still = _motionless_rms(trajectory, duration_s)
        for axis_index, axis in enumerate("xy"):
            value = published[axis_index]
            candidates = {(r["reading"] or "as printed"): r[f"rmse_{axis}_m"] for r in rows
                          if r["trajectory"] == trajectory and r["controller"] == controller}
            nearest = min(candidates, key=lambda k: abs(candidates[k] - value))
            error = abs(candidates[nearest] - value) / value
            verdicts.append({
                "trajectory": trajectory, "controller": controller, "axis": axis, "paper_m": value,
                "readings_m": candidates, "nearest_reading": nearest, "nearest_m": candidates[nearest],
                "nearest_rel_error": error, "reproduced": error <= MATCH_TOLERANCE,
                "motionless_m": still[axis_index],
                "coincides_with_motionless": abs(still[axis_index] - value) / value <= MATCH_TOLERANCE,
            })
    return verdicts


def _missing_thrust(table: paper.AltitudeTable) -> dict[str, list[float]]:
    """Thrust short of holding 2 m, over the weight: (2 - plateau) K_z / (m g), ours and the paper's.

    Ours uses the altitude gain of the design flown and the final altitude; the paper's uses the
    continuous gain sqrt(q / r) of its lqr design and its settling max.
    """
    weight = load_config().vehicle.hover_thrust_n
    ours, theirs = [], []
    for row in table.rows:
        q = row["q_variant"]
        final = table.series[q][1][-1]
        ours.append(float((2.0 - final) * table.k_z[q] / weight))
        scale = 1.0 if q == 1 else PAPER_Q_SCALES[q]
        theirs.append(float((2.0 - row["paper"]["settling_max_m"]) * math.sqrt(scale / 0.001) / weight))
    return {"ours": ours, "paper": theirs}


def _lqr_without_payload(trajectory: str, duration_s: float, seed: int) -> dict:
    """The paper-mode LQR run without the payload, to measure what the payload changes."""
    config = paper.paper_config(seed=seed)
    bare = sim.run(config, paper.TRAJECTORIES[trajectory](), duration_s,
                   record_every=max(1, round(config.timing.control_hz / 1000.0)))
    return paper.tracking_row("paper", trajectory, "lqr", bare, payload=False, reading="no payload")


def _altitude_table_rows(table: paper.AltitudeTable) -> tuple[list[str], list[list]]:
    """Ours, the paper's and the error of every entry (relative error; overshoot: difference in points)."""
    headers = ["characteristic"] + [f"Q{q} {part}" for q in range(1, 6) for part in ("ours", "paper", "error")]
    rows = []
    for key, label in zip(paper.STEP_KEYS, STEP_LABELS, strict=True):
        cells = [label]
        for row in table.rows:
            error = row["errors"][key]
            cells += [row[key], row["paper"][key],
                      f"{error:+.3f} pt" if key == "overshoot_pct" else f"{100 * error:.1f} %"]
        rows.append(cells)
    return headers, rows


def _claims(results: dict) -> dict:
    """Which of the paper's claims our numbers support, decided from the numbers.

    Paper mode compares the whole-run RMSE (the paper's figure); flight mode the steady-state RMSE, per
    axis and 3D, as the ground station scores it.
    """
    rows = {(r["mode"], r["trajectory"], r["controller"]): r for r in results["tracking"]}
    claims = {}
    for mode, prefix in (("paper", "rmse"), ("flight", "steady_rmse")):
        if (mode, "circle", "lqr") not in rows:
            continue
        axes = ("x", "y") if mode == "paper" else ("x", "y", "z", "3d")
        claims[f"{mode}_lqg_beats_lqr"] = {
            f"{traj}_{axis}": (rows[(mode, traj, "lqg")][f"{prefix}_{axis}_m"]
                               < rows[(mode, traj, "lqr")][f"{prefix}_{axis}_m"])
            for traj in ("circle", "figure8") for axis in axes}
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
    out(f"Altitude response, reading '{r['altitude_reading']}' (the best-scoring eligible reading with the "
        f"caption's LQR gain): mean relative error over the 25 non-overshoot entries "
        f"{100 * r['altitude_mean_rel_error']:.1f} %")
    headers, rows = rep.tables["altitude"]
    out(text_table(headers, rows))
    out("")
    out("Every altitude reading, ranked (25-entry mean relative error; overshoot: ours - paper, points)")
    out(text_table(["rank", "reading", "gain", "reference", "eligible", "mean rel. error", "overshoot diff. [pt]",
                    "max tilt [deg]"],
                   [[v["rank"], name, v["gain"].upper(), v["reference"].replace("_", "+"), v["eligible"],
                     f"{100 * v['mean_rel_error']:.1f} %",
                     " ".join(f"{d:+.2f}" for d in v["overshoot_difference_pts"]), f"{v['tilt_max_deg']:.0f}"]
                    for name, v in sorted(r["altitude_readings"].items(), key=lambda kv: kv[1]["rank"])]))
    for mode in ("paper", "flight"):
        mode_rows = [row for row in r["tracking"] if row["mode"] == mode]
        if not mode_rows:
            continue
        out("")
        window = ("whole run from rest at the origin" if mode == "paper"
                  else "the plan's window after take-off and the approach leg")
        out(f"Tracking RMSE with payload, {mode} mode ({window}; steady = after the first period)")
        out(text_table(
            ["trajectory", "ctrl", "x", "paper x", "y", "paper y", "z", "steady x", "steady y", "steady z",
             "steady 3D", "crashed"],
            [[row["trajectory"], row["controller"].upper(), row["rmse_x_m"], row["paper_rmse_x_m"],
              row["rmse_y_m"], row["paper_rmse_y_m"], row["rmse_z_m"], row["steady_rmse_x_m"],
              row["steady_rmse_y_m"], row["steady_rmse_z_m"], row["steady_rmse_3d_m"], row["crashed"]]
             for row in mode_rows]))
    if r.get("flight_seeds"):
        out("")
        seeds = r["flight_seeds"][0]["seeds"]
        out(f"Flight mode, steady RMSE over seeds {seeds[0]}..{seeds[-1]} (paired: LQR and LQG fly each seed's noise)")
        out(text_table(["trajectory", "axis", "LQR mean", "LQG mean", "LQG - LQR", "95 % interval", "LQG better"],
                       _flight_seed_rows(r["flight_seeds"])))
    if r.get("tracking_alternatives"):
        out("")
        out("Paper mode, other readings (whole run from rest at the origin)")
        out(text_table(["trajectory", "ctrl", "reading", "x", "y", "z", "final altitude [m]"],
                       [[row["trajectory"], row["controller"].upper(), row["reading"], row["rmse_x_m"],
                         row["rmse_y_m"], row["rmse_z_m"], row.get("final_altitude_m")]
                        for row in r["tracking_alternatives"]]))
    if r.get("tracking_verdicts"):
        out("")
        out("The paper's tracking values against every paper-mode reading")
        out(text_table(["trajectory", "ctrl", "axis", "paper", "nearest reading", "ours", "error", "reproduced",
                        "motionless", "= motionless"],
                       [[v["trajectory"], v["controller"].upper(), v["axis"], v["paper_m"], v["nearest_reading"],
                         v["nearest_m"], f"{100 * v['nearest_rel_error']:.0f} %", v["reproduced"], v["motionless_m"],
                         v["coincides_with_motionless"]] for v in r["tracking_verdicts"]]))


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


def _machine() -> str:
    """The machine the report's runs were made on, in one line (the results figures are for it only)."""
    from sitl.tools.bench import machine

    m = machine()
    return f"{m['cpu']}, {m['cores']} cores, {m['system']}, Python {m['python']}, numba {m['numba']}"


def _fmt_list(values, digits: int = 2) -> str:
    return ", ".join(f"{v:.{digits}f}" for v in values)


def _report(rep: Reproduction, command: str) -> str:
    """report.md: the template's prose, every number (and every verdict) in it from ``rep``."""
    sections = _template_sections()
    r, f = rep.results, rep.facts
    best = r["altitude_reading"]
    readings = r["altitude_readings"]
    overall = r["altitude_best_eligible_reading"]
    headers, rows = rep.tables["altitude"]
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
    ranked = sorted(readings.items(), key=lambda kv: kv[1]["rank"])
    full = [name for name, v in ranked if v["reference"] == "position_velocity"]
    position_only = [name for name, v in ranked if v["reference"] == "position"]
    q2 = "; ".join(f"{name} {readings[name]['q2_rise_time_s']:.2f} s and {readings[name]['q2_settling_time_s']:.2f} s"
                   for name in full)
    q2_po = [readings[name] for name in position_only]
    q2_sentence = (
        f"The Q2 column (q = 0.1, rise 1.06 s and settling 9.70 s in the paper) follows only from the readings "
        f"with the full reference: rise and settling {q2}. The position-only readings give "
        f"{min(v['q2_rise_time_s'] for v in q2_po):.2f}-{max(v['q2_rise_time_s'] for v in q2_po):.2f} s and "
        f"{min(v['q2_settling_time_s'] for v in q2_po):.2f}-{max(v['q2_settling_time_s'] for v in q2_po):.2f} s.")
    implied = math.degrees(math.acos(min(1.0, 1.0 / float(np.mean(missing[best]["paper"])))))
    tilt_sentence = (
        f"The paper's figure is what a vehicle tilted about {implied:.0f} deg lacks (m g / cos(tilt) holds its "
        "altitude). The tilt in each reading, largest and mean over the run's second half (any Q; Q5's "
        "thrust missing over the weight in brackets): "
        + ", ".join(f"{name} {v['tilt_max_deg']:.0f} / {v['rows'][-1]['tilt_mean_deg']:.0f} deg "
                    f"({missing[name]['ours'][-1]:.2f})" for name, v in ranked) + ".")
    if overall != best:
        overall_sentence = (f"The best-scoring eligible reading overall is **{overall}** "
                            f"({readings[overall]['description']}): {100 * readings[overall]['mean_rel_error']:.1f} %. "
                            "It flies the LQG's gain, which the caption does not say.")
    else:
        overall_sentence = "It is also the best-scoring eligible reading overall."
    ineligible = [name for name, v in ranked if not v["eligible"]]
    ineligible_sentence = " ".join(
        f"Not eligible as the paper's: {name} (rank {readings[name]['rank']}, "
        f"{100 * readings[name]['mean_rel_error']:.1f} %), because {readings[name]['why_not']}." for name in ineligible)
    values = {
        "command": command, "version": r["version"], "today": date.today().isoformat(), "machine": _machine(),
        "paper_rate_hz": f"{r['paper_rate_hz']:g}", "fastest_pole": f"{f['fastest_pole_q5_rad_s']:.3g}",
        "controllability": r["ranks"]["controllability"], "observability": r["ranks"]["observability"],
        "best": best, "best_description": readings[best]["description"],
        "mean_rel_error": f"{100 * r['altitude_mean_rel_error']:.1f}", "overall_sentence": overall_sentence,
        "altitude_table": markdown_table(headers, rows),
        "readings_table": markdown_table(
            ["rank", "reading", "what is flown", "gain", "eligible", "mean rel. error", "overshoot, ours - paper [pt]",
             "largest tilt [deg]"],
            [[v["rank"], name, v["description"], v["gain"].upper(), v["eligible"], f"{100 * v['mean_rel_error']:.1f} %",
              _fmt_list(v["overshoot_difference_pts"], 3), f"{v['tilt_max_deg']:.0f}"] for name, v in ranked]),
        "ineligible_sentence": ineligible_sentence,
        "slowest_poles": ", ".join(f"{v:.3f}" for v in f["slowest_pole_rad_s"].values()),
        "q2_sentence": q2_sentence, "tilt_sentence": tilt_sentence,
        "missing_ours": _fmt_list(missing[best]["ours"]), "missing_paper": _fmt_list(missing[best]["paper"]),
        "missing_position_only": _fmt_list(missing["circle_z"]["ours"]) if "circle_z" in missing else "-",
        "lateral_gain": f"{f['lateral_gain_at_pi']:.2f}", "lateral_phase": f"{f['lateral_phase_at_pi_deg']:.0f}",
        "lateral_gain_full": f"{f['lateral_gain_at_pi_full_reference']:.2f}",
        "lateral_phase_full": f"{f['lateral_phase_at_pi_full_reference_deg']:.0f}",
        "tracking_tables": tracking, "paper_mode_section": "", "flight_mode_section": "",
        "figures": "\n".join(f"![{p.stem}]({p.name})" for p in rep.figures),
    }
    paper_rows = {(row["mode"], row["trajectory"], row["controller"]): row for row in r["tracking"]}
    if ("paper", "circle", "lqr") in paper_rows:
        values["paper_mode_section"] = Template(sections["paper_mode"]).substitute(_paper_mode_values(r))
    if ("flight", "circle", "lqr") in paper_rows:
        values["flight_mode_section"] = Template(sections["flight_mode"]).substitute(_flight_mode_values(r))
    return Template(sections["main"]).substitute(values)


def _paper_mode_values(r: dict) -> dict:
    """The paper-mode section's numbers and verdicts."""
    rows = {(row["mode"], row["trajectory"], row["controller"]): row for row in r["tracking"]}
    alt = {(row["trajectory"], row["controller"], row["reading"]): row for row in r["tracking_alternatives"]}
    claims, verdicts = r["claims"], r["tracking_verdicts"]
    lqr_c = rows[("paper", "circle", "lqr")]
    full_c = alt[("circle", "lqr", "full reference")]
    lqg_c = rows[("paper", "circle", "lqg")]
    falling = alt[("circle", "lqg", "observer, no ground")]
    wins = claims["paper_lqg_beats_lqr"]
    reproduced = [v for v in verdicts if v["reproduced"]]
    still = [v for v in verdicts if v["coincides_with_motionless"]]

    def name(v: dict) -> str:
        return f"{v['trajectory']} {v['controller'].upper()} {v['axis']} ({v['paper_m']:.4f})"

    verdict_sentence = (
        f"{len(reproduced)} of the 8 values are reproduced within 10 % by some reading"
        + (": " + "; ".join(f"{name(v)} by '{v['nearest_reading']}' ({v['nearest_m']:.4f})" for v in reproduced)
           if reproduced else "")
        + f". Not reproduced: {'; '.join(name(v) for v in verdicts if not v['reproduced']) or 'none'}.")
    motionless_sentence = (
        f"{len(still)} of the paper's values lie within 10 % of what a vehicle that never moves scores"
        + (": " + "; ".join(f"{name(v)} against {v['motionless_m']:.4f}" for v in still) if still else "")
        + ". Such a value cannot tell tracking from not moving.")
    ground_sentence = (
        f"with our ground plane it never leaves the ground (final altitude {lqg_c['final_altitude_m']:.3f} m, "
        f"RMSE z {lqg_c['rmse_z_m']:.3f} m): its observer's model has no gravity and the paper applies no hover "
        f"thrust, so the thrust it commands stays below the weight. Without a ground, as in the paper's ode45 "
        f"model, it falls: {falling['final_altitude_m']:.1f} m after {r['duration_s']:g} s (RMSE z "
        f"{falling['rmse_z_m']:.1f} m). Neither tracks anything; on the ground its x and y RMSE are the "
        f"reference's own RMS ({lqg_c['rmse_x_m']:.3f} m on the circle).")
    won = [k for k, v in wins.items() if v]
    grounded = all(rows[("paper", t, "lqg")]["final_altitude_m"] < 0.1 for t in ("circle", "figure8"))
    wins_sentence = ("Where it wins, it is a vehicle that does not fly (final altitude below 0.1 m) scoring the "
                     "reference's RMS, which is below the LQR's lagging orbit. That is not tracking."
                     if won and grounded else "")
    table_rows = [[row["trajectory"], row["controller"].upper(), row["reading"], row["rmse_x_m"], row["rmse_y_m"],
                   row["rmse_z_m"], row.get("final_altitude_m")] for row in r["tracking_alternatives"]]
    return {
        "duration": f"{r['duration_s']:g}",
        "alternatives_table": markdown_table(["trajectory", "controller", "reading", "RMSE x", "RMSE y", "RMSE z",
                                              "final altitude [m]"], table_rows),
        "verdicts_table": markdown_table(
            ["trajectory", "controller", "axis", "paper", "nearest reading", "ours", "error", "reproduced",
             "motionless", "= motionless"],
            [[v["trajectory"], v["controller"].upper(), v["axis"], v["paper_m"], v["nearest_reading"], v["nearest_m"],
              f"{100 * v['nearest_rel_error']:.0f} %", v["reproduced"], v["motionless_m"],
              v["coincides_with_motionless"]] for v in verdicts]),
        "verdict_sentence": verdict_sentence, "motionless_sentence": motionless_sentence,
        "lqr_rmse_x": f"{lqr_c['rmse_x_m']:.3f}", "lqr_rmse_y": f"{lqr_c['rmse_y_m']:.3f}",
        "lqr_full_x": f"{full_c['rmse_x_m']:.3f}", "lqr_full_y": f"{full_c['rmse_y_m']:.3f}",
        "ground_sentence": ground_sentence, "wins_count": len(won), "wins_list": ", ".join(won) or "none",
        "wins_sentence": wins_sentence,
        "payload_effect": ", ".join(f"{v * 1000:.1f} mm ({k})"
                                    for k, v in claims["paper_lqr_payload_effect_m"].items()),
    }


def _flight_seed_rows(entries: list[dict]) -> list[list]:
    """The paired seeds' table (:func:`sitl.tools.paper.flight_seeds`), a row per trajectory and axis."""
    rows = []
    for entry in entries:
        for axis, a in entry["axes"].items():
            ci = a["lqg_minus_lqr"]["ci95_m"]
            rows.append([entry["trajectory"], axis, a["lqr_mean_m"], a["lqg_mean_m"],
                         f"{a['lqg_minus_lqr']['mean_m']:+.4f}", "-" if ci is None else f"{ci[0]:+.4f} .. {ci[1]:+.4f}",
                         f"{a['lqg_better']} / {len(entry['seeds'])}"])
    return rows


def _flight_mode_values(r: dict) -> dict:
    """The flight-mode section: LQR against LQG, steady window, and what the numbers say."""
    rows = {(row["trajectory"], row["controller"]): row for row in r["tracking"] if row["mode"] == "flight"}
    table, worse = [], []
    for trajectory in ("circle", "figure8"):
        lqr, lqg = rows[(trajectory, "lqr")], rows[(trajectory, "lqg")]
        cells = [trajectory]
        for axis in ("x", "y", "z", "3d"):
            cells += [lqr[f"steady_rmse_{axis}_m"], lqg[f"steady_rmse_{axis}_m"]]
            if lqg[f"steady_rmse_{axis}_m"] > lqr[f"steady_rmse_{axis}_m"]:
                worse.append(f"{trajectory} {axis}")
        table.append(cells)
    headers = ["trajectory"] + [f"{axis} {c}" for axis in ("x", "y", "z", "3D") for c in ("LQR", "LQG")]
    sentence = ("The LQG's steady RMSE is no worse than the LQR's on every axis of both trajectories."
                if not worse else f"The LQG's steady RMSE is above the LQR's on: {', '.join(worse)}.")
    seeds = r.get("flight_seeds", [])
    seeds_table = _flight_seed_rows(seeds)
    seeds_text = ("" if not seeds else
                  f"Over seeds {seeds[0]['seeds'][0]}..{seeds[0]['seeds'][-1]}, each flown by both (paired): the mean "
                  "steady RMSE of each, the mean LQG - LQR difference with its 95 % interval, and the seeds on "
                  "which the LQG was better [m]:\n\n"
                  + markdown_table(["trajectory", "axis", "LQR", "LQG", "LQG - LQR", "95 % interval", "LQG better"],
                                   seeds_table))
    return {"flight_table": markdown_table(headers, table), "flight_sentence": sentence, "flight_seeds": seeds_text,
            "seed": r["seed"]}
