"""Vehicle, payload, actuator, noise, timing and controller parameters.

The defaults live in the packaged ``config/vehicle.toml`` (the paper's parameter table and payload
table, plus our actuator limits and controller settings). A user file is merged over the defaults and
validated against them: an unknown key, a wrong type, a NaN or an out-of-range value raises
:class:`ConfigError` naming the key and the file.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

DEFAULT_CONFIG_NAME = "vehicle.toml"

CHOICES = {
    "noise.preset": ("realistic", "paper", "none"),
    "controller.mode": ("flight", "paper"),
    "controller.estimator": ("kalman", "none"),
    "controller.paper.lqg_gain": ("paper", "separation"),
    "controller.paper.discretisation": ("dlqr", "continuous"),
    "controller.paper.reference": ("position", "position_velocity"),
}

# Keys that must be > 0; every other number must be >= 0 unless listed in SIGNED.
STRICTLY_POSITIVE = {
    "vehicle.mass_kg", "vehicle.gravity_m_s2", "vehicle.rotor_height_m", "vehicle.arm_length_m",
    "vehicle.thrust_coefficient", "vehicle.ixx_kg_m2", "vehicle.iyy_kg_m2", "vehicle.izz_kg_m2",
    "actuators.rotor_speed_max", "actuators.tilt_max_rad", "timing.physics_hz", "timing.control_hz",
    "controller.paper.r_weight", "controller.paper.observer_w", "controller.paper.observer_v",
    "wind.gust_rise_s", "wind.air_density_kg_m3",
    "battery.cells", "battery.capacity_mah", "battery.rotor_radius_m", "battery.efficiency",
}
SIGNED = {"payload.offset_m", "wind.elevation_deg"}


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""


def _default_tree() -> dict[str, Any]:
    text = resources.files("sitl.model.defaults").joinpath(DEFAULT_CONFIG_NAME).read_text()
    return tomllib.loads(text)


def default_config_path() -> Path:
    """Path of the packaged default vehicle file (copy it to start your own)."""
    return Path(str(resources.files("sitl.model.defaults").joinpath(DEFAULT_CONFIG_NAME)))


def _check_value(key: str, value: Any, default: Any, source: str) -> Any:
    def fail(why: str) -> ConfigError:
        return ConfigError(f"{source}: '{key}' {why}")

    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise fail(f"must be true or false, got {value!r}")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise fail(f"must be a string, got {value!r}")
        if key in CHOICES and value not in CHOICES[key]:
            raise fail(f"must be one of {', '.join(CHOICES[key])}; got {value!r}")
        return value
    if isinstance(default, list):
        if not isinstance(value, list) or len(value) != len(default):
            raise fail(f"must be a list of {len(default)} numbers, got {value!r}")
        return [_check_value(key, v, default[0], source) for v in value]
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail(f"must be an integer, got {value!r}")
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise fail(f"must be a number, got {value!r}")
        value = float(value)
    if not math.isfinite(value):
        raise fail(f"must be finite, got {value!r}")
    if key in STRICTLY_POSITIVE and value <= 0:
        raise fail(f"must be > 0, got {value!r}")
    if key not in SIGNED and value < 0:
        raise fail(f"must be >= 0, got {value!r}")
    return value


NOISE_LEVEL_KEYS = ("position_std_m", "velocity_std_m_s", "angle_std_rad", "rate_std_rad_s", "process_kinematic_std",
                    "process_accel_std_m_s2", "process_angular_accel_std_rad_s2")
"""``[noise]`` keys that override the preset's levels (absent from the defaults, which take them from the preset)."""


def _merge(base: dict, update: dict, source: str, prefix: str = "") -> None:
    for key, value in update.items():
        path = f"{prefix}{key}"
        if prefix == "noise." and key in NOISE_LEVEL_KEYS:
            base[key] = _check_value(path, value, 0.0, source)
            continue
        if key not in base:
            raise ConfigError(f"{source}: unknown key '{path}'")
        if isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise ConfigError(f"{source}: '{path}' must be a table")
            _merge(base[key], value, source, path + ".")
        else:
            base[key] = _check_value(path, value, base[key], source)


