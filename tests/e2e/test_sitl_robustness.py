"""One message never stops the vehicle, and a vehicle that cannot go on ends instead of lingering.

The vehicle under test is a real process (`faulty_sitl.py` plants a fault in an otherwise unchanged
`bicopter-sitl`). The times measured are wall time on this machine, loaded by the rest of the suite.
"""

import math
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from mavclient import INSTANCE, SYSID, Client
from pymavlink import mavutil

m = mavutil.mavlink
FAULTY = Path(__file__).with_name("faulty_sitl.py")
SITL_ARGS = ["--instance", str(INSTANCE), "--speedup", "4", "--seed", "3", "--no-zenoh", "--log-level", "warning"]


def test_mavsdks_exact_disarm_is_accepted(client):
    """MAVSDK's disarm: COMMAND_LONG ARM_DISARM, param1 0 and every other parameter NaN."""
    client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
    client.wait("HEARTBEAT", lambda h: h.get_srcSystem() == SYSID and h.base_mode & 128)
    client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0, *[math.nan] * 6)
    assert client.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
    client.wait("HEARTBEAT", lambda h: h.get_srcSystem() == SYSID and not h.base_mode & 128)
    # Unset fields elsewhere too: a mode change with NaN in its unused parameters.
    client.command(m.MAV_CMD_DO_SET_MODE, 1, 4, 3, *[math.nan] * 4)
    assert client.ack(m.MAV_CMD_DO_SET_MODE).result == m.MAV_RESULT_ACCEPTED


class Faulty:
    """A vehicle process with a planted fault; its stderr is read by a thread, line by line, as it comes."""

    def __init__(self, fault: str) -> None:
        self.proc = subprocess.Popen([sys.executable, str(FAULTY), fault, *SITL_ARGS], stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for line in self.proc.stderr:
            self.lines.append(line)

    def planted_at(self, timeout_s: float = 60.0) -> float:
        """The machine's monotonic time at which the fault fired."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in list(self.lines):
                if line.startswith("PLANTED "):
                    return float(line.split()[1])
            if self.proc.poll() is not None and not self.reader.is_alive():
                break
            time.sleep(0.01)
        raise AssertionError(f"the planted fault never fired (exit {self.proc.poll()}): {''.join(self.lines)}")

    def wait(self, timeout_s: float = 10.0) -> tuple[int, float, str]:
        """Exit code, the monotonic time the exit was seen, and all of stderr."""
        code = self.proc.wait(timeout=timeout_s)
        ended = time.monotonic()
        self.reader.join(timeout=5)
        return code, ended, "".join(self.lines)


@pytest.fixture
def faulty(compiled_kernels):
    started: list[Faulty] = []

    def start(fault: str) -> Faulty:
        started.append(Faulty(fault))
        return started[-1]

    yield start
    for vehicle in started:
        if vehicle.proc.poll() is None:
            vehicle.proc.kill()
        vehicle.proc.wait()


def test_a_faulty_handler_is_counted_answered_and_the_vehicle_flies_on(faulty):
    vehicle = faulty("handler")
    client = Client()
    client.wait("HEARTBEAT", lambda h: h.get_srcSystem() == SYSID, timeout=30.0)
    client.conn.mav.set_position_target_local_ned_send(0, SYSID, 1, m.MAV_FRAME_LOCAL_NED, 0x0DF8, 0, 0, -2,
                                                       0, 0, 0, 0, 0, 0, 0, 0)
    vehicle.planted_at()
    text = client.wait("STATUSTEXT", lambda s: "Internal error" in s.text, timeout=5.0)
    assert "SET_POSITION_TARGET_LOCAL_NED" in text.text and text.severity == m.MAV_SEVERITY_ERROR
    # A command whose handler raises is answered FAILED, not left to time out.
    client.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_ATTITUDE, 100_000)
    assert client.ack(m.MAV_CMD_SET_MESSAGE_INTERVAL).result == m.MAV_RESULT_FAILED
    # The next command is handled as usual, and heartbeats keep coming for seconds.
    client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert client.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED
    beats = []
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        beat = client.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
        if beat is not None and beat.get_srcSystem() == SYSID:
            beats.append(time.monotonic())
    assert len(beats) >= 3 and max(b - a for a, b in zip(beats, beats[1:], strict=False)) < 1.5
    assert vehicle.proc.poll() is None
    vehicle.proc.send_signal(signal.SIGTERM)
    code, _, err = vehicle.wait()
    assert code == 0
    # Logged once per message type with its traceback, however often it happened.
    assert err.count("fault while handling SET_POSITION_TARGET_LOCAL_NED") == 1
    assert err.count("fault while handling COMMAND_LONG") == 1 and "planted fault in a message handler" in err


def test_a_dead_loop_ends_the_process_within_a_second(faulty):
    vehicle = faulty("loop-dies")
    fired = vehicle.planted_at()
    code, ended, err = vehicle.wait()
    assert code == 70, err
    assert "RuntimeError: planted fault in the loop" in err and "Traceback" in err
    assert ended - fired < 1.0, f"{ended - fired:.2f} s from the fault to the exit"


@pytest.mark.parametrize("fault", ["loop-stuck", "loop-busy"])
def test_sigterm_ends_a_vehicle_whose_loop_is_stuck(faulty, fault):
    vehicle = faulty(fault)
    vehicle.planted_at()
    time.sleep(0.3)
    sent = time.monotonic()
    vehicle.proc.send_signal(signal.SIGTERM)
    code, ended, err = vehicle.wait()
    took = ended - sent
    assert code not in (0, None), err
    assert took < 3.0, f"{took:.2f} s"
    assert "faulty_advance" in err  # the watchdog printed where the loop was stuck


def test_a_second_signal_forces_the_exit_at_once(faulty):
    vehicle = faulty("loop-stuck")
    vehicle.planted_at()
    vehicle.proc.send_signal(signal.SIGTERM)
    time.sleep(0.1)
    sent = time.monotonic()
    vehicle.proc.send_signal(signal.SIGINT)
    code, ended, err = vehicle.wait()
    took = ended - sent
    assert code == 128 + signal.SIGINT, err
    assert took < 0.8, f"{took:.2f} s"
