"""Each test process's own vehicle instances and loopback ports, so that pytest-xdist workers never meet.

A vehicle of instance ``n`` binds UDP 14580+n (API) and 18570+n (GCS) and Zenoh TCP 7447+n, and its
API link sends to 14540+n (a client listens there). The instances handed out here are 11..50: in that
span 14540+a is never 14580+b (they would meet at a distance of 40), none sends to 14550 (QGroundControl's
port, where every vehicle's GCS link sends) and none is a user's own vehicle at instance 0. Each xdist
worker (``PYTEST_XDIST_WORKER`` gwK of ``PYTEST_XDIST_WORKER_COUNT``) takes an equal block of them, and
a block of 1000 other ports from 20000 up (below Linux's ephemeral range, clear of every instance port).
Without xdist the process is worker 0 of 1.

Two suites on one machine (a developer's run beside a CI run) each take a slot of their own:
``BICOPTER_TEST_SLOT`` 0 (the default), 1 or 2 moves the instances by 80 (91..130, 171..210: 14540+a of
one slot is never 14580+b of another) and the ports by 10000.

Tests take them from the ``lane`` fixture (``tests/conftest.py``); helpers that need them at import
(``tests/e2e/mavclient.py``) use :data:`LANE`. Temporary paths are pytest's ``tmp_path``, which xdist
already keeps per worker.
"""

from __future__ import annotations

import itertools
import os
import socket
from dataclasses import dataclass, field

SLOTS = 3
INSTANCE_SPAN = 40
PORTS_PER_WORKER = 1000


def _slot() -> int:
    text = os.environ.get("BICOPTER_TEST_SLOT", "0")
    if text not in {str(k) for k in range(SLOTS)}:
        raise RuntimeError(f"BICOPTER_TEST_SLOT={text!r}: 0 to {SLOTS - 1}")
    return int(text)


SLOT = _slot()
FIRST_INSTANCE = 11 + 80 * SLOT
FIRST_PORT = 20000 + 10000 * SLOT


def _worker() -> tuple[int, int]:
    name = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    count = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    return int(name.removeprefix("gw")), max(count, 1)


def _free(port: int) -> bool:
    """Can both a TCP and a UDP socket bind ``port`` on 127.0.0.1 now?"""
    for kind in (socket.SOCK_STREAM, socket.SOCK_DGRAM):
        with socket.socket(socket.AF_INET, kind) as probe:
            try:
                probe.bind(("127.0.0.1", port))
            except OSError:
                return False
    return True


@dataclass
class Lane:
    """One worker's vehicle instances and ports."""

    worker: int
    workers: int
    _next_port: itertools.count = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.instances < 4:
            raise RuntimeError(f"{self.workers} xdist workers leave {self.instances} vehicle instances each: "
                               f"at most {INSTANCE_SPAN // 4} workers")
        self._next_port = itertools.count(FIRST_PORT + self.worker * PORTS_PER_WORKER)

    @property
    def instances(self) -> int:
        """How many vehicle instances this worker has."""
        return INSTANCE_SPAN // self.workers

    def instance(self, i: int = 0) -> int:
        """This worker's ``i``-th vehicle instance (sysid ``instance + 1``)."""
        if not 0 <= i < self.instances:
            raise IndexError(f"instance {i}: this worker has {self.instances}")
        return FIRST_INSTANCE + self.worker * self.instances + i

    def port(self) -> int:
        """A loopback port of this worker's, free for TCP and UDP now, never handed out before in this process."""
        last = FIRST_PORT + (self.worker + 1) * PORTS_PER_WORKER
        for port in self._next_port:
            if port >= last:
                raise RuntimeError(f"worker {self.worker} has used all its {PORTS_PER_WORKER} ports")
            if _free(port):
                return port
        raise AssertionError("unreachable")

    def ports(self, n: int) -> int:
        """The first of ``n`` consecutive ports of this worker's, free now (for a program that takes the next)."""
        while True:
            first = self.port()
            if all(self.port() == first + i for i in range(1, n)):
                return first


LANE = Lane(*_worker())
"""This process's lane."""
