"""Known-answer tests of planner.road.frenet: geometry of the shipped
tracks, the Frenet round trip, the projection at the seam, at tight corners
and where the track passes close to itself, and s wrapping."""
from __future__ import annotations

import math

import numpy as np
import pytest

from planner.road import Road, load_road, road_from_segments, straight_road

SHARED_CSVS = ["sbmp_circuit", "Norisring", "BrandsHatch", "Oschersleben", "Spa"]


def test_uturn_geometry():
    road = load_road("uturn")
    assert road.name == "uturn" and not road.closed
    assert road.length_m == pytest.approx(60.0 + 15.0 * math.pi, abs=1e-9)
    assert road.finish_s_m == road.length_m
    # Straights have zero curvature, the left arc +1/15.
    assert np.allclose(road.kappa(np.array([1.0, 15.0, 29.0, 80.0, 100.0])), 0.0, atol=1e-12)
    s_arc = 30.0 + np.linspace(1.0, 15.0 * math.pi - 1.0, 50)
    assert np.allclose(road.kappa(s_arc), 1.0 / 15.0, atol=1e-12)
    # End of the arc: 30 m straight done, turned by pi, 30 m up.
    x, y = road.xy(30.0 + 15.0 * math.pi)
    assert (float(x), float(y)) == pytest.approx((30.0, 30.0), abs=1e-9)
    assert float(road.theta(30.0 + 15.0 * math.pi)) == pytest.approx(math.pi, abs=1e-9)
    assert float(road.theta(30.0 + 7.5 * math.pi)) == pytest.approx(math.pi / 2, abs=1e-7)
    x, y = road.xy(road.length_m)
    assert (float(x), float(y)) == pytest.approx((0.0, 30.0), abs=1e-6)
    assert np.allclose(road.w_left(s_arc), 5.0) and np.allclose(road.w_right(s_arc), 5.0)


def test_wide_turn_geometry():
    road = load_road("wide_turn")
    assert road.length_m == pytest.approx(60.0 + 20.0 * math.pi, abs=1e-9)
    assert road.min_radius_m == pytest.approx(40.0, rel=1e-9)
    assert np.allclose(road.kappa(30.0 + np.linspace(1, 60, 9)), 1 / 40.0)


def test_open_road_continues_straight_past_both_ends():
    road = load_road("uturn")
    # Before the start: along -x from the origin.
    x, y = road.xy(np.array([-50.0, -200.0, -400.0]))
    assert np.allclose(x, [-50.0, -200.0, -400.0], atol=1e-6) and np.allclose(y, 0.0, atol=1e-6)
    # After the end: the last straight heads -x at y = 30.
    x, y = road.xy(road.length_m + np.array([10.0, 200.0, 500.0]))
    assert np.allclose(x, [-10.0, -200.0, -500.0], atol=1e-6) and np.allclose(y, 30.0, atol=1e-6)
    assert np.allclose(road.kappa(np.array([-100.0, road.length_m + 100.0])), 0.0)
    # Projection beyond the ends returns s outside [0, L].
    s, d = road.to_frenet(np.array([-120.0, -700.0]), np.array([1.0, 29.0]))
    assert s[0] == pytest.approx(-120.0, abs=1e-6) and d[0] == pytest.approx(1.0, abs=1e-6)
    assert s[1] == pytest.approx(road.length_m + 700.0, abs=1e-6) and d[1] == pytest.approx(1.0, abs=1e-6)


def test_sample_covers_the_road():
    road = load_road("uturn")
    smp = road.sample(0.5)
    assert smp.s_m[0] == 0.0 and smp.s_m[-1] == pytest.approx(road.length_m)
    assert np.all(np.diff(smp.s_m) <= 0.5 + 1e-12)
    n = len(smp.s_m)
    for arr in (smp.x_m, smp.y_m, smp.theta_rad, smp.kappa_1pm, smp.w_left_m, smp.w_right_m):
        assert arr.shape == (n,)
    # Arc length of the sampled polyline matches s.
    assert np.sum(np.hypot(np.diff(smp.x_m), np.diff(smp.y_m))) == pytest.approx(road.length_m, rel=1e-4)


