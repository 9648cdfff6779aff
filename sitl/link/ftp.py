"""MAVLink FTP (FILE_TRANSFER_PROTOCOL), the vehicle's side, as PX4's ``mavlink_ftp.cpp`` serves it.

The file system a client sees is the vehicle's storage directory (``bicopter-sitl --storage-dir``), with
``/log`` the flight logs (wherever ``--log-dir`` put them) and ``/etc`` what the vehicle generates at start
(the component metadata QGroundControl reads). Every path is resolved inside its directory: a path with
``..``, or one whose real location (symlinks followed) is outside, is refused (NAK FileProtected), and so is
a write to the generated ``/etc``.

The payload is MAVLink's: ``seq_number`` (uint16), ``session``, ``opcode``, ``size``, ``req_opcode``,
``burst_complete``, a pad byte, ``offset`` (uint32), then up to 239 bytes of data. A reply carries the
request's sequence number + 1, ACK or NAK and the request's opcode; a NAK carries the error code (and
``errno`` for FailErrno). One session at a time, as PX4 (a second open is NAK NoSessionsAvailable). A
request repeated with the sequence number of the last one (its reply was lost; the same client, within
:data:`REPEAT_WINDOW_S`) gets the same reply again without being done twice, as the protocol asks, so a
lost ACK never writes or removes twice. A burst read
streams ACKs of the file from the offset, in bursts of about 35 kB (the last of a burst marked
``burst_complete``), or a NAK EOF at the end; the client asks for what it lost with ReadFile.
"""

from __future__ import annotations

import errno
import logging
import os
import struct
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from sitl.link.udp import SendBudget, UdpLink

log = logging.getLogger("bicopter-sitl")

HEADER = struct.Struct("<HBBBBBBI")
MAX_DATA = 239
PAYLOAD_LEN = HEADER.size + MAX_DATA
(NONE, TERMINATE_SESSION, RESET_SESSIONS, LIST_DIRECTORY, OPEN_FILE_RO, READ_FILE, CREATE_FILE, WRITE_FILE,
 REMOVE_FILE, CREATE_DIRECTORY, REMOVE_DIRECTORY, OPEN_FILE_WO, TRUNCATE_FILE, RENAME, CALC_FILE_CRC32,
 BURST_READ_FILE) = range(16)
ACK, NAK = 128, 129
(ERR_NONE, ERR_FAIL, ERR_FAIL_ERRNO, ERR_INVALID_DATA_SIZE, ERR_INVALID_SESSION, ERR_NO_SESSIONS_AVAILABLE, ERR_EOF,
 ERR_UNKNOWN_COMMAND, ERR_FILE_EXISTS, ERR_FILE_PROTECTED, ERR_FILE_NOT_FOUND) = range(11)
BURST_CHUNK_BYTES = 35_000
"""Bytes of one burst before ``burst_complete`` (PX4's, found empirically there)."""
READ_ONLY_MOUNTS = frozenset({"etc"})
REPEAT_WINDOW_S = 3.0
"""A request equal to the last one, from the same client within this long [s of wall time], is its
retransmission (a new client restarting at sequence 0 later is a new request)."""


class FtpError(Exception):
    """A request refused with an FTP error code (and the errno of a FailErrno)."""

    def __init__(self, code: int, err: int = 0) -> None:
        super().__init__(code, err)
        self.code, self.err = code, err


def px4_crc32(data: bytes, crc: int = 0) -> int:
    """PX4's ``crc32part`` (the reflected CRC-32 polynomial without the initial and final inversion), which
    CalcFileCRC32 answers with and MAVSDK's ``are_files_identical`` compares."""
    return zlib.crc32(data, crc ^ 0xFFFFFFFF) ^ 0xFFFFFFFF


@dataclass
class Session:
    path: Path
    file: object
    size: int
    writable: bool


@dataclass
class Burst:
    seq: int
    offset: int
    sent: int
    target: tuple[int, int]
    link: UdpLink
    addr: tuple[str, int]


