import math

import pytest

from sitl.model.config import (
    ConfigError,
    Payload,
    SimConfig,
    VehicleParams,
    default_config_path,
    load_config,
    with_payload,
)


def test_defaults_are_the_papers_parameter_table(default_config):
    v = default_config.vehicle
    assert (v.mass_kg, v.gravity_m_s2, v.rotor_height_m, v.arm_length_m, v.thrust_coefficient) == (
        0.725, 9.81, 0.042, 0.225, 0.1222)
    assert v.inertia_kg_m2 == (0.116e-3, 0.0408e-3, 0.105e-3)


def test_payload_inertia_reproduces_the_papers_table(default_config):
    payload = default_config.payload
    assert (payload.mass_kg, payload.length_m, payload.width_m, payload.height_m) == (0.2, 0.08, 0.08, 0.08)
    for delta in payload.inertia_kg_m2:
        assert delta == pytest.approx(0.2 / 12 * 2 * 0.08**2)
        assert float(f"{delta:.3g}") == 2.13e-4
    loaded = with_payload(default_config.vehicle, Payload(attached=True))
    totals = [float(f"{i:.3g}") for i in loaded.inertia_kg_m2]
    assert totals == [3.29e-4, 2.54e-4, 3.18e-4]
    assert loaded.mass_kg == pytest.approx(0.925)


def test_payload_offset_adds_parallel_axis_terms():
    base = Payload(attached=True).inertia_kg_m2
    shifted = Payload(attached=True, offset_m=(0.0, 0.0, 0.05)).inertia_kg_m2
    assert shifted[0] == pytest.approx(base[0] + 0.2 * 0.05**2)
    assert shifted[1] == pytest.approx(base[1] + 0.2 * 0.05**2)
    assert shifted[2] == pytest.approx(base[2])


def test_paper_mode_treats_the_payload_as_inertia_only():
    paper = load_config(overrides={"payload": {"attached": True}, "controller": {"mode": "paper"}})
    flight = load_config(overrides={"payload": {"attached": True}})
    assert paper.plant.mass_kg == pytest.approx(0.725)
    assert flight.plant.mass_kg == pytest.approx(0.925)
    assert paper.plant.ixx_kg_m2 == pytest.approx(flight.plant.ixx_kg_m2)
    # ... and flies without drag, as the paper's model has none.
    assert paper.plant.drag_area_m2 == 0.0 and paper.plant_with(None).drag_area_m2 == 0.0
    assert flight.plant.drag_area_m2 == flight.vehicle.drag_area_m2 == 0.01
    assert not paper.battery_flown.enabled and flight.battery_flown.enabled  # no battery in the paper either


def test_user_file_overrides_only_what_it_names(tmp_path):
    path = tmp_path / "v.toml"
    path.write_text("[vehicle]\nmass_kg = 1.5\n[noise]\npreset = 'none'\n")
    config = load_config(path)
    assert config.vehicle.mass_kg == 1.5
    assert config.vehicle.arm_length_m == 0.225
    assert config.noise.sensor_std() == (0.0,) * 12


def test_default_file_is_loadable_as_a_user_file():
    assert load_config(default_config_path()) == load_config()


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("[vehicle]\nmass_kg = -1.0\n", "vehicle.mass_kg"),
        ("[vehicle]\nmass_kg = nan\n", "vehicle.mass_kg"),
        ("[vehicle]\nmass_kgs = 1.0\n", "vehicle.mass_kgs"),
        ("[vehicle]\nmass_kg = 'heavy'\n", "vehicle.mass_kg"),
        ("[timing]\ncontrol_hz = inf\n", "timing.control_hz"),
        ("[payload]\nattached = 1\n", "payload.attached"),
        ("[payload]\noffset_m = [0.0, 0.0]\n", "payload.offset_m"),
        ("[controller]\nmode = 'fast'\n", "controller.mode"),
        ("[controller.paper]\nq_variant = 2.5\n", "controller.paper.q_variant"),
        ("[noise]\nseed = -3\n", "noise.seed"),
        ("[bogus]\nx = 1\n", "bogus"),
    ],
)
def test_bad_values_are_refused_naming_key_and_file(tmp_path, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert key in str(err.value)
    assert str(path) in str(err.value)


def test_rates_must_divide(tmp_path):
    path = tmp_path / "rates.toml"
    path.write_text("[timing]\nphysics_hz = 1000.0\ncontrol_hz = 300.0\n")
    with pytest.raises(ConfigError, match="physics_hz / control_hz"):
        load_config(path)


def test_q_variant_range_is_checked(tmp_path):
    path = tmp_path / "q.toml"
    path.write_text("[controller.paper]\nq_variant = 6\n")
    with pytest.raises(ConfigError, match="q_variant") as err:
        load_config(path)
    assert str(path) in str(err.value)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "absent.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[vehicle\nmass_kg = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(broken)


def test_a_vehicle_file_overrides_the_presets_noise_levels(tmp_path):
    """As the packaged file's comment says: keys in [noise] override the preset's values."""
    path = tmp_path / "v.toml"
    path.write_text("[noise]\npreset = 'none'\nposition_std_m = 0.05\nprocess_accel_std_m_s2 = 0.1\n")
    config = load_config(path)
    assert config.noise.position_std_m == 0.05 and config.noise.process_accel_std_m_s2 == 0.1
    assert config.noise.velocity_std_m_s == 0.0  # the rest from the preset
    path.write_text("[noise]\nposition_std_m = -0.05\n")
    with pytest.raises(ConfigError, match="noise.position_std_m"):
        load_config(path)


def test_noise_presets():
    config = load_config(overrides={"noise": {"preset": "paper"}})
    assert config.noise.sensor_std() == (math.sqrt(10.0),) * 12
    realistic = load_config().noise
    assert realistic.position_std_m >= 0.02 and realistic.velocity_std_m_s >= 0.05
    assert realistic.angle_std_rad >= math.radians(0.5) and realistic.rate_std_rad_s >= math.radians(1.0)


def test_hover_thrust():
    assert VehicleParams().hover_thrust_n == pytest.approx(0.725 * 9.81)


def test_dataclass_defaults_are_the_packaged_file():
    assert load_config() == SimConfig()
