"""`bicopter-gcs score`: how well a logged flight tracked, in the numbers a paper or a CI job needs.

Tracking error is the flown position (ground truth where the log has it, else the estimate) minus

- ``target``: the reference the autopilot was flying at the same instant (POSITION_TARGET_LOCAL_NED),
- ``mission``: the nearest point of the mission's geometry (the polyline through the mission's
  waypoints, or through the setpoints the ground station streamed), i.e. the cross-track deviation.

over a window, while the vehicle is off the ground: ``all`` is the tracking phase (the plan's stream, or
the time in Mission or Offboard),
``steady`` starts after the settling time (one period of a periodic trajectory; else 2 s or a quarter of
the phase, whichever is shorter). Step characteristics (python-control's ``step_info``: rise 10-90 %,
2 % settling) are given for the take-off and every jump of the reference altitude; estimator error is
the estimate minus the truth.
"""

from __future__ import annotations

import math

import numpy as np

from gcs_tools.logs.flightlog import FlightLog, FlightLogError, Series
from sitl.contract.mission_items import NAV_RETURN_TO_LAUNCH, POSITIONAL, item_target
from sitl.reference import step_response
from sitl.util.tables import text_table

STEP_JUMP_M = 0.2
DEFAULT_SETTLE_S = 2.0
TRACKING_MODES = {"OFFBOARD", "MISSION"}
LANDED_ON_GROUND, LANDED_TAKEOFF = 1, 3
STEP_HOLD_S = 5.0


def tracking_window(flight: FlightLog, window: str) -> tuple[float, float]:
    """(start, end) [s of vehicle time] of the tracking phase, or of its steady part."""
    record = flight.record or {}
    span = record.get("tracking_window_s")
    if span is not None:
        start, end = span
        steady = record.get("steady_from_s", start)
    else:
        spans = flight.mode_spans(TRACKING_MODES)
        if not spans:
            raise FlightLogError(f"{flight.path}: no Mission or Offboard flight in the log to score")
        start, end = max(spans, key=lambda s: s[1] - s[0])
        steady = start + min(DEFAULT_SETTLE_S, (end - start) / 4)
    return (float(steady) if window == "steady" else float(start)), float(end)


def _rmse(error: np.ndarray) -> dict[str, float]:
    out = {axis: float(np.sqrt(np.mean(error[:, i] ** 2))) for i, axis in enumerate("xyz")}
    out["3d"] = float(np.sqrt(np.mean(np.sum(error**2, axis=1))))
    return out


def mission_geometry(flight: FlightLog, start_s: float, end_s: float) -> np.ndarray:
    """(K, 3) NED polyline of the mission, or of the setpoints streamed in the window.

    A mission's polyline starts where the vehicle was when the window opened and visits each positional
    item's target (take-off and land over the previous point, return-to-launch over home, then down).
    """
    if flight.mission and flight.home is not None:
        here = tuple(flight.flown.at(np.array([start_s]))[0, :3])
        if not all(map(math.isfinite, here)):
            here = (0.0, 0.0, 0.0)
        points = [here]
        for item in flight.mission:
            if item.command in POSITIONAL:
                here = item_target(item, flight.home, here)
                points.append(here)
            elif item.command == NAV_RETURN_TO_LAUNCH:
                points += [(0.0, 0.0, here[2]), (0.0, 0.0, 0.0)]
                here = points[-1]
        if len(points) > 1:
            return np.array(points)
    sent = flight.setpoints.window(start_s, end_s)
    if len(sent):
        return sent.values[:, :3]
    raise FlightLogError(f"{flight.path}: no mission geometry in the log (no mission items, no setpoints sent)")


