"""Fixtures of the road tests: the shared CSV tracks, track files written to a
temporary folder, and a closed track with two parallel straights."""
from __future__ import annotations

from pathlib import Path

import pytest

from planner.road import Road, road_from_segments


@pytest.fixture
def shared_csv(shared_dir):
    """Path of a CSV track of the shared data folder by name (skip if absent)."""
    def path(name: str) -> Path:
        p = shared_dir / "data" / "tracks" / f"{name}.csv"
        if not p.is_file():
            pytest.skip(f"{p} is absent")
        return p
    return path


@pytest.fixture
def write(tmp_path):
    """Write a text file into the test's temporary folder; return its path."""
    def write_file(name: str, text: str) -> Path:
        path = tmp_path / name
        path.write_text(text)
        return path
    return write_file


@pytest.fixture(scope="session")
def parallel_straights() -> Road:
    """Closed track whose start lies in the middle of a 100 m straight that
    runs 25 m from the opposite straight (two 180 deg arcs of R 12.5 m),
    8 m wide: the bottom straight is y = 0, x = s (s near 0), the top one
    y = 25, x = 50 - (s - 50 - 12.5 pi)."""
    return road_from_segments("parallel", [{"straight": {"length_m": 50}},
                                           {"arc": {"radius_m": 12.5, "angle_deg": 180, "direction": "left"}},
                                           {"straight": {"length_m": 100}},
                                           {"arc": {"radius_m": 12.5, "angle_deg": 180, "direction": "left"}},
                                           {"straight": {"length_m": 50}}],
                              closed=True, width_left_m=4.0, width_right_m=4.0)
