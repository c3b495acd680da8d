"""Refinement: each searched plan turned into a locally optimal one.

The search (the paper's method) runs first and returns a plan made of motion
primitives on a lattice. Its inputs jump between the corners of the input
grid and its corners are quantised, so it is neither smooth nor at the
limit. The refinement solves a nonlinear program over the same horizon, on
the same model and the same road rule, warm-started from the searched plan:

* **Variables**: the Frenet states :class:`FrenetState` ``(s, n, xi, v,
  beta, r)`` and the inputs ``(delta, lam)`` at shooting nodes every
  ``refine.interval_s`` over the plan's horizon. The inputs are linear in
  time between nodes (so their rates are bounded, and a real actuator can
  follow them); the states are joined by RK4 steps of
  :func:`esm.simulate.rk4_step` on :func:`esm.model.dynamics` (multiple
  shooting). The root's states and inputs are fixed: the plan takes over
  from the committed one without a jump.
* **Objective**: the largest progress ``s`` at the horizon's end plus
  ``refine.w_mean_progress`` times its mean over the nodes (in metres: being
  ahead early is what the receding loop drives), less a small cost on the
  squared input rates (``refine.w_rate_m``).
* **Constraints**: at every node all four footprint corners are inside the
  edges by ``refine.road_margin_m``, computed in closed form by
  :func:`planner.road.footprint.corner_offsets` (the OCP's corner rule); the
  input box, the speed range and ``|beta| <= refine.beta_max_rad``; the
  input-rate limits; and the search's terminal requirement: the end speed is
  under the braking envelope (:class:`planner.heuristic.EnvelopeBound`), and
  the end state stays in a box around the searched plan's end, which has a
  recovery (``refine.terminal_*``: speed, side-slip, yaw rate, lateral offset,
  heading, progress and inputs). Near the edge, a node's corner margin is
  the searched plan's own clearance there, so a root close to the edge does
  not make the NLP infeasible.
* **Obstacles** (only on a road with ``road.obstacles``, and only in a
  cycle whose horizon comes near one): a second NLP, built on first use,
  adds the constraints of :mod:`planner.road.obstacle_constraints` (the
  OCP's own builder). Each interval has :data:`_OBSTACLE_SLOTS` slots for
  the convex pieces nearest to the searched plan over it; the car is
  evaluated at its two nodes, its RK4 sub-step and
  :data:`_OBSTACLE_SPLIT` - 1 cubic Hermite points of ``(s, n, xi)`` on
  each sub-step between them, placed in the plane by tables of the
  centreline's x, y and heading over the interval's window. At every point
  every disc of the footprint's cover keeps its radius, the between-point
  inflation and :data:`_OBSTACLE_MARGIN_M` from each piece. No side is
  imposed: the searched plan is clear of the obstacles and the solve stays
  near it; a refined plan that touches one is not committed anyway (the
  planner's exact check of every output sample).
* **The road** enters as parameters: for every interval a window around the
  warm start of the widths (piecewise linear) and of the curvature (piecewise
  constant per cell, from the road heading: :func:`cell_coefficients`), and
  the envelope at the end (:class:`RoadWindows`). So the NLP
  depends on the car, the surface and the settings only: it is built once,
  compiled to C (:func:`esm.common.compiled.compiled_library`, cached on
  disk) and reused on every road.

Solved by Ipopt under a wall-clock cap (``refine.max_wall_time_s``) and an
iteration cap. The refined inputs are then fed to the model from the root
(:meth:`HorizonRefiner.rollout`: Cartesian RK4 at the NLP's own step, the
output samples from the Hermite interpolant), so the refined plan is a full
reference: its states are the model's answer to its inputs. The planner commits it only if
the solve converged, that rollout keeps the footprint on the road at every
output sample (the drive's exact rule), it ends further along the road than
the searched plan, under the braking envelope, and with a recovery (the
fail-safe tail); otherwise it keeps the searched plan and says why
(:data:`FALLBACK_REASONS`).
"""
from __future__ import annotations

import dataclasses
import enum
import logging
import math
import time
from typing import Callable

import casadi as ca
import numpy as np

from esm.common.compiled import compiled_library
from esm.common.sparse_assembly import ccs_union, scatter_matrix
from esm.model import InputIndex, StateIndex, dynamics, kinematics, state_derivative
from esm.params import Surface, Vehicle
from esm.simulate import rk4_step
from planner.config import PlannerConfig
from planner.road import Road
from planner.road.footprint import corner_offsets
from planner.road.obstacle_constraints import (DiscCover, clearance_rows, far_parameters, piece_parameters,
                                               piece_size, split_piece)
from planner.transient import hermite

log = logging.getLogger(__name__)

#: Why a refined plan was not committed (the searched plan was).
FALLBACK_REASONS = ("late", "not_converged", "capped", "off_road", "no_gain", "overspeed", "no_recovery")
#: Trust region of a node's progress behind and ahead of the searched plan's [m].
_BEHIND_M = 3.0
_AHEAD_M = 22.0
#: Spacing of the road tables [m].
_TABLE_DS_M = 1.0
#: Speed margin above the model's lower speed bound [m/s] (v > 0 everywhere).
_V_FLOOR_MPS = 1.0
#: Obstacle pieces per shooting interval of the NLP with obstacles (the nearest to the searched plan).
_OBSTACLE_SLOTS = 3
#: Vertices of a slot's piece (larger convex pieces are split into fans of this many).
_OBSTACLE_VERTICES = 4
#: Discs of the footprint's cover in the obstacle constraints.
_OBSTACLE_DISCS = 5
#: Clearance [m] the refined plan keeps from every obstacle beyond the between-point
#: inflation (it also covers the centreline tables' chords, about 1 cm).
_OBSTACLE_MARGIN_M = 0.1
#: Evaluation points per RK4 sub-step (its start and Hermite points after it).
_OBSTACLE_SPLIT = 3
#: A piece takes a slot of an interval when its bounding circle comes within
#: this distance [m] of the searched plan's chord over the interval.
_OBSTACLE_NEAR_M = 8.0


class FrenetState(enum.IntEnum):
    """States of the refinement NLP (road-relative)."""

    S = 0       # m, progress along the road from the root
    N = 1       # m, lateral offset of the CoG (left positive)
    XI = 2      # rad, yaw relative to the road heading
    V = 3       # m/s, CoG speed
    BETA = 4    # rad, side-slip angle
    R = 5       # rad/s, yaw rate


#: Typical magnitudes of the states and inputs (the NLP's variables are divided by them).
_X_SCALE = np.array([50.0, 2.0, 0.5, 10.0, 0.5, 0.5])
_U_SCALE = np.array([0.25, 0.5])


