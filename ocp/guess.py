"""First guesses of the minimum-time problem, as functions of the arc length.

A :class:`Guess` holds the states and inputs of the spatial model at
increasing stations ``s`` (physical units); the transcription samples it at
its nodes and collocation points (:meth:`ocp.transcription.Transcription.initial_point`,
which also fills in the axle loads). A guess never changes the problem, only
where Ipopt starts. The kinds (option ``guess``, or a warm start):

* ``centreline`` (:func:`centreline_guess`): on the centreline, heading along
  the road, with the curvature-limited speed of :func:`speed_profile`
  (``v <= sqrt(a_lat / |kappa|)``, ``a_lat`` = ``options.guess_lat_acc_g`` g,
  limited by 80 % of the straight-line traction and braking of
  :mod:`esm.limits`), ``beta = 0``, ``r = v kappa``, kinematic steering,
  zero slip.
* ``profile`` (:func:`profile_guess`): a smooth racing line within the
  widths (:func:`racing_line`: least squared second differences of its
  points, a bounded least-squares problem in the lateral offsets, solved as
  a QP by OSQP through ``casadi.conic``). Along it, a forward-backward speed profile capped
  by the ESM's top steady speed at the line's radius (drift included), with
  a share of the straight-line traction limit and of the sliding deceleration
  of :func:`esm.limits.sliding_brake_limit`. Side-slip, steering and slip are
  the ESM's equilibrium at the line's radius and that speed, the yaw rate
  ``v kappa_line``, and the heading ``xi = chi - beta`` (``chi`` the line's
  course relative to the road). The lateral offset is then moved, and the
  side-slip reduced where the road is too narrow, until every footprint
  corner is inside the road at every station. On a road with obstacles the
  line goes round them: the side of each is chosen from the line without
  them (:func:`obstacle_sides`), then the line is solved again with its
  offsets kept beside the obstacle's cross-sections, over the stations the
  car's length covers, by half the car's width and
  ``options.guess_line_margin_m``.
* ``trajectory`` (:func:`trajectory_guess`): a given time-domain trajectory
  (a planner's drive, or another OCP solution) resampled in ``s``.
"""
from __future__ import annotations

import dataclasses
import logging
import math
from typing import Callable, Sequence

import numpy as np

from esm.limits import longitudinal_limits, sliding_brake_limit, traction_braking_passes
from ocp.errors import OcpError
from ocp.problem import NU, NX, OcpProblem, RoadOnMesh, SpatialInput, SpatialState
from planner.errors import RoadError
from planner.road.footprint import corner_offsets
from planner.road.racing_line import SmoothLineQP
from planner.road.obstacle_constraints import DiscCover, SideChoice, choose_sides, obstacle_cross_sections

log = logging.getLogger(__name__)

#: The kinds :func:`make_guess` builds without a warm start (option ``guess``).
GUESS_KINDS = ("centreline", "profile")
#: Clearance kept between a footprint corner and an edge when the profile
#: guess moves its line inside the road, m.
_CORNER_CLEARANCE_M = 0.02


@dataclasses.dataclass(frozen=True)
class Guess:
    """States and inputs at increasing stations, interpolated linearly between them.

    Attributes:
        kind: how it was made ('centreline', 'profile', 'trajectory').
        s_m: stations, m (increasing).
        states: (len(s_m), NX) states ordered as :class:`ocp.problem.SpatialState`.
        inputs: (len(s_m), NU) inputs ordered as :class:`ocp.problem.SpatialInput`.
        time_s: the guess's own travel time to the end, s (``nan`` if unknown).
        exact: optional ``(states_fn, inputs_fn)`` giving the guess at any
            ``s`` exactly (used instead of the interpolation).
    """

    kind: str
    s_m: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    time_s: float = float("nan")
    exact: tuple[Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray], np.ndarray]] | None = None

    def states_at(self, s: np.ndarray) -> np.ndarray:
        """States (len(s), NX) at the arc lengths ``s`` [m]."""
        s = np.asarray(s, dtype=float)
        if self.exact is not None:
            return self.exact[0](s)
        return np.stack([np.interp(s, self.s_m, self.states[:, k]) for k in range(NX)], axis=-1)

    def inputs_at(self, s: np.ndarray) -> np.ndarray:
        """Inputs (len(s), NU) at the arc lengths ``s`` [m]."""
        s = np.asarray(s, dtype=float)
        if self.exact is not None:
            return self.exact[1](s)
        return np.stack([np.interp(s, self.s_m, self.inputs[:, k]) for k in range(NU)], axis=-1)