class FtpService:
    """The FTP server of one vehicle.

    Parameters
    ----------
    root : Path
        The storage directory: ``/`` of the client's file system.
    mounts : dict
        Top-level names that are directories elsewhere (``{"log": log_dir, "etc": generated}``).
    """

    def __init__(self, root: Path, mounts: dict[str, Path] | None = None) -> None:
        self.root = Path(root)
        self.mounts = {name: Path(path) for name, path in (mounts or {}).items()}
        self.session: Session | None = None
        self._burst: Burst | None = None
        self._last: tuple[bytes, bytes, tuple[int, int], float] | None = None
        """(the last request's payload, its reply, who asked, when): a repeat gets the reply again."""
        self._budget = SendBudget()

    @property
    def pending(self) -> bool:
        return self._burst is not None

    # ------------------------------------------------------------------ paths
    def resolve(self, text: str, write: bool = False) -> Path:
        """The real path of a client's ``text``; FtpError FileProtected outside its directory (or a write to a
        read-only one)."""
        parts = [p for p in text.replace("\\", "/").split("/") if p not in ("", ".")]
        if ".." in parts:
            raise FtpError(ERR_FILE_PROTECTED)
        if parts and parts[0] in self.mounts:
            base, rest = self.mounts[parts[0]], parts[1:]
            if write and parts[0] in READ_ONLY_MOUNTS:
                raise FtpError(ERR_FILE_PROTECTED)
        else:
            base, rest = self.root, parts
        path = base.joinpath(*rest)
        real, real_base = path.resolve(), base.resolve()
        if real != real_base and real_base not in real.parents:
            raise FtpError(ERR_FILE_PROTECTED)  # a symlink out of it
        if write and not rest:
            raise FtpError(ERR_FILE_PROTECTED)  # the root or a mount point itself
        return path

    def _entries(self, text: str) -> list[str]:
        """A directory's listing as PX4 sends it: ``F<name>\\t<size>`` for a file, ``D<name>`` for a directory
        (hidden ones, symlinks and the mount points' real namesakes left out), sorted."""
        path = self.resolve(text)
        try:
            names = sorted(os.listdir(path))
        except FileNotFoundError as exc:
            raise FtpError(ERR_FILE_NOT_FOUND) from exc
        except OSError as exc:
            raise FtpError(ERR_FAIL_ERRNO, exc.errno or errno.EIO) from exc
        at_root = not [p for p in text.split("/") if p not in ("", ".")]
        out = []
        for name in names:
            if name.startswith(".") or (at_root and name in self.mounts):
                continue
            full = path / name
            if full.is_symlink():
                continue  # PX4 lists files and directories only
            if full.is_dir():
                out.append(f"D{name}")
            elif full.is_file():
                out.append(f"F{name}\t{full.stat().st_size}")
        if at_root:
            out = sorted(out + [f"D{name}" for name in self.mounts])
        return out

    # ------------------------------------------------------------------ requests
    def handle(self, msg, link: UdpLink, addr: tuple[str, int]) -> None:
        request = bytes(msg.payload)[:PAYLOAD_LEN].ljust(PAYLOAD_LEN, b"\0")
        target = (msg.get_srcSystem(), msg.get_srcComponent())
        seq, session, opcode, size, _, _, _, offset = HEADER.unpack_from(request)
        now = time.monotonic()
        last = self._last
        if last is not None and last[0] == request and last[2] == target and now - last[3] < REPEAT_WINDOW_S:
            reply = last[1]  # its reply was lost: the same again, not done twice
        else:
            if opcode == BURST_READ_FILE:
                started = self._start_burst(seq, session, offset, target, link, addr)
                if started:
                    return  # the burst is the answer
            reply = self._answer(request, seq, session, opcode, size, offset)
            self._last = (request, reply, target, now)
        link.send(mavlink.MAVLink_file_transfer_protocol_message(0, *target, list(reply)), addr)

    def _answer(self, request: bytes, seq: int, session: int, opcode: int, size: int, offset: int) -> bytes:
        data = b""
        try:
            if size > MAX_DATA:
                raise FtpError(ERR_INVALID_DATA_SIZE)
            data = self._do(opcode, session, offset, request[HEADER.size:HEADER.size + size])
            return self._reply(seq, session, ACK, opcode, data, offset)
        except FtpError as exc:
            error = bytes([exc.code, exc.err]) if exc.code == ERR_FAIL_ERRNO else bytes([exc.code])
            return self._reply(seq, session, NAK, opcode, error, offset)

    @staticmethod
    def _reply(seq: int, session: int, opcode: int, req_opcode: int, data: bytes, offset: int,
               burst_complete: int = 0) -> bytes:
        header = HEADER.pack((seq + 1) & 0xFFFF, session, opcode, len(data), req_opcode, burst_complete, 0, offset)
        return (header + data).ljust(PAYLOAD_LEN, b"\0")

    def _do(self, opcode: int, session: int, offset: int, data: bytes) -> bytes:
        text = data.split(b"\0", 1)[0].decode("utf-8", "replace")
        try:
            if opcode == NONE:
                return b""
            if opcode in (TERMINATE_SESSION, RESET_SESSIONS):
                if opcode == TERMINATE_SESSION and (session != 0 or self.session is None):
                    raise FtpError(ERR_INVALID_SESSION)
                self._close_session()
                return b""
            if opcode == LIST_DIRECTORY:
                return self._list(text, offset)
            if opcode in (OPEN_FILE_RO, CREATE_FILE, OPEN_FILE_WO):
                return self._open(opcode, text)
            if opcode == READ_FILE:
                return self._read(session, offset)
            if opcode == WRITE_FILE:
                s = self._session(session, write=True)
                s.file.seek(offset)
                s.file.write(data)
                s.file.flush()
                return struct.pack("<I", len(data))
            if opcode == REMOVE_FILE:
                self.resolve(text, write=True).unlink()
                return b""
            if opcode == CREATE_DIRECTORY:
                self.resolve(text, write=True).mkdir()
                return b""
            if opcode == REMOVE_DIRECTORY:
                self.resolve(text, write=True).rmdir()
                return b""
            if opcode == TRUNCATE_FILE:
                os.truncate(self.resolve(text, write=True), offset)
                return b""
            if opcode == RENAME:
                names = data.split(b"\0")
                if len(names) < 2 or not names[1]:
                    raise FtpError(ERR_FAIL_ERRNO, errno.EINVAL)
                old, new = (self.resolve(n.decode("utf-8", "replace"), write=True) for n in names[:2])
                old.rename(new)
                return b""
            if opcode == CALC_FILE_CRC32:
                crc = 0
                with self.resolve(text).open("rb") as f:
                    while chunk := f.read(65536):
                        crc = px4_crc32(chunk, crc)
                return struct.pack("<I", crc)
        except FileNotFoundError as exc:
            raise FtpError(ERR_FILE_NOT_FOUND) from exc
        except FileExistsError as exc:
            raise FtpError(ERR_FILE_EXISTS) from exc
        except OSError as exc:
            raise FtpError(ERR_FAIL_ERRNO, (exc.errno or errno.EIO) & 0xFF) from exc
        raise FtpError(ERR_UNKNOWN_COMMAND)

    def _list(self, text: str, offset: int) -> bytes:
        entries = self._entries(text)
        if offset and offset >= len(entries):
            raise FtpError(ERR_EOF)
        out = b""
        for entry in entries[offset:]:
            encoded = entry.encode() + b"\0"
            if len(out) + len(encoded) > MAX_DATA:
                break
            out += encoded
        return out

    def _open(self, opcode: int, text: str) -> bytes:
        if self.session is not None:
            raise FtpError(ERR_NO_SESSIONS_AVAILABLE)
        write = opcode != OPEN_FILE_RO
        path = self.resolve(text, write=write)
        if path.is_dir():
            raise FtpError(ERR_FAIL_ERRNO, errno.EISDIR)
        if opcode == CREATE_FILE:
            file = path.open("xb")
        elif opcode == OPEN_FILE_WO:
            file = path.open("r+b") if path.exists() else path.open("wb")
        else:
            file = path.open("rb")
        size = path.stat().st_size
        self.session = Session(path, file, size, write)
        return struct.pack("<I", size)

    def _session(self, session: int, write: bool = False) -> Session:
        if session != 0 or self.session is None or (write and not self.session.writable):
            raise FtpError(ERR_INVALID_SESSION)
        return self.session

    def _read(self, session: int, offset: int) -> bytes:
        s = self._session(session)
        if offset >= s.size:
            raise FtpError(ERR_EOF)
        s.file.seek(offset)
        return s.file.read(MAX_DATA)

    def _close_session(self) -> None:
        if self.session is not None:
            self.session.file.close()
        self.session = None
        self._burst = None

    def close(self) -> None:
        self._close_session()

    # ------------------------------------------------------------------ burst reads
    def _start_burst(self, seq, session, offset, target, link, addr) -> bool:
        if session != 0 or self.session is None:
            return False  # answered with a NAK InvalidSession by _answer
        self._burst = Burst(seq + 1, offset, 0, target, link, addr)
        return True

    def service(self) -> None:
        """Send the next part of a burst read (at up to :data:`sitl.link.udp.BULK_RATE_BYTES_S`)."""
        budget = self._budget.take()
        while self._burst is not None and budget > 0:
            b, s = self._burst, self.session
            if s is None or b.offset >= s.size:
                reply = self._reply(b.seq - 1, 0, NAK, BURST_READ_FILE, bytes([ERR_EOF]), b.offset)
                self._burst = None
            else:
                s.file.seek(b.offset)
                data = s.file.read(MAX_DATA)
                complete = b.sent + len(data) >= BURST_CHUNK_BYTES
                reply = self._reply(b.seq - 1, 0, ACK, BURST_READ_FILE, data, b.offset, int(complete))
                b.seq, b.offset, b.sent = (b.seq + 1) & 0xFFFF, b.offset + len(data), b.sent + len(data)
                if complete:
                    self._burst = None
            budget -= PAYLOAD_LEN
            b.link.send(mavlink.MAVLink_file_transfer_protocol_message(0, *b.target, list(reply)), b.addr)
