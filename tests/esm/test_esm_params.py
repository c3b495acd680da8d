"""The strict YAML loader of vehicles and surfaces."""
import pytest

from esm.common.errors import ConfigError
from esm.params import load_surface, load_vehicle, VEHICLE_DIR


def test_reference_car_is_the_spec_car(vehicle):
    assert (vehicle.mass_kg, vehicle.yaw_inertia_kgm2, vehicle.lf_m, vehicle.lr_m, vehicle.cog_height_m) == \
        (1294.0, 1294.0, 1.283, 1.307, 0.589)
    assert (vehicle.length_m, vehicle.width_m, vehicle.delta_max_rad, vehicle.lam_min, vehicle.lam_max) == \
        (4.5, 2.0, 0.6, -0.5, 1.5)
    assert (vehicle.v_min_mps, vehicle.v_max_mps) == (1.0, 30.0)


def test_gravel_is_the_spec_surface(gravel):
    assert (gravel.B, gravel.C, gravel.D, gravel.E) == (1.5289, 1.0901, 0.6, -0.95084)


@pytest.mark.parametrize("name", ["asphalt", "wet_asphalt", "snow"])
def test_other_surfaces_cite_a_source(name):
    s = load_surface(name)
    assert s.name == name and len(s.source) > 20


def _car_yaml(tmp_path, edit):
    text = (VEHICLE_DIR / "reference_car.yaml").read_text()
    p = tmp_path / "car.yaml"
    p.write_text(edit(text))
    return p


def test_missing_field_named_with_unit(tmp_path):
    p = _car_yaml(tmp_path, lambda t: t.replace("mass_kg: 1294.0\n", ""))
    with pytest.raises(ConfigError, match=r"car\.yaml: missing field 'mass_kg' \[kg\]"):
        load_vehicle(p)


def test_misspelled_field_lists_allowed(tmp_path):
    p = _car_yaml(tmp_path, lambda t: t.replace("mass_kg:", "mass_kgs:"))
    with pytest.raises(ConfigError, match=r"unknown field\(s\) mass_kgs; allowed fields: name, mass_kg"):
        load_vehicle(p)


def test_bad_value_rejected(tmp_path):
    p = _car_yaml(tmp_path, lambda t: t.replace("mass_kg: 1294.0", "mass_kg: -3"))
    with pytest.raises(ConfigError, match=r"field 'mass_kg' \[kg\] must be > 0, got -3"):
        load_vehicle(p)
    p = _car_yaml(tmp_path, lambda t: t.replace("mass_kg: 1294.0", "mass_kg: heavy"))
    with pytest.raises(ConfigError, match="must be a number"):
        load_vehicle(p)
    p = _car_yaml(tmp_path, lambda t: t.replace("v_max_mps: 30.0", "v_max_mps: 0.5"))
    with pytest.raises(ConfigError, match="'v_min_mps'"):
        load_vehicle(p)


def test_unknown_name_lists_shipped():
    with pytest.raises(ConfigError, match="unknown vehicle 'nope'; shipped vehicles: reference_car"):
        load_vehicle("nope")
    with pytest.raises(ConfigError, match="gravel"):
        load_surface("mud")


def test_not_a_mapping(tmp_path):
    p = tmp_path / "x.yaml"
    p.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_vehicle(p)


def test_a_key_given_twice_is_an_error_naming_both_lines(tmp_path):
    """PyYAML alone keeps the last of two equal keys; the loader refuses
    them, in a nested mapping too, naming the key and both lines."""
    from esm.common.strict_yaml import read_yaml_mapping

    p = tmp_path / "x.yaml"
    p.write_text("a: 1\nb:\n  c: 2\n  d: 3\n  c: 4\n")
    with pytest.raises(ConfigError, match=r"x.yaml: key 'c' is given twice \(lines 3 and 5\)"):
        read_yaml_mapping(p)
    p.write_text("a: 1\nb:\n  c: 2\n  d: 3\n")
    assert read_yaml_mapping(p) == {"a": 1, "b": {"c": 2, "d": 3}}
