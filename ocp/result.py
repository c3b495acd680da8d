"""Result of a minimum-time solve, and saving it.

:class:`OcpResult` holds Ipopt's verdict (``status``, ``success``,
``iterations``), timings, the minimum time, the solution as a time-domain
:class:`planner.trajectory.Trajectory` (at the mesh nodes, with ``s_m`` and
``d_m``) and per-mesh arrays in ``s`` (:class:`MeshSolution`), and the
resolved problem as a JSON-ready dict. :func:`save_result` writes
``summary.json``, ``problem.json``, ``trajectory.csv`` and ``mesh.csv``.
"""
from __future__ import annotations

import csv
import dataclasses
import math
import io
from pathlib import Path
from typing import Any

import numpy as np

from esm.common.atomic_write import write_json, write_text

#: Columns of ``mesh.csv`` (units in the names; inputs and dt per interval,
#: the last row repeats the last interval's inputs and has dt 0).
MESH_COLUMNS = ("s_m", "t_s", "n_m", "xi_rad", "v_mps", "beta_rad", "yaw_rate_radps",
                "delta_rad", "lambda", "dt_s", "kappa_1pm")


@dataclasses.dataclass(frozen=True)
class MeshSolution:
    """The solution on the mesh in ``s``.

    Node arrays have shape (N+1,), interval arrays (N,), collocation arrays (N, d).

    Attributes:
        s_m: node arc lengths, m.
        t_s: time at each node, s.
        n_m, xi_rad, v_mps, beta_rad, r_radps: node states.
        delta_rad, lam: inputs of each interval (held constant over it).
        dt_s: duration of each interval, s.
        s_coll_m: arc lengths of the collocation points, m.
        Fzf_N, Fzr_N: axle loads at the collocation points, N.
        kappa_coll_1pm: road curvature at the collocation points, 1/m.
        states_coll: (N, d, 5) states at the collocation points (physical,
            ordered as :class:`ocp.problem.SpatialState`), or None.
    """

    s_m: np.ndarray
    t_s: np.ndarray
    n_m: np.ndarray
    xi_rad: np.ndarray
    v_mps: np.ndarray
    beta_rad: np.ndarray
    r_radps: np.ndarray
    delta_rad: np.ndarray
    lam: np.ndarray
    dt_s: np.ndarray
    s_coll_m: np.ndarray
    Fzf_N: np.ndarray
    Fzr_N: np.ndarray
    kappa_coll_1pm: np.ndarray
    states_coll: np.ndarray | None = None

    def resample(self, per_interval: int) -> tuple[np.ndarray, np.ndarray]:
        """The solution's state polynomials at ``per_interval`` equal steps
        of every interval (the nodes included): ``(s_m (n,), states (n, 5))``,
        states ordered as :class:`ocp.problem.SpatialState`. Each interval's
        polynomial interpolates its start node and its collocation points
        (the collocation solution itself, between the nodes).

        Raises:
            ValueError: the solution has no collocation states.
        """
        if self.states_coll is None:
            raise ValueError("this solution has no collocation states to resample")
        x = np.column_stack([self.n_m, self.xi_rad, self.v_mps, self.beta_rad, self.r_radps])
        h = np.diff(self.s_m)
        tau = (self.s_coll_m[0] - self.s_m[0]) / h[0]
        pts = np.concatenate([[0.0], tau])
        q = np.arange(per_interval) / per_interval
        basis = np.ones((len(q), len(pts)))
        for r in range(len(pts)):
            for m in range(len(pts)):
                if m != r:
                    basis[:, r] *= (q - pts[m]) / (pts[r] - pts[m])
        support = np.concatenate([x[:-1, None, :], self.states_coll], axis=1)     # (N, d+1, 5)
        states = np.einsum("qr,krj->kqj", basis, support).reshape(-1, x.shape[1])
        s = (self.s_m[:-1, None] + h[:, None] * q[None, :]).ravel()
        return np.append(s, self.s_m[-1]), np.vstack([states, x[-1:]])

    def to_csv_text(self) -> str:
        """The node table as CSV text (:data:`MESH_COLUMNS`)."""
        kappa_node = np.concatenate([self.kappa_coll_1pm[:, 0], self.kappa_coll_1pm[-1:, -1]])
        cols = [self.s_m, self.t_s, self.n_m, self.xi_rad, self.v_mps, self.beta_rad, self.r_radps,
                np.append(self.delta_rad, self.delta_rad[-1]), np.append(self.lam, self.lam[-1]),
                np.append(self.dt_s, 0.0), kappa_node]
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(MESH_COLUMNS)
        for row in zip(*cols):
            w.writerow([f"{x:.9g}" for x in row])
        return buf.getvalue()


