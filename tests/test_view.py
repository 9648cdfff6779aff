"""`bicopter-gcs view`: a replayed log becomes a Rerun recording whose entities and sample counts are the log's,
read back with Rerun's own reader; the drawing's numbers; clear errors for what the view cannot use."""

import math
import socket
import struct
import subprocess
import sys

import numpy as np
import pytest
from gcs_logs import SYSID, offset_circle_log
from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.logs.flightlog import TRUTH_ESTIMATOR, load_flight, vehicle_row
from gcs_tools.logs.logger import decode_zenoh
from gcs_tools.view.scene import FRAME_HZ, THRUST_M_PER_N, Airframe
from gcs_tools.view.viewer import ViewSettings, run_view
from sitl.contract.layout import rotor_thrust_vectors
from sitl.contract.offboard import euler_to_quaternion
from sitl.contract.zenoh_keys import BATTERY_FORMAT, WIND_FORMAT

rerun = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402 - only with the view extra

V = f"vehicle_{SYSID}"


def read_back(path):
    """{entity path: (rows, {column name: values})} of the samples (static data left out) of a .rrd, through
    Rerun's reader."""
    out = {}
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        rows, columns = out.get(chunk.entity_path, (0, {}))
        columns = dict(columns)
        for name in batch.schema.names:
            columns.setdefault(name, []).extend(batch.column(name).to_pylist())
        out[chunk.entity_path] = (rows + chunk.num_rows, columns)
    return out


def test_a_replayed_log_gives_a_recording_with_the_logs_entities_and_sample_counts(tmp_path):
    wind = lambda t: (3.0, -1.0, 0.2)  # noqa: E731
    log = offset_circle_log(tmp_path / "circle.tlog", estimate_offset=(0.05, 0.0, -0.02), wind=wind, battery=True)
    flight = load_flight(log)
    out = tmp_path / "circle.rrd"
    summary = run_view(ViewSettings(log=log, save=out), say=lambda _line: None)
    assert summary.samples[SYSID] == sum(len(s) for s in flight.series.values())
    got = read_back(out)
    counts = {path: rows for path, (rows, _) in got.items()}
    n_truth, n_estimate, n_inputs = len(flight.truth), len(flight.estimate), len(flight.inputs)
    for axis in "xyz":
        assert counts[f"/plots/{V}/position/{axis}/truth"] == n_truth
        assert counts[f"/plots/{V}/position/{axis}/estimate"] == n_estimate
        assert counts[f"/plots/{V}/position/{axis}/reference"] == len(flight.reference)
        assert counts[f"/plots/{V}/estimator_error/{axis}"] == n_estimate
    for axis in ("roll", "pitch", "yaw"):
        assert counts[f"/plots/{V}/attitude/{axis}/truth"] == n_truth
        assert counts[f"/plots/{V}/attitude/{axis}/estimate"] == len(flight.attitude)
    for k in range(1, 5):
        assert counts[f"/plots/{V}/inputs/u{k}/applied"] == counts[f"/plots/{V}/inputs/u{k}/commanded"] == n_inputs
    assert counts[f"/plots/{V}/saturation/saturated"] == n_inputs
    assert counts[f"/world/{V}/body"] == n_truth
    assert counts[f"/world/{V}/body/rotor_right/thrust"] == counts[f"/world/{V}/body/rotor_left/thrust"] == n_inputs
    assert counts[f"/world/{V}/estimate"] == n_estimate + len(flight.attitude)  # positions, then attitudes
    assert len(flight.wind) > 300 and counts[f"/plots/{V}/wind/n"] == len(flight.wind)
    assert len(flight.battery) > 300 and counts[f"/plots/{V}/battery/voltage_v"] == len(flight.battery)
    # The paths are redrawn FRAME_HZ a second of vehicle time, from the first truth sample to the last.
    t0, t1 = flight.truth.t_s[0], flight.truth.t_s[-1]
    frames = math.floor(t1 * FRAME_HZ + 1e-6) - math.ceil(t0 * FRAME_HZ - 1e-6) + 1
    for path in ("truth", "estimate", "reference"):
        assert counts[f"/world/{V}/path/{path}"] == frames
    # The values are the log's: the estimator error is the estimate's offset, the wind and battery as logged.
    _, error = got[f"/plots/{V}/estimator_error/x"]
    error_x = np.array([v[0] for v in error["Scalars:scalars"]])
    circle = (flight.estimate.t_s >= 1.0) & (flight.estimate.t_s < 9.0 - 1e-9)  # offset only while on the circle
    assert circle.sum() == 400 and np.allclose(np.sort(error_x), np.sort(np.where(circle, 0.05, 0.0)), atol=1e-5)
    _, north = got[f"/plots/{V}/wind/n"]
    assert np.allclose([v[0] for v in north["Scalars:scalars"]], 3.0)
    _, volts = got[f"/plots/{V}/battery/voltage_v"]
    assert np.allclose([v[0] for v in volts["Scalars:scalars"]], flight.battery.column("voltage_v"))
    _, body = got[f"/world/{V}/body"]
    truth_xyz = flight.truth.values[:, :3]
    assert np.allclose(np.array([v[0] for v in body["Transform3D:translation"]]), truth_xyz, atol=1e-5)
    # Events: the mode changes, each once.
    _, events = got[f"/events/{V}"]
    texts = [v[0] for v in events["TextLog:text"]]
    assert texts == ["HOLD, disarmed", "OFFBOARD, armed", "LAND, disarmed"]


