"""The sweep's figures and its paired LQR-LQG comparison.

- ``rmse_vs_<axis>.png``: steady-state 3D RMSE against each swept numeric axis, median and 5-95 %
  band over every run at that value (the other axes pooled), one curve per controller;
- ``rates_<a>_<b>.png``: crash rate and mean saturated fraction over the first two numeric axes;
- ``lqg_minus_lqr.png``: the paired difference LQG - LQR of the steady 3D RMSE per grid point (same
  noise seeds for both: see :meth:`~sitl.tools.sweep_spec.SweepSpec.noise_seed`), mean and 95 % confidence
  interval (Student's t over the seeds).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

from sitl.tools.sweep_spec import SweepSpec  # noqa: E402

METRIC = "steady_rmse_3d_m"
COLOURS = {"lqr": "tab:blue", "lqg": "tab:red", None: "tab:green"}


def numeric_axes(spec: SweepSpec) -> list[str]:
    """Swept axes with more than one numeric value."""
    return [n for n, v in spec.axes.items() if n != "controller" and len(v) > 1]


def mean_interval(differences) -> dict:
    """``{"n", "mean_m", "ci95_m"}``: the mean of paired differences [m] and its 95 % Student-t confidence interval
    (None with fewer than two)."""
    d = np.asarray(differences, dtype=float)
    mean = float(np.mean(d))
    if len(d) < 2:
        return {"n": len(d), "mean_m": mean, "ci95_m": None}
    half = float(stats.t.ppf(0.975, len(d) - 1) * np.std(d, ddof=1) / np.sqrt(len(d)))
    return {"n": len(d), "mean_m": mean, "ci95_m": [mean - half, mean + half]}


def paired_differences(spec: SweepSpec, rows: list[dict]) -> dict | None:
    """LQG - LQR of the steady 3D RMSE, paired by grid point and seed; None without both controllers.

    Per point of the other axes: n, mean and the 95 % confidence interval of the mean; and over all pairs.
    """
    if set(spec.axes.get("controller", ())) != {"lqr", "lqg"}:
        return None
    others = [n for n in spec.axes if n != "controller"]
    by_key: dict[tuple, dict[str, float]] = {}
    for row in rows:
        key = (tuple(row[n] for n in others), row["seed_index"])
        by_key.setdefault(key, {})[row["controller"]] = row[METRIC]
    groups: dict[tuple, list[float]] = {}
    for (values, _), pair in by_key.items():
        if len(pair) == 2:
            groups.setdefault(values, []).append(pair["lqg"] - pair["lqr"])

    return {"metric": METRIC, "axes": others,
            "points": [{**dict(zip(others, values, strict=True)), **mean_interval(d)} for values, d in groups.items()],
            "all": mean_interval([x for d in groups.values() for x in d])}


def figures(spec: SweepSpec, rows: list[dict], paired: dict | None, out: Path) -> list[Path]:
    """Write every figure the sweep's axes allow; returns their paths."""
    paths = []
    controllers = list(spec.axes.get("controller", (None,)))
    for axis in numeric_axes(spec):
        fig, ax = plt.subplots(figsize=(7, 4))
        values = np.array(spec.axes[axis])
        for c in controllers:
            mine = [r for r in rows if c is None or r["controller"] == c]
            q = np.array([np.quantile([r[METRIC] for r in mine if r[axis] == v], (0.05, 0.5, 0.95)) for v in values])
            label = c.upper() if c else "runs"
            ax.fill_between(values, q[:, 0], q[:, 2], color=COLOURS[c], alpha=0.2, label=f"{label} 5-95 %")
            ax.plot(values, q[:, 1], "o-", color=COLOURS[c], label=f"{label} median")
        ax.set(xlabel=axis, ylabel="steady-state RMSE 3D [m]", title=f"{spec.trajectory}: RMSE against {axis}")
        ax.grid(True, alpha=0.3)
        ax.legend()
        fig.tight_layout()
        paths.append(out / f"rmse_vs_{axis}.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    numeric = numeric_axes(spec)
    if len(numeric) >= 2:
        a, b = numeric[:2]
        va, vb = spec.axes[a], spec.axes[b]
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for ax, (key, title) in zip(axes, (("crashed", "crash rate"), ("saturated_fraction", "saturated fraction")),
                                    strict=True):
            grid = np.array([[np.mean([float(r[key]) for r in rows if r[a] == x and r[b] == y]) for x in va]
                             for y in vb])
            image = ax.imshow(grid, origin="lower", aspect="auto", vmin=0.0, vmax=max(1e-9, float(grid.max())),
                              cmap="viridis")
            ax.set_xticks(range(len(va)), [f"{x:g}" for x in va])
            ax.set_yticks(range(len(vb)), [f"{y:g}" for y in vb])
            ax.set(xlabel=a, ylabel=b, title=title)
            fig.colorbar(image, ax=ax)
        fig.tight_layout()
        paths.append(out / f"rates_{a}_{b}.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    if paired and paired["points"]:
        fig, ax = plt.subplots(figsize=(max(6, 0.5 * len(paired["points"])), 4))
        labels, means, low, high = [], [], [], []
        for p in paired["points"]:
            labels.append(", ".join(f"{p[n]:g}" for n in paired["axes"]))
            means.append(p["mean_m"])
            ci = p["ci95_m"] or [p["mean_m"], p["mean_m"]]
            low.append(p["mean_m"] - ci[0])
            high.append(ci[1] - p["mean_m"])
        x = np.arange(len(labels))
        ax.errorbar(x, means, yerr=[low, high], fmt="o", color="tab:purple", capsize=3, label="mean, 95 % CI")
        ax.axhline(0.0, color="black", linewidth=0.8)
        crowded = len(labels) > 6
        ax.set_xticks(x, labels, fontsize=8, rotation=45 if crowded else 0, ha="right" if crowded else "center")
        ax.set(xlabel=", ".join(paired["axes"]), ylabel="LQG - LQR, steady RMSE 3D [m]",
               title="paired difference (same noise seeds)")
        ax.grid(True, alpha=0.3)
        ax.legend()
        fig.tight_layout()
        paths.append(out / "lqg_minus_lqr.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths
