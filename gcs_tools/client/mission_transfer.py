"""The mission protocol from the ground station's side: upload and download of missions, fences and rally points.

As QGroundControl and MAVSDK run it: the vehicle drives an upload (it asks for each item and re-asks for
what it lost), the ground station drives a download; both with retries timed from the measured round trip.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.client.protocol import PROTOCOL_TIMEOUT_S, TRANSFER_RETRIES, GcsError, result_names
from sitl.contract.mission_items import MissionItem, item_from_message

if TYPE_CHECKING:
    from gcs_tools.client.session import VehicleSession

MISSION_RESULTS = result_names("MAV_MISSION_RESULT", "MAV_MISSION_")


class MissionClient:
    """A vehicle's mission lists (type 0 mission, 1 fence, 2 rally), through its session (``session.missions``)."""

    def __init__(self, session: VehicleSession) -> None:
        self.session = session

    def upload(self, items: list[MissionItem], mission_type: int = 0) -> None:
        """MISSION_COUNT, then each item as the vehicle asks, until MISSION_ACK.

        On a silence longer than the measured round trip allows, the last message is sent again (the count,
        or the last item, whose ACK may be what was lost).
        """
        s = self.session
        s.forget_replies()
        sysid = s.state.sysid
        last = mavlink.MAVLink_mission_count_message(sysid, 1, len(items), mission_type)
        s.link.send(last)
        sent_at, resent = time.monotonic(), False
        heard_at = sent_at
        sent_any = False
        misses = 0
        while True:
            reply = s.await_reply(lambda m: m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")
                                  and m.mission_type == mission_type, 2 * s.retry.timeout_s)
            if reply is None:
                misses += 1
                # A slow vehicle is waited for: given up only after the retries and the protocol's timeout.
                if misses > TRANSFER_RETRIES and time.monotonic() - heard_at >= PROTOCOL_TIMEOUT_S:
                    raise GcsError(f"mission upload: the vehicle stopped answering ({len(items)} items)")
                s.link.send(last)
                resent = True
                continue
            heard_at = time.monotonic()
            if not resent:
                s.retry.sample(heard_at - sent_at)
            misses = 0
            if reply.get_type() == "MISSION_ACK":
                if reply.type == mavlink.MAV_MISSION_ACCEPTED:
                    if len(items) == 0 or sent_any:
                        return
                    continue  # an ACK left over from an earlier transfer
                raise GcsError(f"mission upload refused: {MISSION_RESULTS.get(reply.type, reply.type)}"
                               f"{s.last_text()}")
            if not 0 <= reply.seq < len(items):
                raise GcsError(f"mission upload: the vehicle asked for item {reply.seq} of {len(items)}")
            sent_any = True
            last = _item_message(items[reply.seq], sysid)
            s.link.send(last)
            sent_at, resent = time.monotonic(), False

    def download(self, mission_type: int = 0) -> list[MissionItem]:
        """MISSION_REQUEST_LIST, then every item by MISSION_REQUEST_INT, with retries; ACKs at the end."""
        s = self.session
        s.forget_replies()
        sysid = s.state.sysid
        count = self._exchange(mavlink.MAVLink_mission_request_list_message(sysid, 1, mission_type),
                               lambda m: m.get_type() == "MISSION_COUNT" and m.mission_type == mission_type,
                               "mission download")
        items: list[MissionItem] = []
        for seq in range(count.count):
            msg = self._exchange(mavlink.MAVLink_mission_request_int_message(sysid, 1, seq, mission_type),
                                 lambda m, seq=seq: m.get_type() == "MISSION_ITEM_INT" and m.seq == seq
                                 and m.mission_type == mission_type, f"mission download: item {seq} of {count.count}")
            items.append(item_from_message(msg))
        s.link.send(mavlink.MAVLink_mission_ack_message(sysid, 1, mavlink.MAV_MISSION_ACCEPTED, mission_type))
        return items

    def _exchange(self, request, match: Callable, what: str):
        """Send ``request`` until a reply ``match`` accepts arrives (timeouts from the measured round trip)."""
        s = self.session
        for attempt in range(TRANSFER_RETRIES):
            s.link.send(request)
            sent_at = time.monotonic()
            reply = s.await_reply(match, s.retry.timeout_s)
            if reply is not None:
                if attempt == 0:
                    s.retry.sample(time.monotonic() - sent_at)
                return reply
        raise GcsError(f"{what}: no answer after {TRANSFER_RETRIES} tries")


def _item_message(item: MissionItem, sysid: int) -> mavlink.MAVLink_mission_item_int_message:
    return mavlink.MAVLink_mission_item_int_message(
        sysid, 1, item.seq, item.frame, item.command, item.current, item.autocontinue, item.param1, item.param2,
        item.param3, item.param4, item.x, item.y, item.z, item.mission_type)