@dataclasses.dataclass(frozen=True)
class RefineOutcome:
    """What one refinement did.

    Attributes:
        status: ``refined`` (committed), or a reason from :data:`FALLBACK_REASONS`.
        solver_status: Ipopt's return status.
        iterations: Ipopt iterations.
        solve_ms: wall time of the solve and the checks [ms].
        gain_m: progress at the horizon's end beyond the searched plan's [m]
            (of the rollout; NaN if the solve gave nothing to roll out).
        states, inputs: (n, 6) and (n, 2) the refined reference at the plan's
            output times (None unless ``status == 'refined'``).
        s_m, d_m: (n,) its Frenet coordinates (s unwrapped like the plan's).
    """

    status: str
    solver_status: str
    iterations: int
    solve_ms: float
    gain_m: float
    states: np.ndarray | None = None
    inputs: np.ndarray | None = None
    s_m: np.ndarray | None = None
    d_m: np.ndarray | None = None

    @property
    def refined(self) -> bool:
        """True if the refined plan is the one to commit."""
        return self.status == "refined"


def frenet_rhs(vehicle: Vehicle, surface: Surface, z, u, kappa):
    """Time derivative of the Frenet states ``z`` (:class:`FrenetState`)
    under inputs ``u`` (:class:`esm.model.InputIndex`) on a road of curvature
    ``kappa`` [1/m] at the CoG (CasADi symbols): ``s' = v cos(xi + beta) /
    (1 - n kappa)``, ``n' = v sin(xi + beta)``, ``xi' = r - kappa s'`` and
    the body dynamics of :func:`esm.model.dynamics`."""
    F, U = FrenetState, InputIndex
    n, xi, v, beta, r = z[F.N], z[F.XI], z[F.V], z[F.BETA], z[F.R]
    dyn = dynamics(vehicle, surface, v, beta, r, u[U.DELTA], u[U.LAM])
    s_dot = v * ca.cos(xi + beta) / (1.0 - n * kappa)
    out = [None] * len(F)
    out[F.S] = s_dot
    out[F.N] = v * ca.sin(xi + beta)
    out[F.XI] = r - kappa * s_dot
    out[F.V], out[F.BETA], out[F.R] = dyn.v_dot, dyn.beta_dot, dyn.r_dot
    return ca.vertcat(*out)


def cartesian_rhs(vehicle: Vehicle, surface: Surface, x, u):
    """Time derivative of the model's own states ``x``
    (:class:`esm.model.StateIndex`) under inputs ``u`` (CasADi symbols)."""
    S, U = StateIndex, InputIndex
    dyn = dynamics(vehicle, surface, x[S.V], x[S.BETA], x[S.R], u[U.DELTA], u[U.LAM])
    x_dot, y_dot = kinematics(x[S.V], x[S.BETA], x[S.PSI])
    out = [None] * len(S)
    out[S.X], out[S.Y], out[S.PSI] = x_dot, y_dot, x[S.R]
    out[S.V], out[S.BETA], out[S.R] = dyn.v_dot, dyn.beta_dot, dyn.r_dot
    return ca.vertcat(*out)


def _linear_input_step(rhs: Callable, x, ua, ub, h: float, substeps: int):
    """``substeps`` RK4 steps over ``h`` [s] with the inputs linear in time from ``ua`` to ``ub``."""
    return _linear_input_knots(rhs, x, ua, ub, h, substeps)[-1]


def _linear_input_knots(rhs: Callable, x, ua, ub, h: float, substeps: int) -> list:
    """The states after each of the ``substeps`` RK4 steps over ``h`` [s]
    with the inputs linear in time from ``ua`` to ``ub`` (the last is
    :func:`_linear_input_step`'s result)."""
    hs = h / substeps
    out = []
    for k in range(substeps):
        t0 = k * hs

        def f(t, xs, t0=t0):
            w = (t0 + t) / h
            return rhs(xs, (1.0 - w) * ua + w * ub)

        x = rk4_step(f, 0.0, x, hs)
        out.append(x)
    return out


def ramp_coefficients(values: np.ndarray, ds_m: float) -> np.ndarray:
    """Coefficients ``(a, b, c_1 .. c_{M-1})`` (..., M+1) of the piecewise
    linear interpolant of ``values`` (..., M+1) on a grid of spacing ``ds_m``
    from ``o``, as ``f(s) = a + b (s - o) + sum_j c_j max(0, s - o - j ds)``
    (linear extrapolation outside)."""
    slope = np.diff(values, axis=-1) / ds_m
    return np.concatenate([values[..., :1], slope[..., :1], np.diff(slope, axis=-1)], axis=-1)


def cell_coefficients(theta_rad: np.ndarray, ds_m: float) -> np.ndarray:
    """Coefficients (..., M+1) of the piecewise constant curvature whose
    integral over every grid cell is the heading change of the road over it
    (``theta`` (..., M+1) at the grid points): ``(k_0, k_1 - k_0, ...,
    k_{M-1} - k_{M-2}, 0)``, evaluated by :func:`cell_eval`. So the NLP's
    heading relative to the road is exact at every grid point, even across a
    step of the curvature (a straight meeting an arc), where a linear
    interpolant of the curvature would add up to half a cell's turning."""
    k = np.diff(theta_rad, axis=-1) / ds_m
    zero = np.zeros(k.shape[:-1] + (1,))
    return np.concatenate([k[..., :1], np.diff(k, axis=-1), zero], axis=-1)


def cell_eval(coef, origin, s, ds_m: float):
    """The piecewise constant function of :func:`cell_coefficients` at ``s`` (CasADi symbols)."""
    x = s - origin
    out = coef[0]
    for j in range(1, coef.shape[0] - 1):
        out = out + coef[j] * (x >= j * ds_m)
    return out


def ramp_eval(coef, origin, s, ds_m: float):
    """The interpolant of :func:`ramp_coefficients` at ``s`` (CasADi symbols)."""
    x = s - origin
    out = coef[0] + coef[1] * x
    for j in range(2, coef.shape[0]):
        out = out + coef[j] * ca.fmax(0.0, x - (j - 1) * ds_m)
    return out


def _unwrapped_theta(road: Road, s_wrapped: np.ndarray) -> np.ndarray:
    """Road heading [rad] at wrapped stations (..., M+1) of a closed road,
    continuous along the last axis (across the seam too)."""
    return np.unwrap(road.theta(s_wrapped), axis=-1)