def speed_profile(s_m: np.ndarray, kappa_1pm: np.ndarray, v0_mps: float, vehicle, surface,
                  lat_acc_g: float) -> np.ndarray:
    """Curvature-limited speed (m/s) at the increasing arc lengths ``s_m``,
    starting at ``v0_mps``, with forward (traction) and backward (braking)
    passes at 80 % of the straight-line limits. The mesh rule
    (:mod:`ocp.mesh`) uses it too."""
    g = vehicle.gravity_mps2
    with np.errstate(divide="ignore"):
        v_lim = np.sqrt(lat_acc_g * g / np.maximum(np.abs(kappa_1pm), 1e-12))
    v_lim = np.clip(v_lim, vehicle.v_min_mps, vehicle.v_max_mps)
    lim = longitudinal_limits(vehicle, surface)
    v = traction_braking_passes(s_m, v_lim, v0_mps, 0.8 * lim.accel_max_mps2, 0.8 * lim.brake_max_mps2,
                                hold_start=True)
    return np.clip(v, vehicle.v_min_mps, vehicle.v_max_mps)


def _stations(problem: OcpProblem, ds_m: float) -> np.ndarray:
    return np.linspace(problem.start.s_m, problem.s_end_m, max(3, int(math.ceil(problem.length_m / ds_m)) + 1))


def _travel_time(s: np.ndarray, states: np.ndarray, kappa: np.ndarray) -> float:
    S = SpatialState
    dt_ds = (1.0 - states[:, S.N] * kappa) / (states[:, S.V] * np.cos(states[:, S.XI] + states[:, S.BETA]))
    return float(np.sum(0.5 * (dt_ds[1:] + dt_ds[:-1]) * np.diff(s)))


def centreline_guess(problem: OcpProblem) -> Guess:
    """The centreline with the curvature-limited speed (module doc). The
    speed is interpolated from ``max(50, 4 N + 1)`` stations; the yaw rate
    and the steering follow the road's exact curvature at any ``s``."""
    p, veh = problem, problem.vehicle
    road = RoadOnMesh(p.road, p.options)
    grid = np.linspace(p.start.s_m, p.s_end_m, max(50, 4 * p.n_intervals + 1))
    v_grid = speed_profile(grid, road.kappa(grid), p.start.v_mps, veh, p.surface, p.options.guess_lat_acc_g)
    S, U = SpatialState, SpatialInput

    def states_at(s: np.ndarray) -> np.ndarray:
        out = np.zeros((len(s), NX))
        v = np.interp(s, grid, v_grid)
        out[:, S.V] = v
        out[:, S.R] = v * road.kappa(np.minimum(s, p.s_end_m - 1e-9))
        return out

    def inputs_at(s: np.ndarray) -> np.ndarray:
        out = np.zeros((len(s), NU))
        out[:, U.DELTA] = np.clip(np.arctan(veh.wheelbase_m * road.kappa(s)), -veh.delta_max_rad,
                                  veh.delta_max_rad)
        return out

    x, u = states_at(grid), inputs_at(grid)
    return Guess("centreline", grid, x, u, _travel_time(grid, x, road.kappa(np.minimum(grid, p.s_end_m - 1e-9))),
                 exact=(states_at, inputs_at))


