"""Injected failures (MAV_CMD_INJECT_FAILURE, as PX4 SITL takes it) and the sensor monitor that finds them.

A failure changes what a sensor delivers or what an actuator does, inside the shared closed loop; nothing
downstream reads the failure itself. The estimator sees the bad measurement (or none), the monitor judges
each sensor from what it delivers, and the health bits (:data:`F_HEALTH`) that SYS_STATUS reports and the
failsafes act on come from that judgement alone.

**Sensors.** The vehicle measures its full state (a navigation solution, ``C = I``); each channel comes
from one sensor (:data:`SENSOR_OF_STATE`): the GPS gives x, y and the three velocities, the barometer z,
the accelerometer roll and pitch, the magnetometer yaw, the gyro the three rates. Per sensor:

- ``OFF``: no data; the estimator goes without (its prediction stands in), the LQR keeps the last value;
- ``STUCK``: the value at the moment of injection, repeated;
- ``GARBAGE``: zero-mean noise of :data:`GARBAGE_STD` (50 m, 20 m/s, pi rad, 1000 rad/s);
- ``WRONG``: offset by :data:`WRONG_OFFSET`, beyond the gate (the GPS's position 5 m north and east with
  its velocities right, as a shifted fix; the barometer 2 m; the accelerometer's angles and the
  magnetometer 1 rad; the gyro 200 rad/s): an offset inside the gate would pass as noise;
- ``INTERMITTENT``: off for the second half of every second of sim time (the GPS only, here).

The monitor, per sensor, every tick, counts evidence: no data, or a value beyond the innovation gate
(:data:`GATE`, or 10 of the sensor's own standard deviations if that is larger) from the filter's
prediction, which the flight filter then also refuses (for the LQR: from the last value, which it cannot
refuse). The count rises by one on such a tick and falls by one on a clean one, so that garbage which
now and then lands inside the gate is still found; :data:`UNHEALTHY_S` of it makes the sensor unhealthy,
and so do values that repeat exactly for that long although the sensor is noisy (a sensor without noise
cannot be seen to stick); it is healthy again after :data:`RECOVER_S` without evidence, so that an
intermittent one stays unhealthy. A sensor refused for :data:`RESET_S` on end while its values agree
with each other (a steady offset, not garbage) is believed again: the filter resets onto it, as PX4's
EKF2 resets onto a GPS it has rejected for a while, and its evidence then drains away. A constant offset
(``WRONG``) passes an LQR's jump test after its first tick: only the filter's gate finds it.

**Actuators**, from their own telemetry (an ESC reports its rotor's speed, a servo its angle), so their
health bits follow at once. A rotor ``OFF`` gives no thrust; ``WRONG`` (degraded) gives
:data:`DEGRADED_THRUST` of what it is asked for. A tilt servo ``STUCK`` holds the angle it had;
``SLOW`` turns at :data:`SLOW_SERVO_RAD_S` at most.

``OK`` clears a failure; a sensor's health bit returns once it has delivered clean values for
:data:`RECOVER_S`, an actuator's at once.
"""

from __future__ import annotations

import numpy as np

from sitl.contract.failure_units import (  # noqa: F401 - the units and types are this module's vocabulary too
    MOTOR_TYPES,
    N_SENSORS,
    N_UNITS,
    SENSOR_TYPES,
    SERVO_TYPES,
    TYPE_DELAYED,
    TYPE_GARBAGE,
    TYPE_INTERMITTENT,
    TYPE_OFF,
    TYPE_OK,
    TYPE_SLOW,
    TYPE_STUCK,
    TYPE_WRONG,
    U_ACCEL,
    U_BARO,
    U_GPS,
    U_GYRO,
    U_MAG,
    U_MOTOR_LEFT,
    U_MOTOR_RIGHT,
    U_SERVO_LEFT,
    U_SERVO_RIGHT,
)
from sitl.contract.layout import N_STATES, YAW
from sitl.jit import kernel
from sitl.model.frames import wrap_angle
from sitl.model.sensors import normal_pair

