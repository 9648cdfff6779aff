"""Structured fuzzing: every numeric field of every message the vehicle handles, set to the values that
break conversions (`bicopter-fuzz --structured` and the tests).

Random datagrams (:mod:`sitl.tools.fuzz`) almost never hit "the right command with one special float in one
parameter", which is how MAVSDK's plain disarm (param2 NaN) used to stop the vehicle. Here each case is
a valid, addressed message of a kind the vehicle acts on (a *base*, with the values a real client sends),
with one field, or two, replaced by a special value of its wire type: NaN, +-inf, -0.0, +-1e38 and 0 for
floats; 0 and the extremes of the type for integers. The cases are sent over the vehicle's real UDP
link in each flight state it can be in (disarmed on the ground, flying in Hold, Offboard, Mission) and
after each one the harness checks that:

- handling it raised nothing (no fault caught at the dispatch boundary, nothing escaping it);
- a command was answered with exactly the ACKs the protocol has (ACCEPTED, DENIED, UNSUPPORTED), and
  never FAILED;
- the vehicle's state changed only in the part the message governs, and only when it was accepted:
  a denied command changes nothing, SET_MESSAGE_INTERVAL changes stream rates only, PARAM_SET
  parameters only, and so on (:data:`MAY_CHANGE`);
- its heartbeat never stopped for more than 1.5 s of wall time.

Between cases the state is put back: by the autopilot's own calls where that reproduces it exactly
(a mode, a parameter, a stream rate), otherwise by flying the state up again on a fresh vehicle.
"""

from __future__ import annotations

import itertools
import logging
import math
import socket
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from sitl.autopilot.sticks import StickInput
from sitl.contract.mission_items import INT32_MAX, MissionItem
from sitl.contract.modes import LandedState, Mode
from sitl.contract.param_encoding import encode_value
from sitl.contract.parameters import maximum
from sitl.contract.wire import pack_frame
from sitl.link.ftp import (
    BURST_READ_FILE,
    CALC_FILE_CRC32,
    CREATE_DIRECTORY,
    CREATE_FILE,
    LIST_DIRECTORY,
    OPEN_FILE_RO,
    OPEN_FILE_WO,
    READ_FILE,
    REMOVE_DIRECTORY,
    REMOVE_FILE,
    RENAME,
    RESET_SESSIONS,
    TERMINATE_SESSION,
    TRUNCATE_FILE,
    WRITE_FILE,
)
from sitl.link.ftp import HEADER as FTP_HEADER
from sitl.link.ftp import PAYLOAD_LEN as FTP_PAYLOAD_LEN
from sitl.model.config import load_config
from sitl.process.runtime import Sitl, SitlSettings
from sitl.tools.fuzz import (
    FLIGHT,
    HEARTBEAT_GAP_LIMIT_S,
    HOME,
    INT_RANGES,
    MISSION,
    PARAMS,
    PROGRESS,
    RATES,
    SETPOINT,
    SILENCE_LIMIT_S,
    SPEED,
    STICKS,
    TARGET,
    UPLOAD,
    HeartbeatMeter,
    state_aspects,
)

FLOAT_SPECIALS = (math.nan, math.inf, -math.inf, -0.0, 1e38, -1e38, 0.0)
STATES = ("disarmed", "hold", "offboard", "mission")
NAN = math.nan
ENTER_BLOCK_TICKS = 25
ENTER_CLIMB_PARAM = "MPC_Z_VEL_MAX_UP"
ACK_RESULTS = {v: k.removeprefix("MAV_RESULT_") for k, v in vars(mavlink).items()
               if k.startswith("MAV_RESULT_") and isinstance(v, int) and k != "MAV_RESULT_ENUM_END"}
ANSWERS = {mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_UNSUPPORTED,
           mavlink.MAV_RESULT_TEMPORARILY_REJECTED}
"""The answers a command may get (TEMPORARILY_REJECTED: PX4's for a calibration while armed or busy, a request
for a message with nothing to say now)."""

HOME_E7 = (473977420, 85455940)
NEAR_E7 = (HOME_E7[0] + 300, HOME_E7[1] + 300)
"""A point 3 m north-east of home (degrees x 1e7), where the position commands send the vehicle."""
KEEP = (INT32_MAX, INT32_MAX)
"""COMMAND_INT's "leave it as it is" for x and y."""

