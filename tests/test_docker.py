import tomllib
from pathlib import Path

import yaml

from gcs_tools.apps.cli import gcs_parser
from gcs_tools.client.link import Endpoint, parse_url
from sitl.cli import sitl_parser
from sitl.link.zenoh_telemetry import load_config_file

DOCKER = Path(__file__).resolve().parent.parent / "docker"


def test_compose_file_parses_and_runs_what_the_package_has():
    compose = yaml.safe_load((DOCKER / "compose.yaml").read_text())
    assert set(compose["services"]) >= {"sitl", "zenoh"}
    assert compose["services"]["zenoh"]["image"].startswith("eclipse/zenoh")
    sitl = compose["services"]["sitl"]
    assert sitl["build"]["dockerfile"] == "docker/Dockerfile"
    args = sitl_parser().parse_args(sitl["command"])  # exits on anything bicopter-sitl would refuse
    assert args.zenoh_config is not None
    mounted = sitl["volumes"][0].split(":")[0]
    assert (DOCKER / mounted).is_file()
    load_config_file(DOCKER / mounted)


def test_compose_logger_runs_bicopter_gcs_log_against_the_sitl_service():
    logger = yaml.safe_load((DOCKER / "compose.yaml").read_text())["services"]["logger"]
    assert logger["entrypoint"] == ["bicopter-gcs"] and set(logger["depends_on"]) == {"sitl", "zenoh"}
    args = gcs_parser().parse_args(logger["command"])
    assert args.command == "log" and parse_url(args.connect) == Endpoint(False, "sitl", 18570)
    assert args.zenoh == "tcp/zenoh:7447" and str(args.out).startswith(logger["volumes"][0].split(":")[1])


def test_dockerfile_runs_the_packaged_entry_point():
    text = (DOCKER / "Dockerfile").read_text()
    scripts = tomllib.loads((DOCKER.parent / "pyproject.toml").read_text())["project"]["scripts"]
    assert 'ENTRYPOINT ["bicopter-sitl"]' in text and "bicopter-sitl" in scripts
    for port in ("14580/udp", "18570/udp", "7447/tcp"):
        assert port in text
    for copied in ("pyproject.toml", "sitl", "gcs_tools"):
        assert (DOCKER.parent / copied).exists()


def test_compose_dask_scheduler_and_workers_run_the_project_image_for_bicopter_sweep():
    import shutil

    services = yaml.safe_load((DOCKER / "compose.yaml").read_text())["services"]
    scheduler, worker = services["dask-scheduler"], services["dask-worker"]
    for service in (scheduler, worker):
        assert service["build"]["dockerfile"] == "docker/Dockerfile" and service["entrypoint"] == ["dask"]
    assert scheduler["command"][0] == "scheduler" and "8786:8786/tcp" in scheduler["ports"]
    port = scheduler["command"][scheduler["command"].index("--port") + 1]
    assert worker["command"][:2] == ["worker", f"tcp://dask-scheduler:{port}"]
    assert worker["command"][worker["command"].index("--nthreads") + 1] == "1"  # one thread per worker
    assert worker["depends_on"] == ["dask-scheduler"] and worker["deploy"]["replicas"] >= 2
    # The image installs the project with its sweep extra, which gives the `dask` command.
    extras = tomllib.loads((DOCKER.parent / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    assert any(d.startswith("dask[distributed]") for d in extras["sweep"])
    assert ".[sweep]" in (DOCKER / "Dockerfile").read_text()
    assert shutil.which("dask") is not None
