"""The pieces that make laps complete: transient primitives in plans, the
road check between sparse checks, the fail-safe tail, starts anywhere."""
from pathlib import Path

import numpy as np
import pytest

from esm.model import StateIndex as S
from esm.simulate import simulate
from planner.config import load_planner_config
from planner.drive import drive, drive_scenario, start_state
from planner.primitives import Family, StartKey
from planner.road import load_road, road_from_segments, straight_road
from planner.search import Planner
from machine_free import machine_free

FIXTURES = Path(__file__).parent / "fixtures"


@pytest.fixture(scope="module")
def cfg():
    return machine_free()


def test_transient_primitives_of_a_plan_reproduce_its_states(manifold, vehicle, gravel, cfg):
    """Fed open loop from each primitive's start, the plan's inputs give its
    states: transient primitives exactly (to the integration step)."""
    road = load_road("uturn")
    plan = Planner(manifold, road, vehicle, gravel, cfg).plan(start_state(road, 12.0))
    M = cfg.timing.steps_per_primitive
    tr = np.flatnonzero(plan.families == Family.TRANSIENT)
    assert len(tr) >= 1
    for j in tr:
        sl = slice(j * M, (j + 1) * M + 1)
        # from the plan's own state (the search integrated the child from its
        # parent's lattice-snapped state, within a lattice step of it)
        sim = simulate(vehicle, gravel, plan.states[sl][0], plan.t_s[sl], plan.inputs[sl], dt_max_s=0.002)
        err = sim.states[-1] - plan.states[sl][-1]
        assert np.hypot(err[S.X], err[S.Y]) < 0.1 and abs(err[S.PSI]) < 0.02


def test_a_corner_straying_between_sparse_checks_is_caught(manifold, vehicle, gravel, cfg):
    """A path whose checked samples sit 0.2 m inside the edge but bulges
    0.3 m sideways between checks: the old rule (margin only) accepts it, the
    clearance with the stray refuses it, and the bulge is really off the road."""
    planner = Planner(manifold, straight_road(200.0, 6.0), vehicle, gravel, cfg)
    lib = planner.library
    M, stride = lib.M, lib.check_stride
    j = np.arange(M + 1)
    X = (10.0 * j / M)[None, :]
    Y = (0.3 * np.abs(np.sin(np.pi * j / stride)))[None, :]         # 0 at every check, 0.3 m between
    psi = np.zeros_like(X)
    stray, chord = lib._between_checks(X, Y, psi)
    bulge = 0.3 * np.max(np.abs(np.sin(np.pi * np.arange(stride + 1) / stride)))   # the largest sample
    assert stray[0] == pytest.approx(bulge, abs=1e-9)
    # The car 2.0 m left of the centreline: its left corners 0.0 .. 0.3 m from the 3 m edge ...
    y0 = 3.0 - 0.5 * vehicle.width_m - 0.2                          # checked corners 0.2 m inside
    e_check = 0.2
    assert e_check >= cfg.road.road_margin_m                         # the margin alone would pass it
    batch = lib.batch(StartKey(10.0, 0.0, 0.0, 0.0, 0.0))
    need = cfg.road.road_margin_m + stray[0] + chord[0] ** 2 / (8.0 * planner.inside_edge_radius_m)
    assert need > e_check                                            # ... the clearance does not
    assert np.all(planner.required_clearance_m(batch) >= cfg.road.road_margin_m + batch.stray_m)
    on = planner.road.footprint_on_road(20.0 + X[0], y0 + Y[0], psi[0], vehicle.length_m, vehicle.width_m)
    assert np.all(on[::stride]) and not np.all(on)                  # really off the road between checks


def test_fail_safe_tail_accepts_a_centred_straight_and_rejects_heading_off(manifold, vehicle, gravel, cfg):
    road = straight_road(300.0, 10.0)
    planner = Planner(manifold, road, vehicle, gravel, cfg)
    key = StartKey(15.0, 0.0, 0.0, 0.0, 0.0)
    assert planner.has_recovery((50.0, 0.0, 0.0, 50.0), key)
    # 1.5 m from the right edge, heading 50 degrees into it at 20 m/s
    x, y = 50.0, -2.5
    assert not planner.has_recovery((x, y, -0.87, 50.0), StartKey(20.0, 0.0, 0.0, 0.0, 0.0))


