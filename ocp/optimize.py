"""Solve the minimum-time problem: checks, transcription, Ipopt, results.

:func:`solve` is the one entry point; :func:`mesh_study` repeats it on
N, 2N, 4N intervals (each warm-started from the previous solution) and
returns the minimum times as data.
"""
from __future__ import annotations

import ctypes
import dataclasses
import functools
import logging
import math
import time
from pathlib import Path
from typing import Any, Sequence

import casadi as ca
import numpy as np

from ocp.errors import OcpError
from ocp.guess import detour_guess, guess_sides, make_guess, problem_obstacles
from ocp.problem import LoadIndex, OcpProblem, RoadOnMesh, SpatialInput, SpatialState
from ocp.result import MeshSolution, OcpResult
from ocp.scenario import scenario, scenario_problem  # noqa: F401 (the entry points users call with solve)
from ocp.transcription import Transcription, split_blocks, transcribe
from planner.road.footprint import corner_offsets

__all__ = ["MeshStudy", "check_problem", "mesh_study", "scenario", "scenario_problem", "set_blas_threads", "solve"]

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
        kappa_coll_1pm=tr.kappa_coll.copy(), states_coll=blocks["xc"].copy())
    xs, ys = tr.road.to_cartesian(tr.s_nodes, mesh.n_m)
    psi = np.unwrap(tr.road.theta(tr.s_nodes) + mesh.xi_rad)
    traj = Trajectory(t_s=t, x_m=xs, y_m=ys, psi_rad=psi, v_mps=mesh.v_mps, beta_rad=mesh.beta_rad,
                      yaw_rate_radps=mesh.r_radps, delta_rad=np.append(mesh.delta_rad, mesh.delta_rad[-1]),
                      lam=np.append(mesh.lam, mesh.lam[-1]), s_m=tr.s_nodes.copy(), d_m=mesh.n_m)
    return mesh, traj, float(T[0]), float(J_rate[0])


#: Points per mesh interval at which :func:`trajectory_clearance` checks a solution between its nodes.
CLEARANCE_POINTS_PER_INTERVAL = 20


def trajectory_clearance(problem: OcpProblem, s_m: np.ndarray, states: np.ndarray,
                         obstacles: Sequence[Any] | None = None) -> np.ndarray:
    """Exact distance [m] of the footprint from the obstacles
    (:func:`planner.road.footprint_clearance`; default the road's) at
    problem stations ``s_m`` with spatial states ``states`` (n, 5)
    (``inf`` without obstacles)."""
    from planner.road import footprint_clearance

    road = RoadOnMesh(problem.road, problem.options)
    S = SpatialState
    x, y = road.to_cartesian(s_m, states[:, S.N])
    psi = road.theta(s_m) + states[:, S.XI]
    return footprint_clearance(problem_obstacles(problem) if obstacles is None else tuple(obstacles), x, y, psi,
                               problem.vehicle.length_m, problem.vehicle.width_m)


def _obstacle_report(problem: OcpProblem, tr: Transcription,
                     mesh: MeshSolution) -> tuple[list, float | None, float | None]:
    """The obstacles of the solve (as :attr:`OcpResult.obstacles`) and the
    smallest clearance at the nodes and between them (None, None without
    obstacle constraints)."""
    if tr.obstacles is None:
        return [], None, None
    nodes = np.column_stack([mesh.n_m, mesh.xi_rad, mesh.v_mps, mesh.beta_rad, mesh.r_radps])
    at_nodes = trajectory_clearance(problem, mesh.s_m, nodes)
    s_fine, fine = mesh.resample(CLEARANCE_POINTS_PER_INTERVAL)
    between = trajectory_clearance(problem, s_fine, fine)
    obstacles = problem_obstacles(problem)
    out = []
    for c in tr.obstacles.sides:
        o = obstacles[c.index]
        row = {"obstacle": c.index + 1, "kind": o.kind, "label": o.label, "s_lo_m": float(o.s_lo_m),
               "s_hi_m": float(o.s_hi_m)}
        row.update({k: v for k, v in c.to_dict().items() if k != "index"})
        row["clearance_m"] = float(np.min(trajectory_clearance(problem, s_fine, fine, (o,))))
        out.append(row)
    return out, float(np.min(at_nodes)), float(np.min(between))