def test_the_thrust_arrows_are_each_rotors_thrust_vector_tilted_by_its_servo(tmp_path):
    # u = (7.3, 0, 0, 0) in the synthetic log: each rotor lifts 3.65 N straight up (-z).
    log = offset_circle_log(tmp_path / "c.tlog", duration_s=1.0)
    out = tmp_path / "c.rrd"
    run_view(ViewSettings(log=log, save=out), say=lambda _line: None)
    got = read_back(out)
    _, thrust = got[f"/world/{V}/body/rotor_right/thrust"]
    vectors = np.array([v[0] for v in thrust["Arrows3D:vectors"]])
    assert np.allclose(vectors, [0.0, 0.0, -THRUST_M_PER_N * 3.65], atol=1e-6)
    _, rotor = got[f"/world/{V}/body/rotor_right"]
    assert np.allclose(np.array([v[0] for v in rotor["Transform3D:translation"]]), [0.0, 0.225, -0.042], atol=1e-6)
    # A tilted rotor: u3 = 2 N of horizontal force on both rotors tilts each by atan2(1, 3.65).
    vr, hr, vl, hl = rotor_thrust_vectors(7.3, 0.0, 2.0, 0.0)
    assert (vr, hr, vl, hl) == (3.65, 1.0, 3.65, 1.0)
    assert math.isclose(math.atan2(hr, vr), math.atan2(1.0, 3.65))


def test_the_vehicle_file_sets_the_airframe_and_a_bad_one_is_refused(tmp_path):
    good = tmp_path / "v.toml"
    good.write_text("[vehicle]\narm_length_m = 0.3\n")
    assert Airframe.from_vehicle_file(good) == Airframe(arm_length_m=0.3, rotor_height_m=0.042)
    assert Airframe.from_vehicle_file(None) == Airframe()
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\narm_length_m = nan\n")
    with pytest.raises(ValueError, match="arm_length_m"):
        Airframe.from_vehicle_file(bad)


