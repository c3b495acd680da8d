"""Known-answer tests of the minimum-time OCP (no timing assertions).

One U-turn solve is cached for the module (``uturn_solution``)."""
from __future__ import annotations

import dataclasses
import json
import math

import casadi as ca
import numpy as np
import pytest

from esm.model import StateIndex
from esm.simulate import simulate
from nlp_derivatives import assert_nlp_derivatives_match
from ocp.errors import OcpError
from ocp.optimize import check_problem, mesh_study, scenario, solve
from ocp.mesh import mesh_density, mesh_size
from ocp.problem import IpoptOptions, OcpProblem, StartState, load_settings
from ocp.scenario import scenario_problem
from ocp.result import save_result
from ocp.transcription import corner_offsets, transcribe
from planner.road import load_road, straight_road

#: The independent figure of MODEL.md section 4 for ``uturn``, s.
UTURN_REFERENCE_S = 9.74


@pytest.fixture(scope="module")
def uturn_problem():
    return scenario("uturn")


@pytest.fixture(scope="module")
def uturn_solution(uturn_problem):
    res = solve(uturn_problem)
    assert res.success, res.status
    return res


def test_uturn_matches_independent_minimum_time(uturn_problem, uturn_solution):
    road = uturn_problem.road
    assert uturn_problem.s_end_m == pytest.approx(30 + 15 * math.pi + 30)
    assert road.finish_s_m == pytest.approx(uturn_problem.s_end_m)
    assert uturn_solution.status == "Solve_Succeeded"
    assert uturn_solution.min_time_s == pytest.approx(UTURN_REFERENCE_S, rel=0.01)
    # the rate penalty is small against the time
    assert 0.0 <= uturn_solution.rate_penalty_s < 1e-3 * uturn_solution.min_time_s


def test_uturn_drifts_through_the_arc(uturn_solution):
    mesh = uturn_solution.mesh
    in_arc = (mesh.s_m > 30.0) & (mesh.s_m < 30.0 + 15 * math.pi)
    assert np.max(np.abs(mesh.beta_rad[in_arc])) > 0.8
    assert uturn_solution.max_abs_beta_rad < 1.5


def test_uturn_solution_respects_bounds_and_road(uturn_problem, uturn_solution):
    veh, road = uturn_problem.vehicle, uturn_problem.road
    tr = uturn_solution.trajectory
    assert np.all(np.abs(tr.delta_rad) <= veh.delta_max_rad + 1e-9)
    assert np.all((tr.lam >= veh.lam_min - 1e-9) & (tr.lam <= veh.lam_max + 1e-9))
    assert np.all((tr.v_mps >= veh.v_min_mps - 1e-6) & (tr.v_mps <= veh.v_max_mps + 1e-6))
    assert np.all(np.diff(tr.t_s) > 0) and np.all(np.diff(tr.s_m) > 0)
    # the exact footprint rule of the road module at every mesh node (1 mm slack)
    assert np.all(road.footprint_on_road(tr.x_m, tr.y_m, tr.psi_rad, veh.length_m, veh.width_m,
                                         s_hint=tr.s_m, margin_m=-1e-3))
    assert tr.t_s[-1] == pytest.approx(uturn_solution.min_time_s, rel=1e-12)


def test_each_interval_matches_the_simulator(uturn_problem, uturn_solution):
    """RK4 of the time-domain model over each interval, from the OCP's state
    with the OCP's (piecewise-constant) inputs, lands on the OCP's next state."""
    veh, surf = uturn_problem.vehicle, uturn_problem.surface
    tr = uturn_solution.trajectory
    S = StateIndex
    states = np.zeros((len(tr), len(S)))
    states[:, S.X], states[:, S.Y], states[:, S.PSI] = tr.x_m, tr.y_m, tr.psi_rad
    states[:, S.V], states[:, S.BETA], states[:, S.R] = tr.v_mps, tr.beta_rad, tr.yaw_rate_radps
    worst_pos, worst_ang, worst_v = 0.0, 0.0, 0.0
    for k in range(len(tr) - 1):
        u = np.array([[tr.delta_rad[k], tr.lam[k]]] * 2)
        sim = simulate(veh, surf, states[k], np.array([0.0, tr.t_s[k + 1] - tr.t_s[k]]), u,
                       dt_max_s=0.005, interp="previous")
        end, ref = sim.states[-1], states[k + 1]
        worst_pos = max(worst_pos, math.hypot(end[S.X] - ref[S.X], end[S.Y] - ref[S.Y]))
        worst_ang = max(worst_ang, abs(end[S.PSI] - ref[S.PSI]), abs(end[S.BETA] - ref[S.BETA]))
        worst_v = max(worst_v, abs(end[S.V] - ref[S.V]))
    assert worst_pos < 0.02
    assert worst_ang < 0.01
    assert worst_v < 0.02


