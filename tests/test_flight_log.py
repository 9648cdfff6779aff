"""The vehicle's ULog flight log: when it records (SDLOG_MODE), what it holds, that pyulog's tools read it,
and that a log that cannot be written stops logging, not the flight."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from autopilot_helpers import new_autopilot
from pyulog import ULog

from sitl.autopilot.parameter_table import ParameterTable
from sitl.contract.flight_log_topics import STATE_FIELDS
from sitl.contract.geodesy import Home
from sitl.contract.layout import X, Z
from sitl.contract.modes import NAV_STATES, Mode
from sitl.logger.flight_log import FRAME_RATE_HZ, FlightLogger
from sitl.logger.topics import TOPICS

HOME = Home()


class LoggedVehicle:
    """An autopilot, its parameter table and a flight logger, stepped as the vehicle process steps them."""

    def __init__(self, log_dir: Path, seed: int = 4, log_mode: int | None = None):
        self.ap = new_autopilot(seed)
        self.params = ParameterTable(self.ap, 1)
        if log_mode is not None:
            self.params.set("SDLOG_MODE", log_mode)
        self.log = FlightLogger(log_dir, HOME)
        self.log.bind(self.ap, self.params)
        self.truth: dict[int, np.ndarray] = {}

    def fly(self, seconds: float) -> None:
        for _ in range(round(seconds / self.ap.vehicle.dt_s)):
            self.ap.tick()
            self.log.update()
            self.truth[round(self.ap.t_s * 1e6)] = self.ap.vehicle.x.copy()

    def flight(self) -> None:
        """Stand, arm, take off, hover, change a parameter, land, stand."""
        self.fly(0.5)
        assert self.ap.arm().accepted
        self.ap.takeoff(3.0)
        self.fly(6.0)
        self.params.set("MPC_XY_CRUISE", 3.0)
        self.ap.land()
        for _ in range(20):
            self.fly(0.5)
            if not self.ap.armed:
                break
        assert not self.ap.armed
        self.fly(0.5)


def test_a_flight_is_logged_from_arming_to_disarming_with_px4s_topics_the_parameters_and_the_messages(tmp_path):
    v = LoggedVehicle(tmp_path)
    v.flight()
    v.log.close()
    (path,) = v.log.written
    assert path.parent.parent == tmp_path and path.suffix == ".ulg" and not list(tmp_path.rglob("*.tmp"))
    ulog = ULog(str(path))
    data = {d.name: d.data for d in ulog.data_list}
    assert set(data) == {t.name for t in TOPICS}
    # From arming to disarming (the ground before and after is not in it), rows at the fastest topic's rate.
    status = data["vehicle_status"]
    assert status["arming_state"][0] == 2 and status["arming_state"][-1] == 1
    assert set(status["nav_state"]) >= {NAV_STATES[Mode.TAKEOFF], NAV_STATES[Mode.LAND]}
    stamps = data["bicopter_truth"]["timestamp"]
    assert np.diff(stamps).max() == round(1e6 / FRAME_RATE_HZ)
    assert stamps[0] >= 0.5e6 and ulog.start_timestamp == stamps[0]
    # The true state at each row is the vehicle's at that instant (float32 in the file).
    for k in (0, len(stamps) // 2, len(stamps) - 1):
        truth = v.truth[int(stamps[k])]
        logged = [data["bicopter_truth"][name][k] for name in STATE_FIELDS]
        assert logged == pytest.approx(truth.astype(np.float32).tolist())
    local = data["vehicle_local_position"]
    # The estimate is stamped with the instant it is for: a control period before the row's, in flight.
    flying = local["timestamp_sample"] != local["timestamp"]
    assert flying.sum() > len(flying) / 2
    assert np.all(local["timestamp"][flying] - local["timestamp_sample"][flying] == round(v.ap.vehicle.dt_s * 1e6))
    assert -local["z"].min() == pytest.approx(3.0, abs=0.3) and local["ref_lat"][0] == HOME.latitude_deg
    assert data["vehicle_global_position"]["alt"].max() == pytest.approx(HOME.altitude_amsl_m + 3.0, abs=0.3)
    q = np.column_stack([data["vehicle_attitude"][f"q[{i}]"] for i in range(4)])
    assert np.linalg.norm(q, axis=1) == pytest.approx(1.0, abs=1e-6)
    assert data["actuator_outputs"]["output[0]"].max() > 1000 and data["actuator_outputs"]["noutputs"][0] == 4
    assert data["sensor_combined"]["accelerometer_m_s2[2]"].mean() == pytest.approx(-9.8, abs=0.5)
    assert data["battery_status"]["voltage_v"].min() > 0
    # Parameters: all of them at the start, the change with its time; the STATUSTEXTs as logged messages.
    assert ulog.initial_parameters["MPC_XY_CRUISE"] == pytest.approx(2.0)
    assert isinstance(ulog.initial_parameters["SDLOG_MODE"], int)
    ((t_us, name, value),) = ulog.changed_parameters
    assert (name, value) == ("MPC_XY_CRUISE", pytest.approx(3.0)) and stamps[0] < t_us < stamps[-1]
    texts = [m.message for m in ulog.logged_messages]
    assert texts[0].startswith("Armed") and "Takeoff complete" in texts and "Landed" in texts
    assert ulog.msg_info_dict["sys_name"] == "bicopter-sitl"


def test_pyulogs_own_tools_read_the_log(tmp_path):
    v = LoggedVehicle(tmp_path / "logs")
    v.flight()
    v.log.close()
    (path,) = v.log.written
    bin_dir = Path(sys.executable).parent
    info = subprocess.run([bin_dir / "ulog_info", str(path)], capture_output=True, text=True, check=True).stdout
    assert "vehicle_local_position" in info and "sys_name: bicopter-sitl" in info
    subprocess.run([bin_dir / "ulog2csv", str(path), "-o", str(tmp_path / "csv")], check=True, capture_output=True)
    truth_csv = next((tmp_path / "csv").glob("*_bicopter_truth_0.csv"))
    table = np.genfromtxt(truth_csv, delimiter=",", names=True)
    assert len(table) == len(ULog(str(path)).get_dataset("bicopter_truth").data["timestamp"])
    assert -table["z"].min() == pytest.approx(3.0, abs=0.3)


@pytest.mark.parametrize(("mode", "logs", "from_boot"), [(-1, 0, False), (1, 1, True), (2, 1, True)])
def test_sdlog_mode_decides_when_a_log_is_recorded(tmp_path, mode, logs, from_boot):
    v = LoggedVehicle(tmp_path, log_mode=mode)
    v.flight()
    if mode == 2:
        assert v.log.recording is not None  # from boot to shutdown: still recording after the landing
    v.log.close()
    assert len(v.log.written) == logs
    if logs:
        status = ULog(str(v.log.written[0])).get_dataset("vehicle_status").data
        assert (status["arming_state"][0] == 1) == from_boot  # from boot: disarmed in its first row
        assert (status["arming_state"][-1] == 1) and status["timestamp"][0] < 0.1e6


def test_a_log_that_cannot_be_written_stops_logging_and_says_so_once_and_the_vehicle_flies_on(tmp_path):
    blocked = tmp_path / "a-file"
    blocked.write_text("not a directory")
    v = LoggedVehicle(blocked / "logs")
    v.flight()
    v.log.close()
    v.fly(0.1)
    assert v.log.written == [] and v.log.failed
    stopped = [m for m in v.ap.messages if m.startswith("Logging stopped")]
    assert len(stopped) == 1
    assert v.ap.arm().accepted  # the vehicle flies on; no second log is tried
    v.ap.takeoff(2.0)
    v.fly(3.0)
    assert -v.ap.vehicle.x[Z] > 1.0 and abs(v.ap.vehicle.x[X]) < 0.5
    assert v.log.recording is None


def test_the_ground_station_reads_the_ulog_as_it_reads_a_tlog_and_scores_it(tmp_path):
    """gcs_tools' load_flight on a .ulg: the same series a .tlog gives, from the vehicle's own topics."""
    from gcs_tools.logs.flightlog import FlightLogError, load_flight
    from sitl.contract.modes import mode_name

    v = LoggedVehicle(tmp_path)
    v.flight()
    v.log.close()
    (path,) = v.log.written
    flight = load_flight(path)
    assert flight.name == path.stem and flight.home == HOME and flight.sysid == 1
    truth = flight.truth
    k = len(truth) // 2
    expected = v.truth[round(truth.t_s[k] * 1e6)][[0, 2, 4, 1, 3, 5, 6, 8, 10, 7, 9, 11]]
    assert truth.values[k] == pytest.approx(expected.astype(np.float32).tolist(), abs=1e-6)
    names = {mode_name(int(c)) for c, armed in flight.modes.values if armed}
    assert {"TAKEOFF", "LAND"} <= names
    assert flight.attitude.values[:, :3] == pytest.approx(flight.truth.values[:, 6:9], abs=0.05)  # the estimate
    assert any(text == "Landed" for _, text in flight.statustexts)
    assert len(flight.estimate) == len(truth) and len(flight.inputs) == len(truth) and len(flight.battery) > 10
    (tmp_path / "broken.ulg").write_bytes(b"ULog\x01\x12 not really")
    with pytest.raises(FlightLogError, match="not a readable ULog"):
        load_flight(tmp_path / "broken.ulg")
