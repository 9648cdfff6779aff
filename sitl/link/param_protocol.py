"""The MAVLink parameter protocol, PX4 style, over a :class:`ParameterTable`.

INT32 parameters travel byte-wise (the integer's four bytes read as the float field), as MAVSDK and
MAVProxy decode them for a PX4 autopilot. A list request is answered in bursts, so that heartbeat and
streams keep flowing meanwhile. Writes are echoed to everyone with the exact value; refusals get a
PARAM_ERROR to the sender and an echo of the unchanged value.

Parameter cache (PX4's ``_HASH_CHECK``): a list request is answered first with a PARAM_VALUE named
``_HASH_CHECK`` (UINT32, index 65535) whose value is the CRC-32 of every parameter's name and value
bytes in name order, as QGroundControl computes it over its cache; it is also served by name. A
ground station whose cache matches writes the hash back (PARAM_SET ``_HASH_CHECK``), and the rest of
its list is not sent: QGroundControl then connects without downloading the parameters.

A write that changed a value is announced once more on every link :data:`CHANGE_NOTICE_S` of wall time
later, as a change notification apart from the echo: MAVSDK takes the echo as its write's answer and tells
its parameter subscriptions only of values that come unasked once that write is done (its failure plugin
follows SYS_FAILURE_EN that way; sent in the echo's datagram, the notice was sometimes taken as a second
answer).
"""

from __future__ import annotations

import struct
import time
import zlib
from collections import deque

from pymavlink.dialects.v20 import common as mavlink

from sitl.autopilot.parameter_table import ParameterError, ParameterTable
from sitl.contract.param_encoding import decode_value, encode_value, param_name
from sitl.link.udp import UdpLink

BURST = 20
HASH_CHECK = "_HASH_CHECK"
UNSOLICITED_INDEX = 65535
CHANGE_NOTICE_S = 0.1


def _crc32_raw(data: bytes, state: int) -> int:
    """The plain table CRC-32 (no initial or final inversion) that PX4 and QGroundControl chain."""
    return ~zlib.crc32(data, ~state & 0xFFFFFFFF) & 0xFFFFFFFF


def parameter_hash(table: ParameterTable) -> int:
    """``_HASH_CHECK``: CRC-32 over each parameter's name, then its four value bytes (REAL32 or INT32,
    little-endian), in name order, seeded with zero."""
    crc = 0
    for param in sorted(table.entries, key=lambda p: p.name):
        value = param.get()
        raw = struct.pack("<i", int(value)) if param.is_integer else struct.pack("<f", value)
        crc = _crc32_raw(raw, _crc32_raw(param.name.encode(), crc))
    return crc

class ParamService:
    """Serves PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET for one vehicle."""

    def __init__(self, table: ParameterTable, broadcast) -> None:
        self.table = table
        self._broadcast = broadcast
        self._queue: deque[tuple[int, UdpLink, tuple[str, int]]] = deque()
        self._changed: deque[tuple[int, float]] = deque()

    def _value(self, index: int) -> mavlink.MAVLink_param_value_message:
        param = self.table.entries[index]
        kind = mavlink.MAV_PARAM_TYPE_INT32 if param.is_integer else mavlink.MAV_PARAM_TYPE_REAL32
        return mavlink.MAVLink_param_value_message(param.name.encode(), encode_value(param.get(), param.is_integer),
                                                   kind, len(self.table), index)

    def _hash_value(self) -> mavlink.MAVLink_param_value_message:
        raw = struct.unpack("<f", struct.pack("<I", parameter_hash(self.table)))[0]
        return mavlink.MAVLink_param_value_message(HASH_CHECK.encode(), raw, mavlink.MAV_PARAM_TYPE_UINT32,
                                                   len(self.table), UNSOLICITED_INDEX)

    def _error(self, msg, name: str, index: int, code: int, link: UdpLink, addr) -> None:
        link.send(mavlink.MAVLink_param_error_message(msg.get_srcSystem(), msg.get_srcComponent(), name.encode(),
                                                      index, code), addr)

    def handle(self, msg, link: UdpLink, addr) -> None:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            link.send(self._hash_value(), addr)
            self._queue.extend((i, link, addr) for i in range(len(self.table)))
        elif kind == "PARAM_REQUEST_READ":
            name = param_name(msg.param_id)
            if msg.param_index < 0 and name == HASH_CHECK:
                link.send(self._hash_value(), addr)
                return
            index = msg.param_index if msg.param_index >= 0 else self.table.index.get(name, -1)
            if 0 <= index < len(self.table):
                link.send(self._value(index), addr)
            else:
                self._error(msg, name if msg.param_index < 0 else "", msg.param_index,
                            ParameterError.DOES_NOT_EXIST, link, addr)
        elif kind == "PARAM_SET":
            self._set(msg, link, addr)

    def _set(self, msg, link: UdpLink, addr) -> None:
        name = param_name(msg.param_id)
        if name == HASH_CHECK:  # the ground station's cache matches: the rest of its list is not needed
            self._queue = deque(entry for entry in self._queue if entry[2] != addr)
            return
        index = self.table.index.get(name)
        if index is None:
            self._error(msg, name, -1, ParameterError.DOES_NOT_EXIST, link, addr)
            return
        is_integer = msg.param_type in (mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_UINT32,
                                        mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_UINT16,
                                        mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_UINT8)
        try:
            self.set(name, decode_value(msg.param_value, is_integer), is_integer)
        except ParameterError as exc:
            self._error(msg, name, index, exc.code, link, addr)
            self._broadcast(self._value(index))

    def set(self, name: str, value: float, is_integer: bool | None = None) -> float:
        """Write a parameter and announce it as a PARAM_SET's change is (the PARAM_VALUE at once, and again
        after the change notice's delay); returns the value held. Raises ParameterError when refused."""
        index = self.table.index.get(name, -1)
        held = self.table.set(name, value, is_integer)
        self._changed.append((index, time.monotonic() + CHANGE_NOTICE_S))
        self._broadcast(self._value(index))
        return held

    def reset_to_defaults(self) -> int:
        """Every parameter back to its default (PREFLIGHT_STORAGE 2); each changed one is announced in a
        PARAM_VALUE, as a PARAM_SET's change is. Returns how many changed."""
        changed = self.table.reset_to_defaults()
        for name in changed:
            self._broadcast(self._value(self.table.index[name]))
        return len(changed)

    @property
    def pending(self) -> bool:
        """A parameter list is being sent (a burst per tick), or a change is to be announced."""
        return bool(self._queue or self._changed)

    def pump(self) -> None:
        """Announce the changes whose notice is due; send the next burst of a pending list."""
        now = time.monotonic()
        while self._changed and self._changed[0][1] <= now:
            self._broadcast(self._value(self._changed.popleft()[0]))
        for _ in range(min(BURST, len(self._queue))):
            index, link, addr = self._queue.popleft()
            link.send(self._value(index), addr)
