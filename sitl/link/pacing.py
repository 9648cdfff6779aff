"""Client-paced lockstep (``bicopter-sitl --paced``): the vehicle's clock advances only as far as its
pacing client has allowed, so that a flight is the same whatever the machine's load.

PX4's simulators do this between the simulator and the autopilot (the simulator steps only when the
autopilot's HIL_ACTUATOR_CONTROLS with the lockstep flag has arrived); here the vehicle process is the
simulator and its ground station (``bicopter-gcs fly``) is the one that paces it. The protocol:

- **Grant**: HIL_ACTUATOR_CONTROLS with ``flags & HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP`` and ``time_usec``
  = G (vehicle boot time, µs): run every tick that starts before G. Its controls and mode are not used
  (the pacer is not an autopilot). The first grant attaches its sender (system and component id) as the
  pacer; grants from anyone else are ignored while one is attached. The same message with the flag clear
  releases the vehicle.
- **Reached**: once every tick before G has run and every output of the last one has been sent, the
  vehicle sends the pacer TIMESYNC with ``tc1`` = its clock [ns] and ``ts1`` = G [ns]. A grant at or
  behind the clock is answered at once: a grant of 0 is how a client attaches and learns the time.
- **When the pacer's messages act**: a stamped offboard setpoint (SET_POSITION_TARGET_LOCAL_NED, _GLOBAL_INT,
  SET_ATTITUDE_TARGET from the pacer) at the first tick at or after its ``time_boot_ms``; every other
  message from the pacer (commands, parameters, missions, heartbeats) at the newest grant received
  before it. Whether a message arrives while the vehicle is running or while it waits, it acts at the
  same tick, so the flight depends on what the pacer sent and never on when it got there. Messages from
  other clients act when they arrive, as in free running.
- **No pacer**: at start, and after the pacer released it while disarmed, the clock waits for one (the
  heartbeat and the protocols keep being served on wall time). A pacer that releases it while armed
  leaves it free running.
- **A pacer that vanishes**: after ``grace_s`` of wall time at a grant with nothing from the pacer, the
  vehicle detaches it, says so, and runs free at the process's ``--speedup``; the offboard-loss failsafe
  then acts on sim time as it always does. A new grant attaches a pacer again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

from pymavlink.dialects.v20 import common as mavlink

from sitl.link.scheduler import DUE_TOLERANCE_S, ticks_until

DEFAULT_GRACE_S = 5.0
"""Wall seconds a vehicle waits at a grant, hearing nothing from its pacer, before it runs free."""
LOCKSTEP_FLAG = mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
STAMPED = {"SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT", "SET_ATTITUDE_TARGET"}
"""The pacer's messages that act at their own ``time_boot_ms`` rather than at the grant."""
TICK_TOLERANCE_S = DUE_TOLERANCE_S
MAX_HELD = 10_000
"""Most messages of the pacer's held for a later tick (a well-behaved pacer holds a few: one grant's)."""
STAMP_ROUNDING_S = 0.0005
STAMP_AHEAD_MAX_S = 1.0
"""A stamped setpoint further ahead of the grant than this acts this far ahead of it (nothing is held
for longer than the pacer could reasonably mean)."""


class PacingState(Enum):
    WAITING = "waiting for a pacing client"
    PACED = "paced"
    FREE = "free running"


@dataclass
class PacingCounters:
    grants: int = 0
    foreign_grants: int = 0
    """Grants from a client other than the attached pacer (ignored)."""
    deferred: int = 0
    """Messages from the pacer held until their tick."""
    lost: int = 0
    """Times the pacer went silent for the grace period."""
    overflow: int = 0
    """Messages of the pacer's that acted on arrival because :data:`MAX_HELD` were already held."""


@dataclass
class _Held:
    due_s: float
    msg: object
    link: object
    addr: tuple