def nearest_on_polyline(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """For each point (n, 3), the nearest point (n, 3) of the polyline (K, 3)."""
    if len(polyline) == 1:
        return np.broadcast_to(polyline[0], points.shape).copy()
    a, b = polyline[:-1], polyline[1:]
    d = b - a
    length2 = np.maximum(np.sum(d * d, axis=1), 1e-12)
    out = np.empty_like(points)
    for start in range(0, len(points), 256):
        p = points[start:start + 256, None, :]
        s = np.clip(np.sum((p - a) * d, axis=2) / length2, 0.0, 1.0)
        candidates = a + s[..., None] * d
        best = np.argmin(np.sum((p - candidates) ** 2, axis=2), axis=1)
        out[start:start + 256] = candidates[np.arange(len(best)), best]
    return out


def step_characteristics(t: np.ndarray, altitude: np.ndarray, start_m: float, target_m: float, kind: str) -> dict:
    """python-control ``step_info`` of an altitude response from ``start_m`` to ``target_m``."""
    start_m += 0.0  # no "-0.0" in tables
    step = step_response.step_characteristics(t, altitude, start_m, target_m)
    return {"kind": kind, "from_m": start_m, "to_m": target_m, "t_s": float(t[0]),
            "rise_time_s": step["rise_time_s"], "settling_time_s": step["settling_time_s"],
            "overshoot_pct": step["overshoot_pct"], "settling_min_m": step["settling_min"],
            "settling_max_m": step["settling_max"], "peak_m": step["peak"]}


def takeoff_starts(flight: FlightLog) -> list[float]:
    """Times at which the landed state became TAKEOFF (in Takeoff mode or at a mission's start)."""
    landed = flight.landed
    if not len(landed):
        return [start for start, _ in flight.mode_spans({"TAKEOFF"})]
    state = landed.values[:, 0]
    rising = np.flatnonzero((state[1:] == LANDED_TAKEOFF) & (state[:-1] != LANDED_TAKEOFF)) + 1
    return [float(landed.t_s[i]) for i in rising]


def takeoff_segment(ref: Series, start_s: float) -> tuple[float, float] | None:
    """(end, target altitude) of the climb that starts at ``start_s``: the reference's altitude once it
    stops rising, held until it moves again (at most :data:`STEP_HOLD_S` later)."""
    after = ref.window(start_s, math.inf)
    altitude, climb = -after.column("z"), -after.column("vz")
    level = np.flatnonzero((altitude > STEP_JUMP_M) & (np.abs(climb) < 0.01))
    if not len(level):
        return None
    i = level[0]
    target = altitude[i]
    moved = np.linalg.norm(after.values[i:, :2] - after.values[i, :2], axis=1) > 0.05
    moved |= np.abs(altitude[i:] - target) > 0.05
    stop = after.t_s[i] + STEP_HOLD_S
    if moved.any():
        stop = min(stop, after.t_s[i + np.argmax(moved)])
    return float(stop), float(target)


def altitude_steps(flight: FlightLog) -> list[dict]:
    """Take-off and reference-altitude jumps, each with its step characteristics."""
    flown, ref = flight.flown, flight.reference
    steps: list[dict] = []
    segments = []
    for start in takeoff_starts(flight):
        segment = takeoff_segment(ref, start)
        if segment is not None:
            segments.append(("takeoff", start, *segment))
    for span_start, span_end in flight.mode_spans(TRACKING_MODES):
        part = ref.window(span_start, span_end)
        z = -part.values[:, 2]
        jumps = np.flatnonzero(np.abs(np.diff(z)) >= STEP_JUMP_M) + 1
        for i, j in enumerate(jumps):
            stop = part.t_s[jumps[i + 1]] if i + 1 < len(jumps) else span_end
            segments.append(("reference step", part.t_s[j], stop, float(z[j])))
    for kind, start, stop, target in segments:
        part = flown.window(start, stop)
        if len(part) < 5 or not math.isfinite(target):
            continue
        altitude = -part.column("z")
        initial = -flown.at(np.array([start]))[0, 2]
        if not math.isfinite(initial) or abs(target - initial) < STEP_JUMP_M:
            continue
        steps.append(step_characteristics(part.t_s, altitude, float(initial), float(target), kind))
    return steps


def estimator_error(flight: FlightLog, start_s: float, end_s: float) -> dict | None:
    """RMSE of the estimate against the truth (position [m] and attitude [deg]), or None without truth.

    Each estimate is compared with the truth at the instant it is stamped for (the truth interpolated with its
    own rates, :meth:`~gcs_tools.logs.flight_series.Series.hermite`): the vehicle stamps its estimate with the
    time its sensors were read, a control period before the truth it reports beside it.
    """
    estimate = flight.estimate.window(start_s, end_s)
    if not len(flight.truth) or not len(estimate):
        return None
    truth = flight.truth.hermite(estimate.t_s, ("x", "y", "z"), ("vx", "vy", "vz"))
    keep = np.all(np.isfinite(truth), axis=1)
    if not np.any(keep):
        return None
    out = {"position_rmse_m": _rmse(estimate.values[keep, :3] - truth[keep])}
    attitude = flight.attitude.window(start_s, end_s)
    if len(attitude):
        # Angles interpolated unwrapped (a yaw through +-180 deg), with their rates (the state's Euler rates).
        unwrapped = Series(flight.truth.columns, flight.truth.t_s, flight.truth.values.copy())
        unwrapped.values[:, 6:9] = np.unwrap(unwrapped.values[:, 6:9], axis=0)
        true_att = unwrapped.hermite(attitude.t_s, ("roll", "pitch", "yaw"), ("p", "q", "r"))
        ok = np.all(np.isfinite(true_att), axis=1)
        diff = np.angle(np.exp(1j * (attitude.values[ok, :3] - true_att[ok])))
        out["attitude_rmse_deg"] = {axis: float(np.degrees(np.sqrt(np.mean(diff[:, i] ** 2))))
                                    for i, axis in enumerate(("roll", "pitch", "yaw"))}
    return out


def wind_summary(flight: FlightLog, start_s: float, end_s: float) -> dict | None:
    """The air over the window (WIND_COV), or None if the log has none: its mean (NED), its mean and
    largest speed, and the standard deviation of each axis about the mean (the turbulence as flown)."""
    wind = flight.wind.window(start_s, end_s)
    if not len(wind):
        return None
    air = wind.values[:, :3]
    speed = np.linalg.norm(air, axis=1)
    return {"samples": len(wind), "mean_m_s": {a: float(v) for a, v in zip("ned", air.mean(axis=0), strict=True)},
            "mean_speed_m_s": float(speed.mean()), "max_speed_m_s": float(speed.max()),
            "std_m_s": {a: float(v) for a, v in zip("ned", air.std(axis=0), strict=True)}}


def battery_summary(flight: FlightLog, start_s: float, end_s: float) -> dict | None:
    """The battery over the window (BATTERY_STATUS), or None if the log has none: its lowest and last
    voltage, mean current, the charge drawn in the window and the remaining charge at its end."""
    battery = flight.battery.window(start_s, end_s)
    if not len(battery):
        return None
    voltage, current = battery.column("voltage_v"), battery.column("current_a")
    used, remaining = battery.column("used_mah"), battery.column("remaining")
    return {"samples": len(battery), "min_voltage_v": float(np.nanmin(voltage)), "end_voltage_v": float(voltage[-1]),
            "mean_current_a": float(np.nanmean(current)), "used_mah": float(used[-1] - used[0]),
            "end_remaining": float(remaining[-1])}


def score(flight: FlightLog, reference: str = "target", window: str = "steady") -> dict:
    """Score one flight; returns a JSON-ready dict (see the module docstring)."""
    start, end = tracking_window(flight, window)
    flown = flight.flown.window(start, end)
    if len(flight.landed):  # on the ground the reference aims below it (to stay down): not tracking
        airborne = flight.landed.at(flown.t_s)[:, 0] != LANDED_ON_GROUND
        flown = Series(flown.columns, flown.t_s[airborne], flown.values[airborne])
    if len(flown) < 2:
        raise FlightLogError(f"{flight.path}: fewer than 2 position samples in the {window} window "
                             f"[{start:.2f}, {end:.2f}] s")
    position = flown.values[:, :3]
    if reference == "target":
        if not len(flight.reference):
            raise FlightLogError(f"{flight.path}: no POSITION_TARGET_LOCAL_NED in the log (try --reference mission)")
        wanted = flight.reference.at(flown.t_s)[:, :3]
    else:
        wanted = nearest_on_polyline(position, mission_geometry(flight, start, end))
    keep = np.all(np.isfinite(wanted), axis=1)
    error = position[keep] - wanted[keep]
    record = flight.record or {}
    armed = flight.armed_span()
    tracking_start, tracking_end = tracking_window(flight, "all")
    return {
        "log": str(flight.path), "vehicle": flight.sysid,
        "plan": (record.get("plan") or {}).get("name"), "controller": record.get("controller"),
        "payload_kg": record.get("payload_kg"),
        "reference": reference, "window": window, "window_s": [start, end], "samples": int(keep.sum()),
        "position_source": "truth" if len(flight.truth) else "estimate",
        "rmse_m": _rmse(error), "max_deviation_m": float(np.max(np.linalg.norm(error, axis=1))),
        "mean_error_m": {axis: float(np.mean(error[:, i])) for i, axis in enumerate("xyz")},
        "time_to_complete_s": tracking_end - tracking_start,
        "flight_time_s": None if armed is None else armed[1] - armed[0],
        "steps": altitude_steps(flight),
        "estimator": estimator_error(flight, start, end),
        "wind": wind_summary(flight, start, end),
        "battery": battery_summary(flight, start, end),
        "notes": flight.notes,
    }


def score_table(result: dict) -> str:
    """The terminal form of :func:`score`'s result."""
    r = result["rmse_m"]
    payload = "-" if result["payload_kg"] is None else f"{result['payload_kg']:g}"
    flight_time = "-" if result["flight_time_s"] is None else f"{result['flight_time_s']:.2f}"
    rows = [
        ["plan / controller / payload [kg]", f"{result['plan'] or '-'} / {result['controller'] or '-'} / {payload}"],
        ["reference, window", f"{result['reference']}, {result['window']} "
                              f"[{result['window_s'][0]:.2f}, {result['window_s'][1]:.2f}] s"],
        ["samples (position from)", f"{result['samples']} ({result['position_source']})"],
        ["RMSE x / y / z [m]", f"{r['x']:.4f} / {r['y']:.4f} / {r['z']:.4f}"],
        ["RMSE 3D [m]", f"{r['3d']:.4f}"],
        ["max deviation [m]", f"{result['max_deviation_m']:.4f}"],
        ["time to complete [s]", f"{result['time_to_complete_s']:.2f}"],
        ["flight time, arm to disarm [s]", flight_time],
    ]
    est = result["estimator"]
    if est is not None:
        e = est["position_rmse_m"]
        rows.append(["estimator RMSE x / y / z [m]", f"{e['x']:.4f} / {e['y']:.4f} / {e['z']:.4f}"])
        if "attitude_rmse_deg" in est:
            a = est["attitude_rmse_deg"]
            rows.append(["estimator RMSE roll / pitch / yaw [deg]",
                         f"{a['roll']:.3f} / {a['pitch']:.3f} / {a['yaw']:.3f}"])
    wind = result.get("wind")
    if wind is not None:
        m, sd = wind["mean_m_s"], wind["std_m_s"]
        rows.append(["wind mean N / E / D [m/s]", f"{m['n']:.2f} / {m['e']:.2f} / {m['d']:.2f}"])
        rows.append(["wind speed mean / max [m/s]", f"{wind['mean_speed_m_s']:.2f} / {wind['max_speed_m_s']:.2f}"])
        rows.append(["wind std N / E / D [m/s]", f"{sd['n']:.2f} / {sd['e']:.2f} / {sd['d']:.2f}"])
    battery = result.get("battery")
    if battery is not None:
        rows.append(["battery lowest / last voltage [V]",
                     f"{battery['min_voltage_v']:.2f} / {battery['end_voltage_v']:.2f}"])
        rows.append(["battery mean current [A], drawn [mAh]",
                     f"{battery['mean_current_a']:.1f}, {battery['used_mah']:.0f}"])
        rows.append(["battery remaining at the end", f"{100 * battery['end_remaining']:.0f} %"])
    out = text_table(["metric", "value"], rows)
    if result["steps"]:
        out += "\n\n" + text_table(
            ["altitude step", "from [m]", "to [m]", "rise [s]", "settling [s]", "overshoot [%]", "peak [m]"],
            [[s["kind"], s["from_m"], s["to_m"], s["rise_time_s"], s["settling_time_s"], s["overshoot_pct"],
              s["peak_m"]] for s in result["steps"]])
    for note in result["notes"]:
        out += f"\nnote: {note}"
    return out
