"""A MAVLink FTP client for the end-to-end tests, as QGroundControl's FTPManager behaves: one request at a time,
sent again with the same sequence number until its reply arrives, a burst's lost pieces read with ReadFile."""

import time

from mavclient import SYSID
from pymavlink import mavutil

from sitl.link import ftp


class FtpClient:
    """A MAVLink FTP client as QGroundControl's FTPManager behaves on a bad link: every request is sent again,
    with the same sequence number, until its reply arrives; a burst's lost pieces are read with ReadFile."""

    def __init__(self, port: int, timeout_s: float = 0.15):
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        self.seq, self.timeout_s, self.sent = 0, timeout_s, 0

    def request(self, opcode: int, data: bytes = b"", offset: int = 0, deadline_s: float = 30.0):
        seq, self.seq = self.seq, self.seq + 1
        payload = ftp.HEADER.pack(seq, 0, opcode, len(data), 0, 0, 0, offset) + data
        end = time.monotonic() + deadline_s
        while time.monotonic() < end:
            self.conn.mav.file_transfer_protocol_send(0, SYSID, 1, list(payload.ljust(ftp.PAYLOAD_LEN, b"\0")))
            self.sent += 1
            until = time.monotonic() + self.timeout_s
            while time.monotonic() < until:
                msg = self.conn.recv_match(type="FILE_TRANSFER_PROTOCOL", blocking=True, timeout=self.timeout_s)
                if msg is None:
                    continue
                raw = bytes(msg.payload)
                r_seq, _, r_op, r_size, r_req, _, _, r_offset = ftp.HEADER.unpack_from(raw)
                if r_seq == (seq + 1) & 0xFFFF and r_req == opcode:
                    return r_op, raw[12:12 + r_size], r_offset
        raise AssertionError(f"FTP opcode {opcode} unanswered for {deadline_s} s")

    def burst(self, offset: int, pieces: dict) -> None:
        """One burst read from ``offset``: keep every piece that arrives, until its last one or a quiet spell."""
        seq, self.seq = self.seq, self.seq + 1
        payload = ftp.HEADER.pack(seq, 0, ftp.BURST_READ_FILE, 0, 0, 0, 0, offset)
        self.conn.mav.file_transfer_protocol_send(0, SYSID, 1, list(payload.ljust(ftp.PAYLOAD_LEN, b"\0")))
        while True:
            msg = self.conn.recv_match(type="FILE_TRANSFER_PROTOCOL", blocking=True, timeout=0.5)
            if msg is None:
                return
            raw = bytes(msg.payload)
            _, _, r_op, r_size, r_req, complete, _, r_offset = ftp.HEADER.unpack_from(raw)
            if r_req != ftp.BURST_READ_FILE:
                continue
            if r_op == ftp.ACK:
                pieces[r_offset] = raw[12:12 + r_size]
            if complete or r_op == ftp.NAK:
                return

    def download(self, path: str) -> bytes:
        """A whole file: open, one burst, ReadFile for whatever the burst lost or did not reach, terminate."""
        opcode, data, _ = self.request(ftp.OPEN_FILE_RO, path.encode() + b"\0")
        assert opcode == ftp.ACK, (path, data)
        size = int.from_bytes(data, "little")
        pieces: dict[int, bytes] = {}
        self.burst(0, pieces)
        offset = 0
        while offset < size:
            if offset not in pieces:
                opcode, data, r_offset = self.request(ftp.READ_FILE, offset=offset)
                assert opcode == ftp.ACK and r_offset == offset
                pieces[offset] = data
            offset += len(pieces[offset])
        assert self.request(ftp.TERMINATE_SESSION)[0] == ftp.ACK
        return b"".join(pieces[o] for o in sorted(pieces))[:size]