def test_straight_road_at_top_speed_takes_length_over_vmax(vehicle, gravel):
    road = straight_road(100.0, 10.0)
    prob = OcpProblem(vehicle=vehicle, surface=gravel, road=road,
                      start=StartState(v_mps=vehicle.v_max_mps), s_end_m=100.0, n_intervals=20)
    res = solve(prob)
    assert res.success, res.status
    assert res.min_time_s == pytest.approx(100.0 / vehicle.v_max_mps, rel=1e-4)


def test_off_road_start_is_rejected_before_ipopt(uturn_problem, monkeypatch):
    def no_ipopt(*a, **k):
        raise AssertionError("Ipopt must not be built for an infeasible start")

    monkeypatch.setattr(ca, "nlpsol", no_ipopt)
    bad = dataclasses.replace(uturn_problem, start=dataclasses.replace(uturn_problem.start, n_m=4.5))
    with pytest.raises(OcpError, match="off the road"):
        solve(bad)
    turned = dataclasses.replace(uturn_problem, start=dataclasses.replace(uturn_problem.start, n_m=3.5, xi_rad=0.5))
    with pytest.raises(OcpError, match="off the road"):
        check_problem(turned)


@pytest.mark.parametrize("change, message", [
    ({"v_mps": 40.0}, "speed"),
    ({"xi_rad": 1.5}, "course"),
])
def test_bad_start_states_are_rejected(uturn_problem, change, message):
    bad = dataclasses.replace(uturn_problem, start=dataclasses.replace(uturn_problem.start, **change))
    with pytest.raises(OcpError, match=message):
        check_problem(bad)


def test_end_beyond_an_open_road_is_rejected(uturn_problem):
    with pytest.raises(OcpError, match="outside"):
        check_problem(dataclasses.replace(uturn_problem, s_end_m=500.0))


def test_corner_offsets_are_exact_on_an_arc(uturn_problem, vehicle):
    """The transcription's osculating-circle corner offsets equal the road's
    Frenet projection of the corners wherever the car is within one arc."""
    road = uturn_problem.road
    rng = np.random.default_rng(1)
    s = rng.uniform(35.0, 72.0, 50)
    n = rng.uniform(-2.5, 2.5, 50)
    xi = rng.uniform(-0.8, 0.8, 50)
    x, y = road.to_cartesian(s, n)
    _, d_road = road.footprint_corners_frenet(x, y, road.theta(s) + xi, vehicle.length_m, vehicle.width_m, s_hint=s)
    mine = np.stack(corner_offsets(n, xi, road.kappa(s), vehicle.length_m, vehicle.width_m), axis=-1)
    assert np.allclose(np.sort(mine, axis=-1), np.sort(d_road, axis=-1), atol=1e-6)


def test_mesh_nodes_sit_on_curvature_breaks(uturn_problem):
    tr = transcribe(uturn_problem)
    for s_break in (30.0, 30.0 + 15 * math.pi):
        assert np.min(np.abs(tr.s_nodes - s_break)) < 1e-6


def test_warm_start_from_a_trajectory(uturn_problem, uturn_solution):
    res = solve(uturn_problem.with_mesh(80), warm_start=uturn_solution.trajectory)
    assert res.success, res.status
    assert res.min_time_s == pytest.approx(uturn_solution.min_time_s, rel=2e-3)
    assert res.iterations <= uturn_solution.iterations + 20


