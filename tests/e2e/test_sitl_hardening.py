"""A real vehicle process under hostile input, lossy links and intruders."""

import hashlib
import socket
import threading
import time

import pytest
from mavclient import API_PORT, INSTANCE, SYSID, Client
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as v2

from sitl.contract.param_encoding import decode_value, encode_value, param_name
from sitl.contract.wire import pack_frame
from sitl.tools.fuzz import KINDS, DatagramFuzzer

m = mavutil.mavlink


class HeartbeatWatch:
    """Listens where the vehicle's API link sends (its fixed remote) and records heartbeat wall times."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 14540 + INSTANCE))
        self.sock.settimeout(0.1)
        self.times: list[float] = []
        self.modes: list[int] = []
        self.running = True
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        parser = m.MAVLink(None)
        while self.running:
            try:
                data = self.sock.recv(65535)
            except OSError:
                continue
            for msg in parser.parse_buffer(data) or []:
                if msg.get_type() == "HEARTBEAT":
                    self.times.append(time.monotonic())
                    self.modes.append(msg.custom_mode | (msg.base_mode & 128))

    def max_gap(self, since: float) -> float:
        times = [t for t in self.times if t >= since]
        return max((b - a for a, b in zip(times, times[1:], strict=False)), default=float("inf"))

    def close(self):
        self.running = False
        self.thread.join()
        self.sock.close()


def test_fuzzing_a_running_vehicle(start_sitl):
    start_sitl()
    watch = HeartbeatWatch()
    try:
        deadline = time.monotonic() + 20
        while not watch.times and time.monotonic() < deadline:
            time.sleep(0.1)
        start = time.monotonic()
        fuzzer = DatagramFuzzer(SYSID, seed=11)
        sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        stray = [k for k in KINDS if k != "addressed"]
        # 5000 stray datagrams spread over at least 4 s (longer where this machine is slower: a count and a
        # span of this test's choosing, not a rate the machine must reach).
        for sent in range(5000):
            sender.sendto(fuzzer.datagram(stray[sent % len(stray)]), ("127.0.0.1", API_PORT))
            if sent % 250 == 249:
                time.sleep(max(0.0, start + 4.0 * (sent + 1) / 5000 - time.monotonic()))
        time.sleep(1.2)
        assert watch.max_gap(start) <= 1.5
        assert set(watch.modes[-3:]) == {(4 << 16) | (3 << 24)}  # still Hold, disarmed
        client = Client()
        client.conn.mav.param_request_read_send(SYSID, 1, b"MIS_TAKEOFF_ALT", -1)
        assert client.wait("PARAM_VALUE").param_value == pytest.approx(2.5)
        client.conn.mav.mission_request_list_send(SYSID, 1, 0)
        assert client.wait("MISSION_COUNT").count == 0
        # Addressed random traffic may change things, but never stops the vehicle.
        start = time.monotonic()
        while time.monotonic() - start < 2.0:
            sender.sendto(fuzzer.datagram("addressed"), ("127.0.0.1", API_PORT))
        time.sleep(1.2)
        assert watch.max_gap(start) <= 1.5
        client.conn.mav.param_request_read_send(SYSID, 1, b"MAV_SYS_ID", -1)
        assert client.wait("PARAM_VALUE") is not None
        sender.close()
    finally:
        watch.close()


def test_ten_thousand_intruder_commands_do_nothing_and_signed_ones_all_work(start_sitl, monkeypatch):
    start_sitl("--signing-passphrase", "hunter2")
    key = hashlib.sha256(b"hunter2").digest()
    # MAVLink 2 from the first frame: mavutil otherwise starts in MAVLink 1 (unsigned) and, when it
    # switches, replaces its encoder and forgets the signing key. (mavutil makes the same switch for the
    # whole process the first time any connection hears MAVLink 2.)
    monkeypatch.setenv("MAVLINK20", "1")
    mavutil.set_dialect(mavutil.current_dialect)
    good = Client(source_system=250)
    good.conn.setup_signing(key, sign_outgoing=True, link_id=0)
    good.wait("HEARTBEAT", lambda msg: msg.get_srcSystem() == SYSID, timeout=30)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    # A signed ARM of the good client's stream, sent once (it arms), then disarmed: the replays of it later
    # carry a timestamp the vehicle has seen.
    recorder = v2.MAVLink(None, srcSystem=250, srcComponent=190)
    recorder.signing.secret_key, recorder.signing.sign_outgoing, recorder.signing.link_id = key, True, 0
    recorder.signing.timestamp = good.conn.mav.signing.timestamp + 1
    replay = v2.MAVLink_command_long_message(SYSID, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0,
                                            0).pack(recorder)
    good.conn.mav.signing.timestamp += 100
    sender.sendto(replay, ("127.0.0.1", API_PORT))
    good.wait("HEARTBEAT", lambda msg: msg.get_srcSystem() == SYSID and msg.base_mode & 128)
    good.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    good.wait("HEARTBEAT", lambda msg: msg.get_srcSystem() == SYSID and not msg.base_mode & 128)
    unsigned = v2.MAVLink(None, srcSystem=251, srcComponent=190)
    wrong = v2.MAVLink(None, srcSystem=252, srcComponent=190)
    wrong.signing.secret_key, wrong.signing.sign_outgoing = hashlib.sha256(b"guess").digest(), True
    wrong.signing.timestamp = 1
    for i in range(10_002):
        kind = i % 3
        if kind == 2:
            data = replay
        else:
            encoder = unsigned if kind == 0 else wrong
            data = pack_frame(v2.MAVLink_command_long_message(SYSID, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0,
                                                              0, 0, 0, 0), encoder)
        sender.sendto(data, ("127.0.0.1", API_PORT))
        if i % 100 == 99:
            # Drops must be the vehicle's decision, not the socket's: after every 100 frames a signed PING
            # on the same port, whose answer says the vehicle has read everything sent before it (a
            # socket's queue is first in, first out), however fast this machine is.
            good.conn.mav.ping_send(i, i // 100, 0, 0)
            good.wait("PING", lambda msg, seq=i // 100: msg.seq == seq and msg.get_srcSystem() == SYSID, timeout=30)

    def counts(msg) -> dict:
        words = msg.text.split()  # "Sign drops: U unsig K key R replay S old"
        return {word: int(n) for n, word in zip(words[2::2], words[3::2], strict=False)}

    # The vehicle reports its drops (at most every 10 s of sim time); the last report has them all.
    report = good.wait("STATUSTEXT", lambda msg: msg.text.startswith("Sign drops:")
                       and sum(counts(msg).values()) == 10_002, timeout=30)
    assert counts(report) == {"unsig": 3334, "key": 3334, "replay": 3334, "old": 0}, report.text
    heartbeat = good.wait("HEARTBEAT", lambda msg: msg.get_srcSystem() == SYSID)
    assert not heartbeat.base_mode & 128  # nothing armed it
    # Signed commands all take effect: arm and disarm 20 times.
    for _ in range(20):
        good.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert good.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
        good.wait("HEARTBEAT", lambda msg: msg.get_srcSystem() == SYSID and msg.base_mode & 128)
        good.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        assert good.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
        good.wait("HEARTBEAT", lambda msg: msg.get_srcSystem() == SYSID and not msg.base_mode & 128)
    sender.close()


def test_gcs_link_loss_over_mavlink_holds_then_lands(start_sitl):
    start_sitl()
    client = Client()
    client.wait("HEARTBEAT", lambda msg: msg.get_srcSystem() == SYSID, timeout=30)
    # NAV_DLL_ACT 1 (hold, then land); PX4's default, and ours, is 0 (off). INT32 travels byte-wise.
    client.conn.mav.param_set_send(SYSID, 1, b"NAV_DLL_ACT", encode_value(1, True), m.MAV_PARAM_TYPE_INT32)
    echo = client.wait("PARAM_VALUE", lambda msg: param_name(msg.param_id) == "NAV_DLL_ACT")
    assert decode_value(echo.param_value, True) == 1
    client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    client.ack(m.MAV_CMD_COMPONENT_ARM_DISARM)
    client.command(m.MAV_CMD_NAV_TAKEOFF, *[float("nan")] * 7)
    client.ack(m.MAV_CMD_NAV_TAKEOFF)
    client.wait("STATUSTEXT", lambda msg: "Takeoff complete" in msg.text, timeout=30)  # heartbeats meanwhile
    last_heard = client.wait("ATTITUDE").time_boot_ms / 1000
    texts, clock = [], last_heard
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and not any("still lost, landing" in t for _, t in texts):
        msg = client.conn.recv_match(blocking=True, timeout=0.1)  # listening only: no heartbeat from us
        if msg is None:
            continue
        if hasattr(msg, "time_boot_ms"):
            clock = msg.time_boot_ms / 1000
        if msg.get_type() == "STATUSTEXT":
            texts.append((clock, msg.text))
    lost = [t for t, text in texts if "GCS link lost, holding" in text]
    landing = [t for t, text in texts if "GCS link still lost, landing" in text]
    assert lost and landing, texts
    assert lost[0] - last_heard == pytest.approx(10.0, abs=0.6)  # COM_DL_LOSS_T, on the vehicle's clock
    assert landing[0] - lost[0] == pytest.approx(20.0, abs=0.1)  # BIC_DLL_LAND_T
    client.wait("HEARTBEAT", lambda msg: msg.get_srcSystem() == SYSID)  # our heartbeat again
    assert client.wait("STATUSTEXT", lambda msg: "GCS link regained" in msg.text, timeout=10)
