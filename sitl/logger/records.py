"""One sample of the flight log: the vehicle's vectors of one instant, copied into a row of floats.

Recording must cost the loop next to nothing, so a sample is a copy of what the vehicle holds (the
estimate, the truth, the measurement, the reference, the inputs...) into a preallocated row
(:func:`record`, a few microseconds), and the ULog topics are derived from the rows when the log is
written, off the loop. :class:`Frame` reads a row back with the attribute names of
:class:`~sitl.autopilot.telemetry.Telemetry`, so that the topics (:mod:`sitl.logger.topics`) and the
MAVLink streams compute a quantity with the same functions (the PWM of the outputs, the quaternion of the
attitude, the global position of a local one).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sitl.autopilot.telemetry import Battery
from sitl.contract.layout import N_INPUTS, N_STATES
from sitl.contract.status_bits import SATURATED
from sitl.control.estimator import N_DISTURBANCES


def _layout(**sizes: int) -> dict[str, slice]:
    out, start = {}, 0
    for name, size in sizes.items():
        out[name] = slice(start, start + size)
        start += size
    return out


COLUMNS = _layout(t_s=1, estimate_t_s=1, estimate=N_STATES, truth=N_STATES, measurement=N_STATES, specific_force=3,
                  reference_state=N_STATES, disturbance=N_DISTURBANCES, u_applied=N_INPUTS, u_commanded=N_INPUTS,
                  saturation=1, rotor_commands=4, battery=6, unhealthy=1, custom_mode=1, armed=1, terminated=1,
                  landed_state=1)
"""Where each quantity sits in a row."""
FRAME_SIZE = max(s.stop for s in COLUMNS.values())
_C = COLUMNS
_BATTERY = _C["battery"]
_SATURATION, _UNHEALTHY, _MODE, _ARMED, _TERMINATED, _LANDED = (
    _C[name].start for name in ("saturation", "unhealthy", "custom_mode", "armed", "terminated", "landed_state"))


@dataclass(frozen=True)
class Constants:
    """What stays the same over a log (taken when it starts): the scales the topics need besides the rows."""

    dt_s: float
    estimate_std: tuple[float, ...]
    filter_running: bool
    rotor_speed_max: float
    tilt_max_rad: float
    cells: int
    capacity_mah: float
    battery_flown: bool

    @classmethod
    def of(cls, autopilot) -> Constants:
        v = autopilot.vehicle
        return cls(v.dt_s, tuple(v.estimate_std.tolist()), v.filter_running, v.config.actuators.rotor_speed_max,
                   v.config.actuators.tilt_max_rad, v.config.battery.cells, v.config.battery.capacity_mah,
                   v.config.battery_flown.enabled)


def record(row: np.ndarray, autopilot) -> None:
    """Copy the instant of ``autopilot`` into ``row`` (:data:`FRAME_SIZE` floats)."""
    ap, v = autopilot, autopilot.vehicle
    row[0] = ap.t_s
    row[_C["estimate_t_s"]] = v.estimate_t_s
    row[_C["estimate"]] = v.estimate
    row[_C["truth"]] = v.x
    row[_C["measurement"]] = v.measurement
    row[_C["specific_force"]] = v.specific_force
    row[_C["reference_state"]] = v.reference
    row[_C["disturbance"]] = v.disturbance_estimate
    row[_C["u_applied"]] = v.u_applied
    row[_C["u_commanded"]] = v.u_commanded
    row[_C["rotor_commands"]] = v.rotor_commands
    row[_BATTERY] = (v.battery_voltage_v, v.battery_current_a, v.battery_remaining, v.battery_used_mah,
                     v.battery_energy_j, ap.failsafes.battery_level)
    row[_SATURATION] = int(v.status) & SATURATED
    row[_UNHEALTHY] = v.unhealthy_units
    row[_MODE] = ap.mode.custom_mode
    row[_ARMED] = ap.armed
    row[_TERMINATED] = ap.terminated
    row[_LANDED] = int(ap.landed_state)


class Frame:
    """A recorded row, read as a :class:`~sitl.autopilot.telemetry.Telemetry` is (the attributes the log's
    topics use)."""

    def __init__(self, row: np.ndarray, constants: Constants) -> None:
        self._row, self._k = row, constants
        self.t_s = float(row[0])
        self.dt_s = constants.dt_s

    def _get(self, name: str) -> list[float]:
        return self._row[_C[name]].tolist()

    def _int(self, name: str) -> int:
        return int(self._row[_C[name].start])

    @property
    def t_us(self) -> int:
        return round(self.t_s * 1e6)  # as Telemetry.t_us: a log's and a stream's stamp of one instant agree

    @property
    def estimate_t_us(self) -> int:
        return round(self._row[_C["estimate_t_s"].start] * 1e6)  # as Telemetry.estimate_t_us

    estimate = property(lambda self: self._get("estimate"))
    truth = property(lambda self: self._get("truth"))
    measurement = property(lambda self: self._get("measurement"))
    specific_force = property(lambda self: tuple(self._get("specific_force")))
    reference_state = property(lambda self: self._get("reference_state"))
    disturbance_estimate = property(lambda self: self._get("disturbance"))
    unhealthy_units = property(lambda self: self._int("unhealthy"))
    custom_mode = property(lambda self: self._int("custom_mode"))
    armed = property(lambda self: bool(self._int("armed")))
    terminated = property(lambda self: bool(self._int("terminated")))
    landed_state = property(lambda self: self._int("landed_state"))

    @property
    def estimator(self) -> tuple[None, tuple[float, ...], bool]:
        """(test ratios: not logged, expected error std, filter running)."""
        return None, self._k.estimate_std, self._k.filter_running

    @property
    def actuators(self) -> tuple[list[float], list[float], int]:
        return self._get("u_applied"), self._get("u_commanded"), self._int("saturation")

    @property
    def rotor_commands(self) -> tuple[list[float], float, float]:
        return self._get("rotor_commands"), self._k.rotor_speed_max, self._k.tilt_max_rad

    @property
    def battery(self) -> Battery:
        voltage, current, remaining, used, energy, level = self._get("battery")
        k = self._k
        return Battery(voltage, current, remaining, used, energy, k.cells, k.capacity_mah, k.battery_flown, int(level))
