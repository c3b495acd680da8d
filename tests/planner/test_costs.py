"""Each cost term of planner.costs against a value computed by hand."""
import math

import numpy as np
import pytest

from planner import costs as C
from planner.config import load_planner_config


@pytest.fixture(scope="module")
def cfg():
    return load_planner_config().replace(
        timing={"primitive_duration_s": 0.8},
        costs=dict(w_dv_m_per_mps2=0.3, w_dbeta_m_per_rad2=2.0, w_dr_m_per_radps2=1.0, w_edge_m=2.0,
                   edge_band_m=1.0, w_siblings_m=1.5, w_overspeed_m_per_mps=10.0),
        terminal=dict(w_term_beta_m_per_rad2=10.0, w_term_r_m_per_radps2=5.0, w_term_course_m_per_rad2=2.0,
                      w_term_overspeed_m_per_mps2=3.0, terminal_envelope_share=0.8, terminal_lookahead_s=1.0,
                      terminal_beta_free_rad=0.3, terminal_kappa_straight_1pm=0.005))


class LinearRoad:
    """Curvature 0.01 s (1/m), heading 0: enough road for the terminal terms."""

    def wrap_s(self, s):
        return np.asarray(s, dtype=float)

    def kappa(self, s):
        return 0.01 * np.asarray(s, dtype=float)

    def theta(self, s):
        return np.zeros_like(np.asarray(s, dtype=float))


class FlatEnvelope:
    """A braking envelope of 10 m/s everywhere."""

    def overspeed_mps(self, s_m, v_mps):
        return np.maximum(0.0, np.asarray(v_mps, dtype=float) - 10.0)


def test_progress_lost_against_top_speed(cfg):
    # One primitive of 0.8 s at 30 m/s is 24 m; 20 m made -> 4 m lost.
    assert C.progress_lost_m(np.array([20.0]), 30.0, cfg.timing)[0] == pytest.approx(4.0, abs=1e-12)
    # Three primitives: 72 m at top speed, 50 m bounded -> 22 m lost.
    assert C.progress_lost_m(50.0, 30.0, cfg.timing, 3) == pytest.approx(22.0, abs=1e-12)


def test_change_cost(cfg):
    cost = C.change_cost_m(np.array([1.0, -2.0]), np.array([0.1, 0.0]), np.array([0.2, 0.0]), cfg.costs)
    assert cost == pytest.approx([0.3 * 1.0 + 2.0 * 0.01 + 1.0 * 0.04, 0.3 * 4.0], abs=1e-12)
    assert C.change_cost_on(cfg.costs)
    assert not C.change_cost_on(load_planner_config().costs)          # default: all three weights 0


def test_edge_cost(cfg):
    margin = 0.05
    e = margin + np.array([0.0, 0.5, 1.0, 3.0])
    assert C.edge_cost_m(e, margin, cfg.costs) == pytest.approx([2.0, 2.0 * 0.25, 0.0, 0.0], abs=1e-12)


def test_siblings_cost(cfg):
    assert C.siblings_cost_m(3, 4, cfg.costs) == pytest.approx(1.5 * 0.25, abs=1e-12)
    assert C.siblings_cost_m(4, 4, cfg.costs) == 0.0


def test_overspeed_cost(cfg):
    assert C.overspeed_cost_m(np.array([0.0, 0.5]), cfg.costs) == pytest.approx([0.0, 5.0], abs=1e-12)


def test_mean_curvature_ahead(cfg):
    # From s = 0 at 10 m/s over 1 s: stations 0, 2.5, 5, 7.5, 10 m, mean curvature 0.01 * 5.
    k = C.mean_curvature_ahead(LinearRoad(), np.array([0.0]), np.array([10.0]), cfg.terminal)
    assert k[0] == pytest.approx(0.05, abs=1e-12)


