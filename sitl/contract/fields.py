"""Reading numbers out of received MAVLink fields without trusting them.

Every float of a command may be NaN (MAVLink: "unset, use the default"; MAVSDK sends NaN in every
parameter it does not use, e.g. param2 of a plain disarm), infinite, or far outside the integer range
that a field standing for an enum, an id or an index can take. Python's ``int()`` raises on the first
two and gives an arbitrary integer for the third, so received floats are turned into integers only
here, and every caller says what an unset value means.
"""

from __future__ import annotations

import math

INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1


def param_int(value: float, default: int | None = None, low: int = INT32_MIN, high: int = INT32_MAX) -> int | None:
    """The integer a float command parameter carries, or ``None`` where it carries none.

    NaN means unset and gives ``default``; an infinite value, a fraction, or one outside
    ``[low, high]`` gives ``None`` (the caller answers DENIED).
    """
    if math.isnan(value):
        return default
    if not math.isfinite(value) or value != math.floor(value) or not low <= value <= high:
        return None
    return int(value)
