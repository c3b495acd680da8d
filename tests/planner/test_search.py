"""Known-answer tests of the hybrid A* search (no timings)."""
import math
import time

import numpy as np
import pytest

from esm.model import StateIndex
from esm.params import load_surface, load_vehicle
from planner.drive import start_state
from planner.primitives import Family
from planner.road import load_road, straight_road
from planner.road.segments import road_from_segments
from planner.search import OpenList, Planner
from machine_free import machine_free

S = StateIndex


@pytest.fixture(scope="module")
def setup(manifold):
    veh, sur = load_vehicle(), load_surface()
    return veh, sur, manifold, machine_free()      # the answers must not depend on the machine


@pytest.fixture(scope="module")
def uturn_planner(setup):
    veh, sur, m, cfg = setup
    return Planner(m, load_road("uturn"), veh, sur, cfg)


def test_open_list_pops_in_f_order():
    ol = OpenList()
    for cell, f in [("a", 3.0), ("b", 1.0), ("c", 2.0), ("d", 1.0)]:
        assert ol.push(cell, f, f, cell)
    order = [ol.pop()[1] for _ in range(4)]
    assert order == ["b", "d", "c", "a"]          # ties in insertion order
    assert len(ol) == 0
    with pytest.raises(IndexError):
        ol.pop()


def test_open_list_replaces_worse_duplicate():
    ol = OpenList()
    assert ol.push("x", 5.0, 4.0, "old")
    assert not ol.push("x", 6.0, 4.5, "worse")     # higher g: refused
    assert ol.push("x", 2.0, 1.0, "better")        # lower g: replaces
    assert ol.push("y", 3.0, 3.0, "y")
    assert len(ol) == 2
    assert ol.pop()[1] == "better"
    assert ol.pop()[1] == "y"
    assert len(ol) == 0                            # the stale "old" entry is skipped


def _plain(cfg):
    return cfg.replace(costs={"augmentations_enabled": False})


def test_straight_at_top_speed_is_straight_and_meets_the_bound(setup):
    veh, sur, m, cfg = setup
    road = straight_road(400.0, 10.0)
    planner = Planner(m, road, veh, sur, _plain(cfg))
    plan = planner.plan(start_state(road, veh.v_max_mps))
    assert plan.depth == cfg.timing.horizon_primitives
    assert plan.stats.stop_reason == "horizon"
    assert np.all(np.abs(plan.state(S.BETA)) < 1e-12)
    assert np.all(np.abs(plan.state(S.R)) < 1e-12)
    assert np.max(np.abs(plan.d_m)) < 1e-6
    assert np.all(plan.families == Family.STRAIGHT)
    # Admissibility: at v_max on a straight, the bound is met exactly.
    progress = plan.s_m[-1] - plan.s_m[0]
    bound = planner.top_speed_bound.distance(0.0, veh.v_max_mps, cfg.timing.horizon_primitives)
    assert progress == pytest.approx(bound, abs=1e-6)
    assert progress == pytest.approx(veh.v_max_mps * cfg.timing.horizon_s, abs=1e-6)
    # h at the root equals the true cost-to-go (0 lost metres).
    assert planner.heuristic_m(0.0, veh.v_max_mps, 0, plain=True) == pytest.approx(0.0, abs=1e-9)


def test_plain_heuristic_never_overestimates_on_a_straight(setup):
    veh, sur, m, cfg = setup
    road = straight_road(400.0, 10.0)
    planner = Planner(m, road, veh, sur, _plain(cfg))
    for v0 in (10.0, 20.0):
        plan = planner.plan(start_state(road, v0))
        progress = plan.s_m[-1] - plan.s_m[0]
        bound = planner.top_speed_bound.distance(0.0, v0, cfg.timing.horizon_primitives)
        assert progress <= bound + 1e-9


def test_terminal_value_is_the_bounds_loss_after_the_horizon(setup):
    """With costs.terminal_extra_primitives = 2, a plan's cost is the
    progress it loses over the horizon plus what the heuristic's bound loses
    over two more primitives from its last node's station and speed (the
    node's station comes from the search's raster, hence the tolerance)."""
    veh, sur, m, cfg = setup
    road = straight_road(600.0, 10.0)
    timing, k_hor = cfg.timing, cfg.timing.horizon_primitives
    for extra in (0, 2):
        planner = Planner(m, road, veh, sur, cfg.replace(costs={"terminal_extra_primitives": extra}))
        plan = planner.plan(start_state(road, 10.0))
        assert plan.depth == k_hor and plan.stats.stop_reason == "horizon"
        lost = veh.v_max_mps * k_hor * timing.primitive_duration_s - (plan.s_m[-1] - plan.s_m[0])
        term = 0.0
        if extra:
            reach = planner.envelope_bound.distance(plan.s_m[-1], plan.state(S.V)[-1], extra)
            term = veh.v_max_mps * extra * timing.primitive_duration_s - float(reach)
            assert term > 1.0                      # still below top speed at the horizon: a real term
        assert plan.stats.cost_m == pytest.approx(lost + term, abs=0.1)