# Commands the vehicle handles, with the parameters (1-7) a real client sends (MAVSDK and QGroundControl:
# NaN where unused) and, for COMMAND_INT, x and y (lat/lon x 1e7) and the frame.
COMMAND_BASES: list[tuple] = [
    # (name, command, params, fuzz pairs too[, (x, y) of the COMMAND_INT variant, its frame])
    ("arm", 400, (1, NAN, NAN, NAN, NAN, NAN, NAN), True),
    ("disarm", 400, (0, NAN, NAN, NAN, NAN, NAN, NAN), True),
    ("kill", 400, (0, 21196, NAN, NAN, NAN, NAN, NAN), False),
    ("set_mode_hold", 176, (1, 4, 3, NAN, NAN, NAN, NAN), True),
    ("set_mode_mission", 176, (1, 4, 4, NAN, NAN, NAN, NAN), True),
    ("set_mode_offboard", 176, (1, 6, 0, NAN, NAN, NAN, NAN), True),
    ("set_mode_follow", 176, (1, 4, 8, NAN, NAN, NAN, NAN), True),  # MAVSDK's follow_me.start()
    ("takeoff", 22, (NAN,) * 7, True),
    ("land", 21, (0, 0, 0, NAN, NAN, NAN, NAN), True),
    ("return_to_launch", 20, (0,) * 7, True),
    ("request_message", 512, (148, 0, 0, 0, 0, 0, 0), True),
    ("get_home_position", 410, (0, 0, 0, 0, 0, 0, 0), True),  # the legacy request (older MAVSDK, DroneKit)
    ("request_flight_information", 528, (1, 0, 0, 0, 0, 0, 0), True),  # MAVSDK's info plugin, older route
    ("terminate", 185, (1, 0, 0, 0, 0, 0, 0), False),  # MAVSDK's action.terminate()
    ("reset_parameters", 245, (2, 0, 0, 0, 0, 0, 0), True),  # QGC's "reset all to firmware's defaults"
    ("request_capabilities", 520, (1, 0, 0, 0, 0, 0, 0), True),
    ("mission_start", 300, (0, 0, 0, 0, 0, 0, 0), True),
    ("set_mission_current", 224, (1, 0, 0, 0, 0, 0, 0), True),
    ("change_speed", 178, (1, 3.0, -1, 0, 0, 0, 0), True),
    ("set_message_interval", 511, (33, 100_000, 0, 0, 0, 0, 0), True),
    # QGroundControl's "go to location" (AMSL 491 m = 3 m up), "pause" and "change altitude"; MAVSDK's
    # goto_location and do_orbit; DO_CHANGE_ALTITUDE; QGroundControl's "set home here".
    ("reposition", 192, (-1, 1, 0, NAN, 47.397745, 8.545597, 491.0), True, NEAR_E7, 0),
    ("pause", 192, (-1, 1, 0, NAN, NAN, NAN, NAN), True, KEEP, 0),
    ("change_altitude_reposition", 192, (-1, 1, 0, NAN, NAN, NAN, 492.0), True, KEEP, 0),
    ("orbit", 34, (2.0, 1.0, 0, NAN, 47.397745, 8.545597, 491.0), True, NEAR_E7, 5),
    ("change_altitude", 186, (4.0, 3, NAN, NAN, NAN, NAN, NAN), True),
    ("set_home", 179, (0, NAN, NAN, NAN, 47.397745, 8.545597, 488.0), True, NEAR_E7, 0),
    ("roi", 195, (0, NAN, NAN, NAN, 47.397745, 8.545597, 490.0), True, NEAR_E7, 0),  # QGC's "ROI"
    ("roi_none", 197, (0, NAN, NAN, NAN, NAN, NAN, NAN), True),
    ("gripper_release", 211, (1, 0, NAN, NAN, NAN, NAN, NAN), True),  # MAVSDK's gripper.release()
    ("set_actuator", 187, (1.0, NAN, NAN, NAN, NAN, NAN, 0), True),  # MAVSDK's action.set_actuator(1, 1.0)
    ("calibrate_gyro", 241, (1, 0, 0, 0, 0, 0, 0), True),  # MAVSDK's calibration.calibrate_gyro()
    ("calibrate_level", 241, (0, 0, 0, 0, 2, 0, 0), False),  # calibrate_level_horizon()
]
MAY_CHANGE: dict[str, set[str]] = {
    # What an accepted message may change (commands: only when ACKed ACCEPTED).
    # A disarm, a mission (re)started from its beginning and a new mission end a DO_CHANGE_SPEED (SPEED).
    # TARGET is the point the guidance flies to (what a mode change, a takeoff or a reposition moves).
    "COMMAND/400": {FLIGHT, PROGRESS, SPEED, TARGET}, "COMMAND/176": {FLIGHT, PROGRESS, SPEED, TARGET},
    "COMMAND/22": {FLIGHT, PROGRESS, TARGET}, "COMMAND/21": {FLIGHT, PROGRESS, TARGET},
    "COMMAND/20": {FLIGHT, PROGRESS, TARGET}, "COMMAND/300": {FLIGHT, PROGRESS, SPEED, TARGET},
    "COMMAND/224": {PROGRESS, TARGET}, "COMMAND/178": {SPEED, TARGET},
    "COMMAND/192": {FLIGHT, PROGRESS, TARGET}, "COMMAND/186": {FLIGHT, PROGRESS, TARGET},
    "COMMAND/34": {FLIGHT, PROGRESS, TARGET}, "COMMAND/179": {HOME}, "COMMAND/195": {TARGET},
    "COMMAND/197": {TARGET}, "COMMAND/211": {PARAMS}, "COMMAND/187": {PARAMS},
    "COMMAND/185": {FLIGHT, PROGRESS, SPEED, TARGET}, "COMMAND/245": {PARAMS},
    "COMMAND/511": {RATES}, "COMMAND/241": {PARAMS}, "PARAM_SET": {PARAMS},
    "SET_POSITION_TARGET_LOCAL_NED": {SETPOINT, TARGET},
    "SET_POSITION_TARGET_GLOBAL_INT": {SETPOINT, TARGET}, "SET_ATTITUDE_TARGET": {SETPOINT, TARGET},
    "SET_MODE": {FLIGHT, PROGRESS, SPEED, TARGET}, "MANUAL_CONTROL": {STICKS}, "RC_CHANNELS_OVERRIDE": {STICKS},
    "MISSION_COUNT": {MISSION, PROGRESS, UPLOAD, FLIGHT, SPEED, TARGET},
    "MISSION_ITEM_INT": {MISSION, PROGRESS, UPLOAD, FLIGHT, SPEED, TARGET},
    "MISSION_ITEM": {MISSION, PROGRESS, UPLOAD, FLIGHT, SPEED, TARGET},
    "MISSION_CLEAR_ALL": {MISSION, PROGRESS, UPLOAD, FLIGHT, SPEED, TARGET},
    "MISSION_SET_CURRENT": {PROGRESS, TARGET},
}
"""Aspects of the state each message may change; a message not named here must change nothing."""
FIXED_FIELDS = {"target_system", "target_component", "command", "target"}
"""Fields that make the case what it is (its address and its command) and are not fuzzed."""


