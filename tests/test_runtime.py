import numpy as np
import pytest

from sitl.contract.modes import Mode
from sitl.link.runtime import Sitl, SitlSettings
from sitl.model.config import load_config


def fly(speedup: float, instance: int) -> np.ndarray:
    """A command timeline in sim time: arm at 0.2 s, takeoff at 0.4 s, offboard at 4 s, land at 8 s."""
    sitl = Sitl(load_config(), SitlSettings(speedup=speedup, instance=instance, duration_s=12.0, seed=5,
                                            zenoh=False))
    ap = sitl.autopilot
    trace = []

    def timeline(tick: int) -> None:
        t = tick * sitl.clock.dt_s
        if tick == 50:
            assert ap.arm().accepted
        elif tick == 100:
            assert ap.takeoff(2.0).accepted
        elif t >= 4.0 and tick % 12 == 0 and t < 8.0:
            ap.offboard_setpoint(position=(1.0, 0.5, -2.0), yaw=0.0)
            if ap.mode is not Mode.OFFBOARD:
                assert ap.set_mode(Mode.OFFBOARD).accepted
        elif tick == 2000:
            assert ap.land().accepted
        trace.append(sitl.vehicle.x.copy())

    sitl.run(timeline)
    return np.array(trace)


def test_same_timeline_same_flight_at_any_speedup():
    lockstep = fly(0.0, instance=11)
    paced = fly(40.0, instance=12)
    assert lockstep.shape == paced.shape == (3000, 12)
    assert np.array_equal(lockstep, paced)
    assert lockstep[:, 4].min() < -1.9 and abs(lockstep[1990, 0] - 1.0) < 0.1


def test_busy_port_is_a_clear_error():
    first = Sitl(load_config(), SitlSettings(speedup=0.0, instance=13, duration_s=0.01, zenoh=False))
    try:
        with pytest.raises(OSError, match="cannot bind udp:0.0.0.0:14593"):
            Sitl(load_config(), SitlSettings(speedup=0.0, instance=13, zenoh=False))
    finally:
        first.shutdown()


def test_the_vehicle_writes_its_run_summary_for_scripts(tmp_path):
    import json
    import subprocess
    import sys

    out = tmp_path / "summary.json"
    done = subprocess.run([sys.executable, "-m", "sitl", "--instance", "71", "--lockstep", "--no-zenoh", "--duration",
                           "2", "--log-level", "error", "--summary", str(out)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    summary = json.loads(out.read_text())
    assert summary["sim_s"] == 2.0 and summary["ticks"] == 500  # 250 Hz control (the packaged vehicle file)
    assert summary["wall_s"] > 0 and summary["speedup"] == summary["sim_s"] / summary["wall_s"]
    assert summary["message_faults"] == 0
    bad = subprocess.run([sys.executable, "-m", "sitl", "--instance", "71", "--lockstep", "--no-zenoh", "--duration",
                          "0.1", "--log-level", "error", "--summary", str(tmp_path / "missing" / "s.json")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 1 and "cannot write the summary" in bad.stderr
