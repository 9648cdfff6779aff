"""`bicopter-gcs plot` and the overlays of `compare`: PNG figures of logged flights, like the paper's.

Drawn as the paper draws: x and y as flown (north, east), altitude up (``-z`` NED), time on the
vehicle's clock from the start of the tracking phase. Headless (matplotlib's Agg backend).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gcs_tools.analysis.score import tracking_window  # noqa: E402
from gcs_tools.logs.flightlog import FlightLog  # noqa: E402

STYLE = {"reference": dict(color="black", linestyle="--", linewidth=1.0),
         "truth": dict(color="tab:blue", linewidth=1.4),
         "estimate": dict(color="tab:orange", linewidth=0.8, alpha=0.8)}


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _tracking(flight: FlightLog):
    """The tracking window and the series cut to it (a little margin before)."""
    start, end = tracking_window(flight, "all")
    cut = {name: getattr(flight, name).window(start - 0.5, end) for name in
           ("reference", "truth", "estimate", "attitude", "inputs", "wind", "battery")}
    return start, end, cut


def _three_lines(t, values, labels, ylabel: str, title: str):
    """One panel of three series against the time from the start of tracking (errors per axis, wind)."""
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for i, label in enumerate(labels):
        ax.plot(t, values[:, i], label=label, linewidth=1.0)
    ax.set(xlabel="time from the start of tracking [s]", ylabel=ylabel, title=title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right")
    return fig, ax


def _shade_steady(ax, flight: FlightLog, start: float) -> None:
    steady, _ = tracking_window(flight, "steady")
    if steady > start:
        ax.axvspan(0.0, steady - start, color="grey", alpha=0.12, linewidth=0)


def plot_flight(flight: FlightLog, out: Path) -> list[Path]:
    """Write the figures of one flight into ``out``; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    start, end, s = _tracking(flight)
    title = flight.name
    paths = []

    fig, ax = plt.subplots(figsize=(6, 6))
    for name in ("reference", "truth", "estimate"):
        if len(s[name]):
            ax.plot(s[name].column("x"), s[name].column("y"), label=name, **STYLE[name])
    ax.set(xlabel="x (north) [m]", ylabel="y (east) [m]", title=f"{title}: trajectory")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend()
    paths.append(_save(fig, out / "trajectory_2d.png"))

    fig = plt.figure(figsize=(7, 6))
    ax3 = fig.add_subplot(projection="3d")
    for name in ("reference", "truth"):
        if len(s[name]):
            ax3.plot(s[name].column("x"), s[name].column("y"), -s[name].column("z"), label=name, **STYLE[name])
    ax3.set(xlabel="x [m]", ylabel="y [m]", zlabel="altitude [m]", title=f"{title}: 3D trajectory")
    ax3.legend()
    paths.append(_save(fig, out / "trajectory_3d.png"))

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for ax, axis, sign, label in zip(axes, "xyz", (1, 1, -1), ("x [m]", "y [m]", "altitude [m]"), strict=True):
        for name in ("reference", "truth", "estimate"):
            if len(s[name]):
                ax.plot(s[name].t_s - start, sign * s[name].column(axis), label=name, **STYLE[name])
        _shade_steady(ax, flight, start)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[0].set_title(f"{title}: position against time (shaded: settling)")
    axes[-1].set_xlabel("time from the start of tracking [s]")
    paths.append(_save(fig, out / "position_time.png"))

    if len(s["reference"]) and len(s["truth"]):
        error = s["truth"].values[:, :3] - s["reference"].at(s["truth"].t_s)[:, :3]
        fig, ax = _three_lines(s["truth"].t_s - start, error, [f"{a} error" for a in "xyz"], "truth - reference [m]",
                               f"{title}: tracking error")
        _shade_steady(ax, flight, start)
        paths.append(_save(fig, out / "tracking_error.png"))

    if len(s["attitude"]):
        fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
        for i, (ax, angle) in enumerate(zip(axes, ("roll", "pitch", "yaw"), strict=True)):
            if len(s["truth"]):
                ax.plot(s["truth"].t_s - start, np.degrees(s["truth"].column(angle)), label="truth", **STYLE["truth"])
            ax.plot(s["attitude"].t_s - start, np.degrees(s["attitude"].values[:, i]), label="estimate",
                    **STYLE["estimate"])
            ax.set_ylabel(f"{angle} [deg]")
            ax.grid(True, alpha=0.3)
        axes[0].legend(loc="upper right")
        axes[0].set_title(f"{title}: attitude against time")
        axes[-1].set_xlabel("time from the start of tracking [s]")
        paths.append(_save(fig, out / "attitude_time.png"))

    if len(s["inputs"]):
        inputs = s["inputs"]
        t = inputs.t_s - start
        fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
        saturated = inputs.column("saturation") > 0
        for i, ax in enumerate(axes):
            ax.plot(t, inputs.values[:, 4 + i], color="grey", linewidth=0.8, label="commanded")
            ax.plot(t, inputs.values[:, i], color="tab:green", linewidth=1.2, label="applied")
            ax.fill_between(t, 0, 1, where=saturated, transform=ax.get_xaxis_transform(), color="tab:red",
                            alpha=0.15, linewidth=0, label="saturated")
            ax.set_ylabel(f"u{i + 1} [N]")
            ax.grid(True, alpha=0.3)
        axes[0].legend(loc="upper right", ncols=3)
        axes[0].set_title(f"{title}: inputs (saturated {100 * saturated.mean():.1f} % of samples)")
        axes[-1].set_xlabel("time from the start of tracking [s]")
        paths.append(_save(fig, out / "inputs.png"))

    if len(s["wind"]):
        wind = s["wind"]
        fig, _ = _three_lines(wind.t_s - start, wind.values[:, :3], ["north", "east", "down"], "air velocity [m/s]",
                              f"{title}: wind (WIND_COV)")
        paths.append(_save(fig, out / "wind.png"))

    if len(s["battery"]):
        battery = s["battery"]
        t = battery.t_s - start
        fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        axes[0].plot(t, battery.column("voltage_v"), color="tab:blue", linewidth=1.2)
        axes[0].set(ylabel="voltage [V]", title=f"{title}: battery (BATTERY_STATUS)")
        axes[1].plot(t, battery.column("current_a"), color="tab:orange", linewidth=1.2)
        axes[1].set(ylabel="current [A]", xlabel="time from the start of tracking [s]")
        for ax in axes:
            ax.grid(True, alpha=0.3)
        paths.append(_save(fig, out / "battery.png"))

    if len(s["truth"]) and len(s["estimate"]):
        error = s["estimate"].at(s["truth"].t_s)[:, :3] - s["truth"].values[:, :3]
        fig, _ = _three_lines(s["truth"].t_s - start, error, list("xyz"), "estimate - truth [m]",
                              f"{title}: estimator error")
        paths.append(_save(fig, out / "estimator_error.png"))
    return paths


