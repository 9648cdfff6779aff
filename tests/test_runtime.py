import numpy as np
import pytest
from lanes import LANE

from sitl.contract.modes import Mode
from sitl.model.config import load_config
from sitl.process.runtime import Sitl, SitlSettings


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


def test_same_timeline_same_flight_at_any_speedup(lane):
    lockstep = fly(0.0, instance=lane.instance(0))
    paced = fly(40.0, instance=lane.instance(1))
    assert lockstep.shape == paced.shape == (3000, 12)
    assert np.array_equal(lockstep, paced)
    assert lockstep[:, 4].min() < -1.9 and abs(lockstep[1990, 0] - 1.0) < 0.1


def test_busy_port_is_a_clear_error(lane):
    instance = lane.instance(2)
    first = Sitl(load_config(), SitlSettings(speedup=0.0, instance=instance, duration_s=0.01, zenoh=False))
    try:
        with pytest.raises(OSError, match=f"cannot bind udp:0.0.0.0:{14580 + instance}"):
            Sitl(load_config(), SitlSettings(speedup=0.0, instance=instance, zenoh=False))
    finally:
        first.shutdown()


def test_the_vehicle_writes_its_run_summary_for_scripts(tmp_path, lane):
    import json
    import subprocess
    import sys

    out = tmp_path / "summary.json"
    instance = str(lane.instance(3))
    done = subprocess.run([sys.executable, "-m", "sitl", "--instance", instance, "--lockstep", "--no-zenoh",
                           "--duration", "2", "--log-level", "error", "--summary", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    summary = json.loads(out.read_text())
    assert summary["sim_s"] == 2.0 and summary["ticks"] == 500  # 250 Hz control (the packaged vehicle file)
    assert summary["wall_s"] > 0 and summary["speedup"] == summary["sim_s"] / summary["wall_s"]
    assert summary["message_faults"] == 0
    bad = subprocess.run([sys.executable, "-m", "sitl", "--instance", instance, "--lockstep", "--no-zenoh",
                          "--duration", "0.1", "--log-level", "error", "--summary",
                          str(tmp_path / "missing" / "s.json")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 1 and "cannot write the summary" in bad.stderr


def fly_in_blocks(max_block_ticks: int) -> tuple[np.ndarray, list[str], list[int]]:
    """Arm and take off, hold, fly an offboard circle from stamped-rate setpoints (every 5 ticks), land; with
    ticks run in blocks (or one by one). Returns the final truth, every frame of the API link decoded (the
    wall-clock unix time of SYSTEM_TIME left out) and the ticks each step ran."""
    import math

    from pymavlink.dialects.v20 import common as mavlink

    import sitl.link.udp as udp
    from sitl.autopilot.commander import Autopilot

    frames, blocks = [], []
    pack = udp.pack_frame
    advance = Autopilot.advance

    def recording_pack(msg, encoder):
        frame = pack(msg, encoder)
        frames.append(frame)
        return frame

    def recording_advance(self, n):
        ran = advance(self, n)
        blocks.append(ran)
        return ran

    udp.pack_frame, Autopilot.advance = recording_pack, recording_advance
    try:
        config = load_config(overrides={"payload": {"attached": True}, "controller": {"estimator": "kalman"}})
        sitl = Sitl(config, SitlSettings(speedup=0.0, instance=LANE.instance(4), duration_s=20.0, zenoh=False, seed=3,
                                         max_block_ticks=max_block_ticks))
        ap = sitl.autopilot
        w = 2 * math.pi / 5

        def setpoint(t):
            return lambda: ap.offboard_setpoint((math.cos(w * t) - 1, math.sin(w * t), -2.0),
                                                (-w * math.sin(w * t), w * math.cos(w * t), 0.0), 0.0,
                                                (-w * w * math.cos(w * t), -w * w * math.sin(w * t), 0.0))
        timeline = {10: lambda: (ap.arm(), ap.takeoff(2.0))}
        timeline.update({k: setpoint((k - 1500) * 0.004) for k in range(1500, 3000, 5)})
        first = timeline[1505]
        timeline[1505] = lambda: (first(), ap.set_mode(Mode.OFFBOARD))
        timeline[3100] = ap.land
        sitl.run(timeline=timeline)
    finally:
        udp.pack_frame, Autopilot.advance = pack, advance
    decoded = []
    for frame in frames:
        msg = mavlink.MAVLink(None).decode(bytearray(frame))
        fields = msg.to_dict()
        if msg.get_type() == "SYSTEM_TIME":
            fields.pop("time_unix_usec")
        decoded.append(repr(fields))  # repr: the NaNs of ODOMETRY's covariance compare equal
    assert ap.messages[-3:] == ["Landing", "Landed", "Disarmed (landed)"]
    return sitl.vehicle.x.copy(), decoded, blocks


def test_blocks_of_ticks_fly_and_report_exactly_as_tick_by_tick():
    x_one, frames_one, blocks_one = fly_in_blocks(1)
    x_blocks, frames_blocks, blocks = fly_in_blocks(256)
    assert set(blocks_one) == {1} and sum(blocks_one) == sum(blocks) == 5000
    assert len(blocks) < len(blocks_one) / 3 and max(blocks) > 10  # blocks were run
    assert np.array_equal(x_one, x_blocks)
    assert len(frames_one) == len(frames_blocks) > 2000 and frames_one == frames_blocks


def test_set_rates_switches_streams_off_and_back_on_and_leaves_the_rest_on_schedule():
    """The fuzz harness's restore sets every rate back at once: a stream switched off and on again must be
    streamed again (a plain update of the rates table left it out of the schedule for good)."""
    import sitl.link.udp as udp

    counts: dict[str, int] = {}
    pack = udp.pack_frame

    def counting_pack(msg, encoder):
        counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
        return pack(msg, encoder)

    sitl = Sitl(load_config(), SitlSettings(speedup=0.0, instance=LANE.instance(5), zenoh=False))
    udp.pack_frame = counting_pack
    try:
        server = sitl.server

        def stream_for(seconds: float) -> dict[str, int]:
            counts.clear()
            for _ in range(round(seconds / sitl.clock.dt_s)):
                sitl.step()
            return dict(counts)

        default = dict(server.scheduler.rates_hz)
        before = stream_for(2.0)
        server.set_rates({"ATTITUDE": 0.0})
        off = stream_for(2.0)
        server.set_rates(default)
        on = stream_for(2.0)
    finally:
        udp.pack_frame = pack
        sitl.shutdown()
    expected = 2.0 * default["ATTITUDE"]  # one frame per message, whatever the links (give or take the edge)
    assert abs(before["ATTITUDE"] - expected) <= 1 and abs(on["ATTITUDE"] - expected) <= 1
    assert "ATTITUDE" not in off
    for counted in (before, off, on):  # unchanged: at its own rate throughout
        assert abs(counted["SYS_STATUS"] - 2.0 * default["SYS_STATUS"]) <= 1
