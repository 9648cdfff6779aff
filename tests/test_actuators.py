import numpy as np
import pytest

from sitl.contract.status_bits import SAT_ROTOR_SPEED, SAT_TILT_ANGLE, SAT_TILT_RATE
from sitl.model.actuators import rotor_commands, virtual_inputs
from sitl.model.config import ActuatorLimits
from sitl.model.dynamics import plant_row


@pytest.fixture
def p(default_config):
    c = default_config
    return plant_row(c.vehicle, c.actuators, c.noise)


def test_mixing_is_eqs_38_to_41():
    omega, tilt, ct = np.array([6.0, 5.0]), np.array([0.1, -0.2]), 0.1222
    fr, fl = ct * 36.0, ct * 25.0
    expected = [fr * np.cos(0.1) + fl * np.cos(-0.2), fr * np.cos(0.1) - fl * np.cos(-0.2),
                fr * np.sin(0.1) + fl * np.sin(-0.2), fr * np.sin(0.1) - fl * np.sin(-0.2)]
    assert np.allclose(virtual_inputs(omega, tilt, ct), expected)


def test_inverse_round_trips_inside_the_limits(p):
    u = np.array([7.11, 0.3, 0.05, -0.02])
    omega, tilt, flags = rotor_commands(u, p)
    assert flags == 0
    assert np.allclose(virtual_inputs(omega, tilt, p[7]), u)
    assert omega == pytest.approx(np.sqrt([(7.11 + 0.3) / 2 / 0.1222, (7.11 - 0.3) / 2 / 0.1222]), rel=1e-3)


def test_hover_rotor_speed(p):
    omega, tilt, flags = rotor_commands(np.array([0.725 * 9.81, 0, 0, 0]), p)
    assert omega == pytest.approx([np.sqrt(0.725 * 9.81 / 2 / 0.1222)] * 2)
    assert np.allclose(tilt, 0.0) and flags == 0


def test_too_much_thrust_is_clipped_and_reported_keeping_roll(p):
    u = np.array([40.0, 2.0, 0.0, 0.0])
    omega, tilt, flags = rotor_commands(u, p)
    assert flags & SAT_ROTOR_SPEED
    applied = virtual_inputs(omega, tilt, p[7])
    assert applied[0] < 40.0
    assert omega.max() == pytest.approx(9.0)
    assert applied[1] == pytest.approx(2.0)


def test_negative_thrust_is_clipped_and_reported(p):
    omega, tilt, flags = rotor_commands(np.array([-3.0, 0, 0, 0]), p)
    assert flags & SAT_ROTOR_SPEED and np.all(omega == 0.0)


def test_tilt_beyond_servo_travel_is_clipped_and_reported(p):
    omega, tilt, flags = rotor_commands(np.array([7.0, 0.0, 7.0, 0.0]), p)
    assert flags & SAT_TILT_ANGLE
    assert np.allclose(tilt, 0.5236)


def test_servo_rate_limit(default_config):
    c = default_config
    p = plant_row(c.vehicle, ActuatorLimits(tilt_rate_max_rad_s=1.0), c.noise)
    _, tilt, flags = rotor_commands(np.array([7.0, 0.0, 1.0, 0.0]), p, tilt_prev=np.zeros(2), dt=0.01)
    assert flags & SAT_TILT_RATE
    assert np.allclose(tilt, 0.01)
