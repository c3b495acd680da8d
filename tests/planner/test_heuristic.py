"""The progress bounds of the heuristic against hand computations: the
top-speed bound, and the corner-speed envelope on a straight and before a
corner."""
import math

import numpy as np
import pytest

from esm.limits import longitudinal_limits
from planner.heuristic import EnvelopeBound, TopSpeedBound, top_speed_distance_m
from planner.road import load_road, road_from_segments, straight_road

TS, K_MAX = 0.8, 3
HALF_WIDTH = 5.0


@pytest.fixture(scope="module")
def limits(manifold):
    return longitudinal_limits(manifold.vehicle, manifold.surface)


def _envelope(road, manifold, limits, **kw):
    veh = manifold.vehicle
    return EnvelopeBound(road, manifold, limits.accel_max_mps2, limits.brake_max_mps2, veh.v_max_mps,
                         veh.width_m, TS, K_MAX, **kw)


def test_top_speed_distance_by_hand():
    # From 10 m/s at 2 m/s^2 up to 20 m/s: 5 s accelerating (75 m), then 3 s at 20 m/s (60 m).
    assert top_speed_distance_m(np.array([10.0]), 8.0, 2.0, 20.0)[0] == pytest.approx(135.0, abs=1e-12)
    # Not reaching v_max: v0 t + a t^2 / 2.
    assert top_speed_distance_m(np.array([10.0]), 2.0, 2.0, 20.0)[0] == pytest.approx(24.0, abs=1e-12)
    # Above v_max it is held at v_max.
    assert top_speed_distance_m(np.array([25.0]), 2.0, 2.0, 20.0)[0] == pytest.approx(40.0, abs=1e-12)
    bound = TopSpeedBound(2.0, 20.0, 0.5)
    assert bound.distance(0.0, 10.0, 4)[()] == pytest.approx(10.0 * 2.0 + 4.0, abs=1e-12)


def test_envelope_on_a_straight_is_the_top_speed_bound(manifold, limits):
    road = straight_road(300.0, 2 * HALF_WIDTH)
    env = _envelope(road, manifold, limits)
    v_max = manifold.vehicle.v_max_mps
    assert np.all(env.v_env == v_max)
    assert np.all(env.envelope_mps(np.linspace(0.0, 300.0, 31)) == v_max)
    a = limits.accel_max_mps2
    s = np.array([0.0, 50.0, 120.0])
    for k in range(1, K_MAX + 1):
        for v in (0.0, 10.0, 20.5, v_max):          # on the table's speed grid (0.5 m/s)
            exact = top_speed_distance_m(np.full(3, v), k * TS, a, v_max)
            # Trapezoid integration at 0.05 s: exact but for the step that reaches v_max.
            assert env.distance(s, np.full(3, v), k) == pytest.approx(exact, abs=0.5 * a * 0.05 ** 2)
        # Between grid speeds, linear interpolation of a distance quadratic in v0.
        exact = top_speed_distance_m(np.full(3, 12.3), k * TS, a, v_max)
        assert env.distance(s, np.full(3, 12.3), k) == pytest.approx(exact, abs=0.5 ** 2 / (8 * a) + 0.01)
    assert np.all(env.overspeed_mps(s, np.full(3, v_max)) == 0.0)