def plot_overlay(flights: list[FlightLog], out: Path, stem: str = "compare") -> list[Path]:
    """Overlaid 2D trajectories and tracking errors of several flights (the paper's LQR-vs-LQG figures)."""
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 6))
    first = True
    for flight in flights:
        start, end, s = _tracking(flight)
        if first and len(s["reference"]):
            ax.plot(s["reference"].column("x"), s["reference"].column("y"), label="reference", **STYLE["reference"])
            first = False
        flown = s["truth"] if len(s["truth"]) else s["estimate"]
        ax.plot(flown.column("x"), flown.column("y"), label=flight.name, linewidth=1.2)
    ax.set(xlabel="x (north) [m]", ylabel="y (east) [m]", title="trajectories")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    paths = [_save(fig, out / f"{stem}_trajectory_2d.png")]

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for flight in flights:
        start, end, s = _tracking(flight)
        flown = s["truth"] if len(s["truth"]) else s["estimate"]
        if len(s["reference"]) and len(flown):
            error = np.linalg.norm(flown.values[:, :3] - s["reference"].at(flown.t_s)[:, :3], axis=1)
            ax.plot(flown.t_s - start, error, label=flight.name, linewidth=1.0)
    ax.set(xlabel="time from the start of tracking [s]", ylabel="|position error| [m]", title="tracking error")
    ax.set_yscale("log")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize="small")
    paths.append(_save(fig, out / f"{stem}_tracking_error.png"))
    return paths
