"""The nonlinear bicopter model (paper eq. 3w44), its RK4 step and ground contact: the only copy.

The model is printed in NED (see :mod:`sitl.model.frames`)::

    x_ddot     = -(s_phi s_psi + c_phi s_theta c_psi) u1 / m - c_theta c_psi u3 / m
    y_ddot     = -(-s_phi c_psi + c_phi s_theta s_psi) u1 / m + c_theta s_psi u3 / m
    z_ddot     = g - c_phi c_theta u1 / m - s_theta u3 / m
    phi_ddot   = L / Ixx u2,   theta_ddot = h / Iyy u3,   psi_ddot = L / Izz u4

kept exactly as printed, including its simplifications: the rotational part is three decoupled double
integrators in the Euler angles (no gyroscopic or kinematic coupling), and the u3 terms have the signs
the paper gives them. One force is ours: aerodynamic drag on the velocity relative to the air,
``-1/2 rho C_D A |v - w| (v - w) / m`` on the three velocity derivatives (:attr:`VehicleParams.drag_area_m2`;
0 in paper mode, whose model has none), with the air's velocity ``w`` of this control period written into
the plant row by :mod:`sitl.model.wind`. Functions here are numba-compiled and work in place on float64
arrays so that the per-tick path allocates nothing; :func:`state_derivative` is the NumPy-facing wrapper.

The plant row ``p`` (see :func:`plant_row`) carries the vehicle's parameters, its actuator limits and
its noise levels, so that a batch can give every vehicle its own.
"""

from __future__ import annotations

import numpy as np

from sitl.contract.layout import N_STATES, PITCH, ROLL, VX, VY, VZ, YAW, Z
from sitl.contract.status_bits import FLAG_CRASHED, FLAG_LANDED
from sitl.jit import kernel
from sitl.model.config import ActuatorLimits, BatteryParams, NoiseParams, VehicleParams, WindParams

# Plant row layout.
P_MASS, P_G, P_H, P_L, P_IXX, P_IYY, P_IZZ, P_CT = range(8)
P_THRUST_MAX, P_THRUST_MIN, P_TILT_MAX, P_TILT_RATE = range(8, 12)  # rotor thrust range C_T Omega^2 [N]
P_SENSOR_STD = 12  # 12 entries
P_PROCESS_STD = 24  # 12 entries
P_INV_MASS, P_ROLL_GAIN, P_PITCH_GAIN, P_YAW_GAIN = range(36, 40)  # derived: 1/m, L/Ixx, h/Iyy, L/Izz
P_GROUND = 40  # 1: the ground plane z = 0 is there, 0: no ground
P_DRAG = 41  # 1/2 rho C_D A [kg/m]
P_AIR = 42  # 3 entries: the air's velocity this control period, NED [m/s] (written by sitl.model.wind.air_step)
P_WIND = 45  # 3 entries: the steady wind, the air's velocity NED [m/s]
P_GUST = 48  # 3 entries: the gust's amplitude, NED [m/s]
P_GUST_START, P_GUST_RISE, P_GUST_HOLD, P_W20 = range(51, 55)  # [s], [s], [s], Dryden's W20 [m/s]
# The battery (sitl.model.battery): on (1) or endless (0), cells, capacity [C], resistance [ohm], the lowest
# charge (fraction), the induced-power factor 1 / (efficiency sqrt(2 rho A)) [W / N^1.5], and the rotor thrust
# limit at the pack's nominal voltage (P_THRUST_MAX above follows the battery's voltage, tick by tick).
P_BAT_ON, P_BAT_CELLS, P_BAT_CAPACITY, P_BAT_R, P_BAT_MIN, P_POWER_K, P_THRUST_MAX_NOMINAL = range(55, 62)
PLANT_ROW_SIZE = 62

# Ground contact and divergence. The ground is the plane z = 0 (home altitude).
CRASH_SPEED_M_S = 3.0
"""Touching down faster than this, or tilted more than CRASH_TILT_RAD, is a crash."""
CRASH_TILT_RAD = 1.0
DIVERGED_POSITION_M = 1.0e6
DIVERGED_SPEED_M_S = 1.0e5
DIVERGED_ANGLE_RAD = 1.0e4
DIVERGED_RATE_RAD_S = 1.0e6