@pytest.mark.parametrize("width_share", [0.0, 1.0])
def test_envelope_before_a_corner_is_the_braking_parabola(manifold, limits, width_share):
    radius = 30.0
    # The arc starts at s = 100.5 m, between two table stations (1 m apart,
    # from -200 m); with a 1 m window the curvature average covers
    # [s - 1, s + 1], so s = 102 m is the first station with the full 1/R.
    road = road_from_segments("corner", [{"straight": {"length_m": 100.5}},
                                         {"arc": {"radius_m": radius, "angle_deg": 180.0, "direction": "left"}},
                                         {"straight": {"length_m": 100.0}}],
                              closed=False, width_left_m=HALF_WIDTH, width_right_m=HALF_WIDTH)
    env = _envelope(road, manifold, limits, window_m=1.0, width_share=width_share)
    veh = manifold.vehicle
    usable = 2 * HALF_WIDTH - veh.width_m
    radii, v_top = manifold.steady_top_speed()
    v_c = float(np.interp(radius + width_share * usable, radii, v_top))
    assert 5.0 < v_c < veh.v_max_mps
    # On the arc: the ESM's steady top speed at the (widened) radius.
    s_arc = 100.5 + radius * math.pi * np.array([0.3, 0.5, 0.7])
    assert env.envelope_mps(s_arc) == pytest.approx(np.full(3, v_c), rel=1e-9)
    # Before it: the braking parabola from the first full-curvature station.
    s_c, b = 102.0, limits.brake_max_mps2
    s = np.arange(70.0, 101.0, 1.0)
    parabola = np.sqrt(v_c ** 2 + 2.0 * b * (s_c - s))
    assert np.all(parabola < veh.v_max_mps)
    assert env.envelope_mps(s) == pytest.approx(parabola, rel=1e-9)
    # Far before it: the top speed; the parabola meets it where v_max^2 = v_c^2 + 2 b (s_c - s).
    s_meet = s_c - (veh.v_max_mps ** 2 - v_c ** 2) / (2.0 * b)
    far = np.arange(-20.0, np.floor(s_meet) - 1.0, 5.0)
    assert np.all(env.envelope_mps(far) == veh.v_max_mps)
    # Overspeed: what exceeds the envelope at the station.
    assert env.overspeed_mps(np.array([90.0]), np.array([parabola[20] + 1.5]))[0] == pytest.approx(1.5, rel=1e-9)


def test_line_geometry_on_a_ring_and_a_straight():
    """A line 3 m inside a ring of radius 50 m (closed, one 360 deg left
    arc) has curvature 1/47 1/m and advances the centreline 50/47 m per
    metre driven; a line at a constant offset on a straight has curvature 0
    and advances it 1 m per metre."""
    from planner.heuristic import line_geometry

    ring = road_from_segments("ring", [{"arc": {"radius_m": 50.0, "angle_deg": 360.0, "direction": "left"}}],
                              closed=True, width_left_m=5.0, width_right_m=5.0)
    s_line = np.linspace(0.0, ring.length_m, 157, endpoint=False)
    s = np.linspace(-ring.length_m, 2 * ring.length_m, 301)
    kap, gain = line_geometry(ring, s_line, np.full(len(s_line), 3.0), s)
    np.testing.assert_allclose(kap, 1.0 / 47.0, rtol=2e-3)
    np.testing.assert_allclose(gain, 50.0 / 47.0, rtol=2e-3)
    road = straight_road(200.0, 10.0)
    s_line = np.linspace(0.0, road.finish_s_m, 101)
    kap, gain = line_geometry(road, s_line, np.full(len(s_line), -2.0), np.linspace(0.0, road.finish_s_m, 50))
    np.testing.assert_allclose(kap, 0.0, atol=1e-9)
    np.testing.assert_allclose(gain, 1.0, rtol=1e-9)


def test_the_envelope_on_the_line_keeps_the_larger_radius_and_the_lines_progress(manifold, vehicle, gravel):
    """``costs.envelope_on_line``: the corner radius is the larger of the
    line's and the centreline's plus the usable width. On the U-turn's
    hairpin the second is larger everywhere, so the corner-speed cap is the
    centreline envelope's, but the progress bound counts the line's
    centreline progress per metre driven (the line runs inside the arc) and
    is longer there. On mixed_circuit the line straightens kinks, and the
    cap is higher there and nowhere lower."""
    from planner.config import load_planner_config
    from planner.search import Planner

    cfg = load_planner_config()
    line_cfg = cfg.replace(costs={"envelope_on_line": True})
    road = load_road("uturn")
    plain = Planner(manifold, road, vehicle, gravel, cfg).envelope_bound
    on_line = Planner(manifold, road, vehicle, gravel, line_cfg).envelope_bound
    np.testing.assert_array_equal(on_line.v_cap, plain.v_cap)
    s = np.linspace(0.0, road.finish_s_m, 200)
    d_plain, d_line = plain.distance(s, np.full(len(s), 10.0), 8), on_line.distance(s, np.full(len(s), 10.0), 8)
    assert np.max(d_line - d_plain) > 1.0
    road = load_road("mixed_circuit")
    plain = Planner(manifold, road, vehicle, gravel, cfg).envelope_bound
    on_line = Planner(manifold, road, vehicle, gravel, line_cfg).envelope_bound
    assert np.all(on_line.v_cap >= plain.v_cap) and np.max(on_line.v_cap - plain.v_cap) > 1.0


