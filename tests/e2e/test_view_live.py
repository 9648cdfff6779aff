"""`bicopter-gcs view` against real processes: a three-vehicle swarm live over Zenoh, the web viewer in a real
browser (Debian's chromium, headless, software WebGL) and the desktop viewer on a virtual screen (Xvfb, Mesa's
lavapipe Vulkan) rendering a replayed log."""

import glob
import os
import re
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from browser import chromium_path, colour_fraction, screenshot_when
from lanes import LANE
from mavclient import Client

from gcs_tools.view.scene import REFERENCE_RGB, TRUTH_RGB

rerun = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402 - only with the view extra

SWARM = (LANE.instance(1), LANE.instance(2), LANE.instance(3))
"""Instances of the swarm: this test process's second to fourth (the first is the other tests' vehicle)."""


def outside_address() -> str | None:
    """This machine's address on its first non-loopback interface, or None (only loopback here)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect(("192.0.2.1", 9))  # a route lookup only: UDP sends nothing on connect
        except OSError:
            return None
        address = probe.getsockname()[0]
    return None if address.startswith("127.") else address


def only_on_loopback(port: int) -> bool:
    """Does ``port`` accept connections on 127.0.0.1 and refuse them on this machine's outside address?"""
    def accepts(host):
        try:
            socket.create_connection((host, port), timeout=2).close()
            return True
        except OSError:
            return False

    outside = outside_address()
    return accepts("127.0.0.1") and (outside is None or not accepts(outside))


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
        # Each vehicle up first (its heartbeat), so that the view's sample window is full of every one of
        # them however slowly a loaded machine starts them.
        for i in SWARM:
            probe = Client(port=14580 + i)
            probe.wait("HEARTBEAT", lambda msg, i=i: msg.get_srcSystem() == i + 1, timeout=120)
            probe.conn.close()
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
        # 20 Hz of vehicle time at 2x for 10 s of wall time is 400 samples of each key; a loaded machine
        # that cannot keep the vehicles at 2x still gives far more than 40.
        for entity in (f"/world/{v}/body", f"/world/{v}/estimate", f"/plots/{v}/position/z/reference",
                       f"/plots/{v}/inputs/u1/applied", f"/plots/{v}/wind/n", f"/plots/{v}/estimator_error/norm",
                       f"/plots/{v}/battery/voltage_v"):
            assert rows.get(entity, 0) > 40, (entity, rows.get(entity))
        assert rows[f"/world/{v}/body"] == rows[f"/plots/{v}/position/x/truth"]
        assert rows.get(f"/world/{v}/path/truth", 0) > 10
        assert rows.get(f"/events/{v}", 0) >= 1  # its mode, once
    summary = view.stdout.strip().splitlines()[-1]
    assert all(f"vehicle {i + 1}:" in summary for i in SWARM), summary