@dataclass(frozen=True)
class VehicleParams:
    """Rigid-body parameters (paper's Table "Bicopter dynamic model parameters")."""

    mass_kg: float = 0.725
    gravity_m_s2: float = 9.81
    rotor_height_m: float = 0.042
    arm_length_m: float = 0.225
    thrust_coefficient: float = 0.1222
    ixx_kg_m2: float = 0.116e-3
    iyy_kg_m2: float = 0.0408e-3
    izz_kg_m2: float = 0.105e-3
    ground_contact: bool = True
    """The ground plane z = 0 holds the vehicle up; False: no ground at all, as in the paper's ode45 model."""
    drag_area_m2: float = 0.01
    """C_D A of the airframe [m^2]: drag D = 1/2 rho C_D A |v_air| v_air against the velocity relative to the
    air, the same along every axis. Not in the paper (its model has no aerodynamic force; paper mode flies
    0). 0.01 m^2 is an order-of-magnitude figure for a 0.45 m frame with two rotors, not a measurement: the
    drag is 0.1 N (1 % of the weight) on the paper's 4.1 m/s circle in still air."""

    @property
    def inertia_kg_m2(self) -> tuple[float, float, float]:
        return (self.ixx_kg_m2, self.iyy_kg_m2, self.izz_kg_m2)

    @property
    def hover_thrust_n(self) -> float:
        return self.mass_kg * self.gravity_m_s2


@dataclass(frozen=True)
class ActuatorLimits:
    """Rotor-speed and tilt-servo limits (not in the paper, which applies u unconstrained)."""

    rotor_speed_max: float = 9.0
    rotor_speed_min: float = 0.0
    tilt_max_rad: float = 0.5236
    tilt_rate_max_rad_s: float = 0.0


@dataclass(frozen=True)
class Payload:
    """A solid block carried at the CoG (paper's Table "Payload specifications").

    ``inertia_kg_m2`` uses the paper's formula (eq. "elemengangguan"):
    dIxx = m/12 (d^2 + h^2), dIyy = m/12 (d^2 + w^2), dIzz = m/12 (h^2 + w^2), plus the parallel-axis
    term m (r^2 - r_i^2) for an offset r. The paper's axis assignment is kept as printed.
    """

    attached: bool = False
    mass_kg: float = 0.2
    length_m: float = 0.08
    width_m: float = 0.08
    height_m: float = 0.08
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mass_in_plant: bool = True

    @property
    def inertia_kg_m2(self) -> tuple[float, float, float]:
        m, d, w, h = self.mass_kg, self.length_m, self.width_m, self.height_m
        ox, oy, oz = self.offset_m
        return (
            m / 12.0 * (d * d + h * h) + m * (oy * oy + oz * oz),
            m / 12.0 * (d * d + w * w) + m * (ox * ox + oz * oz),
            m / 12.0 * (h * h + w * w) + m * (ox * ox + oy * oy),
        )


def with_payload(vehicle: VehicleParams, payload: Payload, include_mass: bool | None = None) -> VehicleParams:
    """The plant's parameters with ``payload`` attached (J = J0 + dJ; mass added if asked)."""
    if not payload.attached:
        return vehicle
    if include_mass is None:
        include_mass = payload.mass_in_plant
    dixx, diyy, dizz = payload.inertia_kg_m2
    return replace(
        vehicle,
        mass_kg=vehicle.mass_kg + (payload.mass_kg if include_mass else 0.0),
        ixx_kg_m2=vehicle.ixx_kg_m2 + dixx,
        iyy_kg_m2=vehicle.iyy_kg_m2 + diyy,
        izz_kg_m2=vehicle.izz_kg_m2 + dizz,
    )


NOISE_PRESETS: dict[str, dict[str, float]] = {
    # Realistic: a GNSS/mocap-plus-IMU navigation solution; no smaller than pos 0.02 m, vel 0.05 m/s,
    # angles 0.5 deg, rates 1 deg/s. Process noise: gusts and vibration as random accelerations.
    "realistic": dict(
        position_std_m=0.02, velocity_std_m_s=0.05, angle_std_rad=math.radians(0.5),
        rate_std_rad_s=math.radians(1.0), process_kinematic_std=0.0, process_accel_std_m_s2=0.05,
        process_angular_accel_std_rad_s2=0.5,
    ),
    # The paper's LQG design values used as the real noise: v = 10 I measurement covariance on every
    # state, process noise G w with G = w = 0.01 I, i.e. covariance 1e-6 I on every state derivative.
    "paper": dict(
        position_std_m=math.sqrt(10.0), velocity_std_m_s=math.sqrt(10.0), angle_std_rad=math.sqrt(10.0),
        rate_std_rad_s=math.sqrt(10.0), process_kinematic_std=1e-3, process_accel_std_m_s2=1e-3,
        process_angular_accel_std_rad_s2=1e-3,
    ),
    "none": dict(
        position_std_m=0.0, velocity_std_m_s=0.0, angle_std_rad=0.0, rate_std_rad_s=0.0,
        process_kinematic_std=0.0, process_accel_std_m_s2=0.0, process_angular_accel_std_rad_s2=0.0,
    ),
}