def test_line_guidance_cost_is_the_squared_offset_from_the_line(setup):
    """With costs.w_line_m_per_m2 = 2, a plan's cost is the progress it
    loses plus 2 m per squared metre between each primitive's end and the
    road's racing line there (the nodes' stations and offsets come from the
    search's raster, hence the tolerance). Started 2 m left of the line, the
    plan pays for the offset and closes it."""
    veh, sur, m, cfg = setup
    road = straight_road(600.0, 10.0)
    timing, k_hor = cfg.timing, cfg.timing.horizon_primitives
    planner = Planner(m, road, veh, sur, cfg.replace(costs={"w_line_m_per_m2": 2.0}))
    s_line, d_line, weight = planner.line
    assert weight is None                                            # no obstacle: the line weighs 1 everywhere
    assert np.max(np.abs(np.diff(d_line, 2))) < 1e-3                  # a straight line on a straight road
    plan = planner.plan(start_state(road, 20.0, d_m=float(np.interp(0.0, s_line, d_line)) + 2.0))
    assert plan.depth == k_hor and plan.stats.stop_reason == "horizon"
    S_ = StateIndex
    s_n, d_n = road.to_frenet(plan.node_states[1:, S_.X], plan.node_states[1:, S_.Y])
    off = d_n - planner.line_at(s_n)[0]
    lost = veh.v_max_mps * k_hor * timing.primitive_duration_s - (plan.s_m[-1] - plan.s_m[0])
    assert plan.stats.cost_m == pytest.approx(lost + 2.0 * float(np.sum(off ** 2)), abs=0.2)
    assert 2.0 * float(np.sum(off ** 2)) > 1.0                       # the offset was paid for ...
    assert abs(off[-1]) < 0.5                                         # ... and closed by the horizon


def test_plan_stays_on_the_road(uturn_planner):
    road, veh = uturn_planner.road, uturn_planner.vehicle
    for s0, v0 in ((0.0, 12.0), (35.0, 8.0)):
        st = start_state(road, v0, s_m=s0)
        plan = uturn_planner.plan(st)
        assert plan.feasible
        X, Y, P = plan.state(S.X), plan.state(S.Y), plan.state(S.PSI)
        on = road.footprint_on_road(X, Y, P, veh.length_m, veh.width_m, s_hint=plan.s_m)
        assert np.all(on)


def test_the_recovery_plan_is_the_chain_the_fail_safe_tail_found(uturn_planner):
    """:meth:`Planner.recovery_plan` from every node of a U-turn plan, where
    :meth:`Planner.has_recovery` says there is a recovery: it starts at the
    node's state, is at most ``failsafe_depth`` primitives long, on the
    road at every output sample and calm at its end, and one primitive
    long when one child is calm already (the straight start's; the
    drift's node past |beta| 0.9 rad needs two). None where there is no
    recovery (16 m/s at s = 10 m, above the braking envelope of the bend)
    and when ``failsafe_extend`` is off."""
    from planner.primitives import StartKey
    from planner.state import State

    pl = uturn_planner
    road, veh, term = pl.road, pl.vehicle, pl.config.terminal
    M, dt = pl.config.timing.steps_per_primitive, pl.config.timing.integration_step_s
    p = pl.plan(start_state(road, 12.0))
    depths = []
    for j in range(p.depth + 1):
        k, s_m = p.node_keys[j], float(p.s_m[j * M])
        st = State(*p.states[j * M, :3], *k[:3], *k[3:])
        r = pl.recovery_plan(st, t0_s=2.0, s_ref_m=s_m)
        assert (r is not None) == pl.has_recovery((st.x_m, st.y_m, st.psi_rad, s_m), StartKey(*k))
        if r is None:
            continue
        assert r.stats.stop_reason == "recovery"
        assert 1 <= r.depth <= term.failsafe_depth and len(r.t_s) == r.depth * M + 1
        np.testing.assert_allclose(r.t_s, 2.0 + dt * np.arange(len(r.t_s)), rtol=0.0, atol=1e-12)
        np.testing.assert_array_equal(r.states[0], st.to_array())
        # calm at its end: the end's start key (as the check reads it), and
        # its sample within a lattice step of that
        assert abs(r.node_keys[-1, 1]) <= term.failsafe_beta_max_rad
        assert abs(r.states[-1, S.BETA]) <= term.failsafe_beta_max_rad + pl.config.primitives.lattice_beta_rad
        assert r.depth == 1 or abs(r.node_keys[1, 1]) > term.failsafe_beta_max_rad
        assert np.all(road.footprint_on_road(r.states[:, S.X], r.states[:, S.Y], r.states[:, S.PSI],
                                             veh.length_m, veh.width_m, s_hint=r.s_m))
        depths.append((abs(st.beta_rad), r.depth))
    assert depths[0] == (0.0, 1)
    assert max(depths)[0] > 0.9 and max(depths)[1] == 2
    assert pl.recovery_plan(start_state(road, 16.0, s_m=10.0), s_ref_m=10.0) is None
    off = Planner(pl.manifold, road, veh, pl.surface, pl.config.replace(terminal={"failsafe_extend": False}))
    assert off.recovery_plan(start_state(road, 12.0), s_ref_m=0.0) is None
    assert pl.recovery_plan(start_state(road, 12.0), s_ref_m=0.0) is not None