#: What to try after each Ipopt status that is not a success (by status;
#: :func:`failure_advice` falls back to the general advice).
_ADVICE = {
    "Maximum_Iterations_Exceeded":
        "raise the iteration limit (settings file: ipopt: {max_iter: ...}), or try another mesh "
        "size (--N)",
    "Maximum_CpuTime_Exceeded": "allow more time, or try a coarser mesh (--N)",
    "Maximum_WallTime_Exceeded":
        "the solve ran into its wall-clock limit (--max-wall-time, or ipopt: {max_wall_time: ...}): "
        "allow more time, try another first guess (--guess), or a coarser mesh (--N)",
    "Infeasible_Problem_Detected":
        "the start may be infeasible for the road ahead (too fast into the first corner, or too close "
        "to an edge): try a lower --v0 or a start on the centreline; check the track widths",
    "Restoration_Failed":
        "Ipopt lost feasibility: try another mesh size (--N) or a lower --v0",
    "Error_In_Step_Computation":
        "the linear systems became singular: try another mesh size (--N) or mesh rule (options: mesh)",
    "Search_Direction_Becomes_Too_Small":
        "Ipopt stalled near a solution: the last iterate may be usable (last_iterate_time_s); try "
        "a looser tolerance (ipopt: {tol: 1e-6}) or another mesh size (--N)",
    "Invalid_Option":
        "an Ipopt option of the settings file is not available in this build (the HSL solvers "
        "ma27/ma57 are not shipped): use linear_solver: mumps",
    "Invalid_Number_Detected":
        "a model evaluation gave NaN/inf (speed near zero or course angle near 90 deg): try a lower "
        "--v0, another mesh size (--N), or a smaller options: max_abs_course_rad",
}
_GENERAL_ADVICE = "try another mesh size (--N) or a lower --v0"


def failure_advice(status: str) -> str:
    """What a user can try after Ipopt ended with ``status`` (empty on success)."""
    if status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        return ""
    return _ADVICE.get(status, _GENERAL_ADVICE)