SENSOR_OF_STATE = np.array([U_GPS, U_GPS, U_GPS, U_GPS, U_BARO, U_GPS, U_ACCEL, U_GYRO, U_ACCEL, U_GYRO, U_MAG, U_GYRO],
                           dtype=np.int64)
GARBAGE_STD = np.array([50.0, 20.0, 50.0, 20.0, 50.0, 20.0, np.pi, 1000.0, np.pi, 1000.0, np.pi, 1000.0])
WRONG_OFFSET = np.array([5.0, 0.0, 5.0, 0.0, 2.0, 0.0, 1.0, 200.0, 1.0, 200.0, 1.0, 200.0])
GATE = np.array([1.0, 2.0, 1.0, 2.0, 1.0, 2.0, 0.5, 100.0, 0.5, 100.0, 0.5, 100.0])
"""Innovation gates [m, m/s, rad, rad/s] per state, in the state order: about ten times the largest
innovation of a healthy flight into the circle over MAVLink with the unknown payload (0.09-0.22 m and m/s,
0.09 rad, and 24 rad/s on the rates: the filter's model has a sixth of the pitch inertia). A tighter rate
gate refused the gyro in that transient, the attitude drifted and the accelerometer was refused in turn."""
GATE_SIGMAS = 10.0
RATIO_CAP = 1e6
"""The largest test ratio kept (an infinite or undefined innovation, from a broken prediction, reads as this)."""
UNHEALTHY_S = 0.2
RECOVER_S = 1.0
"""An unhealthy sensor is healthy again after this long without evidence (so an intermittent one stays
unhealthy instead of flapping)."""
RESET_S = 1.0
"""A sensor the filter has refused this long on end, its values agreeing with each other, is believed again."""
INTERMITTENT_PERIOD_S = 1.0
DEGRADED_THRUST = 0.5
SLOW_SERVO_RAD_S = 0.5

# The fault state (float64): each unit's failure type, the stuck values, the last delivered measurement,
# the monitor's counters (ticks), the health bits (bit k: unit k unhealthy), a clock, the stuck servo angles,
# each channel's test ratio, the IMU's vibration metrics and clipping counts, and what the IMU metrics
# compare with (the last tick's velocity, delta velocity and delta angle, and whether there is one).
F_TYPE = 0
F_STUCK = F_TYPE + N_UNITS
F_STUCK_SET = F_STUCK + N_STATES
F_HELD = F_STUCK_SET + N_SENSORS
F_BAD = F_HELD + N_STATES
F_SAME = F_BAD + N_SENSORS
F_STEADY = F_SAME + N_SENSORS
F_CLEAN = F_STEADY + N_SENSORS
F_HEALTH = F_CLEAN + N_SENSORS
F_TICK = F_HEALTH + 1
F_SERVO = F_TICK + 1
F_SERVO_SET = F_SERVO + 2
F_RATIO = F_SERVO_SET + 2
F_VIBRATION = F_RATIO + N_STATES
F_CLIPPING = F_VIBRATION + 3
F_IMU_LAST = F_CLIPPING + 3
F_DELTA_VELOCITY = F_IMU_LAST + 3
F_IMU_PRIMED = F_IMU_LAST + 9
FAULT_STATE_SIZE = F_IMU_PRIMED + 1


def new_fault_state() -> np.ndarray:
    """No failure, every sensor healthy."""
    return np.zeros(FAULT_STATE_SIZE)


def set_failure(f: np.ndarray, unit: int, failure_type: int) -> None:
    """Inject (or, with TYPE_OK, clear) a failure; its snapshot (stuck values) is taken at the next tick."""
    f[F_TYPE + unit] = failure_type
    if unit < N_SENSORS:
        f[F_STUCK_SET + unit] = 0.0
    elif unit >= U_SERVO_RIGHT:
        f[F_SERVO_SET + unit - U_SERVO_RIGHT] = 0.0