def test_plan_is_deterministic(setup):
    veh, sur, m, cfg = setup
    road = load_road("uturn")
    a = Planner(m, road, veh, sur, cfg).plan(start_state(road, 12.0))
    b = Planner(m, road, veh, sur, cfg).plan(start_state(road, 12.0))
    assert np.array_equal(a.states, b.states)
    assert np.array_equal(a.inputs, b.inputs)
    assert np.array_equal(a.t_s, b.t_s)
    assert a.stats.nodes_expanded == b.stats.nodes_expanded


def test_plan_is_a_full_reference(uturn_planner):
    cfg = uturn_planner.config
    plan = uturn_planner.plan(start_state(uturn_planner.road, 12.0))
    assert plan.states.shape == (plan.depth * cfg.timing.steps_per_primitive + 1, 6)
    assert plan.inputs.shape == (len(plan.t_s), 2)
    assert np.allclose(np.diff(plan.t_s), cfg.timing.integration_step_s)
    assert np.all(np.isfinite(plan.inputs))
    veh = uturn_planner.vehicle
    assert np.all(np.abs(plan.inputs[:, 0]) <= veh.delta_max_rad)
    assert plan.stats.primitives_evaluated > 0 and plan.stats.nodes_expanded > 0


def test_terminal_cost_known_answers(setup):
    veh, sur, m, cfg = setup
    from planner.road import road_from_segments
    c = cfg.replace(terminal=dict(w_term_beta_m_per_rad2=10.0, w_term_r_m_per_radps2=5.0,
                                  w_term_course_m_per_rad2=2.0, terminal_lookahead_s=1.0,
                                  terminal_beta_free_rad=0.3, terminal_kappa_straight_1pm=0.005))
    straight = Planner(m, straight_road(400.0, 10.0), veh, sur, c)
    # Straight ahead: all of |beta| is unwanted, r should be 0, course error = psi + beta.
    cost = straight.terminal_cost_m(np.array([100.0]), np.array([0.1]), np.array([10.0]),
                                    np.array([0.2]), np.array([0.1]))
    assert cost[0] == pytest.approx(10.0 * 0.04 + 5.0 * 0.01 + 2.0 * 0.09, rel=1e-9)
    # All weights 0: no cost.
    off = Planner(m, straight_road(400.0, 10.0), veh, sur, cfg)
    assert off.terminal_cost_m(np.array([100.0]), np.array([0.3]), np.array([10.0]),
                               np.array([0.5]), np.array([0.4]))[0] == 0.0
    # On a left arc of radius 50 m (kappa 0.02): drifting into it (beta < 0) within the free
    # band costs nothing, the same slip against it costs all of it; r = v kappa is free.
    only_beta = c.replace(terminal=dict(w_term_r_m_per_radps2=0.0, w_term_course_m_per_rad2=0.0))
    arc = road_from_segments("arc", [{"arc": {"radius_m": 50.0, "angle_deg": 180.0, "direction": "left"}}],
                             closed=False, width_left_m=5.0, width_right_m=5.0)
    pa = Planner(m, arc, veh, sur, only_beta)
    cost = pa.terminal_cost_m(np.array([40.0, 40.0, 40.0]), np.zeros(3), np.full(3, 10.0),
                              np.array([-0.2, 0.2, -0.5]), np.zeros(3))
    assert cost == pytest.approx([0.0, 10.0 * 0.04, 10.0 * 0.04], rel=1e-9)
    only_r = c.replace(terminal=dict(w_term_beta_m_per_rad2=0.0, w_term_course_m_per_rad2=0.0))
    pr = Planner(m, arc, veh, sur, only_r)
    cost = pr.terminal_cost_m(np.array([40.0, 40.0]), np.zeros(2), np.full(2, 10.0),
                              np.zeros(2), np.array([0.2, -0.2]))
    assert cost == pytest.approx([0.0, 5.0 * 0.16], abs=1e-9)


def test_goal_lookahead_keeps_the_straight_answer(setup):
    veh, sur, m, cfg = setup
    road = straight_road(400.0, 10.0)
    c = cfg.replace(terminal={"goal_lookahead": True})
    a = Planner(m, road, veh, sur, c).plan(start_state(road, 15.0))
    b = Planner(m, road, veh, sur, cfg).plan(start_state(road, 15.0))
    assert a.stats.stop_reason == "horizon" and a.depth == cfg.timing.horizon_primitives
    assert np.array_equal(a.states, b.states)
    # A car at the road's end, heading off it, has no child on the road.
    p = Planner(m, road, veh, sur, c)
    from planner.primitives import StartKey
    key = StartKey(15.0, 0.0, 0.0, 0.0, 0.0)
    assert p._has_viable_child((0.0, 0.0, 0.0, 0.0), key, None)
    assert not p._has_viable_child((0.0, 4.0, math.pi / 2, 0.0), key, None)


