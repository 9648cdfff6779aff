"""The Docker files, read without a daemon: what they run exists in the package and parses as the
commands would parse it. tests/e2e/test_docker_stack.py builds and flies them."""

import tomllib
from pathlib import Path

import pytest
import yaml

import sitl
from gcs_tools.apps.cli import gcs_parser
from gcs_tools.client.link import Endpoint, parse_url
from sitl.cli import sitl_parser
from sitl.link.zenoh_telemetry import load_config_file

DOCKER = Path(__file__).resolve().parent.parent / "docker"
COMPOSE = yaml.safe_load((DOCKER / "compose.yaml").read_text())["services"]
SWARM = yaml.safe_load((DOCKER / "compose.swarm.yaml").read_text())["services"]


@pytest.mark.parametrize("services", [COMPOSE, SWARM], ids=["compose", "swarm"])
def test_every_service_runs_the_project_image_and_none_a_registry_image(services):
    for name, service in services.items():
        assert service["image"] == "bicopter-sitl:latest", name
        assert service["build"]["dockerfile"] == "docker/Dockerfile", name
        assert service["build"]["args"]["BASE"] == "${BICOPTER_BASE:-python:3.11-slim}"


def test_the_router_service_is_bicopter_gcs_router_listening_where_the_vehicle_connects():
    zenoh = COMPOSE["zenoh"]
    args = gcs_parser().parse_args(zenoh["command"])
    assert zenoh["entrypoint"] == ["bicopter-gcs"] and args.command == "router" and args.listen == ["tcp/0.0.0.0:7447"]
    assert "7447:7447/tcp" in zenoh["ports"]
    sitl_service = COMPOSE["sitl"]
    mounted = sitl_service["volumes"][0].split(":")[0]
    assert '"tcp/zenoh:7447"' in (DOCKER / mounted).read_text()
    load_config_file(DOCKER / mounted)


@pytest.mark.parametrize("name, services", [("sitl", COMPOSE), ("vehicle-1", SWARM)])
def test_a_vehicle_sends_to_the_host_so_qgroundcontrol_and_mavsdk_connect_with_their_defaults(name, services):
    vehicle = services[name]
    args = sitl_parser().parse_args(vehicle["command"])  # exits on anything bicopter-sitl would refuse
    assert args.remote == "host.docker.internal" and "host.docker.internal:host-gateway" in vehicle["extra_hosts"]
    instance = int((vehicle.get("environment") or {}).get("BICOPTER_INSTANCE", 0))
    assert {f"{14580 + instance}:{14580 + instance}/udp", f"{18570 + instance}:{18570 + instance}/udp"} <= set(
        vehicle["ports"])


def test_the_swarm_gives_each_vehicle_its_own_instance():
    instances = [int(s["environment"]["BICOPTER_INSTANCE"]) for n, s in SWARM.items() if n.startswith("vehicle")]
    assert len(instances) >= 3 and len(set(instances)) == len(instances)


def test_the_logger_runs_bicopter_gcs_log_against_the_sitl_service():
    logger = COMPOSE["logger"]
    assert logger["entrypoint"] == ["bicopter-gcs"] and set(logger["depends_on"]) == {"sitl", "zenoh"}
    args = gcs_parser().parse_args(logger["command"])
    assert args.command == "log" and parse_url(args.connect) == Endpoint(False, "sitl", 18570)
    assert args.zenoh == "tcp/zenoh:7447" and str(args.out).startswith(logger["volumes"][0].split(":")[1])


def test_the_dockerfile_builds_on_any_base_as_a_user_and_labels_the_version():
    text = (DOCKER / "Dockerfile").read_text()
    assert text.startswith("#") and "ARG BASE=python:3.11-slim" in text and f"ARG VERSION={sitl.__version__}" in text
    assert "USER bicopter" in text and "python -m sitl.tools.warm_up" in text and "HEALTHCHECK" in text
    scripts = tomllib.loads((DOCKER.parent / "pyproject.toml").read_text())["project"]["scripts"]
    assert 'ENTRYPOINT ["bicopter-sitl"]' in text and "bicopter-sitl" in scripts
    ignored = (DOCKER.parent / ".dockerignore").read_text().split()
    for copied in ("pyproject.toml", "README.md", "sitl", "gcs_tools"):
        assert (DOCKER.parent / copied).exists() and f"!{copied}" in ignored


def test_the_dask_scheduler_and_workers_run_the_project_image_for_bicopter_sweep():
    import shutil

    scheduler, worker = COMPOSE["dask-scheduler"], COMPOSE["dask-worker"]
    for service in (scheduler, worker):
        assert service["entrypoint"] == ["dask"]
    assert scheduler["command"][0] == "scheduler" and "8786:8786/tcp" in scheduler["ports"]
    port = scheduler["command"][scheduler["command"].index("--port") + 1]
    assert worker["command"][:2] == ["worker", f"tcp://dask-scheduler:{port}"]
    assert worker["command"][worker["command"].index("--nthreads") + 1] == "1"  # one thread per worker
    assert worker["depends_on"] == ["dask-scheduler"] and worker["deploy"]["replicas"] >= 2
    extras = tomllib.loads((DOCKER.parent / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    assert any(d.startswith("dask[distributed]") for d in extras["sweep"])
    assert ".[sweep]" in (DOCKER / "Dockerfile").read_text()
    assert shutil.which("dask") is not None
