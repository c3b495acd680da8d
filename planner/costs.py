"""The cost terms of the search, one small function per term.

Every term is in metres of progress lost (the unit of the search's cost).
Each function takes the numbers it needs as arrays and its weights from one
section of :class:`planner.config.PlannerConfig`, so the search only decides
where a term applies (step, heuristic, horizon). A weight of 0 turns its term
off; :func:`active_sections` turns every augmentation off at once.

Step cost of a child (a primitive): :func:`progress_lost_m` plus
:func:`change_cost_m`, :func:`edge_cost_m` and :func:`siblings_cost_m`; at
the horizon also :func:`terminal_cost_m`. Cost-to-go (heuristic):
:func:`progress_lost_m` of the bound on the rest of the horizon plus
:func:`overspeed_cost_m`.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from planner.config import CostsConfig, PlannerConfig, TerminalConfig, TimingConfig
from planner.heuristic import EnvelopeBound
from planner.road import Road

#: Stations over ``[s, s + v T]`` at which the mean curvature ahead is read.
CURVATURE_SAMPLES = 5


def active_sections(config: PlannerConfig) -> tuple[CostsConfig, TerminalConfig]:
    """The cost and terminal sections as the search applies them: as given,
    or with ``costs.augmentations_enabled`` false the plain search (every
    augmentation weight 0, heuristic weight 1 and no improvement searches,
    the top-speed bound, no prunes, no line guidance, no terminal terms or terminal value, no goal look-ahead,
    no fail-safe tail)."""
    costs, terminal = config.costs, config.terminal
    if costs.augmentations_enabled:
        return costs, terminal
    plain_costs = dataclasses.replace(
        costs, heuristic_weight=1.0, improve_weights=(), heuristic_envelope=False, prune_lateral=False, prune_obstacles=False,
        prune_overspeed=False,
        w_overspeed_m_per_mps=0.0, w_dv_m_per_mps2=0.0, w_dbeta_m_per_rad2=0.0, w_dr_m_per_radps2=0.0,
        w_edge_m=0.0, w_siblings_m=0.0, w_line_m_per_m2=0.0, terminal_extra_primitives=0)
    plain_terminal = dataclasses.replace(
        terminal, w_term_beta_m_per_rad2=0.0, w_term_r_m_per_radps2=0.0, w_term_course_m_per_rad2=0.0,
        w_term_overspeed_m_per_mps2=0.0, goal_lookahead=False, failsafe_enabled=False, failsafe_extend=False)
    return plain_costs, plain_terminal


# ------------------------------------------------------------------ step cost

def progress_lost_m(distance_m: np.ndarray, v_max_mps: float, timing: TimingConfig,
                    n_primitives: int = 1) -> np.ndarray:
    """Metres lost against driving ``n_primitives`` primitives at top speed:
    ``v_max n Ts - distance`` (``distance_m`` [m] the progress made or bounded,
    ``v_max_mps`` [m/s], ``Ts`` = ``timing.primitive_duration_s``)."""
    return v_max_mps * n_primitives * timing.primitive_duration_s - distance_m


def change_cost_m(dv_mps: np.ndarray, dbeta_rad: np.ndarray, dr_radps: np.ndarray,
                  costs: CostsConfig) -> np.ndarray:
    """Cost [m] of a primitive's change of speed [m/s], side-slip [rad] and
    yaw rate [rad/s]: ``w_dv dv^2 + w_dbeta dbeta^2 + w_dr dr^2``."""
    return (costs.w_dv_m_per_mps2 * dv_mps ** 2 + costs.w_dbeta_m_per_rad2 * dbeta_rad ** 2
            + costs.w_dr_m_per_radps2 * dr_radps ** 2)


def change_cost_on(costs: CostsConfig) -> bool:
    """True if any weight of :func:`change_cost_m` is non-zero."""
    return costs.w_dv_m_per_mps2 > 0.0 or costs.w_dbeta_m_per_rad2 > 0.0 or costs.w_dr_m_per_radps2 > 0.0


def edge_cost_m(edge_distance_m: np.ndarray, margin_m: float, costs: CostsConfig) -> np.ndarray:
    """Cost [m] of passing near the road edge: ``w_edge`` at the search margin
    (``edge_distance_m`` [m] = ``margin_m``), falling quadratically to 0 at
    ``edge_band_m`` [m] inside it."""
    closeness = np.maximum(0.0, 1.0 - (edge_distance_m - margin_m) / costs.edge_band_m)
    return costs.w_edge_m * np.square(closeness)


def siblings_cost_m(n_feasible: int, n_children: int, costs: CostsConfig) -> float:
    """Cost [m] of a node whose siblings are mostly infeasible:
    ``w_siblings`` times the infeasible share ``1 - n_feasible / n_children``."""
    return costs.w_siblings_m * (1.0 - n_feasible / n_children)


def overspeed_cost_m(overspeed_mps: np.ndarray, costs: CostsConfig) -> np.ndarray:
    """Cost-to-go [m] of the speed [m/s] a node is above the braking envelope
    at its station: ``w_overspeed`` per m/s."""
    return costs.w_overspeed_m_per_mps * overspeed_mps


# ------------------------------------------------------------ terminal terms

def terminal_terms_on(terminal: TerminalConfig) -> bool:
    """True if any terminal-viability weight is non-zero."""
    return (terminal.w_term_beta_m_per_rad2 > 0.0 or terminal.w_term_r_m_per_radps2 > 0.0
            or terminal.w_term_course_m_per_rad2 > 0.0 or terminal.w_term_overspeed_m_per_mps2 > 0.0)


def mean_curvature_ahead(road: Road, s_m: np.ndarray, v_mps: np.ndarray, terminal: TerminalConfig) -> np.ndarray:
    """Mean road curvature [1/m] over ``[s, s + v T]`` (``T`` =
    ``terminal.terminal_lookahead_s``), from :data:`CURVATURE_SAMPLES` stations."""
    frac = np.linspace(0.0, 1.0, CURVATURE_SAMPLES)
    sa = s_m[..., None] + (v_mps * terminal.terminal_lookahead_s)[..., None] * frac
    return np.mean(road.kappa(road.wrap_s(sa)), axis=-1)


def terminal_slip_cost_m(beta_rad: np.ndarray, kappa_ahead_1pm: np.ndarray, terminal: TerminalConfig) -> np.ndarray:
    """Cost [m] of the side-slip [rad] the road ahead does not call for:
    ``w_beta b^2`` with ``b = max(0, |beta| - beta_free)`` when the car drifts
    into the curve ahead (``sgn(kappa) beta < 0``: left curves want
    ``beta < 0``), else ``b = |beta|``; ``kappa`` below
    ``terminal_kappa_straight_1pm`` counts as straight (all slip unwanted)."""
    sgn = np.where(np.abs(kappa_ahead_1pm) < terminal.terminal_kappa_straight_1pm, 0.0, np.sign(kappa_ahead_1pm))
    b = np.where(sgn * beta_rad < 0.0, np.maximum(0.0, np.abs(beta_rad) - terminal.terminal_beta_free_rad),
                 np.abs(beta_rad))
    return terminal.w_term_beta_m_per_rad2 * b * b


def terminal_yaw_rate_cost_m(r_radps: np.ndarray, v_mps: np.ndarray, kappa_ahead_1pm: np.ndarray,
                             terminal: TerminalConfig) -> np.ndarray:
    """Cost [m] of the gap between the yaw rate [rad/s] and the one the road
    ahead asks for at this speed [m/s]: ``w_r (r - v kappa)^2``."""
    return terminal.w_term_r_m_per_radps2 * np.square(r_radps - v_mps * kappa_ahead_1pm)


def terminal_course_cost_m(psi_rad: np.ndarray, beta_rad: np.ndarray, theta_rad: np.ndarray,
                           terminal: TerminalConfig) -> np.ndarray:
    """Cost [m] of the course error against the road heading ``theta_rad``
    [rad]: ``w_course e^2``, ``e = psi + beta - theta`` wrapped to [-pi, pi)."""
    err = np.mod(psi_rad + beta_rad - theta_rad + math.pi, 2.0 * math.pi) - math.pi
    return terminal.w_term_course_m_per_rad2 * err * err


def terminal_overspeed_cost_m(s_m: np.ndarray, v_mps: np.ndarray, envelope: EnvelopeBound,
                              terminal: TerminalConfig) -> np.ndarray:
    """Cost [m] of the speed [m/s] above ``share`` times the braking envelope
    at the station ``s_m`` [m] (``share`` = ``terminal_envelope_share``):
    ``w_v max(0, v - share v_env(s))^2``."""
    share = terminal.terminal_envelope_share
    over = share * envelope.overspeed_mps(s_m, v_mps / share)
    return terminal.w_term_overspeed_m_per_mps2 * over * over


def terminal_cost_m(road: Road, envelope: EnvelopeBound | None, s_m: np.ndarray, psi_rad: np.ndarray,
                    v_mps: np.ndarray, beta_rad: np.ndarray, r_radps: np.ndarray,
                    terminal: TerminalConfig) -> np.ndarray:
    """Terminal viability [m] of nodes at stations ``s_m`` [m] with yaw
    ``psi_rad``, speed ``v_mps``, side-slip ``beta_rad`` and yaw rate
    ``r_radps``: how badly each state suits the road that follows. The sum of
    the terms with a non-zero weight (the overspeed term only with an
    ``envelope``); 0 with every weight 0."""
    s = np.asarray(s_m, dtype=float)
    v = np.asarray(v_mps, dtype=float)
    beta = np.asarray(beta_rad, dtype=float)
    cost = np.zeros(np.broadcast(s, v, beta).shape)
    if envelope is not None and terminal.w_term_overspeed_m_per_mps2 > 0.0:
        cost = cost + terminal_overspeed_cost_m(s, v, envelope, terminal)
    w_b, w_r, w_c = terminal.w_term_beta_m_per_rad2, terminal.w_term_r_m_per_radps2, terminal.w_term_course_m_per_rad2
    if w_b == 0.0 and w_r == 0.0 and w_c == 0.0:
        return cost
    k_ahead = mean_curvature_ahead(road, s, v, terminal)
    if w_b > 0.0:
        cost = cost + terminal_slip_cost_m(beta, k_ahead, terminal)
    if w_r > 0.0:
        cost = cost + terminal_yaw_rate_cost_m(np.asarray(r_radps, dtype=float), v, k_ahead, terminal)
    if w_c > 0.0:
        cost = cost + terminal_course_cost_m(np.asarray(psi_rad, dtype=float), beta, road.theta(road.wrap_s(s)),
                                             terminal)
    return cost