def test_terminal_overspeed_cost_known_answer(setup):
    veh, sur, m, cfg = setup
    road = load_road("uturn")
    c = cfg.replace(terminal=dict(w_term_overspeed_m_per_mps2=3.0, terminal_envelope_share=0.8,
                                  w_term_beta_m_per_rad2=0.0, w_term_r_m_per_radps2=0.0,
                                  w_term_course_m_per_rad2=0.0))
    p = Planner(m, road, veh, sur, c)
    s = np.array([60.0, 60.0])
    v_env = float(p.envelope_bound.envelope_mps(60.0))
    v = np.array([0.5 * v_env, 0.8 * v_env + 2.0])            # below the share; 2 m/s above it
    cost = p.terminal_cost_m(s, np.zeros(2), v, np.zeros(2), np.zeros(2))
    assert cost == pytest.approx([0.0, 3.0 * 4.0], abs=1e-9)


def test_lateral_prune_holds_the_friction_limit(setup):
    """The lateral viability prune assumes the tyres' friction limit D g
    (5.886 m/s^2 on gravel): 1 m from the left edge of a straight, a car
    closing on it at 3.2 m/s can still stop closing (3.2^2 = 10.24 <= 2 x 1 x
    5.886), at 3.6 m/s it cannot (12.96 > 11.77). The ESM's largest steady
    lateral acceleration (4.23 m/s^2) would also have dropped the first."""
    veh, sur, m, cfg = setup
    road = straight_road(400.0, 10.0)
    planner = Planner(m, road, veh, sur, cfg)
    assert cfg.costs.prune_lateral and cfg.costs.lateral_accel_share == 1.0
    assert planner.lateral_accel_mps2 == sur.D * veh.gravity_mps2 == pytest.approx(5.886)
    steady = float(np.max(m.v_mps * np.abs(m.yaw_rate_radps)))
    assert steady == pytest.approx(4.23, abs=0.01)
    v = 20.0
    d = 5.0 - 1.0 - 0.5 * veh.width_m                          # 1 m of room to the left edge
    u = np.array([3.2, 3.6, -3.6, 0.0])                          # lateral speed, + towards the left edge
    ok = planner.laterally_viable(np.full(4, 100.0), np.full(4, d), np.arcsin(u / v), np.full(4, v))
    assert ok.tolist() == [True, False, True, True]
    assert 3.2 ** 2 > 2.0 * 1.0 * steady                          # the steady bound would drop the first


@pytest.fixture(scope="module")
def first_search_planner(setup):
    """The U-turn planner without improvement searches (and without the line
    guidance, which changes the roots' plans these answers were taken on)."""
    veh, sur, m, cfg = setup
    return Planner(m, load_road("uturn"), veh, sur, cfg.replace(costs={"improve_weights": (), "w_line_m_per_m2": 0.0}))


@pytest.fixture(scope="module")
def improving_planner(setup):
    """The U-turn planner with one improvement search at weight 1.2 and
    120 batches, without the wall-clock backstop (so the answers do not
    depend on the machine), and without the line guidance."""
    veh, sur, m, cfg = setup
    cfg = cfg.replace(costs={"improve_weights": (1.2,), "improve_max_batches": 120, "improve_time_max_s": 0.0,
                             "w_line_m_per_m2": 0.0})
    return Planner(m, load_road("uturn"), veh, sur, cfg)


@pytest.mark.parametrize("s0, v0, improves", [(0.0, 12.0, True), (30.0, 10.0, False)])
def test_improvement_search_never_returns_a_costlier_plan(first_search_planner, improving_planner, s0, v0,
                                                          improves):
    """From the same root, the plan after the improvement search costs less
    than the first search's where it improved (the first root: 130.8 against
    133.5 m lost), and is the first search's, bit for bit, where it did not.
    Either way it stays on the road and has a recovery at its end."""
    road, veh = first_search_planner.road, first_search_planner.vehicle
    st = start_state(road, v0, s_m=s0)
    first, best = first_search_planner.plan(st), improving_planner.plan(st)
    assert first.stats.improved == 0
    assert best.stats.improved == int(improves)
    if improves:
        assert best.stats.cost_m < first.stats.cost_m - 1.0
    else:
        assert np.array_equal(best.states, first.states) and best.stats.cost_m == first.stats.cost_m
    assert best.tail_safe and best.depth == improving_planner.config.timing.horizon_primitives
    on = road.footprint_on_road(best.state(S.X), best.state(S.Y), best.state(S.PSI), veh.length_m, veh.width_m,
                                s_hint=best.s_m)
    assert np.all(on)
    assert best.stats.nodes_expanded > first.stats.nodes_expanded      # the counts add both searches


