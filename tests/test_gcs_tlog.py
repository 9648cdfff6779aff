"""The .tlog writer and reader: standard format, whole records only, clear errors."""

import errno
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.logs.tlog import TlogError, TlogWriter, read_tlog

T0 = 1_800_000_000_000_000


def heartbeats(path, n, flush_period_s=0.5):
    encoder = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    writer = TlogWriter(path, flush_period_s)
    for i in range(n):
        writer.write(mavlink.MAVLink_heartbeat_message(2, 12, 0, i, 3, 3).pack(encoder), T0 + i * 1000)
    return writer


def test_round_trip_through_our_reader_and_pymavlink(tmp_path):
    path = tmp_path / "a.tlog"
    heartbeats(path, 300).close()
    contents = read_tlog(path)
    assert contents.truncated_at is None and contents.undecodable == 0
    assert [m.custom_mode for _, m in contents.records] == list(range(300))
    assert [t for t, _ in contents.records] == [T0 + i * 1000 for i in range(300)]
    mlog = mavutil.mavlink_connection(str(path))
    seen = []
    while (msg := mlog.recv_match(type="HEARTBEAT")) is not None:
        seen.append((msg.custom_mode, round(msg._timestamp * 1e6)))
    assert seen == [(i, T0 + i * 1000) for i in range(300)]
    dump = subprocess.run([sys.executable, str(Path(sys.executable).with_name("mavlogdump.py")), "--types",
                           "HEARTBEAT", str(path)], capture_output=True, text=True, timeout=60)
    assert dump.returncode == 0 and dump.stdout.count("HEARTBEAT {") == 300


def test_records_reach_the_file_within_the_flush_period(tmp_path):
    path = tmp_path / "live.tlog"
    writer = heartbeats(path, 10, flush_period_s=3600)
    assert path.stat().st_size == 0  # still in memory
    writer.flush()
    assert len(read_tlog(path).records) == 10
    writer.close()


def test_a_cut_file_reads_up_to_the_cut_and_says_where(tmp_path):
    path = tmp_path / "cut.tlog"
    heartbeats(path, 20).close()
    data = path.read_bytes()
    record = len(data) // 20
    path.write_bytes(data[:-5])
    contents = read_tlog(path)
    assert len(contents.records) == 19 and contents.truncated_at == 19 * record


def test_not_a_tlog(tmp_path):
    (tmp_path / "x.tlog").write_text("time,x,y\n0,1,2\n")
    with pytest.raises(TlogError, match="not a MAVLink .tlog"):
        read_tlog(tmp_path / "x.tlog")
    (tmp_path / "empty.tlog").write_bytes(b"")
    with pytest.raises(TlogError, match="empty file"):
        read_tlog(tmp_path / "empty.tlog")
    with pytest.raises(TlogError, match="no such file"):
        read_tlog(tmp_path / "absent.tlog")


class FillsUp:
    """A file that takes half of a write, then reports a full disk."""

    def __init__(self, real):
        self.real = real

    def write(self, data):
        self.real.write(data[: len(data) // 2])
        self.real.flush()
        raise OSError(errno.ENOSPC, "No space left on device")

    def __getattr__(self, name):
        return getattr(self.real, name)


def test_a_full_disk_is_a_clear_error_and_leaves_whole_records(tmp_path):
    path = tmp_path / "full.tlog"
    writer = heartbeats(path, 50)
    writer.flush()
    writer._file = FillsUp(writer._file)
    heartbeats_more = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    for i in range(30):
        writer.write(mavlink.MAVLink_heartbeat_message(2, 12, 0, 1000 + i, 3, 3).pack(heartbeats_more), T0)
    with pytest.raises(TlogError, match="No space left on device; the file holds everything up to"):
        writer.flush()
    writer.close()
    contents = read_tlog(path)
    assert contents.truncated_at is None and len(contents.records) == 50


def test_dev_full_is_a_clear_error():
    writer = TlogWriter("/dev/full")
    writer.write(b"\xfd" + bytes(20))
    with pytest.raises(TlogError, match="cannot write /dev/full: No space left on device; the file holds nothing"):
        writer.flush()
    writer.close()
