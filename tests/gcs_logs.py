"""Synthetic flight logs with known answers, written as real .tlog files."""

import json
import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.logs.tlog import TlogWriter
from sitl.contract.modes import Mode
from sitl.contract.offboard import euler_to_quaternion

SYSID = 1
HOME = (47.397742, 8.545594, 488.0)
T0_US = 1_800_000_000_000_000


class SyntheticLog:
    """Writes a vehicle's stream (and the GCS's frames) at 50 Hz of vehicle time."""

    def __init__(self, path):
        self.writer = TlogWriter(path)
        self.vehicle = mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=1)
        self.gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.path = path

    def add(self, msg, t_s: float, from_gcs: bool = False) -> None:
        self.writer.write(msg.pack(self.gcs if from_gcs else self.vehicle), T0_US + int(t_s * 1e6))

    def sample(self, t_s: float, mode: Mode, armed: bool, reference, truth, estimate=None, attitude=(0.0, 0.0, 0.0),
               landed: int | None = None):
        ms = int(round(t_s * 1000))
        base = 1 | (128 if armed else 0)
        self.add(mavlink.MAVLink_heartbeat_message(2, 12, base, mode.custom_mode, 4, 3), t_s)
        self.add(mavlink.MAVLink_extended_sys_state_message(0, landed or (2 if armed else 1)), t_s)
        estimate = truth if estimate is None else estimate
        self.add(mavlink.MAVLink_local_position_ned_message(ms, *estimate, 0.0, 0.0, 0.0), t_s)
        self.add(mavlink.MAVLink_attitude_message(ms, *attitude, 0.0, 0.0, 0.0), t_s)
        self.add(mavlink.MAVLink_position_target_local_ned_message(ms, 1, 0x0800, *reference, 0, 0, 0, 0, 0, 0, 0, 0),
                 t_s)
        self.add(mavlink.MAVLink_odometry_message(
            int(round(t_s * 1e6)), 1, 1, *truth, euler_to_quaternion(*attitude), 0, 0, 0, 0, 0, 0,
            [math.nan] + [0.0] * 20, [math.nan] + [0.0] * 20, 0, mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100), t_s)
        self.add(mavlink.MAVLink_actuator_output_status_message(
            int(round(t_s * 1e6)), 0x1FF, [7.3, 0, 0, 0, 7.3, 0, 0, 0, 0] + [0.0] * 23), t_s)

    def home(self, t_s: float = 0.0) -> None:
        lat, lon, alt = HOME
        self.add(mavlink.MAVLink_home_position_message(round(lat * 1e7), round(lon * 1e7), round(alt * 1000), 0, 0, 0,
                                                       [1, 0, 0, 0], 0, 0, 0), t_s)

    def close(self) -> None:
        self.writer.close()


def circle(t: np.ndarray) -> np.ndarray:
    return np.column_stack([-1.3 * np.cos(np.pi * t), 1.3 * np.sin(np.pi * t), np.full_like(t, -2.0)])


def offset_circle_log(path, offset=(0.1, -0.2, 0.05), duration_s=8.0, estimate_offset=(0.0, 0.0, 0.0),
                      record: dict | None = None, wind=None, battery: bool = False):
    """An offboard circle flown exactly ``offset`` away from its reference, between two ground phases; with
    ``wind`` (t_s -> air velocity NED), a WIND_COV with each sample of the circle; with ``battery``, a
    BATTERY_STATUS whose 3S pack sags from 12.0 V by 0.05 V a second at 8 A, 1 mAh drawn a second."""
    log = SyntheticLog(path)
    log.home()
    t = np.arange(0.0, duration_s, 0.02)
    ref = circle(t)
    for ti in np.arange(-1.0, 0.0, 0.02):
        log.sample(ti + 1.0, Mode.HOLD, False, (0, 0, 0), (0, 0, 0))
    for ti, r in zip(t, ref, strict=True):
        truth = r + np.asarray(offset)
        log.sample(ti + 1.0, Mode.OFFBOARD, True, r, truth, truth + np.asarray(estimate_offset))
        if wind is not None:
            log.add(mavlink.MAVLink_wind_cov_message(int(round((ti + 1.0) * 1e6)), *wind(ti), 0.5, 0.1, 490.0, 0, 0),
                    ti + 1.0)
        if battery:
            cell_mv = round((12.0 - 0.05 * ti) * 1000 / 3)
            log.add(mavlink.MAVLink_battery_status_message(0, 0, 1, 32767, [cell_mv] * 3 + [65535] * 7, 800,
                                                           round(ti), -1, round(90 - ti)), ti + 1.0)
        log.add(mavlink.MAVLink_set_position_target_local_ned_message(
            int(round((ti + 1.0) * 1000)), SYSID, 1, 1, 0x0DF8, *r, 0, 0, 0, 0, 0, 0, 0, 0), ti + 1.0, from_gcs=True)
    for ti in np.arange(duration_s, duration_s + 1.0, 0.02):
        log.sample(ti + 1.0, Mode.LAND, False, (0, 0, 0), (0, 0, 0))
    log.close()
    if record is not None:
        path.with_name(path.name + ".json").write_text(json.dumps(record))
    return path
