"""`bicopter-gcs` from the command line: outputs on good logs, one-line errors on bad input."""

import json
import math
import subprocess
import sys

import matplotlib.image
import pytest
from gcs_logs import offset_circle_log

from gcs_tools.apps.cli import gcs_main

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def run(capsys, *argv):
    code = gcs_main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_score_prints_a_table_and_json(tmp_path, capsys):
    log = offset_circle_log(tmp_path / "c.tlog", (0.1, -0.2, 0.05))
    code, out, _ = run(capsys, "score", str(log))
    assert code == 0 and "RMSE x / y / z [m]" in out and "0.1000 / 0.2000 / 0.0500" in out
    code, out, _ = run(capsys, "score", str(log), "--json", "--window", "all", "--reference", "mission")
    result = json.loads(out)
    assert code == 0 and result["window"] == "all" and result["reference"] == "mission"


def test_plot_writes_valid_pngs(tmp_path, capsys):
    log = offset_circle_log(tmp_path / "c.tlog", wind=lambda t: (2.0 + math.sin(t), 0.0, 0.0), battery=True)
    code, out, _ = run(capsys, "plot", str(log), "--out", str(tmp_path / "plots"))
    files = out.split()
    names = {p.rsplit("/", 1)[-1] for p in files}
    assert code == 0 and {"trajectory_2d.png", "trajectory_3d.png", "position_time.png", "attitude_time.png",
                          "inputs.png", "estimator_error.png", "tracking_error.png", "wind.png",
                          "battery.png"} <= names
    for path in files:
        with open(path, "rb") as handle:
            assert handle.read(8) == PNG_SIGNATURE
        image = matplotlib.image.imread(path)
        assert image.shape[0] > 200 and image.shape[1] > 200 and image.std() > 0.01  # not blank


def test_compare_table_with_the_papers_values_and_overlays(tmp_path, capsys):
    record = {"plan": {"name": "circle"}, "controller": "lqg", "payload_kg": 0.2}
    a = offset_circle_log(tmp_path / "circle_lqr.tlog", (0.1, 0, 0), record=record | {"controller": "lqr"})
    b = offset_circle_log(tmp_path / "circle_lqg.tlog", (0, 0.3, 0), record=record, wind=lambda t: (0.0, 4.0, 0.0),
                          battery=True)
    code, out, _ = run(capsys, "compare", str(a), str(b), "--out", str(tmp_path / "cmp"))
    assert code == 0
    rows = {line.split()[0]: line.split() for line in out.splitlines() if line.strip().startswith("circle_")}
    assert rows["circle_lqr"][4:8] == ["-", "-", "-", "0.1000"] and rows["circle_lqr"][-2:] == ["1.0204", "0.7453"]
    assert rows["circle_lqg"][4:7] == ["4.0", "0.00", "11.60"] and rows["circle_lqg"][8] == "0.3000"
    assert rows["circle_lqg"][-2:] == ["0.8630", "0.7426"]
    saved = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    assert len(saved["flights"]) == 2 and all(p.endswith(".png") for p in saved["plots"])


@pytest.mark.parametrize("argv_tail, message", [
    (["score", "{tmp}/absent.tlog"], "no such file"),
    (["score", "{tmp}/cut.tlog"], "truncated at byte"),
    (["plot", "{tmp}/notalog.tlog"], "not a MAVLink .tlog"),
    (["fly", "{tmp}/bad.waypoints", "--wait", "1"], "bad.waypoints:3: expected 12 tab-separated fields"),
    (["fly", "circle", "--connect", "tcp:1.2.3.4:5"], "connection must be udpin:HOST:PORT or udpout:HOST:PORT"),
    (["fly", "circle", "--connect", "udpin:127.0.0.1:59999", "--wait", "1"], "no vehicle heard"),
])
def test_bad_input_is_one_clear_line_and_a_nonzero_exit(tmp_path, capsys, argv_tail, message):
    log = offset_circle_log(tmp_path / "good.tlog")
    data = log.read_bytes()
    (tmp_path / "cut.tlog").write_bytes(data[: len(data) - 7])
    (tmp_path / "notalog.tlog").write_text("t,x\n1,2\n")
    (tmp_path / "bad.waypoints").write_text("QGC WPL 110\n0\t1\t3\t22\t0\t0\t0\t0\t0\t0\t2\t1\n1\t0\t3\n")
    code, _, err = run(capsys, *[a.format(tmp=tmp_path) for a in argv_tail])
    assert code in (1, 2)
    assert message in one_line_error(err)


def test_truncated_logs_score_on_request(tmp_path, capsys):
    log = offset_circle_log(tmp_path / "good.tlog", (0.1, 0, 0))
    data = log.read_bytes()
    (tmp_path / "cut.tlog").write_bytes(data[: len(data) // 2 + 3])
    code, out, _ = run(capsys, "score", str(tmp_path / "cut.tlog"), "--allow-truncated", "--json")
    result = json.loads(out)
    assert code == 0 and result["rmse_m"]["x"] == pytest.approx(0.1, abs=1e-6)
    assert any("truncated" in note for note in result["notes"])


def test_every_subcommand_has_help_and_python_dash_m_works():
    for sub in ("fly", "log", "score", "plot", "compare"):
        proc = subprocess.run([sys.executable, "-m", "gcs_tools", sub, "--help"], capture_output=True, text=True)
        assert proc.returncode == 0 and f"usage: bicopter-gcs {sub}" in proc.stdout
    proc = subprocess.run([sys.executable, "-m", "gcs_tools", "score"], capture_output=True, text=True)
    assert proc.returncode == 2 and "the following arguments are required: LOG" in proc.stderr


def test_a_signal_that_lands_while_the_stop_events_lock_is_held_does_not_deadlock():
    """The view's replay hung for good on a SIGTERM: its handler set the event whose lock the main thread held
    inside stop.wait(). Here the signal lands with the lock held on purpose."""
    import os
    import signal
    import threading
    import time

    from sitl.util.arguments import stop_on_signals

    stop = threading.Event()
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        stop_on_signals(stop, "test")
        with stop._cond:  # what Event.wait holds while it re-acquires
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.1)  # the handler has run, in this thread, with the lock held
            assert not stop.is_set()
        assert stop.wait(5.0)
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