def test_mesh_study_on_a_straight_road_is_flat(vehicle, gravel):
    road = straight_road(60.0, 10.0)
    prob = OcpProblem(vehicle=vehicle, surface=gravel, road=road, start=StartState(v_mps=10.0),
                      s_end_m=60.0, n_intervals=8)
    study = mesh_study(prob)
    assert study.n_intervals == [8, 16, 32]
    assert all(s == "Solve_Succeeded" for s in study.status)
    t = np.array(study.min_time_s)
    assert np.all(np.isfinite(t)) and np.ptp(t) < 1e-3 * t[0]
    assert t[0] < 60.0 / 10.0
    assert json.loads(json.dumps(study.to_dict()))["n_intervals"] == [8, 16, 32]


def test_ipopt_failure_is_reported_not_hidden(uturn_problem, tmp_path):
    res = solve(dataclasses.replace(uturn_problem, ipopt=IpoptOptions(max_iter=2)))
    assert not res.success
    assert res.status == "Maximum_Iterations_Exceeded"
    assert res.min_time_s is None
    paths = save_result(res, tmp_path)
    summary = json.loads(paths["summary"].read_text())
    assert summary["min_time_s"] is None and summary["solver_status"] == "Maximum_Iterations_Exceeded"
    assert "max_iter" in res.advice and summary["advice"] == res.advice
    assert not (tmp_path / "trajectory.csv").exists()


def test_saved_result_has_resolved_problem(uturn_solution, tmp_path):
    paths = save_result(uturn_solution, tmp_path)
    summary = json.loads(paths["summary"].read_text())
    for key in ("min_time_s", "solver_status", "N", "solve_time_s", "max_abs_beta_rad"):
        assert key in summary
    problem = json.loads(paths["problem"].read_text())
    assert problem["vehicle"]["mass_kg"] == 1294.0 and problem["surface"]["name"] == "gravel"
    assert problem["road"]["name"] == "uturn" and problem["road"]["length_m"] == pytest.approx(60 + 15 * math.pi)
    assert problem["n_intervals"] == summary["N"] == len(problem["mesh_s_m"]) - 1
    assert problem["ipopt"]["linear_solver"] == "mumps"
    assert set(problem["weights"]) == {"rate_penalty", "rate_delta_s", "rate_lam_s"}
    from planner.trajectory import Trajectory
    back = Trajectory.from_csv(paths["trajectory"])
    assert np.allclose(back.t_s, uturn_solution.trajectory.t_s)


def test_settings_file_is_strict(tmp_path):
    good = tmp_path / "good.yaml"
    good.write_text("weights: {rate_penalty: false}\nipopt: {max_iter: 50}\n")
    s = load_settings(good)
    assert s.weights.rate_penalty is False and s.ipopt.max_iter == 50
    bad = tmp_path / "bad.yaml"
    bad.write_text("ipopt: {max_iters: 50}\n")
    from esm.common.errors import ConfigError
    with pytest.raises(ConfigError, match="max_iters"):
        load_settings(bad)


def test_closed_track_problem_is_a_full_lap():
    road = load_road("mixed_circuit")
    prob = scenario_problem(road)
    assert prob.start.v_mps == 13.0 and prob.s_end_m == pytest.approx(road.length_m)
    assert prob.n_intervals == mesh_size(prob)
    check_problem(prob)


def test_a_start_anywhere_runs_to_the_finish_or_round_the_lap(vehicle):
    # open road: from s0 = 40 m at top speed, the time is (100 - 40) / v_max
    prob = scenario_problem(straight_road(100.0, 10.0), v0_mps=vehicle.v_max_mps, s0_m=40.0, n_intervals=12)
    assert prob.start.s_m == 40.0 and prob.s_end_m == 100.0
    res = solve(prob)
    assert res.success, res.status
    assert res.min_time_s == pytest.approx(60.0 / vehicle.v_max_mps, rel=1e-4)
    # closed road: one full lap back to s0
    road = load_road("mixed_circuit")
    lap = scenario_problem(road, s0_m=300.0)
    assert lap.start.s_m == 300.0 and lap.s_end_m == pytest.approx(300.0 + road.length_m)
    check_problem(lap)
    for bad in (-1.0, road.length_m, float("nan")):
        with pytest.raises(OcpError, match="s0"):
            scenario_problem(road, s0_m=bad)