def plant_row(vehicle: VehicleParams, limits: ActuatorLimits, noise: NoiseParams,
              wind: WindParams | None = None, battery: BatteryParams | None = None) -> np.ndarray:
    """Pack one vehicle's parameters, actuator limits, noise levels, air (None: still) and battery (None: the
    default pack, endless) for the compiled loop."""
    wind = WindParams() if wind is None else wind
    battery = BatteryParams(enabled=False) if battery is None else battery
    row = np.zeros(PLANT_ROW_SIZE)
    row[:8] = (
        vehicle.mass_kg, vehicle.gravity_m_s2, vehicle.rotor_height_m, vehicle.arm_length_m,
        vehicle.ixx_kg_m2, vehicle.iyy_kg_m2, vehicle.izz_kg_m2, vehicle.thrust_coefficient,
    )
    ct = vehicle.thrust_coefficient
    row[8:12] = (ct * limits.rotor_speed_max**2, ct * limits.rotor_speed_min**2, limits.tilt_max_rad,
                 limits.tilt_rate_max_rad_s)
    row[P_SENSOR_STD:P_SENSOR_STD + N_STATES] = noise.sensor_std()
    row[P_PROCESS_STD:P_PROCESS_STD + N_STATES] = noise.process_std()
    row[P_INV_MASS] = 1.0 / vehicle.mass_kg
    row[P_ROLL_GAIN] = vehicle.arm_length_m / vehicle.ixx_kg_m2
    row[P_PITCH_GAIN] = vehicle.rotor_height_m / vehicle.iyy_kg_m2
    row[P_YAW_GAIN] = vehicle.arm_length_m / vehicle.izz_kg_m2
    row[P_GROUND] = 1.0 if vehicle.ground_contact else 0.0
    row[P_DRAG] = 0.5 * wind.air_density_kg_m3 * vehicle.drag_area_m2
    row[P_WIND:P_WIND + 3] = wind.steady_ned_m_s
    row[P_AIR:P_AIR + 3] = wind.steady_ned_m_s  # until the first tick's air_step
    row[P_GUST:P_GUST + 3] = wind.gust_ned_m_s
    row[P_GUST_START], row[P_GUST_RISE], row[P_GUST_HOLD] = wind.gust_start_s, wind.gust_rise_s, wind.gust_hold_s
    row[P_W20] = wind.turbulence_w20_m_s
    row[P_BAT_ON] = 1.0 if battery.enabled else 0.0
    row[P_BAT_CELLS] = battery.cells
    row[P_BAT_CAPACITY] = battery.capacity_mah * 3.6
    row[P_BAT_R] = battery.internal_resistance_ohm
    row[P_BAT_MIN] = battery.min_charge
    disk_m2 = np.pi * battery.rotor_radius_m**2
    row[P_POWER_K] = 1.0 / (battery.efficiency * np.sqrt(2.0 * wind.air_density_kg_m3 * disk_m2))
    row[P_THRUST_MAX_NOMINAL] = row[P_THRUST_MAX]
    return row


@kernel
def derivative(x, u, disturbance, p, out):
    """Write ``dx/dt`` of eq. (3w44) plus a state-derivative ``disturbance`` into ``out``."""
    sphi, cphi = np.sin(x[6]), np.cos(x[6])
    sth, cth = np.sin(x[8]), np.cos(x[8])
    spsi, cpsi = np.sin(x[10]), np.cos(x[10])
    thrust = u[0] * p[P_INV_MASS]
    tilt_force = u[2] * p[P_INV_MASS]
    out[0] = x[1]
    out[1] = -(sphi * spsi + cphi * sth * cpsi) * thrust - cth * cpsi * tilt_force
    out[2] = x[3]
    out[3] = -(-sphi * cpsi + cphi * sth * spsi) * thrust + cth * spsi * tilt_force
    out[4] = x[5]
    out[5] = p[P_G] - cphi * cth * thrust - sth * tilt_force
    out[6] = x[7]
    out[7] = p[P_ROLL_GAIN] * u[1]
    out[8] = x[9]
    out[9] = p[P_PITCH_GAIN] * u[2]
    out[10] = x[11]
    out[11] = p[P_YAW_GAIN] * u[3]
    if p[P_DRAG] != 0.0:
        rx, ry, rz = x[1] - p[P_AIR], x[3] - p[P_AIR + 1], x[5] - p[P_AIR + 2]
        k = p[P_DRAG] * p[P_INV_MASS] * np.sqrt(rx * rx + ry * ry + rz * rz)
        out[1] -= k * rx
        out[3] -= k * ry
        out[5] -= k * rz
    for i in range(N_STATES):
        out[i] += disturbance[i]


