"""`bicopter-gcs fly`: one scripted flight, from parameters to disarm, over MAVLink only.

Sequence: wait for the vehicle, check it is disarmed on the ground, set the parameters asked for, raise
the telemetry rates the score needs, then

- a mission plan: upload it, arm, switch to Mission, follow it to MISSION_STATE complete, land if the
  mission did not, wait for the auto-disarm;
- an offboard plan: arm, take off to the plan's altitude, stream setpoints (a minimum-jerk leg to the
  plan's start, a short settle, the plan itself, a hold at its end) in Offboard mode, land, wait for the
  auto-disarm.

Setpoints are clocked by the vehicle's own time (``time_boot_ms`` of its telemetry), so the stream has
the same sim-time rate at any speed-up; each one is sampled one control tick ahead of the vehicle's
latest time, when it will arrive (the vehicle flies a setpoint with velocity and acceleration as a
trajectory sample from its arrival on). Against a vehicle in client-paced lockstep (``bicopter-sitl
--paced``; ``--pacing auto`` finds out), the flight paces it one setpoint period at a time: each setpoint
is stamped with the vehicle time it is for and acts at exactly that tick, and the flight is the same on
every run, whatever the machine's load. Everything received and sent goes to the .tlog, and a ``.json``
beside it records the plan and the tracking window for `score`.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.client.link import GcsLink
from gcs_tools.client.protocol import GcsError
from gcs_tools.client.session import VehicleSession
from gcs_tools.flight.missions import MissionPlan, OffboardPlan, Setpoint
from gcs_tools.logs.flightlog import flight_record_path
from gcs_tools.logs.tlog import TlogWriter
from sitl.contract import offboard
from sitl.contract.layout import R_ACC, R_POS, R_VEL
from sitl.contract.mission_items import item_target
from sitl.contract.modes import LandedState, Mode
from sitl.reference.trajectories import Approach

SCORED_STREAMS = ("LOCAL_POSITION_NED", "ATTITUDE", "POSITION_TARGET_LOCAL_NED", "ODOMETRY", "ACTUATOR_OUTPUT_STATUS")
OPTIONAL_STREAMS = {"ODOMETRY", "ACTUATOR_OUTPUT_STATUS"}  # a real PX4 may not stream these on request
TICK_LEAD_S = 0.004
CLOCK_TOLERANCE_S = 1e-6
PACE_PERIOD_S = 0.1
"""Paced, the vehicle time granted at once (a whole number of setpoint periods, their setpoints sent
ahead, each stamped for its tick): the flight's decisions are taken every 0.1 s of vehicle time, and a
round trip between the two processes is paid five times less often than one per setpoint."""
PROGRESS_PERIOD_S = 2.0
TRAILING_S = 0.3
"""After the disarm, how long the flight keeps listening for the vehicle's last messages."""


@dataclass
class FlightSettings:
    """What `bicopter-gcs fly` was asked for (see its ``--help``)."""

    connect: str = "udpin:0.0.0.0:14550"
    controller: str | None = None
    payload_kg: float | None = None
    log: Path | None = None
    rate_hz: float = 50.0
    timeout_s: float = 300.0
    wait_s: float = 30.0
    pacing: str = "auto"
    """"auto" paces a vehicle in client-paced lockstep, "on" insists on one, "off" never paces."""


@dataclass
class FlightResult:
    plan: str
    completed: bool
    sim_elapsed_s: float
    tracking_window_s: tuple[float, float] | None
    steady_from_s: float | None
    end_time_s: float
    """The vehicle's clock when the flight ended (disarmed)."""