def test_mixed_circuit_closes_and_is_as_designed():
    road = load_road("mixed_circuit")
    assert road.closed
    assert 800.0 <= road.length_m <= 1500.0
    assert road.min_radius_m >= 15.0 - 1e-9
    assert road.total_turning_rad == pytest.approx(2 * math.pi, abs=1e-9)
    x0, y0 = road.xy(0.0)
    x1, y1 = road.xy(road.length_m)
    assert math.hypot(float(x1 - x0), float(y1 - y0)) < 1e-9
    smp = road.sample(0.5)
    k = smp.kappa_1pm
    assert np.any(k > 0) and np.any(k < 0)                        # left and right corners
    radii = 1.0 / np.abs(k[np.abs(k) > 1e-9])
    assert radii.min() >= 15.0 - 1e-9 and radii.max() <= 50.0 + 1e-9
    assert np.allclose(smp.w_left_m + smp.w_right_m, 10.0)
    # s wraps: a second lap is the same road.
    assert np.allclose(road.xy(road.length_m + 123.0), road.xy(123.0), atol=1e-9)


def _round_trip_error(road: Road, use_hint: bool) -> float:
    lo, hi = (0.0, road.length_m) if road.closed else (-30.0, road.length_m + 30.0)
    s = np.linspace(lo, hi, int((hi - lo) / 0.2) + 1)[:, None]
    frac = np.linspace(0.0, 1.0, 21)[None, :]
    d = -road.w_right(s) + frac * (road.w_left(s) + road.w_right(s))
    x, y = road.to_cartesian(s, d)
    s2, d2 = road.to_frenet(x, y, s_hint=(s + 2.5) if use_hint else None)
    ds = road.unwrap_progress(s2, s) - s if road.closed else s2 - s
    return float(max(np.max(np.abs(ds)), np.max(np.abs(d2 - d))))


@pytest.mark.parametrize("name", ["uturn", "wide_turn", "mixed_circuit"])
@pytest.mark.parametrize("use_hint", [False, True])
def test_round_trip_shipped(name, use_hint):
    assert _round_trip_error(load_road(name), use_hint) < 1e-3


@pytest.mark.parametrize("name", SHARED_CSVS)
def test_round_trip_shared_csv(name, shared_csv):
    road = load_road(shared_csv(name))
    assert road.closed and road.name == name
    assert _round_trip_error(road, use_hint=False) < 1e-3
    assert _round_trip_error(road, use_hint=True) < 1e-3


def test_frenet_across_the_seam_of_a_closed_track():
    road = load_road("mixed_circuit")
    L = road.length_m
    s = np.array([L - 0.3, L - 1e-6, 0.0, 1e-6, 0.4, L + 0.2, -0.2])
    d = np.array([3.0, -4.0, 4.5, -2.0, 0.0, 1.0, -1.0])
    x, y = road.to_cartesian(s, d)
    s2, d2 = road.to_frenet(x, y)
    assert np.all((s2 >= 0.0) & (s2 < L))
    assert np.allclose(road.unwrap_progress(s2, s), s, atol=1e-6)
    assert np.allclose(d2, d, atol=1e-6)
    s3, _ = road.to_frenet(x, y, s_hint=s)
    assert np.allclose(road.unwrap_progress(s3, s), s, atol=1e-6)


def test_frenet_near_tight_corner_inside_and_outside():
    road = load_road("uturn")
    s_mid = 30.0 + 7.5 * math.pi                         # apex of the U-turn
    s = s_mid + np.linspace(-3, 3, 13)[:, None]
    d = np.linspace(-4.99, 4.99, 11)[None, :]            # 5 m to the centre of a 15 m arc
    x, y = road.to_cartesian(s, d)
    s2, d2 = road.to_frenet(x, y)
    assert np.allclose(s2, s, atol=1e-7) and np.allclose(d2, d, atol=1e-7)
    # Distance to the arc centre (30, 15) is 15 - d.
    assert np.allclose(np.hypot(x - 30.0, y - 15.0), 15.0 - d, atol=1e-6)


def test_frenet_is_vectorised_over_shapes():
    road = load_road("mixed_circuit")
    x = np.zeros((3, 4, 5)) + 10.0
    y = np.zeros((3, 4, 5)) + 1.0
    s, d = road.to_frenet(x, y)
    assert s.shape == d.shape == (3, 4, 5)
    s0, d0 = road.to_frenet(10.0, 1.0)
    assert np.ndim(s0) == 0 and float(s0) == pytest.approx(10.0) and float(d0) == pytest.approx(1.0)


