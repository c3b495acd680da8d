"""Obstacles in the minimum-time OCP and in the refinement (issue 21, items 3
and 4): known answers of the shared constraint builder
(planner/road/obstacle_constraints.py), the side choice, the OCP passing a
cone on its chosen side with clearance at and between the nodes, its
assembled derivatives, the obstacle-aware profile guess, and the refinement
keeping clear of a cone it would otherwise drive through.

Short roads and small meshes: every solve here takes a second or two."""
from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

from esm.model import StateIndex
from nlp_derivatives import assert_nlp_derivatives_match
from ocp.errors import OcpError
from ocp.guess import guess_sides, make_guess, obstacle_sides
from ocp.optimize import solve, trajectory_clearance
from ocp.problem import SpatialState
from ocp.scenario import scenario_problem
from ocp.transcription import transcribe
from planner.errors import RoadError
from planner.road import footprint_clearance, load_road, straight_road
from planner.road.obstacle_constraints import (DiscCover, choose_sides, clearance_rows, piece_parameters,
                                               signed_distance)
from planner.road.obstacles import ConvexPiece, parse_obstacles, rectangle_piece_distance
from machine_free import machine_free

S = SpatialState
CONE_S_M = 30.0
CONE_R_M = 0.3


def _road_with(items, length_m: float = 60.0, width_m: float = 8.0):
    road = straight_road(length_m, width_m)
    return road.with_obstacles(parse_obstacles("test", items, road))


def _problem(road, n: int = 20, guess: str = "centreline"):
    p = scenario_problem(road, v0_mps=12.0, n_intervals=n)
    return dataclasses.replace(p, options=dataclasses.replace(p.options, guess=guess, progress_every_s=0.0))


# ------------------------------------------------------------------ the builder

@pytest.mark.parametrize("n_discs", [1, 2, 3, 5, 8])
def test_the_disc_cover_contains_the_rectangle(n_discs):
    cover = DiscCover.of(4.5, 2.0, n_discs)
    rng = np.random.default_rng(n_discs)
    pts = rng.uniform([-2.25, -1.0], [2.25, 1.0], size=(20000, 2))
    edges = np.array([[x, y] for x in np.linspace(-2.25, 2.25, 91) for y in (-1.0, 1.0)]
                     + [[x, y] for x in (-2.25, 2.25) for y in np.linspace(-1.0, 1.0, 41)])
    pts = np.vstack([pts, edges])
    a = np.asarray(cover.offsets_m)
    nearest = np.min(np.hypot(pts[:, :1] - a[None, :], pts[:, 1:]), axis=1)
    assert np.all(nearest <= cover.radius_m + 1e-12)
    # tight: the rectangle's corners lie on the end discs' circles
    assert math.hypot(2.25 - a[-1], 1.0) == pytest.approx(cover.radius_m, abs=1e-12)
    assert cover.reach_m == pytest.approx(a[-1] + cover.radius_m)


def test_signed_distance_is_the_exact_distance_to_a_piece():
    """Outside: the exact Euclidean distance (the planner's closed-form kernel
    with a zero-size box); inside a polygon: minus the distance to its edge."""
    rect = ConvexPiece.convex(np.array([[0.0, 0.0], [3.0, 0.0], [4.0, 2.0], [0.5, 1.5]]))
    disc = ConvexPiece.disc(1.0, -2.0, 0.7)
    px, py, p = ca.SX.sym("px"), ca.SX.sym("py"), ca.SX.sym("p", 5 * 6 + 1)
    f = ca.Function("sd", [px, py, p], [signed_distance(px, py, p, 6)])
    rng = np.random.default_rng(1)
    for piece in (rect, disc):
        par = piece_parameters(piece, 6)                   # padded beyond its own vertices
        pts = rng.uniform(-4, 7, size=(400, 2))
        got = np.array([float(f(x, y, par)) for x, y in pts])
        exact = rectangle_piece_distance(pts[:, 0], pts[:, 1], 0.0, 0.0, 0.0, piece)
        out = exact > 0
        np.testing.assert_allclose(got[out], exact[out], atol=1e-9)
        assert np.all(got[~out] <= 1e-9)
    # inside the polygon: the distance to the nearest edge line, negative
    assert float(f(1.0, 0.5, piece_parameters(rect, 6))) == pytest.approx(-0.5, abs=1e-9)