class RoadWindows:
    """The road as the NLP sees it: for every shooting interval, curvature,
    left and right widths [and, for the last node, the braking envelope] on
    a local grid of ``_TABLE_DS_M`` around the warm start, as parameters
    (:func:`ramp_coefficients`). A node's progress is bounded to
    ``[s_warm - behind, s_warm + ahead]``, so the grid of the interval
    that starts there covers both of its ends."""

    def __init__(self, interval_m_max: float, behind_m: float, ahead_m: float):
        self.behind_m, self.ahead_m = behind_m, ahead_m
        self.points = int(math.ceil((interval_m_max + behind_m + ahead_m) / _TABLE_DS_M)) + 1
        self.grid_m = np.arange(self.points) * _TABLE_DS_M

    @property
    def n_params(self) -> int:
        """Parameters of one window: its origin, then three coefficient sets."""
        return 1 + 3 * self.points

    def params(self, road: Road, s_root_m: float, s_warm_m: np.ndarray, envelope_mps: Callable | None,
               v_max_mps: float) -> tuple[np.ndarray, np.ndarray]:
        """``(P (n_params, N), P_end (1 + points,))``: the windows of the
        intervals starting at the warm-start stations ``s_warm_m`` (N+1,)
        (from the root), and the envelope's window at the last node."""
        origin = s_warm_m - self.behind_m
        s = s_root_m + origin[:, None] + self.grid_m[None, :]
        sw = road.wrap_s(s)
        theta = _unwrapped_theta(road, sw) if road.closed else road.theta(s)
        tabs = [cell_coefficients(theta, _TABLE_DS_M)] + [ramp_coefficients(f(sw), _TABLE_DS_M)
                                                          for f in (road.w_left, road.w_right)]
        P = np.vstack([origin[None, :-1]] + [t[:-1].T for t in tabs])
        env = envelope_mps(s[-1]) if envelope_mps is not None else np.full(self.points, v_max_mps)
        P_end = np.concatenate([[origin[-1]], ramp_coefficients(np.minimum(env, v_max_mps), _TABLE_DS_M)])
        return P, P_end

    def geometry(self, road: Road, s_root_m: float, s_warm_m: np.ndarray) -> np.ndarray:
        """(3 points, N) the centreline's x, y [m] and heading [rad] on the
        windows of :meth:`params` (:func:`ramp_coefficients`; heading
        continuous across a closed road's start line), for the NLP with obstacles."""
        origin = s_warm_m - self.behind_m
        s = s_root_m + origin[:, None] + self.grid_m[None, :]
        sw = road.wrap_s(s)
        theta = _unwrapped_theta(road, sw) if road.closed else road.theta(s)
        x, y = road.xy(sw)
        tabs = [ramp_coefficients(np.asarray(v, dtype=float), _TABLE_DS_M) for v in (x, y, theta)]
        return np.vstack([tab[:-1].T for tab in tabs])


@dataclasses.dataclass(frozen=True)
class _Solution:
    """A refined solution kept for the next cycle's warm start: the NLP's
    nodes ``z`` (N+1, 6; s from its root) and inputs ``u`` (N+1, 2), its
    multipliers, the rollout it committed, and the shift in nodes to a
    later root on it."""

    z: np.ndarray
    u: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    shift: int = 0


