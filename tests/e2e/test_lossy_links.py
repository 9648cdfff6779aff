"""The mission, parameter and command protocols over a lossy link (tests/lossy_proxy.py).

BICOPTER_LOSSY_TRIALS sets the number of 100-item mission round trips (default 5 here; the campaign of
docs/results/campaigns.md runs 100).
"""

import os
import threading
import time

import pytest
from ftp_client import FtpClient
from lossy_proxy import Impairment, LossyProxy
from mavclient import API_PORT, SYSID, Client
from pymavlink import mavutil

from gcs_tools.client.link import GcsLink
from gcs_tools.client.protocol import GcsError
from gcs_tools.client.session import VehicleSession
from sitl.contract.mission_items import MissionItem

m = mavutil.mavlink
TRIALS = int(os.environ.get("BICOPTER_LOSSY_TRIALS", "5"))


def hundred_items(trial: int) -> list[MissionItem]:
    """100 waypoints, different in every trial (values exact in float32, so the round trip is exact)."""
    return [MissionItem(i, 6, 16, int(i == 0), 1, 0.25 * (i % 4), 0.5, 0.0, 0.0, 473977420 + 10 * i + trial,
                        85455940 + 7 * i, 2.0 + 0.125 * (i % 8)) for i in range(100)]


@pytest.fixture
def lossy_session(start_sitl, request):
    start_sitl()
    uplink, downlink = request.param
    proxy = LossyProxy(API_PORT, uplink, downlink, seed=7)
    link = GcsLink(f"udpout:127.0.0.1:{proxy.port}")
    session = VehicleSession(link)
    session.wait_for_vehicle(60)
    yield session, proxy
    link.close()
    proxy.close()


THIRTY_PERCENT = (Impairment(loss=0.3), Impairment(loss=0.3))
EVERYTHING = (Impairment(loss=0.1, duplicate=0.1, reorder=0.1, delay_s=(0.0, 0.005)),
              Impairment(loss=0.1, duplicate=0.1, reorder=0.1, delay_s=(0.0, 0.005)))


@pytest.mark.parametrize("lossy_session", [THIRTY_PERCENT], indirect=True)
def test_100_item_missions_round_trip_at_30_percent_loss_each_way(lossy_session):
    session, proxy = lossy_session
    durations = []
    for trial in range(TRIALS):
        items = hundred_items(trial)
        start = time.monotonic()
        session.missions.upload(items)
        assert session.missions.download() == items
        durations.append(time.monotonic() - start)
    up, down = proxy.stats["up"], proxy.stats["down"]
    assert up.dropped > 0.25 * up.received and down.dropped > 0.25 * down.received
    print(f"\n{TRIALS} of {TRIALS} round trips of 100 items at 30 % loss each way, "
          f"{sum(durations) / len(durations):.1f} s each (max {max(durations):.1f} s); "
          f"round-trip timeout now {session.retry.timeout_s * 1000:.0f} ms")


@pytest.mark.parametrize("lossy_session", [EVERYTHING], indirect=True)
def test_missions_survive_duplicates_reordering_and_delay(lossy_session):
    session, proxy = lossy_session
    for trial in range(3):
        items = hundred_items(trial)
        session.missions.upload(items)
        assert session.missions.download() == items
    assert all(proxy.stats[d].duplicated and proxy.stats[d].reordered for d in ("up", "down"))


@pytest.mark.parametrize("lossy_session", [THIRTY_PERCENT], indirect=True)
def test_parameter_list_completes_at_30_percent_loss(lossy_session):
    session, _ = lossy_session
    lossy = session.params.list()
    direct = VehicleSession(GcsLink(f"udpout:127.0.0.1:{API_PORT}"))
    direct.wait_for_vehicle(30)
    assert lossy == direct.params.list() and len(lossy) > 30
    direct.link.close()