def test_the_inflated_rows_keep_the_disc_clear_between_the_poses():
    """Two poses 1.2 m apart, driving past a point: where the rows hold, the
    car's discs clear the point along the whole chord, while the ends alone
    would not have told (the rows' inflation is the chord's waist)."""
    cover = DiscCover.of(4.5, 2.0, 5)
    piece = ConvexPiece.disc(0.0, 0.0, 1e-6)
    par = piece_parameters(piece, 1)
    x0, y = ca.SX.sym("x0"), ca.SX.sym("y")
    rows = ca.Function("rows", [x0, y], [ca.vertcat(*clearance_rows([(x0, y, 1.0, 0.0), (x0 + 1.2, y, 1.0, 0.0)],
                                                                   cover, par, 1))])
    a = np.asarray(cover.offsets_m)
    for yy in np.linspace(cover.radius_m, cover.radius_m + 0.3, 31):
        for xx in np.linspace(-4.0, 2.0, 61):
            ok = float(np.min(np.asarray(rows(xx, yy)))) >= 0.0
            along = np.linspace(xx, xx + 1.2, 241)
            centres = along[:, None] + a[None, :]
            dense = float(np.min(np.hypot(centres, yy))) - cover.radius_m
            if ok:
                assert dense >= -1e-12
    # the inflation is what the waist needs: the middle disc's chord passing
    # the point at exactly rho (its dense clearance zero) has its rows at zero
    y_tight = cover.radius_m + 1e-6
    r = np.asarray(rows(-a[2] - 0.6, y_tight)).ravel()
    n = len(a)
    assert r[2] == pytest.approx(0.0, abs=1e-6) and r[n + 2] == pytest.approx(0.0, abs=1e-6)


def test_the_side_comes_from_the_reference_and_the_room():
    road = straight_road(60.0, 8.0)
    obs = parse_obstacles("test", [
        {"circle": {"s_m": 20.0, "d_m": 1.0, "radius_m": 0.3}},
        {"rectangle": {"s_m": 40.0, "d_m": -2.5, "length_m": 4.0, "width_m": 3.0}},   # leaves 0.5 m on the right
        {"circle": {"s_m": 50.0, "d_m": 0.0, "radius_m": 0.3, "side": "left"}},
    ], road)
    cover = DiscCover.of(4.5, 2.0, 5)

    def sides(d_ref):
        return {c.index: (c.side, c.source) for c in
                choose_sides(obs, road, lambda s: np.full(np.shape(s), d_ref), cover, 4.5, 0.05)}

    assert sides(3.0) == {0: ("left", "reference"), 1: ("left", "reference"), 2: ("left", "file")}
    assert sides(-3.5) == {0: ("right", "reference"), 1: ("left", "room"), 2: ("left", "file")}
    assert sides(0.9)[0] == ("right", "reference")         # through the cone, just right of its middle
    assert sides(1.1)[0] == ("left", "reference")
    # a path that is left of the cone at some stations and right at more: the mean decides
    wavy = choose_sides(obs[:1], road, lambda s: np.where(s < 19.9, 3.0, -1.0), cover, 4.5, 0.05)
    assert wavy[0].side == "right" and wavy[0].reference_offset_m < 0
    blocked = parse_obstacles("test", [{"rectangle": {"s_m": 20.0, "d_m": 0.0, "length_m": 2.0,
                                                      "width_m": 5.0}}], road)
    with pytest.raises(RoadError, match="no room on either side"):
        choose_sides(blocked, road, lambda s: np.zeros(np.shape(s)), cover, 4.5, 0.05)
    wrong = parse_obstacles("test", [{"rectangle": {"s_m": 40.0, "d_m": -2.5, "length_m": 4.0, "width_m": 3.0,
                                                    "side": "right"}}], road)
    with pytest.raises(RoadError, match="side 'right' leaves the car no room"):
        choose_sides(wrong, road, lambda s: np.zeros(np.shape(s)), cover, 4.5, 0.05)
    # the OCP says so before any solve
    with pytest.raises(OcpError, match="blocked"):
        obstacle_sides(_problem(road.with_obstacles(blocked)), np.array([0.0, 60.0]), np.zeros(2))


