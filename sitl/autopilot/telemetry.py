"""What the vehicle reports of itself at one instant: the snapshot its MAVLink streams are built from.

The link's stream builders (:mod:`sitl.link.streams`) are functions of a :class:`Telemetry` and the
geodetic home, so that a message can be built and checked without a socket, and so that the link reads
nothing of the plant's or the autopilot's internals: what a stream may say is what is here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property

from sitl.autopilot.arming_checks import prearm_failure
from sitl.autopilot.sticks import RC, SOURCES
from sitl.contract.layout import PITCH, ROLL, YAW, Z
from sitl.contract.status_bits import SATURATED
from sitl.model.wind import dryden_scales


class Telemetry:
    """One instant of the vehicle, in plain Python numbers; read-only (a new one is taken for every
    instant that is reported, :func:`snapshot`).

    Vectors are lists in :mod:`sitl.contract.layout` order: ``estimate`` the estimator's belief (what the
    vehicle says of itself), ``truth`` the simulated state (the ground-truth messages), ``measurement``
    what the sensors gave the estimator this tick. What only some messages need (the reference, the
    drag, the turbulence's scales, the pre-arm check) is computed on first read, from the same instant:
    a snapshot lives for one report, during which nothing ticks.
    """

    def __init__(self, autopilot) -> None:
        ap, v = autopilot, autopilot.vehicle
        self._autopilot = ap
        self.t_s: float = ap.t_s
        self.custom_mode: int = ap.mode.custom_mode
        self.armed: bool = ap.armed
        self.terminated: bool = ap.terminated
        self.landed_state: int = int(ap.landed_state)
        self.estimate: list[float] = v.estimate.tolist()
        self.estimate_t_s: float = v.estimate_t_s
        """The sim time ``estimate`` is for (a control period before ``t_s`` in flight, see
        :attr:`sitl.sim.vehicle.Vehicle.estimate_t_s`); ``truth`` is for ``t_s``."""
        self.truth: list[float] = v.x.tolist()
        self.home_ned: list[float] = ap.home_ned.tolist()
        self._derived: dict = {}

    def derived(self, key: str, compute):
        """What several messages derive from this instant (the IMU and barometer readings, say): ``compute()``
        runs at the first read of ``key`` and its value is kept for the snapshot's life."""
        if key not in self._derived:
            self._derived[key] = compute()
        return self._derived[key]

    @property
    def boot_ms(self) -> int:
        """Time since boot [ms], as a uint32 field carries it (rounded: sim time is a whole number of ticks, and
        truncating ``ticks * dt`` put some stamps a millisecond early)."""
        return round(self.t_s * 1000) & 0xFFFFFFFF

    @property
    def estimate_boot_ms(self) -> int:
        """:attr:`estimate_t_s` as :attr:`boot_ms` stamps it: what the estimate's messages carry, so that a client
        comparing them with the ground truth (ODOMETRY, at :attr:`t_us`) pairs states of the same instant."""
        return round(self.estimate_t_s * 1000) & 0xFFFFFFFF

    @property
    def estimate_t_us(self) -> int:
        """:attr:`estimate_t_s` [µs since boot] (rounded, as :attr:`t_us`): the flight log's ``timestamp_sample``
        of the estimate's topics."""
        return round(self.estimate_t_s * 1e6)

    @property
    def t_us(self) -> int:
        """Time since boot [µs] (rounded, as :attr:`boot_ms`)."""
        return round(self.t_s * 1e6)

    @cached_property
    def reference(self) -> list[float]:
        """The flat reference (layout R_*) the loop flies now."""
        return self._autopilot.reference().tolist()

    @cached_property
    def measurement(self) -> list[float]:
        return self._autopilot.vehicle.measurement.tolist()

    @cached_property
    def actuators(self) -> tuple[list[float], list[float], int]:
        """(applied, commanded) actuator values [N, rad] and the status's saturation bits
        (:data:`sitl.contract.status_bits.SATURATED`)."""
        v = self._autopilot.vehicle
        return v.u_applied.tolist(), v.u_commanded.tolist(), int(v.status) & SATURATED

    @cached_property
    def thrust_max_n(self) -> float:
        return self._autopilot.vehicle.thrust_max_n

    @cached_property
    def specific_force(self) -> tuple[float, float, float]:
        """What the accelerometer measured [m/s^2, body frame] (:attr:`sitl.sim.vehicle.Vehicle.specific_force`:
        thrust, drag and the ground's reaction, at the attitude the sensor delivers, with its noise)."""
        return tuple(self._autopilot.vehicle.specific_force.tolist())

    @cached_property
    def air(self) -> tuple[list[float], float, float]:
        """The air's velocity the last tick flew through, NED [m/s], and the Dryden turbulence's
        horizontal and vertical standard deviations at the vehicle's altitude [m/s]."""
        v = self._autopilot.vehicle
        _, _, sigma_uv, sigma_w = dryden_scales(-float(v.x[Z]), v.config.wind.turbulence_w20_m_s)
        return v.air_velocity_ned.tolist(), sigma_uv, sigma_w

    @cached_property
    def battery(self) -> Battery:
        ap, v = self._autopilot, self._autopilot.vehicle
        return Battery(v.battery_voltage_v, v.battery_current_a, v.battery_remaining, v.battery_used_mah,
                       v.battery_energy_j, v.config.battery.cells, v.config.battery.capacity_mah,
                       v.config.battery_flown.enabled, ap.failsafes.battery_level)

    @cached_property
    def reference_state(self) -> list[float]:
        """The 12-state reference the loop flew at the last tick (attitude and rates from the flat map)."""
        return self._autopilot.vehicle.reference.tolist()

    @cached_property
    def setpoint_position(self) -> list[float]:
        """Where the mode is flying to, NED [m] (:meth:`Autopilot.setpoint_position`)."""
        return self._autopilot.setpoint_position().tolist()

    @cached_property
    def orbit(self):
        """(centre NED, signed radius [m]) of the orbit being flown, or None."""
        return self._autopilot.orbit_status()

    @cached_property
    def rotor_commands(self) -> list[float]:
        """``[omega_right, omega_left, tilt_right, tilt_left]`` [rad/s, rad] and the limits they are scaled by:
        ``(commands, rotor_speed_max, tilt_max_rad)``."""
        v = self._autopilot.vehicle
        limits = v.config.actuators
        return v.rotor_commands.tolist(), limits.rotor_speed_max, limits.tilt_max_rad

    @cached_property
    def flight(self):
        """The current or last flight (:class:`~sitl.autopilot.land_detector.FlightRecord`)."""
        return replace(self._autopilot.land_detector.flight)

    @cached_property
    def rc(self) -> tuple[list[int], bool]:
        """The RC transmitter's channel pulses [µs] (0: never set) and whether its input is live."""
        sticks = self._autopilot.sticks
        return list(sticks.rc_pulses), sticks.rc_live(self.t_s)

    @cached_property
    def rc_receiver(self) -> tuple[bool, bool]:
        """(present, receiving) of the RC receiver SYS_STATUS reports: present when ``COM_RC_IN_MODE``
        takes RC input (0, 2, 3), receiving while that input is live."""
        present = RC in SOURCES.get(self._autopilot.params.rc_in_mode, ())
        return present, present and self.rc[1]

    @cached_property
    def unhealthy_units(self) -> int:
        """Bit k set: unit k (:mod:`sitl.model.failures` U_*) judged unhealthy."""
        return self._autopilot.vehicle.unhealthy_units

    @cached_property
    def estimator(self) -> tuple[list[float], list[float], bool]:
        """(test ratios, expected error std, filter running) of the navigation solution: each channel's
        innovation test ratio this tick and the estimate's expected standard deviation, both in state order
        (:attr:`sitl.sim.vehicle.Vehicle.test_ratios`, :attr:`~sitl.sim.vehicle.Vehicle.estimate_std`)."""
        v = self._autopilot.vehicle
        return v.test_ratios.tolist(), v.estimate_std.tolist(), v.filter_running

    @property
    def dt_s(self) -> float:
        """The control period [s] (the IMU's integration interval)."""
        return self._autopilot.vehicle.dt_s

    @cached_property
    def disturbance_estimate(self) -> list[float]:
        """The flight filter's disturbances (:data:`sitl.control.estimator.N_DISTURBANCES`: accelerations along
        x, y, z [m/s^2], angular accelerations about roll, pitch, yaw [rad/s^2]); zeros without the filter."""
        return self._autopilot.vehicle.disturbance_estimate.tolist()

    @cached_property
    def vibration(self) -> tuple[list[float], list[int]]:
        """The IMU's vibration metrics (coning, gyro, accelerometer) and clipping counts per axis
        (:attr:`sitl.sim.vehicle.Vehicle.vibration`)."""
        metrics, clipping = self._autopilot.vehicle.vibration
        return metrics.tolist(), [int(c) for c in clipping]

    @cached_property
    def prearm_failure(self) -> bool:
        return bool(prearm_failure(self._autopilot))


@dataclass(frozen=True)
class Battery:
    voltage_v: float
    current_a: float
    remaining: float
    """0..1 (1 for an endless battery)."""
    used_mah: float
    energy_j: float
    cells: int
    capacity_mah: float
    flown: bool
    """False: the endless battery (nothing drains)."""
    level: int
    """The battery failsafe's level, 0 (ok) to 3 (emergency)."""


MAGNETIC_FIELD_NED_GAUSS = (0.21, 0.0, 0.43)
"""Earth's field [gauss] the magnetometer measures (about that of PX4 SITL's default home)."""


def magnetometer(y) -> tuple[float, float, float]:
    """What the magnetometer reads [gauss, body frame] for the measurement ``y``: Earth's field at the measured
    attitude (the IMU messages and the calibration read the same)."""
    return ned_to_body(MAGNETIC_FIELD_NED_GAUSS, float(y[ROLL]), float(y[PITCH]), float(y[YAW]))


def pwm_outputs(t) -> tuple[int, int, int, int]:
    """The four actuators of ``t`` (a :class:`Telemetry`, or a flight log's row read as one) as PWM [µs], PX4's
    output order for this airframe: 1 right and 2 left rotor (1000 stopped .. 2000 at the rotor speed limit,
    linear in speed), 3 right and 4 left tilt servo (1500 level, 1000 .. 2000 at -/+ the tilt limit)."""
    (omega_r, omega_l, tilt_r, tilt_l), speed_max, tilt_max = t.rotor_commands

    def esc(omega):
        return round(1000 + 1000 * min(max(omega / speed_max, 0.0), 1.0))

    def servo(tilt):
        return round(1500 + 500 * min(max(tilt / tilt_max, -1.0), 1.0))
    return esc(omega_r), esc(omega_l), servo(tilt_r), servo(tilt_l)


def snapshot(autopilot) -> Telemetry:
    """The :class:`Telemetry` of ``autopilot`` (a :class:`~sitl.autopilot.commander.Autopilot`) now."""
    return Telemetry(autopilot)


def ned_to_body(vector, roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """A NED vector in the body frame of a ZYX attitude."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw),
                              math.sin(yaw))
    n, e, d = vector
    x = cp * cy * n + cp * sy * e - sp * d
    y = (sr * sp * cy - cr * sy) * n + (sr * sp * sy + cr * cy) * e + sr * cp * d
    z = (cr * sp * cy + sr * sy) * n + (cr * sp * sy - sr * cy) * e + cr * cp * d
    return x, y, z