def test_cycle_batch_bound_leaves_the_improvement_what_the_first_search_did_not_use(setup):
    """``costs.cycle_max_batches`` is shared: bounded at exactly the batches
    the first search computed (cold caches, so the counts are the same every
    run), nothing is left, the improvement search is skipped and the plan
    is the first search's bit for bit; bounded at that plus
    ``improve_max_batches`` the improvement has its whole budget, and the
    plan is the unbounded planner's bit for bit (it improves from this
    root)."""
    veh, sur, m, cfg = setup
    road = load_road("uturn")
    base = {"improve_weights": (1.2,), "improve_max_batches": 120, "improve_time_max_s": 0.0,
            "w_line_m_per_m2": 0.0}
    st = start_state(road, 12.0)

    def plan(**costs):
        return Planner(m, road, veh, sur, cfg.replace(costs={**base, **costs})).plan(st)

    first = plan(improve_weights=())
    free = plan(cycle_max_batches=0)
    assert free.stats.improved == 1 and first.stats.cache_misses > 0
    tight = plan(cycle_max_batches=first.stats.cache_misses)
    assert tight.stats.improved == 0 and tight.stats.cache_misses == first.stats.cache_misses
    assert np.array_equal(tight.states, first.states) and np.array_equal(tight.inputs, first.inputs)
    loose = plan(cycle_max_batches=first.stats.cache_misses + 120)
    assert loose.stats.improved == 1 and loose.stats.cache_misses == free.stats.cache_misses
    assert np.array_equal(loose.states, free.states) and np.array_equal(loose.inputs, free.inputs)


def test_improvement_search_past_its_backstop_keeps_the_first_plan(setup, first_search_planner):
    """With a backstop already spent when the improvement would start, the
    plan is the first search's."""
    veh, sur, m, cfg = setup
    late = Planner(m, first_search_planner.road, veh, sur,
                   cfg.replace(costs={"improve_weights": (1.2,), "improve_time_max_s": 1e-6, "w_line_m_per_m2": 0.0}))
    st = start_state(first_search_planner.road, 12.0)
    a, b = first_search_planner.plan(st), late.plan(st)
    assert b.stats.improved == 0
    assert np.array_equal(a.states, b.states) and np.array_equal(a.inputs, b.inputs)


def test_a_first_search_past_its_deadline_returns_its_deepest_partial_plan(setup, first_search_planner):
    """``timing.search_deadline_s``: with a deadline spent at once, the first
    search still closes its root, then stops (``late``, flagged in the
    stats) with a one-primitive plan that stays on the road; without the
    deadline the same root reaches the horizon and is not late."""
    veh, sur, m, cfg = setup
    road = first_search_planner.road
    late = Planner(m, road, veh, sur, cfg.replace(timing={"search_deadline_s": 1e-9},
                                                  costs={"improve_weights": (1.2,), "w_line_m_per_m2": 0.0}))
    st = start_state(road, 12.0)
    p, free = late.plan(st), first_search_planner.plan(st)
    assert p.stats.late and p.stats.stop_reason == "late" and p.stats.nodes_expanded == 1
    assert p.feasible and p.depth == 1 and p.stats.improved == 0
    on = road.footprint_on_road(p.state(S.X), p.state(S.Y), p.state(S.PSI), veh.length_m, veh.width_m, s_hint=p.s_m)
    assert np.all(on)
    assert not free.stats.late and free.stats.stop_reason == "horizon"
    assert free.depth == cfg.timing.horizon_primitives


def test_a_search_keeps_an_absolute_deadline_given_to_it(setup, first_search_planner):
    """``Planner.plan(deadline_s=...)`` (the reference fallback's second
    search keeps its cycle's deadline): a deadline already past stops the
    search after its root (a late one-primitive plan), where the config's
    own deadline would count 0.79 s from the call; one an hour away gives
    the plan without any deadline, bit for bit. Without ``realtime`` it is
    ignored."""
    veh, sur, m, cfg = setup
    road = first_search_planner.road
    timed = Planner(m, road, veh, sur, cfg.replace(timing={"search_deadline_s": 0.79},
                                                   costs={"improve_weights": (), "w_line_m_per_m2": 0.0}))
    st = start_state(road, 12.0)
    past = timed.plan(st, deadline_s=time.perf_counter() - 1.0)
    assert past.stats.late and past.stats.nodes_expanded == 1 and past.feasible and past.depth == 1
    far = timed.plan(st, deadline_s=time.perf_counter() + 3600.0)
    free = first_search_planner.plan(st)
    assert not far.stats.late and np.array_equal(far.states, free.states) and np.array_equal(far.inputs, free.inputs)
    waits = timed.plan(st, realtime=False, deadline_s=time.perf_counter() - 1.0)
    assert not waits.stats.late and np.array_equal(waits.states, free.states)


