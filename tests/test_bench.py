import json

import numpy as np
import pytest

from sitl.cli import bench_main
from sitl.tools.bench import BenchSettings


def test_a_big_batch_flies_fewer_seconds_and_a_small_one_the_whole_scenario():
    settings = BenchSettings()
    assert [settings.batch_duration_s(n) for n in settings.batch_sizes] == [20.0, 20.0, 2.0]
    assert BenchSettings.quick().batch_duration_s(100) == 2.0


@pytest.mark.campaign
def test_quick_benchmark_reports_every_field(capsys, lane):
    assert bench_main(["--quick", "--json", "--instance", str(lane.instance(0))]) == 0
    results = json.loads(capsys.readouterr().out)
    assert results["schema_version"] == 2
    assert results["machine"]["cores"] >= 1 and results["machine"]["cpu"] and results["machine"]["numba"]
    single = results["single"]
    assert {"wall_s", "rtf", "rmse_m"} <= set(single)
    assert single["wall_s"] > 0 and single["rtf"] > 0
    for name in ("scipy_rk45", "python_control"):
        peer = results["peers"][name]
        assert {"wall_s", "rtf", "rmse_m", "our_speedup"} <= set(peer)
        # Same closed loop, same noise: the integrators agree on the outcome.
        assert np.isclose(peer["rmse_m"], peer["ours_rmse_same_span_m"], rtol=1e-3)
    assert [b["n"] for b in results["batch"]] == [1, 10, 100]
    for b in results["batch"]:
        assert b["sim_s"] == 2.0 and b["wall_s"] > 0 and b["vehicle_seconds_per_s"] > 0 and b["crashed"] == 0
    sitl = results["sitl"]
    lockstep = sitl["lockstep"]
    assert lockstep["rtf"] > 0 and lockstep["sim_s"] == 20.0  # as the vehicle itself reported it
    assert lockstep["last_time_boot_ms"] == 20_000  # the client parsed the stream to its end
    assert lockstep["messages_parsed"] > 20 * 100  # the default streams, about 143 a second of sim time
    assert lockstep["fraction_of_bare_loop"] == lockstep["rtf"] / single["rtf"]
    assert lockstep["flight_logs_written"] == 1  # the flight was logged, at disarming (the shutdown)
    assert lockstep["flight_log_ratio"] == lockstep["rtf"] / lockstep["rtf_without_flight_log"]
    assert sitl["paced_flight"]["sim_s"] > 2.0 and sitl["paced_flight"]["rtf"] > 0
    assert sitl["realtime_400hz"]["lateness_p99_ms"] >= 0
    assert sitl["command_ack"]["round_trips"] == 10 and sitl["command_ack"]["median_ms"] > 0


@pytest.mark.campaign
def test_benchmark_table_output_and_its_results_page(capsys, lane, tmp_path):
    report = tmp_path / "benchmark.md"
    assert bench_main(["--quick", "--instance", str(lane.instance(2)), "--report", str(report)]) == 0
    out = capsys.readouterr().out
    assert "scipy_rk45" in out and "python_control" in out and "vehicle-s per s" in out
    page = report.read_text()
    assert page.startswith("# Results: benchmark\n\nWritten by `bicopter-bench --quick --report FILE` on ")
    assert "cores" in page and "numba" in page  # the machine
    for table in out.split("\n\n")[1:4]:  # the tables printed are the page's
        assert table.strip().splitlines()[0] in page