class SteadyStates:
    """The ESM's equilibria by radius: top steady speed, and the
    side-slip, steering and slip of the equilibrium at a radius and speed.

    Built from the primary sheet of left turns (``R > 0``; right turns are
    their mirror image: beta and delta change sign). On each built radius the
    equilibria are ordered by speed; between radii the values are blended
    linearly in ``log R``. Tighter than the tightest built radius the top
    speed scales with ``sqrt(R)``; wider than the widest, the car runs
    straight (beta = delta = 0, lam from the widest radius).
    """

    def __init__(self, manifold) -> None:
        sel = manifold.primary & (manifold.R_m > 0)
        R = np.round(manifold.R_m[sel], 6)
        if R.size == 0:
            raise OcpError("profile guess: the ESM has no left-turn equilibria")
        self.radii_m = np.unique(R)
        self._by_radius = []
        for radius in self.radii_m:
            k = R == radius
            order = np.argsort(manifold.v_mps[sel][k])
            self._by_radius.append(tuple(getattr(manifold, f)[sel][k][order]
                                         for f in ("v_mps", "beta_rad", "delta_rad", "lam")))
        self.v_top_mps = np.maximum.accumulate(np.array([t[0][-1] for t in self._by_radius]))
        self._log_r = np.log(self.radii_m)

    def top_speed(self, kappa_1pm: np.ndarray) -> np.ndarray:
        """Top steady speed on circles of curvature ``kappa_1pm`` [1/m], m/s."""
        R = 1.0 / np.maximum(np.abs(np.asarray(kappa_1pm, dtype=float)), 1e-12)
        v = np.interp(np.log(R), self._log_r, self.v_top_mps, right=np.inf)
        tight = R < self.radii_m[0]
        v[tight] = self.v_top_mps[0] * np.sqrt(R[tight] / self.radii_m[0])
        return v

    def equilibrium(self, kappa_1pm: np.ndarray, v_mps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(beta_rad, delta_rad, lam)`` of the equilibrium at curvature
        ``kappa_1pm`` [1/m] and speed ``v_mps`` [m/s] (speeds beyond a
        radius's top take its top equilibrium)."""
        kappa = np.asarray(kappa_1pm, dtype=float)
        v = np.asarray(v_mps, dtype=float)
        R = 1.0 / np.maximum(np.abs(kappa), 1e-12)
        f = np.interp(np.log(R), self._log_r, np.arange(len(self.radii_m), dtype=float))
        i = np.minimum(np.floor(f).astype(int), len(self.radii_m) - 2) if len(self.radii_m) > 1 else np.zeros_like(f, int)
        t = f - i
        out = np.zeros((3, len(v)))
        for j in np.unique(i):
            m = i == j
            vals = []
            for jj in (j, min(j + 1, len(self.radii_m) - 1)):
                vv, bb, dd, ll = self._by_radius[jj]
                vals.append(np.stack([np.interp(v[m], vv, bb, left=0.0), np.interp(v[m], vv, dd),
                                      np.interp(v[m], vv, ll)]))
            out[:, m] = (1.0 - t[m]) * vals[0] + t[m] * vals[1]
        sign = np.where(kappa < 0.0, -1.0, 1.0)
        beta, delta, lam = out[0] * sign, out[1] * sign, out[2]
        straight = R > self.radii_m[-1]
        beta[straight] = 0.0
        delta[straight] = 0.0
        return beta, delta, lam


def problem_obstacles(problem: OcpProblem) -> tuple:
    """The obstacles of the problem's road (``road.obstacles``; none if the road has no such attribute)."""
    return tuple(getattr(problem.road, "obstacles", ()) or ())


#: Stations [m] beyond the problem's ends within which an obstacle still counts.
_OBSTACLE_WINDOW_SLACK_M = 5.0


def obstacles_in_window(problem: OcpProblem) -> list[int]:
    """Indices of the road's obstacles whose station range meets the
    problem's ``[start, end]`` (a closed road's ranges taken modulo its
    length), widened by a few metres."""
    obstacles = problem_obstacles(problem)
    s0, s1, L = problem.start.s_m - _OBSTACLE_WINDOW_SLACK_M, problem.s_end_m + _OBSTACLE_WINDOW_SLACK_M, \
        float(problem.road.length_m)
    out = []
    for k, o in enumerate(obstacles):
        shifts = range(-1, 3) if problem.road.closed else (0,)
        if any(o.s_lo_m + j * L <= s1 and o.s_hi_m + j * L >= s0 for j in shifts):
            out.append(k)
    return out


def reference_offset(problem: OcpProblem, s_m: np.ndarray, d_m: np.ndarray):
    """The lateral offset [m] of a path given at increasing problem stations
    ``s_m`` (from the start, unwrapped), as a function of road stations (a
    closed road's taken into ``[start, start + length)``); NaN off the path."""
    s_m, d_m = np.asarray(s_m, dtype=float), np.asarray(d_m, dtype=float)
    s0, L, closed = problem.start.s_m, float(problem.road.length_m), bool(problem.road.closed)

    def at(sig: np.ndarray) -> np.ndarray:
        sig = np.asarray(sig, dtype=float)
        u = s0 + np.mod(sig - s0, L) if closed else sig
        return np.interp(u, s_m, d_m, left=np.nan, right=np.nan)

    return at


def obstacle_sides(problem: OcpProblem, s_m: np.ndarray, d_m: np.ndarray) -> tuple[SideChoice, ...]:
    """The side to pass each obstacle of the problem's window on
    (:func:`obstacles_in_window`), from a reference path at stations
    ``s_m`` with lateral offsets ``d_m`` [m]
    (:func:`planner.road.obstacle_constraints.choose_sides`: the path's
    side, the other if that leaves no room, an obstacle's own ``side`` key
    before both).

    Raises:
        OcpError: an obstacle leaves the car no room on either side (or on its given side).
    """
    idx = obstacles_in_window(problem)
    if not idx:
        return ()
    road = RoadOnMesh(problem.road, problem.options)
    try:
        veh, opts = problem.vehicle, problem.options
        cover = DiscCover.of(veh.length_m, veh.width_m, opts.obstacle_discs)
        return tuple(choose_sides(problem_obstacles(problem), road, reference_offset(problem, s_m, d_m), cover,
                                  veh.length_m, opts.obstacle_margin_m, idx))
    except RoadError as exc:
        raise OcpError(f"road '{problem.road.name}' is blocked: {exc}") from None


def guess_sides(problem: OcpProblem, guess: "Guess") -> tuple[SideChoice, ...]:
    """:func:`obstacle_sides` with the guess's own path as the reference
    (its lateral offset every 0.1 m)."""
    if not obstacles_in_window(problem):
        return ()
    s = np.linspace(problem.start.s_m, problem.s_end_m,
                    max(3, int(math.ceil(problem.length_m / 0.1)) + 1))
    return obstacle_sides(problem, s, guess.states_at(s)[:, SpatialState.N])


#: Half-length [m] of the cosine taper of :func:`detour_guess`'s lateral shift.
_DETOUR_TAPER_M = 15.0
#: Clearance [m] beyond half the car's width that :func:`detour_guess` keeps beside an obstacle.
_DETOUR_CLEARANCE_M = 0.3


def detour_guess(problem: OcpProblem, guess: "Guess", sides: Sequence[SideChoice]) -> "Guess":
    """``guess`` moved sideways where it does not pass an obstacle on its
    chosen side with room: wherever its lateral offset is short of the
    obstacle's cross-sections (over the stations the car's length covers)
    by half the car's width and :data:`_DETOUR_CLEARANCE_M`, by that
    shortfall, tapered in and out over :data:`_DETOUR_TAPER_M` by a cosine
    (the largest of the obstacles' shifts; the heading turned by the
    shift's slope; kept on the road). The same guess when it needs no
    shift (always without obstacles). A guess on the chosen side is already
    a good start; one on the other side (a file's ``side``, or the room
    rule) would leave Ipopt to cross the obstacle, which it cannot."""
    if not sides:
        return guess
    p = problem
    s = np.linspace(p.start.s_m, p.s_end_m, max(3, int(math.ceil(p.length_m / 0.25)) + 1))
    x = guess.states_at(s)
    n = x[:, SpatialState.N]
    half = 0.5 * p.vehicle.width_m + _DETOUR_CLEARANCE_M
    inf = np.full(len(s), np.inf)
    shift = np.zeros(len(s))
    for choice in sides:
        lo, hi = _obstacle_line_bounds(p, s, [choice], half, -inf, inf)
        short = np.maximum(lo - n, 0.0) if choice.side == "left" else np.minimum(hi - n, 0.0)
        for k in np.flatnonzero(short):
            w = np.abs(s - s[k]) / _DETOUR_TAPER_M
            bump = short[k] * np.where(w < 1.0, 0.5 * (1.0 + np.cos(np.pi * np.minimum(w, 1.0))), 0.0)
            shift = np.where(np.abs(bump) > np.abs(shift), bump, shift)
    if not np.any(shift):
        return guess
    road = RoadOnMesh(p.road, p.options)
    room = 0.5 * p.vehicle.width_m + _CORNER_CLEARANCE_M
    shift[0] = 0.0
    new = x.copy()
    new[:, SpatialState.N] = np.clip(n + shift, -road.w_right(s) + room, road.w_left(s) - room)
    new[0, SpatialState.N] = n[0]
    new[:, SpatialState.XI] += np.arctan(np.gradient(new[:, SpatialState.N] - n, s))
    log.info("first guess moved round the obstacles by up to %.2f m", float(np.max(np.abs(shift))))
    return Guess(guess.kind, s, new, guess.inputs_at(s), guess.time_s)


def _obstacle_line_bounds(problem: OcpProblem, s: np.ndarray, sides: Sequence[SideChoice], half_m: float,
                          lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds ``lo, hi`` (m, at stations ``s``) of a line's lateral offset
    tightened to keep ``half_m`` beside each obstacle on its side, at every
    station within half the car's length (plus ``half_m``) of one of the
    obstacle's cross-sections; never past the other bound (a line that
    cannot pass keeps to the road)."""
    obstacles = problem_obstacles(problem)
    road = RoadOnMesh(problem.road, problem.options)
    L, reach = float(problem.road.length_m), 0.5 * problem.vehicle.length_m + half_m
    lo, hi = lo.copy(), hi.copy()
    for choice in sides:
        o = obstacles[choice.index]
        fine = np.arange(o.s_lo_m, o.s_hi_m + 0.05, 0.05)
        c_lo, c_hi = obstacle_cross_sections(o, road, fine)
        has = np.isfinite(c_lo)
        if not np.any(has):
            continue
        fine, c_lo, c_hi = fine[has], c_lo[has], c_hi[has]
        shifts = range(-1, 3) if problem.road.closed else (0,)
        for j in shifts:
            near = np.abs(s[:, None] - (fine[None, :] + j * L)) <= reach          # (len(s), len(fine))
            rows = np.flatnonzero(near.any(axis=1))
            if not len(rows):
                continue
            if choice.side == "left":
                need = np.max(np.where(near[rows], c_hi[None, :], -np.inf), axis=1) + half_m
                lo[rows] = np.minimum(np.maximum(lo[rows], need), hi[rows])
            else:
                need = np.min(np.where(near[rows], c_lo[None, :], np.inf), axis=1) - half_m
                hi[rows] = np.maximum(np.minimum(hi[rows], need), lo[rows])
    return lo, hi


def racing_line(problem: OcpProblem, ds_m: float | None = None,
                margin_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A smooth line within the road from the start state: least squared
    second differences of its points (:class:`planner.road.racing_line.SmoothLineQP`,
    the QP the planner's line guidance solves too), at the centreline's
    stations ``options.guess_line_ds_m`` apart. Bounds:
    ``-w_right + m <= n_i <= w_left - m`` (``m`` = half the car's width plus
    ``options.guess_line_margin_m``) and the first two offsets at the start's
    (so the line leaves along the road). A convex QP, solved by OSQP. On a
    road with obstacles in the problem's window the line is solved twice:
    without them, to choose their sides (:func:`obstacle_sides`), then with
    its offsets kept ``m`` beside each on its side
    (:func:`_obstacle_line_bounds`).

    Returns:
        ``(s_m, n_m)``: stations and lateral offsets, m.
    """
    p = problem
    road = RoadOnMesh(p.road, p.options)
    s = _stations(p, ds_m or p.options.guess_line_ds_m)
    th = road.theta(s)
    cx, cy = road.to_cartesian(s, np.zeros_like(s))
    half = 0.5 * p.vehicle.width_m + (p.options.guess_line_margin_m if margin_m is None else margin_m)
    hi = road.w_left(s) - half
    lo = np.minimum(-road.w_right(s) + half, hi)
    lo[:2] = hi[:2] = p.start.n_m
    qp = SmoothLineQP(cx, cy, th)
    n = qp.offsets(lo, hi)
    if obstacles_in_window(p):
        sides = obstacle_sides(p, s, n)
        lo_o, hi_o = _obstacle_line_bounds(p, s, sides, half, lo, hi)
        lo_o[:2] = hi_o[:2] = p.start.n_m
        n = qp.offsets(lo_o, hi_o)
    return s, n


def profile_guess(problem: OcpProblem, steady: SteadyStates | None = None) -> Guess:
    """The racing-line guess with the ESM's speeds and side-slips (module doc).

    Args:
        steady: the ESM's equilibria; default: the cached (or newly built)
            ESM of the problem's car and surface (:func:`esm.manifold.load_or_build`).
    """
    p, veh, opts = problem, problem.vehicle, problem.options
    if steady is None:
        from esm.manifold import load_or_build

        steady = SteadyStates(load_or_build(veh, p.surface))
    road = RoadOnMesh(p.road, opts)
    s, n = racing_line(p)
    kc = road.kappa(np.minimum(s, p.s_end_m - 1e-9))
    dn = np.gradient(n, s)
    chi = np.arctan2(dn, 1.0 - n * kc)
    stretch = np.hypot(dn, 1.0 - n * kc)              # path length per unit s
    kp = np.gradient(np.unwrap(road.theta(s) + chi), s) / stretch
    kp = np.convolve(np.pad(kp, 2, mode="edge"), np.full(5, 0.2), mode="valid")
    path = np.concatenate([[0.0], np.cumsum(0.5 * (stretch[1:] + stretch[:-1]) * np.diff(s))])
    v_cap = np.clip(steady.top_speed(kp), veh.v_min_mps, veh.v_max_mps)
    lim = longitudinal_limits(veh, p.surface)
    brake = max(lim.brake_max_mps2, opts.guess_brake_share * sliding_brake_limit(veh, p.surface))
    v = traction_braking_passes(path, v_cap, p.start.v_mps, opts.guess_accel_share * lim.accel_max_mps2,
                                brake, hold_start=True)
    v = np.clip(v, veh.v_min_mps, veh.v_max_mps)
    beta, delta, lam = steady.equilibrium(kp, v)
    beta[0] = p.start.beta_rad
    S, U = SpatialState, SpatialInput
    x = np.zeros((len(s), NX))
    x[:, S.V], x[:, S.R] = v, v * kp
    u = np.zeros((len(s), NU))
    u[:, U.DELTA] = np.clip(delta, -veh.delta_max_rad, veh.delta_max_rad)
    u[:, U.LAM] = np.clip(lam, veh.lam_min, veh.lam_max)
    wl, wr = road.w_left(s), road.w_right(s)
    for _ in range(12):
        xi = chi - beta
        rel = np.stack(corner_offsets(n, xi, kc, veh.length_m, veh.width_m)) - n   # (4, M)
        top, bottom = wl - _CORNER_CLEARANCE_M - rel.max(axis=0), -wr + _CORNER_CLEARANCE_M - rel.min(axis=0)
        n = np.where(bottom <= top, np.clip(n, bottom, top), 0.5 * (bottom + top))
        n[0] = p.start.n_m
        c = np.stack(corner_offsets(n, xi, kc, veh.length_m, veh.width_m))
        bad = (c.max(axis=0) > wl - 1e-9) | (c.min(axis=0) < -wr + 1e-9)
        bad[0] = False
        if not np.any(bad):
            break
        beta[bad] *= 0.8                                 # too narrow for the car at this angle
    x[:, S.N], x[:, S.XI], x[:, S.BETA] = n, chi - beta, beta
    x[0] = p.start.vector()
    return Guess("profile", s, x, u, _travel_time(s, x, kc))


def trajectory_guess(problem: OcpProblem, trajectory) -> Guess:
    """A time-domain trajectory with ``s_m``, ``d_m`` resampled in ``s``.

    The samples are taken in order of increasing ``s_m`` (repeats dropped);
    ``xi = psi - theta(s)`` is wrapped to (-pi, pi].

    Raises:
        OcpError: the trajectory does not cover the start of the problem or
            has fewer than two samples.
    """
    p = problem
    s = np.asarray(trajectory.s_m, dtype=float)
    if len(s) < 2:
        raise OcpError("warm start: the trajectory has fewer than two samples")
    keep = np.concatenate([[True], s[1:] > np.maximum.accumulate(s)[:-1] + 1e-9])
    s = s[keep]
    if s[0] > p.start.s_m + 1.0 or s[-1] < p.start.s_m + 0.5 * p.length_m:
        raise OcpError(f"warm start: the trajectory covers s in [{s[0]:.1f}, {s[-1]:.1f}] m, "
                       f"the problem [{p.start.s_m:.1f}, {p.s_end_m:.1f}] m")
    road = RoadOnMesh(p.road, p.options)
    theta = road.theta(np.clip(s, p.start.s_m, None))
    S, U = SpatialState, SpatialInput
    x = np.zeros((len(s), NX))
    x[:, S.N] = np.asarray(trajectory.d_m, dtype=float)[keep]
    x[:, S.XI] = np.angle(np.exp(1j * (np.asarray(trajectory.psi_rad, dtype=float)[keep] - theta)))
    x[:, S.V] = np.asarray(trajectory.v_mps, dtype=float)[keep]
    x[:, S.BETA] = np.asarray(trajectory.beta_rad, dtype=float)[keep]
    x[:, S.R] = np.asarray(trajectory.yaw_rate_radps, dtype=float)[keep]
    u = np.zeros((len(s), NU))
    u[:, U.DELTA] = np.asarray(trajectory.delta_rad, dtype=float)[keep]
    u[:, U.LAM] = np.asarray(trajectory.lam, dtype=float)[keep]
    t_s = np.asarray(getattr(trajectory, "t_s", np.full(len(keep), np.nan)), dtype=float)[keep]
    return Guess("trajectory", s, x, u, float(t_s[-1] - t_s[0]))


def make_guess(problem: OcpProblem, warm_start=None, manifold=None) -> Guess:
    """The first guess of a solve: the trajectory ``warm_start`` if given
    (:func:`trajectory_guess`), else the kind named by ``options.guess``
    (``manifold``: the ESM for the 'profile' guess; default: loaded or built)."""
    if warm_start is not None:
        return trajectory_guess(problem, warm_start)
    kind = problem.options.guess
    if kind == "profile":
        return profile_guess(problem, SteadyStates(manifold) if manifold is not None else None)
    if kind == "centreline":
        return centreline_guess(problem)
    raise OcpError(f"guess '{kind}': allowed {', '.join(GUESS_KINDS)}")