# ------------------------------------------------------------------ the OCP

@pytest.mark.parametrize("cone_d, side", [(0.3, "right"), (-0.3, "left")])
def test_the_ocp_passes_a_cone_on_the_side_of_its_guess(cone_d, side):
    """A cone just off the middle of a straight: the centreline guess is on
    its other side, so the OCP passes there, clear of it at every node and
    between the nodes (the state polynomials resampled 50 times per interval)."""
    road = _road_with([{"circle": {"s_m": CONE_S_M, "d_m": cone_d, "radius_m": CONE_R_M}}])
    problem = _problem(road)
    res = solve(problem)
    assert res.success, res.status
    (info,) = res.obstacles
    assert (info["side"], info["source"]) == (side, "reference")
    n_at_cone = np.interp(CONE_S_M, res.mesh.s_m, res.mesh.n_m)
    half = 0.5 * problem.vehicle.width_m
    assert (n_at_cone > cone_d + CONE_R_M + half) if side == "left" else (n_at_cone < cone_d - CONE_R_M - half)
    margin = problem.options.obstacle_margin_m
    nodes = np.column_stack([res.mesh.n_m, res.mesh.xi_rad, res.mesh.v_mps, res.mesh.beta_rad, res.mesh.r_radps])
    at_nodes = trajectory_clearance(problem, res.mesh.s_m, nodes)
    s_fine, fine = res.mesh.resample(50)
    between = trajectory_clearance(problem, s_fine, fine)
    assert np.min(at_nodes) >= margin - 1e-6 and np.min(between) >= margin - 2e-3
    assert res.obstacle_clearance_m == pytest.approx(float(np.min(at_nodes)))
    assert res.summary()["obstacle_free"] is True
    # the cone costs time, and the detour is all it costs: the OCP without it is faster
    free = solve(_problem(straight_road(60.0, 8.0)))
    assert free.success and res.min_time_s > free.min_time_s


def test_a_side_key_overrides_the_guess():
    road = _road_with([{"circle": {"s_m": CONE_S_M, "d_m": 0.3, "radius_m": CONE_R_M, "side": "left"}}])
    res = solve(_problem(road))
    assert res.success, res.status
    assert (res.obstacles[0]["side"], res.obstacles[0]["source"]) == ("left", "file")
    assert np.interp(CONE_S_M, res.mesh.s_m, res.mesh.n_m) > 0.3 + CONE_R_M + 1.0
    assert res.obstacle_clearance_between_m > 0.0


def test_assembled_derivatives_with_obstacles_equal_casadi_autodiff():
    """The obstacle blocks' Jacobian and Hessian, scattered beside the
    intervals', equal CasADi's own derivatives of the assembled NLP."""
    road = _road_with([{"circle": {"s_m": 20.0, "d_m": 0.5, "radius_m": 0.3}},
                       {"rectangle": {"s_m": 24.0, "d_m": -2.0, "length_m": 2.0, "width_m": 1.0,
                                      "heading_rad": 0.4}}], length_m=40.0)
    prob = _problem(road, n=6)
    tr = transcribe(prob)
    assert tr.obstacles is not None and tr.obstacle_rows > 0 and {k for _, k in tr.obstacles.pairs} == {0, 1}
    assert_nlp_derivatives_match(tr, seed=5)
    # without obstacles near the mesh, the NLP is the one without obstacles
    far = straight_road(80.0, 8.0)
    far = far.with_obstacles(parse_obstacles("test", [{"circle": {"s_m": 75.0, "d_m": 0.0, "radius_m": 0.3}}], far))
    short = dataclasses.replace(_problem(far, n=6), s_end_m=40.0)
    plain = transcribe(dataclasses.replace(short, road=straight_road(80.0, 8.0)))
    tr_far = transcribe(short)
    assert tr_far.obstacles is None and tr_far.n_constraints == plain.n_constraints


