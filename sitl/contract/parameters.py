"""Every parameter the vehicle serves, declared once: name, type, default, range, unit, meaning, where it lives.

The MAVLink parameter protocol serves :data:`PARAMETERS` in this order (:mod:`sitl.autopilot.parameter_table`
binds each to the autopilot or the vehicle); the autopilot's own parameters take their defaults from here
(:class:`sitl.autopilot.commander.AutopilotParams`), limits used elsewhere are read from here
(:func:`maximum`), and the parameter reference, docs/reference/parameters.md, is generated from here
(:func:`markdown_table`, checked by ``tests/test_parameters.py``). Names are PX4's where PX4 has the
parameter (ArduPilot's ``SIM_*`` for the simulated world), ``BIC_*`` for ours; at most 16 characters.

Where a parameter lives (``binding``):

- ``autopilot.<field>``: the mode logic's :class:`~sitl.autopilot.commander.AutopilotParams`; the
  default is stated here;
- ``wind.<key>``, ``battery.<key>``, ``noise.<key>``, ``payload.<key>``, ``flight.<key>`` (the flight
  controller), ``paper.<key>`` (the paper's controller), ``timing.<key>``: the vehicle file's key of that
  section (``[controller.flight]`` and ``[controller.paper]`` for the last two); the default is the
  vehicle file's (``sitl/model/defaults/vehicle.toml``), stated there once;
- ``fixed``: a read-only fact about the simulated vehicle that a ground station's setup pages read (the
  airframe, the sensors' device ids, the battery's source), its value the declared default;
- a bare word: a rule of its own in the parameter table (``sysid``, ``estimator``, ``paper_mode``,
  ``payload_size``, ``hover_thrust``, ``cell_full_v``, ``cell_empty_v``).

Values travel in the parameter's ``unit``; ``convert`` names the conversion to what the binding holds:
``"degrees"`` (radians inside), ``"percent"`` (a fraction inside), or none. A read-only parameter has no range
of its own: its range is its value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

MAX_ALTITUDE_M = 120.0
"""Highest altitude above home a takeoff, an RTL or a reposition may ask for [m]."""


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter as a client sees it, and where the vehicle keeps it."""

    name: str
    binding: str
    minimum: float
    maximum: float
    unit: str
    description: str
    default: float | None = None
    """In ``unit``; None for a vehicle-file key (the file's) and for a rule of its own."""
    integer: bool = False
    """INT32 on the wire (byte-wise, as PX4 sends them); REAL32 otherwise."""
    convert: str = ""
    """"degrees" or "percent": the wire's unit of a value held in radians or as a fraction; "" none."""
    read_only: bool = False

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= 16:
            raise ValueError(f"parameter name {self.name!r} must be 1..16 characters")
        if self.convert not in ("", "degrees", "percent"):
            raise ValueError(f"{self.name}: unknown conversion {self.convert!r}")

    def to_wire(self, held: float) -> float:
        """The value a client sees for ``held``, what the binding holds."""
        if self.convert == "degrees":
            return math.degrees(held)
        return 100.0 * held if self.convert == "percent" else held

    def from_wire(self, value: float) -> float:
        """What the binding holds for the client's ``value`` (the inverse of :meth:`to_wire`)."""
        if self.convert == "degrees":
            return math.radians(value)
        return value / 100.0 if self.convert == "percent" else value


def _p(name, binding, lo, hi, unit, text, default=None, **kw) -> ParameterSpec:
    return ParameterSpec(name, binding, lo, hi, unit, text, default, **kw)


def _i(name, binding, lo, hi, text, default=None, **kw) -> ParameterSpec:
    return ParameterSpec(name, binding, lo, hi, "", text, default, integer=True, **kw)


def _ro(name, binding, unit, text, integer=False) -> ParameterSpec:
    return ParameterSpec(name, binding, math.nan, math.nan, unit, text, integer=integer, read_only=True)


def _fixed(name, value, text) -> ParameterSpec:
    return ParameterSpec(name, "fixed", math.nan, math.nan, "", text, value, integer=True, read_only=True)


