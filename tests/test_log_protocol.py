"""Log download as PX4's mavlink_log_handler.cpp serves it (LOG_REQUEST_LIST / DATA / ERASE / END), without a
socket; the end-to-end downloads with MAVSDK are in tests/e2e/test_sitl_logs.py."""

import os

from pymavlink.dialects.v20 import common as mavlink
from test_streams import RecordingLink

from sitl.link.log_protocol import LOG_DATA_LEN, LogService
from sitl.logger.log_store import LogStore

ADDR = ("127.0.0.1", 14550)


def store_with_logs(tmp_path, sizes):
    contents = []
    for i, size in enumerate(sizes):
        day = tmp_path / f"2026-12-{20 + i:02d}"
        day.mkdir()
        data = os.urandom(size)
        (day / "10_00_00.ulg").write_bytes(data)
        contents.append(data)
    (tmp_path / "2026-12-20" / "11_00_00.ulg.tmp").write_bytes(b"being written")  # not listed
    return LogStore(tmp_path), contents


def send(service, link, msg):
    msg.pack(mavlink.MAVLink(None, srcSystem=255, srcComponent=190))  # as it arrives: with its source
    service.handle(msg, link, ADDR)
    while service.pending:
        service.service()


def download(service, link, log_id, offset=0, count=0xFFFFFFFF) -> bytes:
    link.sent.clear()
    send(service, link, mavlink.MAVLink_log_request_data_message(1, 1, log_id, offset, count))
    parts = link.of_type("LOG_DATA")
    assert all(m.id == log_id for m in parts)
    assert [m.ofs for m in parts] == list(range(offset, offset + LOG_DATA_LEN * len(parts), LOG_DATA_LEN))
    return b"".join(bytes(m.data[:m.count]) for m in parts)


def test_the_list_numbers_the_logs_from_zero_and_a_download_is_byte_identical(tmp_path):
    store, contents = store_with_logs(tmp_path, [1000, LOG_DATA_LEN * 7])
    service, link = LogService(store), RecordingLink()
    send(service, link, mavlink.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    entries = link.of_type("LOG_ENTRY")
    assert [(e.id, e.num_logs, e.last_log_num, e.size) for e in entries] == [(0, 2, 1, 1000), (1, 2, 1, 630)]
    assert all(e.time_utc > 1.7e9 for e in entries) and all(to == ADDR for _, to in link.sent)
    assert download(service, link, 0) == contents[0]
    assert download(service, link, 1) == contents[1]
    # A lost piece re-requested by offset and count (MAVSDK's missing bins); the end is a LOG_DATA of 0.
    assert download(service, link, 0, 180, 270) == contents[0][180:450]
    link.sent.clear()
    send(service, link, mavlink.MAVLink_log_request_data_message(1, 1, 0, 1000, 90))
    assert [(m.ofs, m.count) for m in link.of_type("LOG_DATA")] == [(1000, 0)]
    # A part of the list, clamped to the logs there are.
    link.sent.clear()
    send(service, link, mavlink.MAVLink_log_request_list_message(1, 1, 1, 5))
    assert [(e.id, e.last_log_num) for e in link.of_type("LOG_ENTRY")] == [(1, 1)]


def test_end_stops_a_transfer_erase_removes_every_log_and_an_empty_list_says_so(tmp_path):
    store, _ = store_with_logs(tmp_path, [90_000])
    service, link = LogService(store), RecordingLink()
    send(service, link, mavlink.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    service.handle(mavlink.MAVLink_log_request_data_message(1, 1, 0, 0, 0xFFFFFFFF), link, ADDR)
    service.service()
    assert service.pending
    service.handle(mavlink.MAVLink_log_request_end_message(1, 1), link, ADDR)
    assert not service.pending
    send(service, link, mavlink.MAVLink_log_request_data_message(1, 1, 7, 0, 90))  # no such log: ignored
    assert not service.pending
    send(service, link, mavlink.MAVLink_log_erase_message(1, 1))
    assert store.entries() == [] and (tmp_path / "2026-12-20" / "11_00_00.ulg.tmp").exists()
    link.sent.clear()
    send(service, link, mavlink.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    assert [(e.id, e.num_logs) for e in link.of_type("LOG_ENTRY")] == [(0, 0)]
    keeps_none, link = LogService(None), RecordingLink()  # a vehicle started with --no-log
    send(keeps_none, link, mavlink.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    assert [(e.id, e.num_logs) for e in link.of_type("LOG_ENTRY")] == [(0, 0)]
