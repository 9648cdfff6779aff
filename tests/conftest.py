"""Shared fixtures: configurations built from the packaged defaults, this process's lane of instances and
ports (``tests/lanes.py``), and the suite's tiers.

Tiers (markers, registered in ``pyproject.toml``): ``e2e`` for every test under ``tests/e2e`` (real
processes talking over loopback), ``browser`` for those that drive Chromium or a desktop viewer on Xvfb,
``campaign`` for bounded samples of the long campaigns (fuzzing, the benchmark, the demo). The fast tier,
``pytest -m "not e2e and not browser and not campaign"``, runs in a minute or two.
"""

import os
import tempfile
from pathlib import Path

import pytest
from lanes import LANE

from sitl.model.config import load_config

E2E_DIR = Path(__file__).parent / "e2e"

# Every vehicle the suite starts (in-process, or as a process: they inherit this) writes its flight logs and
# keeps its state under a directory of the run's own, never in the user's ~/.local/state.
os.environ.setdefault("BICOPTER_TEST_STATE", tempfile.mkdtemp(prefix="bicopter-test-state-"))
os.environ["XDG_STATE_HOME"] = os.environ["BICOPTER_TEST_STATE"]


WARM_KERNELS = """
from sitl.model.config import load_config
from sitl.reference.trajectories import Circle
from sitl.sim import offline as sim
from sitl.sim.vehicle import Vehicle
config = load_config()
Vehicle(config).warm_up()
sim.run(config, Circle(), 0.05)
sim.run_batch(config, Circle(), 0.05, 2, record_every=0)
sim.run_batch(config, Circle(), 0.05, 2)
"""


def pytest_configure(config):
    """Before pytest-xdist starts its workers: compile every kernel once, in a process of its own, so that all
    the suite's processes load one compilation from numba's cache.

    Why: a kernel compiled in a process that loaded its callees from the cache cannot inline them (numba
    links their object code), one compiled with them fresh does; with fast-math's contraction and
    reassociation the two differ in the last bits. With a cold cache, test processes and the Dask workers
    they start compiled in whatever order they met the kernels, and rows meant to be identical between a
    synchronous and a distributed sweep differed by an ulp. A complete cache first makes every process run
    the same code, as a user's machine does once the kernels are compiled."""
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    import subprocess
    import sys

    subprocess.run([sys.executable, "-c", WARM_KERNELS], check=True, timeout=900)


def pytest_collection_modifyitems(items):
    for item in items:
        if E2E_DIR in Path(item.path).parents:
            item.add_marker(pytest.mark.e2e)
    # The Docker tests last, in a run in one process: .ci/run builds their image in the background meanwhile
    # (tests/e2e/docker_engine.py). pytest-xdist's loadgroup hands the largest groups out first whatever the
    # order, so there their worker may wait for the image.
    items.sort(key=lambda item: Path(item.path).name == "test_docker_stack.py")


@pytest.fixture(scope="session")
def lane():
    """This test process's vehicle instances and loopback ports (one per pytest-xdist worker)."""
    return LANE


@pytest.fixture
def default_config():
    return load_config()


@pytest.fixture
def payload_config():
    return load_config(overrides={"payload": {"attached": True}})


@pytest.fixture(scope="session", autouse=True)
def rerun_analytics_off(tmp_path_factory):
    """Rerun's usage analytics off for every test and every process a test starts (no network here): Rerun's
    configuration and data directories in a temporary place of their own, with `rerun analytics disable` run
    there, so that the user's own configuration is neither read nor changed."""
    import os
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    home = tmp_path_factory.mktemp("rerun-home")
    os.environ["XDG_CONFIG_HOME"] = str(home / "config")
    os.environ["XDG_DATA_HOME"] = str(home / "data")
    cli = Path(sys.executable).with_name("rerun")
    cli = str(cli) if cli.exists() else shutil.which("rerun")
    if cli is not None:
        subprocess.run([cli, "analytics", "disable"], check=True, capture_output=True, timeout=120)
        assert '"analytics_enabled": false' in (home / "config" / "rerun" / "analytics.json").read_text().replace(
            '":false', '": false')
