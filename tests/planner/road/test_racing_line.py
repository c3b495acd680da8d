"""Known answers of the smooth racing line (planner.road.racing_line)."""
import numpy as np
import pytest

from planner.road import load_road, straight_road
from planner.road.obstacles import station_range
from planner.road.racing_line import clear_of_obstacles, road_line
from planner.road.segments import road_from_segments

HALF = 1.5          # half the car's width plus a margin, m


def _ring(radius_m: float, width_m: float):
    return road_from_segments("ring", [{"arc": {"radius_m": radius_m, "angle_deg": 360, "direction": "left"}}],
                              closed=True, width_left_m=0.5 * width_m, width_right_m=0.5 * width_m)


def test_on_a_ring_the_line_is_the_inside_circle():
    """Round a circle the squared second differences are rho dtheta^2 per
    station: least on the smallest radius, so the whole line sits on the
    inside bound, w_left - HALF = 3.5 m left of the centreline."""
    road = _ring(40.0, 10.0)
    s, d = road_line(road, HALF)
    assert s[0] == 0.0 and s[-1] < road.length_m          # once round, the first station not repeated
    assert np.allclose(d, 5.0 - HALF, atol=2e-3)


def test_on_a_straight_the_line_is_straight_and_within_the_bounds():
    road = straight_road(300.0, 8.0)
    s, d = road_line(road, HALF)
    assert np.all(d <= 4.0 - HALF + 1e-12) and np.all(d >= -(4.0 - HALF) - 1e-12)
    second = d[:-2] - 2.0 * d[1:-1] + d[2:]
    assert np.max(np.abs(second)) < 1e-3                   # no curvature to trade: a straight line


def _stadium(first: str):
    straight = {"straight": {"length_m": 60}}
    arc = {"arc": {"radius_m": 25, "angle_deg": 180, "direction": "left"}}
    pieces = [straight, arc, straight, arc] if first == "straight" else [arc, straight, arc, straight]
    return road_from_segments("stadium", pieces, closed=True, width_left_m=5.0, width_right_m=5.0)


def test_a_closed_line_does_not_depend_on_where_the_lap_starts():
    """The second differences wrap on a closed road, so the start line
    leaves no seam: the same stadium (two 60 m straights, two half circles
    of 25 m) started at a straight or at an arc gives the same line, and it
    apexes each arc on the inside bound."""
    a, b = _stadium("straight"), _stadium("arc")
    s_a, d_a = road_line(a, HALF)
    s_b, d_b = road_line(b, HALF)
    # station s on the arc-first loop is station s + 60 m on the straight-first one
    d_shift = np.interp(np.mod(s_b + 60.0, a.length_m), s_a, d_a, period=a.length_m)
    # (to OSQP's tolerance 1e-4 on an objective that is nearly flat along the
    # straights: 0.08 m measured)
    assert np.max(np.abs(d_b - d_shift)) < 0.12
    assert np.max(d_a) == pytest.approx(5.0 - HALF, abs=1e-3)


def test_where_the_road_is_too_narrow_for_the_margins_the_line_keeps_to_the_middle():
    """A 2.5 m road leaves no room for 1.5 m on each side: the line runs
    down the middle (the car, 2 m wide, still fits)."""
    s, d = road_line(straight_road(100.0, 2.5), HALF)
    assert np.allclose(d, 0.0, atol=1e-9)


def test_the_line_says_nothing_near_an_obstacle():
    """The line ignores obstacles, so its guidance stops costs.obstacle_reach_m
    before an obstacle's station range and resumes as far after it (here the
    U-turn's cone), and covers the whole of a road without obstacles."""
    road = load_road("uturn_cone")
    (cone,) = road.obstacles
    lo, hi = station_range(cone, road)
    s = np.linspace(0.0, road.finish_s_m, 500)
    clear = clear_of_obstacles(road, s, 25.0)
    assert not np.any(clear[(s >= lo - 25.0) & (s <= hi + 25.0)])
    assert np.all(clear[(s < lo - 25.0 - 1e-9) | (s > hi + 25.0 + 1e-9)])
    assert np.all(clear_of_obstacles(load_road("uturn"), s, 25.0))


def test_near_an_obstacle_across_a_closed_roads_start_line_the_window_wraps():
    """A cone of radius 0.5 m at s = 2 m of a ring: with a reach of 10 m
    the guidance stops from s = L - 8.5 m round to s = 12.5 m."""
    from planner.road.obstacles import Circle
    road = _ring(40.0, 10.0)
    L = road.length_m
    x, y = road.to_cartesian(2.0, 0.0)
    road.obstacles = (Circle(x_m=float(x), y_m=float(y), radius_m=0.5),)
    s = np.linspace(0.0, L, 400, endpoint=False)
    clear = clear_of_obstacles(road, s, 10.0)
    assert not np.any(clear[(s < 12.4) | (s > L - 8.4)])
    assert np.all(clear[(s > 12.6) & (s < L - 8.6)])
