"""The model-mismatch plants of planner/plants (the mismatch sweep): each is
the lagged plant with one thing changed, by the stated factor of nominal,
and its truth car or surface file is the nominal one with that one key
changed. They are packaged with the wheel."""
import dataclasses
import fnmatch
import tomllib
from pathlib import Path

import pytest

from esm.common.strict_yaml import read_yaml_mapping
from esm.params import load_surface, load_vehicle
from planner.plant import PLANT_DIR, dead_time_steps, load_plant

ROOT = Path(__file__).resolve().parents[2]

#: plant -> (where the change is: "surface", "vehicle" or "plant"; the key; factor of the nominal value)
MISMATCH = {
    "mismatch_D_m15": ("surface", "D", 0.85),
    "mismatch_D_m10": ("surface", "D", 0.90),
    "mismatch_D_p10": ("surface", "D", 1.10),
    "mismatch_D_p15": ("surface", "D", 1.15),
    "mismatch_mass_p10": ("vehicle", "mass_kg", 1.10),
    "mismatch_inertia_m15": ("vehicle", "yaw_inertia_kgm2", 0.85),
    "mismatch_inertia_p15": ("vehicle", "yaw_inertia_kgm2", 1.15),
    "mismatch_lags_x2": ("plant", ("steer_tau_s", "slip_tau_s"), 2.0),
    "mismatch_dead_time_100ms": ("plant", ("dead_time_s",), 5.0),
}


@pytest.mark.parametrize("name", sorted(MISMATCH))
def test_mismatch_plant_changes_one_thing_by_its_factor(name):
    where, key, factor = MISMATCH[name]
    plant, lagged = load_plant(name), load_plant("lagged")
    car, gravel = load_vehicle("reference_car"), load_surface("gravel")
    assert plant.name == name and not plant.is_perfect_for(car, gravel)
    if where == "plant":
        for k in key:
            assert getattr(plant, k) == pytest.approx(factor * getattr(lagged, k), rel=1e-12)
        same = dataclasses.replace(lagged, name=plant.name, file=plant.file, **{k: getattr(plant, k) for k in key})
        assert plant == same
        return
    truth, nominal = (plant.surface, gravel) if where == "surface" else (plant.vehicle, car)
    assert getattr(truth, key) == pytest.approx(factor * getattr(nominal, key), rel=1e-12)
    # the truth file is the nominal one with that key (and its name) changed
    extra = {"source": truth.source} if where == "surface" else {}
    assert truth == dataclasses.replace(nominal, name=truth.name, **extra, **{key: getattr(truth, key)})
    assert truth.name != nominal.name
    assert Path(getattr(plant, f"{where}_file")).parent == PLANT_DIR / "truth"
    # everything else is the lagged plant's
    other = "vehicle" if where == "surface" else "surface"
    assert getattr(plant, other) == getattr(lagged, other)
    same = dataclasses.replace(lagged, name=plant.name, file=plant.file,
                               **{where: truth, f"{where}_file": getattr(plant, f"{where}_file")})
    assert plant == same


def test_dead_time_is_whole_control_steps():
    assert dead_time_steps(load_plant("mismatch_dead_time_100ms"), 0.02) == 5
    assert load_plant("mismatch_dead_time_100ms").dead_time_s == 0.1


@pytest.mark.parametrize("name", sorted(MISMATCH))
def test_mismatch_files_layer_on_lagged_and_are_commented(name):
    path = PLANT_DIR / f"{name}.yaml"
    data = read_yaml_mapping(path)
    assert next(iter(data)) == "base" and data["base"] == "lagged"
    assert len(data) <= 3                               # base and the one or two keys changed
    assert path.read_text().lstrip().startswith("#")


def test_plant_files_are_package_data():
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["planner"]
    files = [p.relative_to(ROOT / "planner").as_posix() for p in PLANT_DIR.rglob("*.yaml")]
    assert any(f.startswith("plants/truth/") for f in files)
    missing = [f for f in files if not any(fnmatch.fnmatch(f, pat) and f.count("/") == pat.count("/")
                                           for pat in patterns)]
    assert not missing, f"not in the wheel's package data: {missing}"