SIM_IMU_DEVICE_ID, SIM_MAG_DEVICE_ID = 1310988, 197388
"""PX4 SITL's device ids of its simulated IMU and magnetometer (bus type SIMULATION, device types SIM and
MAGSIM): QGroundControl's Sensors page counts a sensor with a non-zero ``CAL_*_ID`` as calibrated."""
SIH_QUADX_AIRFRAME = 10040
"""``SYS_AUTOSTART`` of PX4's simulation-in-hardware quadcopter X (``10040_sihsim_quadx``): the PX4 airframe
nearest ours, a vehicle whose simulator runs inside the autopilot (PX4 has no bicopter airframe; the
heartbeat's MAV_TYPE is QUADROTOR for the same reason)."""


PARAMETERS: tuple[ParameterSpec, ...] = (
    _p("MIS_TAKEOFF_ALT", "autopilot.takeoff_altitude_m", 0.5, MAX_ALTITUDE_M, "m", "takeoff altitude above home", 2.5),
    _p("MPC_XY_CRUISE", "autopilot.cruise_speed_m_s", 0.1, 10.0, "m/s", "horizontal cruise speed", 2.0),
    _p("MPC_Z_VEL_MAX_UP", "autopilot.climb_speed_m_s", 0.1, 5.0, "m/s", "climb speed", 1.0),
    _p("MPC_LAND_SPEED", "autopilot.land_speed_m_s", 0.1, 3.0, "m/s", "landing descent speed", 0.7),
    _p("MPC_ACC_HOR", "autopilot.accel_m_s2", 0.1, 10.0, "m/s^2", "path acceleration limit", 2.0),
    _p("RTL_RETURN_ALT", "autopilot.rtl_return_altitude_m", 1.0, MAX_ALTITUDE_M, "m", "RTL altitude above home", 5.0),
    _p("NAV_ACC_RAD", "autopilot.acceptance_radius_m", 0.05, 50.0, "m", "default waypoint acceptance radius", 0.3),
    _p("COM_DISARM_LAND", "autopilot.disarm_land_s", 0.0, 60.0, "s", "auto-disarm delay after landing", 2.0),
    _p("COM_DISARM_PRFLT", "autopilot.disarm_preflight_s", 0.0, 600.0, "s", "auto-disarm without takeoff", 10.0),
    _p("COM_OF_LOSS_T", "autopilot.offboard_loss_s", 0.1, 60.0, "s", "offboard setpoint-loss timeout", 0.5),
    _i("NAV_DLL_ACT", "autopilot.gcs_loss_action", 0, 3,
       "GCS link loss: 0 off (PX4's default), 1 hold then land, 2 RTL, 3 land", 0),
    _p("COM_DL_LOSS_T", "autopilot.gcs_loss_s", 1, 300, "s", "GCS link-loss timeout", 10, integer=True),
    _p("BIC_DLL_LAND_T", "autopilot.gcs_loss_land_s", 0.0, 600.0, "s", "GCS link loss: hold this long, then land",
       20.0),
    _i("GF_ACTION", "autopilot.fence_action", 0, 5, "geofence breach: 0 none, 1 warn, 2 hold, 3 RTL, 4/5 land", 3),
    _p("GF_MAX_HOR_DIST", "autopilot.fence_max_radius_m", 0.0, 10_000.0, "m", "geofence radius from home, 0 off",
       0.0),
    _p("GF_MAX_VER_DIST", "autopilot.fence_max_altitude_m", 0.0, 10_000.0, "m", "geofence ceiling above home, 0 off",
       0.0),
    _i("MAV_SYS_ID", "sysid", 1, 255, "system id (takes effect at the next start; default: the instance + 1)"),
    _i("BIC_PAYLOAD", "payload.attached", 0, 1, "payload attached (1) or dropped (0), mid-flight"),
    _p("BIC_PAYLOAD_KG", "payload.mass_kg", 0.0, 2.0, "kg", "payload mass (the paper's: 0.2)"),
    _i("BIC_LQG", "estimator", 0, 1, "1: LQG (Kalman filter in the loop), 0: LQR on the measured state"),
    _p("BIC_TOL_POS", "flight.position_m", 0.005, 10.0, "m", "flight LQR: position tolerance (Bryson)"),
    _p("BIC_TOL_VEL", "flight.velocity_m_s", 0.01, 20.0, "m/s", "flight LQR: velocity tolerance"),
    _p("BIC_TOL_ANG", "flight.angle_rad", 0.005, 3.0, "rad", "flight LQR: angle tolerance"),
    _p("BIC_TOL_RATE", "flight.rate_rad_s", 0.01, 50.0, "rad/s", "flight LQR: rate tolerance"),
    _p("BIC_TOL_THRUST", "flight.thrust_n", 0.01, 50.0, "N", "flight LQR: u1 scale"),
    _p("BIC_KF_ACC", "flight.model_accel_std_m_s2", 0.01, 100.0, "m/s^2", "flight Kalman: model acceleration noise"),
    _p("BIC_KF_DIST", "flight.model_disturbance_rate_std_m_s3", 0.0, 100.0, "m/s^3",
       "flight Kalman: how fast the force disturbances may change"),
    _p("BIC_KF_TDIST", "flight.model_angular_disturbance_rate_std_rad_s3", 0.0, 1e4, "rad/s^3",
       "flight Kalman: how fast the torque disturbances may change"),
    _i("BIC_KF_CANCEL", "flight.cancel_disturbances", 0, 1,
       "LQG: 1 cancels the estimated forces and torques (x, y need no integrators; z neither with BIC_KF_LEARN)"),
    _i("BIC_KF_LEARN", "flight.learn_model", 0, 1,
       "LQG: 1 learns the mass and inertia in the filter (no integrator at all), 0: a z integrator learns the mass"),
    _i("BIC_PAPER_MODE", "paper_mode", 0, 1, "1: the paper's controller (as printed: no hover thrust), 0: flight mode"),
    _i("BIC_PAPER_Q", "paper.q_variant", 1, 5, "paper: Q variant 1..5"),
    _p("BIC_PAPER_R", "paper.r_weight", 1e-6, 1e3, "", "paper: R = r I"),
    _p("BIC_PAPER_W", "paper.observer_w", 1e-6, 1e3, "", "paper: lqe process noise w"),
    _p("BIC_PAPER_V", "paper.observer_v", 1e-6, 1e3, "", "paper: lqe measurement noise v"),
    _p("BIC_NOISE_POS", "noise.position_std_m", 0.0, 10.0, "m", "sensor noise: position std"),
    _p("BIC_NOISE_VEL", "noise.velocity_std_m_s", 0.0, 10.0, "m/s", "sensor noise: velocity std"),
    _p("BIC_NOISE_ANG", "noise.angle_std_rad", 0.0, 1.0, "rad", "sensor noise: angle std"),
    _p("BIC_NOISE_RATE", "noise.rate_std_rad_s", 0.0, 10.0, "rad/s", "sensor noise: rate std"),
    _p("BIC_PAYLOAD_SIZE", "payload_size", 0.0, 1.0, "m", "payload cube edge (the paper's: 0.08)"),
    _ro("BIC_PHYS_HZ", "timing.physics_hz", "Hz", "physics (RK4) rate, set in the vehicle file"),
    _ro("BIC_CTRL_HZ", "timing.control_hz", "Hz", "control rate, set in the vehicle file"),
    _p("MPC_Z_VEL_MAX_DN", "autopilot.descent_speed_m_s", 0.1, 5.0, "m/s", "manual descent speed", 1.0),
    _p("MPC_VEL_MANUAL", "autopilot.manual_speed_m_s", 0.5, 10.0, "m/s",
       "Position mode: full-stick speed (PX4: 10; a 1 kg bicopter tilts too far for that)", 5.0),
    _p("MPC_MAN_TILT_MAX", "autopilot.manual_tilt_max_rad", 1.0, 45.0, "deg",
       "Altitude mode: full-stick tilt (PX4: 35)", 20.0, convert="degrees"),
    _p("MPC_MAN_Y_MAX", "autopilot.manual_yaw_rate_rad_s", 5.0, 400.0, "deg/s",
       "manual: full-stick yaw rate (PX4: 150)", 90.0, convert="degrees"),
    _p("MPC_HOLD_DZ", "autopilot.stick_dead_zone", 0.0, 0.5, "", "stick dead zone about centre (fraction)", 0.1),
    _p("MPC_TILTMAX_AIR", "autopilot.tilt_max_rad", 5.0, 60.0, "deg", "offboard attitude setpoints: tilt limit",
       35.0, convert="degrees"),
    _p("MPC_XY_VEL_MAX", "autopilot.max_speed_m_s", 0.5, 20.0, "m/s", "DO_REPOSITION / DO_ORBIT: highest speed",
       10.0),
    _p("COM_RC_LOSS_T", "autopilot.rc_loss_s", 0.1, 35.0, "s", "manual control (sticks) loss timeout", 0.5),
    _i("NAV_RCL_ACT", "autopilot.rc_loss_action", 0, 3, "manual control loss: 0 off, 1 hold, 2 RTL, 3 land", 2),
    _ro("MPC_THR_HOVER", "hover_thrust", "",
        "hover thrust, 0..1 of the rotors' maximum (the offboard attitude thrust scale)"),
    _p("SIM_WIND_SPD", "wind.speed_m_s", 0.0, 50.0, "m/s", "steady wind speed"),
    _p("SIM_WIND_DIR", "wind.from_deg", 0.0, 360.0, "deg", "direction the steady wind blows from, clockwise from N"),
    _p("SIM_WIND_DIR_Z", "wind.elevation_deg", -90.0, 90.0, "deg", "steady wind's angle above horizontal, + upward"),
    _p("SIM_WIND_TURB", "wind.turbulence_w20_m_s", 0.0, 50.0, "m/s",
       "Dryden turbulence: MIL-F-8785C W20 (light 7.7, moderate 15.4, severe 23.1), 0 off"),
    _p("SIM_GUST_SPD", "wind.gust_m_s", 0.0, 50.0, "m/s", "1-cosine gust amplitude, 0 none"),
    _p("SIM_GUST_DIR", "wind.gust_from_deg", 0.0, 360.0, "deg", "direction the gust blows from"),
    _p("SIM_GUST_START", "wind.gust_start_s", 0.0, 1e7, "s", "sim time the gust starts, since boot"),
    _p("SIM_GUST_RISE", "wind.gust_rise_s", 0.01, 600.0, "s", "gust rise (and fall) time"),
    _p("SIM_GUST_HOLD", "wind.gust_hold_s", 0.0, 1e7, "s", "gust hold time between rise and fall"),
    _p("BAT_LOW_THR", "autopilot.battery_low", 0.0, 0.5, "", "battery remaining that warns (0..1)", 0.15),
    _p("BAT_CRIT_THR", "autopilot.battery_critical", 0.0, 0.5, "",
       "battery remaining that acts, COM_LOW_BAT_ACT (0..1)", 0.07),
    _p("BAT_EMERGEN_THR", "autopilot.battery_emergency", 0.0, 0.5, "", "battery remaining that lands (0..1)", 0.05),
    _i("SYS_FAILURE_EN", "autopilot.failure_injection", 0, 1, "1: MAV_CMD_INJECT_FAILURE is taken (PX4 SITL's)", 0),
    _i("COM_LOW_BAT_ACT", "autopilot.low_battery_action", 0, 3,
       "battery failsafe: 0 warn, 2 land at critical, 3 RTL at critical and land at emergency (1 warns)", 3),
    _i("SIM_BAT_ENABLE", "battery.enabled", 0, 1, "simulated battery drains (1) or is endless (0)"),
    _p("SIM_BAT_MIN_PCT", "battery.min_charge", 0.0, 100.0, "%", "the simulated battery never drains below this",
       convert="percent"),
    _p("BAT1_CAPACITY", "battery.capacity_mah", 10.0, 1e5, "mAh", "simulated battery capacity"),
    _p("BAT1_R_INTERNAL", "battery.internal_resistance_ohm", 0.0, 1.0, "ohm", "simulated pack's internal resistance"),
    _ro("BAT1_N_CELLS", "battery.cells", "", "cells in series, set in the vehicle file", integer=True),
    _fixed("SYS_AUTOSTART", SIH_QUADX_AIRFRAME, "airframe: PX4's SIH quadcopter X, the nearest PX4 has"),
    _fixed("SYS_HAS_MAG", 1, "magnetometers fitted (the simulated one)"),
    _fixed("CAL_GYRO0_ID", SIM_IMU_DEVICE_ID, "device id of the calibrated gyro (PX4 SITL's simulated IMU)"),
    _fixed("CAL_ACC0_ID", SIM_IMU_DEVICE_ID, "device id of the calibrated accelerometer (the simulated IMU)"),
    _fixed("CAL_MAG0_ID", SIM_MAG_DEVICE_ID, "device id of the calibrated magnetometer (the simulated one)"),
    _fixed("CAL_MAG1_ID", 0, "second magnetometer: none"),
    _fixed("CAL_MAG2_ID", 0, "third magnetometer: none"),
    _i("COM_RC_IN_MODE", "autopilot.rc_in_mode", 0, 4,
       "stick input: 0 RC (RC_CHANNELS_OVERRIDE) only, 1 joystick (MANUAL_CONTROL) only, 2 and 3 both, "
       "4 none (PX4 SITL's default: 1)", 1),
    _i("RC_MAP_ROLL", "autopilot.rc_map_roll", 0, 18, "RC channel of the roll stick (0: none)", 0),
    _i("RC_MAP_PITCH", "autopilot.rc_map_pitch", 0, 18, "RC channel of the pitch stick (0: none)", 0),
    _i("RC_MAP_YAW", "autopilot.rc_map_yaw", 0, 18, "RC channel of the yaw stick (0: none)", 0),
    _i("RC_MAP_THROTTLE", "autopilot.rc_map_throttle", 0, 18, "RC channel of the throttle stick (0: none)", 0),
    _fixed("BAT1_SOURCE", 0, "battery estimate's source: 0, the pack's voltage and current (as a power module)"),
    _ro("BAT1_V_CHARGED", "cell_full_v", "V", "a full cell's open-circuit voltage (the pack model's curve at 100 %)"),
    _ro("BAT1_V_EMPTY", "cell_empty_v", "V", "an empty cell's open-circuit voltage (the pack model's curve at 0 %)"),
    _p("FLW_TGT_HT", "autopilot.follow_height_m", 1.0, MAX_ALTITUDE_M, "m", "Follow: height above home (or target)",
       8.0),
    _p("FLW_TGT_DST", "autopilot.follow_distance_m", 1.0, 100.0, "m", "Follow: horizontal distance from the target",
       8.0),
    _p("FLW_TGT_FA", "autopilot.follow_angle_deg", -180.0, 180.0, "deg",
       "Follow: angle from the target's course, 0 front, 90 right, 180 behind", 180.0),
    _p("FLW_TGT_RS", "autopilot.follow_responsiveness", 0.0, 1.0, "",
       "Follow: target estimate's inertia, 0 takes each report as it is", 0.1),
    _i("FLW_TGT_ALT_M", "autopilot.follow_altitude_mode", 0, 2,
       "Follow: height above 0 home, 1 terrain (flat here: as 0), 2 the target", 0),
    _p("FLW_TGT_MAX_VEL", "autopilot.follow_max_speed_m_s", 0.0, 20.0, "m/s",
       "Follow: fastest closing on the follow point, on top of the target's speed", 5.0),
    *(_p(f"CAL_GYRO0_{a.upper()}OFF", f"autopilot.cal_gyro_{a}_off", -10.0, 10.0, "rad/s",
         f"gyro {a} offset (MAV_CMD_PREFLIGHT_CALIBRATION gyro)", 0.0) for a in "xyz"),
    *(_p(f"CAL_ACC0_{a.upper()}OFF", f"autopilot.cal_acc_{a}_off", -10.0, 10.0, "m/s^2",
         f"accelerometer {a} offset (calibration, six sides)", 0.0) for a in "xyz"),
    *(_p(f"CAL_ACC0_{a.upper()}SCALE", f"autopilot.cal_acc_{a}_scale", 0.5, 2.0, "",
         f"accelerometer {a} scale (calibration, six sides)", 1.0) for a in "xyz"),
    *(_p(f"CAL_MAG0_{a.upper()}OFF", f"autopilot.cal_mag_{a}_off", -5.0, 5.0, "gauss",
         f"magnetometer {a} offset (calibration, six sides)", 0.0) for a in "xyz"),
    *(_p(f"CAL_MAG0_{a.upper()}SCALE", f"autopilot.cal_mag_{a}_scale", 0.2, 5.0, "",
         f"magnetometer {a} scale (calibration, six sides)", 1.0) for a in "xyz"),
    _p("SENS_BOARD_X_OFF", "autopilot.board_x_off_deg", -180.0, 180.0, "deg",
       "board roll offset (calibration, level horizon)", 0.0),
    _p("SENS_BOARD_Y_OFF", "autopilot.board_y_off_deg", -180.0, 180.0, "deg",
       "board pitch offset (calibration, level horizon)", 0.0),
    _i("SDLOG_MODE", "autopilot.log_mode", -1, 2,
       "flight log: -1 none, 0 from arming to disarming, 1 from boot to the first disarming, 2 from boot to "
       "shutdown (PX4's)", 0),
)
"""Every parameter, in the order the parameter protocol indexes them."""