def run_gcs(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "gcs_tools", "view", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_the_command_refuses_what_it_cannot_use_with_one_line(tmp_path):
    corrupt = tmp_path / "corrupt.tlog"
    corrupt.write_bytes(b"\x00" * 7 + b"not a tlog at all")
    done = run_gcs(str(corrupt), "--save", str(tmp_path / "x.rrd"))
    assert done.returncode == 1 and "Traceback" not in done.stderr and "corrupt.tlog" in done.stderr
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        done = run_gcs(str(offset_circle_log(tmp_path / "c.tlog", duration_s=1.0)), "--web", "--port", str(port))
    assert done.returncode == 1 and f"127.0.0.1:{port}" in done.stderr and "Traceback" not in done.stderr
    done = run_gcs("--port", "70000")
    assert done.returncode == 2 and "1..65535" in done.stderr
    done = run_gcs(str(tmp_path / "c.tlog"), "--zenoh", "tcp/127.0.0.1:7447")
    assert done.returncode == 2 and "not allowed with" in done.stderr
    (tmp_path / "a_directory.rrd").mkdir()
    done = run_gcs(str(tmp_path / "c.tlog"), "--save", str(tmp_path / "a_directory.rrd"))
    assert done.returncode == 1 and "a_directory.rrd" in done.stderr and "Traceback" not in done.stderr
    bad_vehicle = tmp_path / "bad.toml"
    bad_vehicle.write_text("[vehicle\n")
    done = run_gcs(str(tmp_path / "c.tlog"), "--save", str(tmp_path / "y.rrd"), "--vehicle", str(bad_vehicle))
    assert done.returncode == 1 and "bad.toml" in done.stderr and "Traceback" not in done.stderr


def test_the_zenoh_wind_and_battery_keys_decode_as_floats():
    assert decode_zenoh("bicopter/1/wind", struct.pack(WIND_FORMAT, 2.5, 1.0, -2.0, 0.5)) == [2.5, 1.0, -2.0, 0.5]
    battery = [2.5, 11.1, 6.25, 12.5, 0.9875]
    assert decode_zenoh("bicopter/1/battery", struct.pack(BATTERY_FORMAT, *battery)) == battery


def test_hostile_zenoh_samples_are_skipped_and_nan_stays_out_of_the_scene(tmp_path):
    from collections import deque

    from gcs_tools.view.viewer import View
    from sitl.contract.zenoh_keys import INPUT_FORMAT, STATE_FORMAT

    out = tmp_path / "z.rrd"
    view = View(ViewSettings(zenoh=["tcp/127.0.0.1:1"], save=out), say=lambda _line: None)
    state = [0.5, 1.0, 0.0, 2.0, 0.0, -2.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
    queue = deque([
        ("bicopter/7/truth", struct.pack(STATE_FORMAT, *state)),
        ("bicopter/7/truth", struct.pack(STATE_FORMAT, 0.55, *[math.nan] * 12)),  # NaN everywhere
        ("bicopter/7/truth", b"\x01\x02"),                                        # too short
        ("bicopter/x/truth", struct.pack(STATE_FORMAT, *state)),                   # no sysid
        ("bicopter/7/deep/truth", struct.pack(STATE_FORMAT, *state)),              # not our key space
        ("bicopter/7/input", struct.pack(INPUT_FORMAT, 0.5, 7, 0, 0, 0, 8, 0, 0, 0)),
        ("bicopter/7/battery", struct.pack(BATTERY_FORMAT, 0.5, 11.1, 6.25, 12.5, 0.9875)),
        ("bicopter/7/battery", struct.pack(WIND_FORMAT, 0.6, 11.0, 6.0, 13.0)),   # a column short
        ("bicopter/7/status", b"{not json"),
        ("bicopter/7/status", b'{"t_s": 0.5, "mode": "HOLD", "armed": false}'),
        ("bicopter/7/status", b'{"t_s": "soon", "mode": 3}'),
    ])
    from gcs_tools.logs.logger import decode_zenoh

    view._drain_zenoh(queue, decode_zenoh, {})
    view.close()
    assert view.summary.samples == {7: 4}  # two truth samples, one input, one battery
    _, volts = got_battery = read_back(out)["/plots/vehicle_7/battery/voltage_v"]
    assert [v[0] for v in volts["Scalars:scalars"]] == [11.1] and got_battery[0] == 1
    got = read_back(out)
    assert got["/plots/vehicle_7/position/x/truth"][0] == 2
    assert got["/world/vehicle_7/body"][0] == 1  # the NaN sample is a gap in the plots, not a pose
    _, inputs = got["/plots/vehicle_7/saturation/saturated"]
    assert [v[0] for v in inputs["Scalars:scalars"]] == [1.0]  # commanded 8 N, applied 7 N: clipped
    _, events = got["/events/vehicle_7"]
    assert [v[0] for v in events["TextLog:text"]] == ["HOLD, disarmed"]


def test_a_vehicle_clock_that_goes_back_starts_its_paths_afresh(tmp_path):
    from gcs_tools.view.scene import Scene

    rec = rerun.RecordingStream("test", recording_id="restart")
    rec.save(str(tmp_path / "r.rrd"))
    scene = Scene(rec)
    t = np.arange(0.0, 2.0, 0.05)
    truth = np.zeros((len(t), 12))
    scene.send(3, "truth", 100.0 + t, truth)
    scene.advance()
    assert scene.tracks[3].history["truth"].t_s[0] == 100.0
    scene.send(3, "truth", t, truth)
    assert scene.tracks[3].history["truth"].t_s[0] == 0.0 and len(scene.tracks[3].history["truth"]) == len(t)
    scene.advance()
    rec.flush()
    rec.disconnect()
    _, events = read_back(tmp_path / "r.rrd")["/events/vehicle_3"]
    assert [v[0] for v in events["TextLog:text"]] == ["the vehicle's clock went back: a restart"]


def test_a_replayed_missions_waypoints_are_drawn_where_the_mission_puts_them(tmp_path):
    from gcs_logs import HOME, SyntheticLog
    from pymavlink.dialects.v20 import common as mavlink

    from sitl.contract.geodesy import Home
    from sitl.contract.modes import Mode

    log = SyntheticLog(tmp_path / "mission.tlog")
    log.home()
    home = Home(*HOME)
    lat, lon, _ = home.to_global(10.0, -5.0, 0.0)
    items = [(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 3.0), (mavlink.MAV_CMD_NAV_WAYPOINT, round(lat * 1e7),
                                                         round(lon * 1e7), 4.0),
             (mavlink.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 0.0), (mavlink.MAV_CMD_NAV_LAND, 0, 0, 0.0)]
    log.add(mavlink.MAVLink_mission_count_message(SYSID, 1, len(items), 0), 0.0, from_gcs=True)
    for seq, (command, x, y, z) in enumerate(items):
        log.add(mavlink.MAVLink_mission_item_int_message(SYSID, 1, seq, 6, command, 0, 1, 0, 0, 0, 0, x, y, z, 0),
                0.0, from_gcs=True)
    for t in np.arange(0.0, 1.0, 0.02):
        log.sample(t, Mode.MISSION, True, (0, 0, -3), (0, 0, -3))
    log.close()
    out = tmp_path / "mission.rrd"
    run_view(ViewSettings(log=log.path, save=out), say=lambda _line: None)
    chunks = [c for c in RrdReader(out).stream().to_chunks() if c.entity_path == "/world/mission"]
    batch = chunks[0].to_record_batch()
    points = np.array(batch.column("Points3D:positions").to_pylist()[0])
    # Take-off above home, the waypoint 10 m north and 5 m west at 4 m, the landing below it; no speed item.
    assert np.allclose(points, [[0, 0, -3.0], [10.0, -5.0, -4.0], [10.0, -5.0, 0.0]], atol=0.01)
    assert batch.column("Points3D:labels").to_pylist()[0] == ["0", "1", "3"]


@pytest.mark.parametrize("q", [(0.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0), (3.0, 0.0, 0.0, 0.0)])
def test_a_truth_quaternion_that_is_no_rotation_is_a_gap_not_a_level_attitude(q):
    def odometry(q):
        return mavlink.MAVLink_odometry_message(1_000_000, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD,
                                                1.0, 2.0, -3.0, q, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03, [math.nan] * 21,
                                                [math.nan] * 21, 0, TRUTH_ESTIMATOR, 100)

    series, row = vehicle_row(odometry(euler_to_quaternion(0.1, -0.2, 0.3)))
    assert series == "truth" and row[:3] == (1.0, 2.0, -3.0) and np.allclose(row[6:9], (0.1, -0.2, 0.3))
    series, row = vehicle_row(odometry(q))
    assert series == "truth" and row[:3] == (1.0, 2.0, -3.0) and all(math.isnan(a) for a in row[6:9])


def test_a_viewer_that_goes_away_is_said_and_the_recording_file_is_whole(tmp_path, monkeypatch):
    """The one real way a viewer's copy is lost: its gRPC connection fails (window closed, or it could not start).
    Here the view's outputs are a file and a gRPC sink to a port nothing listens on."""
    import gcs_tools.view.viewer as view_module
    from gcs_tools.apps import cli

    with socket.socket() as probe:  # a port free now, nothing listening on it
        probe.bind(("127.0.0.1", 0))
        dead = probe.getsockname()[1]
    log, out = offset_circle_log(tmp_path / "c.tlog", duration_s=2.0), tmp_path / "kept.rrd"
    original_init = view_module.View.__init__

    def with_a_dead_viewer(self, settings, say=print):
        original_init(self, settings, say)
        rerun.set_sinks(rerun.FileSink(str(settings.save)), rerun.GrpcSink(f"rerun+http://127.0.0.1:{dead}/proxy"),
                        recording=self.rec)

    monkeypatch.setattr(view_module.View, "__init__", with_a_dead_viewer)
    monkeypatch.setattr(view_module, "FLUSH_TIMEOUT_S", 2.0)
    summary = run_view(ViewSettings(log=log, save=out), say=lambda *_: None)
    assert summary.viewer_lost is not None and str(dead) in summary.viewer_lost
    assert sum(chunk.num_rows for chunk in RrdReader(out).stream().to_chunks()
               if chunk.entity_path == f"/plots/vehicle_{SYSID}/position/x/truth" and not chunk.is_static) == len(
        load_flight(log).truth.t_s)

    # The command says so on stderr; the exit status is 0 when the recording file holds it all, else 1.
    def lost(settings, say):
        return view_module.ViewSummary(samples={SYSID: 10}, saved=settings.save, viewer_lost="gRPC gone")

    monkeypatch.setattr(view_module, "run_view", lost)
    assert cli.gcs_main(["view", str(log), "--save", str(out)]) == 0
    assert cli.gcs_main(["view", str(log), "--web"]) == 1