@dataclass(frozen=True)
class NoiseParams:
    """Sensor (measurement) and process noise standard deviations, and the random seed.

    Sensors measure the full state (C = I, as in the paper) at the control rate. Process noise is a
    random state-derivative disturbance drawn at the control rate and held over the control period.
    """

    position_std_m: float = 0.02
    velocity_std_m_s: float = 0.05
    angle_std_rad: float = math.radians(0.5)
    rate_std_rad_s: float = math.radians(1.0)
    process_kinematic_std: float = 0.0
    process_accel_std_m_s2: float = 0.05
    process_angular_accel_std_rad_s2: float = 0.5
    seed: int = 0

    @classmethod
    def preset(cls, name: str, seed: int = 0, **overrides: float) -> NoiseParams:
        """Noise levels of a named preset ("realistic", "paper", "none"), with overrides."""
        if name not in NOISE_PRESETS:
            raise ConfigError(f"unknown noise preset {name!r}; choose one of {', '.join(NOISE_PRESETS)}")
        return cls(**{**NOISE_PRESETS[name], **overrides}, seed=seed)

    def sensor_std(self) -> tuple[float, ...]:
        """Per-state measurement standard deviation, in the state order."""
        p, v, a, r = self.position_std_m, self.velocity_std_m_s, self.angle_std_rad, self.rate_std_rad_s
        return (p, v, p, v, p, v, a, r, a, r, a, r)

    def process_std(self) -> tuple[float, ...]:
        """Per-state standard deviation of the state-derivative disturbance."""
        k, t, w = self.process_kinematic_std, self.process_accel_std_m_s2, self.process_angular_accel_std_rad_s2
        return (k, t, k, t, k, t, k, w, k, w, k, w)


@dataclass(frozen=True)
class WindParams:
    """The air the vehicle flies in: a steady wind, one discrete gust and Dryden turbulence.

    The model is :mod:`sitl.model.wind`; the names follow ArduPilot's ``SIM_WIND_*`` where they mean the
    same (the run-time parameters are those names). Directions are where the wind blows *from*, in
    degrees clockwise from north, as a weather report gives them; the air's velocity is the opposite.
    """

    speed_m_s: float = 0.0
    """Steady wind speed (SIM_WIND_SPD)."""
    from_deg: float = 0.0
    """Direction the steady wind blows from (SIM_WIND_DIR)."""
    elevation_deg: float = 0.0
    """The steady wind's angle above the horizontal: positive blows upward (SIM_WIND_DIR_Z)."""
    turbulence_w20_m_s: float = 0.0
    """Dryden turbulence: MIL-F-8785C's wind speed at 20 ft, which sets the low-altitude intensities
    (sigma_w = 0.1 W20). Its light, moderate and severe levels are 15, 30 and 45 kt: 7.7, 15.4 and
    23.1 m/s. 0: no turbulence (SIM_WIND_TURB)."""
    gust_m_s: float = 0.0
    """Amplitude of the 1-cosine gust; 0: none (SIM_GUST_SPD)."""
    gust_from_deg: float = 0.0
    """Direction the gust blows from (SIM_GUST_DIR)."""
    gust_start_s: float = 0.0
    """Sim time the gust starts to rise (SIM_GUST_START): since the vehicle booted, or the run began."""
    gust_rise_s: float = 1.0
    """Time the gust takes to rise as 1 - cos, and later to fall back (SIM_GUST_RISE): MIL-F-8785C's gust
    length d_m divided by the speed it is flown through."""
    gust_hold_s: float = 0.0
    """Time the gust holds its amplitude between rise and fall (SIM_GUST_HOLD). 0 gives a whole 1-cosine
    bump; a hold longer than the flight gives MIL-F-8785C's rise-and-stay."""
    air_density_kg_m3: float = 1.225
    """Air density (ISA sea level)."""

    def __post_init__(self) -> None:
        for name in ("from_deg", "gust_from_deg"):
            if not 0.0 <= getattr(self, name) <= 360.0:
                raise ConfigError(f"wind.{name} must be in [0, 360], got {getattr(self, name)!r}")
        if not -90.0 <= self.elevation_deg <= 90.0:
            raise ConfigError(f"wind.elevation_deg must be in [-90, 90], got {self.elevation_deg!r}")

    @property
    def steady_ned_m_s(self) -> tuple[float, float, float]:
        """The steady wind as the air's velocity, NED [m/s]."""
        return air_velocity_ned(self.speed_m_s, self.from_deg, self.elevation_deg)

    @property
    def gust_ned_m_s(self) -> tuple[float, float, float]:
        """The gust's amplitude as the air's velocity, NED [m/s] (horizontal)."""
        return air_velocity_ned(self.gust_m_s, self.gust_from_deg, 0.0)


