"""The image and the compose stacks built, started and flown, on a Docker daemon of the tests' own.

Built as a user builds them (``docker/Dockerfile``, ``docker/compose*.yaml``) on the base a registry gives or,
where none answers, on one made from Debian's packages (``docker_engine.py``). The compose files are run as
written but for their addresses: every container gets host networking (no traffic leaves loopback) and the
ports of this test process's lane, so the files' service names and published ports become loopback ports.
Skipped, saying why, only where no daemon can be started.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from docker_engine import IMAGE, REPO, DockerEngine, DockerUnavailableError, base_image, build_image, prepared_engine
from mavclient import Client
from pymavlink import mavutil

import sitl
from gcs_tools.logs.tlog import read_tlog

pytestmark = pytest.mark.xdist_group("docker")
m = mavutil.mavlink
NAN = math.nan
DOCKER = REPO / "docker"


@pytest.fixture(scope="module")
def engine():
    say = lambda line: print(line, file=sys.stderr)  # noqa: E731
    prepared = os.environ.get("BICOPTER_DOCKER_STATE")
    if prepared:  # .ci/run made the daemon and the image while it installed the environment
        try:
            engine, state = prepared_engine(Path(prepared), say=say)
        except DockerUnavailableError as exc:
            pytest.skip(f"no Docker daemon can be started here: {exc}")
        say(f"\nimage {IMAGE} on {state['base']}, prepared by .ci/run: built in {state['build_s']:.0f} s, "
            f"{state['size_mb']:.0f} MB")
        yield engine
        return
    try:
        engine = DockerEngine()
    except DockerUnavailableError as exc:
        pytest.skip(f"no Docker daemon can be started here: {exc}")
    try:
        base = base_image(engine, say=say)
        seconds = build_image(engine, base)
        size_mb = int(engine.run("image", "inspect", IMAGE, "--format", "{{.Size}}").stdout) / 1e6
        say(f"\nimage {IMAGE} on {base}: built in {seconds:.0f} s, {size_mb:.0f} MB")
        yield engine
    finally:
        engine.stop()


def _ping(port: int, timeout_s: float = 30.0) -> str:
    result = subprocess.run([sys.executable, "-m", "gcs_tools", "ping", "--connect", f"udpout:127.0.0.1:{port}",
                             "--timeout", str(timeout_s)], capture_output=True, text=True, timeout=timeout_s + 30)
    assert result.returncode == 0, result.stderr
    return result.stdout


class Pilot(Client):
    """The e2e tests' pymavlink client, at a container vehicle's API port; ``command`` returns the ACK's result."""

    def __init__(self, instance: int) -> None:
        super().__init__(port=14580 + instance)
        self.sysid = instance + 1

    def command(self, command, *params):
        super().command(command, *params, target_system=self.sysid)
        return self.ack(command).result


def test_a_vehicle_container_arms_takes_off_lands_and_stops_on_docker_stop(engine, lane):
    instance = lane.instance(0)
    labels = json.loads(engine.run("image", "inspect", IMAGE, "--format", "{{json .Config.Labels}}").stdout)
    assert labels["org.opencontainers.image.version"] == sitl.__version__
    assert engine.run("run", "--rm", "--entrypoint", "id", IMAGE, "-u").stdout.strip() != "0"  # not root
    wrong = engine.run("run", "--rm", IMAGE, "--bogus", check=False)
    assert wrong.returncode == 2 and "--instance" in wrong.stderr and "unrecognized arguments: --bogus" in wrong.stderr

    started = time.monotonic()
    engine.run("run", "-d", "--name", "vehicle", "--network", "host", "--health-interval", "1s",
               "-e", f"BICOPTER_INSTANCE={instance}", IMAGE, "--speedup", "4", "--no-zenoh")
    try:
        pilot = Pilot(instance)
        pilot.wait("HEARTBEAT", timeout=60)
        print(f"\nfirst heartbeat {time.monotonic() - started:.1f} s after docker run", file=sys.stderr)
        assert pilot.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
        assert pilot.command(m.MAV_CMD_NAV_TAKEOFF, *[NAN] * 7) == m.MAV_RESULT_ACCEPTED
        pilot.wait("LOCAL_POSITION_NED", lambda msg: abs(msg.z + 2.5) < 0.1, timeout=30)
        assert pilot.command(m.MAV_CMD_NAV_LAND) == m.MAV_RESULT_ACCEPTED
        pilot.wait("HEARTBEAT", lambda msg: not msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED, timeout=30)
        health = ""
        deadline = time.monotonic() + 30
        while health != "healthy" and time.monotonic() < deadline:  # the image's own HEALTHCHECK, at the instance
            health = engine.run("inspect", "vehicle", "--format", "{{.State.Health.Status}}").stdout.strip()
            time.sleep(0.5)
        assert health == "healthy"
        # docker stop sends SIGTERM and kills after -t seconds: exit code 0 means the vehicle ended by itself.
        engine.run("stop", "-t", "2", "vehicle", timeout=30)
        state = json.loads(engine.run("inspect", "vehicle", "--format", "{{json .State}}").stdout)
        assert state["ExitCode"] == 0 and not state["OOMKilled"]
        logs = engine.run("logs", "vehicle")
        assert "bicopter-sitl: stopped" in logs.stdout
        assert re.search(r"ran [\d.]+ s of sim time in [\d.]+ s of wall time", logs.stderr)
    finally:
        engine.run("rm", "-f", "vehicle", check=False)


