"""Client-paced lockstep end to end: `bicopter-gcs fly` pacing a real `bicopter-sitl --paced`, and what the
vehicle does when its pacer is killed."""

import signal
import subprocess
import sys
import time

from lanes import LANE
from mavclient import INSTANCE, SYSID
from pymavlink import mavutil

CONNECT = f"udpin:127.0.0.1:{14540 + INSTANCE}"
WATCH_PORT = LANE.port()


def test_a_killed_pacer_leaves_the_vehicle_free_running_and_the_offboard_failsafe_acts(start_sitl):
    start_sitl("--paced", "--pace-grace", "1", "--speedup", "4", "--out", f"udp:127.0.0.1:{WATCH_PORT}")
    flight = subprocess.Popen([sys.executable, "-m", "gcs_tools", "fly", "circle", "--connect", CONNECT,
                               "--duration", "60", "--pacing", "on"], stdout=subprocess.PIPE, text=True)
    watch = None
    try:
        for line in flight.stdout:
            if "offboard: circle" in line:
                break
        # Listen from now on only (what was sent before would fill the socket's buffer unread).
        watch = mavutil.mavlink_connection(f"udpin:127.0.0.1:{WATCH_PORT}", source_system=240)
        time.sleep(0.3)
        flight.send_signal(signal.SIGKILL)
        flight.wait(timeout=10)
        killed_wall = time.monotonic()
        heard = []  # (wall, message) of the vehicle's, after the kill
        deadline = killed_wall + 30
        while time.monotonic() < deadline:
            msg = watch.recv_match(blocking=True, timeout=0.2)
            if msg is not None and msg.get_srcSystem() == SYSID:
                heard.append((time.monotonic(), msg))
            texts = [m.text for _, m in heard if m.get_type() == "STATUSTEXT"]
            if "Failsafe: offboard setpoints lost, holding" in texts and heard[-1][0] - killed_wall > 4.0:
                break  # and a few seconds of free running after it, to see its pace
    finally:
        flight.kill()
        if watch is not None:
            watch.close()

    def when(text):
        """Wall time of the STATUSTEXT, and the vehicle time of the first timed message after it."""
        i = next(i for i, (_, m) in enumerate(heard) if m.get_type() == "STATUSTEXT" and m.text.startswith(text))
        t = next(m.time_boot_ms / 1000 for _, m in heard[i:] if hasattr(m, "time_boot_ms"))
        return heard[i][0], t

    lost_wall, lost_sim = when("Lockstep: pacer silent for 1 s, free running")
    assert 0.9 <= lost_wall - killed_wall <= 5.0  # the grace, on wall time (slack for a loaded machine)
    failsafe_wall, failsafe_sim = when("Failsafe: offboard setpoints lost, holding")
    assert failsafe_sim - lost_sim <= 0.6  # the offboard loss: 0.5 s of sim time after the last setpoint
    # The pace from the vehicle's own two clocks in SYSTEM_TIME (wall, boot), not from when this process got
    # round to reading them: on a loaded machine a reader that falls behind would measure its own pace.
    free = [(m.time_unix_usec / 1e6, m.time_boot_ms / 1000, w) for w, m in heard
            if w > failsafe_wall + 0.5 and m.get_type() == "SYSTEM_TIME"]
    (u0, t0, w0), (u1, t1, w1) = free[0], free[-1]
    assert t1 > t0 and 2.0 < (t1 - t0) / (u1 - u0) < 6.0, (  # free running at about --speedup 4
        f"{t1 - t0:.1f} s of vehicle time in {u1 - u0:.3f} s of the vehicle's wall clock "
        f"({w1 - w0:.3f} s as received here)")