@dataclass
class Pacing:
    """The vehicle's side of client-paced lockstep (see the module docstring).

    Parameters
    ----------
    dt_s : float
        The control period (ticks start at multiples of it).
    grace_s : float
        Wall time without a word from the pacer, while waiting at a grant, before running free.
    """

    dt_s: float
    grace_s: float = DEFAULT_GRACE_S
    state: PacingState = PacingState.WAITING
    pacer: tuple[int, int] | None = None
    grant_s: float = 0.0
    counters: PacingCounters = field(default_factory=PacingCounters)
    _held: list[_Held] = field(default_factory=list)
    _asked_s: float = 0.0
    _answered_s: float = -math.inf
    _reply_to: tuple | None = None
    _heard_wall: float = 0.0
    announcements: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.grace_s > 0:
            raise ValueError(f"the pacing grace must be > 0 s, got {self.grace_s!r}")

    # ---------------------------------------------------------------- input
    def take(self, msg, link, addr, t_s: float, now_wall: float, armed: bool = False) -> bool:
        """Look at one received message before it is handled. Returns True when pacing took it (a grant,
        or a message of the pacer held until its tick); False lets the server handle it now."""
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.get_type() == "HIL_ACTUATOR_CONTROLS":
            self._grant(msg, source, link, addr, now_wall, armed)
            return True
        if self.state is not PacingState.PACED or source != self.pacer:
            return False
        self._heard_wall = now_wall
        due = self.grant_s
        if msg.get_type() in STAMPED:  # time_boot_ms is rounded to the millisecond: half of one is allowed for
            due = min(msg.time_boot_ms / 1000.0 - STAMP_ROUNDING_S, self.grant_s + STAMP_AHEAD_MAX_S)
        if due <= t_s + TICK_TOLERANCE_S and not self._held:
            return False  # its tick is now, and nothing of the pacer's is ahead of it
        if len(self._held) >= MAX_HELD:
            self.counters.overflow += 1
            return False  # a pacer flooding us: acts now, out of step, and counted
        self._held.append(_Held(due, msg, link, addr))
        self.counters.deferred += 1
        return True

    def _grant(self, msg, source, link, addr, now_wall: float, armed: bool) -> None:
        if self.state is PacingState.PACED and source != self.pacer:
            self.counters.foreign_grants += 1
            return
        if not msg.flags & LOCKSTEP_FLAG:
            if source == self.pacer:
                self._detach("released", free=armed)  # never frozen in the air
            return
        if self.state is not PacingState.PACED:
            self.state, self.pacer = PacingState.PACED, source
            self._answered_s = -math.inf
            self.announcements.append(f"Lockstep: paced by {source[0]}/{source[1]}")
        self.counters.grants += 1
        self._asked_s = msg.time_usec / 1e6
        self.grant_s = max(self.grant_s, self._asked_s)  # a grant behind the clock takes nothing back
        self._reply_to = (link, addr)
        self._heard_wall = now_wall

    def due(self, t_s: float) -> list[_Held]:
        """The held messages whose tick has come, in the order they arrived (removed from the hold); all of
        them once there is no pacer to hold them for."""
        if self.state is not PacingState.PACED:
            ready, self._held = self._held, []
            return ready
        ready = [h for h in self._held if h.due_s <= t_s + TICK_TOLERANCE_S]
        if ready:
            self._held = [h for h in self._held if h.due_s > t_s + TICK_TOLERANCE_S]
        return ready

    # ---------------------------------------------------------------- the clock
    def may_run(self, t_s: float) -> bool:
        """May the tick starting at ``t_s`` run? (Always, unless paced or waiting for a pacer.)"""
        if self.state is PacingState.FREE:
            return True
        if self.state is PacingState.WAITING:
            return False
        return t_s + TICK_TOLERANCE_S < self.grant_s

    def ticks_allowed(self, ticks: int, limit: int) -> int:
        """How many ticks from tick ``ticks`` on may run as one block: before the grant, and before the tick
        a held message acts at (``limit`` if not paced)."""
        if self.state is not PacingState.PACED:
            return limit if self.state is PacingState.FREE else 0
        if ticks * self.dt_s + TICK_TOLERANCE_S >= self.grant_s:
            return 0
        m = ticks_until(self.grant_s, ticks, self.dt_s, limit)
        now = ticks * self.dt_s
        later = [held.due_s for held in self._held if held.due_s > now + TICK_TOLERANCE_S]  # the rest act now
        return min(m, ticks_until(min(later), ticks, self.dt_s, limit)) if later else m

    def reached(self, t_s: float):
        """The TIMESYNC that tells the pacer its grant is reached, and the (link, address) to send it to;
        None when there is nothing new to say."""
        if self.state is not PacingState.PACED or self._answered_s == self._asked_s or self._reply_to is None:
            return None
        self._answered_s = self._asked_s
        return (mavlink.MAVLink_timesync_message(round(t_s * 1e9), round(self._asked_s * 1e9)), *self._reply_to)

    def check_grace(self, now_wall: float, armed: bool) -> bool:
        """Called while the vehicle waits at its grant: True when the pacer has just been given up on."""
        if self.state is not PacingState.PACED or now_wall - self._heard_wall < self.grace_s:
            return False
        self.counters.lost += 1
        self._detach(f"pacer silent for {self.grace_s:g} s", free=True)
        return True

    def _detach(self, why: str, free: bool = False) -> None:
        self.pacer, self._reply_to = None, None
        self.state = PacingState.FREE if free else PacingState.WAITING
        self.announcements.append(f"Lockstep: {why}, {self.state.value}")

    def restart(self) -> None:
        """The vehicle rebooted (its clock starts again from 0): no pacer, no grant, nothing held."""
        if self.state is PacingState.PACED:
            self._detach("vehicle rebooted")
        self.state, self.grant_s, self._asked_s, self._held = PacingState.WAITING, 0.0, 0.0, []

    @property
    def holding(self) -> bool:
        return bool(self._held)
