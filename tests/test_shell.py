"""The shell over SERIAL_CONTROL (QGC's MAVLink Console, MAVSDK's shell), as PX4's mavlink shell answers:
echo, the command's output, the prompt, in replies of at most 70 bytes."""

import pytest
from autopilot_helpers import run_for
from pymavlink.dialects.v20 import common as mavlink
from test_streams import RecordingLink

from sitl.contract.geodesy import Home
from sitl.contract.modes import Mode
from sitl.link.server import VehicleServer
from sitl.link.shell import CHUNK, PROMPT, SHELL_DEVICE

ADDR = ("127.0.0.1", 14550)


@pytest.fixture
def console():
    from autopilot_helpers import new_autopilot

    ap = new_autopilot(3)
    link = RecordingLink()
    server = VehicleServer(ap, [link], 1, Home())

    def type_(text: str, device: int = SHELL_DEVICE) -> str:
        link.sent.clear()
        data = text.encode()
        for start in range(0, max(len(data), 1), CHUNK):  # as MAVSDK splits a long command
            chunk = data[start:start + CHUNK]
            msg = mavlink.MAVLink_serial_control_message(
                device, mavlink.SERIAL_CONTROL_FLAG_RESPOND | mavlink.SERIAL_CONTROL_FLAG_EXCLUSIVE, 0, 0,
                len(chunk), list(chunk.ljust(CHUNK, b"\0")))
            msg.pack(mavlink.MAVLink(None, srcSystem=255, srcComponent=190))
            server.receiver.dispatch(msg, link, ADDR)
        replies = link.of_type("SERIAL_CONTROL")
        assert all(r.count <= CHUNK and r.flags == mavlink.SERIAL_CONTROL_FLAG_REPLY for r in replies)
        assert all(to == ADDR for msg, to in link.sent if msg.get_type() == "SERIAL_CONTROL")
        return "".join(bytes(r.data[:r.count]).decode() for r in replies)

    return ap, server, link, type_


def test_the_console_opens_with_a_prompt_echoes_and_answers_version_and_help(console):
    _, _, _, type_ = console
    assert type_("") == PROMPT
    out = type_("ver all\r\n")
    assert out.startswith("ver all\r\n") and "bicopter-sitl" in out and "Python" in out and out.endswith(PROMPT)
    assert "param show" in type_("help\n")
    assert "nsh: frobnicate: command not found" in type_("frobnicate\n")
    assert type_("ver", device=mavlink.SERIAL_CONTROL_DEV_TELEM1) == ""  # no serial port is simulated


def test_param_show_and_set_act_on_the_parameter_table_and_announce_the_change(console):
    _, server, link, type_ = console
    shown = type_("param show MPC_*\n")
    assert "MPC_XY_CRUISE: 2.0000" in shown and "NAV_DLL_ACT" not in shown
    assert max(len(r.data) for r in link.of_type("SERIAL_CONTROL")) == CHUNK  # a long answer, in pieces
    assert "MPC_XY_CRUISE: 3.5000" in type_("param set MPC_XY_CRUISE 3.5\n")
    assert server.params.table.value("MPC_XY_CRUISE") == 3.5
    (notice,) = link.of_type("PARAM_VALUE")
    assert notice.param_id == "MPC_XY_CRUISE" and notice.param_value == 3.5
    assert "must be in" in type_("param set MPC_XY_CRUISE 99\n") and server.params.table.value("MPC_XY_CRUISE") == 3.5
    assert "no parameter" in type_("param set NOPE 1\n")


def test_commander_flies_the_vehicle_and_listener_prints_samples_as_the_vehicle_reaches_them(console):
    ap, server, link, type_ = console
    assert "Armed" in type_("commander arm\n") and ap.armed
    assert "Takeoff" in type_("commander takeoff\n")
    run_for(ap, 6.0)
    assert ap.mode is Mode.HOLD  # after the takeoff, on its own
    type_("commander mode posctl\n")
    assert ap.mode is Mode.POSITION and "mode: POSITION, armed" in type_("status\n")
    out = type_("listener vehicle_local_position -n 3\n")
    assert out.count("TOPIC: vehicle_local_position") == 1 and not out.endswith(PROMPT + PROMPT)
    link.sent.clear()
    for _ in range(30):  # the next two, at the topic's rate in sim time
        ap.tick()
        server.shell.service()  # what the server's stream() does after every step
    later = "".join(bytes(r.data[:r.count]).decode() for r in link.of_type("SERIAL_CONTROL"))
    assert later.count("TOPIC: vehicle_local_position") == 2 and later.endswith(PROMPT)
    lines = (out + later).splitlines()
    stamps = [int(line.split(":")[1]) for line in lines if line.strip().startswith("timestamp:")]
    samples = [int(line.split(":")[1]) for line in lines if line.strip().startswith("timestamp_sample:")]
    assert stamps == sorted(stamps) and len(set(stamps)) == 3
    assert [t - s for t, s in zip(stamps, samples, strict=True)] == [round(ap.vehicle.dt_s * 1e6)] * 3
    assert "one of" in type_("commander mode sport\n")
    assert "Disarmed" in type_("commander disarm -f\n") and not ap.armed