@dataclasses.dataclass(frozen=True)
class OcpResult:
    """Outcome of :func:`ocp.optimize.solve`.

    Attributes:
        status: Ipopt's return status string (e.g. ``"Solve_Succeeded"``).
        success: Ipopt reported success.
        iterations: Ipopt iterations.
        solve_time_s: wall time of the Ipopt call, s.
        build_time_s: wall time to build the NLP (transcription, derivatives), s.
        min_time_s: time to the end at the optimum, s (``None`` unless
            ``success``: a failed solve has no optimum).
        last_iterate_time_s: time to the end at Ipopt's last iterate, s
            (equals ``min_time_s`` on success; a diagnostic otherwise).
        rate_penalty_s: value of the input-rate penalty at the last iterate, s.
        trajectory: :class:`planner.trajectory.Trajectory` at the mesh nodes
            (inputs of the interval starting there; the last node repeats them).
        mesh: :class:`MeshSolution`.
        problem: the resolved problem (``OcpProblem.to_dict()`` plus the mesh nodes).
        w_opt: the scaled decision vector of the last iterate (for warm starts).
        coarse_iterations: Ipopt iterations of the coarse solve of a mesh
            continuation (0 without one); ``build_time_s`` and
            ``solve_time_s`` include that solve.
        coarse_intervals: mesh size of that coarse solve (0 without one).
        guess: kind of the first guess ('centreline', 'profile', 'trajectory';
            with a mesh continuation, the coarse solve's).
        guess_time_s: the first guess's own travel time to the end, s
            (``nan`` if unknown).
        lam_g: constraint multipliers of the last iterate (for warm starts).
        lam_x: bound multipliers of the last iterate (for warm starts).
        obstacles: the road's obstacles in the problem's window, JSON-ready:
            number (from 1), kind, label, station range [m], the side the
            solve passed it on and why (:func:`ocp.guess.guess_sides`), and
            the solution's exact clearance from it [m] (empty without
            obstacles).
        obstacle_clearance_m: smallest exact distance [m] of the footprint
            from any obstacle at the trajectory's samples (the mesh nodes;
            :func:`planner.road.footprint_clearance`); None without obstacles.
        obstacle_clearance_between_m: the same over the state polynomials
            resampled at 20 points per interval (between the nodes); None
            without obstacles.
    """

    status: str
    success: bool
    iterations: int
    solve_time_s: float
    build_time_s: float
    min_time_s: float | None
    last_iterate_time_s: float
    rate_penalty_s: float
    trajectory: Any
    mesh: MeshSolution
    problem: dict
    w_opt: np.ndarray = dataclasses.field(repr=False, default=None)
    coarse_iterations: int = 0
    coarse_intervals: int = 0
    guess: str = "centreline"
    guess_time_s: float = float("nan")
    lam_g: np.ndarray = dataclasses.field(repr=False, default=None)
    lam_x: np.ndarray = dataclasses.field(repr=False, default=None)
    obstacles: list = dataclasses.field(default_factory=list)
    obstacle_clearance_m: float | None = None
    obstacle_clearance_between_m: float | None = None

    @property
    def advice(self) -> str:
        """What to try when the solve failed (:func:`failure_advice`; empty on success)."""
        return failure_advice(self.status) if not self.success else ""

    @property
    def max_abs_beta_rad(self) -> float:
        """Largest abs(beta) over the mesh nodes, rad."""
        return float(np.max(np.abs(self.mesh.beta_rad)))

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures of the solve (units in the keys)."""
        traj = self.trajectory
        return {
            "track": self.problem["road"]["name"],
            "vehicle": self.problem["vehicle"]["name"],
            "surface": self.problem["surface"]["name"],
            "solver_status": self.status,
            "success": self.success,
            "min_time_s": self.min_time_s if self.success else None,
            "last_iterate_time_s": self.last_iterate_time_s,
            "rate_penalty_s": self.rate_penalty_s,
            "N": len(self.mesh.s_m) - 1,
            "iterations": self.iterations,
            "solve_time_s": self.solve_time_s,
            "build_time_s": self.build_time_s,
            "coarse_intervals": self.coarse_intervals,
            "coarse_iterations": self.coarse_iterations,
            "guess": self.guess,
            "guess_time_s": self.guess_time_s if math.isfinite(self.guess_time_s) else None,
            "advice": self.advice,
            "max_abs_beta_rad": self.max_abs_beta_rad,
            "drift_time_share": traj.drift_time_share(0.4),
            "max_v_mps": float(np.max(self.mesh.v_mps)),
            "min_v_mps": float(np.min(self.mesh.v_mps)),
            "s_start_m": float(self.mesh.s_m[0]),
            "s_end_m": float(self.mesh.s_m[-1]),
            "obstacles": list(self.obstacles),
            "obstacle_clearance_m": self.obstacle_clearance_m,
            "obstacle_clearance_between_m": self.obstacle_clearance_between_m,
            "obstacle_free": (None if self.obstacle_clearance_m is None else
                              bool(min(self.obstacle_clearance_m, self.obstacle_clearance_between_m) > 0.0)),
        }


def save_result(result: OcpResult, out_dir: str | Path) -> dict[str, Path]:
    """Write ``summary.json``, ``problem.json`` and, on success,
    ``trajectory.csv`` and ``mesh.csv`` into ``out_dir`` (each atomically).
    A failed solve removes stale trajectory files from an earlier run.

    Returns:
        The paths written, by name.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"summary": out / "summary.json", "problem": out / "problem.json",
             "trajectory": out / "trajectory.csv", "mesh": out / "mesh.csv"}
    write_json(paths["problem"], result.problem)
    if result.success:
        result.trajectory.to_csv(paths["trajectory"])
        write_text(paths["mesh"], result.mesh.to_csv_text())
    else:
        for key in ("trajectory", "mesh"):
            paths.pop(key).unlink(missing_ok=True)
    write_json(paths["summary"], result.summary())
    return paths