def air_velocity_ned(speed_m_s: float, from_deg: float, elevation_deg: float) -> tuple[float, float, float]:
    """The air's velocity (NED) of a wind of ``speed_m_s`` blowing from ``from_deg`` (clockwise from north),
    ``elevation_deg`` above the horizontal (positive: upward, so negative down)."""
    towards = math.radians(from_deg + 180.0)
    up = math.radians(elevation_deg)
    horizontal = speed_m_s * math.cos(up)
    return (horizontal * math.cos(towards), horizontal * math.sin(towards), -speed_m_s * math.sin(up))


@dataclass(frozen=True)
class BatteryParams:
    """The flight battery and what draws on it (:mod:`sitl.model.battery`): a LiPo pack, its sag and drain.

    Not in the paper. The rotors' power is momentum theory's ideal induced power at each rotor's actual
    thrust, ``T^1.5 / sqrt(2 rho A)``, over ``efficiency`` (the rotor's figure of merit times the motor's
    and ESC's efficiency). 0.5 and 0.1 m rotors are order-of-magnitude figures for this frame, not
    measurements: they give 97 W in hover without payload, 15 minutes on the default pack.
    """

    enabled: bool = True
    """False: an endless battery (full voltage, no drain, no sag): for runs that do not care (SIM_BAT_ENABLE)."""
    cells: int = 3
    capacity_mah: float = 2200.0
    internal_resistance_ohm: float = 0.03
    """The pack's: the voltage sags by current times this."""
    charge_start: float = 1.0
    """State of charge at start (0..1)."""
    min_charge: float = 0.0
    """The charge never drains below this (PX4 SITL's SIM_BAT_MIN_PCT, as a fraction)."""
    rotor_radius_m: float = 0.1
    efficiency: float = 0.5

    def __post_init__(self) -> None:
        for name in ("charge_start", "min_charge", "efficiency"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"battery.{name} must be in [0, 1], got {getattr(self, name)!r}")


@dataclass(frozen=True)
class Timing:
    """Fixed-step rates. The controller runs every ``physics_hz / control_hz`` physics steps."""

    physics_hz: float = 1000.0
    control_hz: float = 250.0

    def __post_init__(self) -> None:
        ratio = self.physics_hz / self.control_hz
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError(
                f"timing: physics_hz / control_hz must be a whole number >= 1, got "
                f"{self.physics_hz:g} / {self.control_hz:g}"
            )

    @property
    def substeps(self) -> int:
        return round(self.physics_hz / self.control_hz)

    @property
    def control_dt_s(self) -> float:
        return 1.0 / self.control_hz

    @property
    def physics_dt_s(self) -> float:
        return 1.0 / self.physics_hz


@dataclass(frozen=True)
class PaperControllerSettings:
    """The paper's LQR/LQG design and the readings of its ambiguities (see sitl/controller.py)."""

    q_variant: int = 5
    r_weight: float = 0.001
    observer_w: float = 0.01
    observer_v: float = 10.0
    lqg_gain: str = "paper"
    discretisation: str = "dlqr"
    gravity_feedforward: bool = False
    reference: str = "position"

    def __post_init__(self) -> None:
        if not 1 <= self.q_variant <= 5:
            raise ConfigError(f"controller.paper.q_variant must be 1..5, got {self.q_variant}")


@dataclass(frozen=True)
class FlightControllerSettings:
    """Bryson-rule tolerances of the flight controller and its Kalman model noise."""

    position_m: float = 0.05
    velocity_m_s: float = 0.5
    angle_rad: float = 0.1
    rate_rad_s: float = 2.0
    yaw_rad: float = 0.1
    yaw_rate_rad_s: float = 2.0
    horizontal_integral_m_s: float = 1.0
    vertical_integral_m_s: float = 0.1
    position_error_max_m: float = 0.3
    velocity_error_max_m_s: float = 0.0
    tilt_max_rad: float = 1.0
    descent_accel_max_m_s2: float = 3.0
    integral_gate_speed_m_s: float = 0.5
    thrust_n: float = 2.0
    roll_n: float = 0.5
    pitch_n: float = 0.5
    yaw_n: float = 0.5
    model_accel_std_m_s2: float = 1.0
    model_angular_accel_std_rad_s2: float = 20.0
    model_disturbance_rate_std_m_s3: float = 1.0
    model_angular_disturbance_rate_std_rad_s3: float = 200.0
    cancel_disturbances: bool = True
    learn_model: bool = True