@dataclass(frozen=True)
class Base:
    """A valid message the vehicle acts on, as a real client sends it: the starting point of cases."""

    name: str
    cls: type
    values: dict
    pairs: bool = True
    prelude: Callable[[int], list] | None = None
    """Messages sent before each case (e.g. the MISSION_COUNT that opens an upload for an item)."""

    @property
    def key(self) -> str:
        if self.cls in (mavlink.MAVLink_command_long_message, mavlink.MAVLink_command_int_message):
            return f"COMMAND/{self.values['command']}"
        return self.cls.msgname

    def fields(self) -> list[tuple[str, str]]:
        """(name, wire type) of every fuzzed field."""
        return [(n, t) for n, t in zip(self.cls.fieldnames, self.cls.fieldtypes, strict=True)
                if n not in FIXED_FIELDS and t != "char"]


def specials(wire_type: str) -> tuple:
    """The values that break conversions, for one wire type."""
    if wire_type in ("float", "double"):
        return FLOAT_SPECIALS
    lo, hi = INT_RANGES[wire_type]
    return tuple(dict.fromkeys((0, lo, hi)))


def bases(sysid: int) -> list[Base]:
    """Every message the vehicle handles, each with the values a real client sends."""
    long_cls, int_cls = mavlink.MAVLink_command_long_message, mavlink.MAVLink_command_int_message
    out = []
    for name, command, p, pairs, *position in COMMAND_BASES:
        (x, y), frame = position or ((0, 0), mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
        out.append(Base(f"{name}/long", long_cls, dict(
            target_system=sysid, target_component=1, command=command, confirmation=0, param1=p[0], param2=p[1],
            param3=p[2], param4=p[3], param5=p[4], param6=p[5], param7=p[6]), pairs))
        out.append(Base(f"{name}/int", int_cls, dict(
            target_system=sysid, target_component=1, frame=frame, command=command,
            current=0, autocontinue=0, param1=p[0], param2=p[1], param3=p[2], param4=p[3], x=x, y=y, z=p[6]),
            pairs))
    addressed = dict(target_system=sysid, target_component=1)
    item = dict(addressed, seq=0, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=16, current=0,
                autocontinue=1, param1=0.0, param2=0.5, param3=0.0, param4=NAN, x=473977420 + 100,
                y=85455940 + 100, z=3.0, mission_type=0)

    def open_upload(sysid_: int) -> list:
        return [mavlink.MAVLink_mission_count_message(sysid_, 1, 1, 0)]

    out += [
        Base("setpoint", mavlink.MAVLink_set_position_target_local_ned_message, dict(
            addressed, time_boot_ms=0, coordinate_frame=1, type_mask=0x0DF8, x=1.0, y=-1.0, z=-2.5, vx=0.0, vy=0.0,
            vz=0.0, afx=0.0, afy=0.0, afz=0.0, yaw=0.0, yaw_rate=0.0)),
        Base("setpoint_body_velocity", mavlink.MAVLink_set_position_target_local_ned_message, dict(
            addressed, time_boot_ms=0, coordinate_frame=8, type_mask=0x05C7, x=0.0, y=0.0, z=0.0, vx=1.0, vy=0.0,
            vz=-0.5, afx=0.0, afy=0.0, afz=0.0, yaw=0.0, yaw_rate=0.5)),
        Base("setpoint_global", mavlink.MAVLink_set_position_target_global_int_message, dict(
            addressed, time_boot_ms=0, coordinate_frame=6, type_mask=0x0DF8, lat_int=NEAR_E7[0], lon_int=NEAR_E7[1],
            alt=2.5, vx=0.0, vy=0.0, vz=0.0, afx=0.0, afy=0.0, afz=0.0, yaw=0.0, yaw_rate=0.0)),
        Base("attitude", mavlink.MAVLink_set_attitude_target_message, dict(
            addressed, time_boot_ms=0, type_mask=0x07, q=[0.9962, 0.0872, 0.0, 0.0], body_roll_rate=0.0,
            body_pitch_rate=0.0, body_yaw_rate=0.0, thrust=0.4)),
        Base("attitude_rate", mavlink.MAVLink_set_attitude_target_message, dict(
            addressed, time_boot_ms=0, type_mask=0x80, q=[1.0, 0.0, 0.0, 0.0], body_roll_rate=0.1,
            body_pitch_rate=0.0, body_yaw_rate=0.3, thrust=0.4)),
        Base("set_mode_message", mavlink.MAVLink_set_mode_message, dict(
            target_system=sysid, base_mode=mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode=0x03040000)),
        Base("manual_control", mavlink.MAVLink_manual_control_message, dict(
            target=sysid, x=200, y=-100, z=500, r=0, buttons=0)),
        Base("rc_channels_override", mavlink.MAVLink_rc_channels_override_message, dict(
            target_system=sysid, target_component=1, chan1_raw=1500, chan2_raw=1600, chan3_raw=1500, chan4_raw=1500,
            chan5_raw=65535, chan6_raw=65535, chan7_raw=65535, chan8_raw=65535)),
        Base("follow_target", mavlink.MAVLink_follow_target_message, dict(
            timestamp=0, est_capabilities=3, lat=473977420 + 200, lon=85455940, alt=490.0, vel=[1.0, 0.0, 0.0],
            acc=[NAN] * 3, attitude_q=[1.0, NAN, NAN, NAN], rates=[NAN] * 3, position_cov=[NAN] * 3,
            custom_state=0)),
        Base("mission_count", mavlink.MAVLink_mission_count_message, dict(addressed, count=2, mission_type=0)),
        Base("mission_item_int", mavlink.MAVLink_mission_item_int_message, item, prelude=open_upload),
        Base("mission_item_do_jump", mavlink.MAVLink_mission_item_int_message, dict(
            item, frame=mavlink.MAV_FRAME_MISSION, command=mavlink.MAV_CMD_DO_JUMP, param1=0.0, param2=1.0,
            param4=0.0, x=0, y=0, z=0.0), prelude=open_upload),
        Base("mission_item", mavlink.MAVLink_mission_item_message,
             dict(item, x=47.3977420 + 1e-5, y=8.5455940 + 1e-5), prelude=open_upload),
        Base("mission_request_list", mavlink.MAVLink_mission_request_list_message, dict(addressed, mission_type=0)),
        Base("mission_request_int", mavlink.MAVLink_mission_request_int_message, dict(addressed, seq=0,
                                                                                      mission_type=0)),
        Base("mission_request", mavlink.MAVLink_mission_request_message, dict(addressed, seq=0, mission_type=0)),
        Base("mission_clear_all", mavlink.MAVLink_mission_clear_all_message, dict(addressed, mission_type=1)),
        Base("mission_set_current", mavlink.MAVLink_mission_set_current_message, dict(addressed, seq=0)),
        Base("param_request_list", mavlink.MAVLink_param_request_list_message, dict(addressed)),
        Base("param_request_read", mavlink.MAVLink_param_request_read_message,
             dict(addressed, param_id=b"MPC_XY_CRUISE", param_index=-1)),
        Base("param_set_real", mavlink.MAVLink_param_set_message,
             dict(addressed, param_id=b"MPC_XY_CRUISE", param_value=3.0, param_type=mavlink.MAV_PARAM_TYPE_REAL32)),
        Base("param_set_int", mavlink.MAVLink_param_set_message,
             dict(addressed, param_id=b"NAV_DLL_ACT", param_value=_int_as_float(2),
                  param_type=mavlink.MAV_PARAM_TYPE_INT32)),
        Base("ping", mavlink.MAVLink_ping_message, dict(time_usec=1, seq=1, target_system=0, target_component=0)),
        Base("timesync", mavlink.MAVLink_timesync_message, dict(tc1=0, ts1=1_700_000_000_000_000_000)),
        Base("heartbeat", mavlink.MAVLink_heartbeat_message, dict(
            type=mavlink.MAV_TYPE_GCS, autopilot=mavlink.MAV_AUTOPILOT_INVALID, base_mode=0, custom_mode=0,
            system_status=mavlink.MAV_STATE_ACTIVE, mavlink_version=3)),
        Base("log_request_list", mavlink.MAVLink_log_request_list_message, dict(addressed, start=0, end=0xFFFF)),
        Base("log_request_data", mavlink.MAVLink_log_request_data_message, dict(addressed, id=0, ofs=0, count=900),
             prelude=lambda sysid_: [mavlink.MAVLink_log_request_list_message(sysid_, 1, 0, 0xFFFF)]),
        Base("log_request_end", mavlink.MAVLink_log_request_end_message, dict(addressed)),
        Base("log_erase", mavlink.MAVLink_log_erase_message, dict(addressed)),
        Base("serial_control", mavlink.MAVLink_serial_control_message, dict(
            device=mavlink.SERIAL_CONTROL_DEV_SHELL, flags=6, timeout=0, baudrate=0, count=7,
            data=list(b"status\n".ljust(70, b"\0")))),
    ]
    ftp_open = [mavlink.MAVLink_file_transfer_protocol_message(0, sysid, 1, ftp_payload(OPEN_FILE_WO, b"/fuzz.bin"))]
    for name, opcode, data, offset, prelude in FTP_CASES:
        out.append(Base(f"ftp_{name}", mavlink.MAVLink_file_transfer_protocol_message, dict(
            target_network=0, target_system=sysid, target_component=1, payload=ftp_payload(opcode, data, offset)),
            prelude=(lambda sysid_, p=ftp_open: list(p)) if prelude else None))
    return out


FTP_CASES = (
    ("list", LIST_DIRECTORY, b"/", 0, False), ("list_log", LIST_DIRECTORY, b"/log", 0, False),
    ("open_ro", OPEN_FILE_RO, b"/etc", 0, False), ("read", READ_FILE, b"", 0, True),
    ("burst", BURST_READ_FILE, b"", 0, True), ("create", CREATE_FILE, b"/fuzz_new.bin", 0, False),
    ("open_wo", OPEN_FILE_WO, b"/fuzz.bin", 0, False), ("write", WRITE_FILE, b"data", 8, True),
    ("truncate", TRUNCATE_FILE, b"/fuzz.bin", 2, False), ("crc", CALC_FILE_CRC32, b"/fuzz.bin", 0, False),
    ("rename", RENAME, b"/fuzz.bin\0/fuzz2.bin", 0, False), ("remove", REMOVE_FILE, b"/fuzz2.bin", 0, False),
    ("mkdir", CREATE_DIRECTORY, b"/fuzzdir", 0, False), ("rmdir", REMOVE_DIRECTORY, b"/fuzzdir", 0, False),
    ("traversal", OPEN_FILE_RO, b"/../../etc/passwd", 0, False), ("terminate", TERMINATE_SESSION, b"", 0, True),
    ("reset", RESET_SESSIONS, b"", 0, False),
)
"""Every FTP opcode the vehicle serves, as a client sends it: (name, opcode, data, offset, opens a file first)."""


def ftp_payload(opcode: int, data: bytes = b"", offset: int = 0, seq: int = 1) -> list[int]:
    """A FILE_TRANSFER_PROTOCOL payload (:mod:`sitl.link.ftp`): header, then ``data`` (a path NUL-terminated)."""
    body = data + b"\0" if data and opcode not in (WRITE_FILE,) else data
    raw = FTP_HEADER.pack(seq, 0, opcode, len(body), 0, 0, 0, offset) + body
    return list(raw.ljust(FTP_PAYLOAD_LEN, b"\0"))


def _int_as_float(value: int) -> float:
    """An INT32 parameter value as PARAM_SET carries it (its bytes read as a float)."""
    return encode_value(value, True)


def cases(base: Base, pairs_limit: int | None = None, rng: np.random.Generator | None = None) -> Iterator[dict]:
    """The values of every case of ``base``: the base itself, each field alone, then pairs (all, or
    ``pairs_limit`` of them drawn by ``rng``)."""
    fields = base.fields()
    yield {}  # the base itself, as a real client sends it
    for name, kind in fields:
        for value in specials(kind):
            yield {name: value}
    if not base.pairs:
        return
    pair_cases = [((a, va), (b, vb)) for (a, ka), (b, kb) in itertools.combinations(fields, 2)
                  for va in specials(ka) for vb in specials(kb)]
    if pairs_limit is not None and pairs_limit < len(pair_cases):
        chosen = (rng or np.random.default_rng(0)).choice(len(pair_cases), size=pairs_limit, replace=False)
        pair_cases = [pair_cases[i] for i in sorted(chosen)]
    for (a, va), (b, vb) in pair_cases:
        yield {a: va, b: vb}


def build(base: Base, change: dict):
    """The message of one case (array fields take the special value in every element)."""
    values = dict(base.values)
    for name, value in change.items():
        length = base.cls.array_lengths[base.cls.ordered_fieldnames.index(name)]  # lengths are in wire order
        values[name] = [value] * length if length else value
    return base.cls(**values)


@dataclass
class StructuredReport:
    """What a structured campaign sent and found."""

    cases: dict[str, int] = field(default_factory=dict)
    """Cases sent, by base (``arm/long``, ``setpoint``, ...)."""
    acks: dict[str, dict[str, int]] = field(default_factory=dict)
    """COMMAND_ACK results, by base."""
    faults: list[str] = field(default_factory=list)
    illegitimate_changes: list[str] = field(default_factory=list)
    unanswered: list[str] = field(default_factory=list)
    heartbeats: int = 0
    max_heartbeat_gap_s: float = 0.0
    """In this process's CPU time (:class:`~sitl.tools.fuzz.HeartbeatMeter`)."""
    max_heartbeat_wall_gap_s: float = 0.0
    resets: int = 0
    wall_s: float = 0.0

    @property
    def total(self) -> int:
        return sum(self.cases.values())

    @property
    def ok(self) -> bool:
        return (not self.faults and not self.illegitimate_changes and not self.unanswered
                and self.heartbeats > 0 and self.max_heartbeat_gap_s <= HEARTBEAT_GAP_LIMIT_S
                and self.max_heartbeat_wall_gap_s <= SILENCE_LIMIT_S)

    def by_command(self) -> dict[str, int]:
        """Cases per command or message type (the two encodings and every base of a command together)."""
        out: dict[str, int] = {}
        for name, count in self.cases.items():
            key = name.split("/")[0]
            out[key] = out.get(key, 0) + count
        return out


class StructuredHarness:
    """A real vehicle (in this process, lockstep, its UDP links on loopback) brought into each flight state.

    Parameters
    ----------
    instance : int
        Port offset of the vehicle: pick one no other vehicle uses.
    """

    def __init__(self, instance: int = 44, seed: int = 0) -> None:
        self.instance = instance
        self.seed = seed
        self.config = load_config()
        self.sitl = None
        self.state = ""
        self.baseline: dict = {}
        self.meter = HeartbeatMeter(instance)
        self.sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sender.bind(("127.0.0.1", 0))
        self.sender.setblocking(False)
        self.encoder = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
        self.parser = mavlink.MAVLink(None)
        self.report = StructuredReport()
        self._logs = tempfile.TemporaryDirectory(prefix="bicopter-fuzz-logs-")
        """The vehicles' storage (LOG_ERASE and FTP removals are among the cases: never the user's own), with
        a log in it for the log protocol's cases to read (the vehicles write none: a reset would write one)."""
        day = Path(self._logs.name) / "log" / "2026-01-01"
        day.mkdir(parents=True)
        (day / "00_00_00.ulg").write_bytes(bytes(range(256)) * 20)

    @property
    def sysid(self) -> int:
        return self.instance + 1

    def close(self) -> None:
        self._shutdown_quietly()
        self._logs.cleanup()
        self.meter.close()
        self.sender.close()

    # ---------------------------------------------------------------- states
    def enter(self, state: str) -> None:
        """A fresh vehicle, flown into ``state`` (one of :data:`STATES`) with the autopilot's own calls."""
        self._shutdown_quietly()
        self.sitl = Sitl(self.config, SitlSettings(speedup=0.0, instance=self.instance, zenoh=False, seed=self.seed,
                                                   storage_dir=Path(self._logs.name), flight_log=False))
        ap = self.sitl.autopilot
        ap.set_mission(demo_mission())
        self._ticks(5)
        if state != "disarmed":
            # A state is flown up again after every case that changed it (hundreds of times a state): the climb
            # is taken at the fastest climb speed the parameter allows, which is put back before the state's
            # baseline is taken.
            table = self.sitl.server.params.table
            climb = table.value(ENTER_CLIMB_PARAM)
            table.set(ENTER_CLIMB_PARAM, maximum(ENTER_CLIMB_PARAM))
            must(ap.arm())
            must(ap.takeoff(2.5))
            # Blocks of ticks, as the lockstep runtime runs them, and no streams but the heartbeat while it
            # climbs (nobody reads them): the same flight, in a fraction of the time (a flying state is flown
            # up again after every case that changed it: hundreds of times).
            server = self.sitl.server
            rates = dict(server.scheduler.rates_hz)
            server.set_rates({name: 0.0 for name in rates if name != "HEARTBEAT"})
            ticks = 0
            while ticks < 4000 and not (ap.landed_state is LandedState.IN_AIR and ap.guidance.done()):
                ticks += self.sitl.step(max_ticks=ENTER_BLOCK_TICKS)
            server.set_rates(rates)
            table.set(ENTER_CLIMB_PARAM, climb)
            must(ap.set_mode(Mode.HOLD))
            if state == "offboard":
                must(ap.offboard_setpoint((0.0, 0.0, -2.5), None, 0.0))
                must(ap.set_mode(Mode.OFFBOARD))
            elif state == "mission":
                must(ap.set_mode(Mode.MISSION))
            self._ticks(2)
            if ap.mode.name.lower() != state:
                raise RuntimeError(f"could not bring the vehicle into {state}: it is in {ap.mode.name}")
        self.state = state
        self.baseline = self.aspects()
        self._drain()
        self.meter.restart()  # the gap while a state is flown up again is not the vehicle's

    def _shutdown_quietly(self) -> None:
        """Shut the vehicle down without its per-link summary lines (hundreds of re-flown states); errors
        still show."""
        if self.sitl is None:
            return
        logger = logging.getLogger("bicopter-sitl")
        level = logger.level
        logger.setLevel(logging.ERROR)
        try:
            self.sitl.shutdown()
        finally:
            logger.setLevel(level)

    def _ticks(self, n: int) -> None:
        for _ in range(n):
            self.sitl.step()

    def aspects(self) -> dict[str, object]:
        """The vehicle's state, in the parts :data:`MAY_CHANGE` speaks of."""
        return state_aspects(self.sitl)

    def restore(self) -> None:
        """Put the state back as it was on entering (cheaply where the autopilot's calls do it exactly)."""
        self.sitl.autopilot.calibration.cancel()  # one started by the case would write its results later
        now = self.aspects()
        if now == self.baseline:
            return
        server, ap = self.sitl.server, self.sitl.autopilot
        table = server.params.table
        for param, value in zip(table.entries, self.baseline[PARAMS], strict=True):
            if param.get() != value:
                table.set(param.name, value)
        server.set_rates(dict(self.baseline[RATES]))  # and rescheduled: a rate set to 0 and back streams again
        server.missions.cancel_upload()
        if now[MISSION] != self.baseline[MISSION]:
            mission, stores = self.baseline[MISSION]
            ap.set_mission(list(mission))
            server.missions.stores = {kind: list(items) for kind, items in zip(server.missions.stores, stores,
                                                                               strict=True)}
        if self.aspects()[PROGRESS] != self.baseline[PROGRESS]:
            ap.set_current_item(self.baseline[PROGRESS][0])
        ap.missions.speed_override_m_s = self.baseline[SPEED]  # after set_mission, which clears it
        ap.home_ned[:] = self.baseline[HOME]
        if now[STICKS] != self.baseline[STICKS]:
            ap.sticks = StickInput(ap.params)  # a harness's liberty: no request forgets the sticks
        if now[SETPOINT] != self.baseline[SETPOINT]:
            if self.baseline[SETPOINT] is None:
                ap.offboard.setpoint = None  # a harness's liberty: no request forgets a setpoint
            else:
                ap.offboard_setpoint(*self.baseline[SETPOINT][:2], self.baseline[SETPOINT][3],
                                     self.baseline[SETPOINT][2])
        if now[FLIGHT] != self.baseline[FLIGHT]:
            if ap.armed and not self.baseline[FLIGHT][1]:
                ap.disarm(reason="fuzz restore")  # armed on the ground by the case
            if ap.armed == self.baseline[FLIGHT][1]:
                ap.set_mode(self.baseline[FLIGHT][0])
        if self.aspects() != self.baseline:
            self.report.resets += 1
            self.enter(self.state)

    # ---------------------------------------------------------------- cases
    def _send(self, msg) -> None:
        data = pack_frame(msg, self.encoder)
        self.sender.sendto(data, ("127.0.0.1", 14580 + self.instance))

    def _drain(self) -> list:
        """Replies to our sender socket since the last call."""
        out = []
        while True:
            try:
                data = self.sender.recv(65535)
            except BlockingIOError:
                break
            out += [m for m in (self.parser.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]
        return out

    def _watch_heartbeats(self) -> None:
        self.meter.drain()
        self.report.heartbeats, self.report.max_heartbeat_gap_s = self.meter.heartbeats, self.meter.max_gap_s
        self.report.max_heartbeat_wall_gap_s = self.meter.max_wall_gap_s

    def run_case(self, base: Base, change: dict) -> None:
        """Send one case, let the vehicle handle it, check it, put the state back."""
        server = self.sitl.server
        before, faults_before = self.aspects(), server.faults.total
        label = f"{self.state} {base.name} {change}"
        self._drain()
        try:
            msg = build(base, change)
            for extra in base.prelude(self.sysid) if base.prelude else []:
                self._send(extra)
            self._send(msg)
            server.poll()
            server.stream()
            server.service_wall_clock()
        except Exception as exc:  # noqa: BLE001 - a fault is what we are looking for
            self.report.faults.append(f"{label}: {type(exc).__name__}: {exc}")
            self.enter(self.state)
            return
        self.report.cases[base.name] = self.report.cases.get(base.name, 0) + 1
        if server.faults.total != faults_before:
            self.report.faults.append(f"{label}: a fault was caught at the dispatch boundary "
                                      f"({dict(server.faults.by_kind)})")
        accepted = True
        if base.key.startswith("COMMAND/"):
            acks = [m for m in self._drain() if m.get_type() == "COMMAND_ACK" and m.command == msg.command]
            results = self.report.acks.setdefault(base.name, {})
            for ack in acks:
                results[ACK_RESULTS.get(ack.result, str(ack.result))] = results.get(
                    ACK_RESULTS.get(ack.result, str(ack.result)), 0) + 1
            if len(acks) != 1 or acks[0].result not in ANSWERS:
                self.report.unanswered.append(f"{label}: acks {[ACK_RESULTS.get(a.result) for a in acks]}")
            accepted = bool(acks) and acks[0].result == mavlink.MAV_RESULT_ACCEPTED
        allowed = MAY_CHANGE.get(base.key, set()) if accepted else set()
        after = self.aspects()
        changed = {k for k in after if after[k] != before[k]}
        if changed - allowed:
            self.report.illegitimate_changes.append(f"{label}: changed {sorted(changed - allowed)}")
        self._watch_heartbeats()
        self.restore()


def demo_mission() -> list[MissionItem]:
    """Two waypoints near home at 3 m: something for the mission commands to act on."""
    return [MissionItem(0, 6, 16, 1, 1, 0.0, 0.5, 0.0, NAN, 473977420 + 200, 85455940, 3.0),
            MissionItem(1, 6, 16, 0, 1, 0.0, 0.5, 0.0, NAN, 473977420 + 200, 85455940 + 200, 3.0)]


def must(outcome) -> None:
    if not outcome.accepted:
        raise RuntimeError(f"setting up the fuzzed state: {outcome.message}")


def run_structured(states=STATES, pairs_limit: int | None = None, instance: int = 44, seed: int = 0,
                   only: set[str] | None = None, progress=None) -> StructuredReport:
    """Every base's cases in every state; ``pairs_limit`` pairs per base (None: all of them)."""
    harness = StructuredHarness(instance, seed)
    rng = np.random.default_rng(seed)
    start = time.monotonic()
    try:
        for state in states:
            harness.enter(state)
            for base in bases(harness.sysid):
                if only is not None and base.name.split("/")[0] not in only:
                    continue
                for change in cases(base, pairs_limit, rng):
                    harness.run_case(base, change)
                if progress is not None:
                    progress(f"{state}: {base.name} done, {harness.report.total} cases, "
                             f"{len(harness.report.faults)} faults, {harness.report.resets} resets")
        harness.report.wall_s = time.monotonic() - start
        return harness.report
    finally:
        harness.close()