def test_the_line_envelope_can_be_kept_to_the_heuristic(manifold, vehicle, gravel):
    """``costs.envelope_line_scope: heuristic``: the search's envelope (the
    overspeed term, the prunes, the terminal checks) stays the centreline
    one, bit for bit, and only the heuristic's progress bound is the line's."""
    from planner.config import load_planner_config
    from planner.search import Planner

    road = load_road("uturn")
    cfg = load_planner_config()
    plain = Planner(manifold, road, vehicle, gravel, cfg)
    everywhere = Planner(manifold, road, vehicle, gravel, cfg.replace(costs={"envelope_on_line": True}))
    scoped = Planner(manifold, road, vehicle, gravel,
                     cfg.replace(costs={"envelope_on_line": True, "envelope_line_scope": "heuristic"}))
    assert plain.distance_bound is plain.envelope_bound and everywhere.distance_bound is everywhere.envelope_bound
    np.testing.assert_array_equal(scoped.envelope_bound.v_env, plain.envelope_bound.v_env)
    np.testing.assert_array_equal(scoped.distance_bound._table, everywhere.envelope_bound._table)
    s, v = np.linspace(0.0, road.finish_s_m, 50), np.full(50, 10.0)
    # the heuristic: the line's progress bound with the centreline's overspeed term
    np.testing.assert_allclose(scoped.heuristic_m(s, v, 2) - _overspeed(plain, s, v),
                               everywhere.heuristic_m(s, v, 2) - _overspeed(everywhere, s, v), rtol=0, atol=1e-9)
    assert np.max(np.abs(scoped.heuristic_m(s, v, 2) - plain.heuristic_m(s, v, 2))) > 0.1


def _overspeed(planner, s, v):
    from planner.costs import overspeed_cost_m

    return overspeed_cost_m(planner.envelope_bound.overspeed_mps(s, v), planner.active_costs)


def test_the_drift_braking_envelope_brakes_at_the_tables_rate_where_the_road_curves(manifold, limits):
    from esm.limits import drift_braking_cached
    # A 60 m arc running into a 15 m one: on the wide arc before the tight one
    # the car brakes while it corners at v^2 / 60.
    road = road_from_segments("spiral", [{"straight": {"length_m": 50.5}},
                                         {"arc": {"radius_m": 60.0, "angle_deg": 90.0, "direction": "left"}},
                                         {"arc": {"radius_m": 15.0, "angle_deg": 120.0, "direction": "left"}},
                                         {"straight": {"length_m": 100.0}}],
                              closed=False, width_left_m=HALF_WIDTH, width_right_m=HALF_WIDTH)
    table = drift_braking_cached(manifold.vehicle, manifold.surface)
    plain = _envelope(road, manifold, limits, window_m=1.0, width_share=0.0)
    drift = _envelope(road, manifold, limits, window_m=1.0, width_share=0.0, drift_braking=table)
    s = np.arange(0.0, road.length_m, 1.0)
    e0, e1 = plain.envelope_mps(s), drift.envelope_mps(s)
    # the same corner speeds, never below the plain envelope, and well above it on the wide arc
    np.testing.assert_array_equal(drift.v_cap, plain.v_cap)
    assert np.all(e1 >= e0)
    wide = (s > 52.0) & (s < 50.5 + 60.0 * math.pi / 2 - 2.0)
    assert np.max((e1 - e0)[wide]) > 2.0
    # Where the drift envelope brakes on the wide arc, v^2 falls by 2 b per metre with
    # b = max(rear braking, the table at the lateral acceleration v^2 / R of the next station).
    st = drift._s
    i = np.where((st > 52.0) & (st < 50.5 + 60.0 * math.pi / 2 - 2.0))[0][:-1]
    braking = drift.v_env[i] < drift.v_cap[i] - 1e-9
    assert braking.sum() > 10
    i = i[braking]
    v_next = drift.v_env[i + 1]
    b = np.maximum(limits.brake_max_mps2, table.at(v_next ** 2 / 60.0))
    np.testing.assert_allclose(drift.v_env[i] ** 2 - v_next ** 2, 2.0 * b * 1.0, rtol=1e-6)
    # On the straight before the arcs (no curve) it brakes at the rear axle's rate.
    j = np.where((st > 0.0) & (st < 49.0))[0]
    j = j[drift.v_env[j] < drift.v_cap[j] - 1e-9]
    if len(j):
        np.testing.assert_allclose(drift.v_env[j] ** 2 - drift.v_env[j + 1] ** 2, 2.0 * limits.brake_max_mps2,
                                   rtol=1e-6)
