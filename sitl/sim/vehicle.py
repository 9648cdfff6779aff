"""One simulated bicopter on sim time: the shared closed loop, motors, arming, payload.

The SITL owns one :class:`Vehicle` and calls :meth:`Vehicle.step` once per control period with the
reference its flight modes produce; the step is :func:`sitl.sim.tick.closed_loop_step`, the same function the
offline simulator runs. Disarmed, the motors are off and only the physics runs (the vehicle rests on
the ground, or falls if it was disarmed in the air).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sitl.contract.layout import N_INPUTS, N_STATES, REF_SIZE
from sitl.contract.status_bits import FLAG_CRASHED, FLAG_LANDED
from sitl.control.controller import (
    CF_ESTIMATOR,
    CF_FLAT,
    CF_LEARN,
    ControllerDesign,
    design,
    drag_feedforward,
    law_mass,
    reference_state,
)
from sitl.control.estimator import E_THRUST, N_DISTURBANCES, N_FILTER
from sitl.jit import kernel
from sitl.model.battery import B_CURRENT_A, B_ENERGY_J, B_USED_C, B_VOLTAGE_V, battery_step, new_battery_state
from sitl.model.config import BatteryParams, Payload, SimConfig, WindParams
from sitl.model.dynamics import (
    P_AIR,
    P_G,
    P_SENSOR_STD,
    P_THRUST_MAX,
    P_THRUST_MAX_NOMINAL,
    PLANT_ROW_SIZE,
    plant_row,
    rk4_step,
)
from sitl.model.failures import (
    F_CLIPPING,
    F_DELTA_VELOCITY,
    F_HEALTH,
    F_HELD,
    F_RATIO,
    F_TYPE,
    F_VIBRATION,
    imu_monitor,
    new_fault_state,
    sensor_faults,
    sensor_monitor,
    set_failure,
)
from sitl.model.sensors import AIR_STREAM, GROUND_STREAM, fill_normal, rng_states
from sitl.model.wind import air_step, new_air_state
from sitl.sim.tick import (
    B_CMD,
    B_MISSING,
    B_RK4,
    B_Y,
    BUFFER_ROWS,
    Noise,
    Plant,
    TickOutputs,
    VehicleState,
    closed_loop_step,
)


@kernel
def motors_off_step(plant, state, noise, zeros):
    """One control period with the motors off: the sensors, then physics (air, and a battery at rest);
    returns the contact flags.

    ``plant`` (:class:`~sitl.sim.tick.Plant`), ``state`` (:class:`~sitl.sim.tick.VehicleState`: its truth,
    air, battery, failures and scratch are used) and ``noise`` (:class:`~sitl.sim.tick.Noise`: the air's
    stream, and the ground sensors' in ``states``) as the closed-loop tick takes them; ``zeros`` (12,) stays
    zero: the inputs and the disturbance.

    The sensors deliver whatever the arming state, as on a real vehicle: the measurement (with its noise
    and any injected failure) goes to ``state.buf[B_Y]`` and the sensor monitor judges it, so that a sensor
    failed on the ground is unhealthy before anyone tries to arm. The estimator is not running (it aligns
    at arming), so the monitor compares each value with the last one delivered, as it does for the LQR.
    """
    p, x, work, dt_phys = plant.row, state.x, state.buf[B_RK4:], plant.dt_s
    dt = dt_phys * plant.substeps
    std = p[P_SENSOR_STD:P_SENSOR_STD + N_STATES]
    y, missing = state.buf[B_Y], state.buf[B_MISSING]
    fill_normal(noise.states, noise.index, std, y)
    for i in range(N_STATES):
        y[i] += x[i]
    sensor_faults(state.faults, y, missing, noise.states, noise.index, dt)
    sensor_monitor(state.faults, y, state.faults[F_HELD:F_HELD + N_STATES], missing, std, dt, False)
    zero_u = zeros[:N_INPUTS]
    battery_step(p, state.battery, zero_u, dt)
    air_step(p, state.air, noise.air, noise.index, dt, x)
    contact = 0
    for _ in range(plant.substeps):
        contact = rk4_step(x, zero_u, zeros, p, dt_phys, work)
        if contact & FLAG_CRASHED:
            break
    imu_monitor(state.faults, x, y, p[P_G], dt)
    return contact


WATCHED = FLAG_LANDED | FLAG_CRASHED
"""Status bits whose change ends a block of ticks: the autopilot acts on them at the tick they change."""


@kernel
def armed_block(plant, gains, refs, n, state, noise, status, out, limits, last_good):
    """Up to ``n`` control periods of the closed loop along ``refs[:n]``, as one call.

    After each tick the estimate is checked against ``limits`` (finite, and no larger in magnitude); a
    sane one is kept in ``last_good``. The block ends early after a tick whose estimate is not sane, which
    changed a :data:`WATCHED` bit or a health bit (:mod:`sitl.model.failures`). Returns (ticks run, status,
    estimate sane).
    """
    for i in range(n):
        before = status & WATCHED
        health = state.faults[F_HEALTH]
        status = closed_loop_step(plant, gains, refs[i], state, noise, status, out)
        estimate = out.estimate
        for j in range(estimate.shape[0]):
            if not abs(estimate[j]) <= limits[j]:
                return i + 1, status, False
        for j in range(estimate.shape[0]):
            last_good[j] = estimate[j]
        if status & WATCHED != before or state.faults[F_HEALTH] != health:
            return i + 1, status, True
    return n, status, True


@kernel
def motors_off_block(plant, state, noise, zeros, n, status):
    """Up to ``n`` control periods with the motors off (:func:`motors_off_step`); ends early after a tick that
    changed the contact flags or a health bit. Returns (ticks run, status)."""
    for i in range(n):
        health = state.faults[F_HEALTH]
        contact = motors_off_step(plant, state, noise, zeros)
        if contact != status or state.faults[F_HEALTH] != health:
            return i + 1, contact
    return n, status


MAX_BLOCK_TICKS = 256
"""Longest block of ticks run in one call (about a second at the default 250 Hz)."""
ESTIMATE_LIMITS = np.array([1e5, 200.0, 1e5, 200.0, 1e5, 200.0, 2 * np.pi, 200.0, 2 * np.pi, 200.0, 1e3, 200.0])
"""Bounds of a sane estimate (NED position [m], velocity [m/s], angles [rad], rates [rad/s])."""


class Vehicle:
    """The plant and the autopilot's inner loop of one vehicle, advanced in fixed control periods.

    Parameters
    ----------
    config : SimConfig
        Vehicle, limits, noise, timing and controller settings (flight mode for the SITL).
    seed : int, optional
        Noise seed (default ``config.noise.seed``).
    """

    def __init__(self, config: SimConfig, seed: int | None = None) -> None:
        self.config = config
        self.controller: ControllerDesign = design(config)
        self._gains = self.controller.gains()
        self.payload = config.payload
        self._plant = plant_row(config.plant, config.actuators, config.noise, config.wind, config.battery_flown)
        seed = config.noise.seed if seed is None else seed
        self._rng = rng_states([seed])
        self._rng_air = rng_states([seed], AIR_STREAM)
        self._rng_ground = rng_states([seed], GROUND_STREAM)
        self._air = new_air_state()
        self._battery = new_battery_state(self._plant, config.battery.charge_start)
        self._faults = new_fault_state()
        self.x = np.zeros(N_STATES)
        self._xp = np.zeros(N_FILTER)
        self._xh = np.zeros(N_FILTER)
        self._zi = np.zeros(3)
        self._estimate_tick = 0
        self._tilt = np.zeros(2)
        self._buf = np.zeros((BUFFER_ROWS, N_STATES))
        self._model = np.zeros(PLANT_ROW_SIZE)
        self._flat = np.zeros(5)
        self.estimate = np.zeros(N_STATES)
        self.reference = np.zeros(N_STATES)
        self.u_commanded = np.zeros(N_INPUTS)
        self.u_applied = np.zeros(N_INPUTS)
        self._bind()
        self._zeros = np.zeros(N_STATES)
        """Stays zero: the inputs and the disturbance of a tick with the motors off."""
        self.status = FLAG_LANDED
        self.armed = False
        self.ticks = 0
        self.estimator_faults = 0
        """Times the estimate was found non-finite or absurd and replaced by dead reckoning."""
        self._last_good = np.zeros(N_STATES)
        self._one_ref = np.zeros((1, REF_SIZE))
        self.block_refs = np.zeros((MAX_BLOCK_TICKS, REF_SIZE))
        """Where the autopilot writes the references of a block of ticks (:meth:`advance`)."""

    def warm_up(self) -> None:
        """Compile (or load from the cache) every kernel a flight needs, on scratch copies of the state.

        Called at start-up so that the first arming does not stall the loop while numba compiles.
        """
        scratch = Vehicle.__new__(Vehicle)
        scratch.__dict__ = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()}
        scratch._bind()
        scratch.step(np.zeros(REF_SIZE))
        scratch.arm(np.zeros(REF_SIZE))
        scratch.step(np.zeros(REF_SIZE))

    def _bind(self) -> None:
        """The kernel's structures over this vehicle's own arrays, built once (a NamedTuple costs a
        microsecond to make, a fifth of a tick) and again whenever one of their arrays is replaced."""
        timing = self.config.timing
        self._plant_t = Plant(self._plant, timing.substeps, timing.physics_dt_s)
        self._state_t = VehicleState(self.x, self._xp, self._xh, self._zi, self._tilt, self._buf, self._model,
                                     self._air, self._battery, self._faults)
        self._out_t = TickOutputs(self.estimate, self.reference, self.u_commanded, self.u_applied)
        self._noise = Noise(self._rng, 0, self._rng_air)
        self._ground_noise = Noise(self._rng_ground, 0, self._rng_air)
        """The sensors' stream while the motors are off is a stream of its own, so that a flight's draws do not
        depend on how long the vehicle stood before it armed."""

    @property
    def dt_s(self) -> float:
        return self.config.timing.control_dt_s

    @property
    def t_s(self) -> float:
        """Sim time [s] at the start of the next control period."""
        return self.ticks * self.dt_s

    @property
    def thrust_max_n(self) -> float:
        """Largest total thrust the two rotors can give at the pack's nominal voltage [N] (the scale of a thrust
        setpoint)."""
        return 2.0 * float(self._plant[P_THRUST_MAX_NOMINAL])

    @property
    def thrust_limit_n(self) -> float:
        """Largest total thrust the two rotors can give now, at the battery's voltage [N]."""
        return 2.0 * float(self._plant[P_THRUST_MAX])

    @property
    def battery_voltage_v(self) -> float:
        """The pack's terminal voltage (under the last tick's load) [V]: what the power module measures."""
        return float(self._battery[B_VOLTAGE_V])

    @property
    def battery_current_a(self) -> float:
        """The current the last tick drew [A] (0 with the motors off)."""
        return float(self._battery[B_CURRENT_A]) if self.armed else 0.0

    @property
    def battery_used_mah(self) -> float:
        """Charge drawn so far [mAh] (coulomb counting, as a power module's current sensor integrates it)."""
        return float(self._battery[B_USED_C]) / 3.6

    @property
    def battery_energy_j(self) -> float:
        """Energy drawn so far [J]."""
        return float(self._battery[B_ENERGY_J])

    @property
    def battery_remaining(self) -> float:
        """The charge left, 0..1, from the capacity and the charge counted out; 1 for an endless battery."""
        if not self.config.battery_flown.enabled:
            return 1.0
        return max(0.0, 1.0 - self.battery_used_mah / self.config.battery.capacity_mah)

    @property
    def rotor_commands(self) -> np.ndarray:
        """The last tick's actuator commands ``[omega_right, omega_left, tilt_right, tilt_left]`` [rad/s, rad]
        (:func:`sitl.model.actuators.allocate`); motors off, the speeds are zero."""
        cmd = self._buf[B_CMD, :4].copy()
        if not self.armed or self.crashed:
            cmd[:2] = 0.0
        return cmd

    @property
    def measurement(self) -> np.ndarray:
        """What the sensors delivered this tick (the state with its noise and any injected failure), armed or
        not; after a crash, the state itself."""
        return self.x if self.crashed else self._buf[B_Y]

    @property
    def air_velocity_ned(self) -> np.ndarray:
        """The air's velocity the last tick flew through, NED [m/s] (steady wind, gust and turbulence)."""
        return self._plant[P_AIR:P_AIR + 3]

    def drag_feedforward(self, velocity_ned: np.ndarray) -> np.ndarray:
        """What the flight law adds to a reference acceleration at ``velocity_ned`` to overcome the
        airframe's drag (:func:`sitl.control.controller.drag_feedforward`, at the mass learned so far)."""
        gains = self._gains
        mass = law_mass(gains, self._zi, self._xh[N_STATES:])
        return np.array(drag_feedforward(gains.model, mass, *(float(v) for v in velocity_ned)))

    @property
    def mass_kg(self) -> float:
        """The airframe's true mass now, payload included."""
        return self.config.plant_with(self.payload).mass_kg

    @property
    def landed(self) -> bool:
        return bool(self.status & FLAG_LANDED)

    @property
    def crashed(self) -> bool:
        return bool(self.status & FLAG_CRASHED)

    def arm(self, reference: np.ndarray) -> None:
        """Start the motors; the estimator and integrators start from the current state.

        ``reference`` is the flat reference the next step will fly (:data:`sitl.contract.layout.REF_SIZE`).
        The estimator is aligned on the true state, as a real navigation filter aligns on the ground
        before take-off.
        """
        gains = self._gains
        uff = np.zeros(N_INPUTS)
        reference_state(np.asarray(reference, float), gains.flags, gains.scalars[0], gains.scalars[1], self.reference,
                        uff, self._flat)
        self._align_estimator()
        self._zi[:] = 0.0
        self.armed = True

    def _align_estimator(self, on: np.ndarray | None = None, keep_model: bool = False) -> None:
        """Restart the estimator's state at ``on`` (the true state by default, as at arming); with ``keep_model``
        the mass and inertia it has learned stay if they are sound (a restart in flight: the vehicle is the same
        one), else they start over from the nominal vehicle."""
        state = self.x if on is None else on
        self._xp[:N_STATES] = state
        self._xp[N_STATES:N_STATES + N_DISTURBANCES] = 0.0  # no disturbance known yet
        if not (keep_model and np.all(np.isfinite(self._xp[E_THRUST:]))):
            self._xp[E_THRUST:] = 0.0
        self._faults[F_HELD:F_HELD + N_STATES] = state
        self._last_good[:] = state

    def _dead_reckon(self) -> None:
        """Replace a broken estimate by the last good one carried forward by its velocities; restart the filter."""
        self.estimator_faults += 1
        self.estimate[:] = self._last_good
        dt = self.config.timing.control_dt_s
        for position, velocity in ((0, 1), (2, 3), (4, 5), (6, 7), (8, 9), (10, 11)):
            self.estimate[position] += self.estimate[velocity] * dt
        self._align_estimator(self.estimate.copy(), keep_model=True)

    def disarm(self) -> None:
        """Stop the motors."""
        self.armed = False
        self.u_commanded[:] = 0.0
        self.u_applied[:] = 0.0

    def set_controller(self, config: SimConfig) -> bool:
        """Re-design the controller for ``config`` and fly it from the next step.

        ``config`` may also change the noise levels (the plant's sensors and the Kalman design follow).
        Returns False, changing nothing, when the new design is not stabilising. The integrators carry
        over; the estimator is re-aligned when its kind or its coordinates change.
        """
        if config == self.config:  # a parameter set to the value it has: nothing to redesign
            return True
        candidate = design(config)
        if not candidate.stable:
            return False
        realign = (config.controller.estimator != self.config.controller.estimator
                   or config.controller.mode != self.config.controller.mode)
        mass = law_mass(self._gains, self._zi, self._xh[N_STATES:])
        self.config, self.controller, self._gains = config, candidate, candidate.gains()
        self.set_payload(self.payload)  # rebuilds the plant row: noise levels or the mode's payload model
        if realign and self.armed:
            self._align_estimator()
            self._hand_over_mass(mass)
        return True

    def _hand_over_mass(self, mass_kg: float) -> None:
        """Give the new controller the mass the old one flew with: as the z integrator's state (LQR, or an LQG
        that does not learn) or as the filter's learned thrust effectiveness, so that a switch in flight does
        not start over from the nominal mass."""
        gains = self._gains
        if gains.flags[CF_LEARN]:
            self._xp[E_THRUST] = self._xh[E_THRUST] = gains.scalars[0] / mass_kg - 1.0
        elif gains.flags[CF_FLAT] and gains.K[0, N_STATES + 2] != 0.0:
            self._zi[2] = (gains.scalars[0] - mass_kg) * gains.scalars[1] / gains.K[0, N_STATES + 2]

    def set_payload(self, payload: Payload) -> None:
        """Attach, change or drop the payload mid-flight: the plant changes, the controller does not.

        The flight controller learns the new mass (the LQR's z integrator, the LQG's filter, which learns the
        inertia too); its gains stay those of the nominal vehicle, which is the paper's inertial-disturbance
        scenario.
        """
        air, thrust_max = self._plant[P_AIR:P_AIR + 3].copy(), self._plant[P_THRUST_MAX]
        self._plant = plant_row(self.config.plant_with(payload), self.config.actuators, self.config.noise,
                                self.config.wind, self.config.battery_flown)
        self._plant[P_AIR:P_AIR + 3] = air  # the air and the battery's thrust limit of this tick stay until the next
        if self.config.battery_flown.enabled:
            self._plant[P_THRUST_MAX] = thrust_max
        self.payload = payload
        self._bind()

    def inject_failure(self, unit: int, failure_type: int) -> None:
        """Make ``unit`` (:mod:`sitl.model.failures`' U_*) fail as ``failure_type`` (FAILURE_TYPE; OK clears it)
        from the next tick on. Nothing else changes: the monitor finds it from what the sensors deliver."""
        set_failure(self._faults, unit, failure_type)

    def failure(self, unit: int) -> int:
        """The failure type injected into ``unit`` (0: none)."""
        return int(self._faults[F_TYPE + unit])

    @property
    def unhealthy_units(self) -> int:
        """Bit k set: unit k (U_*) judged unhealthy by the sensor monitor or its actuator's telemetry."""
        return int(self._faults[F_HEALTH])

    @property
    def test_ratios(self) -> np.ndarray:
        """Each measured channel's innovation test ratio this tick, state order (``(innovation / gate)^2``;
        above 1 the channel is beyond its gate; 0 without data: :func:`sitl.model.failures.sensor_monitor`)."""
        return self._faults[F_RATIO:F_RATIO + N_STATES]

    @property
    def specific_force(self) -> np.ndarray:
        """What the accelerometer measured over the last tick [m/s^2, body frame]: its delta velocity over the
        period (:func:`sitl.model.failures.imu_monitor`); zero before the first two ticks."""
        return self._faults[F_DELTA_VELOCITY:F_DELTA_VELOCITY + 3] / self.dt_s

    @property
    def vibration(self) -> tuple[np.ndarray, np.ndarray]:
        """The IMU's vibration metrics (coning [rad^2], gyro [rad], accelerometer [m/s]) and its accelerometer's
        clipping counts per axis since boot (:func:`sitl.model.failures.imu_monitor`)."""
        return self._faults[F_VIBRATION:F_VIBRATION + 3], self._faults[F_CLIPPING:F_CLIPPING + 3]

    @property
    def estimate_std(self) -> np.ndarray:
        """(12,) the expected standard deviation of the estimate's error, state order: the estimator design's
        steady-state figure, or, flying on raw measurements, the sensors' noise."""
        observer = self.controller.observer if self._gains.flags[CF_ESTIMATOR] else None
        if observer is not None:
            return observer.state_std
        return self._plant[P_SENSOR_STD:P_SENSOR_STD + N_STATES]

    @property
    def disturbance_estimate(self) -> np.ndarray:
        """The flight filter's disturbance states at the last tick (:data:`sitl.control.estimator.N_DISTURBANCES`;
        zeros for the paper's observer and the LQR, which estimate none)."""
        return self._xh[N_STATES:N_STATES + N_DISTURBANCES]  # never written by the paper's observer or the LQR

    @property
    def filter_running(self) -> bool:
        """Whether an estimator (the paper's observer or the flight filter) stands between the sensors and the
        control law (LQG); an LQR flies on the measurements themselves."""
        return bool(self._gains.flags[CF_ESTIMATOR])

    def set_world(self, wind: WindParams | None = None, battery: BatteryParams | None = None) -> None:
        """Change the air (steady wind, gust, turbulence) and the battery's settings from the next tick on;
        the air's clock, the turbulence's state and the charge drawn so far carry on."""
        changes = {k: v for k, v in (("wind", wind), ("battery", battery)) if v is not None}
        self.config = replace(self.config, **changes)
        self.set_payload(self.payload)  # rebuilds the plant row

    def step(self, reference: np.ndarray) -> int:
        """Advance one control period towards the flat ``reference`` (14,); return the status flags."""
        self._one_ref[0] = reference
        self.advance(self._one_ref, 1)
        return self.status

    def advance(self, refs: np.ndarray, n: int) -> int:
        """Advance up to ``n`` control periods along ``refs[:n]`` (n, 14) in one compiled call; returns the
        ticks run, fewer than ``n`` when a tick landed, took off, crashed or broke the estimate (the
        autopilot acts on that at the tick it happened). The same ticks as ``n`` calls of :meth:`step`."""
        if self.armed and not self.crashed:
            ran, self.status, sane = armed_block(self._plant_t, self._gains, refs, n, self._state_t, self._noise,
                                                 self.status, self._out_t, ESTIMATE_LIMITS, self._last_good)
            if not sane:
                self._dead_reckon()
            # The estimate is the filter's for the start of the last tick run: its sensors were read then.
            self._estimate_tick = self.ticks + ran - 1
        elif not self.crashed:
            ran, self.status = motors_off_block(self._plant_t, self._state_t, self._ground_noise, self._zeros, n,
                                                self.status)
            self.estimate[:] = self.x  # the filter is not running; it is aligned again at arming
            self._estimate_tick = self.ticks + ran
        else:
            ran = n
            self._estimate_tick = self.ticks + ran
        self.ticks += ran
        return ran

    @property
    def estimate_t_s(self) -> float:
        """The sim time the :attr:`estimate` is for [s]. Flying, the estimate is the filter's at the start of the
        last tick (when its sensors were read), one control period before :attr:`t_s`, which :attr:`x` has
        reached; with the motors off (the estimate is the state) and after a crash, :attr:`t_s` itself."""
        return max(self._estimate_tick, 0) * self.dt_s
