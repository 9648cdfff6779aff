"""Fuzzing the vehicle's MAVLink input (`bicopter-fuzz` and the tests).

:class:`DatagramFuzzer` makes hostile datagrams of seven kinds: random bytes; valid frames of every
message of the common dialect with random fields, addressed to another system; the same addressed to us
(target 0 or our id); frames cut short; frames with bytes appended or a length byte that lies; frames
whose CRC is wrong; frames with a corrupted payload. :class:`FuzzHarness` runs a real vehicle
(:class:`~sitl.process.runtime.Sitl`, lockstep, its real UDP links on loopback), sends it datagrams, keeps it
ticking, and checks after every datagram that nothing raised and, for every kind but "addressed", that
the vehicle's state (mode, arming, missions, parameters, stream rates, offboard setpoint) did not
change; it also listens to the vehicle's heartbeats and reports the longest gap in wall time.
"""

from __future__ import annotations

import math
import socket
import struct
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from sitl.contract.wire import pack_frame

KINDS = ("random_bytes", "foreign", "addressed", "truncated", "oversized", "bad_crc", "corrupted")
INT_RANGES = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535), "int16_t": (-32768, 32767),
              "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1), "uint64_t": (0, 2**64 - 1),
              "int64_t": (-2**63, 2**63 - 1)}
SPECIAL_FLOATS = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1e38, -1e38, 1e-45)
MESSAGE_CLASSES = sorted(mavlink.mavlink_map.values(), key=lambda c: c.id)
NAN = math.nan
COMMANDS = [  # (command, params 1-7) the vehicle would accept in some state
    (400, (1, 0, 0, 0, 0, 0, 0)), (400, (0, 21196, 0, 0, 0, 0, 0)), (176, (1, 4, 3, 0, 0, 0, 0)),
    (176, (1, 3, 0, 0, 0, 0, 0)), (22, (NAN,) * 7), (21, (0, 0, 0, NAN, NAN, NAN, NAN)), (20, (0,) * 7),
    (511, (33, 1000, 0, 0, 0, 0, 0)), (512, (148, 0, 0, 0, 0, 0, 0)), (300, (0,) * 7), (224, (0,) * 7),
    (178, (1, 3.0, -1, 0, 0, 0, 0)),
]
PARAMETERS = [("MIS_TAKEOFF_ALT", 3.0), ("MPC_XY_CRUISE", 2.0), ("BIC_LQG", 0.0), ("BIC_PAYLOAD_KG", 0.3),
              ("NAV_ACC_RAD", 1.0), ("GF_MAX_HOR_DIST", 50.0), ("COM_OF_LOSS_T", 2.0)]