@pytest.mark.parametrize("candidates", [1, 3])
def test_a_search_without_a_safe_horizon_node_returns_a_deepest_node_with_a_recovery(setup, monkeypatch, candidates):
    """``terminal.failsafe_partial_candidates``: a search stopped on its node
    budget (10 nodes, short of the horizon) checks its deepest, furthest
    node for a recovery, then, with more candidates, the next deepest ones
    furthest first. Here only the second node tried has one (the check is
    replaced): with 1 candidate the plan is the search's choice, unsafe;
    with 3 it ends at that second node, as deep, not further along, safe."""
    veh, sur, m, cfg = setup
    road = load_road("uturn")
    planner = Planner(m, road, veh, sur, cfg.replace(timing={"max_expansions": 10},
                                                     costs={"improve_weights": ()},
                                                     terminal={"failsafe_partial_candidates": candidates}))
    tried = []

    def second_is_safe(pose, key):
        tried.append(pose)
        return len(tried) == 2

    st = start_state(road, 12.0)
    choice = planner.plan(st)                  # the real check, before the replacement
    monkeypatch.setattr(planner, "has_recovery", second_is_safe)
    p = planner.plan(st)
    assert p.stats.stop_reason == "budget" and 1 <= p.depth < cfg.timing.horizon_primitives
    assert p.depth == choice.depth
    if candidates == 1:
        assert len(tried) == 1 and not p.tail_safe
        assert np.array_equal(p.node_states[-1], choice.node_states[-1])
    else:
        assert len(tried) == 2 and p.tail_safe
        assert tried[1][3] <= tried[0][3]                   # furthest first
        assert p.s_m[-1] == pytest.approx(tried[1][3], abs=0.5)
        assert not np.array_equal(p.node_states[-1], choice.node_states[-1])


