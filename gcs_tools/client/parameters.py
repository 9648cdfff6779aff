"""The parameter protocol from the ground station's side: read, write and list, with retries, as QGroundControl does.

INT32 parameters travel as their bytes in the float field (PX4's convention,
:mod:`sitl.contract.param_encoding`); the values returned here are decoded.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.client.protocol import ACK_TIMEOUT_S, RETRIES, TRANSFER_RETRIES, GcsError
from sitl.contract.param_encoding import decode_value, encode_value, param_name

if TYPE_CHECKING:
    from gcs_tools.client.session import VehicleSession

PARAM_BURST = 10
"""Missing parameters asked for by index at a time, when the list stream left gaps."""
INTEGER_TYPES = {mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_UINT32, mavlink.MAV_PARAM_TYPE_INT16,
                 mavlink.MAV_PARAM_TYPE_UINT16, mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_UINT8}


def _about(name: str):
    return lambda m: m.get_type() in ("PARAM_VALUE", "PARAM_ERROR") and param_name(m.param_id) == name


class ParameterClient:
    """A vehicle's parameters, through its :class:`~gcs_tools.client.session.VehicleSession` (``session.params``)."""

    def __init__(self, session: VehicleSession) -> None:
        self.session = session

    def get(self, name: str) -> tuple[float, int]:
        """PARAM_REQUEST_READ by name with retries; returns (value, MAV_PARAM_TYPE)."""
        s = self.session
        s.forget_replies()  # late or duplicated replies to an earlier request must not answer this one
        for _ in range(RETRIES):
            s.link.send(mavlink.MAVLink_param_request_read_message(s.state.sysid, 1, name.encode(), -1))
            reply = s.await_reply(_about(name), ACK_TIMEOUT_S)
            if reply is None:
                continue
            if reply.get_type() == "PARAM_ERROR":
                raise GcsError(f"parameter {name}: the vehicle has no such parameter (error {reply.error})")
            return decode_value(reply.param_value, reply.param_type in INTEGER_TYPES), reply.param_type
        raise GcsError(f"parameter {name}: no answer after {RETRIES} tries")

    def set(self, name: str, value: float) -> float:
        """Read the parameter's type, PARAM_SET it, retry until echoed; returns the value the vehicle holds."""
        s = self.session
        _, kind = self.get(name)
        integer = kind in INTEGER_TYPES
        texts_before = len(s.state.statustexts)
        for _ in range(RETRIES):
            s.link.send(mavlink.MAVLink_param_set_message(s.state.sysid, 1, name.encode(),
                                                          encode_value(value, integer), kind))
            echo = s.await_reply(_about(name), ACK_TIMEOUT_S)
            if echo is None:
                continue
            said = s.state.statustexts[texts_before:]
            because = f": {said[-1]}" if said else ""
            if echo.get_type() == "PARAM_ERROR":
                raise GcsError(f"parameter {name} = {value:g} refused (error {echo.error}){because}")
            held = decode_value(echo.param_value, integer)
            if not math.isclose(held, value, rel_tol=1e-6, abs_tol=1e-9):
                raise GcsError(f"parameter {name} = {value:g} refused: the vehicle kept {held:g}{because}")
            return held
        raise GcsError(f"parameter {name}: no answer after {RETRIES} tries")

    def list(self) -> dict[str, float]:
        """PARAM_REQUEST_LIST, then PARAM_REQUEST_READ by index for whatever the stream missed (retries).

        Returns every parameter by name, as QGroundControl collects them.
        """
        s = self.session
        s.forget_replies()
        values: dict[int, tuple[str, float]] = {}
        count = None
        s.link.send(mavlink.MAVLink_param_request_list_message(s.state.sysid, 1))
        quiet_since = time.monotonic()
        while count is None or len(values) < count:
            reply = s.await_reply(lambda m: m.get_type() == "PARAM_VALUE", s.retry.timeout_s)
            if reply is not None:
                count = reply.param_count
                if 0 <= reply.param_index < count and reply.param_index not in values:
                    values[reply.param_index] = (param_name(reply.param_id), decode_value(reply.param_value,
                                                                                reply.param_type in INTEGER_TYPES))
                    quiet_since = time.monotonic()
                continue
            if time.monotonic() - quiet_since > s.retry.timeout_s * TRANSFER_RETRIES:
                raise GcsError(f"parameter list: {len(values)} of {count or '?'} after {TRANSFER_RETRIES} tries")
            if count is None:
                s.link.send(mavlink.MAVLink_param_request_list_message(s.state.sysid, 1))
                continue
            for index in [i for i in range(count) if i not in values][:PARAM_BURST]:
                s.link.send(mavlink.MAVLink_param_request_read_message(s.state.sysid, 1, b"", index))
        return dict(values.values())
