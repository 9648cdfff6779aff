"""One vehicle as a ground station sees it over MAVLink: its state, and the protocols to command it.

:class:`VehicleSession` keeps the vehicle's state from what it streams (heartbeat mode and arming,
landed state, local position, home, mission progress, its clock from ``time_boot_ms``) and runs the
client side of the command protocol with timeouts and retries, as QGroundControl and MAVSDK do; the
parameter and mission protocols are its plugins, as in MAVSDK (``session.params``:
:mod:`gcs_tools.client.parameters`; ``session.missions``: :mod:`gcs_tools.client.mission_transfer`). PX4
conventions throughout (the vehicle's side: :mod:`sitl.link.server`). Every refusal raises
:class:`~gcs_tools.client.protocol.GcsError` with a one-line reason that includes the vehicle's own
STATUSTEXT when it sent one. Protocol timeouts are wall time (the link's latency is); flight-phase timeouts
are the vehicle's sim time, so a script behaves the same at any speed-up.

Against a vehicle in client-paced lockstep (``bicopter-sitl --paced``), :meth:`VehicleSession.start_pacing`
makes the session its pacer (:mod:`gcs_tools.client.pacing`): every wait then grants the vehicle one period at
a time and looks at the state only when the vehicle has answered that it ran the period, and the
``background`` work (a setpoint stream) runs once per period, before the grant.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.client.link import GcsLink, log
from gcs_tools.client.mission_transfer import MissionClient
from gcs_tools.client.pacing import Pacer
from gcs_tools.client.parameters import ParameterClient
from gcs_tools.client.protocol import ACK_TIMEOUT_S, PROTOCOL_REPLIES, RETRIES, GcsError, result_names
from sitl.contract.geodesy import Home
from sitl.contract.modes import LandedState, Mode, mode_name
from sitl.contract.wire import RESTART_JUMP_S
from sitl.util.faults import FaultLog
from sitl.util.retry import RetryTimer

HEARTBEAT_PERIOD_S = 1.0
HEARTBEAT_VEHICLE_PERIOD_S = 0.5
"""Also heartbeat every half second of the vehicle's time: its link-loss failsafe counts sim time."""
SILENCE_S = 10.0
MODE_REPORT_S = 3.0
INBOX_SIZE = 512
PROBE_S = 0.5
"""Wall time to wait for a vehicle's answer to the pacing probe before asking again (or, when its telemetry
is flowing meanwhile, concluding that it is not paced)."""
ACK_RESULTS = result_names("MAV_RESULT", "MAV_RESULT_")


@dataclass
class VehicleState:
    """The latest of what the vehicle reported."""

    sysid: int | None = None
    custom_mode: int = 0
    armed: bool = False
    landed_state: int = 0
    time_boot_s: float = 0.0
    position_ned_m: tuple[float, float, float] | None = None
    home: Home | None = None
    mission_seq: int = 0
    mission_total: int = 0
    mission_state: int = 0
    reached: list[int] = field(default_factory=list)
    statustexts: list[str] = field(default_factory=list)
    boots: int = 0
    last_heard_wall: float = 0.0

    @property
    def mode(self) -> str:
        return mode_name(self.custom_mode)

    @property
    def on_ground(self) -> bool:
        return self.landed_state == LandedState.ON_GROUND

    @property
    def altitude_m(self) -> float:
        return math.nan if self.position_ned_m is None else -self.position_ned_m[2]


