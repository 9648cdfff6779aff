"""The vehicle's parameters: PX4 names clients use, and our own (``BIC_*``), with types and ranges.

A :class:`ParameterTable` is the one list the MAVLink parameter protocol serves, in a stable order.
Setting a value validates it first and never clamps or rounds: out of range, not finite or of the wrong
type is refused and the old value stays. Controller parameters re-design the gains live
(python-control); a design that is not stabilising is refused.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from sitl.autopilot.commander import Autopilot


class ParameterError(ValueError):
    """A parameter write was refused; ``code`` is the MAVLink PARAM_ERROR code."""

    DOES_NOT_EXIST, VALUE_OUT_OF_RANGE, TYPE_MISMATCH = 1, 2, 7

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class Parameter:
    """One parameter: name (at most 16 characters), type, range, how to read and write it."""

    name: str
    is_integer: bool
    minimum: float
    maximum: float
    get: Callable[[], float]
    apply: Callable[[float], None]
    description: str

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= 16:
            raise ValueError(f"parameter name {self.name!r} must be 1..16 characters")


class ParameterTable:
    """All parameters of one vehicle, bound to its autopilot."""

    def __init__(self, autopilot: Autopilot, sysid: int) -> None:
        self.autopilot = autopilot
        self._sysid = sysid
        self.entries = self._build()
        self.index = {p.name: i for i, p in enumerate(self.entries)}

    def __len__(self) -> int:
        return len(self.entries)

    def value(self, name: str) -> float:
        return self.entries[self.index[name]].get()

    def set(self, name: str, value: float, is_integer: bool | None = None) -> float:
        """Write ``value``; returns the value now held. Raises :class:`ParameterError` when refused."""
        if name not in self.index:
            raise ParameterError(ParameterError.DOES_NOT_EXIST, f"no parameter {name}")
        param = self.entries[self.index[name]]
        if is_integer is not None and is_integer != param.is_integer:
            raise ParameterError(ParameterError.TYPE_MISMATCH, f"{name} is {'INT32' if param.is_integer else 'REAL32'}")
        if not math.isfinite(value) or not param.minimum <= value <= param.maximum:
            raise ParameterError(ParameterError.VALUE_OUT_OF_RANGE,
                                 f"{name} must be in [{param.minimum:g}, {param.maximum:g}]")
        if param.is_integer and value != int(value):
            raise ParameterError(ParameterError.TYPE_MISMATCH, f"{name} is an integer")
        param.apply(value)
        return param.get()

    # ------------------------------------------------------------------ the list
    def _build(self) -> list[Parameter]:
        ap = self.autopilot
        p = ap.params

        def field(name: str, attr: str, lo: float, hi: float, text: str) -> Parameter:
            return Parameter(name, False, lo, hi, lambda: getattr(p, attr),
                             lambda v: setattr(p, attr, float(v)), text)

        def degrees(name: str, attr: str, lo: float, hi: float, text: str) -> Parameter:
            """A PX4 angle parameter, in degrees on the wire, radians inside."""
            return Parameter(name, False, lo, hi, lambda: math.degrees(getattr(p, attr)),
                             lambda v: setattr(p, attr, math.radians(float(v))), text)

        def integer(name: str, attr: str, lo: int, hi: int, text: str) -> Parameter:
            return Parameter(name, True, lo, hi, lambda: float(getattr(p, attr)),
                             lambda v: setattr(p, attr, int(v)), text)

        flight = [
            ("BIC_TOL_POS", "position_m", 0.005, 10.0, "flight LQR: position tolerance [m] (Bryson)"),
            ("BIC_TOL_VEL", "velocity_m_s", 0.01, 20.0, "flight LQR: velocity tolerance [m/s]"),
            ("BIC_TOL_ANG", "angle_rad", 0.005, 3.0, "flight LQR: angle tolerance [rad]"),
            ("BIC_TOL_RATE", "rate_rad_s", 0.01, 50.0, "flight LQR: rate tolerance [rad/s]"),
            ("BIC_TOL_THRUST", "thrust_n", 0.01, 50.0, "flight LQR: u1 scale [N]"),
        ]
        timing = ap.vehicle.config.timing
        # Read-only (their range is their value): the rates are set in the vehicle file, because the
        # clock, the discrete gains and every timer are built on them.
        rates = [("BIC_PHYS_HZ", timing.physics_hz, "physics (RK4) rate [Hz], read-only"),
                 ("BIC_CTRL_HZ", timing.control_hz, "control rate [Hz], read-only")]
        hover = self._hover_thrust()
        cells = ap.vehicle.config.battery.cells
        # The simulated air (sitl.model.wind), ArduPilot's SIM_WIND_* where they mean the same.
        wind = [
            ("SIM_WIND_SPD", "speed_m_s", 0.0, 50.0, "steady wind speed [m/s]"),
            ("SIM_WIND_DIR", "from_deg", 0.0, 360.0, "direction the steady wind blows from [deg, clockwise from N]"),
            ("SIM_WIND_DIR_Z", "elevation_deg", -90.0, 90.0, "steady wind's angle above horizontal [deg], + upward"),
            ("SIM_WIND_TURB", "turbulence_w20_m_s", 0.0, 50.0,
             "Dryden turbulence: MIL-F-8785C W20 [m/s] (light 7.7, moderate 15.4, severe 23.1), 0 off"),
            ("SIM_GUST_SPD", "gust_m_s", 0.0, 50.0, "1-cosine gust amplitude [m/s], 0 none"),
            ("SIM_GUST_DIR", "gust_from_deg", 0.0, 360.0, "direction the gust blows from [deg]"),
            ("SIM_GUST_START", "gust_start_s", 0.0, 1e7, "sim time the gust starts [s since boot]"),
            ("SIM_GUST_RISE", "gust_rise_s", 0.01, 600.0, "gust rise (and fall) time [s]"),
            ("SIM_GUST_HOLD", "gust_hold_s", 0.0, 1e7, "gust hold time between rise and fall [s]"),
        ]
        noise = [
            ("BIC_NOISE_POS", "position_std_m", 0.0, 10.0, "sensor noise: position std [m]"),
            ("BIC_NOISE_VEL", "velocity_std_m_s", 0.0, 10.0, "sensor noise: velocity std [m/s]"),
            ("BIC_NOISE_ANG", "angle_std_rad", 0.0, 1.0, "sensor noise: angle std [rad]"),
            ("BIC_NOISE_RATE", "rate_std_rad_s", 0.0, 10.0, "sensor noise: rate std [rad/s]"),
        ]
        return [
            field("MIS_TAKEOFF_ALT", "takeoff_altitude_m", 0.5, p.max_altitude_m, "takeoff altitude above home [m]"),
            field("MPC_XY_CRUISE", "cruise_speed_m_s", 0.1, 10.0, "horizontal cruise speed [m/s]"),
            field("MPC_Z_VEL_MAX_UP", "climb_speed_m_s", 0.1, 5.0, "climb speed [m/s]"),
            field("MPC_LAND_SPEED", "land_speed_m_s", 0.1, 3.0, "landing descent speed [m/s]"),
            field("MPC_ACC_HOR", "accel_m_s2", 0.1, 10.0, "path acceleration limit [m/s^2]"),
            field("RTL_RETURN_ALT", "rtl_return_altitude_m", 1.0, p.max_altitude_m, "RTL altitude above home [m]"),
            field("NAV_ACC_RAD", "acceptance_radius_m", 0.05, 50.0, "default waypoint acceptance radius [m]"),
            field("COM_DISARM_LAND", "disarm_land_s", 0.0, 60.0, "auto-disarm delay after landing [s]"),
            field("COM_DISARM_PRFLT", "disarm_preflight_s", 0.0, 600.0, "auto-disarm without takeoff [s]"),
            field("COM_OF_LOSS_T", "offboard_loss_s", 0.1, 60.0, "offboard setpoint-loss timeout [s]"),
            integer("NAV_DLL_ACT", "gcs_loss_action", 0, 3, "GCS link loss: 0 off, 1 hold then land, 2 RTL, 3 land"),
            integer("COM_DL_LOSS_T", "gcs_loss_s", 1, 300, "GCS link-loss timeout [s]"),
            field("BIC_DLL_LAND_T", "gcs_loss_land_s", 0.0, 600.0, "GCS link loss: hold this long, then land [s]"),
            integer("GF_ACTION", "fence_action", 0, 5, "geofence breach: 0 none, 1 warn, 2 hold, 3 RTL, 4/5 land"),
            field("GF_MAX_HOR_DIST", "fence_max_radius_m", 0.0, 10_000.0, "geofence radius from home [m], 0 off"),
            field("GF_MAX_VER_DIST", "fence_max_altitude_m", 0.0, 10_000.0, "geofence ceiling above home [m], 0 off"),
            Parameter("MAV_SYS_ID", True, 1, 255, lambda: float(self._sysid), self._set_sysid,
                      "system id (takes effect at the next start)"),
            Parameter("BIC_PAYLOAD", True, 0, 1, lambda: float(ap.vehicle.payload.attached),
                      lambda v: ap.vehicle.set_payload(replace(ap.vehicle.payload, attached=bool(v))),
                      "payload attached (1) or dropped (0), mid-flight"),
            Parameter("BIC_PAYLOAD_KG", False, 0.0, 2.0, lambda: ap.vehicle.payload.mass_kg,
                      lambda v: ap.vehicle.set_payload(replace(ap.vehicle.payload, mass_kg=float(v))),
                      "payload mass [kg] (the paper's: 0.2)"),
            Parameter("BIC_LQG", True, 0, 1, lambda: float(ap.vehicle.config.controller.estimator == "kalman"),
                      lambda v: self._redesign(estimator="kalman" if v else "none"),
                      "1: LQG (Kalman filter in the loop), 0: LQR on the measured state"),
            *[Parameter(name, False, lo, hi, self._flight_getter(attr), self._flight_setter(attr), text)
              for name, attr, lo, hi, text in flight],
            Parameter("BIC_KF_ACC", False, 0.01, 100.0, self._flight_getter("model_accel_std_m_s2"),
                      self._flight_setter("model_accel_std_m_s2"), "flight Kalman: model acceleration noise"),
            Parameter("BIC_KF_DIST", False, 0.0, 100.0, self._flight_getter("model_disturbance_rate_std_m_s3"),
                      self._flight_setter("model_disturbance_rate_std_m_s3"),
                      "flight Kalman: how fast the force disturbances may change [m/s^3]"),
            Parameter("BIC_KF_TDIST", False, 0.0, 1e4, self._flight_getter("model_angular_disturbance_rate_std_rad_s3"),
                      self._flight_setter("model_angular_disturbance_rate_std_rad_s3"),
                      "flight Kalman: how fast the torque disturbances may change [rad/s^3]"),
            Parameter("BIC_KF_CANCEL", True, 0, 1, lambda: float(self._controller().flight.cancel_disturbances),
                      lambda v: self._redesign(flight=replace(self._controller().flight, cancel_disturbances=bool(v))),
                      "LQG: 1 cancels the estimated lateral forces and torques (x, y need no integrators)"),
            Parameter("BIC_PAPER_MODE", True, 0, 1, lambda: float(self._controller().mode == "paper"),
                      lambda v: self._redesign(mode="paper" if v else "flight"),
                      "1: the paper's controller (as printed: no hover thrust), 0: flight mode"),
            Parameter("BIC_PAPER_Q", True, 1, 5, lambda: float(self._controller().paper.q_variant),
                      self._paper_setter("q_variant", int), "paper: Q variant 1..5"),
            Parameter("BIC_PAPER_R", False, 1e-6, 1e3, lambda: self._controller().paper.r_weight,
                      self._paper_setter("r_weight", float), "paper: R = r I"),
            Parameter("BIC_PAPER_W", False, 1e-6, 1e3, lambda: self._controller().paper.observer_w,
                      self._paper_setter("observer_w", float), "paper: lqe process noise w"),
            Parameter("BIC_PAPER_V", False, 1e-6, 1e3, lambda: self._controller().paper.observer_v,
                      self._paper_setter("observer_v", float), "paper: lqe measurement noise v"),
            *[Parameter(name, False, lo, hi, self._noise_getter(attr), self._noise_setter(attr), text)
              for name, attr, lo, hi, text in noise],
            Parameter("BIC_PAYLOAD_SIZE", False, 0.0, 1.0, lambda: ap.vehicle.payload.length_m,
                      self._set_payload_size, "payload cube edge [m] (the paper's: 0.08)"),
            *[Parameter(name, False, rate, rate, lambda r=rate: r, lambda v: None, text)
              for name, rate, text in rates],
            field("MPC_Z_VEL_MAX_DN", "descent_speed_m_s", 0.1, 5.0, "manual descent speed [m/s]"),
            field("MPC_VEL_MANUAL", "manual_speed_m_s", 0.5, 10.0, "Position mode: full-stick speed [m/s]"),
            degrees("MPC_MAN_TILT_MAX", "manual_tilt_max_rad", 1.0, 45.0, "Altitude mode: full-stick tilt [deg]"),
            degrees("MPC_MAN_Y_MAX", "manual_yaw_rate_rad_s", 5.0, 400.0, "manual: full-stick yaw rate [deg/s]"),
            field("MPC_HOLD_DZ", "stick_dead_zone", 0.0, 0.5, "stick dead zone about centre (fraction)"),
            degrees("MPC_TILTMAX_AIR", "tilt_max_rad", 5.0, 60.0, "offboard attitude setpoints: tilt limit [deg]"),
            field("MPC_XY_VEL_MAX", "max_speed_m_s", 0.5, 20.0, "DO_REPOSITION/DO_ORBIT: highest speed [m/s]"),
            field("COM_RC_LOSS_T", "rc_loss_s", 0.1, 35.0, "manual control (sticks) loss timeout [s]"),
            integer("NAV_RCL_ACT", "rc_loss_action", 0, 3, "manual control loss: 0 off, 1 hold, 2 RTL, 3 land"),
            Parameter("MPC_THR_HOVER", False, hover, hover, self._hover_thrust, lambda v: None,
                      "hover thrust, 0..1 of the rotors' maximum, read-only (offboard attitude thrust scale)"),
            *[Parameter(name, False, lo, hi, self._world_getter("wind", attr), self._world_setter("wind", attr), text)
              for name, attr, lo, hi, text in wind],
            field("BAT_LOW_THR", "battery_low", 0.0, 0.5, "battery remaining that warns (0..1)"),
            field("BAT_CRIT_THR", "battery_critical", 0.0, 0.5, "battery remaining that acts, COM_LOW_BAT_ACT (0..1)"),
            field("BAT_EMERGEN_THR", "battery_emergency", 0.0, 0.5, "battery remaining that lands (0..1)"),
            integer("SYS_FAILURE_EN", "failure_injection", 0, 1, "1: MAV_CMD_INJECT_FAILURE is taken (PX4 SITL's)"),
            integer("COM_LOW_BAT_ACT", "low_battery_action", 0, 3,
                    "battery failsafe: 0 warn, 2 land at critical, 3 RTL at critical and land at emergency"),
            Parameter("SIM_BAT_ENABLE", True, 0, 1, self._world_getter("battery", "enabled"),
                      self._world_setter("battery", "enabled", bool), "simulated battery drains (1) or is endless (0)"),
            Parameter("SIM_BAT_MIN_PCT", False, 0.0, 100.0, self._world_getter("battery", "min_charge", 100.0),
                      self._world_setter("battery", "min_charge", scale=100.0),
                      "the simulated battery never drains below this [%]"),
            Parameter("BAT1_CAPACITY", False, 10.0, 1e5, self._world_getter("battery", "capacity_mah"),
                      self._world_setter("battery", "capacity_mah"), "simulated battery capacity [mAh]"),
            Parameter("BAT1_R_INTERNAL", False, 0.0, 1.0, self._world_getter("battery", "internal_resistance_ohm"),
                      self._world_setter("battery", "internal_resistance_ohm"),
                      "simulated pack's internal resistance [ohm]"),
            Parameter("BAT1_N_CELLS", True, cells, cells, self._world_getter("battery", "cells"), lambda v: None,
                      "cells in series, read-only (the vehicle file's)"),
        ]

    def _hover_thrust(self) -> float:
        """The collective thrust (a fraction of the rotors' maximum) that holds the vehicle's weight now."""
        v = self.autopilot.vehicle
        return v.mass_kg * v.config.vehicle.gravity_m_s2 / v.thrust_max_n

    def _set_sysid(self, value: float) -> None:
        self._sysid = int(value)

    def _flight_getter(self, attr: str) -> Callable[[], float]:
        return lambda: getattr(self.autopilot.vehicle.config.controller.flight, attr)

    def _flight_setter(self, attr: str) -> Callable[[float], None]:
        def apply(value: float) -> None:
            flight = replace(self.autopilot.vehicle.config.controller.flight, **{attr: float(value)})
            self._redesign(flight=flight)
        return apply

    def _controller(self):
        return self.autopilot.vehicle.config.controller

    def _paper_setter(self, attr: str, kind: type) -> Callable[[float], None]:
        def apply(value: float) -> None:
            self._redesign(paper=replace(self._controller().paper, **{attr: kind(value)}))
        return apply

    def _noise_getter(self, attr: str) -> Callable[[], float]:
        return lambda: getattr(self.autopilot.vehicle.config.noise, attr)

    def _noise_setter(self, attr: str) -> Callable[[float], None]:
        def apply(value: float) -> None:
            vehicle = self.autopilot.vehicle
            self._apply(replace(vehicle.config, noise=replace(vehicle.config.noise, **{attr: float(value)})))
        return apply

    def _world_getter(self, section: str, attr: str, scale: float = 1.0) -> Callable[[], float]:
        """A getter of ``[wind]`` or ``[battery]``'s ``attr``, times ``scale`` (the parameter's unit)."""
        return lambda: scale * float(getattr(getattr(self.autopilot.vehicle.config, section), attr))

    def _world_setter(self, section: str, attr: str, kind: type = float,
                      scale: float = 1.0) -> Callable[[float], None]:
        """The setter of :meth:`_world_getter`'s value (divided by ``scale``), through :meth:`Vehicle.set_world`."""
        def apply(value: float) -> None:
            vehicle = self.autopilot.vehicle
            changed = replace(getattr(vehicle.config, section), **{attr: kind(value / scale)})
            vehicle.set_world(**{section: changed})
        return apply

    def _set_payload_size(self, value: float) -> None:
        vehicle = self.autopilot.vehicle
        edge = float(value)
        vehicle.set_payload(replace(vehicle.payload, length_m=edge, width_m=edge, height_m=edge))

    def _redesign(self, **controller_changes) -> None:
        vehicle = self.autopilot.vehicle
        self._apply(replace(vehicle.config, controller=replace(vehicle.config.controller, **controller_changes)))

    def _apply(self, config) -> None:
        if not self.autopilot.vehicle.set_controller(config):
            raise ParameterError(ParameterError.VALUE_OUT_OF_RANGE, "new controller design is not stabilising")