def test_terminal_slip_cost(cfg):
    t = cfg.terminal
    left = np.full(4, 0.02)                                # a left curve ahead wants beta < 0
    beta = np.array([-0.2, -0.5, 0.2, 0.5])
    # Into the curve: free up to 0.3 rad, then the excess; against it: all of |beta|.
    assert C.terminal_slip_cost_m(beta, left, t) == pytest.approx(10.0 * np.array([0.0, 0.04, 0.04, 0.25]),
                                                                  abs=1e-12)
    # Below terminal_kappa_straight_1pm the road counts as straight: all of |beta| is unwanted.
    assert C.terminal_slip_cost_m(np.array([-0.2]), np.array([0.001]), t)[0] == pytest.approx(0.4, abs=1e-12)


def test_terminal_yaw_rate_cost(cfg):
    # r = 0.3 rad/s against v kappa = 10 * 0.02 = 0.2 rad/s.
    cost = C.terminal_yaw_rate_cost_m(np.array([0.3]), np.array([10.0]), np.array([0.02]), cfg.terminal)
    assert cost[0] == pytest.approx(5.0 * 0.01, abs=1e-12)


def test_terminal_course_cost(cfg):
    t = cfg.terminal
    cost = C.terminal_course_cost_m(np.array([0.1, 0.1 + 2 * math.pi, 3.0]), np.array([0.2, 0.2, 0.5]),
                                    np.zeros(3), t)
    # 0.3 rad, the same a turn later, and 3.5 rad wrapped to 3.5 - 2 pi.
    assert cost == pytest.approx(2.0 * np.array([0.09, 0.09, (3.5 - 2 * math.pi) ** 2]), abs=1e-9)


def test_terminal_overspeed_cost(cfg):
    # share 0.8 of a 10 m/s envelope: 8 m/s free; 10 m/s is 2 m/s over -> 3 * 4.
    cost = C.terminal_overspeed_cost_m(np.zeros(2), np.array([7.0, 10.0]), FlatEnvelope(), cfg.terminal)
    assert cost == pytest.approx([0.0, 12.0], abs=1e-12)


def test_terminal_cost_is_the_sum_of_its_terms(cfg):
    road, env = LinearRoad(), FlatEnvelope()
    # s = 0, v = 10: curvature ahead 0.05 (a left curve); beta = 0.2 against it, r = 0.3,
    # course psi + beta = 0.3, 2 m/s over the envelope share.
    args = (np.array([0.0]), np.array([0.1]), np.array([10.0]), np.array([0.2]), np.array([0.3]))
    total = 10.0 * 0.04 + 5.0 * (0.3 - 0.5) ** 2 + 2.0 * 0.09 + 3.0 * 4.0
    assert C.terminal_cost_m(road, env, *args, cfg.terminal)[0] == pytest.approx(total, abs=1e-12)
    # Without an envelope the overspeed term is off.
    assert C.terminal_cost_m(road, None, *args, cfg.terminal)[0] == pytest.approx(total - 12.0, abs=1e-12)
    # With every weight 0: nothing.
    assert C.terminal_cost_m(road, env, *args, load_planner_config().terminal)[0] == 0.0
    assert C.terminal_terms_on(cfg.terminal) and not C.terminal_terms_on(load_planner_config().terminal)


def test_plain_search_switches_every_augmentation_off(cfg):
    assert C.active_sections(cfg) == (cfg.costs, cfg.terminal)
    plain_costs, plain_terminal = C.active_sections(cfg.replace(costs={"augmentations_enabled": False}))
    assert plain_costs.heuristic_weight == 1.0 and not plain_costs.heuristic_envelope
    assert not (plain_costs.prune_lateral or plain_costs.prune_overspeed or plain_terminal.goal_lookahead)
    assert not C.change_cost_on(plain_costs) and not C.terminal_terms_on(plain_terminal)
    assert plain_costs.w_edge_m == plain_costs.w_siblings_m == plain_costs.w_overspeed_m_per_mps == 0.0
    assert C.active_sections(cfg.replace(costs={"augmentations_enabled": False,
                                                "terminal_extra_primitives": 3}))[0].terminal_extra_primitives == 0
    assert C.active_sections(cfg.replace(costs={"augmentations_enabled": False,
                                                "w_line_m_per_m2": 2.0}))[0].w_line_m_per_m2 == 0.0
