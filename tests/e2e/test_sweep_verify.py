"""bicopter-sweep --verify: a grid point re-flown through a real bicopter-sitl and bicopter-gcs fly."""

import json

from sitl.cli import sweep_main

SPEC = """
trajectory = "circle"
duration_s = 4.0
seeds = 1
[axes]
payload_kg = [0.2]
position_std_m = [0.01, 0.03]
controller = ["lqg"]
"""


def test_verify_flies_sampled_points_through_the_vehicle_and_prints_both(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    assert sweep_main([str(spec), "--out", str(out), "--scheduler", "synchronous", "--verify", "1"]) == 0
    printed = capsys.readouterr().out
    assert "offline (the sweep) against SITL" in printed
    checked = json.loads((out / "verify.json").read_text())
    assert [c["point"] for c in checked] == [0]
    c = checked[0]
    # The vehicle flew the point's own file: its payload, noise and controller.
    written = (out / "verify" / "point_00000.toml").read_text()
    assert "mass_kg = 0.2" in written and "position_std_m = 0.01" in written and "estimator = 'kalman'" in written
    # Offline and over MAVLink the same flight: the offline run flies the 50 Hz setpoints by the vehicle's rule,
    # and a fresh vehicle's noise starts at arming as the offline run's does, so each axis agrees within 10 %.
    for axis in ("x", "y", "z", "3d"):
        offline, sitl = c[f"offline_steady_rmse_{axis}_m"], c[f"sitl_steady_rmse_{axis}_m"]
        assert 0.0 < offline < 0.05 and abs(sitl - offline) <= 0.1 * offline, (axis, offline, sitl)
    assert (out / "verify" / "point_00000.tlog").stat().st_size > 10_000