def test_first_search_batch_bound_stops_it_at_that_many_batches(setup):
    """``timing.max_batches`` bounds the first search's primitive batches
    (cold caches, so the counts are the same every run): bounded at half of
    what the free search computed, it stops on ``batches`` short of the
    horizon; bounded above it, the plan is the free search's bit for bit."""
    veh, sur, m, cfg = setup
    road = load_road("uturn")
    st = start_state(road, 12.0)

    def plan(n):
        return Planner(m, road, veh, sur, cfg.replace(timing={"max_batches": n},
                                                      costs={"improve_weights": (), "w_line_m_per_m2": 0.0})).plan(st)

    free = plan(0)
    assert free.stats.stop_reason == "horizon" and free.stats.cache_misses > 20
    half = plan(free.stats.cache_misses // 2)
    assert half.stats.stop_reason == "batches" and not half.stats.late
    assert free.stats.cache_misses // 2 <= half.stats.cache_misses < free.stats.cache_misses
    assert half.feasible and half.depth < free.depth
    loose = plan(free.stats.cache_misses + 1)
    assert np.array_equal(loose.states, free.states) and np.array_equal(loose.inputs, free.inputs)


def test_an_alternative_leaves_the_failing_primitive_then_the_one_before(setup):
    veh, sur, m, cfg = setup
    planner = Planner(m, load_road("uturn"), veh, sur, cfg)
    assert planner.alternative(100, 300) is None                 # no search yet
    first = planner.plan(start_state(planner.road, 12.0))
    M, k = cfg.timing.steps_per_primitive, cfg.timing.horizon_primitives
    assert first.depth == k and first.tail_safe

    def boundaries(p):
        return [tuple(np.round(p.node_states[i], 9)) for i in range(p.depth + 1)]

    fault = 4 * M + M // 2                                       # a sample inside the fifth primitive
    alt = planner.alternative(fault, 300)
    assert alt is not None and alt.depth == k and alt.tail_safe
    # the same first four primitives, another fifth
    assert boundaries(alt)[:5] == boundaries(first)[:5] and boundaries(alt)[5] != boundaries(first)[5]
    np.testing.assert_array_equal(alt.states[:4 * M + 1], first.states[:4 * M + 1])
    assert alt.stats.nodes_expanded <= 300 and math.isfinite(alt.stats.cost_m)
    X, Y, P = alt.state(S.X), alt.state(S.Y), alt.state(S.PSI)
    assert np.all(planner.road.footprint_on_road(X, Y, P, veh.length_m, veh.width_m, s_hint=alt.s_m))
    # a fault in the same primitive again: the fourth primitive changes
    again = planner.alternative(fault, 300)
    assert again is not None and again.depth == k
    assert boundaries(again)[:4] == boundaries(first)[:4] and boundaries(again)[4] != boundaries(first)[4]
    # a fresh plan from the same root is the first plan again, bit for bit
    np.testing.assert_array_equal(planner.plan(start_state(planner.road, 12.0)).states, first.states)


@pytest.mark.parametrize("fallback", [True, False])
def test_a_measured_car_without_room_for_the_extra_margin_keeps_the_search_margin(setup, fallback):
    """A tracked planner whose extra clearance (2 m) no child of the root can
    keep on a 6 m straight (the car is 1.8 m wide): with
    ``closed_loop.root_margin_fallback`` the root's children need only the
    search margin, so the plan has its first primitive, on the road; without
    it the cycle has no plan. Below the root every primitive keeps the
    extra margin either way, so the plan stops there."""
    veh, sur, m, cfg = setup
    road = straight_road(200.0, 6.0)
    tight = cfg.replace(closed_loop={"extra_margin_m": 2.0, "root_margin_fallback": fallback,
                                     "root_local_sagitta": False})
    planner = Planner(m, road, veh, sur, tight, tracked=True)
    p = planner.plan(start_state(road, 15.0, s_m=20.0))
    if fallback:
        assert p.feasible and p.depth == 1
        assert np.all(np.abs(p.d_m) + 0.5 * veh.width_m < 3.0)
    else:
        assert not p.feasible


@pytest.mark.parametrize("local", [True, False])
def test_a_measured_car_near_an_edge_is_checked_against_the_bends_near_it(setup, local):
    """A tracked planner on a 12 m wide road: 80 m straight, then a bend whose
    inside edge has a radius of 1 m (the road's tightest, so the road-wide
    sagitta of a chord between two road checks is large). The measured car
    runs along the straight 0.12 m from its left edge at 15 m/s, nearer
    than the road-wide rule's clearance, so no child passes that rule, not
    even with the search margin alone. With ``closed_loop.root_local_sagitta``
    its children are checked against the straight's own edges (a sagitta of
    about nothing): the plan has a first primitive, every sample on the road
    and its end the search margin inside the edges; without it the cycle has
    no plan."""
    veh, sur, m, cfg = setup
    half = 6.0
    road = road_from_segments("straight_then_hairpin", [{"straight": {"length_m": 80.0}},
                                                       {"arc": {"radius_m": 7.0, "angle_deg": 90.0,
                                                                "direction": "left"}},
                                                       {"straight": {"length_m": 60.0}}],
                              closed=False, width_left_m=half, width_right_m=half)
    tracked = cfg.replace(closed_loop={"root_local_sagitta": local})
    planner = Planner(m, road, veh, sur, tracked, tracked=True)
    assert planner.inside_edge_radius_m == pytest.approx(1.0, abs=0.05)
    assert not planner.local_sagitta
    gap = 0.12                                          # the car's left corners this far inside the left edge
    state = start_state(road, 15.0, s_m=20.0, d_m=half - gap - 0.5 * veh.width_m)
    p = planner.plan(state)
    if not local:
        assert not p.feasible
        return
    assert p.feasible
    S = StateIndex
    on = road.footprint_on_road(p.states[:, S.X], p.states[:, S.Y], p.states[:, S.PSI], veh.length_m,
                                veh.width_m)
    assert np.all(on)
    m_per = (len(p.t_s) - 1) // p.depth
    end = p.states[m_per]
    corners_d = road.to_frenet(end[S.X], end[S.Y])[1] + 0.5 * veh.width_m
    assert corners_d < half - cfg.road.road_margin_m


@pytest.mark.parametrize("fallback", [True, False])
def test_a_measured_car_whose_children_all_fail_the_lateral_prune_may_brake_out(setup, shared_dir, fallback):
    """A real failure's state: a tracked car on Oschersleben (D 10 % up,
    planned on that surface) at s = 373 m, after a drift, 2.2 m left of the
    centreline at 17.4 m/s, braking and turning out of it. All 39 children
    that keep the road fail the lateral prune (at constant speed they could
    not turn away from the edge in time), so the cycle had no plan and the
    drive ended ``no_plan``. With ``closed_loop.root_lateral_fallback`` the
    root's children skip that prune and brake: the plan spans the whole
    horizon on the road, its first node is one the prune would have
    dropped, and every deeper node passes it."""
    from planner.drive import plant_limited_config
    from planner.friction import scaled_surface
    from planner.plant import load_plant
    from planner.state import State
    from esm.manifold import load_or_build

    veh, gravel, _, cfg = setup
    surface = scaled_surface(gravel, 1.1)
    road = load_road(str(shared_dir / "data" / "tracks" / "Oschersleben.csv"))
    tracked = plant_limited_config(cfg, load_plant("lagged").on_nominal(veh, gravel))
    planner = Planner(load_or_build(veh, surface), road, veh, surface,
                      tracked.replace(closed_loop={"root_lateral_fallback": fallback}), tracked=True)
    x, y, psi, v, beta, r, delta, lam, s_unwrapped = (-353.618586, 100.512703, -3.286514, 17.4387477, 0.153363238,
                                                     -0.919844371, 0.00627981851, -0.499888993, 4062.97534)
    state = State.from_arrays(np.array([x, y, psi, v, beta, r]), np.array([delta, lam]))
    s_ref = s_unwrapped - road.length_m
    p = planner.plan(state, 0.0, s_ref)
    if not fallback:
        assert not p.feasible
        return
    assert p.feasible and p.tail_safe and p.depth == cfg.timing.horizon_primitives
    S = StateIndex
    assert np.all(road.footprint_on_road(p.states[:, S.X], p.states[:, S.Y], p.states[:, S.PSI], veh.length_m,
                                         veh.width_m))
    nodes = p.node_states
    s_n, d_n = road.to_frenet(nodes[:, S.X], nodes[:, S.Y])
    viable = planner.laterally_viable(road.unwrap_progress(s_n, s_ref), d_n, nodes[:, S.PSI] + nodes[:, S.BETA],
                                      nodes[:, S.V])
    assert not viable[1] and np.all(viable[2:])


def test_a_measured_car_past_the_sideways_speed_bound_still_has_a_plan(setup, shared_dir):
    """A real failure's state: a tracked car on Oschersleben (mass 10 % up,
    planned on the nominal car) at s = 3597 m, 0.9 s into a flick entered at
    30 m/s on full right lock: 29.1 m/s at beta 0.78 rad (20.5 m/s
    sideways), yawing at -1.57 rad/s. With ``primitives.side_speed_max_mps``
    = 17 m/s every one of its children goes sideways faster than that (the
    car itself does), so the bound holds at the root only if some child
    keeps it: the plan's first primitive passes the bound (the measured car
    is where it is) and every later sample keeps it."""
    from planner.drive import plant_limited_config
    from planner.plant import load_plant
    from planner.state import State
    from esm.manifold import load_or_build

    veh, gravel, _, cfg = setup
    road = load_road(str(shared_dir / "data" / "tracks" / "Oschersleben.csv"))
    tracked = plant_limited_config(cfg.replace(closed_loop={"side_speed_max_mps": 17.0}),
                                   load_plant("lagged").on_nominal(veh, gravel))
    assert tracked.primitives.side_speed_max_mps == 17.0
    planner = Planner(load_or_build(veh, gravel), road, veh, gravel, tracked, tracked=True)
    x, y, psi, v, beta, r, delta, lam, s_ref = (93.577399, -29.6357414, -4.31521115, 29.0869446, 0.784774945,
                                                -1.57361524, -0.599775672, -0.0752526343, 3597.00554)
    from planner.primitives import StartKey
    assert planner.library.batch(StartKey(v, beta, r, delta, lam)).side_speed_max_mps.min() > 17.0
    state = State.from_arrays(np.array([x, y, psi, v, beta, r]), np.array([delta, lam]))
    p = planner.plan(state, 0.0, s_ref)
    assert p.feasible and p.depth >= 2
    S = StateIndex
    assert np.all(road.footprint_on_road(p.states[:, S.X], p.states[:, S.Y], p.states[:, S.PSI], veh.length_m,
                                         veh.width_m))
    side = p.states[:, S.V] * np.abs(np.sin(p.states[:, S.BETA]))
    M = cfg.timing.steps_per_primitive
    assert side[:M + 1].max() > 17.0
    assert np.all(side[M + 1:] <= 17.0 + 1e-9)


@pytest.mark.parametrize("side_max, retried", [(20.0, False), (1.0, True)])
def test_the_ladder_without_the_sideways_speed_bound_runs_only_when_the_bound_removed_a_child(setup, side_max,
                                                                                              retried):
    """A measured car (a tracked planner's root) 8 m outside the U-turn's
    straight at 10 m/s: every child fails the road check, so there is no
    plan. At 10 m/s no child goes sideways faster than 20 m/s, so the ladder
    without the bound would find none either and is not run; under a 1 m/s
    bound some child passes it, and the ladder is run again without it
    (and finds nothing on the road either)."""
    from planner.drive import plant_limited_config
    from planner.plant import load_plant
    from planner.primitives import StartKey
    from planner.state import State

    veh, gravel, m, cfg = setup
    road = load_road("uturn")
    tracked = plant_limited_config(cfg.replace(closed_loop={"side_speed_max_mps": side_max}),
                                   load_plant("lagged").on_nominal(veh, gravel))
    planner = Planner(m, road, veh, gravel, tracked, tracked=True)
    x, y = road.to_cartesian(np.array([10.0]), np.array([road.w_left(np.array([10.0]))[0] + 8.0]))
    psi = float(road.theta(np.array([10.0]))[0])
    state = State.from_arrays(np.array([float(x[0]), float(y[0]), psi, 10.0, 0.0, 0.0]), np.array([0.0, 0.3]))
    key = StartKey(10.0, 0.0, 0.0, 0.0, 0.3)
    peaks = planner.library.batch(key).side_speed_max_mps
    assert peaks.max() <= 20.0 and (peaks.max() > side_max) == retried
    bounds = []
    inner = planner._children

    def counting(*args, side_bound=True, **kwargs):
        bounds.append(side_bound)
        return inner(*args, side_bound=side_bound, **kwargs)

    planner._children = counting
    p = planner.plan(state, 0.0, 10.0)
    assert not p.feasible
    assert bounds.count(True) >= 2                    # the whole ladder with the bound ran
    assert (False in bounds) == retried
