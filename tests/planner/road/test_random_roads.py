"""Properties of random roads (planner.road.random_tracks): the generators
give what they promise, the Frenet round trip holds, the road raster stays
within its derived error bound, and on a figure-eight the hinted projection
stays on its branch through the crossing."""
from __future__ import annotations

import math

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from planner.raster import RoadRaster
from planner.road import load_road, random_tracks as rt
from strategies import figure_eights, tracks

FAST = settings(max_examples=8, derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])


def _stations(road, rng, count):
    lo, hi = (0.0, road.length_m) if road.closed else (-20.0, road.length_m + 20.0)
    s = rng.uniform(lo, hi, count)
    d = rng.uniform(-road.w_right(s), road.w_left(s))
    return s, d


@FAST
@given(case=tracks("closed"))
def test_closed_segment_tracks_close_with_the_drawn_shapes(case):
    road = rt.load_case(case)
    assert road.closed and abs(abs(road.total_turning_rad) - 2 * math.pi) < 1e-9
    assert road.min_radius_m >= rt.RADIUS_RANGE_M[0] - 1e-9
    w_lo, w_hi = road.width_range_m
    assert rt.WIDTH_RANGE_M[0] <= w_lo <= w_hi <= rt.WIDTH_RANGE_M[1] and w_hi - w_lo < 1e-9
    x0, y0 = road.xy(0.0)
    x1, y1 = road.xy(road.length_m)
    assert math.hypot(x1 - x0, y1 - y0) < 1e-9
    assert rt.clearance_ok(road)


@FAST
@given(case=tracks("csv"))
def test_csv_laps_are_smooth_closed_and_as_wide_as_drawn(case):
    road = rt.load_case(case)
    assert road.closed and abs(abs(road.total_turning_rad) - 2 * math.pi) < 1e-6
    assert road.fit_rms_m < 0.051 and road.min_radius_m > 15.0          # the spline's 5 cm target
    w_lo, w_hi = road.width_range_m
    assert rt.WIDTH_RANGE_M[0] - 0.2 <= w_lo <= w_hi <= rt.WIDTH_RANGE_M[1] + 0.2


@FAST
@given(case=tracks("closed") | tracks("open") | tracks("csv"))
def test_frenet_round_trip(case):
    road = rt.load_case(case)
    s, d = _stations(road, np.random.default_rng(0), 2000)
    x, y = road.to_cartesian(s, d)
    for hint in (None, s):
        s2, d2 = road.to_frenet(x, y, s_hint=None if hint is None else road.wrap_s(hint))
        assert np.max(np.abs(road.unwrap_progress(s2, s) - s)) < 1e-6
        assert np.max(np.abs(d2 - d)) < 1e-6


def _d_bound(road, h):
    """The raster's bound on d (tests/planner/test_raster.py derives it):
    h^2 / 8 max(|kappa| g) (1 + 2 h sqrt(2) max(|kappa| g)), g = 1 / (1 -
    kappa d), over the road widened by a cell diagonal."""
    lo, hi = (0.0, road.length_m) if road.closed else (-20.0, road.length_m + 20.0)
    s = np.linspace(lo, hi, int((hi - lo) / 0.05) + 1)
    kap = road.kappa(s)
    grow = h * math.sqrt(2.0)
    d = -(road.w_right(s) + grow)[:, None] + np.linspace(0.0, 1.0, 41)[None, :] * \
        (road.w_left(s) + road.w_right(s) + 2 * grow)[:, None]
    g = 1.0 / (1.0 - kap[:, None] * d)
    assert np.all(g > 0)
    hess = float((np.abs(kap)[:, None] * g).max())
    return h * h / 8.0 * hess * (1.0 + 2.0 * grow * hess)


@settings(FAST, max_examples=3)
@given(case=tracks("closed", small=True) | tracks("open") | tracks("csv", small=True))
def test_raster_within_its_error_bound(case):
    road = rt.load_case(case)
    raster = RoadRaster(road, 0.5)
    bound = _d_bound(road, raster.cell_m)
    assert bound < 1e-2
    s, d = _stations(road, np.random.default_rng(1), 20000)
    x, y = road.to_cartesian(s, d)
    _, d_r, e_r = raster.frenet(x, y)
    s_x, d_x = road.to_frenet(x, y)
    assert np.max(np.abs(d_r - d_x)) <= bound
    if case.suffix == ".yaml":          # constant widths: e = w -+ d near the edges
        near_edge = road.edge_distance(s_x, d_x) < 1.0
        assert np.max(np.abs(e_r - road.edge_distance(s_x, d_x))[near_edge]) <= bound


@settings(FAST, max_examples=3)
@given(case=figure_eights())
def test_figure_eight_projection_keeps_its_branch_at_the_crossing(case):
    road = rt.load_case(case)
    assert road.closed and abs(road.total_turning_rad) < 1e-6          # a figure-eight turns by 0
    # The two passes through the crossing, and the road around them.
    s = np.linspace(0.0, road.length_m, 6000, endpoint=False)
    x, y = road.xy(s)
    near = np.hypot(x, y) < 25.0
    s = s[near]
    for d0 in (-4.9, -3.0, -1.0, 0.5, 2.0, 4.9):
        px, py = road.to_cartesian(s, d0)
        s2, d2 = road.to_frenet(px, py, s_hint=s)
        assert np.max(np.abs(road.unwrap_progress(s2, s) - s)) < 1e-6
        assert np.max(np.abs(d2 - d0)) < 1e-6
        # The footprint rule: a 4 m x 1.8 m car along its branch is on the
        # road all through the crossing. (A car poking out of its branch
        # there is on the other branch's road, and so on the road surface.)
        on = road.footprint_on_road(px, py, road.theta(s), 4.0, 1.8, s_hint=s)
        assert np.all(on) if abs(d0) + 0.9 < 4.5 else not np.all(on)


FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "random"


@pytest.mark.parametrize("name", ["grid_open_26.yaml", "grid_closed_107.yaml", "grid_csv_7.csv"])
def test_regression_lookup_grid_covers_every_sampled_cell(name):
    """Found by the property tests (then by seed: open 26, closed 107, CSV
    7 of random_tracks.NumpyDraw): on these roads the projection's lookup
    grid sampled cells a quarter cell beyond its last column, and the first
    projection raised IndexError (elsewhere such cells aliased cells of the
    next row)."""
    road = load_road(FIXTURES / name)
    s, d = _stations(road, np.random.default_rng(2), 500)
    s2, d2 = road.to_frenet(*road.to_cartesian(s, d))
    assert np.max(np.abs(road.unwrap_progress(s2, s) - s)) < 1e-6 and np.max(np.abs(d2 - d)) < 1e-6
