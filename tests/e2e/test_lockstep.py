"""Client-paced lockstep end to end: `bicopter-gcs fly` pacing a real `bicopter-sitl --paced`, and what the
vehicle does when its pacer is killed."""

import signal
import subprocess
import sys
import time

from mavclient import INSTANCE, SYSID
from pymavlink import mavutil

CONNECT = f"udpin:127.0.0.1:{14540 + INSTANCE}"
WATCH_PORT = 24600 + INSTANCE


def test_a_killed_pacer_leaves_the_vehicle_free_running_and_the_offboard_failsafe_acts(start_sitl):
    watch = mavutil.mavlink_connection(f"udpin:127.0.0.1:{WATCH_PORT}", source_system=240)
    start_sitl("--paced", "--pace-grace", "1", "--speedup", "4", "--out", f"udp:127.0.0.1:{WATCH_PORT}")
    flight = subprocess.Popen([sys.executable, "-m", "gcs_tools", "fly", "circle", "--connect", CONNECT,
                               "--duration", "60", "--pacing", "on"], stdout=subprocess.PIPE, text=True)
    try:
        for line in flight.stdout:
            if "offboard: circle" in line:
                break
        time.sleep(0.5)
        flight.send_signal(signal.SIGKILL)
        flight.wait(timeout=10)
        killed_wall = time.monotonic()
        texts, clock = {}, []  # STATUSTEXT -> (wall, vehicle time), and (wall, vehicle time) samples
        deadline = killed_wall + 30
        while time.monotonic() < deadline:
            if "Failsafe: offboard setpoints lost, holding" in texts and len(clock) >= 2 \
                    and clock[-1][0] - texts["Failsafe: offboard setpoints lost, holding"][0] > 2.0:
                break  # and 2 s of free running after it, to see its pace
            msg = watch.recv_match(blocking=True, timeout=0.2)
            if msg is None or msg.get_srcSystem() != SYSID:
                continue
            if msg.get_type() == "SYSTEM_TIME":
                clock.append((time.monotonic(), msg.time_boot_ms / 1000))
            if msg.get_type() == "STATUSTEXT":
                texts[msg.text] = (time.monotonic(), clock[-1][1] if clock else None)
    finally:
        flight.kill()
        watch.close()
    lost = next(t for t in texts if t.startswith("Lockstep: pacer silent"))
    assert lost == "Lockstep: pacer silent for 1 s, free running"
    lost_wall, lost_sim = texts[lost]
    assert 0.9 <= lost_wall - killed_wall <= 5.0  # the grace, on wall time (slack for a loaded machine)
    failsafe_wall, failsafe_sim = texts["Failsafe: offboard setpoints lost, holding"]
    assert failsafe_sim - lost_sim <= 1.5  # the offboard loss, 0.5 s of sim time after the last setpoint
    free = [(w, t) for w, t in clock if w > failsafe_wall]
    (w0, t0), (w1, t1) = free[0], free[-1]
    assert t1 > t0 and 1.5 < (t1 - t0) / (w1 - w0) < 6.0  # free running at about --speedup 4
