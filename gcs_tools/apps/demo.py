"""`bicopter-demo`: the whole system in one command, through its public commands only.

Starts the vehicle (`bicopter-sitl`, as ``python -m sitl``: in client-paced lockstep by default, so that
each flight runs as fast as the two processes allow and is the same on every run and at any machine load;
free running at a speed-up if asked), flies the paper's circle and
figure-8 with the paper's payload under LQR and then LQG (`bicopter-gcs fly`, each flight logged to a
.tlog), plots each flight (`bicopter-gcs plot`), compares them beside the paper's values
(`bicopter-gcs compare`), stops the vehicle and writes ``demo.json``; with the view extra installed, it
also writes each flight's Rerun recording beside its .tlog (`bicopter-gcs view LOG --save LOG.rrd`). Every
step is a separate process, as a user would run it; a failing step stops the demo with its command and its
last words.
"""

from __future__ import annotations

import importlib.util
import json
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from sitl.reference.paper_values import PAPER_PAYLOAD_KG

FLIGHTS = (("circle", "lqr"), ("circle", "lqg"), ("figure8", "lqr"), ("figure8", "lqg"))
DURATIONS_S = {"circle": 10.0, "figure8": 16.0}
QUICK_DURATIONS_S = {"circle": 4.0, "figure8": 8.0}
API_PORT = 14540
VEHICLE_WAIT_S = 300.0
"""How long a flight waits for the demo's own vehicle: its first run on a machine compiles the loop (about 20 s
idle, and more than `bicopter-gcs fly`'s default 30 s on a loaded machine)."""


class DemoError(Exception):
    """A step of the demo failed."""


def _run(command: list[str], say: Callable[[str], None], prefix: str) -> str:
    """Run one public command, echo its output with a prefix, return its stdout; raise on failure."""
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = []
    try:
        for line in proc.stdout:
            lines.append(line)
            say(f"{prefix}{line.rstrip()}")
    except BaseException:  # interrupted: the step goes with the demo
        proc.kill()
        proc.wait()
        raise
    stderr = proc.stderr.read()
    if proc.wait() != 0:
        shown = " ".join(command[2:]) if command[:2] == [sys.executable, "-m"] else " ".join(command)
        raise DemoError(f"'{shown}' failed (exit {proc.returncode}): {stderr.strip() or 'no message'}")
    return "".join(lines)


def _gcs(*args: str) -> list[str]:
    return [sys.executable, "-m", "gcs_tools", *args]


def run_demo(out: Path, quick: bool = False, speedup: float | None = None, instance: int = 0,
             say: Callable[[str], None] = print) -> int:
    """Run the demo into ``out``; returns 0 (raises :class:`DemoError` on any failure).

    ``speedup`` None paces the vehicle by its flights (``bicopter-sitl --paced``); a number runs it free at
    that many times real time instead (its flights then depend on how the machine keeps up).
    """
    out.mkdir(parents=True, exist_ok=True)
    payload_kg = PAPER_PAYLOAD_KG
    durations = QUICK_DURATIONS_S if quick else DURATIONS_S
    started = time.monotonic()
    vehicle_log = open(out / "sitl.log", "w")  # noqa: SIM115 - closed below
    pace = ["--paced"] if speedup is None else ["--speedup", f"{speedup:g}"]
    vehicle = subprocess.Popen([sys.executable, "-m", "sitl", *pace, "--instance", str(instance),
                                "--log-level", "warning", "--log-dir", str(out / "vehicle_logs")],
                               stdout=vehicle_log, stderr=subprocess.STDOUT, text=True)
    described = "paced by its flights" if speedup is None else f"{speedup:g}x real time"
    say(f"started bicopter-sitl (pid {vehicle.pid}, instance {instance}, {described}); "
        f"its output goes to {out / 'sitl.log'}, its ULog flight logs to {out / 'vehicle_logs'}")
    connect = f"udpin:127.0.0.1:{API_PORT + instance}"
    view = importlib.util.find_spec("rerun") is not None
    logs = []
    try:
        for trajectory, controller in FLIGHTS:
            name = f"{trajectory}_{controller}"
            log = out / f"{name}.tlog"
            say(f"flying {trajectory} with {controller.upper()} and the {payload_kg:g} kg payload")
            _run(_gcs("fly", trajectory, "--connect", connect, "--controller", controller, "--payload",
                      f"{payload_kg:g}", "--duration", f"{durations[trajectory]:g}", "--log", str(log),
                      "--wait", f"{VEHICLE_WAIT_S:g}",
                      "--pacing", "on" if speedup is None else "off"),
                 say, f"  {name}: ")
            if vehicle.poll() is not None:
                raise DemoError(f"bicopter-sitl exited (code {vehicle.returncode}); see {out / 'sitl.log'}")
            logs.append(log)
            _run(_gcs("plot", str(log), "--out", str(out / "plots" / name)), lambda _line: None, "")
            if view:
                _run(_gcs("view", str(log), "--save", str(log.with_suffix(".rrd"))), lambda _line: None, "")
        say("comparison (bicopter-gcs compare):")
        table = _run(_gcs("compare", *map(str, logs), "--out", str(out)), say, "")
    finally:
        vehicle.send_signal(signal.SIGINT)
        try:
            vehicle.wait(timeout=15)
        except subprocess.TimeoutExpired:
            vehicle.kill()
            vehicle.wait()
        vehicle_log.close()
    comparison = json.loads((out / "comparison.json").read_text())
    summary = {"quick": quick, "paced": speedup is None, "speedup": speedup, "payload_kg": payload_kg,
               "wall_s": time.monotonic() - started,
               "flights": {Path(f["log"]).stem: {"rmse_m": f["rmse_m"], "paper_rmse_m": f["paper_rmse_m"],
                                                  "max_deviation_m": f["max_deviation_m"]}
                           for f in comparison["flights"]},
               "table": table}
    summary["recordings"] = [str(log.with_suffix(".rrd")) for log in logs] if view else []
    (out / "demo.json").write_text(json.dumps(summary, indent=2))
    say(f"done in {summary['wall_s']:.0f} s: logs, plots, comparison.json and demo.json in {out}/")
    if view:
        say(f"3D view of each flight (Rerun recordings beside the logs): rerun {out}/*.rrd "
            f"(desktop), or bicopter-gcs view {logs[1]} --web (a browser)")
    else:
        say("for a 3D view of each flight: pip install -e '.[view]' (Rerun, about 0.5 GB), then bicopter-gcs view LOG")
    return 0
