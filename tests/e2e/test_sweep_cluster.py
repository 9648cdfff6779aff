"""bicopter-sweep on an existing Dask cluster: a `dask scheduler` and a `dask worker` started as their own
processes on loopback, as on two machines; the rows are those of the synchronous scheduler."""

import shutil
import subprocess
import time

import pyarrow.parquet as pq

from sitl.cli import sweep_main
from sitl.tools import sweep

SPEC = """
trajectory = "figure8"
duration_s = 8.0
seeds = 2
chunk_vehicles = 2
[axes]
payload_kg = [0.0, 0.2]
controller = ["lqr", "lqg"]
"""


def test_a_sweep_on_a_dask_scheduler_and_worker_processes_gives_the_synchronous_rows(tmp_path, lane):
    dask = shutil.which("dask")
    assert dask, "the dask command comes with the project's dependencies"
    port = lane.port()
    address = f"tcp://127.0.0.1:{port}"
    scheduler = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = subprocess.Popen([dask, "worker", address, "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        from distributed import Client

        deadline = time.monotonic() + 60
        while True:
            try:
                with Client(address, timeout=2) as client:
                    if client.scheduler_info()["workers"]:
                        break
            except OSError:
                pass
            assert time.monotonic() < deadline, "the scheduler or its worker did not come up"
            time.sleep(0.5)
        spec = tmp_path / "spec.toml"
        spec.write_text(SPEC)
        assert sweep_main([str(spec), "--out", str(tmp_path / "cluster"), "--scheduler", address]) == 0
        assert sweep_main([str(spec), "--out", str(tmp_path / "sync"), "--scheduler", "synchronous"]) == 0
        cluster = pq.read_table(tmp_path / "cluster" / "runs.parquet").to_pylist()
        assert len(cluster) == 8 and cluster == pq.read_table(tmp_path / "sync" / "runs.parquet").to_pylist()
    finally:
        for process in (worker, scheduler):
            process.terminate()
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def test_an_unreachable_scheduler_is_a_one_line_error(tmp_path, capsys, monkeypatch, lane):
    monkeypatch.setattr(sweep, "SCHEDULER_TIMEOUT_S", 1.0)
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    unreachable = f"tcp://127.0.0.1:{lane.port()}"
    assert sweep_main([str(spec), "--out", str(tmp_path / "out"), "--scheduler", unreachable]) == 1
    last = capsys.readouterr().err.strip().splitlines()[-1]  # after the progress lines
    assert last.startswith("bicopter-sweep: cannot reach the Dask scheduler at tcp://127.0.0.1:")