def solve(problem: OcpProblem, warm_start: Any = None, *, manifold: Any = None) -> OcpResult:
    """Minimum time of ``problem`` by direct collocation and Ipopt.

    Without a warm start and with ``options.continuation = c > 1``, the
    problem is first solved on ``N // c`` intervals (same mesh rule, the
    first guess of ``options.guess``) and the full mesh is warm-started from
    that solution (mesh continuation; the result's ``coarse_*`` fields and
    times include it), with its multipliers too when
    ``options.continuation_duals``. If the coarse solve fails, the full mesh
    starts from the first guess.

    Args:
        problem: the problem description.
        warm_start: ``None`` (the first guess of ``options.guess``, see
            :mod:`ocp.guess`), a :class:`planner.trajectory.Trajectory` with
            ``s_m``/``d_m`` (resampled on the mesh), or an :class:`OcpResult`
            (its trajectory).
        manifold: the ESM of the problem's car and surface, for the
            'profile' guess (default: :func:`esm.manifold.load_or_build`,
            from the cache or built).

    On a road with obstacles (``road.obstacles``), the side to pass each one
    on is chosen from the first guess (:func:`ocp.guess.guess_sides`), the
    guess is moved round any obstacle it does not pass on that side with
    room (:func:`ocp.guess.detour_guess`), and the result records the sides
    and the solution's exact clearances (:attr:`OcpResult.obstacles`).

    Returns:
        :class:`OcpResult`; Ipopt failing is reported there
        (``success = False``, ``status``, ``min_time_s = None``, ``advice``),
        not raised.

    Raises:
        OcpError: the problem is ill-posed (:func:`check_problem`), the
            warm start does not cover it, or an obstacle leaves the car no room.
    """
    check_problem(problem)
    c = problem.options.continuation
    n_coarse = problem.n_intervals // c if c > 1 else 0
    if warm_start is not None or n_coarse < COARSE_MIN_INTERVALS:
        return _solve_mesh(problem, warm_start, manifold=manifold)
    coarse = _solve_mesh(problem.with_mesh(n_coarse), None, manifold=manifold)
    log.info("mesh continuation: coarse mesh of %d intervals %s after %d iterations",
             n_coarse, coarse.status, coarse.iterations)
    duals = coarse if coarse.success and problem.options.continuation_duals else None
    fine = _solve_mesh(problem, coarse if coarse.success else None, duals=duals)
    return dataclasses.replace(fine, build_time_s=fine.build_time_s + coarse.build_time_s,
                               solve_time_s=fine.solve_time_s + coarse.solve_time_s,
                               coarse_iterations=coarse.iterations, coarse_intervals=n_coarse,
                               guess=coarse.guess, guess_time_s=coarse.guess_time_s)


@functools.lru_cache(maxsize=1)
def _openblas():
    """casadi's bundled OpenBLAS (the BLAS under MUMPS), or ``None``."""
    folder = Path(ca.__file__).resolve().parent
    for path in sorted(folder.glob("*casadi-tp-openblas*")):
        try:
            lib = ctypes.CDLL(str(path))
            lib.openblas_set_num_threads.argtypes = [ctypes.c_int]
            return lib
        except (OSError, AttributeError):
            continue
    return None


def set_blas_threads(threads: int) -> bool:
    """Set the thread count of casadi's bundled OpenBLAS, the BLAS of the
    linear solver (MUMPS) inside Ipopt, for this process. With more than one
    thread the order of its floating-point sums depends on the scheduling,
    so Ipopt's iterates, and on a long solve its path, can differ between
    runs and machines. Returns False where no bundled OpenBLAS is found."""
    lib = _openblas()
    if lib is None:
        log.debug("no bundled OpenBLAS found; BLAS threads left as they are")
        return False
    lib.openblas_set_num_threads(int(threads))
    return True


class _Progress(ca.Callback):
    """Ipopt iteration callback that logs the iteration, objective,
    constraint violation and elapsed time at most every ``every_s`` seconds."""

    def __init__(self, label: str, nx: int, lbg: np.ndarray, ubg: np.ndarray, every_s: float) -> None:
        ca.Callback.__init__(self)
        self._label, self._nx, self._ng = label, nx, len(lbg)
        self._lbg, self._ubg, self._every = lbg, ubg, every_s
        self.iteration = -1
        self._t0 = time.perf_counter()
        self._last = self._t0
        self.construct("ocp_progress", {"enable_fd": False})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self._nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self._ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        self.iteration += 1
        now = time.perf_counter()
        if now - self._last >= self._every:
            self._last = now
            g = np.asarray(arg[ca.nlpsol_out().index("g")], dtype=float).ravel()
            f = float(arg[ca.nlpsol_out().index("f")])
            viol = float(np.max(np.maximum(np.maximum(self._lbg - g, g - self._ubg), 0.0), initial=0.0))
            log.info("OCP '%s': iteration %d, objective %.4f s, infeasibility %.2e, %.0f s", self._label,
                     self.iteration, f, viol, now - self._t0)
        return [0]


