"""The flight battery: momentum-theory drain, sag, the thrust it allows, and PX4's low-battery failsafe."""

import math
from dataclasses import replace

import numpy as np
import pytest
from autopilot_helpers import new_autopilot, run_for, run_until

from sitl.autopilot.parameter_table import ParameterTable
from sitl.contract.layout import Z
from sitl.contract.modes import Mode
from sitl.model.battery import B_CURRENT_A, B_ENERGY_J, B_USED_C, B_VOLTAGE_V, cell_ocv
from sitl.model.config import BatteryParams, load_config
from sitl.reference.trajectories import Hover
from sitl.sim import offline as sim


def _hover(config, seconds=30.0):
    x0 = np.zeros(12)
    x0[Z] = -2.0
    return sim.run(config, Hover(), seconds, initial_state=x0)


def test_hover_drains_at_the_momentum_theory_power():
    """Hovering, the energy drawn per second is the ideal induced power of two rotors each holding half the
    weight, T^1.5 / sqrt(2 rho pi r^2), over the efficiency (within 5 %), and the charge drawn is its
    integral of the current."""
    config = load_config(overrides={"noise": {"preset": "none"}})
    run = _hover(config)
    b = config.battery
    half_weight = config.vehicle.mass_kg * 9.81 / 2
    analytic_w = 2 * half_weight**1.5 / math.sqrt(2 * 1.225 * math.pi * b.rotor_radius_m**2) / b.efficiency
    late = run.t_s >= 10.0
    t, energy = run.t_s[late], run.battery[late, B_ENERGY_J]
    measured_w = (energy[-1] - energy[0]) / (t[-1] - t[0])
    assert measured_w == pytest.approx(analytic_w, rel=0.05)
    assert 90.0 < analytic_w < 105.0  # the 97 W the vehicle file's comment gives
    charge = np.sum(run.battery[:, B_CURRENT_A]) * config.timing.control_dt_s
    assert run.battery[-1, B_USED_C] == pytest.approx(charge, rel=1e-9)


def test_the_pack_sags_by_its_resistance_and_limits_the_thrust_by_its_voltage():
    config = load_config(overrides={"noise": {"preset": "none"}})
    run = _hover(config, 5.0)
    used, voltage, current = run.battery[-1, B_USED_C], run.battery[-1, B_VOLTAGE_V], run.battery[-1, B_CURRENT_A]
    soc = 1.0 - used / (config.battery.capacity_mah * 3.6)
    assert voltage == pytest.approx(3 * cell_ocv(soc) - current * config.battery.internal_resistance_ohm, rel=1e-6)
    # The thrust limit follows (V / 3.7 V per cell)^2: a nearly empty pack cannot hold a payload's climb.
    ap = new_autopilot(1, replace(config, battery=replace(config.battery, charge_start=0.03)))
    ap.params.battery_low = ap.params.battery_critical = ap.params.battery_emergency = 0.0  # or it may not arm
    full = new_autopilot(1, config)
    for a in (ap, full):
        assert a.arm().accepted
        a.takeoff(2.0)
        run_for(a, 1.0)
    for a in (ap, full):
        expected = a.vehicle.thrust_max_n * (a.vehicle.battery_voltage_v / (3 * 3.7)) ** 2
        assert a.vehicle.thrust_limit_n == pytest.approx(expected, rel=1e-9)
    assert ap.vehicle.thrust_limit_n < 0.8 * full.vehicle.thrust_limit_n


def test_an_endless_battery_keeps_its_full_voltage_and_draws_nothing():
    config = load_config(overrides={"noise": {"preset": "none"}, "battery": {"enabled": False}})
    run = _hover(config, 5.0)
    assert np.all(run.battery[:, B_USED_C] == 0.0) and np.all(run.battery[:, B_VOLTAGE_V] == 3 * 4.2)
    assert np.all(run.battery[run.t_s >= 3.0, B_CURRENT_A] > 7.0)  # the power is still what the rotors need


def _low_battery_autopilot(action: int):
    config = load_config(overrides={"noise": {"preset": "none"},
                                    "battery": {"capacity_mah": 100.0, "charge_start": 0.25}})
    ap = new_autopilot(2, config)
    ap.params.low_battery_action = action
    ap.arm()
    ap.takeoff(2.0)
    return ap


@pytest.mark.parametrize(("action", "at_critical"), [(3, Mode.RTL), (2, Mode.LAND), (0, Mode.HOLD)])
def test_the_low_battery_failsafe_acts_at_its_thresholds(action, at_critical):
    """A 100 mAh pack (1 % per 0.4 s of hover): the warning comes at 15 % remaining, the critical level's
    action (COM_LOW_BAT_ACT) at 7 %, landing at 5 %, each at the tick the counted charge reaches it."""
    ap = _low_battery_autopilot(action)
    v = ap.vehicle
    per_tick = 12.0 * v.dt_s / 3.6 / 100.0  # the remaining charge one tick can take at most (12 A)
    seen = {}
    for _ in range(round(20.0 / v.dt_s)):
        before = len(ap.messages)
        ap.tick()
        for text in ap.messages[before:]:
            seen.setdefault(text.split(" (")[0], (v.battery_remaining, ap.mode))
        if "Emergency battery level" in seen or any("emergency" in k for k in seen):
            break
    low = seen["Low battery level"]
    assert 0.15 - per_tick < low[0] <= 0.15
    critical = next(value for key, value in seen.items() if "ritical battery level" in key)
    assert 0.07 - per_tick < critical[0] <= 0.07 and critical[1] is at_critical
    emergency = next(value for key, value in seen.items() if "mergency battery level" in key)
    assert 0.05 - per_tick < emergency[0] <= 0.05
    assert emergency[1] is (Mode.HOLD if action == 0 else Mode.LAND)


def test_battery_parameters_change_the_pack_and_the_thresholds_live():
    ap = new_autopilot(3, load_config(overrides={"noise": {"preset": "none"}}))
    table = ParameterTable(ap, sysid=1)
    ap.arm()
    ap.takeoff(2.0)
    assert run_until(ap, lambda: ap.mode is Mode.HOLD, 20.0)
    table.set("BAT1_CAPACITY", 200.0)
    assert ap.vehicle.config.battery.capacity_mah == 200.0
    used = ap.vehicle.battery_used_mah
    assert ap.vehicle.battery_remaining == pytest.approx(1.0 - used / 200.0)
    table.set("SIM_BAT_ENABLE", 0)
    run_for(ap, 1.0)
    assert ap.vehicle.battery_used_mah == used and ap.vehicle.battery_remaining == 1.0
    table.set("SIM_BAT_MIN_PCT", 50.0)
    assert ap.vehicle.config.battery == BatteryParams(enabled=False, capacity_mah=200.0, min_charge=0.5)
    assert table.value("BAT1_N_CELLS") == 3.0 and table.value("COM_LOW_BAT_ACT") == 3.0


def test_a_battery_at_its_low_threshold_refuses_arming_saying_so():
    """PX4's battery check: at or below BAT_LOW_THR the vehicle does not arm."""
    config = load_config(overrides={"battery": {"charge_start": 0.1}})
    ap = new_autopilot(1, config)
    assert ap.params.battery_low > 0.1
    outcome = ap.arm()
    assert not outcome.accepted and outcome.message == "Arming denied: battery low (10 %)" and not ap.armed
    ap.params.battery_low = 0.05
    assert ap.arm().accepted
