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


def test_mavsdk_calibrates_gyro_accelerometer_magnetometer_and_level_horizon(sitl_process):
    run_scenario("calibration")
