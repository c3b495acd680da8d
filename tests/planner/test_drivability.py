"""Physics of the primitives: the drivability check against the full model,
and the braking-envelope prune."""
import dataclasses

import numpy as np
import pytest

from esm.equilibria import solve_point
from esm.params import load_surface, load_vehicle
from planner.config import load_planner_config
from planner.drive import drive, start_state
from planner.primitives import PrimitiveLibrary
from planner.road import load_road
from planner.search import Planner
from machine_free import machine_free



@pytest.fixture(scope="module")
def lib(manifold):
    veh, sur = load_vehicle(), load_surface()
    return PrimitiveLibrary(manifold, veh, sur, load_planner_config())


def _ramp(lib, start, end):
    """Linear ramps of (v, beta, r) from start to end over one primitive."""
    tau = np.arange(lib.M + 1) / lib.M
    V, B, R = (np.array([[a + (b - a) * t for t in tau]]) for a, b in zip(start, end))
    return V, B, R


def test_holding_an_equilibrium_is_drivable(lib, vehicle, gravel):
    v, _, _ = solve_point(vehicle, gravel, 15.0, -0.4, guess=(7.0, 0.04, 0.46))
    state = (v, -0.4, v / 15.0)
    assert lib.drivable(*_ramp(lib, state, state))[0]


def test_holding_top_speed_on_a_straight_is_drivable(lib, vehicle):
    state = (vehicle.v_max_mps, 0.0, 0.0)
    assert lib.drivable(*_ramp(lib, state, state))[0]


def test_swinging_the_velocity_by_a_beta_ramp_is_not(lib):
    # beta from -0.38 to +0.3 in 0.8 s at 14 m/s turns the path at over 2 g
    assert not lib.drivable(*_ramp(lib, (14.0, -0.38, 0.29), (14.0, 0.30, -0.20)))[0]


def test_turning_the_path_right_in_a_left_drift_is_not(lib):
    # beta < 0: the velocity is right of the body, every tyre force points
    # left of it, so the path cannot turn right (r + beta' < 0 at speed)
    assert not lib.drivable(*_ramp(lib, (16.0, -0.5, 0.2), (16.0, -0.9, 0.2)))[0]


def test_kept_children_of_a_drifting_start_respect_the_friction_circle(lib, manifold, gravel, vehicle):
    # independent bound: the tyres cannot accelerate the car harder than D g
    from planner.primitives import Family, StartKey
    R15 = manifold.R_m[np.argmin(np.abs(manifold.R_m - 15.0))]     # the built radius nearest 15 m
    i = np.flatnonzero(manifold.R_m == R15)[20]
    k = StartKey(manifold.v_mps[i], manifold.beta_rad[i], manifold.yaw_rate_radps[i],
                 manifold.delta_rad[i], manifold.lam[i])
    b = lib.batch(k)
    raw = lib._ramp_targets(k)[0]
    n_ramp = int(np.count_nonzero(b.family != Family.TRANSIENT))
    assert 0 < n_ramp < len(raw)                  # the check keeps some and rejects some
    Ts = lib.Ts
    a_long = (b.v_mps - k.v_mps) / Ts
    a_lat = 0.5 * (b.v_mps + k.v_mps) * (0.5 * (b.r_radps + k.r_radps) + (b.beta_rad - k.beta_rad) / Ts)
    esm_rows = b.family == 0
    limit = gravel.D * vehicle.gravity_mps2 + lib.config.primitives.feasibility_tol_mps2 + 0.5
    assert np.all(np.hypot(a_long, a_lat)[esm_rows] <= limit)


def test_no_child_is_above_the_braking_envelope(manifold):
    veh, sur = load_vehicle(), load_surface()
    road = load_road("uturn")
    pl = Planner(manifold, road, veh, sur, machine_free())
    plan = pl.plan(start_state(road, 12.0))
    s_nodes, _ = road.to_frenet(plan.node_states[:, 0], plan.node_states[:, 1])
    over = pl.envelope_bound.overspeed_mps(s_nodes[1:], plan.node_states[1:, 3])
    assert plan.depth >= 1 and np.all(over <= 0.0)


class ShortPlanner:
    """Wraps a planner; cuts the plan of the given cycle to one primitive."""

    def __init__(self, inner, cycle):
        self.inner, self.cycle, self.calls = inner, cycle, 0
        self.road, self.config, self.vehicle = inner.road, inner.config, inner.vehicle

    def plan(self, state, t0_s=0.0, s_ref_m=None, keep_tree=False, realtime=True):
        k, self.calls = self.calls, self.calls + 1
        p = self.inner.plan(state, t0_s, s_ref_m, keep_tree, realtime)
        if k == self.cycle and p.depth > 1:
            n = self.inner.config.timing.steps_per_primitive + 1
            p = dataclasses.replace(p, t_s=p.t_s[:n], states=p.states[:n], inputs=p.inputs[:n], s_m=p.s_m[:n],
                                    d_m=p.d_m[:n], node_states=p.node_states[:2], families=p.families[:1])
        return p


def test_a_shorter_new_plan_does_not_replace_the_committed_one(manifold):
    veh, sur = load_vehicle(), load_surface()
    road = load_road("uturn")
    pl = Planner(manifold, road, veh, sur, machine_free())
    res = drive(ShortPlanner(pl, 2), start_state(road, 12.0))
    assert res.kept_plans >= 1
    assert res.status == "finished" and res.on_road
