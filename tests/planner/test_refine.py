"""The refinement of searched plans (planner/refine.py): known answers."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from esm.common.errors import ConfigError
from esm.model import InputIndex, StateIndex
from esm.simulate import simulate
from planner.config import load_planner_config
from planner.drive import drive, start_state
from planner.refine import FALLBACK_REASONS, HorizonRefiner, cell_coefficients, cell_eval, ramp_coefficients, ramp_eval
from planner.primitives import Family
from planner.road import load_road
from planner.search import Planner
from machine_free import machine_free

S, U = StateIndex, InputIndex


def _config(**refine):
    """Refinement on; the search-time rule ('late') off unless given, since
    on a loaded machine any search can take longer than its default."""
    base = machine_free()
    return base.overridden("test", {"refine": {"enabled": True, "search_time_max_s": 5.0, **refine}})


@pytest.fixture(scope="module")
def uturn_pair(manifold, vehicle, gravel):
    """The U-turn's first cycle searched alone, the refining planner, and
    the U-turn driven with refinement (every cycle's plan kept)."""
    road = load_road("uturn")
    plain = Planner(manifold, road, vehicle, gravel, machine_free())
    refining = Planner(manifold, road, vehicle, gravel, _config())
    start = start_state(road, 12.0)
    result = drive(refining, start, keep_plans=True)
    return road, refining, plain.plan(start), result


def _refined_plans(result):
    plans = [p for p in result.plans if p.refinement is not None and p.refinement.refined]
    assert plans, "no cycle of the U-turn was refined"
    return plans


def test_the_tables_reproduce_the_road_functions():
    """The ramp basis is the linear interpolant; the cell basis integrates
    to the heading change of every cell, across a curvature step too."""
    import casadi as ca
    ds = 1.0
    grid = np.arange(11) * ds
    vals = np.sin(grid / 3.0)
    s = ca.SX.sym("s")
    f = ca.Function("f", [s], [ramp_eval(ca.DM(ramp_coefficients(vals, ds)), 0.0, s, ds)])
    for x in (0.0, 0.3, 4.5, 9.99):
        assert float(f(x)) == pytest.approx(np.interp(x, grid, vals), abs=1e-12)
    theta = np.where(grid < 4.4, 0.0, (grid - 4.4) / 15.0)        # an arc of R 15 m from s = 4.4 m
    k = ca.Function("k", [s], [cell_eval(ca.DM(cell_coefficients(theta, ds)), 0.0, s, ds)])
    per_cell = np.array([float(k(x)) for x in grid[:-1] + 0.5 * ds]) * ds
    np.testing.assert_allclose(np.cumsum(per_cell), theta[1:] - theta[0], atol=1e-12)
    assert float(k(4.5)) == pytest.approx(0.6 / 15.0)              # the cell holding the step: its mean


def test_the_drive_counts_every_refinement(uturn_pair):
    _, _, _, result = uturn_pair
    assert result.status == "finished" and result.on_road
    ran = [p.refinement for p in result.plans if p.refinement is not None]
    assert all(r.status in ("refined",) + FALLBACK_REASONS for r in ran)
    assert result.refined_plans == sum(r.refined for r in ran) >= 1
    assert 0.0 < result.family_share["refined"] < 1.0
    assert sum(result.refine_fallbacks.values()) == len(ran) - result.refined_plans
    assert all(r.gain_m >= 0.01 for r in ran if r.refined)


@pytest.mark.parametrize("which", [0, -1])
def test_a_refined_plan_is_a_full_reference_on_the_road(uturn_pair, vehicle, gravel, which):
    road, planner, _, result = uturn_pair
    refined = _refined_plans(result)[which]
    assert refined.node_keys is None and refined.depth == planner.config.timing.horizon_primitives
    assert np.all(refined.families == Family.REFINED)
    # on the road at every output sample (the exact rule)
    x = refined.states
    np.testing.assert_allclose(np.diff(refined.t_s), planner.config.timing.integration_step_s, atol=1e-12)
    assert np.all(road.footprint_on_road(x[:, S.X], x[:, S.Y], x[:, S.PSI], vehicle.length_m, vehicle.width_m,
                                         s_hint=road.wrap_s(refined.s_m)))
    # item 5: each 0.8 s segment's inputs, fed open loop to the model from
    # the segment's start (a fine simulation), reproduce its end
    M = planner.config.timing.steps_per_primitive
    for j in range(refined.depth):
        sl = slice(j * M, (j + 1) * M + 1)
        sim = simulate(vehicle, gravel, x[sl][0], refined.t_s[sl], refined.inputs[sl], dt_max_s=0.002)
        end, ref = sim.states[-1], x[sl][-1]
        assert np.hypot(end[S.X] - ref[S.X], end[S.Y] - ref[S.Y]) <= 0.05
        assert abs(end[S.PSI] - ref[S.PSI]) <= 0.01


def test_refined_and_searched_inputs_respect_the_rate_limits(uturn_pair):
    """Every plan, refined or searched, keeps the one input rate limit of
    the primitives section, and so does the lap driven on them."""
    _, planner, searched, result = uturn_pair
    pc = planner.config.primitives
    for plan in _refined_plans(result) + [searched]:
        dt = np.diff(plan.t_s)
        assert np.max(np.abs(np.diff(plan.inputs[:, U.DELTA])) / dt) <= pc.delta_rate_max_radps + 1e-6
        assert np.max(np.abs(np.diff(plan.inputs[:, U.LAM])) / dt) <= pc.lam_rate_max_ps + 1e-6
        assert np.all(np.abs(plan.inputs[:, U.DELTA]) <= planner.vehicle.delta_max_rad + 1e-9)
    tr = result.trajectory
    dt = np.diff(tr.t_s)
    assert np.max(np.abs(np.diff(tr.delta_rad)) / dt) <= pc.delta_rate_max_radps + 1e-6
    assert np.max(np.abs(np.diff(tr.lam)) / dt) <= pc.lam_rate_max_ps + 1e-6


def test_a_capped_solve_keeps_the_searched_plan(manifold, vehicle, gravel, uturn_pair):
    road, _, searched, _ = uturn_pair
    capped = Planner(manifold, road, vehicle, gravel, _config(max_iterations=1))
    plan = capped.plan(start_state(road, 12.0))
    assert plan.refinement.status == "capped"
    assert plan.refinement.solver_status == "Maximum_Iterations_Exceeded"
    np.testing.assert_array_equal(plan.states, searched.states)
    np.testing.assert_array_equal(plan.inputs, searched.inputs)


def test_a_refinement_off_the_road_is_never_committed(uturn_pair, vehicle, gravel):
    road, planner, _, result = uturn_pair
    plan = _refined_plans(result)[0]         # a plan from which the solve converges
    refiner = HorizonRefiner(vehicle, gravel, _config(max_iterations=200, max_wall_time_s=5.0))
    off = lambda states, s_hint: np.arange(len(states)) < len(states) - 1   # noqa: E731 (the last sample off)
    out = refiner.refine(road, plan.states, plan.inputs, plan.s_m, plan.d_m,
                                 envelope_mps=planner.envelope_bound.envelope_mps,
                                 has_recovery=lambda x, u, s: True, on_road=off)
    assert out.solver_status == "Solve_Succeeded"
    assert out.status == "off_road" and not out.refined and out.states is None


def test_refining_at_top_speed_on_a_straight_changes_nothing(manifold, vehicle, gravel, tmp_path):
    track = tmp_path / "straight.yaml"
    track.write_text("name: long_straight\nwidth_m: 10\nclosed: false\nsegments:\n  - straight: {length_m: 400}\n")
    road = load_road(str(track))
    start = start_state(road, vehicle.v_max_mps, s_m=10.0)
    plain = Planner(manifold, road, vehicle, gravel, machine_free()).plan(start)
    plan = Planner(manifold, road, vehicle, gravel, _config()).plan(start)
    assert plan.refinement.status == "no_gain"
    assert abs(plan.refinement.gain_m) < 0.01
    np.testing.assert_array_equal(plan.states, plain.states)
    assert np.allclose(plain.states[:, S.V], vehicle.v_max_mps)


def test_refine_interval_must_divide_the_primitive():
    with pytest.raises(ConfigError, match="refine.interval_s"):
        load_planner_config().overridden("test", {"refine": {"interval_s": 0.3}})


def test_shipped_refine_variant_is_the_default_with_refinement_on():
    from planner.config import CONFIG_DIR
    base, variant = load_planner_config(), load_planner_config(CONFIG_DIR / "refine.yaml")
    assert not base.refine.enabled and variant.refine.enabled
    assert variant == base.replace(refine={"enabled": True})


def test_warm_start_from_the_previous_solution_needs_the_root_on_it(uturn_pair):
    """The shift is found only where the root is a node sample of the last
    refined plan; elsewhere the warm start is the searched plan alone."""
    _, planner, searched, result = uturn_pair
    ref = planner.refiner
    last = _refined_plans(result)[-1]
    ref._previous = dataclasses.replace(ref._previous, states=last.states, inputs=last.inputs)
    m = ref.out_per_interval
    hit = ref._on_previous(last.states[4 * m:], last.inputs[4 * m:])
    assert hit is not None and hit.shift == 4
    assert ref._on_previous(searched.states, searched.inputs) is None
    z, u = np.zeros((ref.n_intervals + 1, 6)), np.zeros((ref.n_intervals + 1, 2))
    wz, wu, lam_x, lam_g = ref._shifted(hit, z, u)
    np.testing.assert_array_equal(wz[:ref.n_intervals + 1 - 4, 3:], hit.z[4:, 3:])
    assert wz[0, 0] == 0.0 and np.all(wz[ref.n_intervals + 1 - 4:] == 0.0)
    assert lam_x.shape == hit.lam_x.shape and lam_g.shape == hit.lam_g.shape


def test_a_late_search_skips_the_refinement(manifold, vehicle, gravel, uturn_pair):
    road, _, searched, _ = uturn_pair
    late = Planner(manifold, road, vehicle, gravel, _config(search_time_max_s=0.0))
    plan = late.plan(start_state(road, 12.0))
    assert plan.refinement.status == "late" and plan.refinement.iterations == 0
    np.testing.assert_array_equal(plan.states, searched.states)
