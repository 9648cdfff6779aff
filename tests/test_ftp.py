"""MAVLink FTP as PX4's mavlink_ftp.cpp serves it, without a socket: listing, reading (and burst reading),
writing, removing, CRC, the root it is kept in, and a lost reply's retransmission. MAVSDK end to end:
tests/e2e/test_sitl_logs.py."""

import os
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink
from test_streams import RecordingLink

from sitl.link import ftp
from sitl.link.ftp import FtpService, px4_crc32

ADDR = ("127.0.0.1", 14550)


class Client:
    """What a client's FTP side does: one request at a time, sequence numbers counting up."""

    def __init__(self, service: FtpService):
        self.service, self.link, self.seq = service, RecordingLink(), 0

    def request(self, opcode, data=b"", offset=0, session=0, size=None, seq=None):
        seq = self.seq if seq is None else seq
        self.seq = seq + 1
        payload = ftp.HEADER.pack(seq, session, opcode, len(data) if size is None else size, 0, 0, 0, offset) + data
        msg = mavlink.MAVLink_file_transfer_protocol_message(0, 1, 1, list(payload.ljust(ftp.PAYLOAD_LEN, b"\0")))
        msg.pack(mavlink.MAVLink(None, srcSystem=255, srcComponent=190))
        self.link.sent.clear()
        self.service.handle(msg, self.link, ADDR)
        while self.service.pending:
            self.service.service()
        return [self.parse(m) for m in self.link.of_type("FILE_TRANSFER_PROTOCOL")]

    def one(self, opcode, data=b"", **kw):
        (reply,) = self.request(opcode, data, **kw)
        return reply

    @staticmethod
    def parse(msg):
        raw = bytes(msg.payload)
        seq, session, opcode, size, req_opcode, burst_complete, _, offset = ftp.HEADER.unpack_from(raw)
        assert (msg.target_system, msg.target_component) == (255, 190)
        return dict(seq=seq, opcode=opcode, req=req_opcode, data=raw[12:12 + size], offset=offset,
                    complete=burst_complete)


def nak(reply) -> int:
    assert reply["opcode"] == ftp.NAK
    return reply["data"][0]


@pytest.fixture
def storage(tmp_path):
    root, logs, etc = tmp_path / "storage", tmp_path / "elsewhere" / "logs", tmp_path / "storage" / "etc"
    for folder in (root, logs / "2026-12-24", etc):
        folder.mkdir(parents=True)
    (logs / "2026-12-24" / "10_00_00.ulg").write_bytes(os.urandom(100_000))
    (etc / "component_general.json").write_text("{}")
    (tmp_path / "secret.txt").write_text("outside the root")
    (root / "escape").symlink_to(tmp_path / "secret.txt")
    return FtpService(root, {"log": logs, "etc": etc}), logs, tmp_path


def listing(client, path):
    entries, offset = [], 0
    while True:
        reply = client.one(ftp.LIST_DIRECTORY, path.encode() + b"\0", offset=offset)
        if reply["opcode"] == ftp.NAK:
            assert nak(reply) == ftp.ERR_EOF
            return entries
        names = [e.decode() for e in reply["data"].split(b"\0") if e]
        entries += names
        offset += len(names)


def test_a_listing_shows_the_mounts_and_the_logs_with_their_sizes_in_pieces_until_eof(storage):
    service, logs, _ = storage
    client = Client(service)
    for i in range(40):  # more than one reply's worth
        (service.root / f"file_{i:02d}.txt").write_bytes(b"x" * i)
    root = listing(client, "/")
    assert "Dlog" in root and "Detc" in root and "Ffile_07.txt\t7" in root
    assert len(root) == 42 and not [e for e in root if "escape" in e]  # a symlink is not listed (PX4 skips them)
    assert listing(client, "/log") == ["D2026-12-24"]
    assert listing(client, "/log/2026-12-24") == ["F10_00_00.ulg\t100000"]
    assert nak(client.one(ftp.LIST_DIRECTORY, b"/nowhere\0")) == ftp.ERR_FILE_NOT_FOUND


def test_a_file_is_read_whole_by_reads_and_by_a_burst_and_the_session_ends(storage):
    service, logs, _ = storage
    expected = (logs / "2026-12-24" / "10_00_00.ulg").read_bytes()
    client = Client(service)
    opened = client.one(ftp.OPEN_FILE_RO, b"/log/2026-12-24/10_00_00.ulg\0")
    assert opened["opcode"] == ftp.ACK and struct.unpack("<I", opened["data"])[0] == len(expected)
    assert nak(client.one(ftp.OPEN_FILE_RO, b"/etc/component_general.json\0")) == ftp.ERR_NO_SESSIONS_AVAILABLE
    got = b""
    while True:
        reply = client.one(ftp.READ_FILE, offset=len(got))
        if reply["opcode"] == ftp.NAK:
            assert nak(reply) == ftp.ERR_EOF
            break
        assert reply["offset"] == len(got) and reply["req"] == ftp.READ_FILE
        got += reply["data"]
    assert got == expected
    # A burst: ACKs of 239 bytes from the offset, sequence numbers counting on, about 35 kB at a time.
    got, seq = b"", None
    while len(got) < len(expected):
        burst = client.request(ftp.BURST_READ_FILE, offset=len(got))
        first = client.seq  # the request's sequence number + 1
        assert [r["seq"] for r in burst] == list(range(first, first + len(burst)))
        for reply in burst:
            if reply["opcode"] == ftp.ACK:
                assert reply["offset"] == len(got)
                got += reply["data"]
        assert burst[-1]["complete"] or burst[-1]["opcode"] == ftp.NAK
        seq = burst[-1]["seq"]
    assert got == expected and seq
    assert client.one(ftp.TERMINATE_SESSION)["opcode"] == ftp.ACK
    assert nak(client.one(ftp.READ_FILE, offset=0)) == ftp.ERR_INVALID_SESSION


