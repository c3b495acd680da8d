"""Solve the minimum-time problem: checks, transcription, Ipopt, results.

:func:`solve` is the one entry point; :func:`mesh_study` repeats it on
N, 2N, 4N intervals (each warm-started from the previous solution) and
returns the minimum times as data.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from typing import Any, Sequence

import casadi as ca
import numpy as np

from ocp.errors import OcpError
from ocp.guess import simple_guess, trajectory_guess
from ocp.problem import OcpProblem, SpatialInput, SpatialState, LoadIndex
from ocp.result import MeshSolution, OcpResult
from ocp.transcription import RoadOnMesh, Transcription, transcribe
from planner.road.footprint import corner_offsets

log = logging.getLogger(__name__)

#: Fewest mesh intervals accepted.
MIN_INTERVALS = 4
#: Fewest intervals of the coarse mesh of a continuation (below it, no continuation).
COARSE_MIN_INTERVALS = 20


def check_problem(problem: OcpProblem) -> None:
    """Reject an ill-posed problem before any solve.

    Raises:
        OcpError: mesh too small; end arc length not after the start or
            outside the road; start speed outside the car's range; start
            course angle ``xi + beta`` outside the allowed band; start
            footprint off the road (each with the offending numbers).
    """
    p, veh, st = problem, problem.vehicle, problem.start
    name = p.road.name
    if p.n_intervals < MIN_INTERVALS:
        raise OcpError(f"mesh of {p.n_intervals} intervals; need at least {MIN_INTERVALS}")
    if not p.s_end_m > st.s_m:
        raise OcpError(f"end arc length {p.s_end_m} m is not after the start s = {st.s_m} m")
    L = float(p.road.length_m)
    closed = bool(p.road.closed)
    if closed:
        if p.s_end_m - st.s_m > L + 1e-9:
            raise OcpError(f"closed road '{name}' is {L:.3f} m long; the problem spans "
                           f"{p.s_end_m - st.s_m:.3f} m (at most one lap)")
    elif st.s_m < 0.0 or p.s_end_m > L + 1e-9:
        raise OcpError(f"s range [{st.s_m}, {p.s_end_m}] m is outside the open road '{name}' [0, {L:.3f}] m")
    if not veh.v_min_mps <= st.v_mps <= veh.v_max_mps:
        raise OcpError(f"start speed {st.v_mps} m/s is outside the car's range "
                       f"[{veh.v_min_mps}, {veh.v_max_mps}] m/s")
    course = st.xi_rad + st.beta_rad
    if abs(course) > p.options.max_abs_course_rad:
        raise OcpError(f"start course angle xi + beta = {course:.3f} rad is outside "
                       f"±{p.options.max_abs_course_rad} rad (the car must move along the road)")
    road = RoadOnMesh(p.road, p.options)
    s0 = np.array([st.s_m])
    kappa = float(road.kappa(s0)[0])
    wl, wr = float(road.w_left(s0)[0]), float(road.w_right(s0)[0])
    d = [float(c) for c in corner_offsets(st.n_m, st.xi_rad, kappa, veh.length_m, veh.width_m)]
    worst = max(max(c - wl, -wr - c) for c in d)
    if worst > 0.0:
        raise OcpError(f"start state is off the road '{name}': at s = {st.s_m} m, d = {st.n_m} m, "
                       f"xi = {st.xi_rad} rad a footprint corner is {worst:.3f} m outside "
                       f"[-{wr:.3f}, {wl:.3f}] m (infeasible before any solve)")


def _ipopt_options(problem: OcpProblem) -> dict[str, Any]:
    return {"ipopt": problem.ipopt.as_ipopt(), "print_time": False, "verbose": False, "expand": False,
            **({"ipopt.sb": "yes"} if problem.ipopt.print_level == 0 else {})}


def _extract(tr: Transcription, w: np.ndarray) -> tuple[MeshSolution, Any, float, float]:
    from planner.trajectory import Trajectory

    blocks = tr.unpack(w)
    T, dt_k, J_rate = (np.asarray(o, dtype=float).ravel() for o in tr.outputs(w)[:3])
    x, u = blocks["x"], blocks["u"]
    z = blocks["z"] if "z" in blocks else tr.loads(w)
    # Ipopt may leave a variable up to its bound-relaxation (1e-8) beyond a
    # bound; report inputs inside the car's bounds.
    u = np.clip(u, tr.unpack(tr.lbx)["u"], tr.unpack(tr.ubx)["u"])
    S, U, Z = SpatialState, SpatialInput, LoadIndex
    t = np.concatenate([[0.0], np.cumsum(dt_k)])
    mesh = MeshSolution(
        s_m=tr.s_nodes.copy(), t_s=t, n_m=x[:, S.N], xi_rad=x[:, S.XI], v_mps=x[:, S.V],
        beta_rad=x[:, S.BETA], r_radps=x[:, S.R], delta_rad=u[:, U.DELTA], lam=u[:, U.LAM],
        dt_s=dt_k, s_coll_m=tr.s_coll.copy(), Fzf_N=z[..., Z.FZF], Fzr_N=z[..., Z.FZR],
        kappa_coll_1pm=tr.kappa_coll.copy())
    xs, ys = tr.road.to_cartesian(tr.s_nodes, mesh.n_m)
    psi = np.unwrap(tr.road.theta(tr.s_nodes) + mesh.xi_rad)
    traj = Trajectory(t_s=t, x_m=xs, y_m=ys, psi_rad=psi, v_mps=mesh.v_mps, beta_rad=mesh.beta_rad,
                      yaw_rate_radps=mesh.r_radps, delta_rad=np.append(mesh.delta_rad, mesh.delta_rad[-1]),
                      lam=np.append(mesh.lam, mesh.lam[-1]), s_m=tr.s_nodes.copy(), d_m=mesh.n_m)
    return mesh, traj, float(T[0]), float(J_rate[0])


def solve(problem: OcpProblem, warm_start: Any = None) -> OcpResult:
    """Minimum time of ``problem`` by direct collocation and Ipopt.

    Without a warm start and with ``options.continuation = c > 1``, the
    problem is first solved on ``N // c`` intervals (same mesh rule, simple
    guess) and the full mesh is warm-started from that solution (mesh
    continuation; the result's ``coarse_*`` fields and times include it). If
    the coarse solve fails, the full mesh starts from the simple guess.

    Args:
        problem: the problem description.
        warm_start: ``None`` (simple guess, see :mod:`ocp.guess`), a
            :class:`planner.trajectory.Trajectory` with ``s_m``/``d_m``
            (resampled on the mesh), or an :class:`OcpResult` (its trajectory).

    Returns:
        :class:`OcpResult`; Ipopt failing is reported there
        (``success = False``, ``status``, ``min_time_s = None``, ``advice``),
        not raised.

    Raises:
        OcpError: the problem is ill-posed (:func:`check_problem`), or the
            warm start does not cover it.
    """
    check_problem(problem)
    c = problem.options.continuation
    n_coarse = problem.n_intervals // c if c > 1 else 0
    if warm_start is not None or n_coarse < COARSE_MIN_INTERVALS:
        return _solve_mesh(problem, warm_start)
    coarse = _solve_mesh(problem.with_mesh(n_coarse), None)
    log.info("mesh continuation: coarse mesh of %d intervals %s after %d iterations",
             n_coarse, coarse.status, coarse.iterations)
    fine = _solve_mesh(problem, coarse if coarse.success else None)
    return dataclasses.replace(fine, build_time_s=fine.build_time_s + coarse.build_time_s,
                               solve_time_s=fine.solve_time_s + coarse.solve_time_s,
                               coarse_iterations=coarse.iterations, coarse_intervals=n_coarse)


def _solve_mesh(problem: OcpProblem, warm_start: Any) -> OcpResult:
    """One transcription and Ipopt run of ``problem`` (see :func:`solve`)."""
    t0 = time.perf_counter()
    tr = transcribe(problem)
    opts = _ipopt_options(problem)
    solver = ca.nlpsol("ocp", "ipopt", tr.nlp, {**opts, **tr.derivatives})
    if isinstance(warm_start, OcpResult):
        warm_start = warm_start.trajectory
    w0 = simple_guess(tr) if warm_start is None else trajectory_guess(tr, warm_start)
    build_time = time.perf_counter() - t0
    log.info("OCP '%s': %d intervals, %d variables, %d constraints; built in %.2f s; Ipopt running",
             problem.road.name, tr.N, tr.n_variables, tr.n_constraints, build_time)
    t1 = time.perf_counter()
    try:
        sol = solver(x0=w0, lbx=tr.lbx, ubx=tr.ubx, lbg=tr.lbg, ubg=tr.ubg)
        stats = solver.stats()
        w = np.asarray(sol["x"], dtype=float).ravel()
    except RuntimeError as exc:       # evaluation errors surface as exceptions in some builds
        stats = {"return_status": f"Error: {exc}".splitlines()[0], "success": False, "iter_count": 0}
        w = w0
    solve_time = time.perf_counter() - t1
    status = str(stats.get("return_status", "unknown"))
    success = bool(stats.get("success", False)) and status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    mesh, traj, T, J_rate = _extract(tr, w)
    resolved = problem.to_dict()
    resolved["mesh_s_m"] = tr.s_nodes.tolist()
    resolved["ipopt_resolved"] = opts
    iterations = 0 if status == "Invalid_Option" else int(stats.get("iter_count", 0))   # not set then
    result = OcpResult(status=status, success=success, iterations=iterations,
                       solve_time_s=solve_time, build_time_s=build_time,
                       min_time_s=T if success else None, last_iterate_time_s=T, rate_penalty_s=J_rate,
                       trajectory=traj, mesh=mesh, problem=resolved, w_opt=w)
    if success:
        log.info("OCP '%s': %s after %d iterations in %.2f s; time %.4f s",
                 problem.road.name, status, result.iterations, solve_time, T)
    else:
        log.warning("OCP '%s': Ipopt ended with %s after %d iterations (no optimum); try: %s",
                    problem.road.name, status, result.iterations, result.advice)
    return result


@dataclasses.dataclass(frozen=True)
class MeshStudy:
    """Minimum time against the mesh size.

    Attributes:
        n_intervals: mesh sizes (N, 2N, 4N, ...).
        min_time_s: minimum time on each (``nan`` where Ipopt failed), s.
        status: Ipopt status of each solve.
        solve_time_s: Ipopt wall time of each solve, s.
        results: the solves themselves.
    """

    n_intervals: list[int]
    min_time_s: list[float]
    status: list[str]
    solve_time_s: list[float]
    results: list[OcpResult] = dataclasses.field(repr=False, default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready table (times of failed solves as ``None``)."""
        return {"n_intervals": self.n_intervals,
                "min_time_s": [None if not math.isfinite(t) else t for t in self.min_time_s],
                "status": self.status, "solve_time_s": self.solve_time_s}


def mesh_study(problem: OcpProblem, factors: Sequence[int] = (1, 2, 4),
               known: dict[int, OcpResult] | None = None) -> MeshStudy:
    """Solve ``problem`` with ``factor * N`` intervals for each factor, each
    warm-started from the previous (successful) solution.

    Args:
        known: existing solutions of ``problem`` by mesh size, reused
            instead of solving again.
    """
    known = dict(known or {})
    results: list[OcpResult] = []
    prev = None
    for f in factors:
        n = f * problem.n_intervals
        res = known[n] if n in known else solve(problem.with_mesh(n), warm_start=prev)
        results.append(res)
        if res.success:
            prev = res
    return MeshStudy(n_intervals=[len(r.mesh.s_m) - 1 for r in results],
                     min_time_s=[r.min_time_s if r.success else float("nan") for r in results],
                     status=[r.status for r in results],
                     solve_time_s=[r.solve_time_s for r in results], results=results)


def scenario(track: str, *, v0_mps: float | None = None, n_intervals: int | None = None,
             d0_m: float = 0.0, settings: Any = None, s0_m: float = 0.0) -> OcpProblem:
    """The reference-scenario problem on a track (shipped name or file).

    Start at ``s = s0_m`` (default 0), lateral offset ``d0_m`` (0: the centreline), heading
    along the road, ``beta = r = 0``, speed ``v0_mps`` (default 12 m/s open,
    13 m/s closed); end at the finish line, or after one lap of a closed track.

    Raises:
        planner.errors.RoadError: unknown or malformed track.
    """
    from planner.road import load_road
    from ocp.problem import scenario_problem

    problem = scenario_problem(load_road(track), v0_mps=v0_mps, n_intervals=n_intervals, settings=settings,
                               s0_m=s0_m)
    if d0_m:
        problem = dataclasses.replace(problem, start=dataclasses.replace(problem.start, n_m=float(d0_m)))
    return problem
