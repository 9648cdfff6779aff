"""What every request-reply exchange with the vehicle shares: the error a script stops on, retries and timeouts.

The session (:mod:`gcs_tools.client.session`) and its protocol clients (:mod:`gcs_tools.client.parameters`,
:mod:`gcs_tools.client.mission_transfer`) all read these. Protocol timeouts are wall time: the link's latency is.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

ACK_TIMEOUT_S = 1.0
"""How long a command or a single parameter request waits for its answer before it is sent again."""
RETRIES = 5
"""Tries of a command or a single parameter request."""
TRANSFER_RETRIES = 25
"""Silences (each one measured round trip long) a mission or parameter-list transfer survives."""
PROTOCOL_TIMEOUT_S = 5.0
"""An upload is given up only after :data:`TRANSFER_RETRIES` and this long without an answer (PX4's mission
protocol timeout), however short the measured round trip made the retries."""
PROTOCOL_REPLIES = {"COMMAND_ACK", "PARAM_VALUE", "PARAM_ERROR", "MISSION_REQUEST_INT", "MISSION_REQUEST",
                    "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM_INT"}
"""The replies the session keeps in its inbox for a protocol waiting on them."""


class GcsError(Exception):
    """A refusal, a timeout or a lost vehicle: the one-line reason a script stops."""


def result_names(enum: str, prefix: str) -> dict[int, str]:
    """Value -> short name of a MAVLink result enum (``MAV_RESULT_DENIED`` -> ``DENIED``), for error messages."""
    return {k: v.name.removeprefix(prefix) for k, v in mavlink.enums[enum].items()}