def test_the_new_default_takes_an_s_bend_the_previous_one_could_not(manifold, vehicle, gravel, cfg):
    road = load_road(FIXTURES / "s_bend.yaml")
    old = load_planner_config(FIXTURES / "previous_default.yaml")
    start = start_state(road, 14.0)
    before = drive(Planner(manifold, road, vehicle, gravel, old), start)
    after = drive(Planner(manifold, road, vehicle, gravel, cfg), start)
    assert not before.completed
    assert after.completed and after.on_road and after.failed_plans == 0
    assert after.family_share.get("transient", 0.0) > 0.0
    assert sum(after.family_share.values()) == pytest.approx(1.0)


def test_a_lap_started_anywhere_ends_where_it_started(manifold, vehicle, gravel, cfg):
    oval = road_from_segments("oval", [{"straight": {"length_m": 60.0}},
                                       {"arc": {"radius_m": 25.0, "angle_deg": 180.0, "direction": "left"}},
                                       {"straight": {"length_m": 60.0}},
                                       {"arc": {"radius_m": 25.0, "angle_deg": 180.0, "direction": "left"}}],
                              closed=True, width_left_m=5.0, width_right_m=5.0)
    s0 = 20.0
    res = drive(Planner(manifold, oval, vehicle, gravel, cfg), start_state(oval, 12.0, s_m=s0))
    assert res.completed and res.on_road
    s = res.trajectory.s_m
    assert s[0] == pytest.approx(s0, abs=1e-6)
    assert s[-1] == pytest.approx(s0 + oval.length_m, abs=0.5)       # cut at the line, within one step
    assert len(res.lap_times_s) == 1 and res.lap_times_s[0] == pytest.approx(res.finish_time_s)


def test_drive_scenario_rejects_a_start_off_the_road_arc_length(tmp_path):
    from planner.errors import PlannerError
    with pytest.raises(PlannerError, match="s0"):
        drive_scenario("uturn", 12.0, s0_m=500.0, cache_dir=tmp_path)


def test_esm_ramp_inputs_drive_the_model_along_the_ramp(manifold, vehicle, gravel, cfg):
    """The ESM family's inputs are the ones that drive each ramp on the model
    (least squares at every sample), not a blend of the two equilibria's
    inputs. Fed open loop from the start equilibrium for one primitive, they
    end nearer the ramp's end than the blend does: measured median 0.12 m
    against 0.38 m, heading 0.010 rad."""
    from esm.model import StateIndex as S
    from planner.primitives import PrimitiveLibrary
    lib = PrimitiveLibrary(manifold, vehicle, gravel, cfg, compiled=False)
    new, old = [], []
    for R, bt in [(-15.0, 0.4), (24.7, -0.6), (-40.0, 0.2)]:
        beta, r = round(bt, 2), round(float(np.sign(R)) * 0.01 * round(100 * abs(_v_on(manifold, R, bt) / R)), 2)
        v, d, lam, ok = lib.maps.lookup(np.array([beta]), np.array([r]))
        assert ok[0]
        k = StartKey(float(v[0]), beta, r, float(d[0]), float(lam[0]))
        b = lib.batch(k)
        esm = np.flatnonzero(b.family == Family.ESM)
        assert len(esm) >= 10
        t = np.arange(lib.M + 1) * lib.dt
        x0 = np.zeros(6)
        x0[S.V], x0[S.BETA], x0[S.R] = k.v_mps, k.beta_rad, k.r_radps
        for j in esm[:: max(1, len(esm) // 12)]:
            fs = lib.fine(k, int(j))
            blend = np.column_stack([np.linspace(k.delta_rad, b.delta_rad[j], lib.M + 1),
                                     np.linspace(k.lam, b.lam[j], lib.M + 1)])
            for u, out in ((np.column_stack([fs.delta_rad, fs.lam]), new), (blend, old)):
                end = simulate(vehicle, gravel, x0, t, u, dt_max_s=0.005).states[-1]
                out.append((np.hypot(end[S.X] - fs.x_m[-1], end[S.Y] - fs.y_m[-1]), abs(end[S.PSI] - fs.psi_rad[-1])))
    new, old = np.median(np.array(new), axis=0), np.median(np.array(old), axis=0)
    assert new[0] < 0.15 and new[1] < 0.02
    assert new[0] < 0.5 * old[0]


def _v_on(manifold, R_m, beta_rad):
    """Speed of the manifold's equilibrium nearest (R, beta)."""
    i = int(np.argmin(np.abs(manifold.R_m - R_m) / abs(R_m) + np.abs(manifold.beta_rad - beta_rad)))
    return float(manifold.v_mps[i])
