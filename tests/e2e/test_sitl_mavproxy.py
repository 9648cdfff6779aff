"""The vehicle against an unchanged MAVProxy 1.8.75, headless, its stdin held open as a pipe."""

import contextlib
import queue
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from mavclient import INSTANCE, SYSID

GCS_PORT = 18570 + INSTANCE
WPL = """QGC WPL 110
0\t1\t3\t22\t0\t0\t0\t0\t0\t0\t1.5\t1
1\t0\t3\t16\t0\t0.3\t0\t0\t47.3977600\t8.5456200\t1.5\t1
2\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1
"""


class MavProxy:
    def __init__(self, tmp_path):
        beside = Path(sys.executable).with_name("mavproxy.py")
        exe = str(beside) if beside.exists() else shutil.which("mavproxy.py")
        assert exe, "MAVProxy is a test dependency (pip install --no-deps MAVProxy==1.8.75)"
        self.proc = subprocess.Popen(
            [sys.executable, "-u", exe, f"--master=udpout:127.0.0.1:{GCS_PORT}", "--no-state",
             f"--target-system={SYSID}", "--target-component=1"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout: float = 20.0) -> re.Match:
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            self.seen.append(line)
            match = regex.search(line)
            if match:
                return match
        raise AssertionError(f"MAVProxy never printed /{pattern}/; last lines:\n" + "\n".join(self.seen[-30:]))

    def eventually(self, command: str, pattern: str, timeout: float = 15.0) -> re.Match:
        """Send ``command`` every second until MAVProxy prints ``pattern``."""
        deadline = time.monotonic() + timeout
        while True:
            self.send(command)
            try:
                return self.expect(pattern, timeout=1.0)
            except AssertionError:
                if time.monotonic() > deadline:
                    raise

    def close(self):
        with contextlib.suppress(OSError):
            self.proc.stdin.close()
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()


@pytest.fixture
def mavproxy(sitl_process, tmp_path):
    proxy = MavProxy(tmp_path)
    yield proxy
    proxy.close()


def test_params_arm_modes_and_waypoints(mavproxy, tmp_path):
    mavproxy.expect(r"Received \d+ parameters", timeout=40)
    mavproxy.send("param show MIS_TAKEOFF_ALT")
    mavproxy.expect(r"MIS_TAKEOFF_ALT\s+2\.5")
    mavproxy.send("param set MPC_XY_CRUISE 1.25")
    mavproxy.eventually("param show MPC_XY_CRUISE", r"MPC_XY_CRUISE\s+1\.25")
    mavproxy.send("param show MAV_SYS_ID")
    mavproxy.expect(rf"MAV_SYS_ID\s+{SYSID}\b")
    mavproxy.send("long DO_SET_MODE 1 3 0")
    mavproxy.expect(r"DO_SET_MODE: ACCEPTED")
    mavproxy.send("long DO_SET_MODE 1 4 3")
    mavproxy.expect(r"DO_SET_MODE: ACCEPTED")
    mavproxy.send("arm throttle")
    mavproxy.expect(r"COMPONENT_ARM_DISARM: ACCEPTED")
    mavproxy.expect(r"ARMED")
    mavproxy.send("disarm")
    mavproxy.expect(r"DISARMED")
    (tmp_path / "square.txt").write_text(WPL)
    mavproxy.send("wp load square.txt")
    mavproxy.expect(r"Sent all 3 waypoints")
    mavproxy.expect(r"MISSION_ACK.*ACCEPTED")
    mavproxy.send("wp list")
    mavproxy.expect(r"Requesting 3 waypoints")
    mavproxy.expect(r"^22 3 0\.0+ 0\.0+ 1\.50* p1=0\.0 p2=0\.0 .*cur=1 auto=1")  # cmd frame lat lon alt ...
    mavproxy.expect(r"^16 3 47\.39776000* 8\.54562000* 1\.50* p1=0\.0 p2=0\.3")
    mavproxy.expect(r"^21 3 0\.0+ 0\.0+ 0\.0+ ")