def test_the_profile_guess_goes_round_the_uturn_cone(manifold):
    """The shipped U-turn cone sits on the minimum-time line, too near the
    inside edge for the car: the profile guess's line keeps to its right,
    by half the car's width and the line's margin, over the car's length
    either side of it (its line without the cone passes left of the cone)."""
    from ocp.guess import racing_line

    road = load_road("uturn_cone")
    problem = scenario_problem(road, n_intervals=42)
    cone = road.obstacles[0]
    guess = make_guess(problem, manifold=manifold)
    (side,) = guess_sides(problem, guess)
    assert side.side == "right" and side.room_left_m < side.need_m <= side.room_right_m
    s = np.linspace(cone.s_lo_m - 2.25, cone.s_hi_m + 2.25, 121)
    keep = cone.s_lo_m - 2.25 <= s
    lowest = road.to_frenet(cone.x_m, cone.y_m)[1] - cone.radius_m
    half = 0.5 * problem.vehicle.width_m + problem.options.guess_line_margin_m
    assert np.all(guess.states_at(s)[keep, S.N] <= lowest - half + 0.05)
    free_s, free_n = racing_line(dataclasses.replace(problem, road=load_road("uturn")))
    assert np.interp(0.5 * (cone.s_lo_m + cone.s_hi_m), free_s, free_n) > lowest + 2 * cone.radius_m


# ------------------------------------------------------------------ the refinement

def test_the_refinement_keeps_clear_of_a_cone_it_would_cut_through(manifold, vehicle, gravel, tmp_path):
    """A cone in the middle of a straight: the search swerves round it. Its
    refinement on the road without the cone straightens the swerve through
    the cone's place; with the cone (the NLP with obstacle rows), the
    refined plan keeps clear of it and is still committed."""
    from planner.drive import start_state
    from planner.refine import HorizonRefiner
    from planner.search import Planner

    track = tmp_path / "straight.yaml"
    track.write_text("name: straight\nwidth_m: 10.0\nclosed: false\nsegments:\n  - straight: {length_m: 200.0}\n")
    road = load_road(str(track))
    cone = parse_obstacles("test", [{"circle": {"s_m": 40.0, "d_m": 0.0, "radius_m": 0.25}}], road)
    road_c = road.with_obstacles(cone)
    base = machine_free()
    cfg = base.overridden("test", {"refine": {"enabled": True, "search_time_max_s": 5.0, "max_iterations": 200,
                                              "max_wall_time_s": 5.0}})
    searcher = Planner(manifold, road_c, vehicle, gravel, base)
    plan = searcher.plan(start_state(road_c, 15.0))
    St = StateIndex

    def clearance(x):
        return float(np.min(footprint_clearance(cone, x[:, St.X], x[:, St.Y], x[:, St.PSI], vehicle.length_m,
                                                vehicle.width_m)))

    assert clearance(plan.states) > 0.1
    refiner = HorizonRefiner(vehicle, gravel, cfg, compiled=False)
    refiner._solver_options["ipopt"]["max_wall_time"] = 60.0        # the virtual machine is slow; no cap here
    env = searcher.envelope_bound.envelope_mps          # the same envelope as the refining config's

    def on_road(x, s_hint):                 # the road rule alone: the obstacle rows are what is tested
        return road.footprint_on_road(x[:, St.X], x[:, St.Y], x[:, St.PSI], vehicle.length_m, vehicle.width_m,
                                      s_hint=road.wrap_s(s_hint))

    blind = refiner.refine(road, plan.states, plan.inputs, plan.s_m, plan.d_m, envelope_mps=env,
                           has_recovery=lambda x, u, s: True, on_road=on_road)
    assert blind.refined and clearance(blind.states) == 0.0
    seen = refiner.refine(road_c, plan.states, plan.inputs, plan.s_m, plan.d_m, envelope_mps=env,
                          has_recovery=lambda x, u, s: True, on_road=on_road)
    assert seen.refined and seen.solver_status == "Solve_Succeeded"
    assert clearance(seen.states) > 0.1 and seen.gain_m > 0.0
