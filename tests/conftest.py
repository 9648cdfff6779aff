"""Shared fixtures: configurations built from the packaged defaults, this process's lane of instances and
ports (``tests/lanes.py``), and the suite's tiers.

Tiers (markers, registered in ``pyproject.toml``): ``e2e`` for every test under ``tests/e2e`` (real
processes talking over loopback), ``browser`` for those that drive Chromium or a desktop viewer on Xvfb,
``campaign`` for bounded samples of the long campaigns (fuzzing, the benchmark, the demo). The fast tier,
``pytest -m "not e2e and not browser and not campaign"``, runs in a minute or two.
"""

from pathlib import Path

import pytest
from lanes import LANE

from sitl.model.config import load_config

E2E_DIR = Path(__file__).parent / "e2e"


def pytest_collection_modifyitems(items):
    for item in items:
        if E2E_DIR in Path(item.path).parents:
            item.add_marker(pytest.mark.e2e)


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