def _dual_start(tr: Transcription, coarse: OcpResult) -> tuple[np.ndarray, np.ndarray] | None:
    """Multipliers of a coarse solution carried onto ``tr``'s mesh: each fine
    interval takes the multipliers of the coarse interval holding its
    midpoint, scaled by the ratio of the interval lengths (the constraints
    of an interval scale with its length); the node variables' bound
    multipliers are taken from the nearest coarse node."""
    if coarse.lam_g is None or coarse.lam_x is None or tr.obstacle_rows or coarse.obstacles:
        return None                 # with obstacles the blocks differ between the meshes: primal start only
    s_c = np.asarray(coarse.mesh.s_m, dtype=float)
    Nc, N, d = len(s_c) - 1, tr.N, tr.d
    ng = tr.lbg.size // N
    if coarse.lam_g.size != Nc * ng:
        return None
    mid = 0.5 * (tr.s_nodes[:-1] + tr.s_nodes[1:])
    k = np.clip(np.searchsorted(s_c, mid, side="right") - 1, 0, Nc - 1)
    ratio = (np.diff(tr.s_nodes) / np.diff(s_c)[k])[:, None]
    lam_g = (coarse.lam_g.reshape(Nc, ng)[k] * ratio).ravel()
    # bound multipliers, block by block as laid out by the decision vector
    try:
        c = split_blocks(coarse.lam_x, Nc, d, tr.algebraic_loads)
    except ValueError:
        return None
    nodes_c = np.clip(np.searchsorted(s_c, tr.s_nodes), 0, Nc)
    fine = {"x": c["x"][nodes_c], "xc": c["xc"][k] * ratio[:, :, None], "u": c["u"][k] * ratio}
    if "z" in c:
        fine["z"] = c["z"][k] * ratio[:, :, None]
    lam_x = np.concatenate([b.ravel() for b in fine.values()])
    if lam_x.size != tr.n_variables:
        return None
    return lam_x, lam_g


def _solve_mesh(problem: OcpProblem, warm_start: Any, duals: OcpResult | None = None,
                manifold: Any = None) -> OcpResult:
    """One transcription and Ipopt run of ``problem`` (see :func:`solve`)."""
    t0 = time.perf_counter()
    if isinstance(warm_start, OcpResult):
        warm_start = warm_start.trajectory
    guess = make_guess(problem, warm_start, manifold=manifold)
    sides = guess_sides(problem, guess)
    guess = detour_guess(problem, guess, sides)
    tr = transcribe(problem, sides=sides)
    opts = _ipopt_options(problem)
    dual0 = _dual_start(tr, duals) if duals is not None else None
    if dual0 is not None:
        opts["ipopt"] = {**opts["ipopt"], "warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
                         "warm_start_mult_bound_push": 1e-6, "mu_init": 1e-5}
    progress = None
    if problem.options.progress_every_s > 0:
        progress = _Progress(str(problem.road.name), tr.n_variables, tr.lbg, tr.ubg,
                             problem.options.progress_every_s)
        opts["iteration_callback"] = progress
    solver = ca.nlpsol("ocp", "ipopt", tr.nlp, {**opts, **tr.derivatives})
    w0 = tr.initial_point(guess)
    build_time = time.perf_counter() - t0
    own = f" (its own time {guess.time_s:.2f} s)" if math.isfinite(guess.time_s) else ""
    log.info("OCP '%s': %d intervals, %d variables, %d constraints; %s guess%s; built in %.2f s; "
             "Ipopt running", problem.road.name, tr.N, tr.n_variables, tr.n_constraints, guess.kind, own,
             build_time)
    set_blas_threads(problem.options.blas_threads)
    t1 = time.perf_counter()
    args = {"x0": w0, "lbx": tr.lbx, "ubx": tr.ubx, "lbg": tr.lbg, "ubg": tr.ubg}
    if dual0 is not None:
        args["lam_x0"], args["lam_g0"] = dual0
    lam_x = lam_g = None
    try:
        sol = solver(**args)
        stats = solver.stats()
        w = np.asarray(sol["x"], dtype=float).ravel()
        lam_x = np.asarray(sol["lam_x"], dtype=float).ravel()
        lam_g = np.asarray(sol["lam_g"], dtype=float).ravel()
    except RuntimeError as exc:       # evaluation errors surface as exceptions in some builds
        stats = {"return_status": f"Error: {exc}".splitlines()[0], "success": False, "iter_count": 0}
        w = w0
    solve_time = time.perf_counter() - t1
    status = str(stats.get("return_status", "unknown"))
    success = bool(stats.get("success", False)) and status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    mesh, traj, T, J_rate = _extract(tr, w)
    obstacles, clear_nodes, clear_between = _obstacle_report(problem, tr, mesh)
    resolved = problem.to_dict()
    resolved["mesh_s_m"] = tr.s_nodes.tolist()
    resolved["ipopt_resolved"] = {k: v for k, v in opts.items() if k != "iteration_callback"}
    iterations = 0 if status == "Invalid_Option" else int(stats.get("iter_count", 0))   # not set then
    result = OcpResult(status=status, success=success, iterations=iterations,
                       solve_time_s=solve_time, build_time_s=build_time,
                       min_time_s=T if success else None, last_iterate_time_s=T, rate_penalty_s=J_rate,
                       trajectory=traj, mesh=mesh, problem=resolved, w_opt=w, guess=guess.kind,
                       guess_time_s=float(guess.time_s), lam_g=lam_g, lam_x=lam_x, obstacles=obstacles,
                       obstacle_clearance_m=clear_nodes, obstacle_clearance_between_m=clear_between)
    if success and clear_nodes is not None:
        log.info("OCP '%s': smallest obstacle clearance %.3f m at the nodes, %.3f m between them",
                 problem.road.name, clear_nodes, clear_between)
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
