"""The vehicle's flight logs from outside: listed and downloaded byte-identical by MAVSDK-Python 4.1's
log_files plugin (src/mavsdk/plugins/log_files/log_files_impl.cpp: 0-based ids, 90-byte bins in chunks,
missing bins re-requested), erased by it; read by pyulog."""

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

    import threading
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
