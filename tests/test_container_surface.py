"""What a container (or any script) relies on: the vehicle's instance from the environment, its streams sent
to a named host, the whole help on a wrong command line, `bicopter-gcs ping` and `bicopter-gcs router`."""

import socket
import subprocess
import sys
import threading
import time

import pytest

from gcs_tools.apps.cli import gcs_main
from sitl.cli import sitl_parser
from sitl.contract.wire import INSTANCE_ENV
from sitl.link.udp import UdpLink
from sitl.model.config import load_config
from sitl.process.runtime import Sitl, SitlSettings


def test_the_instance_comes_from_the_environment_unless_given(monkeypatch):
    monkeypatch.setenv(INSTANCE_ENV, "7")
    assert sitl_parser().parse_args([]).instance == 7
    assert sitl_parser().parse_args(["--instance", "2"]).instance == 2
    monkeypatch.setenv(INSTANCE_ENV, "seven")
    with pytest.raises(SystemExit):
        sitl_parser().parse_args([])


def test_a_wrong_command_line_prints_the_whole_help_and_exits_2():
    proc = subprocess.run([sys.executable, "-m", "sitl", "--bogus"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "--storage-dir" in proc.stderr and proc.stderr.rstrip().endswith("unrecognized arguments: --bogus")


def test_a_named_remote_is_resolved_once_and_an_unknown_one_is_a_clear_error():
    from pymavlink.dialects.v20 import common as mavlink

    link = UdpLink("api", ("127.0.0.1", 0), ("localhost", 9), mavlink.MAVLink(None))
    try:
        assert link.remote == ("127.0.0.1", 9) and link.describe().endswith("-> udp:localhost:9")
    finally:
        link.close()
    with pytest.raises(OSError, match="cannot resolve the remote host 'nowhere.invalid'"):
        UdpLink("api", ("127.0.0.1", 0), ("nowhere.invalid", 9), mavlink.MAVLink(None))


def test_ping_names_the_vehicle_and_is_no_ground_station_heartbeat(lane, capsys):
    instance = lane.instance(0)
    sitl = Sitl(load_config(), SitlSettings(instance=instance, zenoh=False, flight_log=False))
    thread = threading.Thread(target=sitl.run, daemon=True)
    thread.start()
    try:
        assert gcs_main(["ping", "--connect", f"udpout:127.0.0.1:{18570 + instance}", "--timeout", "20"]) == 0
        assert capsys.readouterr().out.startswith(
            f"vehicle {instance + 1} on udpout:127.0.0.1:{18570 + instance}: HOLD, disarmed, answered in ")
        assert sitl.autopilot.failsafes.gcs_heard_s is None  # the link-loss failsafe saw no ground station
    finally:
        sitl.stop()
        thread.join(30)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as quiet:
        quiet.bind(("127.0.0.1", 0))
        port = quiet.getsockname()[1]
        assert gcs_main(["ping", "--connect", f"udpout:127.0.0.1:{port}", "--timeout", "0.5"]) == 1
    err = capsys.readouterr().err.strip()
    assert err == f"bicopter-gcs ping: no vehicle heard on udpout:127.0.0.1:{port} within 0.5 s"


def test_the_router_forwards_between_two_sessions_and_a_busy_port_is_a_clear_error(lane):
    import zenoh

    from gcs_tools.client.zenoh_router import run_router
    from sitl.contract.zenoh_keys import client_config

    endpoint = f"tcp/127.0.0.1:{lane.port()}"
    stop, lines = threading.Event(), []
    router = threading.Thread(target=run_router, args=([endpoint], lines.append, stop), daemon=True)
    router.start()
    try:
        deadline = time.monotonic() + 10
        while not lines and time.monotonic() < deadline:
            time.sleep(0.05)
        assert lines and lines[0].endswith(f"listening on {endpoint}")
        heard = []
        vehicle = client_config(endpoint)  # as docker/zenoh-sitl.json5 has it: a client of the router
        vehicle.insert_json5("mode", '"client"')
        with zenoh.open(client_config(endpoint)) as subscriber, zenoh.open(vehicle) as publisher:
            sub = subscriber.declare_subscriber("bicopter/test/**", lambda s: heard.append(s.payload.to_bytes()))
            deadline = time.monotonic() + 10
            while not heard and time.monotonic() < deadline:
                publisher.put("bicopter/test/x", b"through the router")
                time.sleep(0.1)
            sub.undeclare()
        assert heard and heard[0] == b"through the router"
        with pytest.raises(OSError, match="cannot open a Zenoh router on"):
            run_router([endpoint], lines.append, threading.Event())
    finally:
        stop.set()
        router.join(10)
    assert lines[-1] == "zenoh router: stopped"