@kernel
def _is_diverged(x):
    for i in range(N_STATES):
        if not np.isfinite(x[i]):
            return True
    for i in (0, 2, 4):
        if abs(x[i]) > DIVERGED_POSITION_M or abs(x[i + 1]) > DIVERGED_SPEED_M_S:
            return True
    for i in (6, 8, 10):  # noqa: SIM110 (numba compiles no generator expressions)
        if abs(x[i]) > DIVERGED_ANGLE_RAD or abs(x[i + 1]) > DIVERGED_RATE_RAD_S:
            return True
    return False


@kernel
def ground_contact(x, u, p):
    """Keep the vehicle on or above the ground plane; return contact flags.

    Below the ground the vehicle is put back on it. Touching down faster than ``CRASH_SPEED_M_S`` or
    tilted beyond ``CRASH_TILT_RAD`` is a crash. On the ground with thrust not exceeding weight the
    vehicle is landed: it rests level on its skids (velocities, roll, pitch and rates zero; x, y and
    yaw kept). Without a ground (``p[P_GROUND]`` 0) nothing happens.
    """
    if x[Z] < 0.0 or p[P_GROUND] == 0.0:
        return 0
    flags = 0
    if x[VZ] > CRASH_SPEED_M_S or abs(x[ROLL]) > CRASH_TILT_RAD or abs(x[PITCH]) > CRASH_TILT_RAD:
        flags |= FLAG_CRASHED
    x[Z] = 0.0
    if x[VZ] > 0.0:
        x[VZ] = 0.0
    lift = np.cos(x[ROLL]) * np.cos(x[PITCH]) * u[0] * p[P_INV_MASS]
    if lift <= p[P_G]:
        flags |= FLAG_LANDED
        x[VX] = 0.0
        x[VY] = 0.0
        x[VZ] = 0.0
        x[ROLL] = 0.0
        x[PITCH] = 0.0
        x[ROLL + 1] = 0.0
        x[PITCH + 1] = 0.0
        x[YAW + 1] = 0.0
    return flags


@kernel
def rk4_step(x, u, disturbance, p, dt, work):
    """Advance ``x`` in place by one RK4 step of ``dt`` s with ``u`` held; return contact flags.

    ``work`` is a (5, 12) scratch array. A step that would leave finite, bounded values is rejected:
    the state keeps its last good value and the crash flag is returned, so the model never hands out
    NaN or inf.
    """
    k1, k2, k3, k4, xs = work[0], work[1], work[2], work[3], work[4]
    derivative(x, u, disturbance, p, k1)
    for i in range(N_STATES):
        xs[i] = x[i] + 0.5 * dt * k1[i]
    derivative(xs, u, disturbance, p, k2)
    for i in range(N_STATES):
        xs[i] = x[i] + 0.5 * dt * k2[i]
    derivative(xs, u, disturbance, p, k3)
    for i in range(N_STATES):
        xs[i] = x[i] + dt * k3[i]
    derivative(xs, u, disturbance, p, k4)
    for i in range(N_STATES):
        xs[i] = x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    if _is_diverged(xs):
        return FLAG_CRASHED
    for i in range(N_STATES):
        x[i] = xs[i]
    return ground_contact(x, u, p)


def state_derivative(x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``dx/dt`` of the nonlinear model for one state ``x`` (12,) and input ``u`` (4,)."""
    out = np.empty(N_STATES)
    derivative(np.asarray(x, float), np.asarray(u, float), np.zeros(N_STATES), np.asarray(p, float), out)
    return out
