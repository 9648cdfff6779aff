"""A Zenoh router for vehicles and subscribers to meet at: ``bicopter-gcs router``.

Zenoh peers do not route for each other, so a ground station that hears several vehicles connects to a
router they all connect to. Eclipse's ``zenohd`` is one; where it is not installed (or its image cannot
be pulled, as the compose stack assumes) this session of the Python binding in router mode does the same
job: it forwards every key between the sessions connected to it and keeps nothing. A vehicle connects to
it as a client (``docker/zenoh-sitl.json5``); subscribers connect as clients or as peers
(:func:`sitl.contract.zenoh_keys.client_config`). Two peers that listen nowhere do not hear each other
through it.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable


def run_router(listen: list[str], say: Callable[[str], None] = print, stop: threading.Event | None = None) -> None:
    """Open a router listening on ``listen`` and keep it until SIGTERM, SIGINT or ``stop`` is set.

    Raises ``OSError`` when an endpoint cannot be listened on (a busy port, a bad address).
    """
    import zenoh

    from sitl.contract.zenoh_keys import router_config

    stop = stop or threading.Event()
    try:
        session = zenoh.open(router_config(*listen))
    except Exception as exc:  # noqa: BLE001 - zenoh raises its own ZError for a busy or malformed endpoint
        raise OSError(f"cannot open a Zenoh router on {', '.join(listen)}: {exc}") from None
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGTERM, signal.SIGINT):
            previous[signum] = signal.signal(signum, lambda *_: stop.set())
    try:
        say(f"zenoh router {session.zid()} listening on {', '.join(listen)}")
        stop.wait()
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        session.close()
    say("zenoh router: stopped")
