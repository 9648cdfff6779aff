"""bicopter-sweep: the same rows on any Dask scheduler, resumable after a kill, bad specs refused clearly."""

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from sitl.cli import sweep_main
from sitl.sim import offline as sim
from sitl.tools import sweep
from sitl.tools.paper import flight_reference
from sitl.tools.sweep_spec import GRID_LIMIT, load_spec

SMALL = """
trajectory = "circle"
duration_s = 4.0
seeds = 2
chunk_vehicles = 3
[axes]
payload_kg = [0.0, 0.2]
position_std_m = [0.01, 0.03]
controller = ["lqr", "lqg"]
"""


def write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def rows(out: Path) -> list[dict]:
    return pq.read_table(out / "runs.parquet").to_pylist()


def test_the_example_the_guide_shows_is_a_valid_spec_of_144_runs():
    spec = load_spec(Path(sweep.__file__).with_name("sweep_example.toml"))
    assert spec.runs == 3 * 3 * 2 * 8 and spec.trajectory == "circle"


def test_a_spec_makes_the_grid_and_chunks_share_a_design(tmp_path):
    spec = load_spec(write(tmp_path, SMALL))
    assert spec.runs == 2 * 2 * 2 * 2 and len(spec.points) == 8
    tasks = sweep.chunks(spec)
    assert sum(len(c.vehicles) for c in tasks) == spec.runs
    for chunk in tasks:  # a chunk never mixes controller designs; payloads vary inside it
        assert "payload_kg" not in chunk.design and len(chunk.vehicles) <= 3
        for point, _, kg in chunk.vehicles:
            values = spec.points[point]
            assert values["payload_kg"] == kg
            assert {k: values[k] for k in chunk.design} == chunk.design


def test_lqr_and_lqg_fly_the_same_noise_and_every_other_point_its_own(tmp_path):
    spec = load_spec(write(tmp_path, SMALL))
    seeds = {}
    for i, point in enumerate(spec.points):
        others = tuple((k, v) for k, v in point.items() if k != "controller")
        seeds.setdefault(others, set()).add(tuple(spec.noise_seed(i, k) for k in range(spec.seeds)))
    assert all(len(s) == 1 for s in seeds.values())  # one seed set per point, whatever the controller
    flat = [seed for s in seeds.values() for t in s for seed in t]
    assert len(flat) == len(set(flat)) == 4 * 2


def test_a_row_is_the_batch_kernels_own_result_for_that_vehicle(tmp_path):
    spec = load_spec(write(tmp_path, SMALL))
    chunk = sweep.chunks(spec)[1]
    row = sweep.fly_chunk(spec, chunk)[0]
    point, k, kg = chunk.vehicles[0]
    config = sweep.chunk_config(spec.base, chunk.design)
    flight = flight_reference("circle", 4.0)
    payload = replace(spec.base.payload, attached=True, mass_kg=kg) if kg else None
    single = sim.run_batch(config, flight, flight.window_s[1], 1,
                           vary=sim.Variations(seeds=[spec.noise_seed(point, k)], payloads=[payload]),
                           record_every=0, steady_from_s=flight.steady_from_s, window_from_s=flight.window_s[0])
    assert row["steady_rmse_x_m"] == float(single.steady_rmse_m[0, 0])
    assert row["max_deviation_m"] == float(single.max_deviation_m[0])
    assert row["controller"] == chunk.design["controller"] and row["point"] == point


def test_the_air_is_a_plant_axis_flown_inside_one_chunk_as_single_runs_fly_it(tmp_path):
    """Wind axes do not change the controller: one chunk holds every turbulence level, and each row is what
    the batch kernel flies alone in that point's air (the base file's wind with the point's values)."""
    spec = load_spec(write(tmp_path, """
trajectory = "circle"
duration_s = 4.0
seeds = 1
[axes]
wind_speed_m_s = [3.0]
wind_from_deg = [45.0]
turbulence_w20_m_s = [0.0, 15.4]
controller = ["lqg"]
"""))
    (chunk,) = sweep.chunks(spec)
    assert len(chunk.vehicles) == 2 and chunk.design == {"controller": "lqg"}
    rows_ = sweep.fly_chunk(spec, chunk)
    assert rows_[0]["steady_rmse_3d_m"] != rows_[1]["steady_rmse_3d_m"]
    config = sweep.chunk_config(spec.base, chunk.design)
    flight = flight_reference("circle", 4.0)
    for row, (point, k, _) in zip(rows_, chunk.vehicles, strict=True):
        wind = replace(spec.base.wind, speed_m_s=3.0, from_deg=45.0, turbulence_w20_m_s=row["turbulence_w20_m_s"])
        assert sweep.point_wind(spec.base, spec.points[point]) == wind
        single = sim.run_batch(config, flight, flight.window_s[1], 1,
                               vary=sim.Variations(seeds=[spec.noise_seed(point, k)], winds=[wind]),
                               record_every=0, steady_from_s=flight.steady_from_s,
                               window_from_s=flight.window_s[0])
        assert row["steady_rmse_3d_m"] == pytest.approx(float(sum(single.steady_rmse_m[0] ** 2) ** 0.5), rel=1e-12)
    assert "[wind]" in sweep.vehicle_file(spec, 1) and "turbulence_w20_m_s = 15.4" in sweep.vehicle_file(spec, 1)