class ArmingWatch:
    """Every arming change the vehicle reports, seen on a link of its own without loss (its heartbeats)."""

    def __init__(self) -> None:
        self.session = VehicleSession(GcsLink(f"udpout:127.0.0.1:{API_PORT}", system_id=250))
        self.changes: list[bool] = []
        self.running = True
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        last = None
        while self.running:
            for msg in self.session.pump(0.05):
                if msg.get_type() == "HEARTBEAT":
                    armed = bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
                    if armed != last:
                        self.changes.append(armed)
                        last = armed

    def close(self) -> None:
        self.running = False
        self.thread.join()
        self.session.link.close()


def insist(session: VehicleSession, arm: int) -> None:
    """ARM_DISARM until acknowledged: the session's 5 tries fail together with probability 0.51^5 (3.5 %)
    at this loss, so the test repeats them, as a user would (more retries for the vehicle to see)."""
    for _ in range(4):
        try:
            session.command(m.MAV_CMD_COMPONENT_ARM_DISARM, arm, what="arm" if arm else "disarm")
            return
        except GcsError as exc:
            if "no COMMAND_ACK" not in str(exc):
                raise
    raise AssertionError("20 tries at 30 % loss each way without an acknowledgement")


@pytest.mark.parametrize("lossy_session", [THIRTY_PERCENT], indirect=True)
def test_retried_commands_take_effect_once(lossy_session):
    """At 30 % loss each way an ARM and a DISARM are retried until acknowledged; each must act once: the
    vehicle arms once and disarms once, and no late retry of the ARM arms it again afterwards."""
    session, proxy = lossy_session
    # The vehicle disarms by itself 10 s of sim time (1.25 s here) after arming without a takeoff, and a
    # retry arriving after that would arm it again, legitimately: give the retries all the time they need.
    direct = VehicleSession(GcsLink(f"udpout:127.0.0.1:{API_PORT}", system_id=251))
    direct.wait_for_vehicle(30)
    assert direct.params.set("COM_DISARM_PRFLT", 600.0) == 600.0
    direct.link.close()
    watch = ArmingWatch()
    try:
        time.sleep(1.0)
        insist(session, 1)
        session.wait_until(lambda st: st.armed, "armed", 5.0)
        insist(session, 0)
        session.wait_until(lambda st: not st.armed, "disarmed", 5.0)
        time.sleep(2.0)  # longer than any retry: a late ARM would show here
    finally:
        watch.close()
    assert watch.changes == [False, True, False], watch.changes
    assert proxy.stats["up"].dropped > 0 or proxy.stats["down"].dropped > 0  # the link did lose frames


def test_each_command_gets_exactly_one_ack(sitl_process):
    client = Client()
    client.wait("HEARTBEAT", lambda msg: msg.get_srcSystem() == SYSID, timeout=30)
    for i in range(100):
        client.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_ATTITUDE, 50_000 + i)
    acks = 0
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        ack = client.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
        if ack is not None and ack.command == m.MAV_CMD_SET_MESSAGE_INTERVAL:
            acks += 1
    assert acks == 100


def test_an_ftp_download_completes_byte_identical_at_30_percent_loss_each_way(start_sitl, tmp_path):
    """Reads and bursts through the lossy proxy: a reply lost is asked for again with the same sequence
    number, and the vehicle answers the same (not an open twice: NoSessionsAvailable)."""
    storage = tmp_path / "storage"
    (storage / "etc").mkdir(parents=True)
    content = os.urandom(30_000)  # one burst's worth
    (storage / "etc" / "blob.bin").write_bytes(content)
    start_sitl("--storage-dir", str(storage))
    Client().wait("HEARTBEAT", lambda msg: msg.get_srcSystem() == SYSID, timeout=30.0)
    proxy = LossyProxy(API_PORT, Impairment(loss=0.3), Impairment(loss=0.3), seed=11)
    client = FtpClient(proxy.port)
    try:
        assert client.download("/etc/blob.bin") == content
        up, down = proxy.stats["up"], proxy.stats["down"]
        assert up.dropped > 0 and down.dropped > 0.2 * down.received
    finally:
        client.conn.close()
        proxy.close()
