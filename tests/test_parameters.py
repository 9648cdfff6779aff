from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from autopilot_helpers import new_autopilot

from sitl.autopilot.commander import AutopilotParams
from sitl.autopilot.parameter_table import ParameterError, ParameterTable, vehicle_file_defaults
from sitl.contract.mission_items import MAX_SPEED_M_S
from sitl.contract.parameters import PARAMETERS, markdown_table, spec
from sitl.link.param_protocol import decode_value, encode_value
from sitl.model.config import load_config
from sitl.sim.vehicle import Vehicle


@pytest.fixture
def table():
    return ParameterTable(new_autopilot(1), sysid=1)


def test_names_fit_mavlink_and_the_px4_ones_are_there(table):
    names = [p.name for p in table.entries]
    assert len(names) == len(set(names))
    for name in ("MIS_TAKEOFF_ALT", "MPC_XY_CRUISE", "RTL_RETURN_ALT", "NAV_ACC_RAD", "COM_DISARM_LAND",
                 "COM_OF_LOSS_T", "MAV_SYS_ID"):
        assert name in names
    assert any(p.is_integer for p in table.entries)


def test_set_applies_exactly(table):
    assert table.set("MIS_TAKEOFF_ALT", 3.25) == 3.25
    assert table.autopilot.params.takeoff_altitude_m == 3.25


@pytest.mark.parametrize(("name", "value", "integer", "code"), [
    ("MIS_TAKEOFF_ALT", float("nan"), False, ParameterError.VALUE_OUT_OF_RANGE),
    ("MIS_TAKEOFF_ALT", 1e6, False, ParameterError.VALUE_OUT_OF_RANGE),
    ("MIS_TAKEOFF_ALT", 3.0, True, ParameterError.TYPE_MISMATCH),
    ("MAV_SYS_ID", 2.5, True, ParameterError.TYPE_MISMATCH),
    ("NO_SUCH_PARAM", 1.0, False, ParameterError.DOES_NOT_EXIST),
])
def test_refused_writes_keep_the_old_value(table, name, value, integer, code):
    before = table.value(name) if name in table.index else None
    with pytest.raises(ParameterError) as err:
        table.set(name, value, integer)
    assert err.value.code == code
    if before is not None:
        assert table.value(name) == before


def test_weights_redesign_the_gains_live(table):
    vehicle = table.autopilot.vehicle
    k_before = vehicle.controller.K.copy()
    table.set("BIC_TOL_POS", 0.1)
    assert not np.allclose(vehicle.controller.K, k_before)
    assert vehicle.controller.stable and vehicle.config.controller.flight.position_m == 0.1


def test_the_flight_filters_disturbance_settings_redesign_it_live(table):
    from sitl.control.controller import CF_CANCEL

    vehicle = table.autopilot.vehicle
    assert vehicle.controller.flags[CF_CANCEL] == 1 and table.value("BIC_KF_CANCEL") == 1
    table.set("BIC_KF_CANCEL", 0, True)
    assert vehicle.controller.flags[CF_CANCEL] == 0 and vehicle.controller.stable
    m_before = vehicle.controller.observer.M.copy()
    table.set("BIC_KF_TDIST", 50.0)
    assert vehicle.config.controller.flight.model_angular_disturbance_rate_std_rad_s3 == 50.0
    assert not np.allclose(vehicle.controller.observer.M, m_before)
    table.set("BIC_KF_DIST", 1.0)
    assert vehicle.config.controller.flight.model_disturbance_rate_std_m_s3 == 1.0


def test_switching_to_lqr_and_back(table):
    table.set("BIC_LQG", 0, True)
    assert table.autopilot.vehicle.controller.observer is None
    table.set("BIC_LQG", 1, True)
    assert table.autopilot.vehicle.controller.observer is not None


def test_unstabilising_design_is_refused():
    config = load_config(overrides={"controller": {"mode": "paper", "estimator": "none",
                                                   "paper": {"discretisation": "continuous"}}})
    vehicle = Vehicle(load_config(), seed=1)
    assert not vehicle.set_controller(config)
    assert vehicle.config.controller.mode == "flight"


def test_payload_parameter_changes_the_plant(table):
    vehicle = table.autopilot.vehicle
    table.set("BIC_PAYLOAD", 1, True)
    assert vehicle.payload.attached and table.value("BIC_PAYLOAD") == 1
    table.set("BIC_PAYLOAD_KG", 0.5)
    assert vehicle.payload.mass_kg == 0.5


@pytest.mark.parametrize("value", [0, 1, 7, 255, -3, 2**31 - 1])
def test_int32_travels_bytewise(value):
    raw = encode_value(value, True)
    assert decode_value(raw, True) == value
    assert encode_value(2.5, False) == 2.5


def test_paper_mode_q_r_and_observer_noise_are_parameters(table):
    vehicle = table.autopilot.vehicle
    table.set("BIC_PAPER_MODE", 1, True)
    assert vehicle.controller.mode == "paper"
    k5 = vehicle.controller.K.copy()
    table.set("BIC_PAPER_Q", 2, True)
    assert vehicle.config.controller.paper.q_variant == 2 and not np.allclose(vehicle.controller.K, k5)
    table.set("BIC_PAPER_R", 0.01)
    assert vehicle.config.controller.paper.r_weight == 0.01
    table.set("BIC_LQG", 1, True)
    table.set("BIC_PAPER_V", 1.0)
    assert vehicle.controller.observer is not None and vehicle.config.controller.paper.observer_v == 1.0
    table.set("BIC_PAPER_MODE", 0, True)
    assert vehicle.controller.mode == "flight"


