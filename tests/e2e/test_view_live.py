"""`bicopter-gcs view` against real processes: a three-vehicle swarm live over Zenoh, and the web viewer in a real
browser (Debian's chromium, headless, software WebGL) rendering a replayed log."""

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from browser import chromium_path, colour_fraction, screenshot_when

from gcs_tools.scene import REFERENCE_RGB, TRUTH_RGB

rerun = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402 - only with the view extra

SWARM = (30, 31, 32)
"""Instances of the swarm: sysids 31..33, Zenoh on 7477..7479 (clear of the other tests' instances)."""


def entity_rows(path: Path) -> dict[str, int]:
    rows: dict[str, int] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        if not chunk.is_static:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows


def test_the_live_view_receives_every_vehicle_of_a_three_instance_swarm_over_zenoh(compiled_kernels, tmp_path):
    vehicles = [subprocess.Popen([sys.executable, "-m", "sitl", "--instance", str(i), "--speedup", "2", "--seed",
                                  str(i), "--log-level", "warning"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                 text=True) for i in SWARM]
    out = tmp_path / "swarm.rrd"
    try:
        time.sleep(3.0)  # the view may start first (Zenoh keeps trying); this keeps the sample window full
        endpoints = [arg for i in SWARM for arg in ("--zenoh", f"tcp/127.0.0.1:{7447 + i}")]
        view = subprocess.run([sys.executable, "-m", "gcs_tools", "view", *endpoints, "--save", str(out),
                               "--duration", "10"], capture_output=True, text=True, timeout=120)
        assert view.returncode == 0, view.stderr
        for proc in vehicles:
            assert proc.poll() is None, proc.stderr.read()
    finally:
        for proc in vehicles:
            proc.terminate()
            proc.wait(timeout=20)
    rows = entity_rows(out)
    for instance in SWARM:
        v = f"vehicle_{instance + 1}"
        # 20 Hz of vehicle time at 2x for 10 s of wall time is 400 samples of each key; a loaded machine that
        # starts the vehicles slowly still gives far more than 40.
        for entity in (f"/world/{v}/body", f"/world/{v}/estimate", f"/plots/{v}/position/z/reference",
                       f"/plots/{v}/inputs/u1/applied", f"/plots/{v}/wind/n", f"/plots/{v}/estimator_error/norm"):
            assert rows.get(entity, 0) > 40, (entity, rows.get(entity))
        assert rows[f"/world/{v}/body"] == rows[f"/plots/{v}/position/x/truth"]
        assert rows.get(f"/world/{v}/path/truth", 0) > 10
        assert rows.get(f"/events/{v}", 0) >= 1  # its mode, once
    summary = view.stdout.strip().splitlines()[-1]
    assert all(f"vehicle {i + 1}:" in summary for i in SWARM), summary


def test_the_web_viewer_renders_a_replayed_flight_in_a_real_browser(tmp_path):
    from gcs_logs import offset_circle_log

    if chromium_path() is None:
        if os.environ.get("CI"):
            pytest.fail("no chromium on CI: .ci/run installs Debian's chromium")
        pytest.skip("needs Debian's chromium (apt-get install chromium; .ci/run installs it)")

    log = offset_circle_log(tmp_path / "circle.tlog", offset=(0.3, -0.3, 0.1), duration_s=8.0)
    view = subprocess.Popen([sys.executable, "-m", "gcs_tools", "view", str(log), "--web", "--port", "19590",
                             "--grpc-port", "19576", "--duration", "300"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    shot = tmp_path / "view.png"
    try:
        url = None
        for line in view.stdout:
            found = re.search(r"web viewer: (\S+)", line)
            if found:
                url = found.group(1)
            if "serving the replay" in line:
                break
        assert url is not None, view.stderr.read()

        def scene_drawn(png: Path) -> bool:
            # The flown path (orange) in the 3D view's left part and the reference (green) in the plots' part:
            # the loading page ("Starting viewer...") and an error page have neither.
            return (colour_fraction(png, TRUTH_RGB, box=(0.0, 0.05, 0.4, 0.95), tolerance=30) > 0.0005
                    and colour_fraction(png, REFERENCE_RGB, box=(0.4, 0.05, 1.0, 0.95), tolerance=30) > 0.0005)

        ready, took_s, errors = screenshot_when(url + "&analytics=off", shot, scene_drawn, timeout_s=240)
        assert ready, f"after {took_s:.0f} s the page shows no scene (see {shot}); console errors: {errors[:5]}"
        assert view.poll() is None
        view.terminate()
        try:
            view.wait(timeout=60)
        except subprocess.TimeoutExpired:
            view.kill()
            _, stderr = view.communicate()
            pytest.fail(f"the view did not exit within 60 s of SIGTERM; its stderr: {stderr[-2000:]}")
    finally:
        if view.poll() is None:
            view.kill()
            view.wait()
    assert view.returncode == 0


def test_the_live_view_over_mavlink_draws_every_truth_sample_a_flight_logged(compiled_kernels, tmp_path):
    instance, port = 33, 19650
    vehicle = subprocess.Popen([sys.executable, "-m", "sitl", "--instance", str(instance), "--speedup", "4", "--seed",
                                "3", "--no-zenoh", "--out", f"udp:127.0.0.1:{port}", "--log-level", "warning"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    out, log = tmp_path / "live.rrd", tmp_path / "circle.tlog"
    view = subprocess.Popen([sys.executable, "-m", "gcs_tools", "view", "--connect", f"udpin:127.0.0.1:{port}",
                             "--save", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        fly = subprocess.run([sys.executable, "-m", "gcs_tools", "fly", "circle", "--connect",
                              f"udpin:127.0.0.1:{14540 + instance}", "--duration", "4", "--payload", "0.2", "--log",
                              str(log)], capture_output=True, text=True, timeout=180)
        assert fly.returncode == 0, fly.stdout[-2000:] + fly.stderr
        time.sleep(1.0)
        assert view.poll() is None, view.stderr.read()
        view.terminate()  # SIGTERM: the view stops cleanly and finishes its recording
        stdout, stderr = view.communicate(timeout=30)
        assert view.returncode == 0, stderr
    finally:
        for proc in (view, vehicle):
            if proc.poll() is None:
                proc.terminate()
                proc.wait(timeout=20)
    from gcs_tools.flightlog import load_flight

    flight = load_flight(log)
    drawn = set()
    for chunk in RrdReader(out).stream().to_chunks():
        if chunk.entity_path == f"/plots/vehicle_{instance + 1}/position/x/truth" and not chunk.is_static:
            times = chunk.to_record_batch().column("vehicle_time").to_pylist()
            drawn |= {round(t.total_seconds() * 1000) for t in times}
    logged = {round(t * 1000) for t in flight.truth.t_s}
    assert len(logged) > 300 and logged <= drawn  # every truth sample of the flight, none lost on loopback
    events = [text for chunk in RrdReader(out).stream().to_chunks() if chunk.entity_path.startswith("/events/")
              for text in chunk.to_record_batch().column("TextLog:text").to_pylist()]
    assert any("OFFBOARD, armed" in str(t) for t in events), events
    assert f"vehicle {instance + 1}:" in stdout
