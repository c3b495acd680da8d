"""The obstacles as gates (planner.road.gates): hand-computed passes and
dooms for a cone on the U-turn's straight, the reach and the stopping rule,
the wrap across a closed road's start line, a wall that is no gate, and the
search using them only where it expands (a plan past a cone keeps clear)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from esm.params import load_surface, load_vehicle
from planner.drive import start_state
from planner.road import Circle, footprint_clearance, load_road
from planner.road.gates import ObstacleGates
from planner.road.obstacles import parse_obstacles
from planner.search import Planner
from machine_free import machine_free

A = 5.886                     # the friction limit D g on gravel [m/s^2]
H, M = 1.0, 0.05              # half the car's width, the margin [m]


def cone_road(s_m=20.0, d_m=0.0, radius_m=0.25, track="uturn"):
    road = load_road(track)
    obs = parse_obstacles("test", [{"circle": {"s_m": s_m, "d_m": d_m, "radius_m": radius_m}}], road)
    return road.with_obstacles(obs)


def gates(road, reach_m=25.0):
    return ObstacleGates(road, H, M, reach_m, A)


def test_a_cone_on_the_centreline_by_hand():
    g = gates(cone_road())
    # Stations over the cone's 0.5 m, each leaving a pass on either side of the 10 m road.
    assert len(g) >= 2 and np.all((g.s_m >= 19.7) & (g.s_m <= 20.3))
    mid = np.argmin(np.abs(g.s_m - 20.0))
    assert g.left_min_m[mid] == pytest.approx(0.25 + H + M, abs=1e-3)
    assert g.right_max_m[mid] == pytest.approx(-(0.25 + H + M), abs=1e-3)
    # 3 m before the cone's middle at 15 m/s: braking flat out it arrives after
    # T = (15 - sqrt(15^2 - 2 A 3)) / A = 0.2085 s and can move A T^2 / 2 = 0.128 m sideways.
    T = (15.0 - math.sqrt(15.0 ** 2 - 2 * A * 3.0)) / A
    assert T == pytest.approx(0.2085, abs=1e-4) and 0.5 * A * T * T == pytest.approx(0.128, abs=1e-3)
    # So from d = 1.0 it reaches 1.128 < 1.3 (doomed), from 1.25 it reaches 1.378 (passes on the left).
    ok = g.passable(np.full(4, 17.0), np.array([0.0, 1.0, 1.25, -1.3]), np.zeros(4), np.full(4, 15.0))
    assert ok.tolist() == [False, False, True, True]
    # Moving sideways at 3 m/s from the centreline it reaches 0.63 + 0.13 m: doomed; at 6 m/s 1.25 + 0.13: it passes.
    ok = g.passable(np.full(2, 17.0), np.zeros(2), np.array([3.0, 6.0]), np.full(2, 15.0))
    assert ok.tolist() == [False, True]


def test_reach_and_stopping_leave_a_child_alone():
    g = gates(cone_road(), reach_m=25.0)
    # 30 m before (beyond the reach), or slow enough to stop first (5^2 < 2 A 3): no bound.
    ok = g.passable(np.array([-10.5, 17.0]), np.zeros(2), np.zeros(2), np.array([15.0, 5.0]))
    assert ok.all()
    # Past the cone's last station: nothing ahead within the reach.
    assert g.passable(np.array([20.3, 25.0]), np.zeros(2), np.zeros(2), np.full(2, 15.0)).all()


def test_the_gate_wraps_across_a_closed_roads_start_line():
    road = cone_road(s_m=2.0, track="mixed_circuit")
    g = gates(road)
    L = road.length_m
    # 3 m before the line, in the first lap and in the second (unwrapped progress).
    s = np.array([L - 1.0, 2 * L - 1.0, L - 1.0])
    ok = g.passable(s, np.array([0.0, 0.0, 2.0]), np.zeros(3), np.full(3, 15.0))
    assert ok.tolist() == [False, False, True]


def test_a_wall_is_no_gate():
    road = load_road("uturn")
    wall = parse_obstacles("test", [{"rectangle": {"s_m": 20.0, "d_m": 0.0, "length_m": 1.0, "width_m": 10.0}}],
                           road)
    assert len(gates(road.with_obstacles(wall))) == 0


@pytest.fixture(scope="module")
def car():
    return load_vehicle(), load_surface()


def test_the_search_drops_doomed_children_and_its_plan_clears_the_cone(manifold, car):
    """A cone on the centreline 25 m ahead of a car at 12 m/s: with the gates
    the search drops children (it generates fewer than without), and the
    plan keeps the margin from the cone at every output sample."""
    veh, sur = car
    road = cone_road(s_m=25.0)
    cfg = machine_free()
    assert cfg.costs.prune_obstacles
    plans = {}
    for on in (True, False):
        c = dataclasses.replace(cfg, costs=dataclasses.replace(cfg.costs, prune_obstacles=on))
        planner = Planner(manifold, road, veh, sur, c)
        assert (planner.obstacle_gates is not None) == on
        plans[on] = planner.plan(start_state(road, 12.0))
    for plan in plans.values():
        assert plan.feasible and plan.tail_safe
        gap = footprint_clearance(road.obstacles, plan.states[:, 0], plan.states[:, 1], plan.states[:, 2],
                                  veh.length_m, veh.width_m)
        assert gap.min() >= 0.05
    assert plans[True].stats.nodes_generated < plans[False].stats.nodes_generated


def test_a_shape_built_by_hand_gets_its_station_range_from_the_road():
    road = cone_road()
    placed, = road.obstacles
    by_hand = Circle(placed.x_m, placed.y_m, placed.radius_m)
    g_hand, g_placed = gates(road.with_obstacles([by_hand])), gates(road)
    np.testing.assert_allclose(g_hand.s_m, g_placed.s_m, atol=0.02)
    np.testing.assert_allclose(g_hand.left_min_m, g_placed.left_min_m, atol=0.02)


def test_an_obstacle_beside_the_road_is_no_gate():
    road = load_road("uturn")
    x, y = (float(c) for c in road.to_cartesian(20.0, 6.5))        # 1.25-1.75 m beyond the left edge
    assert len(gates(road.with_obstacles([Circle(x, y, 0.25)]))) == 0


def test_a_child_already_beside_the_side_line_is_never_dropped():
    """At d = 1.4 (left of the 1.3 m line) and moving right at 8 m/s, braking
    flat out it would be at 1.4 - 8 * 0.2085 + 0.128 = -0.14 m on arrival; but
    it may arrive sooner, still on the left, so it is kept. From d = 1.2 at the
    same speed it can never be left of the line in time, nor right of -1.3:
    doomed."""
    g = gates(cone_road())
    ok = g.passable(np.array([17.0, 17.0]), np.array([1.4, 1.2]), np.array([-8.0, -8.0]), np.full(2, 15.0))
    assert ok.tolist() == [True, False]