def test_noise_levels_reach_the_plant_and_the_filter(table):
    vehicle = table.autopilot.vehicle
    m_before = vehicle.controller.observer.M.copy()
    table.set("BIC_NOISE_POS", 0.1)
    assert vehicle.config.noise.position_std_m == 0.1
    assert vehicle._plant[12] == 0.1  # sensor std of x in the plant row
    assert not np.allclose(vehicle.controller.observer.M, m_before)


def test_payload_size_parameter_uses_the_cube_formula(table):
    table.set("BIC_PAYLOAD", 1, True)
    table.set("BIC_PAYLOAD_SIZE", 0.1)
    payload = table.autopilot.vehicle.payload
    assert payload.inertia_kg_m2[0] == pytest.approx(0.2 / 12 * 2 * 0.1**2)


def test_rates_are_reported_and_read_only(table):
    assert table.value("BIC_PHYS_HZ") == 1000.0 and table.value("BIC_CTRL_HZ") == 250.0
    with pytest.raises(ParameterError) as err:
        table.set("BIC_CTRL_HZ", 500.0)
    assert err.value.code == ParameterError.VALUE_OUT_OF_RANGE
    assert table.set("BIC_CTRL_HZ", 250.0) == 250.0


class RecordingLink:
    """What a ParamService sends, in order (a UdpLink's send)."""

    def __init__(self):
        self.sent = []

    def send(self, msg, addr=None):
        self.sent.append((msg, addr))


def test_hash_check_first_and_a_matching_cache_stops_the_list(table):
    """PX4's _HASH_CHECK: the list request is answered first with the cache hash; the ground station that
    writes it back gets no more of its list (other requesters' lists go on)."""
    from pymavlink.dialects.v20 import common as mavlink

    from sitl.link.param_protocol import ParamService, parameter_hash

    link, broadcasts = RecordingLink(), []
    service = ParamService(table, broadcasts.append)
    qgc, other = ("127.0.0.1", 1), ("127.0.0.1", 2)
    ask = mavlink.MAVLink_param_request_list_message(1, 1)
    service.handle(ask, link, qgc)
    service.handle(ask, link, other)
    first = link.sent[0][0]
    assert first.param_id == "_HASH_CHECK" and first.param_type == mavlink.MAV_PARAM_TYPE_UINT32
    assert first.param_index == 65535 and first.param_count == len(table)
    hash_float = first.param_value
    service.pump()  # one burst for the first requester
    service.handle(mavlink.MAVLink_param_set_message(1, 1, b"_HASH_CHECK", hash_float,
                                                     mavlink.MAV_PARAM_TYPE_UINT32), link, qgc)
    for _ in range(20):
        service.pump()
    to_qgc = [m for m, a in link.sent if a == qgc and m.param_id != "_HASH_CHECK"]
    to_other = [m for m, a in link.sent if a == other and m.param_id != "_HASH_CHECK"]
    assert len(to_qgc) == 20 and len(to_other) == len(table)
    assert broadcasts == []  # writing the hash is not a parameter write: no echo
    # The hash follows the values: it changes when one does.
    before = parameter_hash(table)
    table.set("MIS_TAKEOFF_ALT", 3.25)
    assert parameter_hash(table) != before


def test_the_table_serves_every_declared_parameter_in_the_declared_order(table):
    assert [p.name for p in table.entries] == [s.name for s in PARAMETERS]
    for declared, param in zip(PARAMETERS, table.entries, strict=True):
        assert param.is_integer == declared.integer and param.description == declared.description
        if not declared.read_only:
            assert (param.minimum, param.maximum) == (declared.minimum, declared.maximum)


def test_every_default_is_declared_once_and_lies_in_its_range(table):
    """The autopilot's fields take their defaults from the declarations (a field no parameter names is not
    one), the vehicle file's from the vehicle file; each default, as the table serves it, is in range."""
    bound = {s.binding.split(".", 1)[1]: s for s in PARAMETERS if s.binding.startswith("autopilot.")}
    held = AutopilotParams()
    assert set(bound) == {f.name for f in fields(AutopilotParams)} - {"max_altitude_m"}
    for key, declared in bound.items():
        assert getattr(held, key) == pytest.approx(declared.from_wire(declared.default), rel=1e-12), declared.name
    file_values = vehicle_file_defaults(load_config())
    for declared in PARAMETERS:
        value = table.value(declared.name)
        assert (declared.default is not None) + (declared.name in file_values) <= 1, declared.name  # stated once
        if declared.name in file_values:
            assert value == pytest.approx(file_values[declared.name]), declared.name
        if not declared.read_only:
            assert declared.minimum <= value <= declared.maximum, declared.name


def test_limits_other_rules_share_are_the_parameters_own():
    assert spec("MPC_XY_CRUISE").maximum == MAX_SPEED_M_S
    assert spec("MIS_TAKEOFF_ALT").maximum == AutopilotParams().max_altitude_m == spec("RTL_RETURN_ALT").maximum


def test_a_degree_parameter_is_degrees_on_the_wire_and_radians_inside(table):
    assert table.value("MPC_TILTMAX_AIR") == pytest.approx(35.0)
    assert table.set("MPC_TILTMAX_AIR", 30.0) == pytest.approx(30.0)
    assert table.autopilot.params.tilt_max_rad == pytest.approx(np.radians(30.0))
    assert table.set("SIM_BAT_MIN_PCT", 25.0) == pytest.approx(25.0)
    assert table.autopilot.vehicle.config.battery.min_charge == pytest.approx(0.25)


def test_the_reference_parameter_table_is_the_generated_one():
    text = (Path(__file__).parents[1] / "docs" / "reference" / "parameters.md").read_text()
    block = text.split("<!-- parameters:begin -->\n", 1)[1].split("<!-- parameters:end -->", 1)[0]
    assert block == markdown_table(vehicle_file_defaults(load_config()))