class SetpointStream:
    """Offboard setpoints ``setpoint(t - t0 + lead)`` at the flight's rate of vehicle time ``t``."""

    def __init__(self, flight: Flight, setpoint: Callable[[float], Setpoint], t0: float, lead: float) -> None:
        self.flight, self.setpoint, self.t0, self.lead = flight, setpoint, t0, lead
        self.period = 1.0 / flight.settings.rate_hz
        self.next_send = t0

    def service(self) -> None:
        """Send the next setpoint if it is due. Paced (called at each grant, before it): every setpoint of
        the period about to be granted, each stamped with the tick it is for."""
        session = self.flight.session
        now = session.state.time_boot_s
        if session.pacer is not None:
            until = session.pacer.vehicle_s + session.pacer.period_s
            while self.next_send + CLOCK_TOLERANCE_S < until:
                self.flight.send_setpoint(self.setpoint(self.next_send - self.t0), stamp_s=self.next_send)
                self.next_send += self.period
            return
        if now + CLOCK_TOLERANCE_S >= self.next_send:
            self.flight.send_setpoint(self.setpoint(now - self.t0 + self.lead))
            self.next_send = max(self.next_send + self.period, now)


class Flight:
    """One flight of one plan. Use :func:`fly`."""

    def __init__(self, plan, settings: FlightSettings, say: Callable[[str], None]) -> None:
        self.plan = plan
        self.settings = settings
        self.say = say
        self.link = GcsLink(settings.connect)
        self.writer = TlogWriter(settings.log) if settings.log else None
        if self.writer is not None:
            self.link.listeners.append(lambda frame, _msg, _sent: self.writer.write(frame))
        self.session = VehicleSession(self.link, on_statustext=lambda text: say(f"vehicle: {text}"))
        self._next_progress = 0.0
        self._window: tuple[float, float] | None = None
        self._steady_from: float | None = None

    # ---------------------------------------------------------------- steps
    def run(self) -> FlightResult:
        s = self.session
        setpoints_per_grant = max(1, round(PACE_PERIOD_S * self.settings.rate_hz))
        sysid = s.wait_for_vehicle(self.settings.wait_s, self.settings.pacing,
                                   setpoints_per_grant / self.settings.rate_hz)
        self.say(f"vehicle {sysid} on {self.link.endpoint}: mode {s.state.mode}, "
                 f"{'armed' if s.state.armed else 'disarmed'}"
                 + (f", paced by this flight from t = {s.state.time_boot_s:.3f} s" if s.pacer else ""))
        s.pump(0.3)
        if s.state.armed or not s.state.on_ground:
            raise GcsError("the vehicle is armed or flying: land and disarm it before a scripted flight")
        self._configure()
        start = s.state.time_boot_s
        if isinstance(self.plan, MissionPlan):
            self._fly_mission()
        else:
            self._fly_offboard()
        self._wait_disarmed()
        self._restore_rates()
        return FlightResult(self.plan.name, True, s.state.time_boot_s - start, self._window, self._steady_from,
                            s.state.time_boot_s)

    def _configure(self) -> None:
        s = self.session
        if self.settings.controller is not None:
            s.params.set("BIC_LQG", 1.0 if self.settings.controller == "lqg" else 0.0)
            self.say(f"controller {self.settings.controller.upper()}")
        if self.settings.payload_kg is not None:
            if self.settings.payload_kg > 0:
                s.params.set("BIC_PAYLOAD_KG", self.settings.payload_kg)
            s.params.set("BIC_PAYLOAD", 1.0 if self.settings.payload_kg > 0 else 0.0)
            self.say(f"payload {self.settings.payload_kg:g} kg")
        for name in SCORED_STREAMS:
            try:
                s.set_rate(name, self.settings.rate_hz)
            except GcsError as exc:
                if name not in OPTIONAL_STREAMS:
                    raise
                self.say(f"note: {exc}")

    def _restore_rates(self) -> None:
        for name in SCORED_STREAMS:
            try:
                self.session.set_rate(name, 0)
            except GcsError:
                self.say(f"note: could not restore the default rate of {name}")

    def _fly_mission(self) -> None:
        s = self.session
        items = self.plan.items
        s.missions.upload(items)
        self.say(f"uploaded {len(items)} mission items")
        s.arm()
        s.set_mode(Mode.MISSION)
        self._window = (s.state.time_boot_s, math.nan)
        self._steady_from = s.state.time_boot_s
        self.say("mission started")
        s.wait_until(lambda st: st.mission_state == mavlink.MISSION_STATE_COMPLETE, "the mission to complete",
                     self.settings.timeout_s, self._mission_progress)
        self._window = (self._window[0], s.state.time_boot_s)
        self.say(f"mission complete at t = {s.state.time_boot_s:.1f} s")
        if not s.state.on_ground:
            s.land()
            self.say("landing")

    def _mission_progress(self, st) -> None:
        if st.time_boot_s < self._next_progress or st.position_ned_m is None or st.home is None:
            return
        self._next_progress = st.time_boot_s + PROGRESS_PERIOD_S
        items = self.plan.items
        seq = min(st.mission_seq, len(items) - 1)
        target = item_target(items[seq], st.home, st.position_ned_m)
        distance = math.dist(target, st.position_ned_m)
        self.say(f"t = {st.time_boot_s:7.1f} s  item {seq + 1}/{len(items)} (command {items[seq].command})  "
                 f"{distance:6.2f} m to go  mode {st.mode}")

    def _fly_offboard(self) -> None:
        s = self.session
        plan: OffboardPlan = self.plan
        start = plan.start
        s.arm()
        s.takeoff(-start.position_m[2])
        self.say(f"taking off to {-start.position_m[2]:.2f} m")
        s.wait_until(lambda st: st.landed_state == LandedState.IN_AIR and st.mode == "HOLD", "the takeoff",
                     self.settings.timeout_s)
        approach = Approach(s.state.position_ned_m, start.position_m, plan.duration_s, plan.settle_s, start.yaw_rad)

        def setpoint(t: float) -> Setpoint:
            t_plan = approach.plan_time(t)
            if t_plan is None:
                ref = approach.leg.sample_one(t)
                return Setpoint(tuple(ref[R_POS:R_POS + 3]), tuple(ref[R_VEL:R_VEL + 3]),
                                tuple(ref[R_ACC:R_ACC + 3]), start.yaw_rad)
            if t <= approach.plan_end_s:
                return plan.setpoint(t_plan)
            end = plan.setpoint(plan.duration_s)
            return Setpoint(end.position_m, None, None, end.yaw_rad)

        total = approach.end_s
        # Paced, a setpoint acts at exactly the tick it is stamped for: sampled for that tick, no lead.
        stream = SetpointStream(self, setpoint, s.state.time_boot_s, 0.0 if s.pacer else TICK_LEAD_S)
        s.background = stream.service  # setpoints keep flowing in every wait, the mode change's included
        try:
            stream.service()
            self._stream(stream, min(0.3, total), switch=False)
            s.set_mode(Mode.OFFBOARD)
            self.say(f"offboard: {plan.name}, {plan.duration_s:g} s after a {approach.leg.end_time_s:.1f} s leg "
                     "to its start")
            self._window = (stream.t0 + approach.plan_start_s, stream.t0 + approach.plan_end_s)
            self._steady_from = stream.t0 + approach.steady_from_s
            self._stream(stream, total, switch=True)
        finally:
            s.background = None
        s.land()
        self.say("landing")

    def _stream(self, stream: SetpointStream, until: float, switch: bool) -> None:
        """Keep ``stream`` going (the session's background) until ``until`` seconds of vehicle time after it
        began; with ``switch``, the vehicle must stay in Offboard."""
        s = self.session

        def done(st) -> bool:
            if switch and st.mode != "OFFBOARD":
                raise GcsError(f"the vehicle left Offboard (now {st.mode}){s.last_text()}")
            return st.time_boot_s - stream.t0 + CLOCK_TOLERANCE_S >= until

        def progress(st) -> None:
            now = st.time_boot_s
            if switch and now >= self._next_progress and self._window is not None:
                self._next_progress = now + PROGRESS_PERIOD_S
                done = min(max((now - self._window[0]) / (self._window[1] - self._window[0]), 0.0), 1.0)
                here = st.position_ned_m
                self.say(f"t = {now:7.1f} s  {self.plan.name} {100 * done:3.0f} %  at "
                         f"({here[0]:+.2f}, {here[1]:+.2f}, {here[2]:+.2f}) m NED")

        s.wait_until(done, "the setpoint stream", until + self.settings.timeout_s, progress)

    def send_setpoint(self, sp: Setpoint, stamp_s: float | None = None) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: position, and velocity and acceleration where the plan has them;
        stamped with ``stamp_s`` (default: the vehicle's latest time)."""
        mask = offboard.YAW_RATE_IGNORED
        velocity, acceleration = sp.velocity_m_s or (0.0, 0.0, 0.0), sp.acceleration_m_s2 or (0.0, 0.0, 0.0)
        if sp.velocity_m_s is None:
            mask |= offboard.VELOCITY_IGNORED
        if sp.acceleration_m_s2 is None:
            mask |= offboard.ACCELERATION_IGNORED
        self.link.send(mavlink.MAVLink_set_position_target_local_ned_message(
            round((self.session.state.time_boot_s if stamp_s is None else stamp_s) * 1000), self.session.state.sysid,
            1, mavlink.MAV_FRAME_LOCAL_NED,
            mask, *sp.position_m, *velocity, *acceleration, sp.yaw_rad, 0.0))

    def _wait_disarmed(self) -> None:
        self.session.wait_until(lambda st: st.on_ground and not st.armed, "landing and disarm",
                                self.settings.timeout_s)
        self.say(f"landed and disarmed at t = {self.session.state.time_boot_s:.1f} s")
        if self.session.pacer is not None:  # the last words, on the vehicle's time
            until = self.session.state.time_boot_s + TRAILING_S
            self.session.wait_until(lambda st: st.time_boot_s + CLOCK_TOLERANCE_S >= until, "the last messages",
                                    2 * TRAILING_S)
            return
        end = time.monotonic() + TRAILING_S
        while time.monotonic() < end:
            self.session.pump(0.05)

    def abort(self) -> None:
        """After a failure in the air: ask the vehicle to land (best effort)."""
        s = self.session
        if s.state.sysid is not None and s.state.armed and not s.state.on_ground:
            try:
                s.land()
                self.say("asked the vehicle to land")
            except GcsError as exc:
                self.say(f"could not command a landing: {exc}")

    def close(self) -> None:
        self.session.stop_pacing()  # a vehicle that does not hear it stops waiting for us after its grace
        self.link.close()
        if self.writer is not None:
            self.writer.close()


def fly(plan, settings: FlightSettings, say: Callable[[str], None] = print) -> FlightResult:
    """Fly ``plan`` (a :class:`~gcs_tools.flight.missions.MissionPlan` or
    :class:`~gcs_tools.flight.missions.OffboardPlan`)."""
    flight = Flight(plan, settings, say)
    try:
        result = flight.run()
    except BaseException:
        flight.abort()
        flight.close()
        raise
    flight.close()
    if settings.log is not None:
        write_flight_record(settings.log, plan, settings, result)
    return result


def write_flight_record(log: Path, plan, settings: FlightSettings, result: FlightResult) -> Path:
    path = flight_record_path(log)
    described = plan.describe() if isinstance(plan, OffboardPlan) else {"name": plan.name, "kind": "mission",
                                                                        "items": len(plan.items)}
    record = {"plan": described, "controller": settings.controller, "payload_kg": settings.payload_kg,
              "rate_hz": settings.rate_hz, "completed": result.completed, "sim_elapsed_s": result.sim_elapsed_s,
              "tracking_window_s": result.tracking_window_s, "steady_from_s": result.steady_from_s}
    path.write_text(json.dumps(record, indent=2, default=float))
    return path
