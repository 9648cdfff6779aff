"""A flight log as arrays: what a .tlog says the vehicle was asked to do, believed and did.

Every series is on the vehicle's clock (``time_boot_ms`` / ``time_usec`` of its messages, seconds);
messages without a time field (HEARTBEAT, EXTENDED_SYS_STATE, STATUSTEXT) take the time of the latest
timed message before them. Sources, all NED:

======================  =============================  ==========================================
series                  message                        meaning
======================  =============================  ==========================================
``reference``           POSITION_TARGET_LOCAL_NED      the setpoint the autopilot is flying
``estimate``            LOCAL_POSITION_NED, ATTITUDE   the autopilot's estimate
``truth``               ODOMETRY (estimator MOCAP)     ground truth (bicopter-sitl; absent on PX4)
``inputs``              ACTUATOR_OUTPUT_STATUS         u applied (4), u commanded (4) [N], saturation
``setpoints``           SET_POSITION_TARGET_LOCAL_NED  what the ground station sent (its own frames)
``wind``                WIND_COV                       the air's velocity and its variances (the
                                                       simulated air on bicopter-sitl; PX4's estimate)
``battery``             BATTERY_STATUS                 voltage [V], current [A], charge drawn [mAh],
                                                       remaining [0..1]
======================  =============================  ==========================================

A vehicle restart shows as its clock jumping back; the log keeps the last boot in which the vehicle
flew (armed) and says so in ``notes``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.logs.flight_series import AFTER_S, COLUMNS, FlightLog, FlightLogError, Series  # noqa: F401 - importable from here too
from gcs_tools.logs.tlog import TlogError, read_tlog
from sitl.contract import offboard
from sitl.contract.geodesy import Home
from sitl.contract.mission_items import MissionItem, item_from_message
from sitl.contract.wire import RESTART_JUMP_S

TRUTH_ESTIMATOR = mavlink.MAV_ESTIMATOR_TYPE_MOCAP


def flight_record_path(log: Path) -> Path:
    """The JSON record `bicopter-gcs fly` writes beside a flight's .tlog."""
    return log.with_name(log.name + ".json")


