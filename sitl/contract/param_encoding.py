"""How parameters travel in PARAM_VALUE / PARAM_SET, PX4 style.

INT32 parameters travel byte-wise (the integer's four bytes read as the float field), as MAVSDK and
MAVProxy decode them for a PX4 autopilot.
"""

from __future__ import annotations

import struct


def encode_value(value: float, is_integer: bool) -> float:
    """The float that carries ``value`` in PARAM_VALUE / PARAM_SET (byte-wise for INT32)."""
    if is_integer:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def decode_value(raw: float, is_integer: bool) -> float:
    """Inverse of :func:`encode_value`."""
    if is_integer:
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return float(raw)


def param_name(param_id) -> str:
    """The name in a PARAM_* message's ``param_id`` (bytes or str, NUL-padded)."""
    text = param_id.decode(errors="replace") if isinstance(param_id, bytes) else str(param_id)
    return text.split("\x00", 1)[0]