def test_a_two_worker_local_cluster_and_the_synchronous_scheduler_give_identical_rows(tmp_path):
    spec_path = write(tmp_path, SMALL)
    assert sweep_main([str(spec_path), "--out", str(tmp_path / "sync"), "--scheduler", "synchronous"]) == 0
    assert sweep_main([str(spec_path), "--out", str(tmp_path / "cluster"), "--workers", "2", "--csv"]) == 0
    sync, cluster = rows(tmp_path / "sync"), rows(tmp_path / "cluster")
    assert len(sync) == 16 and sync == cluster
    assert [(r["point"], r["seed_index"]) for r in sync] == [(p, k) for p in range(8) for k in range(2)]
    assert (tmp_path / "cluster" / "runs.csv").read_text().count("\n") == 17
    summary = json.loads((tmp_path / "sync" / "summary.json").read_text())
    assert summary["runs"] == 16 and summary["points"][0]["steady_rmse_3d_m"]["q50"] > 0
    paired = summary["lqg_minus_lqr"]
    assert paired["all"]["n"] == 8 and len(paired["all"]["ci95_m"]) == 2  # 4 points x 2 seeds, paired
    assert sorted(summary["figures"]) == ["lqg_minus_lqr.png", "rates_payload_kg_position_std_m.png",
                                          "rmse_vs_payload_kg.png", "rmse_vs_position_std_m.png"]
    for name in summary["figures"]:
        assert (tmp_path / "sync" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = (tmp_path / "sync" / "report.md").read_text()  # a results page: command, machine, table, figures
    assert report.startswith("# Results: sweep of circle\n\nWritten by `bicopter-sweep ")
    assert "cores" in report and "| point |" in report and "(rmse_vs_payload_kg.png)" in report
    # The header's separator aside: a row per grid point, then a row per point of the paired difference.
    assert report.count("\n| ") == (1 + 8) + (1 + 4)
    assert "| pairs | LQG - LQR | 95 % interval |" in report


def test_a_killed_sweep_resumes_to_the_same_rows_as_an_uninterrupted_one(tmp_path):
    spec_path = write(tmp_path, SMALL.replace("chunk_vehicles = 3", "chunk_vehicles = 1"))
    assert sweep_main([str(spec_path), "--out", str(tmp_path / "whole"), "--scheduler", "synchronous"]) == 0
    out = tmp_path / "killed"
    cmd = [sys.executable, "-c", "import sys; from sitl.cli import sweep_main; sys.exit(sweep_main(sys.argv[1:]))",
           str(spec_path), "--out", str(out), "--scheduler", "synchronous"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while len(list((out / "chunks").glob("*.parquet"))) < 3:
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.02)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    finished = len(list((out / "chunks").glob("*.parquet")))
    assert 3 <= finished < 16 and not (out / "runs.parquet").exists()
    # Without --resume the folder is refused, not overwritten.
    assert sweep_main([str(spec_path), "--out", str(out), "--scheduler", "synchronous"]) == 1
    assert sweep_main([str(spec_path), "--out", str(out), "--scheduler", "synchronous", "--resume"]) == 0
    assert rows(out) == rows(tmp_path / "whole")


@pytest.mark.parametrize(("text", "message"), [
    ("durations_s = 3\n", "unknown key 'durations_s'"),
    ("[axes]\npayload = [0.1]\n", "unknown key 'axes.payload'"),
    ("[axes]\npayload_kg = []\n", "axes.payload_kg: empty axis"),
    ("[axes]\nposition_std_m = [0.01, -0.02]\n", "axes.position_std_m: must be >= 0"),
    ("[axes]\nangle_std_rad = { linspace = [0.0, 0.1] }\n", "axes.angle_std_rad.linspace: expected [start, stop, num]"),
    ("[axes]\ncontroller = ['lqr', 'pid']\n", "axes.controller: unknown controller 'pid'"),
    ("[axes]\nposition_m = [0.0]\n", "axes.position_m: a tolerance must be > 0"),
    ("[axes]\nwind_from_deg = [400.0]\n", "axes.wind_from_deg: a direction is in [0, 360]"),
    ("seeds = 0\n", "seeds: must be a whole number >= 1"),
    ("trajectory = 'square'\n", "trajectory: 'square' is not one of"),
    ("vehicle = 'missing.toml'\n", "vehicle:"),
    ("seeds = = 2\n", "not valid TOML"),
    (f"seeds = {GRID_LIMIT + 1}\n", "pass --force"),
])
def test_a_bad_spec_is_refused_in_one_line_naming_the_key(tmp_path, capsys, text, message):
    path = write(tmp_path, text)
    assert sweep_main([str(path), "--out", str(tmp_path / "out"), "--scheduler", "synchronous"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and message in err and str(path) in err
    assert not (tmp_path / "out").exists()


def test_ranges_are_numpys_and_a_large_grid_runs_with_force(tmp_path):
    spec = load_spec(write(tmp_path, "[axes]\nposition_std_m = { linspace = [0.01, 0.03, 3] }\n"
                                     "velocity_std_m_s = { geomspace = [0.01, 1.0, 3] }\n"
                                     "angle_std_rad = { logspace = [-3, -2, 2] }\n"))
    assert spec.axes["position_std_m"] == pytest.approx((0.01, 0.02, 0.03))
    assert spec.axes["velocity_std_m_s"] == pytest.approx((0.01, 0.1, 1.0))
    assert spec.axes["angle_std_rad"] == pytest.approx((0.001, 0.01))
    big = write(tmp_path, f"seeds = {GRID_LIMIT + 1}\n", "big.toml")
    assert load_spec(big, force=True).runs == GRID_LIMIT + 1


def test_the_benchmark_times_the_batch_kernel_and_the_sweep_on_one_and_all_workers(capsys):
    assert sweep_main(["--bench", "24", "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert "sweep, LocalCluster 2 x 1 thread" in out and "sweep, LocalCluster 1 x 1 thread" in out
    assert "target >= 80 %" in out and "target >= 1.7x" in out
    with pytest.raises(SystemExit):
        sweep_main(["--bench", "24", "spec.toml"])  # one or the other


def test_a_csv_of_targets_is_flown_as_the_ground_station_flies_it(tmp_path):
    (tmp_path / "box.csv").write_text("t,x,y,z\n0,0,0,-2\n3,1,0,-2\n6,1,1,-2.5\n")
    spec_path = write(tmp_path, "trajectory = 'box.csv'\nseeds = 2\n[axes]\ncontroller = ['lqr', 'lqg']\n")
    spec = load_spec(spec_path)
    assert spec.targets.duration_s == 6.0
    assert sweep_main([str(spec_path), "--out", str(tmp_path / "out"), "--scheduler", "synchronous"]) == 0
    got = rows(tmp_path / "out")
    assert len(got) == 4 and not any(r["crashed"] for r in got)
    # The window holds the two steps of the targets: errors of decimetres, not of metres.
    assert all(0.05 < r["rmse_3d_m"] < 1.0 for r in got)
    flight = flight_reference(spec.targets, spec.duration_s)
    assert flight.window_s[1] - flight.window_s[0] == pytest.approx(6.0)
    assert flight.steady_from_s == pytest.approx(flight.window_s[0])  # settle 0, as bicopter-gcs score has it


def test_a_bad_csv_of_targets_is_refused_naming_its_line(tmp_path, capsys):
    (tmp_path / "bad.csv").write_text("t,x,y,z\n0,0,0,-2\n1,0,0,high\n")
    spec_path = write(tmp_path, "trajectory = 'bad.csv'\n")
    assert sweep_main([str(spec_path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "bad.csv:3: z is not a number" in err


def test_without_the_sweep_extra_bicopter_sweep_says_in_one_line_how_to_get_it(tmp_path, monkeypatch, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pyarrow" else real(name, *a))
    assert sweep_main([str(write(tmp_path, SMALL)), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "pyarrow" in err and "[sweep]" in err
    assert not (tmp_path / "out").exists()