@dataclass(frozen=True)
class ControllerSettings:
    mode: str = "flight"
    estimator: str = "kalman"
    paper: PaperControllerSettings = field(default_factory=PaperControllerSettings)
    flight: FlightControllerSettings = field(default_factory=FlightControllerSettings)


@dataclass(frozen=True)
class SimConfig:
    """Everything a closed-loop run needs, as loaded from a vehicle file."""

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    actuators: ActuatorLimits = field(default_factory=ActuatorLimits)
    payload: Payload = field(default_factory=Payload)
    timing: Timing = field(default_factory=Timing)
    noise: NoiseParams = field(default_factory=NoiseParams)
    controller: ControllerSettings = field(default_factory=ControllerSettings)
    wind: WindParams = field(default_factory=WindParams)
    battery: BatteryParams = field(default_factory=BatteryParams)

    @property
    def plant(self) -> VehicleParams:
        """The vehicle as flown: with ``payload`` attached when it is (:meth:`plant_with`)."""
        return self.plant_with(self.payload)

    @property
    def battery_flown(self) -> BatteryParams:
        """The battery as flown: ``battery``, but endless in paper mode, which has none (its unconstrained
        inputs would drain any pack, and the sagging thrust limit would show as saturation)."""
        return self.battery if self.controller.mode == "flight" else replace(self.battery, enabled=False)

    def plant_with(self, payload: Payload | None) -> VehicleParams:
        """The vehicle as flown with ``payload`` (None: none), the one place the payload and drag rules live.

        Paper mode always treats the payload as an inertial disturbance only, as the paper models it, and
        flies without drag, as the paper's model has none; flight mode adds the payload's mass too unless
        ``payload.mass_in_plant`` is false.
        """
        flight = self.controller.mode == "flight"
        vehicle = self.vehicle if flight else replace(self.vehicle, drag_area_m2=0.0)
        if payload is None:
            return vehicle
        return with_payload(vehicle, payload, payload.mass_in_plant and flight)


def _build(tree: dict[str, Any], source: str) -> SimConfig:
    noise_tree = dict(tree["noise"])
    preset = noise_tree.pop("preset")
    seed = noise_tree.pop("seed")
    payload_tree = dict(tree["payload"])
    payload_tree["offset_m"] = tuple(payload_tree["offset_m"])
    ctrl = tree["controller"]
    try:
        return SimConfig(
            vehicle=VehicleParams(**tree["vehicle"]),
            actuators=ActuatorLimits(**tree["actuators"]),
            payload=Payload(**payload_tree),
            timing=Timing(**tree["timing"]),
            noise=NoiseParams.preset(preset, seed=seed, **noise_tree),
            controller=ControllerSettings(
                mode=ctrl["mode"],
                estimator=ctrl["estimator"],
                paper=PaperControllerSettings(**ctrl["paper"]),
                flight=FlightControllerSettings(**ctrl["flight"]),
            ),
            wind=WindParams(**tree["wind"]),
            battery=BatteryParams(**tree["battery"]),
        )
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def read_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file's tree; :class:`ConfigError` naming the file if it is missing, unreadable or not TOML.

    Every TOML file the project reads (vehicle files, sweep specs) goes through here.
    """
    try:
        return tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


def load_config(path: str | Path | None = None, overrides: dict[str, Any] | None = None) -> SimConfig:
    """Load a vehicle file merged over the packaged defaults.

    Parameters
    ----------
    path : str or Path, optional
        A TOML vehicle file. Every key is optional. ``None`` gives the defaults.
    overrides : dict, optional
        A nested dict in the file's layout, merged last (e.g. ``{"payload": {"attached": True}}``).

    Raises
    ------
    ConfigError
        Unreadable file, bad TOML, unknown key, wrong type, non-finite or out-of-range value.
    """
    tree = _default_tree()
    source = "defaults"
    if path is not None:
        source = str(path)
        _merge(tree, read_toml(path), source)
    if overrides:
        _merge(tree, copy.deepcopy(overrides), source if path is None else f"{source} (overrides)")
    return _build(tree, source)