BY_NAME = {p.name: p for p in PARAMETERS}
if len(BY_NAME) != len(PARAMETERS):
    raise ValueError("two parameters share a name")


def spec(name: str) -> ParameterSpec:
    return BY_NAME[name]


def default(name: str) -> float:
    """The default of an ``autopilot.*`` parameter, in what the autopilot holds."""
    p = BY_NAME[name]
    if p.default is None:
        raise ValueError(f"{name} is the vehicle file's: its default is there")
    value = p.from_wire(p.default)
    return int(value) if p.integer else value


def maximum(name: str) -> float:
    """The largest value ``name`` takes, in what its binding holds: a limit other rules share with it."""
    p = BY_NAME[name]
    return p.from_wire(p.maximum)


VEHICLE_FILE_SECTIONS = {"wind": "wind", "battery": "battery", "noise": "noise", "payload": "payload",
                         "timing": "timing", "flight": "controller.flight", "paper": "controller.paper"}
"""The vehicle file's section of each binding that names one."""


def markdown_table(file_defaults: dict[str, float] | None = None) -> str:
    """The parameter table of docs/reference/parameters.md: every parameter with its type, range, default, unit.

    ``file_defaults`` gives the defaults of the vehicle-file parameters by name, in their unit
    (:func:`sitl.autopilot.parameter_table.vehicle_file_defaults`); without it they read "vehicle file".
    """
    file_defaults = file_defaults or {}
    rows = ["| parameter | type | range | default | unit | meaning |", "|---|---|---|---|---|---|"]
    for p in PARAMETERS:
        kind = "INT32" if p.integer else "REAL32"
        span = "read-only" if p.read_only else f"{p.minimum:g} .. {p.maximum:g}"
        if p.default is not None:
            value = f"{p.default:.10g}"
        elif p.name in file_defaults:
            value = f"{file_defaults[p.name]:g} (`[{VEHICLE_FILE_SECTIONS[p.binding.split('.')[0]]}]`)"
        else:
            value = "see meaning"
        rows.append(f"| `{p.name}` | {kind} | {span} | {value} | {p.unit} | {p.description} |")
    return "\n".join(rows) + "\n"
