"""`bicopter-gcs` against a real vehicle process: missions, timed targets, the logger, and the demo."""

import importlib.util
import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mavclient import INSTANCE, SYSID
from pymavlink import mavutil
from pyulog import ULog

from gcs_tools.logs.flightlog import load_flight
from gcs_tools.logs.tlog import TlogError, read_tlog
from sitl.contract.zenoh_keys import DEFAULT_PORT

CONNECT = f"udpin:127.0.0.1:{14540 + INSTANCE}"
WPL = """QGC WPL 110
0\t1\t3\t22\t0\t0\t0\t0\t0\t0\t2.0\t1
1\t0\t3\t16\t0\t0.3\t0\t0\t47.3977600\t8.5456200\t2.0\t1
2\t0\t3\t16\t0\t0.3\t0\t0\t47.3977600\t8.5456000\t2.5\t1
3\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1
"""


def gcs(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "gcs_tools", *args], capture_output=True, text=True, timeout=timeout)


def score_json(log, *extra):
    proc = gcs("score", str(log), "--json", *extra)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_fly_a_waypoint_file_and_score_it_against_the_path(start_sitl, tmp_path):
    start_sitl()
    (tmp_path / "square.waypoints").write_text(WPL)
    log = tmp_path / "square.tlog"
    proc = gcs("fly", str(tmp_path / "square.waypoints"), "--connect", CONNECT, "--log", str(log))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "uploaded 4 mission items" in proc.stdout and "mission complete" in proc.stdout
    assert re.search(r"item 2/4 \(command 16\)\s+\d+\.\d+ m to go", proc.stdout)
    assert "landed and disarmed" in proc.stdout
    path = score_json(log, "--reference", "mission", "--window", "all")
    assert path["samples"] > 100 and path["time_to_complete_s"] > 5
    assert path["rmse_m"]["3d"] < 0.15  # minimum-jerk legs along straight lines
    target = score_json(log)
    assert target["rmse_m"]["3d"] < 0.1 and target["estimator"]["position_rmse_m"]["3d"] < 0.1
    assert any(step["kind"] == "takeoff" and abs(step["to_m"] - 2.0) < 0.05 for step in target["steps"])


def test_fly_timed_targets_with_an_altitude_step(start_sitl, tmp_path):
    vehicle_logs = tmp_path / "vehicle_logs"
    # The offboard targets pace the vehicle: the same flight however loaded the machine.
    start_sitl("--paced", "--log-dir", str(vehicle_logs))
    (tmp_path / "step.csv").write_text("t,x,y,z\n0,0,0,-2\n3,0,0,-3\n9,0,0,-3\n")
    log = tmp_path / "step.tlog"
    proc = gcs("fly", str(tmp_path / "step.csv"), "--connect", CONNECT, "--log", str(log), "--controller", "lqr")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    result = score_json(log, "--window", "all")
    steps = [s for s in result["steps"] if s["kind"] == "reference step"]
    assert len(steps) == 1 and steps[0]["to_m"] == pytest.approx(3.0)
    assert 0.2 < steps[0]["rise_time_s"] < 3.0 and steps[0]["settling_time_s"] < 6.0
    assert result["controller"] == "lqr"

    # The vehicle's own ULog of the flight holds the same truth and estimate as the ground station's .tlog,
    # at every instant both recorded (float32 both, so equal to the bit), each stamped with the instant it is for.
    deadline = time.monotonic() + 20
    while not list(vehicle_logs.rglob("*.ulg")) and time.monotonic() < deadline:
        time.sleep(0.2)
    (ulg,) = vehicle_logs.rglob("*.ulg")
    ulog = ULog(str(ulg))
    flight = load_flight(log)
    for ulog_topic, fields, tlog_series in (("bicopter_truth", ("x", "y", "z", "vx", "vy", "vz"), flight.truth),
                                            ("vehicle_local_position", ("x", "y", "z", "vx", "vy", "vz"),
                                             flight.estimate)):
        data = ulog.get_dataset(ulog_topic).data
        stamps = data.get("timestamp_sample", data["timestamp"])  # the estimate's: the instant it is for
        logged = {int(t): np.array([data[f][i] for f in fields]) for i, t in enumerate(stamps)}
        streamed = {round(t * 1e6): row[:6].astype(np.float32) for t, row in zip(tlog_series.t_s,
                                                                                    tlog_series.values, strict=True)}
        common = sorted(set(logged) & set(streamed))
        assert len(common) > 100, (ulog_topic, len(logged), len(streamed))
        for t in common:
            assert np.array_equal(logged[t], streamed[t]), (ulog_topic, t, logged[t], streamed[t])
    # The ground station scores the vehicle's own log as it scores its .tlog (bicopter-gcs score LOG.ulg).
    from_ulog = score_json(ulg, "--window", "all")
    assert from_ulog["samples"] > 100 and from_ulog["estimator"]["position_rmse_m"]["3d"] < 0.05
    assert from_ulog["controller"] is None or from_ulog["controller"] == "lqr"