def _zenoh_config(path: Path, port: int) -> Path:
    text = (DOCKER / "zenoh-sitl.json5").read_text()
    assert '"tcp/zenoh:7447"' in text
    path.write_text(text.replace('"tcp/zenoh:7447"', f'"tcp/127.0.0.1:{port}"'))
    return path


def host_networked(compose: dict, *, instances: dict[str, int], zenoh_port: int, dask_port: int, zenoh_config: Path,
                   logs: Path, speedup: float) -> dict:
    """``compose`` with every service on the host's network, at this lane's ports, and the image prebuilt.

    Only addresses change: each ``sitl:18570``/``zenoh:7447``/``dask-scheduler:8786`` becomes a loopback port,
    ``0.0.0.0`` listeners listen on loopback, vehicles send to 127.0.0.1 instead of host.docker.internal,
    the logger writes into ``logs`` as this user, and the vehicles run at ``speedup``.
    """
    vehicle_port = {name: 18570 + n for name, n in instances.items()}
    out = {"services": {}, "volumes": compose.get("volumes") or {}}
    for name, service in compose["services"].items():
        service = {k: v for k, v in service.items() if k not in ("build", "ports", "extra_hosts")}
        service["network_mode"] = "host"
        command = [str(a) for a in service.get("command", [])]
        rewritten = []
        for arg in command:
            arg = arg.replace("tcp/zenoh:7447", f"tcp/127.0.0.1:{zenoh_port}")
            arg = arg.replace("tcp/0.0.0.0:7447", f"tcp/127.0.0.1:{zenoh_port}")
            arg = arg.replace("tcp://dask-scheduler:8786", f"tcp://127.0.0.1:{dask_port}")
            for vehicle, port in vehicle_port.items():
                arg = arg.replace(f"udpout:{vehicle}:18570", f"udpout:127.0.0.1:{port}")
            rewritten.append("127.0.0.1" if arg in ("host.docker.internal", "0.0.0.0") else arg)
        if "--port" in rewritten:  # the scheduler
            rewritten[rewritten.index("--port") + 1] = str(dask_port)
        if rewritten[:1] == ["worker"]:
            rewritten += ["--host", "127.0.0.1"]
        if "--speedup" in rewritten:
            rewritten[rewritten.index("--speedup") + 1] = f"{speedup:g}"
        if name in instances:
            service["environment"] = {**(service.get("environment") or {}), "BICOPTER_INSTANCE": str(instances[name])}
        volumes = []
        for volume in service.get("volumes", []):
            source, target = volume.split(":")[:2]
            if source.endswith("zenoh-sitl.json5"):
                volume = f"{zenoh_config}:{target}:ro"
            elif source == "./logs":
                volume = f"{logs}:{target}"
                service["user"] = str(os.getuid())
            volumes.append(volume)
        if volumes:
            service["volumes"] = volumes
        service["command"] = rewritten
        out["services"][name] = service
    return out


def _stack_file(tmp_path: Path, name: str, **kwargs) -> Path:
    compose = yaml.safe_load((DOCKER / name).read_text())
    path = tmp_path / name.replace(".yaml", ".host.yaml")
    path.write_text(yaml.safe_dump(host_networked(compose, **kwargs), sort_keys=False))
    return path


SPEC = """
trajectory = "circle"
duration_s = 4.0
seeds = 2
chunk_vehicles = 2
[axes]
controller = ["lqr", "lqg"]
"""


