"""Sensor calibration with PX4's [cal] STATUSTEXT protocol (QGC's SensorsComponentController and MAVSDK's
calibration plugin parse it), on sim time, from the sensors' own measurements."""

import numpy as np
import pytest
from autopilot_helpers import new_autopilot, run_for

from sitl.autopilot.calibration import SIDE_ROTATIONS, SIDES
from sitl.contract.geodesy import Home
from sitl.link.server import VehicleServer
from sitl.model import failures


def cal_messages(ap, since=0):
    return [m for m in ap.messages[since:] if m.startswith("[cal]")]


def test_the_gyro_calibration_announces_start_progress_and_done_and_sets_the_offsets():
    ap = new_autopilot(2)
    assert ap.calibration.start("gyro") == ""
    assert ap.arm().message == "Arming denied: gyro calibration in progress"
    run_for(ap, 3.0)
    texts = cal_messages(ap)
    assert texts[0] == "[cal] calibration started: 2 gyro" and texts[-1] == "[cal] calibration done: gyro"
    progress = [int(t[len("[cal] progress <"):-1]) for t in texts if t.startswith("[cal] progress")]
    assert progress == sorted(progress) and progress[0] == 0 and progress[-1] == 100 and len(progress) > 10
    p = ap.params
    offsets = np.array([p.cal_gyro_x_off, p.cal_gyro_y_off, p.cal_gyro_z_off])
    std = ap.vehicle.config.noise.rate_std_rad_s
    assert np.all(offsets != 0.0) and np.all(np.abs(offsets) < 5 * std / np.sqrt(400))  # the noise's mean
    assert ap.arm().accepted


def test_a_failed_gyro_shows_in_its_calibration():
    ap = new_autopilot(2)
    ap.vehicle.inject_failure(failures.U_GYRO, failures.TYPE_WRONG)  # 200 rad/s off
    run_for(ap, 0.1)
    ap.calibration.start("gyro")
    run_for(ap, 3.0)
    assert ap.params.cal_gyro_x_off == pytest.approx(failures.WRONG_OFFSET[7], abs=1.0)


def test_the_accelerometer_is_turned_onto_each_side_in_turn_and_its_offsets_and_scales_are_set():
    ap = new_autopilot(3)
    ap.calibration.start("accel")
    run_for(ap, 8.0)
    texts = cal_messages(ap)
    assert "[cal] pending: " + " ".join(SIDES) in texts
    for side in SIDES:
        detected = texts.index(f"[cal] {side} orientation detected")
        assert texts.index(f"[cal] {side} side done, rotate to a different side") > detected
    assert texts[-1] == "[cal] calibration done: accel"
    p = ap.params
    assert [p.cal_acc_x_scale, p.cal_acc_y_scale, p.cal_acc_z_scale] == pytest.approx([1.0] * 3, abs=0.01)
    assert [p.cal_acc_x_off, p.cal_acc_y_off, p.cal_acc_z_off] == pytest.approx([0.0] * 3, abs=0.2)
    for side, rotation in SIDE_ROTATIONS.items():  # each a proper rotation, gravity on its own axis
        assert np.allclose(rotation @ rotation.T, np.eye(3)) and np.linalg.det(rotation) == pytest.approx(1.0)
        assert np.count_nonzero(rotation @ np.array([0.0, 0.0, -1.0])) == 1, side


def test_level_horizon_and_magnetometer_and_a_cancel():
    ap = new_autopilot(4)
    ap.calibration.start("level")
    run_for(ap, 3.0)
    assert cal_messages(ap)[-1] == "[cal] calibration done: level"
    assert abs(ap.params.board_x_off_deg) < 0.5 and abs(ap.params.board_y_off_deg) < 0.5
    ap.calibration.start("mag")
    run_for(ap, 8.0)
    assert cal_messages(ap)[-1] == "[cal] calibration done: mag"
    p = ap.params
    assert [p.cal_mag_x_scale, p.cal_mag_y_scale, p.cal_mag_z_scale] == pytest.approx([1.0] * 3, abs=0.05)
    ap.calibration.start("gyro")
    run_for(ap, 0.5)
    before = ap.params.cal_gyro_x_off
    ap.calibration.cancel()
    run_for(ap, 3.0)
    assert cal_messages(ap)[-1] == "[cal] calibration cancelled" and ap.params.cal_gyro_x_off == before


def test_the_command_takes_pxs_parameters_and_refuses_when_armed():
    from pymavlink.dialects.v20 import common as mavlink
    from test_streams import RecordingLink

    ap = new_autopilot(5)
    link = RecordingLink()
    server = VehicleServer(ap, [link], 1, Home())

    def command(*params):
        msg = mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_PREFLIGHT_CALIBRATION, 0, *params)
        msg.pack(mavlink.MAVLink(None, srcSystem=255, srcComponent=190))
        link.sent.clear()
        server.receiver.dispatch(msg, link, ("127.0.0.1", 14550))
        (ack,) = link.of_type("COMMAND_ACK")
        return ack.result

    assert command(0, 0, 0, 0, 2, 0, 0) == mavlink.MAV_RESULT_ACCEPTED and ap.calibration.kind == "level"
    assert command(1, 0, 0, 0, 0, 0, 0) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED  # one at a time
    assert command(0, 0, 0, 0, 0, 0, 0) == mavlink.MAV_RESULT_ACCEPTED and not ap.calibration.active  # cancel
    assert command(0, 0, 1, 0, 0, 0, 0) == mavlink.MAV_RESULT_UNSUPPORTED  # the barometer: nothing to do
    assert ap.arm().accepted
    assert command(1, 0, 0, 0, 0, 0, 0) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED  # armed