class DatagramFuzzer:
    """Seeded generator of hostile datagrams for a vehicle with system id ``sysid``."""

    def __init__(self, sysid: int, seed: int = 0) -> None:
        self.sysid = sysid
        self.rng = np.random.default_rng(seed)
        self.encoder = mavlink.MAVLink(None, srcSystem=200, srcComponent=190)

    def _value(self, kind: str):
        rng = self.rng
        if kind in ("float", "double"):
            if rng.random() < 0.2:
                return SPECIAL_FLOATS[rng.integers(len(SPECIAL_FLOATS))]
            return float(rng.normal(0.0, 10.0 ** rng.integers(0, 6)))
        if kind.startswith("char"):
            return bytes(rng.integers(0, 256, size=1, dtype=np.uint8))
        lo, hi = INT_RANGES[kind]
        if rng.random() < 0.3:
            return int((lo, hi, 0, 1)[rng.integers(4)])
        return int(rng.integers(lo, hi, endpoint=True, dtype=np.uint64 if lo == 0 else np.int64))

    def message(self, addressed: bool) -> mavlink.MAVLink_message:
        """A message with random fields (targets ours or not, as asked): half the time of a random type,
        half the time one the vehicle acts on, with values it would accept."""
        if self.rng.random() < 0.5:
            return self._plausible(addressed)
        cls = MESSAGE_CLASSES[self.rng.integers(len(MESSAGE_CLASSES))]
        values = []
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))  # array_lengths: wire order
        for name, kind in zip(cls.fieldnames, cls.fieldtypes, strict=True):
            length = lengths[name]
            if name == "target_system":
                values.append(int(self.rng.choice([0, self.sysid])) if addressed else self._foreign_system())
            elif name == "target_component":
                values.append(int(self.rng.choice([0, 1])) if addressed else int(self.rng.integers(2, 256)))
            elif kind == "char":
                size = int(self.rng.integers(0, length + 1)) if length else 1
                values.append(bytes(self.rng.integers(32, 127, size=size, dtype=np.uint8)))
            elif length:
                values.append([self._value(kind) for _ in range(length)])
            else:
                values.append(self._value(kind))
        return cls(*values)

    def _plausible(self, addressed: bool) -> mavlink.MAVLink_message:
        """A command, parameter write, mission or setpoint message that would take effect if addressed."""
        rng = self.rng
        system = int(rng.choice([0, self.sysid])) if addressed else self._foreign_system()
        component = int(rng.choice([0, 1])) if addressed else int(rng.integers(2, 256))
        choice = int(rng.integers(6))
        if choice <= 1:
            command, params = COMMANDS[int(rng.integers(len(COMMANDS)))]
            values = [float(p) for p in params]
            if choice == 0:
                return mavlink.MAVLink_command_long_message(system, component, command, 0, *values)
            return mavlink.MAVLink_command_int_message(system, component, 3, command, 0, 0, *values[:4],
                                                       0, 0, values[6])
        if choice == 2:
            name, value = PARAMETERS[int(rng.integers(len(PARAMETERS)))]
            return mavlink.MAVLink_param_set_message(system, component, name.encode(), value, 9)
        if choice == 3:
            return mavlink.MAVLink_mission_count_message(system, component, int(rng.integers(1, 5)),
                                                         int(rng.integers(0, 3)))
        if choice == 4:
            return mavlink.MAVLink_mission_clear_all_message(system, component, int(rng.integers(0, 3)))
        return mavlink.MAVLink_set_position_target_local_ned_message(
            0, system, component, 1, 0x0DF8, *rng.uniform(-5, 5, 2), -2.0, 0, 0, 0, 0, 0, 0, 0, 0)

    def _foreign_system(self) -> int:
        while True:
            value = int(self.rng.integers(1, 256))
            if value != self.sysid:
                return value

    def frame(self, addressed: bool) -> bytes:
        while True:
            msg = self.message(addressed)
            try:
                return pack_frame(msg, self.encoder)
            except (struct.error, TypeError, ValueError, OverflowError):
                continue  # a value this message's struct cannot hold: draw again

    def datagram(self, kind: str) -> bytes:
        """One datagram of ``kind`` (one of :data:`KINDS`)."""
        rng = self.rng
        if kind == "random_bytes":
            data = bytearray(rng.integers(0, 256, size=int(rng.integers(0, 300)), dtype=np.uint8))
            if data and rng.random() < 0.5:
                data[0] = 0xFD  # looks like the start of a frame
            return bytes(data)
        if kind == "foreign":
            return self.frame(addressed=False)
        if kind == "addressed":
            return self.frame(addressed=True)
        if kind == "oversized" and rng.random() < 0.5:  # an intact (foreign) frame, then garbage
            tail = rng.integers(0, 256, size=int(rng.integers(1, 400)), dtype=np.uint8)
            return self.frame(addressed=False) + bytes(tail)
        # Broken frames are addressed to us half the time: only the checks on the frame keep them out.
        frame = bytearray(self.frame(addressed=bool(rng.random() < 0.5)))
        if kind == "truncated":
            return bytes(frame[:int(rng.integers(0, len(frame)))])
        if kind == "oversized":
            frame[1] = min(255, frame[1] + int(rng.integers(1, 100)))  # the length byte promises more
            return bytes(frame)
        if kind == "bad_crc":
            frame[10 + frame[1]] ^= 1 + int(rng.integers(0, 255))
            return bytes(frame)
        if kind == "corrupted":
            if frame[1]:
                frame[10 + int(rng.integers(0, frame[1]))] ^= 1 + int(rng.integers(0, 255))
            else:
                frame[7] ^= 0xFF  # the message id
            return bytes(frame)
        raise ValueError(f"unknown datagram kind {kind!r}")


