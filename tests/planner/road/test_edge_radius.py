"""The inside-edge radius near a point (planner.road.edge_radius): known
values on a straight-hairpin-straight road, never larger than the true
nearest-bend value within the reach (the sagitta bound stays safe), and the
search's clearance on a straight no longer paying for a distant hairpin."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from machine_free import machine_free
from planner.primitives import StartKey
from planner.road import road_from_segments
from planner.road.edge_radius import InsideEdgeRadius, inside_edge_points
from planner.search import Planner

#: 150 m straight, a left hairpin of 6 m radius (inside edge 6 - 4 = 2 m),
#: 150 m straight back; 4 m each side.
SEGMENTS = [{"straight": {"length_m": 150.0}}, {"arc": {"radius_m": 6.0, "angle_deg": 180.0, "direction": "left"}},
            {"straight": {"length_m": 150.0}}]
REACH_M = 30.0


@pytest.fixture(scope="module")
def cfg():
    return machine_free()


@pytest.fixture(scope="module")
def hairpin():
    return road_from_segments("hairpin", SEGMENTS, closed=False, width_left_m=4.0, width_right_m=4.0)


def test_the_hairpins_inside_edge_is_its_radius_less_the_width(hairpin):
    x, y, r = inside_edge_points(hairpin)
    curved = np.isfinite(r)
    assert np.allclose(r[curved], 2.0, atol=1e-6)
    # the inside edge of a left hairpin centred at (150, 6) lies 2 m from its centre
    assert np.allclose(np.hypot(x[curved] - 150.0, y[curved] - 6.0), 2.0, atol=1e-3)


def test_local_radius_near_and_far_from_the_hairpin(hairpin):
    er = InsideEdgeRadius(hairpin, REACH_M)
    assert er.global_m == pytest.approx(2.0, abs=1e-6)
    assert er.at(150.0, 0.0) == pytest.approx(2.0, abs=1e-6)        # at the apex
    assert er.at(130.0, 0.0) == pytest.approx(2.0, abs=1e-6)        # 20 m before it: within reach
    assert er.at(40.0, 0.0) == math.inf                             # 110 m before it: no bend near
    assert er.at(1e5, 1e5) == math.inf                              # off the grid: no bend within reach
    floored = InsideEdgeRadius(hairpin, REACH_M, floor_m=3.0)
    assert floored.at(150.0, 0.0) == 3.0 and floored.global_m == 3.0


@pytest.fixture(scope="module")
def hairpin_radius(hairpin):
    """The hairpin road's local radius and its inside-edge points, built once."""
    return InsideEdgeRadius(hairpin, REACH_M), inside_edge_points(hairpin)


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-20.0, 200.0), y=st.floats(-40.0, 50.0))
def test_the_local_radius_is_never_above_a_bend_within_reach(hairpin_radius, x, y):
    er, (ex, ey, r) = hairpin_radius
    dist = np.hypot(ex - x, ey - y)
    within = r[dist <= REACH_M]
    # safe: no larger than any inside edge within the reach ...
    if len(within):
        assert er.at(x, y) <= np.min(within) + 1e-9
    # ... and no smaller than the edges that the cell's square neighbourhood
    # can hold: up to ceil(reach / cell) + 1 cells away in each axis
    far = (math.ceil(REACH_M / er.cell_m) + 1) * er.cell_m * math.sqrt(2.0)
    slack = r[dist <= far + 1e-9]
    assert er.at(x, y) >= (np.min(slack) if len(slack) else math.inf) - 1e-9


def test_bad_reach_is_refused(hairpin):
    with pytest.raises(ValueError, match="reach_m"):
        InsideEdgeRadius(hairpin, -1.0)


def test_a_straight_far_from_the_hairpin_pays_no_sagitta(hairpin, manifold, vehicle, gravel, cfg):
    """Before, the clearance of every child carried chord^2 / (8 R) with R
    the hairpin's inside edge, wherever the child was; now only near it."""
    planner = Planner(manifold, hairpin, vehicle, gravel, cfg)
    batch = planner.library.batch(StartKey(25.0, 0.0, 0.0, 0.0, 0.0))
    assert np.max(batch.chord_m) > 1.0                               # fast children: long chords
    plain = cfg.road.road_margin_m + batch.stray_m
    far = planner.required_clearance_m(batch, 20.0, 0.0)
    near = planner.required_clearance_m(batch, 140.0, 0.0)
    assert np.allclose(far, plain)
    assert np.allclose(near, plain + batch.chord_m ** 2 / 16.0)     # 8 R with R = 2 m
    assert np.allclose(planner.required_clearance_m(batch), near)   # no node: the road's tightest


def test_a_tracked_car_keeps_the_roads_tightest_unless_asked(hairpin, manifold, vehicle, gravel, cfg):
    """``closed_loop.local_sagitta`` (default false): a planner for a tracked
    car keeps the old, global sagitta on the straight; with it, the local one."""
    batch_key = StartKey(25.0, 0.0, 0.0, 0.0, 0.0)
    old = Planner(manifold, hairpin, vehicle, gravel, cfg, tracked=True)
    batch = old.library.batch(batch_key)
    assert not cfg.closed_loop.local_sagitta and not old.local_sagitta
    assert np.allclose(old.required_clearance_m(batch, 20.0, 0.0), old.required_clearance_m(batch))
    new = Planner(manifold, hairpin, vehicle, gravel, cfg.replace(closed_loop={"local_sagitta": True}), tracked=True)
    batch = new.library.batch(batch_key)
    assert np.allclose(new.required_clearance_m(batch, 20.0, 0.0), cfg.road.road_margin_m + batch.stray_m)
