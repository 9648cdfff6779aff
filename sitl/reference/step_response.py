"""Step characteristics of a recorded response, the one definition the paper reproduction and the ground
station's score share (numpy and python-control only, no numba: the ground station imports it).

python-control's ``step_info`` (rise 10-90 %, settling 2 %, overshoot, settling min/max after the rise,
peak) on the response shifted so that it starts at zero, against the final value the caller names: the
step's target (the ground station's score) or the response's last sample (MATLAB's ``stepinfo``
convention for data, which the paper's table follows).
"""

from __future__ import annotations

import math

import control
import numpy as np


def step_characteristics(t_s: np.ndarray, y: np.ndarray, start: float, final: float) -> dict[str, float]:
    """Rise and settling times [s], overshoot [%], settling min/max and peak (in ``y``'s units) of a step
    of ``y`` (sampled at ``t_s``) from ``start`` to ``final``. A response that never gets a tenth of the way
    (a log that ends right after the step) has no rise or settling time: NaN, and no overshoot; its extremes
    are the data's."""
    try:
        info = control.step_info(y - start, T=t_s - t_s[0], yfinal=final - start)
    except (IndexError, ValueError):  # python-control finds no 10 % crossing to measure from
        low, high = float(np.min(y)), float(np.max(y))
        return {"rise_time_s": math.nan, "settling_time_s": math.nan, "overshoot_pct": math.nan,
                "settling_min": low, "settling_max": high, "peak": high if final >= start else low}
    return {"rise_time_s": float(info["RiseTime"]), "settling_time_s": float(info["SettlingTime"]),
            "overshoot_pct": float(info["Overshoot"]), "settling_min": float(info["SettlingMin"] + start),
            "settling_max": float(info["SettlingMax"] + start), "peak": float(info["Peak"] + start)}
