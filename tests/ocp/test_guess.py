"""Known-answer tests of the OCP's first guesses (ocp.guess), the module
chain problem -> guess -> mesh -> transcription -> optimize, and the solve's
wall-clock limit, progress and reproducibility."""
from __future__ import annotations

import ast
import dataclasses
import logging
import math
from pathlib import Path

import numpy as np
import pytest

from esm.limits import longitudinal_limits, sliding_brake_limit
from ocp.guess import SteadyStates, centreline_guess, racing_line, profile_guess, speed_profile
from ocp.optimize import scenario, set_blas_threads, solve
from ocp.problem import RoadOnMesh, SpatialState
from ocp.scenario import scenario_problem
from ocp.transcription import transcribe
from planner.road import straight_road
from planner.road.footprint import corner_offsets
from planner.road.segments import road_from_segments

OCP_DIR = Path(__file__).resolve().parents[2] / "ocp"
S = SpatialState


def _straight_then_arc(radius_m: float = 40.0, lead_m: float = 200.0, width_m: float = 10.0):
    return road_from_segments("straight_arc", [{"straight": {"length_m": lead_m}},
                                               {"arc": {"radius_m": radius_m, "angle_deg": 90.0,
                                                        "direction": "left"}},
                                               {"straight": {"length_m": 100.0}}],
                              closed=False, width_left_m=width_m / 2, width_right_m=width_m / 2)


def test_centreline_speed_profile_brakes_where_the_hand_computation_says(vehicle, gravel):
    """Speed up from 12 m/s at 80 % of the traction limit, brake at 80 % of
    the braking limit to sqrt(0.55 g R) at the arc: the braking point is where
    v0^2 + 2 a s = vc^2 + 2 b (s_arc - s)."""
    R, lead = 40.0, 200.0
    road = _straight_then_arc(R, lead)
    s = np.linspace(0.0, lead + R * math.pi / 2, 40001)
    v = speed_profile(s, road.kappa(s), 12.0, vehicle, gravel, 0.55)
    lim = longitudinal_limits(vehicle, gravel)
    a, b = 0.8 * lim.accel_max_mps2, 0.8 * lim.brake_max_mps2
    vc = math.sqrt(0.55 * vehicle.gravity_mps2 * R)
    s_brake = (vc**2 + 2 * b * lead - 12.0**2) / (2 * (a + b))
    assert s[np.argmax(v)] == pytest.approx(s_brake, abs=0.05)
    assert v.max() == pytest.approx(math.sqrt(12.0**2 + 2 * a * s_brake), rel=1e-4)
    in_arc = (s > lead + 1.0) & (s < lead + R * math.pi / 2 - 1.0)
    np.testing.assert_allclose(v[in_arc], vc, rtol=1e-9)


def test_profile_guess_on_a_straight_accelerates_at_its_traction_share(manifold):
    problem = scenario_problem(straight_road(300.0, 10.0), v0_mps=8.0)
    g = profile_guess(problem, SteadyStates(manifold))
    lim = longitudinal_limits(problem.vehicle, problem.surface)
    a = problem.options.guess_accel_share * lim.accel_max_mps2
    np.testing.assert_allclose(g.states[:, S.N], 0.0, atol=1e-4)
    np.testing.assert_allclose(g.states[:, S.BETA], 0.0, atol=1e-9)
    expected = np.minimum(np.sqrt(8.0**2 + 2 * a * g.s_m), problem.vehicle.v_max_mps)
    np.testing.assert_allclose(g.states[:, S.V], expected, rtol=1e-4)