@pytest.mark.filterwarnings("ignore::distributed.versions.VersionMismatchWarning")  # the image's Python is Debian's
def test_the_compose_stack_flies_logs_sweeps_and_a_killed_vehicle_leaves_a_readable_tlog(engine, lane, tmp_path):
    instance, zenoh_port, dask_port = lane.instance(1), lane.port(), lane.port()
    logs = tmp_path / "logs"
    logs.mkdir()
    stack = _stack_file(tmp_path, "compose.yaml", instances={"sitl": instance}, zenoh_port=zenoh_port,
                        dask_port=dask_port, zenoh_config=_zenoh_config(tmp_path / "zenoh.json5", zenoh_port),
                        logs=logs, speedup=4)
    project = ["-p", f"bicopter{lane.worker}", "-f", str(stack)]
    engine.compose(*project, "--compatibility", "up", "-d", "--no-build")
    try:
        assert f"vehicle {instance + 1} " in _ping(18570 + instance)
        gcs = f"udpout:127.0.0.1:{18570 + instance}"
        fly = subprocess.run([sys.executable, "-m", "gcs_tools", "fly", "circle", "--connect", gcs, "--duration", "6"],
                             capture_output=True, text=True, timeout=240)
        assert fly.returncode == 0, fly.stderr
        engine.compose(*project, "stop", "logger")
        tlog = logs / "flight.tlog"
        score = subprocess.run([sys.executable, "-m", "gcs_tools", "score", str(tlog), "--json"], capture_output=True,
                               text=True, timeout=120)
        assert score.returncode == 0, score.stderr
        result = json.loads(score.stdout)  # no flight record in a logger's log: the whole Offboard span, approach too
        assert result["vehicle"] == instance + 1 and result["samples"] > 100 and 0 < result["rmse_m"]["3d"] < 1, result
        assert (logs / "flight.zenoh.jsonl").stat().st_size > 0  # the Zenoh keys, through the router service

        # A sweep on the compose Dask cluster gives the rows of the embedded scheduler.
        from sitl.cli import sweep_main

        spec = tmp_path / "spec.toml"
        spec.write_text(SPEC)
        address = f"tcp://127.0.0.1:{dask_port}"
        assert sweep_main([str(spec), "--out", str(tmp_path / "cluster"), "--scheduler", address]) == 0
        assert sweep_main([str(spec), "--out", str(tmp_path / "embedded"), "--scheduler", "synchronous"]) == 0
        import pyarrow.parquet as pq

        cluster = pq.read_table(tmp_path / "cluster" / "runs.parquet").to_pylist()
        assert len(cluster) == 4 and cluster == pq.read_table(tmp_path / "embedded" / "runs.parquet").to_pylist()

        # A vehicle killed in flight: the logger's .tlog of it is still whole to the last frame.
        tlog.rename(logs / "first.tlog")
        engine.compose(*project, "up", "-d", "--no-build", "logger")
        flying = subprocess.Popen([sys.executable, "-m", "gcs_tools", "fly", "circle", "--connect", gcs,
                                   "--duration", "30"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            pilot = Pilot(instance)
            pilot.wait("EXTENDED_SYS_STATE", lambda msg: msg.landed_state == m.MAV_LANDED_STATE_IN_AIR, timeout=60)
            engine.compose(*project, "kill", "sitl")
            time.sleep(1.0)
            engine.compose(*project, "stop", "logger")
        finally:
            flying.kill()
            flying.wait()
        contents = read_tlog(tlog)
        assert contents.truncated_at is None and contents.undecodable == 0
        messages = [msg for _, msg in contents.records]
        assert {"HEARTBEAT", "LOCAL_POSITION_NED", "EXTENDED_SYS_STATE"} <= {msg.get_type() for msg in messages}
        assert any(msg.get_type() == "EXTENDED_SYS_STATE" and msg.landed_state == m.MAV_LANDED_STATE_IN_AIR
                   for msg in messages)
    finally:
        engine.compose(*project, "down", "-v", "--remove-orphans", check=False)


def test_the_swarm_stack_runs_three_vehicles_that_meet_on_the_router(engine, lane, tmp_path):
    zenoh_port = lane.port()
    names = ("vehicle-0", "vehicle-1", "vehicle-2")
    instances = {name: lane.instance(2 + k) for k, name in enumerate(names)}
    swarm = yaml.safe_load((DOCKER / "compose.swarm.yaml").read_text())
    assert [swarm["services"][n]["environment"]["BICOPTER_INSTANCE"] for n in names] == ["0", "1", "2"]
    stack = _stack_file(tmp_path, "compose.swarm.yaml", instances=instances, zenoh_port=zenoh_port, dask_port=0,
                        zenoh_config=_zenoh_config(tmp_path / "zenoh.json5", zenoh_port), logs=tmp_path, speedup=1)
    project = ["-p", f"bicopterswarm{lane.worker}", "-f", str(stack)]
    engine.compose(*project, "up", "-d", "--no-build")
    try:
        for n in instances.values():
            assert f"vehicle {n + 1} " in _ping(18570 + n)
        import zenoh

        from sitl.contract.zenoh_keys import ROOT, client_config

        heard: set[str] = set()
        with zenoh.open(client_config(f"tcp/127.0.0.1:{zenoh_port}")) as session:
            subscriber = session.declare_subscriber(f"{ROOT}/**", lambda sample: heard.add(str(sample.key_expr)))
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and not all(any(k.startswith(f"{ROOT}/{n + 1}/") for k in heard)
                                                          for n in instances.values()):
                time.sleep(0.2)
            subscriber.undeclare()
        assert all(any(k.startswith(f"{ROOT}/{n + 1}/") for k in heard) for n in instances.values()), sorted(heard)
    finally:
        engine.compose(*project, "down", "-v", "--remove-orphans", check=False)