HEARTBEAT_GAP_LIMIT_S = 1.5
"""The longest a vehicle may work without a heartbeat (it sends one at least every second of wall time)."""
SILENCE_LIMIT_S = 30.0
"""The longest wall-clock silence taken for a loaded machine's, not a vehicle that waits instead of working."""


class HeartbeatMeter:
    """Listens where a vehicle's API link sends unprompted and measures the gaps between its heartbeats.

    The vehicle runs in this process, so a gap is measured in this process's CPU time (``max_gap_s``): on an
    idle machine that is the wall time, and on a loaded one it leaves out the time the machine gave to
    others, which no vehicle can be blamed for. A vehicle that waits instead of working does not use CPU
    time; ``max_wall_gap_s`` (wall time) catches that, against a limit far above any load's.
    """

    def __init__(self, instance: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 14540 + instance))  # the vehicle's API remote
        self.sock.setblocking(False)
        self.heartbeats = 0
        self.max_gap_s = 0.0
        self.max_wall_gap_s = 0.0
        self.restart()

    def restart(self) -> None:
        """Start measuring afresh (after a vehicle was replaced on purpose)."""
        self._last, self._last_cpu = time.monotonic(), time.process_time()

    def drain(self) -> None:
        """Count the heartbeats (MAVLink 2 frames of message id 0) that arrived since the last call."""
        while True:
            try:
                data = self.sock.recv(65535)
            except BlockingIOError:
                return
            if len(data) > 9 and data[0] == 0xFD and data[7] == 0 and data[8] == 0 and data[9] == 0:
                now, cpu = time.monotonic(), time.process_time()
                self.max_wall_gap_s = max(self.max_wall_gap_s, now - self._last)
                self.max_gap_s = max(self.max_gap_s, cpu - self._last_cpu)
                self._last, self._last_cpu = now, cpu
                self.heartbeats += 1

    def close(self) -> None:
        self.sock.close()


FLIGHT, MISSION, PROGRESS, PARAMS, RATES, SETPOINT, UPLOAD, SPEED, TARGET, HOME, STICKS = (
    "flight", "mission", "progress", "params", "rates", "setpoint", "upload", "speed", "target", "home", "sticks")
"""The parts of a vehicle's state (:func:`state_aspects`)."""


def state_aspects(sitl) -> dict[str, object]:
    """A vehicle's state in the parts a message may change: what the fuzzers compare before and after."""
    ap, server = sitl.autopilot, sitl.server
    sp = ap.offboard.setpoint
    return {
        FLIGHT: (ap.mode, ap.armed, ap.landed_state, ap.terminated),
        MISSION: (tuple(ap.missions.items), tuple(tuple(v) for v in server.missions.stores.values())),
        PROGRESS: (ap.missions.seq, ap.missions.state),
        PARAMS: tuple(p.get() for p in server.params.table.entries),
        RATES: tuple(server.scheduler.rates_hz.items()),
        SETPOINT: None if sp is None else (sp.position_m, sp.velocity_m_s, sp.acceleration_m_s2, sp.yaw_rad,
                                           sp.yaw_rate_rad_s, sp.attitude_rad, sp.body_rates_rad_s, sp.thrust),
        UPLOAD: server.missions.upload_in_progress,
        SPEED: ap.missions.speed_override_m_s,
        TARGET: (tuple(ap.guidance.target()), ap.guidance.yaw_rad,
                 None if ap.guidance.roi is None else tuple(ap.guidance.roi)),
        HOME: tuple(ap.home_ned),
        STICKS: (ap.sticks.received_s, ap.sticks.pitch, ap.sticks.roll, ap.sticks.throttle, ap.sticks.yaw,
                 ap.sticks.rc_received_s, tuple(ap.sticks.rc_pulses)),
    }