def test_profile_guess_corners_at_the_esm_top_speed_in_a_drift(manifold):
    """In the arc the speed is capped by the ESM's top steady speed at the
    line's own radius (v / r), reaches it at the slowest point, and the side
    slip there is the top-speed equilibrium's: a drift (beta < -0.5 rad in a
    left turn on gravel)."""
    steady = SteadyStates(manifold)
    road = _straight_then_arc(40.0, 200.0)
    problem = scenario_problem(road, v0_mps=12.0)
    g = profile_guess(problem, steady)
    v, r = g.states[:, S.V], g.states[:, S.R]
    kappa_line = r / v
    in_arc = (g.s_m > 200.0) & (g.s_m < 200.0 + 20 * math.pi)
    cap = steady.top_speed(kappa_line)
    assert np.all(v <= np.minimum(cap, problem.vehicle.v_max_mps) * (1 + 1e-9))
    k = np.flatnonzero(in_arc)[np.argmin(v[in_arc])]
    assert v[k] == pytest.approx(cap[k], rel=1e-6)
    # the line cuts the corner: its radius is larger than the centreline's 40 m
    assert 1.0 / kappa_line[k] > 40.0
    assert g.states[k, S.BETA] < -0.5
    assert np.all(np.isfinite(g.states))
    # the guess's own travel time is consistent with its speeds
    assert math.isfinite(g.time_s) and g.time_s > problem.length_m / problem.vehicle.v_max_mps


@pytest.mark.parametrize("track", ["uturn", "sbmp"])
def test_profile_guess_keeps_every_footprint_corner_on_the_road(manifold, shared_dir, track):
    problem = scenario("uturn") if track == "uturn" else \
        scenario(str(shared_dir / "data" / "tracks" / "sbmp_circuit.csv"))
    g = profile_guess(problem, SteadyStates(manifold))
    road = RoadOnMesh(problem.road, problem.options)
    s = g.s_m
    c = np.stack(corner_offsets(g.states[:, S.N], g.states[:, S.XI], road.kappa(s),
                                problem.vehicle.length_m, problem.vehicle.width_m))
    assert np.all(c <= road.w_left(s) + 1e-9) and np.all(c >= -road.w_right(s) - 1e-9)
    assert np.all(np.abs(g.states[:, S.XI] + g.states[:, S.BETA]) < problem.options.max_abs_course_rad)
    np.testing.assert_allclose(g.states[0], problem.start.vector())


def test_line_keeps_to_its_bounds_and_takes_the_inside_of_a_circle():
    """On a closed circle of radius 50 m, 12 m wide: the second differences
    at the centreline's stations are the line's curvature times the square of
    its local spacing, so they are smallest on the inside (rho dtheta^2):
    the line runs at the inner bound (half the car's width plus the margin
    from the edge), the shorter way round."""
    road = road_from_segments("circle", [{"arc": {"radius_m": 50.0, "angle_deg": 360.0, "direction": "left"}}],
                              closed=True, width_left_m=6.0, width_right_m=6.0)
    problem = scenario_problem(road)
    s, n = racing_line(problem)
    bound = 6.0 - 0.5 * problem.vehicle.width_m - problem.options.guess_line_margin_m
    assert n[:2] == pytest.approx([0.0, 0.0])
    assert np.all(n <= bound + 1e-6) and np.all(n >= -bound - 1e-6)
    middle = (s > 0.3 * road.length_m) & (s < 0.7 * road.length_m)
    np.testing.assert_allclose(n[middle], bound, atol=1e-3)


def test_sliding_brake_limit_is_above_the_straight_line_and_below_friction(vehicle, gravel):
    """Sideways the car brakes with both axles' side forces: more than the
    rear-only straight-line limit, never more than the friction limit D g."""
    b_slide = sliding_brake_limit(vehicle, gravel)
    b_straight = longitudinal_limits(vehicle, gravel).brake_max_mps2
    assert b_straight < b_slide <= gravel.D * vehicle.gravity_mps2 + 1e-9
    # a wider side-slip range can only brake harder
    assert b_straight < sliding_brake_limit(vehicle, gravel, beta_max_rad=0.5) <= b_slide


def test_centreline_guess_is_the_one_the_solve_starts_from(uturn_problem_small):
    tr = transcribe(uturn_problem_small)
    w0 = tr.initial_point(centreline_guess(uturn_problem_small))
    blocks = tr.unpack(w0)
    np.testing.assert_allclose(blocks["x"][0], uturn_problem_small.start.vector())
    assert np.all(w0 >= tr.lbx) and np.all(w0 <= tr.ubx)
    # the loads of the guess satisfy the load transfer: the algebraic residuals vanish
    assert np.max(np.abs(tr.loads(w0) - blocks["z"])) < 1e-6 * uturn_problem_small.vehicle.mass_kg * 9.81