def test_assembled_derivatives_equal_casadi_autodiff(uturn_problem):
    """The interval-by-interval Jacobian, gradient and Hessian scattered into
    the NLP equal CasADi's own derivatives of the assembled NLP at a random
    point (both load forms; the rate penalty on)."""
    for loads in ("algebraic", "closed_form"):
        prob = dataclasses.replace(uturn_problem.with_mesh(6),
                                   options=dataclasses.replace(uturn_problem.options, loads=loads))
        tr = transcribe(prob)
        assert_nlp_derivatives_match(tr, seed=3)


def test_closed_form_loads_give_the_same_optimum(uturn_problem, uturn_solution):
    prob = dataclasses.replace(uturn_problem, options=dataclasses.replace(uturn_problem.options,
                                                                          loads="closed_form"))
    res = solve(prob)
    assert res.success, res.status
    assert res.min_time_s == pytest.approx(uturn_solution.min_time_s, rel=1e-7)
    # the loads of the result obey the load transfer either way
    assert np.allclose(res.mesh.Fzf_N, uturn_solution.mesh.Fzf_N, rtol=1e-4, atol=1.0)
    assert np.allclose(res.mesh.Fzf_N + res.mesh.Fzr_N, 1294.0 * 9.81, rtol=1e-9)


def test_compiled_interval_functions_give_the_same_iterates(uturn_problem):
    """The compiled C interval functions (the default) run the virtual
    machine's arithmetic: the same iterations and the same solution, bit for
    bit, as options.compiled = false."""
    from esm.common.compiled import find_compiler
    if find_compiler() is None:
        pytest.skip("no C compiler: the compiled path falls back to the virtual machine")
    assert uturn_problem.options.compiled
    prob = uturn_problem.with_mesh(12)
    fast = solve(prob)
    slow = solve(dataclasses.replace(prob, options=dataclasses.replace(prob.options, compiled=False)))
    assert fast.success and slow.success
    assert fast.iterations == slow.iterations
    np.testing.assert_array_equal(fast.w_opt, slow.w_opt)


def test_time_mesh_is_finer_where_the_guess_is_slow(uturn_problem):
    """Intervals of equal guessed travel time: length proportional to the
    guessed speed, so shorter in the 15 m arc than on the straights."""
    tr = transcribe(uturn_problem)
    h = np.diff(tr.s_nodes)
    mid = 0.5 * (tr.s_nodes[1:] + tr.s_nodes[:-1])
    arc = (mid > 32.0) & (mid < 30.0 + 15 * math.pi - 2.0)
    assert np.max(h[arc]) < 0.7 * np.max(h[~arc])
    dens = mesh_density(uturn_problem)
    opts = uturn_problem.options
    assert np.all((dens.ds_m >= opts.mesh_ds_min_m) & (dens.ds_m <= opts.mesh_ds_max_m))
    # in the arc the guessed speed is sqrt(a g R): the interval is that speed times mesh_dt_s
    v_arc = math.sqrt(opts.guess_lat_acc_g * 9.81 * 15.0)
    assert np.median(h[arc]) == pytest.approx(v_arc * opts.mesh_dt_s, rel=0.1)
    assert uturn_problem.n_intervals == math.ceil(dens.intervals)
    uniform = dataclasses.replace(uturn_problem, options=dataclasses.replace(opts, mesh="uniform"))
    assert mesh_size(uniform) == math.ceil(uniform.length_m / opts.mesh_ds_max_m)


def test_mesh_continuation_reaches_the_same_optimum(uturn_problem, uturn_solution):
    prob = dataclasses.replace(uturn_problem, options=dataclasses.replace(uturn_problem.options,
                                                                          continuation=2))
    res = solve(prob)
    assert res.success, res.status
    assert res.coarse_intervals == uturn_problem.n_intervals // 2 and res.coarse_iterations > 0
    assert res.min_time_s == pytest.approx(uturn_solution.min_time_s, rel=1e-7)
    assert len(res.mesh.s_m) == uturn_problem.n_intervals + 1