def test_create_write_crc_rename_remove_and_directories(storage):
    service, _, _ = storage
    client = Client(service)
    data = os.urandom(1000)
    assert client.one(ftp.CREATE_DIRECTORY, b"/uploads\0")["opcode"] == ftp.ACK
    assert client.one(ftp.CREATE_FILE, b"/uploads/mission.plan\0")["opcode"] == ftp.ACK
    for offset in range(0, len(data), 200):
        written = client.one(ftp.WRITE_FILE, data[offset:offset + 200], offset=offset)
        assert struct.unpack("<I", written["data"])[0] == 200
    client.one(ftp.TERMINATE_SESSION)
    assert (service.root / "uploads" / "mission.plan").read_bytes() == data
    crc = client.one(ftp.CALC_FILE_CRC32, b"/uploads/mission.plan\0")
    assert struct.unpack("<I", crc["data"])[0] == px4_crc32(data) == reference_crc(data)
    assert nak(client.one(ftp.CREATE_FILE, b"/uploads/mission.plan\0")) == ftp.ERR_FILE_EXISTS
    assert client.one(ftp.RENAME, b"/uploads/mission.plan\0/uploads/old.plan\0")["opcode"] == ftp.ACK
    assert client.one(ftp.REMOVE_FILE, b"/uploads/old.plan\0")["opcode"] == ftp.ACK
    assert nak(client.one(ftp.REMOVE_FILE, b"/uploads/old.plan\0")) == ftp.ERR_FILE_NOT_FOUND
    assert client.one(ftp.REMOVE_DIRECTORY, b"/uploads\0")["opcode"] == ftp.ACK
    assert not (service.root / "uploads").exists()


def reference_crc(data: bytes) -> int:
    """PX4's crc32part, bit by bit: reflected polynomial 0xEDB88320, starting at 0, no final inversion."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc


@pytest.mark.parametrize("path", [b"/../secret.txt", b"/log/../../secret.txt", b"/escape", b"/log/../../../etc/passwd"])
def test_a_path_out_of_the_root_is_refused(storage, path):
    service, _, _ = storage
    client = Client(service)
    assert nak(client.one(ftp.OPEN_FILE_RO, path + b"\0")) == ftp.ERR_FILE_PROTECTED
    assert nak(client.one(ftp.CALC_FILE_CRC32, path + b"\0")) == ftp.ERR_FILE_PROTECTED
    assert nak(client.one(ftp.REMOVE_FILE, path + b"\0")) == ftp.ERR_FILE_PROTECTED


def test_generated_files_and_the_mount_points_cannot_be_written(storage):
    service, logs, _ = storage
    client = Client(service)
    assert nak(client.one(ftp.REMOVE_FILE, b"/etc/component_general.json\0")) == ftp.ERR_FILE_PROTECTED
    assert nak(client.one(ftp.CREATE_FILE, b"/etc/new.json\0")) == ftp.ERR_FILE_PROTECTED
    assert nak(client.one(ftp.REMOVE_DIRECTORY, b"/log\0")) == ftp.ERR_FILE_PROTECTED
    assert client.one(ftp.REMOVE_FILE, b"/log/2026-12-24/10_00_00.ulg\0")["opcode"] == ftp.ACK  # logs may go
    assert not list(logs.rglob("*.ulg"))


def test_a_retransmitted_request_gets_the_same_reply_and_is_not_done_twice(storage):
    """The protocol's rule for a lost reply: the client sends the request again with the same sequence
    number; doing it again would answer FileExists / FileNotFound to a request that succeeded."""
    service, _, _ = storage
    client = Client(service)
    first = client.one(ftp.CREATE_DIRECTORY, b"/again\0", seq=40)
    repeat = client.one(ftp.CREATE_DIRECTORY, b"/again\0", seq=40)
    assert first == repeat and first["opcode"] == ftp.ACK and first["seq"] == 41
    assert nak(client.one(ftp.CREATE_DIRECTORY, b"/again\0", seq=42)) == ftp.ERR_FILE_EXISTS  # a new request


def test_bad_requests_get_the_protocols_errors(storage):
    service, _, _ = storage
    client = Client(service)
    assert nak(client.one(77)) == ftp.ERR_UNKNOWN_COMMAND
    assert nak(client.one(ftp.LIST_DIRECTORY, b"/", size=250)) == ftp.ERR_INVALID_DATA_SIZE
    assert nak(client.one(ftp.WRITE_FILE, b"abc")) == ftp.ERR_INVALID_SESSION
    assert nak(client.one(ftp.TERMINATE_SESSION)) == ftp.ERR_INVALID_SESSION
    assert nak(client.one(ftp.OPEN_FILE_RO, b"/etc\0")) == ftp.ERR_FAIL_ERRNO
    assert client.one(ftp.RESET_SESSIONS)["opcode"] == ftp.ACK
