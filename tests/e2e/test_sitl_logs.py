"""The vehicle's flight logs and storage from outside: listed and downloaded byte-identical by MAVSDK-Python
4.1's log_files plugin (src/mavsdk/plugins/log_files/log_files_impl.cpp: 0-based ids, 90-byte bins in
chunks, missing bins re-requested) and erased by it; read by pyulog; the storage used through MAVSDK's ftp
plugin (src/mavsdk/core/mavlink_ftp_client.cpp: reads, bursts, uploads, CRC)."""

import os
import threading
import time

from pyulog import ULog
from test_sitl_mavsdk import run_scenario


def test_mavsdk_lists_and_downloads_the_flight_log_byte_identical_then_erases_it(start_sitl, tmp_path, monkeypatch):
    logs = tmp_path / "logs"
    start_sitl("--log-dir", str(logs))
    downloaded = tmp_path / "downloaded.ulg"
    monkeypatch.setenv("BICOPTER_LOG_DOWNLOAD", str(downloaded))
    written = []

    def keep_what_was_written():  # the test's own copy before MAVSDK erases it
        written.extend((p.name, p.read_bytes()) for p in logs.rglob("*.ulg") if p.name not in dict(written))

    stop = threading.Event()

    def watch():
        while not stop.is_set():
            keep_what_was_written()
            time.sleep(0.05)
    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        run_scenario("log_files")
    finally:
        stop.set()
        watcher.join()
    assert len(written) == 1
    assert downloaded.read_bytes() == written[0][1]
    ulog = ULog(str(downloaded))
    assert {"vehicle_local_position", "vehicle_status", "bicopter_truth"} <= {d.name for d in ulog.data_list}
    deadline = time.monotonic() + 5
    while list(logs.rglob("*.ulg")) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not list(logs.rglob("*.ulg"))  # LOG_ERASE


def test_mavsdk_ftp_lists_downloads_uploads_compares_and_removes_in_the_vehicles_storage(start_sitl, tmp_path,
                                                                                         monkeypatch):
    storage = tmp_path / "storage"
    log = storage / "log" / "2026-12-24" / "10_00_00.ulg"
    log.parent.mkdir(parents=True)
    log.write_bytes(os.urandom(300_000))  # several bursts
    (tmp_path / "outside.txt").write_text("not the vehicle's")
    start_sitl("--storage-dir", str(storage))
    work = tmp_path / "work"
    monkeypatch.setenv("BICOPTER_FTP_WORK", str(work))
    monkeypatch.setenv("BICOPTER_FTP_LOG", "2026-12-24/10_00_00.ulg")
    run_scenario("ftp")
    for folder in ("reads", "burst"):
        assert (work / folder / "10_00_00.ulg").read_bytes() == log.read_bytes()
    assert (tmp_path / "outside.txt").exists() and not (storage / "uploads").exists()


def test_mavsdk_reads_the_parameters_documentation_from_the_component_metadata(sitl_process):
    run_scenario("component_metadata")


def test_mavsdk_shell_runs_commands_and_flies_the_vehicle(sitl_process):
    run_scenario("shell")


def test_mavsdk_calibrates_gyro_accelerometer_magnetometer_and_level_horizon(start_sitl):
    start_sitl("--speedup", "20")  # the calibrations run on sim time; MAVSDK waits on the wall clock
    run_scenario("calibration")


def test_bicopter_gcs_lists_and_downloads_the_vehicles_logs(start_sitl, tmp_path):
    """`bicopter-gcs logs list` and `logs download` over MAVLink (as QGC's Onboard Logs), byte for byte."""
    import json
    import subprocess
    import sys

    from mavclient import API_PORT

    logs = tmp_path / "storage" / "log"
    contents = []
    for i, size in enumerate((5_000, 120_000)):
        day = logs / f"2026-12-2{i}"
        day.mkdir(parents=True)
        contents.append(os.urandom(size))
        (day / "10_00_00.ulg").write_bytes(contents[-1])
    start_sitl("--storage-dir", str(tmp_path / "storage"))
    connect = f"udpout:127.0.0.1:{API_PORT}"

    def gcs(*args):
        done = subprocess.run([sys.executable, "-m", "gcs_tools", "logs", *args, "--connect", connect],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stdout + done.stderr
        return done.stdout

    listed = json.loads(gcs("list", "--json"))
    assert [(e["id"], e["size_bytes"]) for e in listed] == [(0, 5_000), (1, 120_000)]
    table = gcs("list")
    assert "120000" in table and "date (UTC)" in table
    out = gcs("download", "--out", str(tmp_path))
    assert (tmp_path / "log_1.ulg").read_bytes() == contents[1] and "120000 bytes" in out
    gcs("download", "0", "--out", str(tmp_path / "first.ulg"))
    assert (tmp_path / "first.ulg").read_bytes() == contents[0]


def test_a_vehicle_stopped_in_flight_by_sigterm_writes_the_flights_log_before_it_exits(start_sitl, tmp_path):
    """SIGTERM in the air: the vehicle disarms as it shuts down, and the flight's ULog is on disk, whole and
    ending disarmed, when the process has exited (the stop's watchdog waits for a log being written)."""
    import signal

    from mavclient import SYSID, Client
    from pymavlink import mavutil

    logs = tmp_path / "logs"
    proc = start_sitl("--log-dir", str(logs))
    client = Client()
    client.wait("HEARTBEAT", lambda msg: msg.get_srcSystem() == SYSID, timeout=30.0)
    m = mavutil.mavlink
    client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
    client.command(m.MAV_CMD_NAV_TAKEOFF, *([float("nan")] * 6), 490.0)
    client.wait("EXTENDED_SYS_STATE", lambda s: s.landed_state == m.MAV_LANDED_STATE_IN_AIR, timeout=30.0)
    time.sleep(2.0)  # 16 s of flight at --speedup 8
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=40) == 0
    (ulg,) = logs.rglob("*.ulg")
    status = ULog(str(ulg)).get_dataset("vehicle_status").data
    assert status["arming_state"][0] == 2 and status["arming_state"][-1] == 1
    assert (status["timestamp"][-1] - status["timestamp"][0]) / 1e6 > 10.0

