"""The documentation's programs and commands, run as a reader runs them: the guides' examples against a real
vehicle process, and getting-started's shell blocks in order, from a fresh directory.

Only the ports change: a reader's vehicle is instance 0, the test's is this worker's lane (tests/lanes.py),
so the blocks' 14580/18570/7447 become the lane's ports and the vehicle's instance comes from
$BICOPTER_INSTANCE.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "docs" / "examples"


def _env(instance: int) -> dict[str, str]:
    path = f"{Path(sys.executable).parent}:{os.environ['PATH']}"  # the suite's environment is the install
    return {**os.environ, "BICOPTER_INSTANCE": str(instance), "PATH": path}


def test_the_pymavlink_guide_program_arms_takes_off_and_lands(start_sitl, lane):
    from mavclient import INSTANCE

    start_sitl()
    url = f"udpout:127.0.0.1:{14580 + INSTANCE}"
    done = subprocess.run([sys.executable, str(EXAMPLES / "pymavlink_takeoff_land.py"), url],
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert re.search(r"vehicle \d+, custom mode 0x", done.stdout) and "landed and disarmed" in done.stdout


def test_the_zenoh_guide_subscriber_prints_the_truth_and_the_status(client):
    """Started once the vehicle answers, as the guide's reader starts it after the vehicle's first lines."""
    from mavclient import INSTANCE

    endpoint = f"tcp/127.0.0.1:{7447 + INSTANCE}"
    done = subprocess.run([sys.executable, str(EXAMPLES / "zenoh_subscriber.py"), endpoint, "6"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert re.search(rf"bicopter/{INSTANCE + 1}/truth: t +[\d.]+ s +north [+-]\d", done.stdout), done.stdout
    assert f"bicopter/{INSTANCE + 1}/status: HOLD, armed False" in done.stdout


def test_the_mavsdk_guide_program_flies(start_sitl):
    pytest.importorskip("mavsdk")
    from mavclient import INSTANCE

    start_sitl("--speedup", "1")
    url = f"udpin://0.0.0.0:{14540 + INSTANCE}"
    done = subprocess.run([sys.executable, str(EXAMPLES / "mavsdk_takeoff_land.py"), url],
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert "landing" in done.stdout


def _shell_blocks(page: Path) -> list[str]:
    return re.findall(r"```bash\n(.*?)```", page.read_text(), flags=re.S)


def test_getting_started_commands_fly_a_vehicle_from_a_fresh_directory(tmp_path, lane, compiled_kernels):
    """Every block after the install: start the vehicle, ping it, fly the pymavlink program, fly and score a
    circle, stop the vehicle. The install is the environment this suite runs in, and the demo of the first
    block is flown by test_demo.py."""
    blocks = _shell_blocks(REPO / "docs" / "getting-started.md")
    install, rest = blocks[0], blocks[1:]
    assert "pip install -e . && bicopter-demo" in install
    instance = lane.instance(1)
    script = "set -e\n" + "\n".join(rest)
    for port in (14580, 18570):
        script = script.replace(f":{port}", f":{port + instance}")
    shutil.copytree(EXAMPLES, tmp_path / "docs" / "examples")
    done = subprocess.run(["bash", "-c", script], cwd=tmp_path, env=_env(instance), capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    out = done.stdout
    assert f"vehicle {instance + 1} on udpout:127.0.0.1:{18570 + instance}: HOLD, disarmed" in out
    assert "landed and disarmed" in out
    assert re.search(r"RMSE", out) and (tmp_path / "circle.tlog").stat().st_size > 0
    assert "bicopter-sitl: stopped" in out