@kernel
def sensor_faults(f, y, missing, rng, i, dt):
    """Apply the sensors' failures to the measurement ``y`` (12,) in place; ``missing`` (12,) gets 1 where a
    channel delivered nothing (it then holds the last delivered value)."""
    tick = f[F_TICK]
    f[F_TICK] = tick + 1.0
    for k in range(N_STATES):
        missing[k] = 0.0
    failed = False
    for unit in range(N_SENSORS):
        if f[F_TYPE + unit] != TYPE_OK:
            failed = True
    if not failed:  # the usual tick: nothing injected, every measurement delivered as it is
        return
    off_half = (tick * dt) % INTERMITTENT_PERIOD_S >= 0.5 * INTERMITTENT_PERIOD_S
    pending = -1.0
    for k in range(N_STATES):
        unit = SENSOR_OF_STATE[k]
        kind = f[F_TYPE + unit]
        if kind == TYPE_OK:
            continue
        if kind == TYPE_OFF or (kind == TYPE_INTERMITTENT and off_half):
            missing[k] = 1.0
            y[k] = f[F_HELD + k]
        elif kind == TYPE_STUCK:
            if f[F_STUCK_SET + unit] == 0.0:
                for j in range(N_STATES):
                    if SENSOR_OF_STATE[j] == unit:
                        f[F_STUCK + j] = f[F_HELD + j]
            y[k] = f[F_STUCK + k]
        elif kind == TYPE_GARBAGE:
            if pending < 0.0:
                first, second = normal_pair(rng, i)
                y[k] = GARBAGE_STD[k] * first
                pending = second
            else:
                y[k] = GARBAGE_STD[k] * pending
                pending = -1.0
        elif kind == TYPE_WRONG:
            y[k] += WRONG_OFFSET[k]
    for unit in range(N_SENSORS):
        if f[F_TYPE + unit] == TYPE_STUCK:
            f[F_STUCK_SET + unit] = 1.0


@kernel
def sensor_monitor(f, y, reference, missing, std, dt, refuse):
    """Judge each sensor from what it delivered this tick (see the module docstring); update the health bits.

    ``reference`` is the filter's prediction (``refuse`` True: a channel beyond the gate is refused, its
    ``missing`` set; a sensor refused for :data:`RESET_S` while delivering data is believed again, the
    prediction reset onto it) or, without a filter, the last delivered value. Then the delivered values
    are kept.

    Each delivered channel's test ratio, ``(innovation / gate)^2`` (above 1: beyond the gate), is kept at
    :data:`F_RATIO` (0 for a channel without data), as PX4's EKF2 reports its innovation test ratios.

    One pass over the channels gathers, per sensor, bit ``unit`` of five masks: a channel without data, one
    beyond the gate from ``reference``, one that jumped beyond it from the last value, one that moved at
    all, and one whose sensor is noisy (a sensor is "the same" when it delivered all its channels and none
    moved).
    """
    no_data, beyond, jumped, moved, noisy = 0, 0, 0, 0, 0
    for k in range(N_STATES):
        bit = 1 << SENSOR_OF_STATE[k]
        if missing[k] != 0.0:
            no_data |= bit
            f[F_RATIO + k] = 0.0
            continue
        gate = max(GATE[k], GATE_SIGMAS * std[k])
        d, step = y[k] - reference[k], y[k] - f[F_HELD + k]
        if k == YAW:
            d, step = wrap_angle(d), wrap_angle(step)
        ratio = (d / gate) * (d / gate)
        f[F_RATIO + k] = ratio if ratio <= RATIO_CAP else RATIO_CAP  # a broken prediction: far beyond, finite
        if abs(d) > gate:
            beyond |= bit
        if abs(step) > gate:
            jumped |= bit
        if step != 0.0:
            moved |= bit
        if std[k] > 0.0:
            noisy |= bit
    limit = max(1.0, UNHEALTHY_S / dt)
    reset = max(1.0, RESET_S / dt)
    recover = max(1.0, RECOVER_S / dt)
    was = int(f[F_HEALTH])
    health = 0
    for unit in range(N_SENSORS):
        bit = 1 << unit
        bad = (no_data | beyond) & bit != 0
        same = (no_data | moved) & bit == 0 and noisy & bit != 0
        steady = beyond & bit != 0 and (jumped | no_data) & bit == 0
        f[F_BAD + unit] = f[F_BAD + unit] + 1.0 if bad else max(f[F_BAD + unit] - 1.0, 0.0)
        f[F_SAME + unit] = f[F_SAME + unit] + 1.0 if same else 0.0
        f[F_STEADY + unit] = f[F_STEADY + unit] + 1.0 if steady else 0.0
        f[F_CLEAN + unit] = 0.0 if (bad or same) else f[F_CLEAN + unit] + 1.0
        if refuse and beyond & bit:
            if f[F_STEADY + unit] >= reset:  # refused long enough, and consistent: believed again
                for k in range(N_STATES):
                    if SENSOR_OF_STATE[k] == unit:
                        reference[k] = y[k]
                f[F_STEADY + unit] = 0.0
            else:
                for k in range(N_STATES):
                    if SENSOR_OF_STATE[k] == unit:
                        missing[k] = 1.0
        if f[F_BAD + unit] >= limit or f[F_SAME + unit] >= limit:
            health |= bit
        elif was & bit and f[F_CLEAN + unit] < recover:
            health |= bit  # still unhealthy until it has been clean for RECOVER_S
    for unit in range(N_SENSORS, N_UNITS):
        if f[F_TYPE + unit] != TYPE_OK:
            health |= 1 << unit
    f[F_HEALTH] = health
    for k in range(N_STATES):
        f[F_HELD + k] = y[k]