@dataclass
class FuzzReport:
    datagrams: int = 0
    by_kind: dict[str, int] = field(default_factory=dict)
    faults: list[str] = field(default_factory=list)
    state_changes: list[str] = field(default_factory=list)
    heartbeats: int = 0
    max_heartbeat_gap_s: float = 0.0
    """In this process's CPU time (:class:`HeartbeatMeter`)."""
    max_heartbeat_wall_gap_s: float = 0.0
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return (not self.faults and not self.state_changes and self.max_heartbeat_gap_s <= HEARTBEAT_GAP_LIMIT_S
                and self.max_heartbeat_wall_gap_s <= SILENCE_LIMIT_S)


class FuzzHarness:
    """A real vehicle in this process (lockstep, UDP on loopback) and the checks around it.

    Parameters
    ----------
    instance : int
        Its port offset (``bicopter-sitl --instance``): pick one no other vehicle uses.
    """

    def __init__(self, instance: int = 40, seed: int = 0) -> None:
        from sitl.model.config import load_config
        from sitl.process.runtime import Sitl, SitlSettings

        self._logs = tempfile.TemporaryDirectory(prefix="bicopter-fuzz-logs-")  # never the user's own logs
        self.sitl = Sitl(load_config(), SitlSettings(speedup=0.0, instance=instance, zenoh=False, seed=seed,
                                                     storage_dir=Path(self._logs.name), flight_log=False))
        self.sysid = self.sitl.settings.system_id
        self.vehicle_port = 14580 + instance
        self.meter = HeartbeatMeter(instance)
        self.sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.report = FuzzReport()

    def close(self) -> None:
        self.sitl.shutdown()
        self._logs.cleanup()
        self.meter.close()
        self.sender.close()

    def snapshot(self) -> dict:
        """Everything a stray datagram must not change."""
        return state_aspects(self.sitl)

    def _drain_heartbeats(self) -> None:
        self.meter.drain()
        self.report.heartbeats, self.report.max_heartbeat_gap_s = self.meter.heartbeats, self.meter.max_gap_s
        self.report.max_heartbeat_wall_gap_s = self.meter.max_wall_gap_s

    def step(self) -> None:
        """One tick of the vehicle, as `bicopter-sitl`'s loop does it."""
        self.sitl.step()
        self._drain_heartbeats()

    def feed(self, data: bytes, kind: str) -> None:
        """Deliver one datagram and check the vehicle afterwards."""
        before = self.snapshot() if kind != "addressed" else None
        self.sender.sendto(data, ("127.0.0.1", self.vehicle_port))
        try:
            self.sitl.server.poll()
            self.sitl.server.service_wall_clock()
        except Exception as exc:  # noqa: BLE001 - a fault is what we are looking for
            self.report.faults.append(f"{kind} datagram {data.hex()}: {type(exc).__name__}: {exc}")
        self.report.datagrams += 1
        self.report.by_kind[kind] = self.report.by_kind.get(kind, 0) + 1
        if before is not None and self.snapshot() != before:
            self.report.state_changes.append(f"{kind} datagram changed the state: {data.hex()}")
        self._drain_heartbeats()


def run_campaign(datagrams: int, seed: int = 0, instance: int = 40, ticks_every: int = 50,
                 progress=None) -> FuzzReport:
    """Feed ``datagrams`` datagrams of every kind in turn, ticking the vehicle every ``ticks_every``."""
    harness = FuzzHarness(instance, seed)
    fuzzer = DatagramFuzzer(harness.sysid, seed)
    start = time.monotonic()
    try:
        for i in range(datagrams):
            kind = KINDS[i % len(KINDS)]
            harness.feed(fuzzer.datagram(kind), kind)
            if i % ticks_every == 0:
                harness.step()
            if progress is not None and i and i % 100_000 == 0:
                progress(f"{i} datagrams, {len(harness.report.faults)} faults, "
                         f"{len(harness.report.state_changes)} state changes")
        harness.report.wall_s = time.monotonic() - start
        return harness.report
    finally:
        harness.close()