class HorizonRefiner:
    """The horizon NLP of one car, surface and planner config, built once.

    Args:
        vehicle, surface: the car and the surface (the model's numbers).
        config: the planner config (``timing`` and ``refine`` sections, and
            the input rate limits of ``primitives``).
        compiled: compile the NLP's functions to C (cached on disk); False
            evaluates them in CasADi's virtual machine (slower, same problem).
    """

    def __init__(self, vehicle: Vehicle, surface: Surface, config: PlannerConfig, compiled: bool = True):
        self.vehicle, self.surface = vehicle, surface
        self.timing, self.cfg = config.timing, config.refine
        #: Input rate limits [rad/s, 1/s]: the primitives' (one limit for every plan).
        self.rate_max = (config.primitives.delta_rate_max_radps, config.primitives.lam_rate_max_ps)
        rc, tm = self.cfg, self.timing
        self.h_s = rc.interval_s
        self.n_intervals = int(round(tm.horizon_s / self.h_s))
        self.out_per_interval = int(round(self.h_s / tm.integration_step_s))
        self.windows = RoadWindows(vehicle.v_max_mps * self.h_s, _BEHIND_M, _AHEAD_M)
        t0 = time.perf_counter()
        nlp, derivatives, self._bounds = self._build_nlp()
        # Ipopt's own initialisation of the multipliers and barrier (measured:
        # its warm-start options from the searched plan took about twice the
        # iterations); a tolerance of 1e-4 on the scaled problem changes the
        # gains by < 1 cm and saves a few iterations.
        opts = {"ipopt": {"print_level": 0, "sb": "yes", "max_iter": rc.max_iterations,
                          "max_wall_time": rc.max_wall_time_s, "tol": 1e-4, "acceptable_tol": 1e-3,
                          "mu_strategy": "adaptive", "linear_solver": "mumps"},
                "print_time": False, "error_on_fail": False}
        self.compiled = False
        if compiled:
            nlp, derivatives, self.compiled = self._compiled(nlp, derivatives)
        self.solver = ca.nlpsol("refine_nlp", "ipopt", nlp, {**opts, **derivatives})
        self._rollout = self._build_rollout()
        #: The last committed-ready refined solution (warm start of the next cycle on it).
        self._previous: _Solution | None = None
        self._solver_options, self._compile = opts, compiled
        #: The NLP with obstacle constraints ``(solver, bounds)``, built on first use (:meth:`_obstacle_nlp`).
        self._with_obstacles: tuple | None = None
        log.info("refinement NLP: %d variables, %d constraints, built in %.2f s (%s)", nlp["x"].numel(),
                 nlp["g"].numel(), time.perf_counter() - t0, "compiled" if self.compiled else "virtual machine")

    # ------------------------------------------------------------ building

    def _build_nlp(self):
        """The NLP as one shooting interval's SX function mapped over the
        horizon (its derivatives are those of one interval, mapped: compact
        code), and the variable and constraint bounds."""
        veh, rc = self.vehicle, self.cfg
        h, W = self.h_s, self.windows
        nx, nu, M = len(FrenetState), len(InputIndex), W.points
        F = FrenetState
        xs, us = ca.DM(_X_SCALE), ca.DM(_U_SCALE)
        rate_max = ca.DM(list(self.rate_max))
        # One interval: scaled (z_a, u_a, z_b, u_b) and its road window.
        za, zb = ca.SX.sym("za", nx), ca.SX.sym("zb", nx)
        ua, ub = ca.SX.sym("ua", nu), ca.SX.sym("ub", nu)
        pw = ca.SX.sym("pw", W.n_params)
        o, ck, cl, cr = pw[0], pw[1:1 + M], pw[1 + M:1 + 2 * M], pw[1 + 2 * M:1 + 3 * M]
        at = lambda c, s: ramp_eval(c, o, s, _TABLE_DS_M)    # noqa: E731
        kappa_at = lambda s: cell_eval(ck, o, s, _TABLE_DS_M)  # noqa: E731
        Za, Zb, Ua, Ub = za * xs, zb * xs, ua * us, ub * us
        rhs = lambda z, u: frenet_rhs(veh, self.surface, z, u, kappa_at(z[F.S]))  # noqa: E731
        z_end = _linear_input_step(rhs, Za, Ua, Ub, h, rc.rk4_substeps)
        s_b = Zb[F.S]
        kap, wl, wr = kappa_at(s_b), at(cl, s_b), at(cr, s_b)
        corners = corner_offsets(Zb[F.N], Zb[F.XI], kap, veh.length_m, veh.width_m, ops=ca)
        du = (Ub - Ua) / h / rate_max
        g_int = ca.vertcat((Zb - z_end) / xs, *[e for c in corners for e in (wl - c, c + wr)], du)
        interval = ca.Function("refine_interval", [za, ua, zb, ub, pw], [g_int, ca.sumsqr(du)])
        n_corner = 2 * len(corners)
        lbg_int = [0.0] * nx + [rc.road_margin_m] * n_corner + [-1.0] * nu
        ubg_int = [0.0] * nx + [ca.inf] * n_corner + [1.0] * nu
        return self._assemble(interval, lbg_int, ubg_int)

    def _obstacle_nlp(self) -> tuple:
        """``(solver, bounds)`` of the NLP with obstacle constraints (module
        doc), built (and compiled, cached on disk) on first use."""
        if self._with_obstacles is not None:
            return self._with_obstacles
        t0 = time.perf_counter()
        nlp, derivatives, bounds = self._build_obstacle_nlp()
        compiled = False
        if self._compile:
            nlp, derivatives, compiled = self._compiled(nlp, derivatives, "refine_nlp_obstacles")
        solver = ca.nlpsol("refine_nlp_obstacles", "ipopt", nlp, {**self._solver_options, **derivatives})
        log.info("refinement NLP with obstacles: %d variables, %d constraints, built in %.2f s (%s)",
                 nlp["x"].numel(), nlp["g"].numel(), time.perf_counter() - t0,
                 "compiled" if compiled else "virtual machine")
        self._with_obstacles = (solver, bounds)
        return self._with_obstacles

    def _build_obstacle_nlp(self):
        """The NLP of :meth:`_build_nlp` with, per interval, the obstacle rows
        of :data:`_OBSTACLE_SLOTS` slots (module doc), after the terminal
        row; an interval's parameters are its road window, then the
        centreline tables (:meth:`RoadWindows.geometry`), then the slots'
        pieces (:func:`planner.road.obstacle_constraints.piece_parameters`)."""
        veh, rc = self.vehicle, self.cfg
        h, W = self.h_s, self.windows
        nx, nu, M = len(FrenetState), len(InputIndex), W.points
        F = FrenetState
        K, Vn = _OBSTACLE_SLOTS, _OBSTACLE_VERTICES
        cover = DiscCover.of(veh.length_m, veh.width_m, _OBSTACLE_DISCS)
        xs, us = ca.DM(_X_SCALE), ca.DM(_U_SCALE)
        rate_max = ca.DM(list(self.rate_max))
        za, zb = ca.SX.sym("za", nx), ca.SX.sym("zb", nx)
        ua, ub = ca.SX.sym("ua", nu), ca.SX.sym("ub", nu)
        n_par = W.n_params + 3 * M + K * piece_size(Vn)
        pw = ca.SX.sym("pw", n_par)
        o, ck, cl, cr = pw[0], pw[1:1 + M], pw[1 + M:1 + 2 * M], pw[1 + 2 * M:1 + 3 * M]
        gx, gy, gth = (pw[W.n_params + j * M:W.n_params + (j + 1) * M] for j in range(3))
        slots = [pw[W.n_params + 3 * M + j * piece_size(Vn):W.n_params + 3 * M + (j + 1) * piece_size(Vn)]
                 for j in range(K)]
        at = lambda c, s: ramp_eval(c, o, s, _TABLE_DS_M)    # noqa: E731
        kappa_at = lambda s: cell_eval(ck, o, s, _TABLE_DS_M)  # noqa: E731
        Za, Zb, Ua, Ub = za * xs, zb * xs, ua * us, ub * us
        rhs = lambda z, u: frenet_rhs(veh, self.surface, z, u, kappa_at(z[F.S]))  # noqa: E731
        knots = _linear_input_knots(rhs, Za, Ua, Ub, h, rc.rk4_substeps)
        z_end = knots[-1]
        s_b = Zb[F.S]
        kap, wl, wr = kappa_at(s_b), at(cl, s_b), at(cr, s_b)
        corners = corner_offsets(Zb[F.N], Zb[F.XI], kap, veh.length_m, veh.width_m, ops=ca)
        du = (Ub - Ua) / h / rate_max
        # The path's points: the nodes, the RK4 sub-steps and Hermite points of (s, n, xi) between them.
        path = [Za] + knots[:-1] + [Zb]
        hs = h / rc.rk4_substeps

        def kin(z):                                       # d(s, n, xi)/dt
            s_dot = z[F.V] * ca.cos(z[F.XI] + z[F.BETA]) / (1.0 - z[F.N] * kappa_at(z[F.S]))
            return [s_dot, z[F.V] * ca.sin(z[F.XI] + z[F.BETA]), z[F.R] - kappa_at(z[F.S]) * s_dot]

        rates = [kin(z) for z in path]
        points = []
        for j in range(len(path) - 1):
            a, b = path[j], path[j + 1]
            for q in range(_OBSTACLE_SPLIT):
                tau = q / _OBSTACLE_SPLIT
                h00, h10 = 2 * tau ** 3 - 3 * tau ** 2 + 1, tau ** 3 - 2 * tau ** 2 + tau
                h01, h11 = -2 * tau ** 3 + 3 * tau ** 2, tau ** 3 - tau ** 2
                points.append([h00 * a[i] + h10 * hs * rates[j][c] + h01 * b[i] + h11 * hs * rates[j + 1][c]
                               for c, i in enumerate((F.S, F.N, F.XI))])
        points.append([Zb[F.S], Zb[F.N], Zb[F.XI]])
        poses = []
        for s, n, xi in points:
            th = at(gth, s)
            cth, sth = ca.cos(th), ca.sin(th)
            psi = th + xi
            poses.append((at(gx, s) - n * sth, at(gy, s) + n * cth, ca.cos(psi), ca.sin(psi)))
        rows = [r for slot in slots for r in clearance_rows(poses, cover, slot, Vn)]
        g_int = ca.vertcat((Zb - z_end) / xs, *[e for c in corners for e in (wl - c, c + wr)], du, *rows)
        interval = ca.Function("refine_interval_obstacles", [za, ua, zb, ub, pw], [g_int, ca.sumsqr(du)])
        n_corner = 2 * len(corners)
        lbg_int = [0.0] * nx + [rc.road_margin_m] * n_corner + [-1.0] * nu + [_OBSTACLE_MARGIN_M] * len(rows)
        ubg_int = [0.0] * nx + [ca.inf] * n_corner + [1.0] * nu + [ca.inf] * len(rows)
        nlp, derivatives, bounds = self._assemble(interval, lbg_int, ubg_int, n_par=n_par, n_obs=len(rows))
        bounds["obstacle_rows_per_slot"] = len(poses) * len(cover.offsets_m)
        return nlp, derivatives, bounds

    def _slots(self, road: Road, plan_states: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Each interval's obstacle slots for a searched plan (n, 6): the
        parameters ``(K piece_size, N)`` of the (at most :data:`_OBSTACLE_SLOTS`)
        pieces nearest to the plan's chord over the interval within
        :data:`_OBSTACLE_NEAR_M`, far points in the others, and ``(N, K)``
        True where a slot holds a piece; None if no interval has one."""
        obstacles = tuple(getattr(road, "obstacles", ()) or ())
        if not obstacles:
            return None
        S, N, m = StateIndex, self.n_intervals, self.out_per_interval
        pieces = [q for o in obstacles for p in o.pieces() for q in split_piece(p, _OBSTACLE_VERTICES)]
        nodes = plan_states[np.arange(N + 1) * m]
        a, b = nodes[:-1, [S.X, S.Y]], nodes[1:, [S.X, S.Y]]
        ab = b - a
        L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
        gaps = np.empty((N, len(pieces)))
        for j, p in enumerate(pieces):
            t = np.clip(np.einsum("ij,ij->i", p.centre - a, ab) / L2, 0.0, 1.0)
            gaps[:, j] = np.hypot(*(a + t[:, None] * ab - p.centre).T) - p.bound_m
        if not np.any(gaps <= _OBSTACLE_NEAR_M):
            return None
        K = _OBSTACLE_SLOTS
        par = np.tile(far_parameters(_OBSTACLE_VERTICES)[:, None], (K, N))
        used = np.zeros((N, K), dtype=bool)
        size = piece_size(_OBSTACLE_VERTICES)
        for k in range(N):
            near = [j for j in np.argsort(gaps[k], kind="stable") if gaps[k, j] <= _OBSTACLE_NEAR_M][:K]
            for slot, j in enumerate(near):
                par[slot * size:(slot + 1) * size, k] = piece_parameters(pieces[j], _OBSTACLE_VERTICES)
                used[k, slot] = True
        return par, used

    def _assemble(self, interval: ca.Function, lbg_int: list, ubg_int: list, n_par: int | None = None,
                  n_obs: int = 0):
        """The horizon NLP from the interval function: N intervals, then the
        terminal speed under the envelope; its gradient, Jacobian and
        Hessian assembled from those of one interval, mapped
        (:mod:`esm.common.sparse_assembly`). ``n_par``: parameters of an
        interval (default a road window's); the last ``n_obs`` rows of the
        interval function (obstacle rows) go after the terminal row, interval
        by interval."""
        veh, rc = self.vehicle, self.cfg
        N, W = self.n_intervals, self.windows
        nx, nu, M = len(FrenetState), len(InputIndex), W.points
        n_par = W.n_params if n_par is None else n_par
        F = FrenetState
        xs = ca.DM(_X_SCALE)
        # Local variables of an interval, v = [z_a, u_a, z_b, u_b], and their global positions.
        off_u = nx * (N + 1)
        k = np.arange(N)
        idx = np.vstack([k[None, :] * nx + np.arange(nx)[:, None], off_u + k[None, :] * nu + np.arange(nu)[:, None],
                         (k[None, :] + 1) * nx + np.arange(nx)[:, None],
                         off_u + (k[None, :] + 1) * nu + np.arange(nu)[:, None]])
        nv, nw = idx.shape[0], off_u + nu * (N + 1)
        v = ca.SX.sym("v", nv)
        pw = ca.SX.sym("pw", n_par)
        g_k, c_k = interval(v[:nx], v[nx:nx + nu], v[nx + nu:2 * nx + nu], v[2 * nx + nu:], pw)
        ng_all = g_k.numel()
        ng = ng_all - n_obs
        sigma, lam = ca.SX.sym("sigma"), ca.SX.sym("lam", ng_all)
        jac_k = ca.jacobian(g_k, v)
        hess_k = ca.triu(ca.hessian(sigma * rc.w_rate_m * c_k + ca.dot(lam, g_k), v)[0])
        fn = {"g": ca.Function("refine_g", [v, pw], [g_k, c_k]),
              "jac": ca.Function("refine_jac", [v, pw], [ca.vertcat(*jac_k.nonzeros())]),
              "grad": ca.Function("refine_grad", [v, pw], [rc.w_rate_m * ca.gradient(c_k, v)]),
              "hess": ca.Function("refine_hess", [v, pw, sigma, lam], [ca.vertcat(*hess_k.nonzeros())])}
        # Terminal: v_N - envelope(s_N) <= 0, on the last node's states.
        zt, pe, lam_t = ca.SX.sym("zt", nx), ca.SX.sym("pe", 1 + M), ca.SX.sym("lam_t")
        Zt = zt * xs
        g_t = Zt[F.V] - ramp_eval(pe[1:], pe[0], Zt[F.S], _TABLE_DS_M)
        jac_t, hess_t = ca.jacobian(g_t, zt), ca.triu(ca.hessian(lam_t * g_t, zt)[0])
        fn_t = {"g": ca.Function("refine_term", [zt, pe], [g_t]),
                "jac": ca.Function("refine_term_jac", [zt, pe], [ca.vertcat(*jac_t.nonzeros())]),
                "hess": ca.Function("refine_term_hess", [zt, pe, lam_t], [ca.vertcat(*hess_t.nonzeros())])}
        # Global symbols.
        w = ca.MX.sym("w", nw)
        P = ca.MX.sym("p", n_par * N + 1 + M)
        Pw = ca.reshape(P[:n_par * N], n_par, N)
        pe_g = P[n_par * N:]
        V = ca.reshape(w[idx.T.ravel().tolist()], nv, N)
        zN = w[N * nx:(N + 1) * nx]
        G, C = fn["g"].map(N)(V, Pw)
        if n_obs:
            g = ca.vertcat(ca.vec(G[:ng, :]), fn_t["g"](zN, pe_g), ca.vec(G[ng:, :]))
        else:
            g = ca.vertcat(ca.vec(G), fn_t["g"](zN, pe_g))
        i_sN = N * nx + F.S
        # Progress at the end, plus w_mean_progress times its mean over the
        # nodes (linear in w: a constant gradient, no Hessian).
        e_s = np.zeros(nw)
        e_s[i_sN] = -_X_SCALE[F.S]
        e_s[np.arange(1, N + 1) * nx + F.S] -= rc.w_mean_progress * _X_SCALE[F.S] / N
        f = ca.dot(ca.DM(e_s), w) + rc.w_rate_m * ca.sum2(C)
        grad_f = ca.mtimes(scatter_matrix(idx.T.ravel(), nw), ca.vec(fn["grad"].map(N)(V, Pw))) + ca.DM(e_s)
        # Jacobian: the interval blocks by row and column, then the terminal row.
        jr, jc = (np.asarray(a) for a in jac_k.sparsity().get_triplet())
        kk = np.repeat(k, len(jr))
        tr, tc = (np.asarray(a) for a in jac_t.sparsity().get_triplet())
        r_loc = np.tile(jr, N)
        r_glob = np.where(r_loc < ng, kk * ng + r_loc, ng * N + 1 + kk * n_obs + (r_loc - ng))
        rows = np.concatenate([r_glob, ng * N + tr])
        cols = np.concatenate([idx[np.tile(jc, N), kk], N * nx + tc])
        jac_sp, jac_pos, jac_nnz = ccs_union(ng * N + 1 + n_obs * N, nw, rows, cols)
        JV = ca.vertcat(ca.vec(fn["jac"].map(N)(V, Pw)), fn_t["jac"](zN, pe_g))
        order = np.empty(jac_nnz, dtype=int)
        order[jac_pos] = np.arange(len(jac_pos))            # no duplicates: a permutation
        jac_g = ca.MX(jac_sp, JV[order.tolist()])
        # Hessian of the Lagrangian (upper triangle): blocks added into shared variables.
        hr, hc = (np.asarray(a) for a in hess_k.sparsity().get_triplet())
        kk = np.repeat(k, len(hr))
        gi, gj = idx[np.tile(hr, N), kk], idx[np.tile(hc, N), kk]
        thr, thc = (np.asarray(a) for a in hess_t.sparsity().get_triplet())
        gi = np.concatenate([gi, N * nx + thr])
        gj = np.concatenate([gj, N * nx + thc])
        hess_sp, hess_pos, hess_nnz = ccs_union(nw, nw, np.minimum(gi, gj), np.maximum(gi, gj))
        s_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", ng * N + 1 + n_obs * N)
        lam_k = ca.reshape(lam_g[:ng * N], ng, N)
        if n_obs:
            lam_k = ca.vertcat(lam_k, ca.reshape(lam_g[ng * N + 1:], n_obs, N))
        HV = ca.vertcat(ca.vec(fn["hess"].map(N)(V, Pw, ca.repmat(s_f, 1, N), lam_k)),
                        fn_t["hess"](zN, pe_g, lam_g[ng * N]))
        hess_l = ca.MX(hess_sp, ca.mtimes(scatter_matrix(hess_pos, hess_nnz), HV))
        derivatives = {
            "grad_f": ca.Function("nlp_grad_f", [w, P], [f, grad_f], ["x", "p"], ["f", "grad_f_x"]),
            "jac_g": ca.Function("nlp_jac_g", [w, P], [g, jac_g], ["x", "p"], ["g", "jac_g_x"]),
            "hess_lag": ca.Function("nlp_hess_l", [w, P, s_f, lam_g], [hess_l],
                                    ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
        }
        lbg = np.concatenate([np.tile(lbg_int[:ng], N), [-np.inf], np.tile(lbg_int[ng:], N)])
        ubg = np.concatenate([np.tile(ubg_int[:ng], N), [0.0], np.tile(ubg_int[ng:], N)])
        # Bounds of the physical variables (progress and the root's are set per solve).
        x_lo = np.array([-np.inf, -50.0, -math.pi, veh.v_min_mps + _V_FLOOR_MPS, -rc.beta_max_rad, -5.0])
        x_hi = np.array([np.inf, 50.0, math.pi, veh.v_max_mps, rc.beta_max_rad, 5.0])
        u_lo = np.array([-veh.delta_max_rad, veh.lam_min])
        u_hi = np.array([veh.delta_max_rad, veh.lam_max])
        bounds = {"x": (x_lo, x_hi), "u": (u_lo, u_hi), "lbg": lbg, "ubg": ubg, "ng": ng, "n_obs": n_obs}
        return {"x": w, "p": P, "f": f, "g": g}, derivatives, bounds

    @staticmethod
    def _compiled(nlp: dict, derivatives: dict, name: str = "refine_nlp") -> tuple[dict, dict, bool]:
        """The NLP's functions (objective and constraints, and the three
        derivative functions) compiled to C in one library ``name`` (cached
        on disk) and loaded back; the originals if no library can be built."""
        fg = ca.Function("nlp_fg", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]], ["x", "p"], ["f", "g"])
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        # Its reverse derivative too (named as ca.external looks for it), for
        # the multipliers Ipopt's interface computes at the solution.
        for fn in (fg, fg.reverse(1), *derivatives.values()):
            gen.add(fn)
        built = compiled_library(name, gen.dump(), salt=ca.__version__)
        if built.library is None:
            log.warning("refinement NLP runs in CasADi's virtual machine (%s)", built.reason)
            return nlp, derivatives, False
        lib = str(built.library)
        ext_fg = ca.external("nlp_fg", lib)
        x, p = ca.MX.sym("x", nlp["x"].numel()), ca.MX.sym("p", nlp["p"].numel())
        f, g = ext_fg(x, p)
        loaded = {key: ca.external(fn.name(), lib) for key, fn in derivatives.items()}
        return {"x": x, "p": p, "f": f, "g": g}, loaded, True

    def _build_rollout(self) -> ca.Function:
        """``(x0 (6), Ua (2, K), Ub (2, K)) -> (X (6, K), dX (6, K))``: the
        model's states after each of the NLP's own RK4 steps (``K = N *
        rk4_substeps``, Cartesian, inputs linear in time from ``Ua`` to
        ``Ub`` over each step) and the derivatives at the steps' starts."""
        nx, nu = len(StateIndex), len(InputIndex)
        x, ua, ub = ca.SX.sym("x", nx), ca.SX.sym("ua", nu), ca.SX.sym("ub", nu)
        rhs = lambda xs, u: cartesian_rhs(self.vehicle, self.surface, xs, u)  # noqa: E731
        hs = self.h_s / self.cfg.rk4_substeps
        step = ca.Function("refine_out_step", [x, ua, ub],
                           [_linear_input_step(rhs, x, ua, ub, hs, 1), rhs(x, ua)])
        return step.mapaccum("refine_rollout", self.n_intervals * self.cfg.rk4_substeps, [0], [0], {})

    def inputs_at(self, t_s: np.ndarray, u_nodes: np.ndarray) -> np.ndarray:
        """(len(t_s), 2) inputs at times ``t_s`` from the root [s], linear
        between the node inputs ``u_nodes`` (N+1, 2)."""
        t_nodes = np.arange(self.n_intervals + 1) * self.h_s
        return np.column_stack([np.interp(t_s, t_nodes, u_nodes[:, j]) for j in range(u_nodes.shape[1])])

    def fine_inputs(self, u_nodes: np.ndarray) -> np.ndarray:
        """(n, 2) inputs at the output steps, linear between the node inputs (N+1, 2)."""
        return self.inputs_at(np.arange(self.n_intervals * self.out_per_interval + 1)
                              * self.timing.integration_step_s, u_nodes)

    def rollout(self, x0: np.ndarray, u_nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The model's states (n, 6) and inputs (n, 2) at the output steps
        from ``x0`` (6,) under node inputs ``u_nodes`` (N+1, 2): RK4 at the
        NLP's own step (``interval_s / rk4_substeps``, so the rollout is the
        NLP's trajectory up to the road tables' interpolation), the samples
        between RK4 nodes from the cubic Hermite interpolant of the states
        and their derivatives (fourth order, like the steps), as the
        transient primitives do."""
        K = self.n_intervals * self.cfg.rk4_substeps
        hs = self.h_s / self.cfg.rk4_substeps
        u_k = self.inputs_at(np.arange(K + 1) * hs, u_nodes)
        X, dX = self._rollout(np.asarray(x0, dtype=float), u_k[:-1].T, u_k[1:].T)
        X = np.vstack([np.asarray(x0, dtype=float)[None, :], np.asarray(X).T])       # (K+1, 6)
        dX = np.vstack([np.asarray(dX).T,                                              # (K, 6) at step starts
                        state_derivative(self.vehicle, self.surface, X[-1], u_k[-1])[None, :]])
        m = int(round(hs / self.timing.integration_step_s))
        tau = (np.arange(m) / m)[:, None]
        fine = hermite(X[:-1, None, :], dX[:-1, None, :], X[1:, None, :], dX[1:, None, :], hs, tau)  # (K, m, 6)
        states = np.vstack([fine.reshape(K * m, -1), X[-1:]])
        return states, self.fine_inputs(u_nodes)

    def solve(self, road: Road, plan_states: np.ndarray, plan_inputs: np.ndarray, plan_s_m: np.ndarray,
              plan_d_m: np.ndarray, envelope_mps: Callable | None,
              previous: "_Solution | None" = None) -> tuple[np.ndarray, np.ndarray, str, int, tuple]:
        """Solve the NLP warm-started from a searched plan at the output step.

        Args:
            road: the road.
            plan_states, plan_inputs: (n, 6), (n, 2) the searched plan.
            plan_s_m, plan_d_m: (n,) its Frenet coordinates (s unwrapped).
            envelope_mps: the braking envelope at unwrapped stations (None: top speed only).
            previous: the last refined solution, if the root lies on it
                (:meth:`_shifted`): the warm start then takes its nodes and
                multipliers from there on, and the searched plan's beyond its end.

        Returns:
            ``(z (N+1, 6), u (N+1, 2), ipopt_status, iterations, (lam_x, lam_g))``,
            z in :class:`FrenetState` with s counted from the root, and the
            solution's multipliers (for the next cycle's warm start).
        """
        S, F = StateIndex, FrenetState
        N, m = self.n_intervals, self.out_per_interval
        idx = np.arange(N + 1) * m
        s_root = float(plan_s_m[0])
        z = np.empty((N + 1, len(F)))
        z[:, F.S] = plan_s_m[idx] - s_root
        z[:, F.N] = plan_d_m[idx]
        th = road.theta(road.wrap_s(plan_s_m[idx]))
        z[:, F.XI] = np.angle(np.exp(1j * (plan_states[idx, S.PSI] - th)))
        z[:, F.V] = plan_states[idx, S.V]
        z[:, F.BETA] = plan_states[idx, S.BETA]
        z[:, F.R] = plan_states[idx, S.R]
        u = plan_inputs[idx].copy()
        if getattr(road, "obstacles", ()):
            self._obstacle_nlp()            # built at the first refinement on such a road, not mid-lap
        slots = self._slots(road, plan_states)
        solver, bounds = (self.solver, self._bounds) if slots is None else self._obstacle_nlp()
        warm_z, warm_u, lam_x0, lam_g0 = z.copy(), u.copy(), None, None
        if previous is not None:
            warm_z, warm_u, lam_x0, lam_g0 = self._shifted(previous, z, u, bounds)
        x_lo, x_hi = (np.tile(b, (N + 1, 1)) for b in bounds["x"])
        u_lo, u_hi = (np.tile(b, (N + 1, 1)) for b in bounds["u"])
        x_lo[0] = x_hi[0] = z[0]
        u_lo[0] = u_hi[0] = u[0]
        # The end near the searched plan's end, which has a recovery (the search's terminal requirement).
        rc = self.cfg
        x_hi[N, F.V] = min(x_hi[N, F.V], z[N, F.V] + rc.terminal_dv_mps)
        x_lo[N, F.BETA], x_hi[N, F.BETA] = z[N, F.BETA] - rc.terminal_dbeta_rad, z[N, F.BETA] + rc.terminal_dbeta_rad
        x_lo[N, F.R], x_hi[N, F.R] = z[N, F.R] - rc.terminal_dr_radps, z[N, F.R] + rc.terminal_dr_radps
        x_hi[N, F.S] = z[N, F.S] + rc.terminal_ds_m
        # ... and its inputs near the searched end's (the recovery starts from them)
        du = np.array([rc.terminal_ddelta_rad, rc.terminal_dlam])
        u_lo[N], u_hi[N] = np.maximum(u_lo[N], u[N] - du), np.minimum(u_hi[N], u[N] + du)
        x_lo[N, F.N], x_hi[N, F.N] = z[N, F.N] - rc.terminal_dn_m, z[N, F.N] + rc.terminal_dn_m
        x_lo[N, F.XI], x_hi[N, F.XI] = z[N, F.XI] - rc.terminal_dxi_rad, z[N, F.XI] + rc.terminal_dxi_rad
        x_lo[1:, F.S] = warm_z[1:, F.S] - self.windows.behind_m
        x_hi[1:, F.S] = warm_z[1:, F.S] + self.windows.ahead_m
        z_lo, z_hi = np.minimum(x_lo, z), np.maximum(x_hi, z)   # the searched plan is always inside
        u_lo, u_hi = np.minimum(u_lo, u), np.maximum(u_hi, u)
        warm_z, warm_u = np.clip(warm_z, z_lo, z_hi), np.clip(warm_u, u_lo, u_hi)
        lbx = np.concatenate([(z_lo / _X_SCALE).ravel(), (u_lo / _U_SCALE).ravel()])
        ubx = np.concatenate([(z_hi / _X_SCALE).ravel(), (u_hi / _U_SCALE).ravel()])
        x0 = np.concatenate([(warm_z / _X_SCALE).ravel(), (warm_u / _U_SCALE).ravel()])
        P, P_end = self.windows.params(road, s_root, warm_z[:, F.S], envelope_mps, self.vehicle.v_max_mps)
        lbg = self._corner_margins(road, s_root, z, bounds)
        if slots is not None:
            par, used = slots
            P = np.vstack([P, self.windows.geometry(road, s_root, warm_z[:, F.S]), par])
            per = bounds["obstacle_rows_per_slot"]
            obs = np.where(np.repeat(used, per, axis=1), _OBSTACLE_MARGIN_M, -np.inf)      # (N, K per)
            lbg[len(lbg) - obs.size:] = obs.ravel()
        p = np.concatenate([P.T.ravel(), P_end])
        args = dict(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=bounds["ubg"])
        if lam_x0 is not None:
            args.update(lam_x0=lam_x0, lam_g0=lam_g0)
        sol = solver(**args)
        st = solver.stats()
        multipliers = (np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel())
        w = np.asarray(sol["x"]).ravel()
        nz = (N + 1) * len(F)
        z_opt = w[:nz].reshape(N + 1, len(F)) * _X_SCALE
        u_opt = w[nz:].reshape(N + 1, len(InputIndex)) * _U_SCALE
        u_opt = np.clip(u_opt, u_lo, u_hi)          # Ipopt relaxes bounds by ~1e-8; commands stay inside
        return z_opt, u_opt, str(st.get("return_status", "unknown")), int(st.get("iter_count", -1)), multipliers

    def _corner_margins(self, road: Road, s_root: float, z: np.ndarray, bounds: dict | None = None) -> np.ndarray:
        """Lower bounds of the constraints (of the NLP of ``bounds``, default
        the one without obstacles): the corners' margin is
        ``refine.road_margin_m``, but at a node where the searched plan
        ``z`` (N+1, 6) comes nearer the edge it is that plan's own clearance
        (a root near the edge would otherwise make the NLP infeasible)."""
        bounds = self._bounds if bounds is None else bounds
        F, veh = FrenetState, self.vehicle
        s = road.wrap_s(s_root + z[1:, F.S])
        corners = np.array(corner_offsets(z[1:, F.N], z[1:, F.XI], road.kappa(s), veh.length_m, veh.width_m))
        clearance = np.minimum(road.w_left(s) - corners.max(axis=0), corners.min(axis=0) + road.w_right(s))
        margin = np.clip(clearance - 0.01, 0.0, self.cfg.road_margin_m)
        lbg = bounds["lbg"].copy()
        N = self.n_intervals
        ng = bounds["ng"]
        block = lbg[:N * ng].reshape(N, ng)
        nx = len(FrenetState)
        block[:, nx:nx + 2 * corners.shape[0]] = margin[:, None]
        return lbg

    def _shifted(self, prev: "_Solution", z: np.ndarray, u: np.ndarray, bounds: dict | None = None):
        """Warm start from ``prev`` shifted by its ``shift`` nodes: its nodes
        and multipliers from there (progress counted from the new root), the
        searched plan's nodes ``z``, ``u`` (and zero multipliers) for the
        last ``shift`` nodes it does not reach. The constraint multipliers
        are laid out for the NLP of ``bounds`` (default the one without
        obstacles); those of obstacle rows start at zero (the slots hold
        other pieces from cycle to cycle)."""
        bounds = self._bounds if bounds is None else bounds
        F, N, j = FrenetState, self.n_intervals, prev.shift
        nx, nu = len(FrenetState), len(InputIndex)
        wz, wu = z.copy(), u.copy()
        wz[:N + 1 - j] = prev.z[j:]
        wz[:N + 1 - j, F.S] -= prev.z[j, F.S]
        wu[:N + 1 - j] = prev.u[j:]
        lx_z = np.zeros((N + 1, nx))
        lx_u = np.zeros((N + 1, nu))
        pz, pu = prev.lam_x[:(N + 1) * nx].reshape(N + 1, nx), prev.lam_x[(N + 1) * nx:].reshape(N + 1, nu)
        lx_z[1:N + 1 - j], lx_u[1:N + 1 - j] = pz[j + 1:], pu[j + 1:]
        ng = bounds["ng"]
        lg = np.zeros((N, ng))
        lg[:N - j] = prev.lam_g[:N * ng].reshape(N, ng)[j:]
        lam_g = np.concatenate([lg.ravel(), prev.lam_g[N * ng:N * ng + 1], np.zeros(N * bounds["n_obs"])])
        return wz, wu, np.concatenate([lx_z.ravel(), lx_u.ravel()]), lam_g

    def _on_previous(self, plan_states: np.ndarray, plan_inputs: np.ndarray) -> "_Solution | None":
        """The last refined solution, shifted to this root, if the root is
        one of its node samples (the committed plan was that refined one)."""
        prev = self._previous
        if prev is None:
            return None
        m = self.out_per_interval
        for j in range(1, self.n_intervals):
            i = j * m
            if (np.array_equal(prev.states[i], plan_states[0]) and np.array_equal(prev.inputs[i], plan_inputs[0])):
                return dataclasses.replace(prev, shift=j)
        return None

    def refine(self, road: Road, plan_states: np.ndarray, plan_inputs: np.ndarray, plan_s_m: np.ndarray,
               plan_d_m: np.ndarray, *, envelope_mps: Callable | None,
               has_recovery: Callable[[np.ndarray, np.ndarray, float], bool],
               on_road: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> RefineOutcome:
        """Refine a searched plan and decide whether the refined one is committed.

        Args:
            road: the road.
            plan_states, plan_inputs, plan_s_m, plan_d_m: the searched plan
                at the output step (a full horizon).
            envelope_mps: braking envelope [m/s] at unwrapped stations (None: none).
            has_recovery: ``(state (6,), inputs (2,), s_m) -> bool``, the fail-safe tail.
            on_road: ``(states (n, 6), s_hint_m (n,)) -> (n,) bool``, the exact footprint rule.

        Returns:
            :class:`RefineOutcome`.
        """
        t0 = time.perf_counter()
        S, F = StateIndex, FrenetState
        previous = self._on_previous(plan_states, plan_inputs) if self.cfg.warm_start_previous else None
        z, u, status, iters, (lam_x, lam_g) = self.solve(road, plan_states, plan_inputs, plan_s_m, plan_d_m,
                                                          envelope_mps, previous)

        def outcome(reason: str, gain: float = math.nan, **arrays) -> RefineOutcome:
            return RefineOutcome(reason, status, iters, 1e3 * (time.perf_counter() - t0), gain, **arrays)

        if status == "Maximum_WallTime_Exceeded" or status == "Maximum_Iterations_Exceeded":
            return outcome("capped")
        if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            return outcome("not_converged")
        states, inputs = self.rollout(plan_states[0], u)
        # Frenet coordinates of the rollout, hinted by the NLP's own stations.
        t_nodes = np.arange(self.n_intervals + 1) * self.h_s
        t_out = np.arange(len(states)) * self.timing.integration_step_s
        s_hint = plan_s_m[0] + np.interp(t_out, t_nodes, z[:, F.S])
        ok = on_road(states, s_hint)
        if not np.all(ok):
            if log.isEnabledFor(logging.DEBUG):
                xy = road.to_cartesian(road.wrap_s(plan_s_m[0] + z[:, F.S]), z[:, F.N])
                nodes = states[::self.out_per_interval]
                gap = np.hypot(nodes[:, S.X] - xy[0], nodes[:, S.Y] - xy[1])
                log.debug("refined rollout off the road from t = %.2f s; rollout vs NLP nodes max %.3f m",
                          float(t_out[np.argmin(ok)]), float(gap.max()))
            return outcome("off_road")
        s_ex, d_ex = road.to_frenet(states[:, S.X], states[:, S.Y], s_hint=road.wrap_s(s_hint))
        s_ex = road.unwrap_progress(s_ex, s_hint)
        gain = float(s_ex[-1] - plan_s_m[-1])
        if not gain >= self.cfg.min_gain_m:
            return outcome("no_gain", gain)
        if envelope_mps is not None and states[-1, S.V] > float(envelope_mps(s_ex[-1:])[0]) + 1e-6:
            return outcome("overspeed", gain)
        if not has_recovery(states[-1], inputs[-1], float(s_ex[-1])):
            return outcome("no_recovery", gain)
        self._previous = _Solution(z, u, lam_x, lam_g, states, inputs)
        return outcome("refined", gain, states=states, inputs=inputs, s_m=s_ex, d_m=d_ex)
