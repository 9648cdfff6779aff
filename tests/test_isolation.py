"""Received fields that break conversions, and the isolation boundaries that keep one bad message (or
Zenoh query) from stopping the vehicle or the ground station."""

import json
import math
import socket

import pytest
import zenoh
from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.client.link import GcsLink
from gcs_tools.client.session import VehicleSession
from sitl.contract.fields import INT32_MAX, param_int
from sitl.contract.mission_items import (
    ACCEPTED,
    DO_CHANGE_SPEED,
    INVALID_PARAM1,
    INVALID_PARAM2,
    NAV_LOITER_TIME,
    NAV_WAYPOINT,
    MissionItem,
    validate,
)


@pytest.mark.parametrize(("value", "default", "expected"), [
    (math.nan, 0, 0), (math.nan, None, None), (21196.0, None, 21196), (-0.0, None, 0), (1.0, None, 1),
    (math.inf, 0, None), (-math.inf, 0, None), (1e38, 0, None), (-1e38, 0, None), (2.5, 0, None),
    (float(INT32_MAX), None, INT32_MAX), (float(INT32_MAX) + 1, None, None),
])
def test_param_int_reads_what_a_float_parameter_carries(value, default, expected):
    assert param_int(value, default) == expected


def test_param_int_range():
    assert param_int(256.0, high=255) is None and param_int(255.0, high=255) == 255
    assert param_int(-1.0, low=0) is None


def item(command, param1=0.0, param2=0.0):
    return MissionItem(0, 6, command, 0, 1, param1, param2, 0.0, math.nan, 473977420, 85455940, 3.0)


def test_mission_items_with_infinite_times_radii_or_speeds_are_refused_and_nan_is_unset():
    assert validate(item(NAV_WAYPOINT, math.inf)) == INVALID_PARAM1
    assert validate(item(NAV_LOITER_TIME, -math.inf)) == INVALID_PARAM1
    assert validate(item(NAV_WAYPOINT, 0.0, math.inf)) == INVALID_PARAM2
    assert validate(item(DO_CHANGE_SPEED, 1.0, math.inf)) == INVALID_PARAM2
    assert validate(item(DO_CHANGE_SPEED, 1.0, 11.0)) == INVALID_PARAM2
    for ok in (item(NAV_WAYPOINT, math.nan, math.nan), item(DO_CHANGE_SPEED, 1.0, math.nan),
               item(DO_CHANGE_SPEED, 1.0, -1.0), item(DO_CHANGE_SPEED, 1.0, 3.0)):
        assert validate(ok) == ACCEPTED


def test_the_ground_station_counts_a_message_it_cannot_take_and_reads_on(lane):
    """A vehicle's HOME_POSITION at latitude INT32_MAX x 1e-7 (214 deg) makes no Home: counted, not fatal."""
    port = lane.port()
    link = GcsLink(f"udpin:127.0.0.1:{port}")
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    try:
        session = VehicleSession(link)
        frames = [mavlink.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3),
                  mavlink.MAVLink_home_position_message(INT32_MAX, 0, 0, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0),
                  mavlink.MAVLink_local_position_ned_message(1000, 1.0, 2.0, -3.0, 0, 0, 0)]
        for msg in frames:
            vehicle.sendto(msg.pack(enc), ("127.0.0.1", port))
            enc.seq += 1
        received = []
        for _ in range(20):
            received += session.pump(0.05)
            if len(received) == 3:
                break
        assert [m.get_type() for m in received] == ["HEARTBEAT", "HOME_POSITION", "LOCAL_POSITION_NED"]
        assert session.faults.by_kind == {"HOME_POSITION": 1}
        assert session.state.home is None and session.state.position_ned_m == (1.0, 2.0, -3.0)
    finally:
        vehicle.close()
        link.close()


def test_the_logger_counts_a_message_it_cannot_tabulate_and_keeps_it_in_the_tlog(tmp_path, monkeypatch, lane):
    port = lane.port()
    from gcs_tools.logs import logger
    from gcs_tools.logs.tlog import read_tlog

    calls = []

    def csv_write(self, msg, t):
        calls.append(msg.get_type())
        if len(calls) == 1:
            raise RuntimeError("planted fault in a CSV row")

    monkeypatch.setattr(logger.CsvTables, "write", csv_write)
    settings = logger.LoggerSettings(connect=f"udpin:127.0.0.1:{port}", out=tmp_path / "x.tlog",
                                     csv_dir=tmp_path / "csv")
    recorder = logger.Recorder(settings, say=lambda _text: None)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    try:
        for _ in range(2):
            sender.sendto(mavlink.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3).pack(enc), ("127.0.0.1", port))
            enc.seq += 1
        for _ in range(10):
            recorder.link.receive(0.1)
            if len(calls) == 2:
                break
    finally:
        sender.close()
        recorder.close()
    assert calls == ["HEARTBEAT", "HEARTBEAT"] and recorder.faults.by_kind == {"HEARTBEAT": 1}
    assert len(read_tlog(tmp_path / "x.tlog").records) == 2


def test_a_faulty_zenoh_query_handler_answers_an_error_and_the_others_still_work(monkeypatch, lane):
    from sitl.contract.zenoh_keys import DEFAULT_PORT, client_config
    from sitl.link.zenoh_telemetry import ZenohTelemetry
    from sitl.model.config import load_config
    from sitl.process.runtime import Sitl, SitlSettings

    def broken(self, query):
        raise RuntimeError("planted fault in a query handler")

    monkeypatch.setattr(ZenohTelemetry, "_answer_params", broken)
    instance = lane.instance(0)
    sitl = Sitl(load_config(), SitlSettings(speedup=0.0, instance=instance, seed=1))
    session = zenoh.open(client_config(f"tcp/127.0.0.1:{DEFAULT_PORT + instance}"))
    try:
        sitl.autopilot.tick()
        sitl.telemetry.publish()
        for _ in range(2):
            replies = list(session.get(f"bicopter/{instance + 1}/params", timeout=5.0))
            assert len(replies) == 1 and replies[0].ok is None
            assert "planted fault" in json.loads(bytes(replies[0].err.payload.to_bytes()))["error"]
        state = list(session.get(f"bicopter/{instance + 1}/state", timeout=5.0))
        assert state[0].ok is not None and len(json.loads(bytes(state[0].ok.payload.to_bytes()))["truth"]) == 12
        assert sitl.telemetry.faults.by_kind == {"params": 2}
    finally:
        session.close()
        sitl.shutdown()
