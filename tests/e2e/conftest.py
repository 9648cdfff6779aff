"""Start a real `bicopter-sitl` process for end-to-end tests, on loopback ports of its own."""

import subprocess
import sys

import pytest
from mavclient import INSTANCE, Client


@pytest.fixture(scope="session")
def compiled_kernels():
    """Compile the loop once in this process, so that vehicle processes load it from numba's cache."""
    from sitl.model.config import load_config
    from sitl.sim.vehicle import Vehicle

    Vehicle(load_config()).warm_up()


@pytest.fixture
def start_sitl(compiled_kernels, tmp_path):
    """Start a vehicle process with extra command-line arguments; every one started is stopped after.
    Its signing timestamp (if it signs) is kept in the test's own directory, not in the user's home."""
    started = []

    def start(*extra_args):
        proc = subprocess.Popen(
            [sys.executable, "-m", "sitl", "--instance", str(INSTANCE), "--speedup", "8", "--seed", "3",
             "--log-level", "warning", "--signing-timestamp-file", str(tmp_path / "signing-timestamp"),
             *extra_args],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        started.append(proc)
        return proc

    yield start
    for proc in started:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


@pytest.fixture
def sitl_process(start_sitl):
    return start_sitl()


@pytest.fixture
def client(sitl_process):
    c = Client()
    c.wait("HEARTBEAT", lambda m: m.get_srcSystem() == INSTANCE + 1, timeout=30.0)
    yield c
    c.conn.close()
