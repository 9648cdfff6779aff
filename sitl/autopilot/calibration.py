"""Sensor calibration (MAV_CMD_PREFLIGHT_CALIBRATION) with PX4's ``[cal]`` STATUSTEXT protocol, which
QGroundControl's Sensors page and MAVSDK's calibration plugin follow.

A calibration runs on sim time, disarmed, over the sensors' own measurements (noise and any injected
failure included): the gyro's offsets are the mean of its rates at rest, the level horizon's board offsets
the mean of the measured roll and pitch, the accelerometer's and magnetometer's offsets and scales come
from the six sides. On a real vehicle the user turns it onto each side; here the simulator turns it, as a
user would, in PX4's order (back, front, left, right, up, down): each side's reading is the sensor's
measurement at rest rotated into that side's orientation, so the readings carry the sensor's noise. The
model's sensors have no bias, so the results are near zero offsets and unit scales, as in PX4 SITL; they
are written to the ``CAL_*`` and ``SENS_BOARD_*`` parameters and not fed back into the model.

Messages, as PX4's ``calibration_messages.h``: ``[cal] calibration started: 2 <kind>``, ``[cal] progress
<N>``, for the six-sided ones ``[cal] pending: ...``, ``[cal] <side> orientation detected`` and ``[cal]
<side> side done, rotate to a different side``, then ``[cal] calibration done: <kind>``; a cancel (the
command with every parameter 0) ends with ``[cal] calibration cancelled``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from sitl.autopilot.telemetry import magnetometer
from sitl.contract.layout import PITCH, PITCH_RATE, ROLL, ROLL_RATE, YAW_RATE

if TYPE_CHECKING:
    from sitl.autopilot.commander import Autopilot

GYRO, ACCEL, MAG, LEVEL = "gyro", "accel", "mag", "level"
SIDES = ("back", "front", "left", "right", "up", "down")
SIDE_ROTATIONS = {
    "down": np.eye(3),
    "up": np.diag([1.0, -1.0, -1.0]),
    "back": np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]),
    "front": np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]),
    "left": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
    "right": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
}
"""Body-frame rotation from resting level (``down``: z down) onto each side: an accelerometer at rest reads
gravity's reaction ``-g`` along the body's down, so on its back (tail down) it reads ``+g`` along x."""
MEASURE_S = {GYRO: 2.0, LEVEL: 2.0, ACCEL: 1.0, MAG: 1.0}
"""How long each kind (or each side) is measured [s of sim time]."""
G_M_S2 = 9.80665


class Calibration:
    """The calibration in progress (at most one) of one autopilot."""

    def __init__(self, autopilot: Autopilot) -> None:
        self.ap = autopilot
        self.kind: str | None = None
        self._sides: list[str] = []
        self._side_readings: dict[str, np.ndarray] = {}
        self._samples: list[np.ndarray] = []
        self._until_s = 0.0
        self._progress = -1

    @property
    def active(self) -> bool:
        return self.kind is not None

    def start(self, kind: str) -> str:
        """Begin ``kind``; returns why not ("" when started)."""
        if self.ap.armed:
            return "armed"
        if self.active:
            return f"{self.kind} calibration in progress"
        self.kind = kind
        self._say(f"[cal] calibration started: 2 {kind}")
        self._report(0)
        self._sides = list(SIDES) if kind in (ACCEL, MAG) else []
        self._side_readings = {}
        if self._sides:
            self._say("[cal] pending: " + " ".join(self._sides))
            self._next_side()
        else:
            self._begin_measuring()
        return ""

    def cancel(self) -> None:
        if self.active:
            self.kind = None
            self._say("[cal] calibration cancelled")

    def _say(self, text: str) -> None:
        self.ap.announce(text)

    def _report(self, percent: int) -> None:
        if percent != self._progress:
            self._progress = percent
            self._say(f"[cal] progress <{percent}>")

    def _begin_measuring(self) -> None:
        self._samples = []
        self._until_s = self.ap.t_s + MEASURE_S[self.kind]

    def _next_side(self) -> None:
        side = self._sides[0]
        self._say(f"[cal] {side} orientation detected")
        self._begin_measuring()

    def _reading(self) -> np.ndarray:
        """What the sensor being calibrated measures this tick."""
        v = self.ap.vehicle
        y = v.measurement
        if self.kind == GYRO:
            return np.array([y[ROLL_RATE], y[PITCH_RATE], y[YAW_RATE]])
        if self.kind == LEVEL:
            return np.array([y[ROLL], y[PITCH]])
        if self.kind == ACCEL:
            return np.array(v.specific_force)
        return np.array(magnetometer(y))

    def tick(self) -> None:
        """Take this tick's sample (the autopilot ticks one by one while calibrating) and move on when due."""
        if not self.active:
            return
        if self.ap.armed:
            self.kind = None
            self._say("[cal] calibration failed: armed")
            return
        self._samples.append(self._reading())
        done = 1.0 - max(0.0, self._until_s - self.ap.t_s) / MEASURE_S[self.kind]
        if self._sides:
            finished = len(SIDES) - len(self._sides)
            self._report(round(100 * (finished + done) / len(SIDES) * 0.99))
        else:
            self._report(round(100 * done * 0.99))
        if self.ap.t_s + 1e-9 < self._until_s:
            return
        mean = np.mean(self._samples, axis=0)
        if self._sides:
            side = self._sides.pop(0)
            self._side_readings[side] = SIDE_ROTATIONS[side] @ mean
            self._say(f"[cal] {side} side done, rotate to a different side")
            if self._sides:
                self._next_side()
                return
        self._finish(mean)

    def _finish(self, mean: np.ndarray) -> None:
        p, kind = self.ap.params, self.kind
        if kind == GYRO:
            p.cal_gyro_x_off, p.cal_gyro_y_off, p.cal_gyro_z_off = (float(v) for v in mean)
        elif kind == LEVEL:
            p.board_x_off_deg, p.board_y_off_deg = (float(np.degrees(v)) for v in mean)
        else:
            r = self._side_readings
            high = np.array([r["back"][0], r["left"][1], r["up"][2]])
            low = np.array([r["front"][0], r["right"][1], r["down"][2]])
            offsets = (high + low) / 2.0
            if kind == ACCEL:
                scales = 2.0 * G_M_S2 / (high - low)
                p.cal_acc_x_off, p.cal_acc_y_off, p.cal_acc_z_off = (float(v) for v in offsets)
                p.cal_acc_x_scale, p.cal_acc_y_scale, p.cal_acc_z_scale = (float(v) for v in scales)
            else:  # each axis is vertical on two sides: +/- the field's vertical part, equal for every axis
                half_span = np.abs(high - low) / 2.0
                scales = np.where(half_span > 1e-9, np.mean(half_span) / np.maximum(half_span, 1e-9), 1.0)
                p.cal_mag_x_off, p.cal_mag_y_off, p.cal_mag_z_off = (float(v) for v in offsets)
                p.cal_mag_x_scale, p.cal_mag_y_scale, p.cal_mag_z_scale = (float(v) for v in scales)
        self._report(100)
        self.kind = None
        self._say(f"[cal] calibration done: {kind}")