VIBRATION_WEIGHT = 0.01
"""Weight of each new sample in the IMU's vibration metrics (first-order low-pass; PX4's vehicle_imu uses the
same, per integrated IMU sample)."""
CLIP_M_S2 = 16.0 * 9.80665
"""The accelerometer's range per axis [m/s^2] (16 g, as PX4 SITL's simulated one): beyond it a sample clips."""


@kernel
def imu_monitor(f, x, y, g, dt):
    """The IMU's own status after a control period, as PX4's ``vehicle_imu_status`` reports it.

    The accelerometer integrates the specific force over the period: its delta velocity is the change of
    the true velocity less gravity's part (thrust, drag, the ground's reaction and any process disturbance,
    whatever made the velocity change), in the body frame of the roll and pitch the accelerometer itself
    delivers this tick (``y``: their noise, or a failure, shows in its reading as on a real one; the heading
    is the true one, which an accelerometer cannot sense). It is kept at ``F_IMU_LAST + 3`` (what the IMU
    messages report, :attr:`sitl.sim.vehicle.Vehicle.specific_force`). The gyro's delta angle is its measured rates
    (``y``, with their noise and any failure) times ``dt``. From one sample to the next (weight
    :data:`VIBRATION_WEIGHT`) the metrics low-pass ``|dv - dv_prev|`` (accelerometer vibration [m/s]),
    ``|da - da_prev|`` (gyro vibration [rad]) and ``|da x da_prev|`` (coning [rad^2]) into
    :data:`F_VIBRATION` (coning, gyro, accelerometer: VIBRATION's x, y, z as PX4 fills them); an axis whose
    specific force exceeds :data:`CLIP_M_S2` adds one to its count at :data:`F_CLIPPING`.
    """
    last, primed = F_IMU_LAST, f[F_IMU_PRIMED]  # last + 3: F_DELTA_VELOCITY
    a0, a1, a2 = y[7] * dt, y[9] * dt, y[11] * dt
    w = VIBRATION_WEIGHT
    if primed >= 1.0:  # the last velocity and delta angle are known: a delta velocity and the gyro's metrics
        sphi, cphi = np.sin(y[6]), np.cos(y[6])
        sth, cth = np.sin(y[8]), np.cos(y[8])
        spsi, cpsi = np.sin(x[10]), np.cos(x[10])
        n0, n1, n2 = x[1] - f[last], x[3] - f[last + 1], x[5] - f[last + 2] - g * dt
        # NED to body (FRD) for ZYX Euler angles: the transpose of the body-to-NED rotation.
        b0 = cth * cpsi * n0 + cth * spsi * n1 - sth * n2
        b1 = (sphi * sth * cpsi - cphi * spsi) * n0 + (sphi * sth * spsi + cphi * cpsi) * n1 + sphi * cth * n2
        b2 = (cphi * sth * cpsi + sphi * spsi) * n0 + (cphi * sth * spsi - sphi * cpsi) * n1 + cphi * cth * n2
        q0, q1, q2 = f[last + 6], f[last + 7], f[last + 8]
        c0, c1, c2 = a1 * q2 - a2 * q1, a2 * q0 - a0 * q2, a0 * q1 - a1 * q0
        coning = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        gyro = np.sqrt((a0 - q0) ** 2 + (a1 - q1) ** 2 + (a2 - q2) ** 2)
        f[F_VIBRATION] += w * (coning - f[F_VIBRATION])
        f[F_VIBRATION + 1] += w * (gyro - f[F_VIBRATION + 1])
        if primed >= 2.0:  # and the last delta velocity
            p0, p1, p2 = f[last + 3], f[last + 4], f[last + 5]
            accel = np.sqrt((b0 - p0) ** 2 + (b1 - p1) ** 2 + (b2 - p2) ** 2)
            f[F_VIBRATION + 2] += w * (accel - f[F_VIBRATION + 2])
        limit = CLIP_M_S2 * dt
        if abs(b0) > limit:
            f[F_CLIPPING] += 1.0
        if abs(b1) > limit:
            f[F_CLIPPING + 1] += 1.0
        if abs(b2) > limit:
            f[F_CLIPPING + 2] += 1.0
        f[last + 3], f[last + 4], f[last + 5] = b0, b1, b2
    f[last], f[last + 1], f[last + 2] = x[1], x[3], x[5]
    f[last + 6], f[last + 7], f[last + 8] = a0, a1, a2
    f[F_IMU_PRIMED] = min(primed + 1.0, 2.0)


