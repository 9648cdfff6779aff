"""Figures in the style of the paper's: altitude responses, 2D/3D tracking, position against time.

Plotting uses matplotlib's non-interactive Agg backend so that it runs headless. Positions are drawn
as the paper draws them: x and y as flown (north, east), altitude up (``-z`` NED).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sitl.contract.layout import X, Y, Z
from sitl.sim.offline import RunResult  # noqa: E402

COLOURS = {"reference": "black", "lqr": "tab:blue", "lqg": "tab:red"}


def altitude_figure(series: dict[int, tuple], path: Path, title: str) -> Path:
    """Altitude against time for the five Q variants (paper's "Altitude response" figure)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for q, (t, altitude) in sorted(series.items()):
        ax.plot(t, altitude, label=f"Q{q}")
    ax.axhline(2.0, color="black", linestyle="--", linewidth=0.8, label="reference")
    ax.set(xlabel="time [s]", ylabel="altitude [m]", title=title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def tracking_figures(runs: dict[str, RunResult], stem: Path, title: str) -> list[Path]:
    """2D (x-y), 3D and position-against-time figures of LQR and LQG against the reference."""
    first = next(iter(runs.values()))
    ref = first.reference
    paths = []

    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(ref[:, 0], ref[:, 2], color=COLOURS["reference"], linestyle="--", label="reference")
    for name, run in runs.items():
        ax.plot(run.truth[:, 0], run.truth[:, 2], color=COLOURS[name], label=name.upper())
    ax.set(xlabel="x [m]", ylabel="y [m]", title=f"{title} (2D)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    paths.append(stem.with_name(stem.name + "_2d.png"))
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(ref[:, X], ref[:, Y], -ref[:, Z], color=COLOURS["reference"], linestyle="--", label="reference")
    for name, run in runs.items():
        ax.plot(run.truth[:, X], run.truth[:, Y], -run.truth[:, Z], color=COLOURS[name], label=name.upper())
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="altitude [m]", title=f"{title} (3D)")
    ax.legend()
    fig.tight_layout()
    paths.append(stem.with_name(stem.name + "_3d.png"))
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for ax, (column, label, sign) in zip(axes, ((0, "x [m]", 1), (2, "y [m]", 1), (4, "altitude [m]", -1)),
                                         strict=True):
        ax.plot(first.t_s, sign * ref[:, column], color=COLOURS["reference"], linestyle="--", label="reference")
        for name, run in runs.items():
            ax.plot(run.t_s, sign * run.truth[:, column], color=COLOURS[name], label=name.upper())
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[0].set_title(f"{title}: position against time")
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    paths.append(stem.with_name(stem.name + "_time.png"))
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths
