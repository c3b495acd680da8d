"""Shared fixtures: the reference car, gravel, and a manifold built once per
test session in a temporary cache."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from esm.manifold import load_or_build
from esm.params import load_surface, load_vehicle

SHARED = Path(__file__).resolve().parents[1].parent / "shared"


@pytest.fixture(scope="session", autouse=True)
def _private_cache(tmp_path_factory):
    """Compiled rollouts (and anything else cached) go to a temporary
    folder, so that the tests leave no trace in the user's cache."""
    old = os.environ.get("XDG_CACHE_HOME")
    os.environ["XDG_CACHE_HOME"] = str(tmp_path_factory.mktemp("xdg_cache"))
    yield
    if old is None:
        os.environ.pop("XDG_CACHE_HOME", None)
    else:
        os.environ["XDG_CACHE_HOME"] = old


@pytest.fixture(scope="session")
def vehicle():
    return load_vehicle("reference_car")


@pytest.fixture(scope="session")
def gravel():
    return load_surface("gravel")


@pytest.fixture(scope="session")
def manifold(vehicle, gravel, _private_cache):
    """The reference ESM, in the session's private default cache (where
    every library call that loads it by default finds it too)."""
    return load_or_build(vehicle, gravel)


@pytest.fixture(scope="session")
def shared_dir():
    if not SHARED.is_dir():
        pytest.skip("../shared is absent")
    return SHARED