def load_flight(path: Path, allow_truncated: bool = False) -> FlightLog:
    """Read a .tlog (and the flight record beside it, if any), or a vehicle's ``.ulg``
    (:func:`gcs_tools.logs.ulog_reader.load_ulog`), into a :class:`FlightLog`."""
    path = Path(path)
    if path.suffix == ".ulg":
        from gcs_tools.logs.ulog_reader import UlogError, load_ulog

        try:
            return load_ulog(path)
        except UlogError as exc:
            raise FlightLogError(str(exc)) from exc
    contents = read_tlog(path)
    if contents.truncated_at is not None and not allow_truncated:
        raise TlogError(f"{path}: truncated at byte {contents.truncated_at} (cut inside a record); "
                        "--allow-truncated uses the part before it")
    sysid = next((m.get_srcSystem() for _, m in contents.records
                  if m.get_type() == "HEARTBEAT" and m.autopilot != mavlink.MAV_AUTOPILOT_INVALID), None)
    if sysid is None:
        raise FlightLogError(f"{path}: no vehicle heartbeat in the log")
    rows: dict[str, list] = {name: [] for name in COLUMNS}
    home = None
    items: dict[int, MissionItem] = {}
    mission_count = None
    texts: list[tuple[float, str]] = []
    t = 0.0
    boot = 0
    for _, msg in contents.records:
        kind = msg.get_type()
        from_vehicle = msg.get_srcSystem() == sysid and msg.get_srcComponent() == 1
        if not from_vehicle:
            if (kind == "SET_POSITION_TARGET_LOCAL_NED" and msg.target_system == sysid
                    and not msg.type_mask & offboard.POSITION_IGNORED):
                rows["setpoints"].append((boot, msg.time_boot_ms / 1000.0, msg.x, msg.y, msg.z))
            elif kind == "MISSION_COUNT" and msg.mission_type == 0:
                mission_count, items = msg.count, {}
            elif kind == "MISSION_ITEM_INT" and msg.mission_type == 0:
                items[msg.seq] = item_from_message(msg)
            continue
        stamp = vehicle_time(msg)
        if stamp is not None:
            if stamp + RESTART_JUMP_S < t:
                boot += 1
            t = stamp
        row = vehicle_row(msg)
        if row is not None:
            rows[row[0]].append((boot, t, *row[1]))
        elif kind == "HOME_POSITION":
            home = Home(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        elif kind == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            texts.append((t, text.rstrip("\x00")))
        elif kind == "MISSION_COUNT" and msg.mission_type == 0:
            mission_count, items = msg.count, {}
        elif kind == "MISSION_ITEM_INT" and msg.mission_type == 0:
            items[msg.seq] = item_from_message(msg)
    chosen, notes = _choose_boot(rows, boot)
    series = {}
    for name, columns in COLUMNS.items():
        data = np.array([r[1:] for r in rows[name] if r[0] == chosen], dtype=float).reshape(-1, len(columns) + 1)
        order = np.argsort(data[:, 0], kind="stable")
        series[name] = Series(columns, data[order, 0], data[order, 1:])
    mission = [items[i] for i in range(mission_count or 0) if i in items]
    record = _read_record(path)
    if contents.truncated_at is not None:
        notes.append(f"log truncated at byte {contents.truncated_at}; read up to there")
    return FlightLog(path, sysid, series, home, mission, texts, record, contents.truncated_at, notes)


def vehicle_row(msg) -> tuple[str, tuple] | None:
    """The series (of :data:`COLUMNS`) that one of the vehicle's messages feeds, and its values (its time is
    :func:`vehicle_time`'s); None for a message that feeds none. Shared by :func:`load_flight` and the live
    view (:mod:`gcs_tools.view.viewer`), so that both read a message the same way."""
    kind = msg.get_type()
    if kind == "POSITION_TARGET_LOCAL_NED":
        return "reference", (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, msg.yaw)
    if kind == "LOCAL_POSITION_NED":
        return "estimate", (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
    if kind == "ATTITUDE":
        return "attitude", (msg.roll, msg.pitch, msg.yaw, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
    if kind == "ODOMETRY" and msg.estimator_type == TRUTH_ESTIMATOR:
        roll, pitch, yaw = offboard.quaternion_to_euler(msg.q) or (math.nan,) * 3  # not a rotation: a gap
        return "truth", (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, roll, pitch, yaw, msg.rollspeed,
                         msg.pitchspeed, msg.yawspeed)
    if kind == "ACTUATOR_OUTPUT_STATUS":
        return "inputs", tuple(msg.actuator[:9])
    if kind == "BATTERY_STATUS" and msg.id == 0:
        cells = [v for v in msg.voltages if v != 65535]
        current = math.nan if msg.current_battery == -1 else msg.current_battery / 100.0
        remaining = math.nan if msg.battery_remaining == -1 else msg.battery_remaining / 100.0
        return "battery", (sum(cells) / 1000.0 if cells else math.nan, current,
                           math.nan if msg.current_consumed == -1 else float(msg.current_consumed), remaining)
    if kind == "WIND_COV":
        return "wind", (msg.wind_x, msg.wind_y, msg.wind_z, msg.var_horiz, msg.var_vert)
    if kind == "HEARTBEAT":
        return "modes", (msg.custom_mode, msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    if kind == "EXTENDED_SYS_STATE":
        return "landed", (msg.landed_state,)
    return None


def vehicle_time(msg) -> float | None:
    """A message's time on the vehicle clock [s], from ``time_boot_ms`` or (for the messages that carry it as
    such) ``time_usec``; None for a message without one."""
    boot_ms = getattr(msg, "time_boot_ms", None)
    if boot_ms is not None:
        return boot_ms / 1000.0
    usec = getattr(msg, "time_usec", None)
    if usec is not None and msg.get_type() in ("ODOMETRY", "ACTUATOR_OUTPUT_STATUS", "WIND_COV"):
        return usec / 1e6
    return None


def _choose_boot(rows: dict[str, list], last_boot: int) -> tuple[int, list[str]]:
    if last_boot == 0:
        return 0, []
    flown = [r[0] for r in rows["modes"] if r[3]]
    chosen = max(flown) if flown else last_boot
    return chosen, [f"the vehicle restarted {last_boot} time(s) during the log; using boot {chosen + 1}"]


def _read_record(path: Path) -> dict | None:
    record_path = flight_record_path(path)
    if not record_path.exists():
        return None
    try:
        record = json.loads(record_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise FlightLogError(f"{record_path}: unreadable flight record: {exc}") from None
    if not isinstance(record, dict):
        raise FlightLogError(f"{record_path}: the flight record is not a JSON object")
    window = record.get("tracking_window_s")
    if window is not None and not (isinstance(window, list) and len(window) == 2
                                   and all(isinstance(v, int | float) and math.isfinite(v) for v in window)):
        raise FlightLogError(f"{record_path}: tracking_window_s must be two finite numbers")
    return record
