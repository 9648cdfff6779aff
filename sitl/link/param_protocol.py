"""The MAVLink parameter protocol, PX4 style (contract section 11), over a :class:`ParameterTable`.

INT32 parameters travel byte-wise (the integer's four bytes read as the float field), as MAVSDK and
MAVProxy decode them for a PX4 autopilot. A list request is answered in bursts, so that heartbeat and
streams keep flowing meanwhile. Writes are echoed to everyone with the exact value; refusals get a
PARAM_ERROR to the sender and an echo of the unchanged value.
"""

from __future__ import annotations

from collections import deque

from pymavlink.dialects.v20 import common as mavlink

from sitl.autopilot.parameter_table import ParameterError, ParameterTable
from sitl.contract.param_encoding import decode_value, encode_value, param_name
from sitl.link.udp import UdpLink

BURST = 20








class ParamService:
    """Serves PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET for one vehicle."""

    def __init__(self, table: ParameterTable, broadcast) -> None:
        self.table = table
        self._broadcast = broadcast
        self._queue: deque[tuple[int, UdpLink, tuple[str, int]]] = deque()

    def _value(self, index: int) -> mavlink.MAVLink_param_value_message:
        param = self.table.entries[index]
        kind = mavlink.MAV_PARAM_TYPE_INT32 if param.is_integer else mavlink.MAV_PARAM_TYPE_REAL32
        return mavlink.MAVLink_param_value_message(param.name.encode(), encode_value(param.get(), param.is_integer),
                                                   kind, len(self.table), index)

    def _error(self, msg, name: str, index: int, code: int, link: UdpLink, addr) -> None:
        link.send(mavlink.MAVLink_param_error_message(msg.get_srcSystem(), msg.get_srcComponent(), name.encode(),
                                                      index, code), addr)

    def handle(self, msg, link: UdpLink, addr) -> None:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            self._queue.extend((i, link, addr) for i in range(len(self.table)))
        elif kind == "PARAM_REQUEST_READ":
            name = param_name(msg.param_id)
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
        index = self.table.index.get(name)
        if index is None:
            self._error(msg, name, -1, ParameterError.DOES_NOT_EXIST, link, addr)
            return
        is_integer = msg.param_type in (mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_UINT32,
                                        mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_UINT16,
                                        mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_UINT8)
        try:
            self.table.set(name, decode_value(msg.param_value, is_integer), is_integer)
        except ParameterError as exc:
            self._error(msg, name, index, exc.code, link, addr)
        self._broadcast(self._value(index))

    def pump(self) -> None:
        """Send the next burst of a pending list."""
        for _ in range(min(BURST, len(self._queue))):
            index, link, addr = self._queue.popleft()
            link.send(self._value(index), addr)
