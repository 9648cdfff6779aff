"""The flight battery, one control period at a time: the rotors' power, the pack's sag and drain, the thrust it allows.

:func:`battery_step` runs once per control period in the shared closed loop, after the actuators have
given their inputs and before the physics:

- **power**: each rotor's thrust ``T`` (the magnitude of its thrust vector, from the applied u1..u4)
  costs momentum theory's ideal induced power ``T^1.5 / sqrt(2 rho A)`` (hover, no climb or forward
  flight terms), over the efficiency (:class:`~sitl.model.config.BatteryParams`);
- **the pack**: its open-circuit voltage follows a typical LiPo curve of the state of charge
  (:data:`OCV_CURVE`, per cell); the current that delivers the power through the internal resistance ``R``
  is the smaller root of ``R I^2 - V_oc I + P = 0``; beyond the pack's largest power ``V_oc^2 / 4R`` it
  gives that; the terminal voltage sags to ``V_oc - I R``; the charge drains by ``I dt`` (never below the
  lowest charge);
- **the thrust it allows**: a rotor's top speed is proportional to the voltage (a motor's Kv), so its
  largest thrust scales with ``(V / V_nominal)^2``: the vehicle file's ``rotor_speed_max`` is the top
  speed at the pack's nominal 3.7 V per cell, as motor data are quoted. A full pack gives up to 29 % more,
  a loaded, nearly empty one less. That limit (``P_THRUST_MAX``) is what the next period's actuator
  allocation works within.

Endless (``P_BAT_ON`` 0): full voltage, no drain, no sag; the power and current are still computed.
The state (:data:`BATTERY_STATE_SIZE`): charge used [C], terminal voltage [V], current [A], energy drawn [J].
"""

from __future__ import annotations

import numpy as np

from sitl.jit import kernel
from sitl.model.dynamics import (
    P_BAT_CAPACITY,
    P_BAT_CELLS,
    P_BAT_MIN,
    P_BAT_ON,
    P_BAT_R,
    P_POWER_K,
    P_THRUST_MAX,
    P_THRUST_MAX_NOMINAL,
)

B_USED_C, B_VOLTAGE_V, B_CURRENT_A, B_ENERGY_J = range(4)
BATTERY_STATE_SIZE = 4
OCV_CURVE = np.array([[0.0, 0.05, 0.10, 0.20, 0.40, 0.60, 0.80, 1.00],
                      [3.30, 3.50, 3.60, 3.70, 3.78, 3.87, 4.00, 4.20]])
"""A LiPo cell's open-circuit voltage [V] (second row) against its state of charge (first row): typical, not
one cell's measurement."""
CELL_NOMINAL_V = 3.70
"""The voltage per cell at which ``rotor_speed_max`` is quoted."""


def new_battery_state(row: np.ndarray, charge_start: float = 1.0) -> np.ndarray:
    """The battery at ``charge_start`` (0..1), at rest (its open-circuit voltage), for plant row ``row``."""
    state = np.zeros(BATTERY_STATE_SIZE)
    state[B_USED_C] = (1.0 - charge_start) * row[P_BAT_CAPACITY]
    state[B_VOLTAGE_V] = row[P_BAT_CELLS] * cell_ocv(charge_start if row[P_BAT_ON] else 1.0)
    return state


@kernel
def cell_ocv(soc):
    """Open-circuit voltage of one cell at state of charge ``soc`` (piecewise linear in :data:`OCV_CURVE`)."""
    curve = OCV_CURVE
    soc = min(max(soc, 0.0), 1.0)
    for k in range(1, curve.shape[1]):
        if soc <= curve[0, k]:
            f = (soc - curve[0, k - 1]) / (curve[0, k] - curve[0, k - 1])
            return curve[1, k - 1] + f * (curve[1, k] - curve[1, k - 1])
    return curve[1, curve.shape[1] - 1]


@kernel
def rotor_power_w(p, u):
    """Electrical power [W] the two rotors draw for the applied inputs ``u`` (u1..u4 [N])."""
    right = np.sqrt((0.5 * (u[0] + u[1])) ** 2 + (0.5 * (u[2] + u[3])) ** 2)
    left = np.sqrt((0.5 * (u[0] - u[1])) ** 2 + (0.5 * (u[2] - u[3])) ** 2)
    return p[P_POWER_K] * (right * np.sqrt(right) + left * np.sqrt(left))


@kernel
def battery_step(p, bat, u, dt):
    """One control period of the battery at the applied inputs ``u``; updates ``bat`` and ``p[P_THRUST_MAX]``."""
    power = rotor_power_w(p, u)
    capacity = p[P_BAT_CAPACITY]
    on = p[P_BAT_ON] != 0.0
    soc = 1.0 - bat[B_USED_C] / capacity if on else 1.0
    v_oc = p[P_BAT_CELLS] * cell_ocv(soc)
    r = p[P_BAT_R] if on else 0.0
    if r > 0.0:
        disc = v_oc * v_oc - 4.0 * r * power
        current = (v_oc - np.sqrt(disc)) / (2.0 * r) if disc > 0.0 else v_oc / (2.0 * r)
    else:
        current = power / v_oc
    voltage = v_oc - current * r
    bat[B_CURRENT_A] = current
    bat[B_VOLTAGE_V] = voltage
    bat[B_ENERGY_J] += voltage * current * dt
    if on:
        bat[B_USED_C] = min(bat[B_USED_C] + current * dt, (1.0 - p[P_BAT_MIN]) * capacity)
    nominal = p[P_BAT_CELLS] * CELL_NOMINAL_V
    p[P_THRUST_MAX] = p[P_THRUST_MAX_NOMINAL] * (voltage / nominal) ** 2 if on else p[P_THRUST_MAX_NOMINAL]
