"""Every shipped data file loads: the planner configs, and the vehicles and
surfaces of the ESM. The folders are globbed, so files added later are
checked too."""
from pathlib import Path

import pytest

from esm.params import load_surface, load_vehicle
from planner.config import load_planner_config

ROOT = Path(__file__).resolve().parents[2]
PLANNER_CONFIGS = sorted((ROOT / "planner" / "configs").glob("*.yaml"))
ESM_DATA = ROOT / "esm" / "data"
LOADERS = {"vehicles": load_vehicle, "surfaces": load_surface}


def _esm_data_files():
    return [pytest.param(LOADERS[folder], path, id=f"{folder}/{path.name}")
            for folder in LOADERS for path in sorted((ESM_DATA / folder).glob("*.yaml"))]


def test_the_known_files_are_found():
    assert {"default", "terminal_viability"} <= {p.stem for p in PLANNER_CONFIGS}
    assert {"reference_car"} <= {p.stem for p in (ESM_DATA / "vehicles").glob("*.yaml")}
    assert {"gravel", "asphalt", "wet_asphalt", "snow"} <= {p.stem for p in (ESM_DATA / "surfaces").glob("*.yaml")}


@pytest.mark.parametrize("path", PLANNER_CONFIGS, ids=lambda p: p.name)
def test_shipped_planner_config_loads(path):
    assert load_planner_config(path) is not None


def test_every_esm_data_file_has_a_loader():
    # a YAML file outside vehicles/ and surfaces/ would go unchecked here
    assert {p.parent.name for p in ESM_DATA.rglob("*.yaml")} <= set(LOADERS)
    assert all(p.parent.parent == ESM_DATA for p in ESM_DATA.rglob("*.yaml"))


@pytest.mark.parametrize("load, path", _esm_data_files())
def test_shipped_vehicle_or_surface_loads_by_path_and_by_name(load, path):
    by_path = load(path)
    assert by_path.name == path.stem
    assert load(path.stem) == by_path
