"""A vehicle's own ULog flight log (``.ulg``, written by bicopter-sitl or downloaded with ``bicopter-gcs logs``)
as the same arrays a .tlog gives (:class:`~gcs_tools.logs.flightlog.FlightLog`), so that ``score``, ``plot``,
``compare`` and ``view`` read either.

The series come from the topics of :mod:`sitl.contract.flight_log_topics`: ``reference`` from
vehicle_local_position_setpoint, ``estimate`` from vehicle_local_position, ``attitude`` from
vehicle_attitude's quaternion and vehicle_angular_velocity, ``truth`` from bicopter_truth, ``inputs`` from
bicopter_control, ``modes`` and ``landed`` from vehicle_status (PX4's nav_state back to the mode's
custom_mode), ``battery`` from battery_status; home is the local frame's reference point, the STATUSTEXTs
the log's messages. A ULog has no ground-station side: no ``setpoints``, no mission, no wind (the .tlog's
WIND_COV), and the vehicle's clock is the log's timestamps.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pyulog import ULog

from gcs_tools.logs.flight_series import COLUMNS, FlightLog, FlightLogError, Series
from sitl.contract import flight_log_topics as topics
from sitl.contract.geodesy import Home
from sitl.contract.modes import NAV_STATES


class UlogError(Exception):
    """A file that is not a readable ULog flight log."""


def _data(ulog: ULog) -> dict[str, dict]:
    return {d.name: d.data for d in ulog.data_list if d.multi_id == 0}


def _stamps(d: dict) -> np.ndarray:
    """A topic's times [s]: the instant its data is for (``timestamp_sample``, as PX4 has it) where it carries
    one, else when it was logged."""
    return np.asarray(d["timestamp_sample"] if "timestamp_sample" in d else d["timestamp"], dtype=float) / 1e6


def _series(data: dict, topic: str, fields: tuple[str, ...], columns: tuple[str, ...]) -> Series:
    d = data.get(topic)
    if d is None:
        return Series(columns, np.zeros(0), np.zeros((0, len(columns))))
    values = np.column_stack([np.asarray(d[f], dtype=float) for f in fields]) if fields else np.zeros((len(d), 0))
    return Series(columns, _stamps(d), values)


def _euler(q: np.ndarray) -> np.ndarray:
    """ZYX roll, pitch, yaw of (n, 4) quaternions (w, x, y, z)."""
    w, x, y, z = (q[:, i] for i in range(4))
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.column_stack([roll, pitch, yaw])


def load_ulog(path: Path) -> FlightLog:
    """Read a ``.ulg`` into a :class:`~gcs_tools.logs.flightlog.FlightLog`."""
    path = Path(path)
    try:
        ulog = ULog(str(path))
    except Exception as exc:  # noqa: BLE001 - pyulog raises what it meets: a bad file is one clear error
        raise UlogError(f"{path}: not a readable ULog ({type(exc).__name__}: {exc})") from exc
    data = _data(ulog)
    if topics.LOCAL_POSITION not in data:
        raise FlightLogError(f"{path}: no {topics.LOCAL_POSITION} in the log (not a flight log of this vehicle?)")
    xyz = ("x", "y", "z", "vx", "vy", "vz")
    series = {
        "reference": _series(data, topics.SETPOINT, (*xyz, "yaw"), COLUMNS["reference"]),
        "estimate": _series(data, topics.LOCAL_POSITION, xyz, COLUMNS["estimate"]),
        "truth": _series(data, topics.TRUTH, ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw",
                                                      "rollspeed", "pitchspeed", "yawspeed"), COLUMNS["truth"]),
        "inputs": _series(data, topics.CONTROL, (*(f"u_applied[{i}]" for i in range(4)),
                                                         *(f"u_commanded[{i}]" for i in range(4)), "saturation"),
                          COLUMNS["inputs"]),
        "battery": _series(data, topics.BATTERY, ("voltage_v", "current_a", "discharged_mah", "remaining"),
                           COLUMNS["battery"]),
    }
    for name in ("setpoints", "wind"):
        series[name] = Series(COLUMNS[name], np.zeros(0), np.zeros((0, len(COLUMNS[name]))))
    attitude = data.get(topics.ATTITUDE)
    if attitude is not None:
        q = np.column_stack([attitude[f"q[{i}]"] for i in range(4)]).astype(float)
        t = _stamps(attitude)
        rates = _series(data, topics.ANGULAR_VELOCITY, ("xyz[0]", "xyz[1]", "xyz[2]"), ("p", "q", "r"))
        series["attitude"] = Series(COLUMNS["attitude"], t, np.column_stack([_euler(q), rates.at(t)]))
    else:
        series["attitude"] = Series(COLUMNS["attitude"], np.zeros(0), np.zeros((0, 6)))
    status = data.get(topics.STATUS)
    custom = {nav: mode.custom_mode for mode, nav in NAV_STATES.items()}
    if status is not None:
        t = np.asarray(status["timestamp"], dtype=float) / 1e6
        modes = np.array([custom.get(int(n), 0) for n in status["nav_state"]], dtype=float)
        armed = (np.asarray(status["arming_state"]) == topics.ARMING_STATE_ARMED).astype(float)
        series["modes"] = Series(COLUMNS["modes"], t, np.column_stack([modes, armed]))
        series["landed"] = Series(COLUMNS["landed"], t, np.asarray(status["landed_state"], dtype=float)[:, None])
    else:
        for name in ("modes", "landed"):
            series[name] = Series(COLUMNS[name], np.zeros(0), np.zeros((0, len(COLUMNS[name]))))
    local = data[topics.LOCAL_POSITION]
    home = Home(float(local["ref_lat"][0]), float(local["ref_lon"][0]), float(local["ref_alt"][0])) \
        if len(local["timestamp"]) else None
    texts = [(m.timestamp / 1e6, m.message) for m in ulog.logged_messages]
    sysid = int(ulog.initial_parameters.get("MAV_SYS_ID", 1))
    notes = [f"read from the vehicle's ULog ({ulog.msg_info_dict.get('sys_name', '?')}): no ground-station "
             "setpoints, mission or wind in it"]
    return FlightLog(path, sysid, series, home, [], texts, None, None, notes)