def test_fly_refusal_is_a_clear_error(start_sitl, tmp_path):
    start_sitl()
    proc = gcs("fly", "circle", "--connect", CONNECT, "--payload", "5", "--wait", "20")
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert "parameter BIC_PAYLOAD_KG = 5 refused" in proc.stderr


def frames_sent(vehicle_stderr: str, link: str) -> int:
    return int(re.search(rf"link {link}: .*: sent (\d+) frames", vehicle_stderr).group(1))


def start_logger(tmp_path, *extra):
    proc = subprocess.Popen([sys.executable, "-m", "gcs_tools", "log", "--out", str(tmp_path / "all.tlog"), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert "recording" in proc.stdout.readline()
    return proc


def stop_logger(proc) -> str:
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    return out


def received_and_lost(summary: str) -> tuple[int, int]:
    match = re.search(rf"source {SYSID}/1: (\d+) frames received, (\d+) lost", summary)
    return int(match.group(1)), int(match.group(2))


def test_the_logger_loses_no_frame_and_survives_a_vehicle_restart(start_sitl, tmp_path):
    logger = start_logger(tmp_path, "--connect", CONNECT, "--csv", str(tmp_path / "csv"))
    sent = 0
    for _ in range(2):
        vehicle = start_sitl("--duration", "12")
        _, err = vehicle.communicate(timeout=60)
        sent += frames_sent(err, "api")
    summary = stop_logger(logger)
    received, lost = received_and_lost(summary)
    assert received == sent and lost == 0
    assert "1 vehicle restart(s)" in summary
    mlog = mavutil.mavlink_connection(str(tmp_path / "all.tlog"))
    seqs, notes = [], []
    while (msg := mlog.recv_msg()) is not None:
        if msg.get_srcSystem() == SYSID:
            seqs.append(msg.get_seq())
        elif msg.get_type() == "STATUSTEXT":
            notes.append(msg.text)
    assert len(seqs) == sent
    breaks = [i for i in range(1, len(seqs)) if seqs[i] != (seqs[i - 1] + 1) % 256]
    assert len(breaks) == 1 and seqs[breaks[0]] == 0  # the restart, and nothing else
    assert len(notes) == 1 and "restarted" in notes[0]
    heartbeats = (tmp_path / "csv" / "HEARTBEAT.csv").read_text().splitlines()
    assert heartbeats[0].startswith("time_unix_s,sysid,compid,type,autopilot") and len(heartbeats) > 20


def test_a_killed_logger_loses_at_most_the_last_second(start_sitl, tmp_path):
    start_sitl()
    logger = start_logger(tmp_path, "--connect", CONNECT)
    # Kill it once it has logged a while (how long it takes to start depends on the machine's load).
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        time.sleep(0.5)
        try:
            if len(read_tlog(tmp_path / "all.tlog").records) > 500:
                break
        except TlogError:
            continue  # not written yet
    time.sleep(1.0)
    killed_at = time.time()
    logger.kill()
    logger.wait(timeout=10)
    contents = read_tlog(tmp_path / "all.tlog")
    assert contents.truncated_at is None  # whole records only
    assert len(contents.records) > 500
    assert killed_at - contents.records[-1][0] / 1e6 <= 1.0


def test_a_full_disk_is_one_clear_line(start_sitl):
    start_sitl()
    proc = gcs("log", "--connect", CONNECT, "--out", "/dev/full", "--duration", "10")
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot write /dev/full: No space left on device" in lines[0]


def test_the_logger_records_the_zenoh_key_space(client, tmp_path):
    # The vehicle is up (the client heard it): its Zenoh session is publishing before the logger starts.
    logger = start_logger(tmp_path, "--zenoh", f"tcp/127.0.0.1:{DEFAULT_PORT + INSTANCE}", "--zenoh-only",
                          "--duration", "3")
    out, err = logger.communicate(timeout=30)
    assert logger.returncode == 0, err
    lines = [json.loads(line) for line in (tmp_path / "all.zenoh.jsonl").read_text().splitlines()]
    keys = {line["key"].rsplit("/", 1)[-1] for line in lines}
    assert {"truth", "estimate", "reference", "input", "wind", "battery", "status"} <= keys
    battery = [line["value"] for line in lines if line["key"] == f"bicopter/{SYSID}/battery"]
    # t, V, A, mAh, remaining: on the ground, disarmed, a charged pack that draws nothing.
    assert battery and all(len(v) == 5 and v[1] > 10.0 and v[2] == 0.0 and v[4] == 1.0 for v in battery), battery[:2]
    truth = [line["value"] for line in lines if line["key"] == f"bicopter/{SYSID}/truth"]
    assert len(truth) > 20 and all(len(v) == 13 for v in truth)
    assert f"{len(lines)} samples" in out


def start_demo(out: Path, instance: int = INSTANCE) -> subprocess.Popen:
    demo = Path(sys.executable).with_name("bicopter-demo")  # the console script, as the README runs it
    return subprocess.Popen([str(demo), "--quick", "--out", str(out), "--instance", str(instance)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finished(proc: subprocess.Popen) -> str:
    """The demo's stdout, once it has ended well."""
    stdout, stderr = proc.communicate(timeout=400)
    assert proc.returncode == 0, stdout[-3000:] + stderr
    return stdout


def printed_table(stdout: str) -> list[str]:
    """The comparison table the demo printed, without the progress printer's timestamps."""
    lines = stdout[stdout.index("tracking RMSE"):].splitlines()[:7]
    return [line.split("] ", 1)[-1] for line in lines]


def truth_series(log: Path) -> list[tuple]:
    """Every SIM_STATE the vehicle sent, field by field."""
    mlog = mavutil.mavlink_connection(str(log))
    series = []
    while (msg := mlog.recv_match(type="SIM_STATE")) is not None:
        series.append(tuple(msg.to_dict().values()))
    return series


@pytest.mark.campaign
def test_the_demo_flies_scores_and_compares_the_same_on_every_run_and_under_load(compiled_kernels, tmp_path, lane):
    """Two demos at once, on two instances: each flies while the other (and the suite's other worker) loads
    both cores, and the two give the same flights, bit for bit."""
    out, again = tmp_path / "demo", tmp_path / "again"
    first, second = start_demo(out), start_demo(again, lane.instance(3))
    stdout, loaded = finished(first), finished(second)
    comparison = json.loads((out / "comparison.json").read_text())
    names = [f["log"].rsplit("/", 1)[-1] for f in comparison["flights"]]
    assert names == ["circle_lqr.tlog", "circle_lqg.tlog", "figure8_lqr.tlog", "figure8_lqg.tlog"]
    for flight in comparison["flights"]:
        assert flight["rmse_m"]["3d"] < 0.1 and flight["payload_kg"] == 0.2
        assert flight["paper_rmse_m"] is not None
    assert "paper x" in stdout and "circle_lqg" in stdout
    for name in ("circle_lqr", "figure8_lqg"):
        assert (out / "plots" / name / "trajectory_2d.png").stat().st_size > 10_000
    summary = json.loads((out / "demo.json").read_text())
    assert set(summary["flights"]) == {"circle_lqr", "circle_lqg", "figure8_lqr", "figure8_lqg"}
    assert summary["paced"] is True
    if importlib.util.find_spec("rerun") is not None:  # the view extra: a recording beside each log
        from rerun.chunk import RrdReader

        assert summary["recordings"] == [str(out / n.replace(".tlog", ".rrd")) for n in names]
        paths = {chunk.entity_path for chunk in RrdReader(out / "circle_lqg.rrd").stream().to_chunks()}
        assert {f"/world/vehicle_{SYSID}/body", f"/plots/vehicle_{SYSID}/position/x/truth"} <= paths
        assert f"rerun {out}/*.rrd" in stdout

    assert printed_table(loaded) == printed_table(stdout)  # to the last digit printed
    repeated = json.loads((again / "comparison.json").read_text())
    for first, second in zip(comparison["flights"], repeated["flights"], strict=True):
        assert first["rmse_m"] == second["rmse_m"] and first["max_deviation_m"] == second["max_deviation_m"]
    for name in names:
        first, second = truth_series(out / name), truth_series(again / name)
        assert len(first) > 300 and first == second
