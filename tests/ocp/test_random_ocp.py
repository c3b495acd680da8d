"""The minimum-time OCP on random tracks: a solve ends with Ipopt's success,
or with a status and advice for the user, never with an exception; an
optimum is no faster than the lap at top speed along the shortest line the
road allows, and starts and ends where it was asked to.

OCP solves take seconds, so the examples are few and deterministic here."""
from __future__ import annotations

import math

import numpy as np

from hypothesis import HealthCheck, given, settings

from ocp.optimize import solve
from ocp.scenario import scenario_problem
from planner.road import random_tracks as rt
from strategies import tracks

SOLVES = settings(max_examples=1, derandomize=True, deadline=None, database=None,
                  suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])


@SOLVES
@given(case=tracks("closed", small=True))
def test_ocp_on_a_random_closed_track_succeeds_or_advises(case):
    road = rt.load_case(case)
    s0 = case.s0_share * road.length_m
    problem = scenario_problem(road, s0_m=s0)
    res = solve(problem)
    assert res.status
    if not res.success:
        assert res.advice, res.status            # a failed solve tells the user what to try
        return
    # Physical bound: a line within d of the centreline advances ds along it
    # for at least (1 - |kappa| |d|) ds of its own length, so no lap is shorter
    # than L - w_max * (integral of |kappa| ds), nor faster than that at v_max.
    vmax = problem.vehicle.v_max_mps
    grid = np.linspace(0.0, road.length_m, 4001)
    w_max = float(max(np.max(road.w_left(grid)), np.max(road.w_right(grid))))
    turning = float(np.trapezoid(np.abs(road.kappa(grid)), grid))
    shortest = road.length_m - w_max * turning
    assert res.min_time_s >= shortest / vmax
    assert math.isfinite(res.min_time_s) and res.min_time_s < 10.0 * road.length_m / 5.0
    s = res.trajectory.s_m
    assert abs(s[0] - s0) < 1e-6 and abs(s[-1] - (s0 + road.length_m)) < 1e-6
