"""Where the mesh nodes of the transcription go.

By default (option ``mesh: time``) the nodes split the *guessed travel time*
into equal parts: the local interval length is ``v_guess(s) * mesh_dt_s``,
clipped to ``[mesh_ds_min_m, mesh_ds_max_m]``, with ``v_guess`` the
curvature-limited speed of :func:`ocp.guess.speed_profile` on the
centreline, so the intervals are short in tight corners and braking zones
and long on straights. :func:`mesh_density` is that rule; its integral over
the manoeuvre is the default mesh size (:func:`mesh_size`). ``mesh:
uniform`` gives equal lengths. :func:`mesh_nodes` then moves nodes onto
curvature discontinuities (``snap_to_breaks``) so that no interval straddles
a straight-to-arc joint.

The mesh rule does not depend on the first guess the solve starts from
(option ``guess``): changing the guess never changes the problem.
"""
from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np

from ocp.guess import speed_profile
from ocp.problem import OcpProblem, RoadOnMesh

log = logging.getLogger(__name__)


def curvature_breaks(road: RoadOnMesh, s0: float, s1: float, ds_m: float, tol_1pm: float) -> list[tuple[float, float]]:
    """Discontinuities of the curvature in ``(s0, s1)``: ``[(s_m, jump_1pm)]``.

    A jump between two samples ``ds_m`` apart counts when it exceeds
    ``tol_1pm`` and four times the jumps either side (a step, not a steep
    but smooth change); its position is refined by bisection to 1e-9 m.
    """
    n = max(3, int(math.ceil((s1 - s0) / ds_m)) + 1)
    s = np.linspace(s0, s1, n)
    k = road.kappa(s)
    dk = np.abs(np.diff(k))
    out = []
    for i in np.nonzero(dk > tol_1pm)[0]:
        left = dk[i - 1] if i > 0 else 0.0
        right = dk[i + 1] if i + 1 < len(dk) else 0.0
        if dk[i] <= 4.0 * max(left, right):
            continue
        a, b = s[i], s[i + 1]
        ka = k[i]
        for _ in range(60):
            if b - a < 1e-9:
                break
            m = 0.5 * (a + b)
            if abs(road.kappa(np.array([m]))[0] - ka) < 0.5 * dk[i]:
                a = m
            else:
                b = m
        out.append((0.5 * (a + b), float(dk[i])))
    return out


@dataclasses.dataclass(frozen=True)
class MeshDensity:
    """Target interval length along the manoeuvre.

    Attributes:
        s_m: stations, m (increasing, from the start to the end).
        ds_m: target interval length at each station, m.
        cumulative: running integral of ``1 / ds_m`` (intervals so far), -.
    """

    s_m: np.ndarray
    ds_m: np.ndarray
    cumulative: np.ndarray

    @property
    def intervals(self) -> float:
        """Number of intervals the density asks for over the whole manoeuvre."""
        return float(self.cumulative[-1])

    def nodes(self, n_intervals: int) -> np.ndarray:
        """``n_intervals + 1`` nodes, m, splitting the density into equal parts."""
        q = np.linspace(0.0, self.cumulative[-1], int(n_intervals) + 1)
        s = np.interp(q, self.cumulative, self.s_m)
        s[0], s[-1] = self.s_m[0], self.s_m[-1]
        return s


def mesh_density(problem: OcpProblem, road: RoadOnMesh | None = None) -> MeshDensity:
    """The mesh rule of ``problem.options`` (module doc) on its manoeuvre.

    ``mesh: time``: ``ds(s) = clip(v_guess(s) mesh_dt_s, mesh_ds_min_m,
    mesh_ds_max_m)``; ``mesh: uniform``: ``ds = mesh_ds_max_m`` everywhere.
    """
    opts = problem.options
    road = road or RoadOnMesh(problem.road, opts)
    s0, s1 = problem.start.s_m, problem.s_end_m
    count = max(50, int(math.ceil((s1 - s0) / min(opts.road_sample_ds_m, 0.5))) + 1)
    s = np.linspace(s0, s1, count)
    if opts.mesh == "uniform":
        ds = np.full(count, opts.mesh_ds_max_m)
    else:
        v = speed_profile(s, road.kappa(s), problem.start.v_mps, problem.vehicle, problem.surface,
                          opts.guess_lat_acc_g)
        ds = np.clip(v * opts.mesh_dt_s, opts.mesh_ds_min_m, opts.mesh_ds_max_m)
    rho = 1.0 / ds
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * np.diff(s))])
    return MeshDensity(s_m=s, ds_m=ds, cumulative=cum)


def mesh_size(problem: OcpProblem) -> int:
    """Mesh size the mesh rule of ``problem.options`` asks for (at least 10)."""
    return max(10, int(math.ceil(mesh_density(problem).intervals - 1e-9)))


def mesh_nodes(problem: OcpProblem, road: RoadOnMesh | None = None) -> np.ndarray:
    """Mesh nodes in s (N+1,), m: ``N = problem.n_intervals`` intervals
    distributed by :func:`mesh_density`, with nodes moved onto curvature
    breaks when ``options.snap_to_breaks`` (each moved node keeps both its
    intervals at least half their unmoved length)."""
    road = road or RoadOnMesh(problem.road, problem.options)
    N = problem.n_intervals
    s0, s1 = problem.start.s_m, problem.s_end_m
    nodes = mesh_density(problem, road).nodes(N)
    if not problem.options.snap_to_breaks:
        return nodes
    h_min = float(np.min(np.diff(nodes)))
    moved = np.zeros(N + 1, dtype=bool)
    breaks = curvature_breaks(road, s0, s1, min(problem.options.road_sample_ds_m, h_min / 2),
                              problem.options.break_tol_1pm)
    for s_b, _ in sorted(breaks, key=lambda b: -b[1]):
        j = int(np.argmin(np.abs(nodes - s_b)))
        if j == 0 or j == N or moved[j]:
            continue
        if s_b - nodes[j - 1] >= 0.5 * (nodes[j] - nodes[j - 1]) and \
                nodes[j + 1] - s_b >= 0.5 * (nodes[j + 1] - nodes[j]):
            nodes[j] = s_b
            moved[j] = True
    log.debug("mesh: %d intervals, %d nodes moved onto curvature breaks", N, int(moved.sum()))
    return nodes
