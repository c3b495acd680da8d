"""Known-answer tests of planner.road.footprint: corners on straights and
arcs 1 cm either side of the edge, margins, shapes, a car across the road,
a car on a straight next to another part of the track."""
from __future__ import annotations

import math

import numpy as np
import pytest

from planner.road import load_road, straight_road

CAR_L, CAR_W = 4.5, 1.8


def test_edge_distance():
    road = straight_road(100.0, 10.0)
    assert np.allclose(road.edge_distance(np.array([10.0, 10.0, 10.0]), np.array([0.0, 4.0, -6.0])),
                       [5.0, 1.0, -1.0])


def test_car_on_centreline_is_on_road():
    for name in ("uturn", "wide_turn", "mixed_circuit"):
        road = load_road(name)
        s = np.linspace(0.0, road.length_m, 200)
        x, y = road.xy(s)
        assert np.all(road.footprint_on_road(x, y, road.theta(s), CAR_L, CAR_W))
        assert np.all(road.footprint_on_road(x, y, road.theta(s), CAR_L, CAR_W, s_hint=s))


def test_lap_started_on_a_straight_stays_on_it_across_the_seam(parallel_straights):
    """The first metres of a lap (and the last ones before the line) on the
    parallel-straights track, with hints on both sides of the seam and from
    the opposite straight: every point projects onto its own straight and a
    centred car is on the road."""
    road = parallel_straights
    L = road.length_m
    s_true = np.linspace(-3.0, 12.0, 31)                  # unwrapped: just before and after the line
    x, y = road.to_cartesian(s_true, np.zeros_like(s_true))
    psi = road.theta(s_true)
    assert np.allclose(y, 0.0, atol=1e-9) and np.allclose(x, s_true, atol=1e-9)
    for hint in (0.0, 0.5, 2.0, -1.0, L - 1.0, L - 1e-9, L, L + 1.0, 50.0 + 12.5 * math.pi + 45.0):
        h = np.full_like(s_true, hint)
        s2, d2 = road.to_frenet(x, y, s_hint=h)
        assert np.all((s2 >= 0.0) & (s2 < L))
        assert np.allclose(road.unwrap_progress(s2, s_true), s_true, atol=1e-9), hint
        assert np.allclose(d2, 0.0, atol=1e-9), hint
        assert np.all(road.footprint_on_road(x, y, psi, CAR_L, CAR_W, s_hint=h)), hint
        _, d_corners = road.footprint_corners_frenet(x, y, psi, CAR_L, CAR_W, s_hint=h)
        assert np.allclose(np.abs(d_corners), CAR_W / 2, atol=1e-9), hint


@pytest.mark.parametrize("side", [+1.0, -1.0])
def test_corner_one_cm_past_the_edge_is_off(side):
    road = straight_road(100.0, 10.0)
    # Heading along the road: the outer corners sit at d = centre +/- W/2.
    for gap, expected in ((+0.01, False), (-0.01, True)):
        d_centre = side * (5.0 - CAR_W / 2 + gap)         # gap > 0: corners 1 cm outside
        ok = road.footprint_on_road(np.array([50.0]), np.array([d_centre]), np.array([0.0]), CAR_L, CAR_W)
        assert bool(ok[0]) is expected
    # Same on a curve: the U-turn's arc, outside edge, car tangent to the road.
    uturn = load_road("uturn")
    s0 = 30.0 + 7.5 * math.pi
    s, d = uturn.footprint_corners_frenet(*uturn.xy(s0), uturn.theta(s0), CAR_L, CAR_W)
    assert s.shape == d.shape == (4,)


def test_corner_on_curved_edge_one_cm():
    """On the U-turn's arc, place the car so that its outermost corner is
    exactly 1 cm beyond / inside the outer edge (found by bisection on the
    CoG offset, independent of the footprint code: corner radius from the
    arc centre)."""
    road = load_road("uturn")
    R, s0 = 15.0, 30.0 + 7.5 * math.pi
    cx, cy = 30.0, 15.0
    th = float(road.theta(s0))
    for gap, expected in ((0.01, False), (-0.01, True)):
        # Outer corners of a tangent car at CoG offset d (right, outside of a left arc):
        # radius = hypot(R - d + W/2, L/2). Want radius = R + 5 + gap.
        target = R + 5.0 + gap
        d = -(math.sqrt(target ** 2 - (CAR_L / 2) ** 2) - CAR_W / 2 - R)
        x, y = road.to_cartesian(s0, d)
        corners_x, corners_y = road.footprint_corners_xy(x, y, th, CAR_L, CAR_W)
        assert np.max(np.hypot(corners_x - cx, corners_y - cy)) == pytest.approx(target, abs=1e-7)
        assert bool(road.footprint_on_road(x, y, th, CAR_L, CAR_W)) is expected


def test_car_across_the_road():
    wide, narrow = straight_road(100.0, 10.0), straight_road(100.0, 3.0)
    x, y, psi = np.array([50.0]), np.array([0.0]), np.array([math.pi / 2])
    assert bool(wide.footprint_on_road(x, y, psi, CAR_L, CAR_W)[0])
    assert not bool(narrow.footprint_on_road(x, y, psi, CAR_L, CAR_W)[0])
    assert bool(narrow.footprint_on_road(x, y, np.array([0.0]), CAR_L, CAR_W)[0])


def test_footprint_margin_and_shapes():
    road = straight_road(100.0, 10.0)
    x = np.full((2, 3), 50.0)
    y = np.full((2, 3), 5.0 - CAR_W / 2 - 0.2)             # 20 cm inside the left edge
    psi = np.zeros((2, 3))
    assert road.footprint_on_road(x, y, psi, CAR_L, CAR_W).shape == (2, 3)
    assert np.all(road.footprint_on_road(x, y, psi, CAR_L, CAR_W, margin_m=0.1))
    assert not np.any(road.footprint_on_road(x, y, psi, CAR_L, CAR_W, margin_m=0.3))
    s, d = road.footprint_corners_frenet(x, y, psi, CAR_L, CAR_W)
    assert s.shape == d.shape == (2, 3, 4)
    assert np.allclose(np.sort(d[0, 0]), np.sort([y[0, 0] + CAR_W / 2] * 2 + [y[0, 0] - CAR_W / 2] * 2))


def test_closed_form_corner_offsets_match_the_projected_corners_in_order():
    """corner_offsets (the OCP's form, in the osculating circle) and the
    projection of footprint_corners_xy use one corner table: on the U-turn's
    straight and arc they agree corner by corner, not just as sets."""
    from planner.road import CORNER_SIGNS, corner_offsets
    road = load_road("uturn")
    rng = np.random.default_rng(7)
    for lo, hi in ((3.0, 27.0), (35.0, 72.0)):                 # first straight, then the arc
        s = rng.uniform(lo, hi, 40)
        n = rng.uniform(-2.5, 2.5, 40)
        xi = rng.uniform(-0.8, 0.8, 40)
        x, y = road.to_cartesian(s, n)
        _, d_proj = road.footprint_corners_frenet(x, y, road.theta(s) + xi, CAR_L, CAR_W, s_hint=s)
        d_form = np.stack(corner_offsets(n, xi, road.kappa(s), CAR_L, CAR_W), axis=-1)
        assert d_form.shape == (40, len(CORNER_SIGNS))
        assert np.allclose(d_form, d_proj, atol=1e-6)
