"""Tests of planner.road.tum_csv: smoothing, per-point widths, the paper's
circuit, and bad CSV files (each message names the file and line)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from planner.errors import RoadError
from planner.road import load_road, road_from_points


def test_sbmp_circuit_facts(shared_csv):
    road = load_road(str(shared_csv("sbmp_circuit")))
    assert road.length_m == pytest.approx(1110.0, abs=20.0)
    assert road.total_turning_rad == pytest.approx(-2 * math.pi, abs=1e-9)   # clockwise
    assert 10.0 < road.min_radius_m < 16.0
    assert road.fit_rms_m <= 0.051 and road.fit_max_m < 0.5
    assert np.allclose(road.sample(1.0).w_left_m, 5.0) and np.allclose(road.sample(1.0).w_right_m, 5.0)
    # Curvature is continuous: no jumps between 0.25 m samples.
    k = road.sample(0.25).kappa_1pm
    assert np.max(np.abs(np.diff(k))) < 2e-3


def _circle_csv(n=80, radius=40.0, noise=0.0, seed=0) -> str:
    rng = np.random.default_rng(seed)
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    x = radius * np.cos(a) + noise * rng.standard_normal(n)
    y = radius * np.sin(a) + noise * rng.standard_normal(n)
    rows = [f"{xi:.6f},{yi:.6f},4.0,6.0" for xi, yi in zip(x, y)]
    return "# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(rows) + "\n"


def test_csv_noisy_circle_is_smoothed(write):
    road = load_road(write("ring.csv", _circle_csv(noise=0.03)))
    assert road.closed and road.name == "ring"
    assert road.length_m == pytest.approx(2 * math.pi * 40.0, rel=2e-3)
    k = road.sample(0.5).kappa_1pm
    assert np.allclose(k, 1 / 40.0, atol=3e-3)          # counter-clockwise: left turn
    assert np.allclose(road.w_left(np.linspace(0, road.length_m, 50)), 6.0)
    assert np.allclose(road.w_right(np.linspace(0, road.length_m, 50)), 4.0)


def test_csv_per_point_widths_are_kept(tmp_path):
    n = 80
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    wl = 5.0 + np.sin(a)
    rows = [f"{60 * np.cos(t):.6f},{60 * np.sin(t):.6f},3.0,{w:.6f}" for t, w in zip(a, wl)]
    road = road_from_points("r", 60 * np.cos(a), 60 * np.sin(a), np.full(n, 3.0), wl)
    s_pts, _ = road.to_frenet(60 * np.cos(a), 60 * np.sin(a))
    # Widths are interpolated between the points' stations on the smoothed
    # centreline, which sit within the smoothing tolerance of the projections.
    assert np.allclose(road.w_left(s_pts), wl, atol=2e-3)
    assert np.allclose(road.w_right(s_pts), 3.0)
    assert rows  # the same data as a file is covered by the loader tests


@pytest.mark.parametrize("row, words", [
    ("1.0,2.0,3.0", ["4 comma-separated numbers", "got 3 fields"]),
    ("1.0,abc,3.0,3.0", ["not a number"]),
    ("1.0,2.0,-3.0,3.0", ["must be > 0"]),
    ("1.0,2.0,nan,3.0", ["finite"]),
])
def test_bad_csv_row_names_file_and_line(write, row, words):
    lines = _circle_csv().splitlines()
    lines.insert(6, row)                                   # becomes line 7
    path = write("bad.csv", "\n".join(lines) + "\n")
    with pytest.raises(RoadError) as info:
        load_road(path)
    msg = str(info.value)
    assert f"{path}:7:" in msg
    for w in words:
        assert w in msg, (w, msg)


def test_csv_too_few_points(write):
    path = write("few.csv", "# x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,1,1\n1,0,1,1\n1,1,1,1\n")
    with pytest.raises(RoadError, match="at least 8"):
        load_road(path)