@pytest.fixture(scope="module")
def uturn_problem_small():
    return scenario("uturn")


def test_profile_guess_reaches_the_same_uturn_optimum(manifold, uturn_problem_small):
    """Another first guess changes where Ipopt starts, not the problem."""
    assert uturn_problem_small.options.guess == "profile"          # the default
    prof = solve(uturn_problem_small)
    centre = solve(dataclasses.replace(uturn_problem_small,
                                       options=dataclasses.replace(uturn_problem_small.options, guess="centreline")))
    assert centre.success and prof.success
    assert prof.guess == "profile" and centre.guess == "centreline"
    assert prof.min_time_s == pytest.approx(centre.min_time_s, rel=1e-6)


def test_wall_clock_limit_ends_the_solve_with_its_status_and_advice(uturn_problem_small):
    p = dataclasses.replace(uturn_problem_small, ipopt=dataclasses.replace(uturn_problem_small.ipopt,
                                                                           max_wall_time=1e-3))
    res = solve(p)
    assert res.status == "Maximum_WallTime_Exceeded" and not res.success and res.min_time_s is None
    assert "wall-clock" in res.advice


def test_progress_is_logged_with_iteration_objective_and_infeasibility(uturn_problem_small, caplog):
    p = dataclasses.replace(uturn_problem_small, options=dataclasses.replace(uturn_problem_small.options,
                                                                             progress_every_s=1e-9))
    with caplog.at_level(logging.INFO, logger="ocp.optimize"):
        res = solve(p)
    lines = [r.getMessage() for r in caplog.records if "iteration" in r.getMessage() and "objective" in r.getMessage()]
    assert res.success and len(lines) >= res.iterations
    assert "infeasibility" in lines[-1]
    quiet = dataclasses.replace(p, options=dataclasses.replace(p.options, progress_every_s=0.0))
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="ocp.optimize"):
        again = solve(quiet)
    assert not any("objective" in r.getMessage() for r in caplog.records)
    np.testing.assert_array_equal(again.w_opt, res.w_opt)       # the callback changes nothing


def test_one_blas_thread_gives_the_same_iterates_every_run(uturn_problem_small):
    assert set_blas_threads(1)
    a, b = solve(uturn_problem_small), solve(uturn_problem_small)
    assert a.iterations == b.iterations
    np.testing.assert_array_equal(a.w_opt, b.w_opt)


def test_continuation_with_multipliers_reaches_the_same_optimum(uturn_problem_small):
    opts = dataclasses.replace(uturn_problem_small.options, continuation=2)
    p = dataclasses.replace(uturn_problem_small, options=opts)
    primal = solve(p)
    dual = solve(dataclasses.replace(p, options=dataclasses.replace(opts, continuation_duals=True)))
    assert primal.success and dual.success and dual.coarse_intervals == p.n_intervals // 2
    assert dual.min_time_s == pytest.approx(primal.min_time_s, rel=1e-6)
    assert dual.problem["ipopt_resolved"]["ipopt"]["warm_start_init_point"] == "yes"


def _imports(module: str) -> set[str]:
    tree = ast.parse((OCP_DIR / f"{module}.py").read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("ocp."):
            out.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            out.update(a.name.split(".")[1] for a in node.names if a.name.startswith("ocp."))
    return out


def test_the_ocp_modules_import_only_those_before_them():
    """problem -> guess -> mesh -> transcription -> scenario -> optimize:
    each module imports only modules earlier in the chain (and errors)."""
    chain = ["problem", "guess", "mesh", "transcription", "scenario", "optimize"]
    for i, module in enumerate(chain):
        later = set(chain[i:])
        assert not (_imports(module) & later), (module, _imports(module) & later)
