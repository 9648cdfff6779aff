"""`bicopter-soak`: hours of repeated missions, with a logger attached, watching for leaks and drift.

Starts `bicopter-sitl` (a speed-up, an extra ``--out`` link for the logger) and `bicopter-gcs log` on
that link, then flies a waypoint mission again and again through the API link (`bicopter-gcs fly`'s
code, in this process) until the vehicle's clock has run the asked number of sim hours. Every minute of
wall time it samples the vehicle's resident memory and how far its clock is from speed-up x wall time.
At the end it reads the logger's .tlog back and measures the gaps between heartbeats (wall time, and
the vehicle's own 1 Hz sim-time stream), then prints a table and writes ``soak.json``.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gcs_tools.flight.fly import FlightSettings, fly
from gcs_tools.flight.missions import load_wpl
from gcs_tools.logs.tlog import TlogReader

SQUARE = """QGC WPL 110
0\t1\t3\t22\t0\t0\t0\t0\t0\t0\t3.0\t1
1\t0\t3\t16\t0\t0.3\t0\t0\t47.3977870\t8.5455940\t3.0\t1
2\t0\t3\t16\t0\t0.3\t0\t0\t47.3977870\t8.5458600\t3.0\t1
3\t0\t3\t16\t0\t0.3\t0\t0\t47.3977420\t8.5458600\t3.0\t1
4\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1
"""
LOGGER_PORT = 14600
SAMPLE_PERIOD_S = 60.0


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def heartbeat_gaps(tlog: Path, sysid: int) -> dict:
    """Longest gaps between the vehicle's heartbeats in a .tlog, in wall time and on the vehicle's clock
    (a heartbeat takes the time of the latest timed message before it)."""
    wall, sim = [], []
    clock = 0.0
    for stamp, msg in TlogReader(tlog):
        if msg.get_srcSystem() != sysid:
            continue
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None:
            clock = boot_ms / 1000
        elif msg.get_type() == "HEARTBEAT":
            wall.append(stamp / 1e6)
            sim.append(clock)
    wall_gaps, sim_gaps = np.diff(wall), np.diff(sim)
    return {"heartbeats": len(wall), "max_wall_gap_s": float(wall_gaps.max(initial=0.0)),
            "max_sim_gap_s": float(sim_gaps.max(initial=0.0))}


def run_soak(out: Path, sim_hours: float, speedup: float, instance: int, say: Callable[[str], None]) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    sysid = instance + 1
    logger_port = LOGGER_PORT + instance
    vehicle = subprocess.Popen([sys.executable, "-m", "sitl", "--speedup", f"{speedup:g}", "--instance", str(instance),
                                "--no-zenoh", "--out", f"udp:127.0.0.1:{logger_port}", "--log-level", "warning"],
                               stdout=subprocess.DEVNULL, stderr=open(out / "sitl.log", "w"))  # noqa: SIM115
    logger = subprocess.Popen([sys.executable, "-m", "gcs_tools", "log", "--connect",
                               f"udpin:127.0.0.1:{logger_port}", "--out", str(out / "soak.tlog")],
                              stdout=open(out / "logger.log", "w"), stderr=subprocess.STDOUT)  # noqa: SIM115
    plan = load_wpl(SQUARE, "square")
    settings = FlightSettings(connect=f"udpin:127.0.0.1:{14540 + instance}", rate_hz=10.0, wait_s=60.0)
    samples, flights = [], 0
    started = time.monotonic()
    next_sample = started
    clock_start = None
    try:
        while True:
            result = fly(plan, settings, say=lambda _text: None)
            flights += 1
            now = time.monotonic()
            sim_s = result.end_time_s
            if clock_start is None:
                clock_start = (now, sim_s)
            if now >= next_sample or sim_s >= sim_hours * 3600:
                next_sample = now + SAMPLE_PERIOD_S
                expected = clock_start[1] + speedup * (now - clock_start[0])
                samples.append({"wall_s": now - started, "sim_s": sim_s, "flights": flights,
                                "rss_mb": _rss_mb(vehicle.pid), "clock_behind_s": expected - sim_s})
                say(f"{sim_s / 3600:5.2f} sim h, {flights} missions, vehicle RSS {samples[-1]['rss_mb']:.1f} MB, "
                    f"clock {samples[-1]['clock_behind_s']:+.2f} s from {speedup:g}x wall")
            if sim_s >= sim_hours * 3600:
                break
    finally:
        vehicle.send_signal(signal.SIGINT)
        vehicle.wait(timeout=30)
        logger.send_signal(signal.SIGINT)
        logger.wait(timeout=60)
    gaps = heartbeat_gaps(out / "soak.tlog", sysid)
    first = samples[0]
    report = {"sim_hours": samples[-1]["sim_s"] / 3600, "wall_hours": (time.monotonic() - started) / 3600,
              "speedup": speedup, "missions": flights,
              "rss_first_mb": first["rss_mb"], "rss_last_mb": samples[-1]["rss_mb"],
              "rss_growth_mb": samples[-1]["rss_mb"] - first["rss_mb"],
              "clock_behind_max_s": max(s["clock_behind_s"] for s in samples),
              "clock_behind_last_s": samples[-1]["clock_behind_s"], **gaps, "samples": samples,
              "logger": (out / "logger.log").read_text().strip().splitlines()[-3:]}
    (out / "soak.json").write_text(json.dumps(report, indent=2))
    return report
