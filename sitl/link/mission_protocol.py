"""The MAVLink mission protocol (MISSION_INT), vehicle side.

Upload: MISSION_COUNT starts a transfer with its sender; the vehicle asks for each item with
MISSION_REQUEST_INT (never the deprecated MISSION_REQUEST), re-asks when an answer is later than the
measured round trip allows (:class:`~sitl.util.retry.RetryTimer`: 20 ms on loopback, up to 1.5 s),
gives up after 25 tries (enough for 30 % loss each way), and replaces the stored mission only when the
last item arrived and validated, all or nothing. A repeated last item after completion gets the same
ACK again. Download: MISSION_COUNT, then items on request, bit-identical to the upload. Fence and
rally lists are stored and served the same way, validated as a whole when the last item arrives
(:mod:`sitl.autopilot.geofence`), and handed to the autopilot: the geofence failsafe enforces the
fence, RTL uses the rally points. Progress goes out as MISSION_CURRENT
(at once on every change) and MISSION_ITEM_REACHED.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from sitl.autopilot.commander import Autopilot
from sitl.autopilot.geofence import check_fence, check_rally
from sitl.contract.mission_items import (
    ACCEPTED,
    CAPACITY,
    INVALID_SEQUENCE,
    MISSION_COMMANDS,
    NO_SPACE,
    OPERATION_CANCELLED,
    UNSUPPORTED,
    MissionItem,
    check_mission,
    item_from_message,
    validate,
)
from sitl.contract.modes import Mode
from sitl.link.udp import UdpLink
from sitl.util.retry import RetryTimer

MAX_TRIES = 25
PROTOCOL_TIMEOUT_S = 5.0
"""A transfer is given up only after :data:`MAX_TRIES` re-requests and this long without a word from its
sender (PX4's mission protocol timeout): a sender that is slow, not gone, is waited for however short the
measured round trip made the retries."""
MISSION, FENCE, RALLY = 0, 1, 2
WHOLE_LIST_CHECKS = {MISSION: check_mission, FENCE: check_fence, RALLY: check_rally}
"""Each list's check of a complete upload, (MISSION_ACK result, faulty seq), before it is stored."""


@dataclass
class _Upload:
    link: UdpLink
    addr: tuple[str, int]
    sysid: int
    compid: int
    mission_type: int
    count: int
    items: list[MissionItem] = field(default_factory=list)
    asked_at: float = 0.0
    tries: int = 0
    heard_at: float = 0.0
    """When the sender last sent anything of this transfer (wall clock)."""


class MissionService:
    """Serves uploads, downloads and clears, and reports progress, for one autopilot."""

    def __init__(self, autopilot: Autopilot, broadcast: Callable, now: Callable[[], float] = time.monotonic) -> None:
        self.autopilot = autopilot
        self._broadcast = broadcast
        self._now = now
        self.stores: dict[int, list[MissionItem]] = {FENCE: [], RALLY: []}
        self._upload: _Upload | None = None
        self._finished: tuple[int, int, int, int] | None = None  # (sysid, compid, type, last seq) of the last upload
        self._reported: tuple | None = None
        self._reached_sent = 0
        self.retry = RetryTimer()

    @property
    def upload_in_progress(self) -> bool:
        return self._upload is not None

    def cancel_upload(self) -> None:
        """Forget a transfer in progress (its sender will time out), as a new MISSION_COUNT would."""
        self._upload = None

    def items(self, mission_type: int) -> list[MissionItem]:
        return self.autopilot.missions.items if mission_type == MISSION else self.stores[mission_type]

    # ---------------------------------------------------------------- input
    def handle(self, msg, link: UdpLink, addr) -> None:
        kind = msg.get_type()
        mission_type = getattr(msg, "mission_type", MISSION)
        if mission_type not in (MISSION, FENCE, RALLY):
            self._ack(msg, UNSUPPORTED, link, addr, mission_type)
            return
        if kind == "MISSION_COUNT":
            self._begin_upload(msg, link, addr)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._item(msg, link, addr)
        elif kind == "MISSION_REQUEST_LIST":
            link.send(mavlink.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                            len(self.items(mission_type)), mission_type), addr)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._send_item(msg, link, addr, as_int=kind == "MISSION_REQUEST_INT")
        elif kind == "MISSION_CLEAR_ALL":
            self._store(mission_type, [])
            self._ack(msg, ACCEPTED, link, addr, mission_type)
        elif kind == "MISSION_SET_CURRENT":
            self._set_current(msg.seq)

    def _set_current(self, seq: int) -> None:
        """MISSION_SET_CURRENT (pymavlink's ``waypoint_set_current_send``, MAVProxy's ``wp set``, DroneKit, older
        QGroundControl) as PX4's ``mavlink_mission.cpp`` takes it: the item becomes the current one and
        MISSION_CURRENT says so at once; an item outside the mission, or a request during an upload, is refused
        with a critical STATUSTEXT (the message has no acknowledgement)."""
        ap = self.autopilot
        if self._upload is not None:
            ap.announce("Mission set current ignored: an upload is in progress", mavlink.MAV_SEVERITY_CRITICAL)
        elif ap.set_current_item(seq):
            self.report(force=True)
        else:
            ap.announce(f"Mission set current denied: no item {seq} in a mission of {len(ap.missions.items)}",
                        mavlink.MAV_SEVERITY_CRITICAL)

    def _ack(self, msg, result: int, link: UdpLink, addr, mission_type: int) -> None:
        link.send(mavlink.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(), result,
                                                      mission_type), addr)

    def _begin_upload(self, msg, link: UdpLink, addr) -> None:
        self._finished = None
        if msg.count == 0:
            self._upload = None
            self._store(msg.mission_type, [])
            self._ack(msg, ACCEPTED, link, addr, msg.mission_type)
            return
        if msg.count > CAPACITY:
            self._ack(msg, NO_SPACE, link, addr, msg.mission_type)
            return
        self._upload = _Upload(link, addr, msg.get_srcSystem(), msg.get_srcComponent(), msg.mission_type, msg.count,
                               heard_at=self._now())
        self._request_next()

    def _request_next(self) -> None:
        up = self._upload
        up.asked_at = self._now()
        up.tries += 1
        up.link.send(mavlink.MAVLink_mission_request_int_message(up.sysid, up.compid, len(up.items),
                                                                 up.mission_type), up.addr)

    def _item(self, msg, link: UdpLink, addr) -> None:
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        finished = self._finished
        if self._upload is None:
            if finished is not None and sender == finished[:2] and msg.seq == finished[3]:
                self._ack(msg, ACCEPTED, link, addr, finished[2])  # our final ACK was lost: say it again
            return
        up = self._upload
        if sender != (up.sysid, up.compid):
            return  # items from another sender during a transfer are ignored
        up.heard_at = self._now()
        if msg.seq != len(up.items):
            self._request_next()
            return
        if up.tries == 1:
            self.retry.sample(self._now() - up.asked_at)
        item = item_from_message(msg)
        result = validate(item)
        if result == ACCEPTED and up.mission_type == MISSION and item.command not in MISSION_COMMANDS:
            result = UNSUPPORTED  # refused at once, as PX4 refuses an item it cannot parse
        if result != ACCEPTED:
            self._upload = None
            self._ack(msg, result, link, addr, up.mission_type)
            return
        up.items.append(item)
        up.tries = 0
        if len(up.items) < up.count:
            self._request_next()
            return
        self._upload = None
        result, _ = WHOLE_LIST_CHECKS[up.mission_type](up.items)
        if result != ACCEPTED:
            self._ack(msg, result, link, addr, up.mission_type)
            return
        self._store(up.mission_type, up.items)
        self._finished = (up.sysid, up.compid, up.mission_type, up.count - 1)
        self._ack(msg, ACCEPTED, link, addr, up.mission_type)

    def _store(self, mission_type: int, items: list[MissionItem]) -> None:
        if mission_type == MISSION:
            self.autopilot.set_mission(items)
            self.report(force=True)
        else:
            self.stores[mission_type] = list(items)
            if mission_type == FENCE:
                self.autopilot.set_fence(self.stores[FENCE])
            else:
                self.autopilot.set_rally(self.stores[RALLY])

    def _send_item(self, msg, link: UdpLink, addr, as_int: bool) -> None:
        items = self.items(msg.mission_type)
        if not 0 <= msg.seq < len(items):
            self._ack(msg, INVALID_SEQUENCE, link, addr, msg.mission_type)
            return
        it = items[msg.seq]
        current = int(msg.mission_type == MISSION and it.seq == self.autopilot.missions.seq)
        common = (msg.get_srcSystem(), msg.get_srcComponent(), it.seq, it.frame, it.command, current,
                  it.autocontinue, it.param1, it.param2, it.param3, it.param4)
        if as_int:
            link.send(mavlink.MAVLink_mission_item_int_message(*common, it.x, it.y, it.z, it.mission_type), addr)
        else:
            link.send(mavlink.MAVLink_mission_item_message(*common, it.x * 1e-7, it.y * 1e-7, it.z, it.mission_type),
                      addr)

    # ---------------------------------------------------------------- time
    def service(self) -> None:
        """Re-request an item when its answer is overdue; give up after :data:`MAX_TRIES` and
        :data:`PROTOCOL_TIMEOUT_S` of silence (wall clock)."""
        up = self._upload
        now = self._now()
        if up is None or now - up.asked_at < self.retry.timeout_s:
            return
        if up.tries >= MAX_TRIES and now - up.heard_at >= PROTOCOL_TIMEOUT_S:
            self._upload = None
            up.link.send(mavlink.MAVLink_mission_ack_message(up.sysid, up.compid, OPERATION_CANCELLED,
                                                             up.mission_type), up.addr)
            return
        self._request_next()

    def current_message(self) -> mavlink.MAVLink_mission_current_message:
        ap = self.autopilot
        total = len(ap.missions.items) if ap.missions.items else 65535
        mode = 1 if ap.mode is Mode.MISSION else 2
        return mavlink.MAVLink_mission_current_message(ap.missions.seq, total, int(ap.missions.state), mode)

    def _state(self) -> tuple:
        ap = self.autopilot
        return ap.missions.seq, len(ap.missions.items), ap.missions.state, ap.mode is Mode.MISSION

    def report_pending(self) -> bool:
        """Would :meth:`report` send anything now?"""
        return len(self.autopilot.missions.reached) > self._reached_sent or self._state() != self._reported

    def report(self, force: bool = False) -> None:
        """MISSION_ITEM_REACHED for newly finished items, MISSION_CURRENT at once when anything changed."""
        ap = self.autopilot
        for seq in ap.missions.reached[self._reached_sent:]:
            self._broadcast(mavlink.MAVLink_mission_item_reached_message(seq))
        self._reached_sent = len(ap.missions.reached)
        state = self._state()
        if force or state != self._reported:
            self._reported = state
            self._broadcast(self.current_message())





