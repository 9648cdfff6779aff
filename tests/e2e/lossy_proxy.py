"""A UDP proxy between a client and a vehicle that drops, duplicates, delays and reorders datagrams."""

import heapq
import random
import select
import socket
import threading
import time
from dataclasses import dataclass, field


@dataclass
class Impairment:
    """What happens to each datagram in one direction (probabilities, and a delay range in seconds)."""

    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay_s: tuple[float, float] = (0.0, 0.0)


@dataclass
class DirectionStats:
    received: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    forwarded: int = 0


@dataclass
class LossyProxy:
    """Client -> ``port`` (ours) -> the vehicle at ``vehicle_port``, and back, each way impaired.

    The client speaks first (udpout to :attr:`port`); the vehicle sees the proxy as one more peer.
    """

    vehicle_port: int
    uplink: Impairment = field(default_factory=Impairment)
    downlink: Impairment = field(default_factory=Impairment)
    seed: int = 0

    def __post_init__(self):
        self.rng = random.Random(self.seed)
        self.client_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.client_side.bind(("127.0.0.1", 0))
        self.port = self.client_side.getsockname()[1]
        self.vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_side.bind(("127.0.0.1", 0))
        self.client = None
        self.stats = {"up": DirectionStats(), "down": DirectionStats()}
        self._queue: list = []  # (due, order, socket, data, address)
        self._held: dict[str, tuple] = {}
        self._order = 0
        self._running = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def close(self):
        self._running = False
        self._thread.join()
        self.client_side.close()
        self.vehicle_side.close()

    def _schedule(self, direction: str, data: bytes) -> None:
        imp = self.uplink if direction == "up" else self.downlink
        stats = self.stats[direction]
        stats.received += 1
        if self.rng.random() < imp.loss:
            stats.dropped += 1
            return
        copies = 2 if self.rng.random() < imp.duplicate else 1
        stats.duplicated += copies - 1
        sock, addr = ((self.vehicle_side, ("127.0.0.1", self.vehicle_port)) if direction == "up"
                      else (self.client_side, self.client))
        for _ in range(copies):
            if self.rng.random() < imp.reorder and direction not in self._held:
                self._held[direction] = (sock, data, addr)  # goes out after the next one
                stats.reordered += 1
                continue
            self._push(sock, data, addr, imp)
            held = self._held.pop(direction, None)
            if held is not None:
                self._push(*held, imp)

    def _push(self, sock, data, addr, imp: Impairment) -> None:
        due = time.monotonic() + self.rng.uniform(*imp.delay_s)
        self._order += 1
        heapq.heappush(self._queue, (due, self._order, sock, data, addr))

    def _run(self):
        while self._running:
            timeout = 0.01
            if self._queue:
                timeout = max(0.0, min(timeout, self._queue[0][0] - time.monotonic()))
            ready, _, _ = select.select([self.client_side, self.vehicle_side], [], [], timeout)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                if sock is self.client_side:
                    self.client = addr
                    self._schedule("up", data)
                elif self.client is not None:
                    self._schedule("down", data)
            now = time.monotonic()
            while self._queue and self._queue[0][0] <= now:
                _, _, sock, data, addr = heapq.heappop(self._queue)
                try:
                    sock.sendto(data, addr)
                    self.stats["up" if sock is self.vehicle_side else "down"].forwarded += 1
                except OSError:
                    pass