class VehicleSession:
    """The ground station's side of one vehicle on a :class:`~gcs_tools.client.link.GcsLink`.

    Parameters
    ----------
    link : GcsLink
    on_statustext : callable, optional
        Called with each STATUSTEXT the vehicle sends (progress printing).
    """

    def __init__(self, link: GcsLink, on_statustext: Callable[[str], None] | None = None) -> None:
        self.link = link
        self.state = VehicleState()
        self.on_statustext = on_statustext
        self._next_heartbeat = 0.0
        self._heartbeat_vehicle_s = 0.0
        self._inbox: deque[mavlink.MAVLink_message] = deque(maxlen=INBOX_SIZE)
        self.retry = RetryTimer()
        """Round-trip-based timeout of the mission and parameter-list protocols."""
        self.background: Callable[[], None] | None = None
        """Called while waiting for any answer (e.g. to keep an offboard setpoint stream alive)."""
        self.faults = FaultLog(log, "reading")
        """Received messages whose state update raised, by type."""
        self.pacer: Pacer | None = None
        """Set by :meth:`start_pacing` when the vehicle is paced by us."""
        self.params = ParameterClient(self)
        """The parameter protocol: ``params.get``, ``params.set``, ``params.list``."""
        self.missions = MissionClient(self)
        """The mission protocol: ``missions.upload``, ``missions.download`` (mission, fence or rally)."""

    # ---------------------------------------------------------------- receiving
    def pump(self, timeout_s: float = 0.0) -> list[mavlink.MAVLink_message]:
        """Receive what is waiting, update the state, keep our heartbeat going; returns the vehicle's messages."""
        now = time.monotonic()
        vehicle_due = self.state.time_boot_s - self._heartbeat_vehicle_s >= HEARTBEAT_VEHICLE_PERIOD_S
        if self.pacer is None and (now >= self._next_heartbeat or vehicle_due) and self.link.heartbeat():
            self._next_heartbeat = now + HEARTBEAT_PERIOD_S
            self._heartbeat_vehicle_s = self.state.time_boot_s
        messages = [m for m in self.link.receive(timeout_s) if self._from_vehicle(m)]
        for msg in messages:
            try:
                self._update(msg)
            except Exception as exc:  # noqa: BLE001 - one odd message (e.g. an impossible home) is counted, not fatal
                self.faults.record(msg.get_type(), exc, msg)
        self._inbox.extend(m for m in messages if m.get_type() in PROTOCOL_REPLIES)
        return messages

    def _from_vehicle(self, msg) -> bool:
        if (msg.get_type() == "HEARTBEAT" and self.state.sysid is None
                and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID):
            self.state.sysid = msg.get_srcSystem()
        return msg.get_srcSystem() == self.state.sysid and msg.get_srcComponent() == 1

    def _update(self, msg) -> None:
        s = self.state
        s.last_heard_wall = time.monotonic()
        kind = msg.get_type()
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None:
            t = boot_ms / 1000.0
            if t + RESTART_JUMP_S < s.time_boot_s:
                s.boots += 1
                self._heartbeat_vehicle_s = t
            s.time_boot_s = t
        if kind == "HEARTBEAT":
            s.custom_mode, s.armed = msg.custom_mode, bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "EXTENDED_SYS_STATE":
            s.landed_state = msg.landed_state
        elif kind == "LOCAL_POSITION_NED":
            s.position_ned_m = (msg.x, msg.y, msg.z)
        elif kind == "HOME_POSITION":
            s.home = Home(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        elif kind == "MISSION_CURRENT":
            s.mission_seq, s.mission_total, s.mission_state = msg.seq, msg.total, msg.mission_state
        elif kind == "MISSION_ITEM_REACHED":
            s.reached.append(msg.seq)
        elif kind == "TIMESYNC":
            if self.pacer is not None and self.pacer.answer(msg):
                s.time_boot_s = self.pacer.vehicle_s
        elif kind == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            text = text.rstrip("\x00")
            s.statustexts.append(text)
            if self.on_statustext is not None:
                self.on_statustext(text)

    def _take(self, match: Callable[[mavlink.MAVLink_message], bool]):
        for i, msg in enumerate(self._inbox):
            if match(msg):
                del self._inbox[i]
                return msg
        return None

    def forget_replies(self) -> None:
        """Drop the protocol replies received so far: a request's late or duplicated answers must not answer the
        next one."""
        self._inbox.clear()

    def await_reply(self, match: Callable, timeout_s: float):
        """The first message (already received or arriving within ``timeout_s``) that ``match`` accepts."""
        deadline = time.monotonic() + timeout_s
        if self.pacer is not None:
            self.pacer.acted()  # a request went out: the vehicle answers it at the grant it waits at
        while True:
            found = self._take(match)
            if found is not None:
                return found
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            paced = self.pacer is not None
            self.pump(min(left, 0.002 if self.background and not paced else 0.05))
            if self.background is not None and not paced:
                self.background()

    def check_alive(self) -> None:
        if time.monotonic() - self.state.last_heard_wall > SILENCE_S:
            raise GcsError(f"lost the vehicle: nothing heard for {SILENCE_S:g} s on {self.link.endpoint}")

    def wait_for_vehicle(self, timeout_s: float = 30.0, pacing: str = "off", period_s: float = 0.02) -> int:
        """Wait for an autopilot's heartbeat (and its home position); returns its system id.

        ``pacing``: "on" paces the vehicle (:meth:`start_pacing`), and fails if it is not in client-paced
        lockstep; "auto" paces it if it is; "off" never does.
        """
        deadline = time.monotonic() + timeout_s
        while self.state.sysid is None and time.monotonic() < deadline:
            self.pump(0.1)
        paced = (self.state.sysid is not None and pacing != "off"
                 and self.start_pacing(period_s, max(deadline - time.monotonic(), PROBE_S)))
        if pacing == "on" and not paced and self.state.sysid is not None:
            raise GcsError(f"the vehicle on {self.link.endpoint} is not in client-paced lockstep "
                           "(start it with bicopter-sitl --paced)")
        if self.pacer is not None:
            self.wait_until(lambda st: st.home is not None and st.position_ned_m is not None,
                            "the vehicle's home and position", timeout_s)
            return self.state.sysid
        while time.monotonic() < deadline:
            self.pump(0.1)
            if self.state.sysid is not None and self.state.home is not None and self.state.position_ned_m:
                return self.state.sysid
        raise GcsError(f"no vehicle heard on {self.link.endpoint} within {timeout_s:g} s "
                       "(is bicopter-sitl running, and is this its port?)")

    def start_pacing(self, period_s: float, timeout_s: float) -> bool:
        """Become the pacer of a vehicle in client-paced lockstep, granting ``period_s`` at a time.

        Sends the probe (a grant of 0) until the vehicle answers with its clock. Returns False when it does
        not: its telemetry flowed for :data:`PROBE_S` without an answer (a free-running vehicle), or
        nothing came within ``timeout_s``.
        """
        pacer = Pacer(self.link, period_s)
        self.pacer = pacer
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            pacer.probe()
            clock_before = self.state.time_boot_s
            ask_again = time.monotonic() + PROBE_S
            while time.monotonic() < min(ask_again, deadline):
                self.pump(0.02)
                if pacer.vehicle_s is not None:
                    self._heartbeat_vehicle_s = -math.inf  # our first heartbeat goes with the first grant
                    return True
            if self.state.time_boot_s != clock_before:
                break  # its clock moves without us: not paced
        self.pacer = None
        return False

    def stop_pacing(self) -> None:
        """Release the vehicle (it waits for its next pacer, or runs free if armed)."""
        if self.pacer is not None:
            self.pacer.release()
            self.pacer = None

    def _advance(self) -> None:
        """At a grant: the period's background work (setpoints stamped for the grant), our heartbeat on the
        vehicle's time, then the next grant."""
        pacer = self.pacer
        if self.background is not None:
            self.background()
        if pacer.vehicle_s - self._heartbeat_vehicle_s >= HEARTBEAT_VEHICLE_PERIOD_S:
            self.link.heartbeat()
            self._heartbeat_vehicle_s = pacer.vehicle_s
        pacer.grant_next()

    def wait_until(self, condition: Callable[[VehicleState], bool], what: str, sim_timeout_s: float,
                   progress: Callable[[VehicleState], None] | None = None) -> None:
        """Wait until ``condition(state)``, at most ``sim_timeout_s`` of the vehicle's time.

        Paced, ``condition`` and ``progress`` are looked at once per granted period, when the vehicle has
        answered that it ran it, and before anything more is sent: the same decisions on every run.
        """
        if self.pacer is not None:
            self._wait_paced(condition, what, sim_timeout_s, progress)
            return
        start = self.state.time_boot_s
        while not condition(self.state):
            self.check_alive()
            if self.state.time_boot_s - start > sim_timeout_s:
                raise GcsError(f"timed out after {sim_timeout_s:g} s (vehicle time) waiting for {what}; "
                               f"mode {self.state.mode}{self.last_text()}")
            self.pump(0.002 if self.background else 0.05)
            if self.background is not None:
                self.background()
            if progress is not None:
                progress(self.state)

    def _wait_paced(self, condition, what: str, sim_timeout_s: float, progress) -> None:
        pacer = self.pacer
        start = None
        while True:
            if pacer.at_grant:
                if pacer.fresh:
                    if condition(self.state):
                        return
                    start = self.state.time_boot_s if start is None else start
                    if self.state.time_boot_s - start > sim_timeout_s:
                        raise GcsError(f"timed out after {sim_timeout_s:g} s (vehicle time) waiting for {what}; "
                                       f"mode {self.state.mode}{self.last_text()}")
                    if progress is not None:
                        progress(self.state)
                self._advance()
            self.pump(0.05)
            self.check_alive()

    def last_text(self) -> str:
        """``; vehicle said: '...'`` with its latest STATUSTEXT, for error messages (empty if none)."""
        return f"; vehicle said: {self.state.statustexts[-1]!r}" if self.state.statustexts else ""

    # ---------------------------------------------------------------- commands
    def command(self, command: int, *params: float, what: str = "") -> None:
        """COMMAND_LONG with retries (confirmation counter incremented, as MAVSDK); raise unless ACCEPTED."""
        self.forget_replies()
        p = (list(params) + [0.0] * 7)[:7]
        name = what or (mavlink.enums["MAV_CMD"][command].name if command in mavlink.enums["MAV_CMD"] else str(command))
        texts_before = len(self.state.statustexts)
        for attempt in range(RETRIES):
            self.link.send(mavlink.MAVLink_command_long_message(self.state.sysid, 1, command, attempt, *p))
            ack = self.await_reply(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command, ACK_TIMEOUT_S)
            if ack is None:
                continue
            if ack.result == mavlink.MAV_RESULT_ACCEPTED:
                return
            self.pump(0.05)
            said = self.state.statustexts[texts_before:]
            reason = f": {said[-1]}" if said else ""
            raise GcsError(f"{name} refused ({ACK_RESULTS.get(ack.result, ack.result)}){reason}")
        raise GcsError(f"{name}: no COMMAND_ACK after {RETRIES} tries")

    def set_mode(self, mode: Mode) -> None:
        """DO_SET_MODE, then wait for the heartbeat to report the mode (what MAVSDK waits for too)."""
        main, sub = mode.value
        self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub,
                     what=f"mode {mode.name}")
        self.wait_until(lambda st: st.mode == mode.name, f"the heartbeat to report {mode.name}", MODE_REPORT_S)

    def arm(self) -> None:
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm")

    def takeoff(self, altitude_m: float) -> None:
        """NAV_TAKEOFF to ``altitude_m`` above home (sent AMSL, PX4 semantics)."""
        amsl = self.state.home.altitude_amsl_m + altitude_m
        self.command(mavlink.MAV_CMD_NAV_TAKEOFF, math.nan, 0, 0, math.nan, math.nan, math.nan, amsl, what="takeoff")

    def land(self) -> None:
        self.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan, what="land")

    def set_rate(self, message_name: str, rate_hz: float) -> None:
        """SET_MESSAGE_INTERVAL; ``rate_hz`` 0 restores the vehicle's default."""
        interval = 0 if rate_hz == 0 else 1e6 / rate_hz
        self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, getattr(mavlink, f"MAVLINK_MSG_ID_{message_name}"),
                     interval, what=f"rate of {message_name}")