@pytest.mark.browser
def test_the_web_viewer_renders_a_replayed_flight_in_a_real_browser(tmp_path, lane):
    from gcs_logs import offset_circle_log

    if chromium_path() is None:
        if os.environ.get("CI"):
            pytest.fail("no chromium on CI: .ci/run installs Debian's chromium")
        pytest.skip("needs Debian's chromium (apt-get install chromium; .ci/run installs it)")

    log = offset_circle_log(tmp_path / "circle.tlog", offset=(0.3, -0.3, 0.1), duration_s=8.0)
    web, grpc = lane.port(), lane.port()
    view = subprocess.Popen([sys.executable, "-m", "gcs_tools", "view", str(log), "--web", "--port", str(web),
                             "--grpc-port", str(grpc), "--duration", "300"], stdout=subprocess.PIPE,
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
        assert only_on_loopback(grpc)  # the data; the page itself is Rerun's server on every interface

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


def test_the_live_view_over_mavlink_draws_every_truth_sample_a_flight_logged(compiled_kernels, tmp_path, lane):
    instance, port = lane.instance(4), lane.port()
    # Paced by the flight (client-paced lockstep): what is tested is the drawing, not the machine's speed (a
    # free-running vehicle on a loaded machine outruns the flight's setpoints and holds).
    vehicle = subprocess.Popen([sys.executable, "-m", "sitl", "--instance", str(instance), "--paced", "--speedup", "4",
                                "--seed", "3", "--no-zenoh", "--out", f"udp:127.0.0.1:{port}", "--log-level",
                                "warning"],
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
    from gcs_tools.logs.flightlog import load_flight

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


@pytest.fixture
def virtual_screen(tmp_path):
    """An X display of Xvfb's for the desktop viewer, which renders with Mesa's software Vulkan (lavapipe)."""
    missing = [what for what, ok in (("xvfb", shutil.which("Xvfb")),
                                      ("mesa-vulkan-drivers", glob.glob("/usr/share/vulkan/icd.d/lvp_icd*.json")))
               if not ok]
    if missing:
        if os.environ.get("CI"):
            pytest.fail(f"not on CI: {', '.join(missing)} (.ci/run installs Debian's xvfb and mesa-vulkan-drivers)")
        pytest.skip(f"needs Debian's {' and '.join(missing)} (.ci/run installs them)")
    read, write = os.pipe()
    screen = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
                              pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as displayfd:
        display = displayfd.readline().strip()  # Xvfb writes the display it took once it is ready
    runtime = tmp_path / "xdg-runtime"
    runtime.mkdir(mode=0o700)
    try:
        assert display, "Xvfb did not start"
        yield {**os.environ, "DISPLAY": f":{display}", "XDG_RUNTIME_DIR": str(runtime)}
    finally:
        screen.terminate()
        screen.wait(timeout=20)


@pytest.mark.browser
def test_the_desktop_viewer_spawned_for_a_replay_renders_it(virtual_screen, tmp_path, lane):
    from gcs_logs import offset_circle_log

    port = lane.port()
    log = offset_circle_log(tmp_path / "circle.tlog", offset=(0.3, -0.3, 0.1), duration_s=8.0)
    printed = tmp_path / "view.out"  # a file, not a pipe: the viewer inherits it and outlives the command
    with printed.open("w") as out:
        view = subprocess.run([sys.executable, "-m", "gcs_tools", "view", str(log), "--spawn", "--grpc-port",
                               str(port)], env=virtual_screen, stdout=out, stderr=subprocess.STDOUT, timeout=120)
    # The replay is sent and the command ends; the viewer, a process of its own, keeps it.
    assert view.returncode == 0 and "view: vehicle" in printed.read_text(), printed.read_text()[-3000:]
    assert f"Listening for gRPC connections on 127.0.0.1:{port}" in printed.read_text() and only_on_loopback(port)
    # A client of the running viewer (it ends with the virtual screen: Viewer.quit() stops only viewers it spawned).
    viewer = rerun.Viewer.connect(f"rerun+http://127.0.0.1:{port}/proxy")
    shot = tmp_path / "desktop.png"
    entities = {e.entity_path for e in viewer.get_recording_schema(paths_only=True).entities}
    assert {"/world/vehicle_1/body", "/plots/vehicle_1/position/x/reference"} <= entities, sorted(entities)[:20]
    state = viewer.get_state()
    assert state.recordings[0].current_timeline == "vehicle_time"
    assert {v.view_class for v in state.views} >= {"3D", "TimeSeries"}
    viewer.save_screenshot(str(shot))  # what its window shows, rendered by the viewer itself
    # The flown path (orange) in the 3D view's left part, the reference (green) in the plots' part.
    assert colour_fraction(shot, TRUTH_RGB, box=(0.0, 0.05, 0.4, 0.95), tolerance=30) > 0.0005, shot
    assert colour_fraction(shot, REFERENCE_RGB, box=(0.4, 0.05, 1.0, 0.95), tolerance=30) > 0.0005, shot


@pytest.mark.browser
def test_with_the_web_viewer_too_the_desktop_viewer_takes_the_next_port(virtual_screen, tmp_path, lane):
    from gcs_logs import offset_circle_log

    web, grpc = lane.port(), lane.ports(2)
    log = offset_circle_log(tmp_path / "circle.tlog", duration_s=2.0)
    printed = tmp_path / "view.out"
    with printed.open("w") as out:
        view = subprocess.run([sys.executable, "-m", "gcs_tools", "view", str(log), "--spawn", "--web", "--port",
                               str(web), "--grpc-port", str(grpc), "--duration", "2"], env=virtual_screen, stdout=out,
                              stderr=subprocess.STDOUT, timeout=120)
    assert view.returncode == 0, printed.read_text()[-3000:]
    assert f"Listening for gRPC connections on 127.0.0.1:{grpc + 1}" in printed.read_text()
    assert f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy" in printed.read_text()
    viewer = rerun.Viewer.connect(f"rerun+http://127.0.0.1:{grpc + 1}/proxy")
    entities = {e.entity_path for e in viewer.get_recording_schema(paths_only=True).entities}
    assert "/world/vehicle_1/body" in entities, sorted(entities)[:20]