def test_hint_picks_the_right_branch():
    """A hairpin whose legs are 8 m apart with 1 m of ground between their
    edges: a footprint corner poking 0.7 m off the first leg into that gap is
    nearer to the second leg's centreline (and would look on-road there); the
    hint settles this near-tie (0.4 m apart) for the first leg."""
    road = road_from_segments("hairpin", [{"straight": {"length_m": 40}},
                                          {"arc": {"radius_m": 4, "angle_deg": 180, "direction": "left"}},
                                          {"straight": {"length_m": 40}}],
                              closed=False, width_left_m=3.5, width_right_m=3.5)
    x, y = road.to_cartesian(np.array([20.0]), np.array([4.2]))
    s_global, d_global = road.to_frenet(x, y)
    assert s_global[0] > 40.0 and abs(d_global[0]) == pytest.approx(3.8)   # the other leg
    s_hint, d_hint = road.to_frenet(x, y, s_hint=np.array([19.0]))
    assert s_hint[0] == pytest.approx(20.0, abs=1e-7) and d_hint[0] == pytest.approx(4.2, abs=1e-7)
    assert not road.on_road(s_hint, d_hint)[0]
    # 0.4 m deeper into the gap the point is 4.6 m from the first leg and
    # 3.4 m from the second, 1.2 m nearer (beyond the 0.5 m tie tolerance):
    # the nearest foot point wins over the hint.
    x, y = road.to_cartesian(np.array([20.0]), np.array([4.6]))
    s, d = road.to_frenet(x, y, s_hint=np.array([19.0]))
    assert s[0] > 40.0 and d[0] == pytest.approx(3.4, abs=1e-7)


def test_hint_from_the_opposite_straight_is_ignored(parallel_straights):
    """A point on one straight with a hint taken from the straight 25 m away
    projects onto its own straight (before the fix: d = +25.23 m)."""
    road = parallel_straights
    top0 = 50.0 + 12.5 * math.pi                          # start of the top straight
    x, y = road.to_cartesian(np.array([30.0]), np.array([-0.23]))
    s, d = road.to_frenet(x, y, s_hint=np.array([top0 + 20.0]))     # the point opposite
    assert s[0] == pytest.approx(30.0, abs=1e-9) and d[0] == pytest.approx(-0.23, abs=1e-9)
    # Everywhere across both straights, hints from the other one.
    xs = np.linspace(-45.0, 45.0, 31)[:, None]
    ds = np.linspace(-3.9, 3.9, 9)[None, :]
    s_bot = np.mod(xs + 0.0 * ds, road.length_m)
    s_top = top0 + 50.0 - xs + 0.0 * ds
    for s_true, s_other in ((s_bot, s_top), (s_top, s_bot)):
        px, py = road.to_cartesian(s_true, ds + 0.0 * xs)
        s2, d2 = road.to_frenet(px, py, s_hint=s_other)
        assert np.allclose(road.unwrap_progress(s2, s_true), s_true, atol=1e-9)
        assert np.allclose(d2, ds + 0.0 * xs, atol=1e-9)


def test_wrap_and_unwrap_progress():
    road = load_road("mixed_circuit")
    L = road.length_m
    assert float(road.wrap_s(L + 5.0)) == pytest.approx(5.0)
    assert float(road.wrap_s(-5.0)) == pytest.approx(L - 5.0)
    seq = np.mod(np.linspace(0.0, 2.5 * L, 400), L)
    assert np.allclose(road.unwrap_progress(seq), np.linspace(0.0, 2.5 * L, 400))
    assert float(road.unwrap_progress(3.0, L + 1.0)) == pytest.approx(L + 3.0)
    open_road = load_road("uturn")
    assert float(open_road.wrap_s(500.0)) == 500.0


def test_road_satisfies_the_protocol_the_ocp_uses():
    from planner.road import RoadLike
    for road in (load_road("uturn"), load_road("mixed_circuit"), straight_road(10.0, 4.0)):
        assert isinstance(road, RoadLike)
    assert not isinstance(object(), RoadLike)


@pytest.mark.parametrize("name", ["uturn", "mixed_circuit"])
def test_lateral_profile_is_the_four_lookups_bit_for_bit(name):
    """``Road.lateral_profile`` (one interval lookup) gives kappa, theta,
    w_left and w_right exactly as the four methods do: on an open road
    (past both ends too) and on a closed one (several laps, negative s)."""
    road = load_road(name)
    L = road.length_m
    s = np.concatenate([np.linspace(-30.0, L + 30.0, 2001), [0.0, L, 0.5 * L]])
    if road.closed:
        s = np.concatenate([s, s + 2.0 * L])
    kap, th, wl, wr = road.lateral_profile(s)
    np.testing.assert_array_equal(kap, road.kappa(s))
    np.testing.assert_array_equal(th, road.theta(s))
    np.testing.assert_array_equal(wl, road.w_left(s))
    np.testing.assert_array_equal(wr, road.w_right(s))
    assert np.any(kap != 0.0) and np.all(wl > 0.0)