@kernel
def _rotor_fault(f, r, vertical, horizontal, tilt_prev, dt):
    """Rotor ``r`` (0 right, 1 left) with its rotor's and servo's failures: its thrust vector and angle."""
    thrust = np.sqrt(vertical * vertical + horizontal * horizontal)
    angle = np.arctan2(horizontal, vertical) if thrust > 0.0 else tilt_prev
    servo = f[F_TYPE + U_SERVO_RIGHT + r]
    if servo == TYPE_STUCK:
        if f[F_SERVO_SET + r] == 0.0:
            f[F_SERVO + r] = tilt_prev
            f[F_SERVO_SET + r] = 1.0
        angle = f[F_SERVO + r]
    elif servo == TYPE_SLOW:
        step = SLOW_SERVO_RAD_S * dt
        angle = min(max(angle, tilt_prev - step), tilt_prev + step)
    motor = f[F_TYPE + U_MOTOR_RIGHT + r]
    if motor == TYPE_OFF:
        thrust = 0.0
    elif motor == TYPE_WRONG:
        thrust *= DEGRADED_THRUST
    return thrust * np.cos(angle), thrust * np.sin(angle), angle


@kernel
def actuator_faults(f, u, tilt_prev, dt, tilts):
    """Apply the rotors' and servos' failures to the applied inputs ``u`` (u1..u4, in place) and to the servo
    angles ``tilts`` (2,: right, left) the rotors really have. Without one, nothing is touched."""
    failed = False
    for unit in range(N_SENSORS, N_UNITS):
        if f[F_TYPE + unit] != TYPE_OK:
            failed = True
    if not failed:
        return
    vr, hr, tilts[0] = _rotor_fault(f, 0, 0.5 * (u[0] + u[1]), 0.5 * (u[2] + u[3]), tilt_prev[0], dt)
    vl, hl, tilts[1] = _rotor_fault(f, 1, 0.5 * (u[0] - u[1]), 0.5 * (u[2] - u[3]), tilt_prev[1], dt)
    u[0], u[1] = vr + vl, vr - vl
    u[2], u[3] = hr + hl, hr - hl
