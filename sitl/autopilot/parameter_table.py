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
from sitl.contract.parameters import PARAMETERS, VEHICLE_FILE_SECTIONS, ParameterSpec
from sitl.model.battery import cell_ocv
from sitl.model.config import SimConfig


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


def vehicle_file_defaults(config: SimConfig) -> dict[str, float]:
    """The value of every vehicle-file parameter in ``config``, by name, in the parameter's unit."""
    values = {}
    for spec in PARAMETERS:
        section, _, key = spec.binding.partition(".")
        if section in VEHICLE_FILE_SECTIONS:
            holder = config
            for part in VEHICLE_FILE_SECTIONS[section].split("."):
                holder = getattr(holder, part)
            values[spec.name] = spec.to_wire(float(getattr(holder, key)))
    return values


def _read_only(value: float) -> None:
    """A read-only parameter's write: in range means equal to its value, which stays."""


class ParameterTable:
    """All parameters of one vehicle, bound to its autopilot."""

    def __init__(self, autopilot: Autopilot, sysid: int) -> None:
        self.autopilot = autopilot
        self._sysid = sysid
        self.entries = self._build()
        self.index = {p.name: i for i, p in enumerate(self.entries)}
        self.listeners: list[Callable[[str, float], None]] = []
        """Called with (name, value held) after every accepted write (the flight log records changes)."""
        self.defaults = self._defaults()
        """What PREFLIGHT_STORAGE's reset restores, by name: the declared default, or for the vehicle file's and
        the rule-bound parameters their value when the table was made (the vehicle file's, at boot; a reboot
        carries the first boot's over). MAV_SYS_ID and the read-only ones are not reset."""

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
        held = param.get()
        for listener in self.listeners:
            listener(name, held)
        return held

    def reset_to_defaults(self) -> list[str]:
        """Set every parameter to :attr:`defaults`; returns the names whose value changed."""
        changed = []
        for name, value in self.defaults.items():
            if self.value(name) != value:
                self.set(name, value)
                changed.append(name)
        return changed

    def _defaults(self) -> dict[str, float]:
        out = {}
        for spec, param in zip(PARAMETERS, self.entries, strict=True):
            if spec.read_only or spec.binding == "sysid":
                continue
            out[spec.name] = float(spec.default) if spec.default is not None else param.get()
        return out

    # ------------------------------------------------------------------ the list
    def _build(self) -> list[Parameter]:
        """One :class:`Parameter` per declaration (:data:`sitl.contract.parameters.PARAMETERS`), in its order."""
        rules = self._rules()
        return [self._bind(spec, rules) for spec in PARAMETERS]

    def _bind(self, spec: ParameterSpec, rules: dict) -> Parameter:
        get, apply = self._accessors(spec, rules)
        if spec.convert:
            held_get, held_apply = get, apply
            get = lambda: spec.to_wire(held_get())  # noqa: E731 - the wire's unit around the binding's
            apply = lambda v: held_apply(spec.from_wire(float(v)))  # noqa: E731
        lo, hi = spec.minimum, spec.maximum
        if spec.read_only:  # its range is its value (the vehicle file's, or the vehicle's now)
            lo = hi = get()
            apply = _read_only
        return Parameter(spec.name, spec.integer, lo, hi, get, apply, spec.description)

    def _accessors(self, spec: ParameterSpec, rules: dict) -> tuple[Callable[[], float], Callable[[float], None]]:
        """How to read and write what ``spec.binding`` names (see :mod:`sitl.contract.parameters`)."""
        section, _, key = spec.binding.partition(".")
        kind = int if spec.integer else float
        if section == "autopilot":
            p = self.autopilot.params
            return lambda: float(getattr(p, key)), lambda v: setattr(p, key, kind(v))
        if section in ("flight", "paper"):
            return self._controller_accessors(section, key)
        if section == "noise":
            return lambda: getattr(self.autopilot.vehicle.config.noise, key), self._noise_setter(key)
        if section in ("wind", "battery", "timing"):
            return self._world_getter(section, key), self._world_setter(section, key, bool if spec.integer else float)
        if spec.binding == "fixed":
            return lambda: float(spec.default), _read_only
        if section == "payload":
            kind = bool if spec.integer else float
            return (lambda: float(getattr(self.autopilot.vehicle.payload, key)),
                    lambda v: self._set_payload(**{key: kind(v)}))
        return rules[spec.binding]

    def _rules(self) -> dict[str, tuple[Callable[[], float], Callable[[float], None]]]:
        """The parameters with a rule of their own."""
        ap = self.autopilot
        return {
            "sysid": (lambda: float(self._sysid), self._set_sysid),
            "estimator": (lambda: float(ap.vehicle.config.controller.estimator == "kalman"),
                          lambda v: self._redesign(estimator="kalman" if v else "none")),
            "paper_mode": (lambda: float(self._controller().mode == "paper"),
                           lambda v: self._redesign(mode="paper" if v else "flight")),
            "payload_size": (lambda: ap.vehicle.payload.length_m, self._set_payload_size),
            "hover_thrust": (self._hover_thrust, _read_only),
            "cell_full_v": (lambda: cell_ocv(1.0), _read_only),
            "cell_empty_v": (lambda: cell_ocv(0.0), _read_only),
        }

    def _controller_accessors(self, section: str, key: str):
        """``[controller.flight]`` or ``[controller.paper]``'s ``key``; a write re-designs the gains."""
        def get() -> float:
            return float(getattr(getattr(self._controller(), section), key))

        def apply(value: float) -> None:
            settings = getattr(self._controller(), section)
            kind = type(getattr(settings, key))
            self._redesign(**{section: replace(settings, **{key: kind(value)})})
        return get, apply

    def _hover_thrust(self) -> float:
        """The collective thrust (a fraction of the rotors' maximum) that holds the vehicle's weight now."""
        v = self.autopilot.vehicle
        return v.mass_kg * v.config.vehicle.gravity_m_s2 / v.thrust_max_n

    def _set_sysid(self, value: float) -> None:
        self._sysid = int(value)

    def _controller(self):
        return self.autopilot.vehicle.config.controller

    def _noise_setter(self, attr: str) -> Callable[[float], None]:
        def apply(value: float) -> None:
            vehicle = self.autopilot.vehicle
            self._apply(replace(vehicle.config, noise=replace(vehicle.config.noise, **{attr: float(value)})))
        return apply

    def _world_getter(self, section: str, attr: str) -> Callable[[], float]:
        """A getter of the vehicle file's ``[section]`` ``attr`` as the vehicle flies it now."""
        return lambda: float(getattr(getattr(self.autopilot.vehicle.config, section), attr))

    def _world_setter(self, section: str, attr: str, kind: type = float) -> Callable[[float], None]:
        """The setter of ``[wind]`` or ``[battery]``'s ``attr``, through :meth:`Vehicle.set_world`."""
        def apply(value: float) -> None:
            vehicle = self.autopilot.vehicle
            changed = replace(getattr(vehicle.config, section), **{attr: kind(value)})
            vehicle.set_world(**{section: changed})
        return apply

    def _set_payload(self, **changes) -> None:
        vehicle = self.autopilot.vehicle
        vehicle.set_payload(replace(vehicle.payload, **changes))

    def _set_payload_size(self, value: float) -> None:
        edge = float(value)
        self._set_payload(length_m=edge, width_m=edge, height_m=edge)

    def _redesign(self, **controller_changes) -> None:
        vehicle = self.autopilot.vehicle
        self._apply(replace(vehicle.config, controller=replace(vehicle.config.controller, **controller_changes)))

    def _apply(self, config) -> None:
        if not self.autopilot.vehicle.set_controller(config):
            raise ParameterError(ParameterError.VALUE_OUT_OF_RANGE, "new controller design is not stabilising")
