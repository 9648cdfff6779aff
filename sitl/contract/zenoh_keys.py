"""The Zenoh key space's encodings and session configurations, shared by the vehicle and its clients.

See :mod:`sitl.link.zenoh_telemetry` for the keys. ``zenoh`` is imported only by the functions that
build a session configuration, so that reading a recorded sample needs no Zenoh.
"""

from __future__ import annotations

import json

STATE_FORMAT = "<13d"
"""truth, estimate, reference: t_s then the 12 states, float64 little-endian."""
INPUT_FORMAT = "<9d"
"""input: t_s, u commanded (4), u applied (4) [N]."""
WIND_FORMAT = "<4d"
"""wind: t_s, the air's velocity NED [m/s] (steady wind, gust and turbulence the vehicle flies through)."""
BATTERY_FORMAT = "<5d"
"""battery: t_s, the pack's voltage [V], current [A], charge drawn [mAh] and remaining (0..1), the order of
the flight log's battery series (what BATTERY_STATUS carries, unrounded)."""
DEFAULT_PORT = 7447

ROOT = "bicopter"
"""Every key is ``bicopter/<sysid>/<series>``."""
TRUTH, ESTIMATE, REFERENCE, INPUT, WIND, BATTERY, STATUS = (
    "truth", "estimate", "reference", "input", "wind", "battery", "status")
SERIES = (TRUTH, ESTIMATE, REFERENCE, INPUT, WIND, BATTERY, STATUS)
"""The series each vehicle publishes (binary, the formats above; ``status`` is JSON)."""
STATE_SERIES = (TRUTH, ESTIMATE, REFERENCE)
"""The series in :data:`STATE_FORMAT`."""
EVERY_KEY = f"{ROOT}/**"
"""Every key of every vehicle (the logger's subscription; queryables included)."""
EVERY_SERIES = f"{ROOT}/*/*"
"""Every series of every vehicle (the live view's subscription)."""


def vehicle_prefix(sysid: int) -> str:
    """The key prefix of vehicle ``sysid``: ``bicopter/<sysid>``."""
    return f"{ROOT}/{sysid}"


def default_config(instance: int = 0):
    """Peer, listening on loopback only, multicast scouting off."""
    import zenoh

    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{DEFAULT_PORT + instance}"]))
    config.insert_json5("scouting/multicast/enabled", "false")
    return config


def client_config(*endpoints: str):
    """A session that connects to each of ``endpoints`` (e.g. ``tcp/127.0.0.1:7447``), multicast scouting off.

    Zenoh peers do not route for each other: to hear several vehicles, connect to each (or to a router)."""
    import zenoh

    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("connect/endpoints", json.dumps(list(endpoints)))
    config.insert_json5("listen/endpoints", "[]")
    config.insert_json5("scouting/multicast/enabled", "false")
    return config


def router_config(*listen: str):
    """A router (zenohd's role) listening on each of ``listen`` (e.g. ``tcp/0.0.0.0:7447``), multicast
    scouting off: vehicles and subscribers that connect to it hear each other through it."""
    import zenoh

    config = zenoh.Config()
    config.insert_json5("mode", '"router"')
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("scouting/multicast/enabled", "false")
    return config
