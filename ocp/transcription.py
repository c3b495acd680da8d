"""Direct collocation of the minimum-time problem in the spatial domain.

Independent variable: the arc length ``s`` of the road. States (see
:class:`ocp.problem.SpatialState`) ``n, xi, v, beta, r``; inputs
``delta, lam`` held constant over each mesh interval. The axle loads
``Fzf, Fzr`` at every collocation point are either algebraic variables tied
to the forces by the implicit load transfer (:func:`esm.model.load_residual`,
option ``loads: algebraic``) or the closed-form exact solution of that same
transfer (:func:`esm.model.exact_loads`, ``loads: closed_form``); both are
exact. With ``dt/ds = (1 - n kappa) / (v cos(xi + beta))``:

    dn/ds    = v sin(xi + beta) dt/ds
    dxi/ds   = r dt/ds - kappa(s)
    d(v, beta, r)/ds = (v', beta', r') dt/ds

and the time to the end is ``T = ∫ dt/ds ds`` (Radau/Legendre quadrature of
the collocation polynomial).

Road rule: all four footprint corners ``(a, b) = (±length/2, ±width/2)`` in
the body frame must have ``-w_right(s) <= d_corner <= w_left(s)``, with the
widths taken at the CoG's ``s``. The corner offsets ``d_corner`` are those of
the planner's footprint rule, computed in closed form in the *osculating
circle* of the road at the CoG's ``s``
(:func:`planner.road.footprint.corner_offsets`: exact on straights and
circular arcs, approximate only where the curvature changes within the car's
half-length).

Obstacles (only on a road with ``road.obstacles``; :func:`_obstacle_blocks`,
with the constraint builder of :mod:`planner.road.obstacle_constraints`,
shared with the planner's refinement): every interval whose road patch
comes within reach of an obstacle's convex piece gets a block of rows for
that pair. The interval's state polynomial is evaluated at ``M + 1``
equally spaced points (``M`` such that their station step is at most
``options.obstacle_step_m``; the pose there is exact, at a fixed station),
and at each of them every disc of the footprint's disc cover keeps
``rho + delta + margin`` from the piece, ``delta`` the between-point
inflation of the disc's chords to its neighbours, so the car clears the
piece between the points too. The same points carry the side: where the
piece has a cross-section at a point's station, ``n >= d_hi`` (passed on
the left) or ``n <= d_lo`` (on the right); the side of each obstacle is
given to :func:`transcribe` (chosen from the first guess by
:func:`ocp.guess.guess_sides`). These blocks are mapped and scattered like
the intervals', their rows after all of the intervals'.

Curvature and widths enter at the collocation points only, whose ``s`` are
fixed by the mesh, so they are numbers evaluated from the road (exactly,
or from CasADi linear interpolants of ``road.sample``; option ``road_eval``).

Mesh: the nodes come from :func:`ocp.mesh.mesh_nodes` (intervals of equal
guessed travel time by default, nodes on curvature breaks). The first
guess of the decision vector is an :class:`ocp.guess.Guess`, a function of
``s`` turned into the scaled vector by :meth:`Transcription.initial_point`.

Assembly: every interval contributes the same small set of constraints and
one term of the time, as a function of its own variables only (its start
and end node states, collocation states, inputs and loads). That function,
its Jacobian, its gradient and the Hessian of its Lagrangian are built once,
in CasADi SX, for one interval; the NLP evaluates them mapped over all
intervals and scatters the values into the global sparse Jacobian and
Hessian with constant index maps. No symbolic derivative of the whole NLP
is ever formed (the cost of ``expand`` on an MX graph), and the runtime
evaluation is SX code (no MX virtual-machine overhead per point). The
input-rate penalty couples neighbouring intervals; it is quadratic, so its
Hessian is a constant matrix.

Scaling: every decision variable is divided by a typical magnitude (lateral
offsets by the half-width, speeds by 10 m/s, loads by half the weight, ...),
every equality by the magnitude of its terms.
"""
from __future__ import annotations

import dataclasses
import functools
import logging
import math

import casadi as ca
import numpy as np

from esm.common.compiled import compiled_function
from esm.common.sparse_assembly import ccs_union as _ccs, scatter_matrix as _scatter
from esm.model import dynamics, load_residual
from ocp.errors import OcpError
from ocp.guess import Guess, obstacle_sides, problem_obstacles
from ocp.mesh import mesh_nodes
from ocp.problem import NU, NX, NZ, LoadIndex, OcpProblem, RoadOnMesh, SpatialInput, SpatialState
from planner.road.footprint import corner_offsets
from planner.road.obstacle_constraints import (DiscCover, SideChoice, clearance_rows, cross_sections,
                                               piece_parameters, piece_size, piece_vertex_count, road_frames)

log = logging.getLogger(__name__)

#: Share of an interval by which the right-end collocation point is moved
#: inside the interval when the road is evaluated there (left limit at a break).
_INSIDE = 1e-7
#: Footprint corners per collocation point.
NCORNER = 4
#: Slack [m] beyond the disc cover's reach and the margin within which an
#: interval's road patch counts as near an obstacle's piece (bounding circle).
_NEAR_SLACK_M = 1.0
#: Station step [m] of the near test along an interval.
_NEAR_STEP_M = 0.5


@dataclasses.dataclass(frozen=True)
class Collocation:
    """Coefficients of one collocation interval on ``tau in [0, 1]``.

    Attributes:
        tau: collocation points (d,), without the start point 0.
        C: ``C[r, j]`` derivative at point ``j`` (1..d) of the Lagrange basis
            polynomial ``r`` (0..d, 0 being the interval start), shape (d+1, d).
        D: value at ``tau = 1`` of each basis polynomial, shape (d+1,).
        B: quadrature weights of the collocation points, shape (d,).
    """

    tau: np.ndarray
    C: np.ndarray
    D: np.ndarray
    B: np.ndarray


def collocation(scheme: str, degree: int) -> Collocation:
    """Lagrange collocation coefficients for ``scheme`` ('radau'/'legendre')."""
    tau = np.array(ca.collocation_points(degree, scheme))
    pts = np.concatenate([[0.0], tau])
    d = degree
    C = np.zeros((d + 1, d))
    D = np.zeros(d + 1)
    B = np.zeros(d)
    for r in range(d + 1):
        p = np.poly1d([1.0])
        for m in range(d + 1):
            if m != r:
                p *= np.poly1d([1.0, -pts[m]]) / (pts[r] - pts[m])
        D[r] = p(1.0)
        dp = np.polyder(p)
        for j in range(d):
            C[r, j] = dp(pts[j + 1])
        if r > 0:
            B[r - 1] = np.polyint(p)(1.0)
    return Collocation(tau, C, D, B)


def _point_expressions(veh, surf, x, u, z, kappa) -> dict:
    """Expressions of one collocation point (SX): ``dx_ds`` (list, NX),
    ``dt_ds`` (s/m), ``load_res`` (list, NZ, N; only with algebraic loads
    ``z``), ``corners`` (list, 4, m), ``course`` (rad), ``loads`` (list, NZ, N)."""
    S, U, Z = SpatialState, SpatialInput, LoadIndex
    n, xi, v, beta, r = x[S.N], x[S.XI], x[S.V], x[S.BETA], x[S.R]
    delta, lam = u[U.DELTA], u[U.LAM]
    loads = (z[Z.FZF], z[Z.FZR]) if z is not None else None
    dyn = dynamics(veh, surf, v, beta, r, delta, lam, loads=loads)
    course = xi + beta
    dt_ds = (1.0 - n * kappa) / (v * ca.cos(course))
    dx = [None] * NX
    dx[S.N] = v * ca.sin(course) * dt_ds
    dx[S.XI] = r * dt_ds - kappa
    dx[S.V] = dyn.v_dot * dt_ds
    dx[S.BETA] = dyn.beta_dot * dt_ds
    dx[S.R] = dyn.r_dot * dt_ds
    out = {"dx_ds": dx, "dt_ds": dt_ds, "course": course,
           "corners": list(corner_offsets(n, xi, kappa, veh.length_m, veh.width_m, ops=ca))}
    fz = [None] * NZ
    fz[Z.FZF], fz[Z.FZR] = dyn.Fzf, dyn.Fzr
    out["loads"] = fz
    if z is not None:
        res = [None] * NZ
        res[Z.FZF], res[Z.FZR] = load_residual(veh, surf, v, beta, r, delta, lam, *loads)
        out["load_res"] = res
    return out


def point_function(problem: OcpProblem) -> ca.Function:
    """CasADi function of one collocation point with the loads as unknowns:
    ``(x[NX], u[NU], z[NZ], kappa) -> (dx_ds[NX], dt_ds, load_res[NZ], corners[4], course)``.

    ``load_res`` are the residuals of the load transfer in N; ``course`` is
    ``xi + beta`` in rad; ``dt_ds`` in s/m.
    """
    x, u, z, kappa = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("z", NZ), ca.SX.sym("kappa")
    e = _point_expressions(problem.vehicle, problem.surface, x, u, z, kappa)
    return ca.Function("spatial_point", [x, u, z, kappa],
                       [ca.vertcat(*e["dx_ds"]), e["dt_ds"], ca.vertcat(*e["load_res"]),
                        ca.vertcat(*e["corners"]), e["course"]],
                       ["x", "u", "z", "kappa"], ["dx_ds", "dt_ds", "load_res", "corners", "course"])


def split_blocks(v: np.ndarray, n_intervals: int, degree: int, algebraic: bool) -> dict[str, np.ndarray]:
    """The blocks of a vector laid out as the decision vector of a mesh of
    ``n_intervals`` intervals and collocation ``degree`` (values as stored,
    not unscaled): ``x (N+1, NX)``, ``xc (N, d, NX)``, ``u (N, NU)`` and,
    with algebraic loads, ``z (N, d, NZ)``. Also splits the bound
    multipliers of such a vector.

    Raises:
        ValueError: ``v`` is not of that layout's size.
    """
    v = np.asarray(v, dtype=float).ravel()
    N, d = int(n_intervals), int(degree)
    shapes = [("x", (N + 1, NX)), ("xc", (N, d, NX)), ("u", (N, NU))] + ([("z", (N, d, NZ))] if algebraic else [])
    sizes = [int(np.prod(shape)) for _, shape in shapes]
    if v.size != sum(sizes):
        raise ValueError(f"a vector of {v.size} entries is not the layout of N = {N}, d = {d} ({sum(sizes)})")
    ends = np.cumsum(sizes)
    return {name: v[end - size:end].reshape(shape) for (name, shape), size, end in zip(shapes, sizes, ends)}


@dataclasses.dataclass
class Transcription:
    """The NLP of one problem: CasADi solver inputs and the variable layout.

    Decision vector ``w`` (scaled) = node states (NX, N+1) | collocation
    states (NX, N*d) | inputs (NU, N) [| loads (NZ, N*d) with algebraic
    loads], each block stored column by column. Use :meth:`pack` /
    :meth:`unpack` rather than indices. Constraints are stored interval by
    interval (``ng_interval`` each), then the rows of the obstacle blocks
    (:attr:`obstacles`), if any.
    """

    problem: OcpProblem
    road: RoadOnMesh
    coll: Collocation
    s_nodes: np.ndarray          # m, (N+1,)
    s_coll: np.ndarray           # m, (N, d)
    kappa_coll: np.ndarray       # 1/m, (N, d)
    w_left_coll: np.ndarray      # m, (N, d)
    w_right_coll: np.ndarray     # m, (N, d)
    x_scale: np.ndarray          # (NX,)
    u_scale: np.ndarray          # (NU,)
    z_scale: np.ndarray          # (NZ,)
    algebraic_loads: bool
    nlp: dict
    derivatives: dict            # nlpsol options 'grad_f', 'jac_g', 'hess_lag' (Functions)
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    outputs: ca.Function          # w -> (T_s, dt_k_s, J_rate_s, dt_ds_spm, loads_N)
    obstacles: "ObstacleRows | None" = None     # the obstacle blocks (None without obstacles near)

    @property
    def obstacle_rows(self) -> int:
        """Constraint rows of the obstacle blocks (after the intervals')."""
        return 0 if self.obstacles is None else self.obstacles.rows

    @property
    def N(self) -> int:
        return len(self.s_nodes) - 1

    @property
    def d(self) -> int:
        return len(self.coll.tau)

    @property
    def n_variables(self) -> int:
        return int(self.lbx.size)

    @property
    def n_constraints(self) -> int:
        return int(self.lbg.size)

    def pack(self, x: np.ndarray, xc: np.ndarray, u: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
        """Scaled decision vector from physical blocks
        ``x (N+1, NX)``, ``xc (N, d, NX)``, ``u (N, NU)``, ``z (N, d, NZ)``
        (``z`` ignored unless the loads are algebraic variables)."""
        N, d = self.N, self.d
        parts = [(np.asarray(x).reshape(N + 1, NX) / self.x_scale),
                 (np.asarray(xc).reshape(N * d, NX) / self.x_scale),
                 (np.asarray(u).reshape(N, NU) / self.u_scale)]
        if self.algebraic_loads:
            parts.append(np.asarray(z).reshape(N * d, NZ) / self.z_scale)
        return np.concatenate([p.ravel() for p in parts])

    def unpack(self, w: np.ndarray) -> dict[str, np.ndarray]:
        """Physical blocks ``x (N+1, NX)``, ``xc (N, d, NX)``, ``u (N, NU)``
        and, with algebraic loads, ``z (N, d, NZ)``."""
        scales = {"x": self.x_scale, "xc": self.x_scale, "u": self.u_scale, "z": self.z_scale}
        return {name: block * scales[name]
                for name, block in split_blocks(w, self.N, self.d, self.algebraic_loads).items()}

    def initial_point(self, guess: Guess) -> np.ndarray:
        """Scaled decision vector of ``guess``: its states at the nodes and
        collocation points, its inputs at the interval midpoints, the start
        node set to the problem's start state, the axle loads from the exact
        load transfer of the model at those states and inputs (so the
        algebraic equations hold), all clipped into the variable bounds."""
        S, U, Z = SpatialState, SpatialInput, LoadIndex
        x = guess.states_at(self.s_nodes)
        x[0] = self.problem.start.vector()
        xc = guess.states_at(self.s_coll.ravel()).reshape(self.N, self.d, NX)
        u = guess.inputs_at(0.5 * (self.s_nodes[:-1] + self.s_nodes[1:]))
        uc = np.repeat(u[:, None, :], self.d, axis=1)
        p = self.problem
        dyn = dynamics(p.vehicle, p.surface, xc[..., S.V], xc[..., S.BETA], xc[..., S.R],
                       uc[..., U.DELTA], uc[..., U.LAM])
        z = np.empty(xc.shape[:-1] + (NZ,))
        z[..., Z.FZF], z[..., Z.FZR] = dyn.Fzf, dyn.Fzr
        return np.clip(self.pack(x, xc, u, z), self.lbx, self.ubx)

    def loads(self, w: np.ndarray) -> np.ndarray:
        """Axle loads at the collocation points (N, d, NZ), N."""
        fz = np.asarray(self.outputs(w)[4], dtype=float)          # (NZ, N*d)
        return fz.T.reshape(self.N, self.d, NZ)


def _variable_index(N: int, d: int, algebraic: bool) -> tuple[np.ndarray, int]:
    """Global positions (nv, N) of each interval's local variables
    ``[x_k, xc_k1..xc_kd, u_k, (z_k1..z_kd), x_k+1]`` and the total size."""
    off_xc = NX * (N + 1)
    off_u = off_xc + NX * N * d
    off_z = off_u + NU * N
    nw = off_z + (NZ * N * d if algebraic else 0)
    k = np.arange(N)
    rows = [k[None, :] * NX + np.arange(NX)[:, None]]
    for j in range(d):
        rows.append(off_xc + (k[None, :] * d + j) * NX + np.arange(NX)[:, None])
    rows.append(off_u + k[None, :] * NU + np.arange(NU)[:, None])
    if algebraic:
        for j in range(d):
            rows.append(off_z + (k[None, :] * d + j) * NZ + np.arange(NZ)[:, None])
    rows.append((k[None, :] + 1) * NX + np.arange(NX)[:, None])
    return np.vstack(rows), nw


def _interval_functions(veh, surf, coll: Collocation, x_scale: np.ndarray, u_scale: np.ndarray,
                        z_scale: np.ndarray, algebraic: bool) -> dict[str, ca.Function]:
    """SX functions of one interval of local (scaled) variables ``v`` and
    parameters ``p = [kappa_1..kappa_d, h_m, n_scale_m]`` (``n_scale_m`` the
    lateral offset's scale; ``x_scale``'s own entry for it is not used): constraints and time
    (``interval``), their derivatives (``jac``, ``grad``, ``hess``: the upper
    triangle of the Hessian of ``sigma dt + lam' g``), and the outputs of the
    solution (``aux``: ``dt_ds`` and loads at the points)."""
    d = len(coll.tau)
    nv = 2 * NX + d * NX + NU + (d * NZ if algebraic else 0)
    v = ca.SX.sym("v", nv)
    p = ca.SX.sym("p", d + 2)
    h = p[d]
    # the lateral offset's scale (the road's half-width) is the parameter
    # p[d + 1], so the functions, and their compiled code, are the same on
    # every road for one car, surface and scheme
    x_scales = [ca.SX(float(x_scale[k])) for k in range(NX)]
    x_scales[SpatialState.N] = p[d + 1]
    xs = ca.vertcat(*x_scales)
    us, zs = ca.DM(u_scale), ca.DM(z_scale)
    i = 0

    def take(size: int, scale: ca.DM) -> ca.SX:
        nonlocal i
        block = v[i:i + size] * scale
        i += size
        return block

    xa = take(NX, xs)
    xc = [take(NX, xs) for _ in range(d)]
    u = take(NU, us)
    z = [take(NZ, zs) for _ in range(d)] if algebraic else [None] * d
    xb = take(NX, xs)
    mg = veh.mass_kg * veh.gravity_mps2
    pts = [_point_expressions(veh, surf, xc[j], u, z[j], p[j]) for j in range(d)]
    g_coll, g_res, g_corner, g_course = [], [], [], []
    for j in range(d):
        slope = coll.C[0, j] * xa
        for r in range(1, d + 1):
            slope = slope + coll.C[r, j] * xc[r - 1]
        g_coll.append((slope - h * ca.vertcat(*pts[j]["dx_ds"])) / xs)
        if algebraic:
            g_res.append(ca.vertcat(*pts[j]["load_res"]) / mg)
        g_corner.append(ca.vertcat(*pts[j]["corners"]))
        g_course.append(pts[j]["course"])
    x_end = coll.D[0] * xa
    for r in range(1, d + 1):
        x_end = x_end + coll.D[r] * xc[r - 1]
    g = ca.vertcat(*g_coll, (xb - x_end) / xs, *g_res, *g_corner, *g_course)
    dt_ds = ca.vertcat(*[pt["dt_ds"] for pt in pts])
    dt = h * ca.dot(ca.DM(coll.B), dt_ds)
    sigma = ca.SX.sym("sigma")
    lam = ca.SX.sym("lam", g.numel())
    hess = ca.triu(ca.hessian(sigma * dt + ca.dot(lam, g), v)[0])
    jac = ca.jacobian(g, v)
    loads = ca.vertcat(*[ca.vertcat(*pt["loads"]) for pt in pts])
    return {
        "interval": ca.Function("ocp_interval", [v, p], [g, dt]),
        "jac": ca.Function("ocp_interval_jac", [v, p], [ca.vertcat(*jac.nonzeros())]),
        "jac_sp": jac.sparsity(),
        "grad": ca.Function("ocp_interval_grad", [v, p], [ca.gradient(dt, v)]),
        "hess": ca.Function("ocp_interval_hess", [v, p, sigma, lam], [ca.vertcat(*hess.nonzeros())]),
        "hess_sp": hess.sparsity(),
        "aux": ca.Function("ocp_interval_aux", [v, p], [dt_ds, loads]),
    }


@functools.lru_cache(maxsize=8)
def _interval_set(veh, surf, scheme: str, degree: int, x_scale: tuple, u_scale: tuple, z_scale: tuple,
                  algebraic: bool, compiled: bool) -> tuple[dict, dict]:
    """The interval functions of one car, surface, scheme and scaling
    (:func:`_interval_functions`) and the ones Ipopt's callbacks evaluate:
    the same, or with ``compiled`` their compiled C (:func:`_compiled`).
    Kept for the process: they depend on nothing else (not the road, whose
    curvature, interval lengths and lateral scale are parameters), so
    repeated solves skip building and generating them."""
    fn = _interval_functions(veh, surf, collocation(scheme, degree), np.asarray(x_scale), np.asarray(u_scale),
                             np.asarray(z_scale), algebraic)
    return fn, (_compiled(fn) if compiled else fn)


def _compiled(fn: dict) -> dict:
    """The interval functions of ``fn`` that Ipopt's callbacks evaluate, compiled to C
    (:func:`esm.common.compiled.compiled_function`, cached on disk; the same
    arithmetic as the virtual machine, so the same values bit for bit), the
    sparsity patterns as they are."""
    return {**fn, **{key: compiled_function(fn[key]).function for key in ("interval", "jac", "grad", "hess")}}


def _rate_penalty(problem: OcpProblem, h: np.ndarray, u_scale: np.ndarray,
                  u_index: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The constant Hessian of the input-rate penalty ``J_rate = 1/2 w' H w``
    (``w`` scaled, ``u_index`` the positions (NU, N) of the inputs in it), as
    triplets ``(rows, cols, values)`` of the full symmetric (nw, nw) matrix
    (duplicates add); ``None`` without a penalty."""
    veh, wts = problem.vehicle, problem.weights
    N = len(h)
    if not wts.rate_penalty or N < 2:
        return None
    h_mid = 0.5 * (h[1:] + h[:-1])
    ranges = {SpatialInput.DELTA: 2.0 * veh.delta_max_rad, SpatialInput.LAM: veh.lam_max - veh.lam_min}
    weights = {SpatialInput.DELTA: wts.rate_delta_s, SpatialInput.LAM: wts.rate_lam_s}
    rows, cols, vals = [], [], []
    for inp in SpatialInput:
        if weights[inp] <= 0:
            continue
        # J = sum_k c_k (w_b - w_a)^2 with w the scaled input
        c = weights[inp] * (u_scale[inp] / ranges[inp]) ** 2 / h_mid
        a, b = u_index[inp, :-1], u_index[inp, 1:]
        for r_, c_, v_ in ((a, a, 2 * c), (b, b, 2 * c), (a, b, -2 * c), (b, a, -2 * c)):
            rows.append(r_); cols.append(c_); vals.append(v_)
    if not rows:
        return None
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)


@dataclasses.dataclass(frozen=True)
class ObstacleRows:
    """The obstacle constraints of a transcription.

    Attributes:
        sides: the side of each obstacle in the problem's window
            (:class:`planner.road.obstacle_constraints.SideChoice`).
        cover: the footprint's disc cover.
        margin_m: clearance kept beyond the inflation [m].
        points: evaluation points per interval (``M + 1``, the ends included).
        pairs: (interval, obstacle index) of every block, in row order.
        rows: constraint rows of all the blocks.
    """

    sides: tuple[SideChoice, ...]
    cover: DiscCover
    margin_m: float
    points: int
    pairs: tuple[tuple[int, int], ...]
    rows: int

    def side_of(self, index: int) -> str | None:
        """The side of obstacle ``index`` (None if it has no side: out of the window)."""
        return next((c.side for c in self.sides if c.index == index), None)


def _lagrange_at(coll: Collocation, tau: np.ndarray) -> np.ndarray:
    """(len(tau), d+1) values at ``tau`` of the Lagrange basis on the
    interval's points ``[0, tau_1 .. tau_d]`` (the state polynomial)."""
    pts = np.concatenate([[0.0], coll.tau])
    out = np.ones((len(tau), len(pts)))
    for r in range(len(pts)):
        for m in range(len(pts)):
            if m != r:
                out[:, r] *= (tau - pts[m]) / (pts[r] - pts[m])
    return out


def _near_pairs(problem: OcpProblem, road: RoadOnMesh, s_nodes: np.ndarray, pieces, reach_m: float) -> list:
    """(interval, piece number) pairs whose road patch (the CoG's stations of
    the interval, the road's full width) comes within ``reach_m`` of the
    piece's bounding circle (sampled every :data:`_NEAR_STEP_M`, plus that step)."""
    N = len(s_nodes) - 1
    counts = np.maximum(1, np.ceil(np.diff(s_nodes) / _NEAR_STEP_M).astype(int))
    s = np.concatenate([s_nodes[k] + (s_nodes[k + 1] - s_nodes[k]) * np.arange(c + 1) / c
                        for k, c in enumerate(counts)])
    owner = np.concatenate([np.full(c + 1, k) for k, c in enumerate(counts)])
    cx, cy, nx, ny = road_frames(road, s)
    wl, wr = road.w_left(s), road.w_right(s)
    out = []
    for j, (_, piece) in enumerate(pieces):
        qx, qy = piece.centre[0] - cx, piece.centre[1] - cy
        t = np.clip(qx * nx + qy * ny, -wr, wl)
        gap = np.hypot(qx - t * nx, qy - t * ny) - piece.bound_m
        near = np.zeros(N, dtype=bool)
        near[owner[gap <= reach_m + _NEAR_STEP_M]] = True
        out += [(int(k), j) for k in np.flatnonzero(near)]
    return sorted(out)


def _obstacle_function(problem: OcpProblem, coll: Collocation, x_scale: np.ndarray, cover: DiscCover,
                       lagrange: np.ndarray, n_vertices: int) -> dict:
    """SX functions of one (interval, piece) block: local variables ``v`` =
    the interval's scaled states ``[x_k, xc_k1 .. xc_kd]``, parameters ``p`` =
    the road frame ``(cx, cy, nx, ny)`` at each of the ``M + 1`` points, then
    the piece (:func:`planner.road.obstacle_constraints.piece_parameters`).
    Rows: the lateral offset ``n`` [m] at each point (the side bounds), then
    :func:`planner.road.obstacle_constraints.clearance_rows` of the poses."""
    d = len(coll.tau)
    n_pts = lagrange.shape[0]
    v = ca.SX.sym("v", NX * (d + 1))
    p = ca.SX.sym("p", 4 * n_pts + piece_size(n_vertices))
    xs = ca.DM(x_scale)
    X = [v[r * NX:(r + 1) * NX] * xs for r in range(d + 1)]
    S = SpatialState
    offsets, poses = [], []
    for m in range(n_pts):
        n = sum(float(lagrange[m, r]) * X[r][S.N] for r in range(d + 1))
        xi = sum(float(lagrange[m, r]) * X[r][S.XI] for r in range(d + 1))
        cx, cy, nx, ny = p[4 * m], p[4 * m + 1], p[4 * m + 2], p[4 * m + 3]
        cxi, sxi = ca.cos(xi), ca.sin(xi)
        # the road's tangent is (ny, -nx); the heading is the road's turned by xi
        poses.append((cx + n * nx, cy + n * ny, ny * cxi + nx * sxi, -nx * cxi + ny * sxi))
        offsets.append(n)
    g = ca.vertcat(*offsets, *clearance_rows(poses, cover, p[4 * n_pts:], n_vertices))
    lam = ca.SX.sym("lam", g.numel())
    jac = ca.jacobian(g, v)
    hess = ca.triu(ca.hessian(ca.dot(lam, g), v)[0])
    return {"g": ca.Function("ocp_obstacle", [v, p], [g]),
            "jac": ca.Function("ocp_obstacle_jac", [v, p], [ca.vertcat(*jac.nonzeros())]),
            "jac_sp": jac.sparsity(),
            "hess": ca.Function("ocp_obstacle_hess", [v, p, lam], [ca.vertcat(*hess.nonzeros())]),
            "hess_sp": hess.sparsity(), "ng": g.numel()}


def _obstacle_blocks(problem: OcpProblem, road: RoadOnMesh, coll: Collocation, s_nodes: np.ndarray,
                     x_scale: np.ndarray, var_index: np.ndarray,
                     sides: tuple[SideChoice, ...] | None) -> tuple[list[dict], ObstacleRows | None]:
    """The obstacle blocks (module doc), grouped by the pieces' vertex
    count: each a dict of its functions (:func:`_obstacle_function`), the
    global positions ``idx`` (nv, P) of its pairs' variables, their
    parameters ``par`` (np, P) and row bounds ``lo``, ``hi`` (P, ng).
    ``sides``: the side of each obstacle (default: from the centreline,
    :func:`ocp.guess.obstacle_sides`). ``([], None)`` without obstacles near
    the problem's mesh."""
    obstacles = problem_obstacles(problem)
    if not obstacles:
        return [], None
    opts, veh = problem.options, problem.vehicle
    cover = DiscCover.of(veh.length_m, veh.width_m, opts.obstacle_discs)
    pieces = [(k, piece) for k, o in enumerate(obstacles) for piece in o.pieces()]
    pairs = _near_pairs(problem, road, s_nodes, pieces, cover.reach_m + opts.obstacle_margin_m + _NEAR_SLACK_M)
    if not pairs:
        return [], None
    if sides is None:
        sides = obstacle_sides(problem, np.array([problem.start.s_m, problem.s_end_m]), np.zeros(2))
    side = {c.index: c.side for c in sides}
    h = np.diff(s_nodes)
    M = max(1, int(math.ceil(float(np.max(h[[k for k, _ in pairs]])) / opts.obstacle_step_m - 1e-9)))
    tau = np.arange(M + 1) / M
    lagrange = _lagrange_at(coll, tau)
    d = len(coll.tau)
    blocks, order = [], []
    for V in sorted({piece_vertex_count(piece) for _, piece in pieces}):
        group = [(k, j) for k, j in pairs if piece_vertex_count(pieces[j][1]) == V]
        if not group:
            continue
        fn = _obstacle_function(problem, coll, x_scale, cover, lagrange, V)
        ks = np.array([k for k, _ in group])
        s_pts = s_nodes[ks][:, None] + h[ks][:, None] * tau[None, :]          # (P, M+1)
        cx, cy, nx, ny = road_frames(road, s_pts)
        frames = np.stack([cx, cy, nx, ny], axis=-1).reshape(len(group), -1)   # (P, 4 (M+1))
        par = np.hstack([frames, np.array([piece_parameters(pieces[j][1], V) for _, j in group])])
        lo = np.full((len(group), fn["ng"]), opts.obstacle_margin_m)
        hi = np.full((len(group), fn["ng"]), np.inf)
        lo[:, :M + 1] = -np.inf
        wl, wr = road.w_left(s_pts), road.w_right(s_pts)
        for row, (k, j) in enumerate(group):
            which = side.get(pieces[j][0])
            if which is None:
                continue
            c_lo, c_hi = cross_sections(pieces[j][1], cx[row], cy[row], nx[row], ny[row], -wr[row] - 2.0,
                                        wl[row] + 2.0)
            has = np.isfinite(c_lo)
            if which == "left":
                lo[row, :M + 1][has] = c_hi[has]
            else:
                hi[row, :M + 1][has] = c_lo[has]
        blocks.append({"fn": fn, "idx": var_index[:NX * (d + 1), ks], "par": ca.DM(par.T), "lo": lo, "hi": hi})
        order += [(int(k), int(pieces[j][0])) for k, j in group]
    rows = sum(b["lo"].size for b in blocks)
    info = ObstacleRows(sides=tuple(sides), cover=cover, margin_m=float(opts.obstacle_margin_m), points=M + 1,
                        pairs=tuple(order), rows=int(rows))
    log.info("obstacles: %d (interval, piece) blocks of %d points, %d rows; sides %s", len(order), M + 1, rows,
             ", ".join(f"{c.index + 1} {c.side} ({c.source})" for c in sides) or "none")
    return blocks, info


def transcribe(problem: OcpProblem, sides: tuple[SideChoice, ...] | None = None) -> Transcription:
    """Build the collocation NLP of ``problem`` (module doc: assembly).

    Args:
        sides: the side to pass each obstacle of the road on
            (:func:`ocp.guess.guess_sides`); default: the centreline's
            (:func:`ocp.guess.obstacle_sides`). Unused without obstacles.

    Raises:
        OcpError: a road narrower than the car; an obstacle that leaves no room.
    """
    veh = problem.vehicle
    opts = problem.options
    algebraic = opts.loads == "algebraic"
    road = RoadOnMesh(problem.road, opts)
    coll = collocation(opts.scheme, opts.degree)
    N, d = problem.n_intervals, opts.degree
    s_nodes = mesh_nodes(problem, road)
    h = np.diff(s_nodes)
    s_coll = s_nodes[:-1, None] + h[:, None] * coll.tau[None, :]
    s_eval = s_nodes[:-1, None] + h[:, None] * np.minimum(coll.tau, 1.0 - _INSIDE)[None, :]
    kappa_c = road.kappa(s_eval)
    wl_c, wr_c = road.w_left(s_eval), road.w_right(s_eval)
    if np.any(wl_c + wr_c <= veh.width_m):
        raise OcpError(f"road '{problem.road.name}' is narrower than the car "
                       f"({veh.width_m} m) somewhere in [{problem.start.s_m}, {problem.s_end_m}] m")

    w_half = float(max(np.max(wl_c), np.max(wr_c)))
    S, U = SpatialState, SpatialInput
    mg = veh.mass_kg * veh.gravity_mps2
    x_scale = np.ones(NX)
    x_scale[S.N], x_scale[S.XI], x_scale[S.V], x_scale[S.BETA], x_scale[S.R] = w_half, 1.0, 10.0, 1.0, 1.0
    u_scale = np.ones(NU)
    u_scale[U.DELTA], u_scale[U.LAM] = veh.delta_max_rad, 1.0
    z_scale = np.full(NZ, 0.5 * mg)

    # the NLP's own graph (which CasADi may differentiate) keeps the SX
    # functions fn; the derivative functions Ipopt calls run fc, compiled ones
    x_key = tuple(1.0 if k == S.N else float(x_scale[k]) for k in range(NX))   # (the lateral scale is p[d + 1])
    fn, fc = _interval_set(veh, problem.surface, opts.scheme, opts.degree, x_key, tuple(u_scale),
                           tuple(z_scale), algebraic, opts.compiled)
    idx, nw = _variable_index(N, d, algebraic)          # (nv, N)
    nv = idx.shape[0]
    ng = fn["interval"].size1_out(0)
    P = ca.DM(np.vstack([kappa_c.T, h[None, :], np.full((1, N), x_scale[S.N])]))    # (d+2, N)

    w = ca.MX.sym("w", nw)
    p_sym = ca.MX.sym("p", 0)
    V = ca.reshape(w[idx.T.ravel().tolist()], nv, N)
    G, DT = fn["interval"].map(N)(V, P)
    g = ca.vec(G)
    T = ca.sum2(DT)
    blocks, obstacle_info = _obstacle_blocks(problem, road, coll, s_nodes, x_scale, idx, sides)
    for b in blocks:
        b["V"] = ca.reshape(w[b["idx"].T.ravel().tolist()], b["idx"].shape[0], b["idx"].shape[1])
    if blocks:
        g = ca.vertcat(g, *[ca.vec(b["fn"]["g"].map(b["idx"].shape[1])(b["V"], b["par"])) for b in blocks])
    ng_obs = sum(b["lo"].size for b in blocks)

    # input-rate penalty, J_rate = 1/2 w' H_rate w
    u_off = NX * (N + 1) + NX * N * d
    u_index = u_off + np.arange(N)[None, :] * NU + np.arange(NU)[:, None]
    rate = _rate_penalty(problem, h, u_scale, u_index)
    if rate is not None:
        r_sp, r_pos, r_nnz = _ccs(nw, nw, rate[0], rate[1])
        H_rate = ca.DM(r_sp, np.bincount(r_pos, weights=rate[2], minlength=r_nnz))
        J_rate = 0.5 * ca.dot(w, ca.mtimes(H_rate, w))
        grad_rate = ca.mtimes(H_rate, w)
    else:
        H_rate = None
        J_rate = ca.MX(0.0)
        grad_rate = ca.MX(nw, 1)
    J = T + J_rate

    # gradient of the time: interval gradients added into their variables
    GR = fc["grad"].map(N)(V, P)                         # (nv, N)
    grad_sum = _scatter(idx.T.ravel(), nw)
    grad_f = ca.mtimes(grad_sum, ca.vec(GR)) + grad_rate

    # Jacobian: interval blocks placed by row (interval) and column (variable)
    jr, jc = fn["jac_sp"].get_triplet()
    jr, jc = np.asarray(jr), np.asarray(jc)
    k = np.repeat(np.arange(N), len(jr))
    rows_g = k * ng + np.tile(jr, N)
    cols_g = idx[np.tile(jc, N), k]
    JV = ca.vec(fc["jac"].map(N)(V, P))
    row0 = ng * N
    for b in blocks:                                     # obstacle blocks: rows after the intervals'
        br, bc = (np.asarray(a) for a in b["fn"]["jac_sp"].get_triplet())
        nb, ngb = b["idx"].shape[1], b["fn"]["ng"]
        kb = np.repeat(np.arange(nb), len(br))
        rows_g = np.concatenate([rows_g, row0 + kb * ngb + np.tile(br, nb)])
        cols_g = np.concatenate([cols_g, b["idx"][np.tile(bc, nb), kb]])
        JV = ca.vertcat(JV, ca.vec(b["fn"]["jac"].map(nb)(b["V"], b["par"])))
        row0 += nb * ngb
    jac_sp, jac_pos, jac_nnz = _ccs(ng * N + ng_obs, nw, rows_g, cols_g)
    order = np.empty(jac_nnz, dtype=int)
    order[jac_pos] = np.arange(len(jac_pos))            # no duplicates: a permutation
    jac_g = ca.MX(jac_sp, JV[order.tolist()])

    # Hessian of the Lagrangian (upper triangle): interval blocks added
    # into shared node variables, plus the constant rate-penalty Hessian
    hr, hc = fn["hess_sp"].get_triplet()
    hr, hc = np.asarray(hr), np.asarray(hc)
    k = np.repeat(np.arange(N), len(hr))
    gi, gj = idx[np.tile(hr, N), k], idx[np.tile(hc, N), k]
    rows_h, cols_h = np.minimum(gi, gj), np.maximum(gi, gj)
    n_rate = 0
    if H_rate is not None:
        upper = rate[0] <= rate[1]
        rows_h = np.concatenate([rows_h, rate[0][upper]])
        cols_h = np.concatenate([cols_h, rate[1][upper]])
        n_rate = int(np.count_nonzero(upper))
    for b in blocks:                                     # obstacle blocks' triplets last
        br, bc = (np.asarray(a) for a in b["fn"]["hess_sp"].get_triplet())
        nb = b["idx"].shape[1]
        kb = np.repeat(np.arange(nb), len(br))
        bi, bj = b["idx"][np.tile(br, nb), kb], b["idx"][np.tile(bc, nb), kb]
        rows_h = np.concatenate([rows_h, np.minimum(bi, bj)])
        cols_h = np.concatenate([cols_h, np.maximum(bi, bj)])
    hess_sp, hess_pos, hess_nnz = _ccs(nw, nw, rows_h, cols_h)
    n_int = N * len(hr)
    sigma = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", ng * N + ng_obs)
    lam_int = ca.reshape(lam_g[:ng * N], ng, N) if blocks else ca.reshape(lam_g, ng, N)
    HV = ca.vec(fc["hess"].map(N)(V, P, ca.repmat(sigma, 1, N), lam_int))
    h_nz = ca.mtimes(_scatter(hess_pos[:n_int], hess_nnz), HV)
    if H_rate is not None:
        const = np.bincount(hess_pos[n_int:n_int + n_rate], weights=rate[2][upper], minlength=hess_nnz)
        h_nz = h_nz + sigma * ca.DM(const)
    pos, row0 = n_int + n_rate, ng * N
    for b in blocks:
        nb, ngb, nh = b["idx"].shape[1], b["fn"]["ng"], b["fn"]["hess_sp"].nnz()
        lam_b = ca.reshape(lam_g[row0:row0 + nb * ngb], ngb, nb)
        HB = ca.vec(b["fn"]["hess"].map(nb)(b["V"], b["par"], lam_b))
        h_nz = h_nz + ca.mtimes(_scatter(hess_pos[pos:pos + nb * nh], hess_nnz), HB)
        pos, row0 = pos + nb * nh, row0 + nb * ngb
    hess_l = ca.MX(hess_sp, h_nz)

    if fc is fn:
        g_d, J_d = g, J
    else:                                                # the same values, from the compiled interval function
        Gc, DTc = fc["interval"].map(N)(V, P)
        g_d = ca.vertcat(ca.vec(Gc), g[ng * N:]) if blocks else ca.vec(Gc)
        J_d = ca.sum2(DTc) + J_rate
    derivatives = {
        "grad_f": ca.Function("nlp_grad_f", [w, p_sym], [J_d, grad_f], ["x", "p"], ["f", "grad_f_x"]),
        "jac_g": ca.Function("nlp_jac_g", [w, p_sym], [g_d, jac_g], ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function("nlp_hess_l", [w, p_sym, sigma, lam_g], [hess_l],
                                ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
    }
    DTDS, FZ = fn["aux"].map(N)(V, P)                    # (d, N), (NZ*d, N)
    outputs = ca.Function("outputs", [w], [T, DT, J_rate, DTDS, ca.reshape(FZ, NZ, N * d)], ["w"],
                          ["T_s", "dt_k_s", "J_rate_s", "dt_ds_spm", "loads_N"])

    # constraint bounds, interval by interval (the order of the interval function)
    lo = np.zeros((N, ng))
    hi = np.zeros((N, ng))
    c0 = NX * d + NX + (NZ * d if algebraic else 0)
    for j in range(d):
        sl = slice(c0 + NCORNER * j, c0 + NCORNER * (j + 1))
        lo[:, sl] = -wr_c[:, j:j + 1]
        hi[:, sl] = wl_c[:, j:j + 1]
    c1 = c0 + NCORNER * d
    lo[:, c1:c1 + d] = -opts.max_abs_course_rad
    hi[:, c1:c1 + d] = opts.max_abs_course_rad

    # box bounds (physical), then scaled
    x_lo = np.empty(NX); x_hi = np.empty(NX)
    x_lo[S.N], x_hi[S.N] = -float(np.max(wr_c)), float(np.max(wl_c))
    x_lo[S.XI], x_hi[S.XI] = -math.pi, math.pi
    x_lo[S.V], x_hi[S.V] = veh.v_min_mps, veh.v_max_mps
    x_lo[S.BETA], x_hi[S.BETA] = -0.5 * math.pi, 0.5 * math.pi
    x_lo[S.R], x_hi[S.R] = -10.0, 10.0
    u_lo = np.empty(NU); u_hi = np.empty(NU)
    u_lo[U.DELTA], u_hi[U.DELTA] = -veh.delta_max_rad, veh.delta_max_rad
    u_lo[U.LAM], u_hi[U.LAM] = veh.lam_min, veh.lam_max
    z_lo = np.zeros(NZ); z_hi = np.full(NZ, mg)
    x_nodes_lo = np.tile(x_lo, (N + 1, 1)); x_nodes_hi = np.tile(x_hi, (N + 1, 1))
    x0 = np.asarray(problem.start.vector())
    x_nodes_lo[0] = x0; x_nodes_hi[0] = x0

    lbg, ubg = lo.ravel(), hi.ravel()
    if blocks:
        lbg = np.concatenate([lbg] + [b["lo"].ravel() for b in blocks])
        ubg = np.concatenate([ubg] + [b["hi"].ravel() for b in blocks])
    tr = Transcription(problem=problem, road=road, coll=coll, s_nodes=s_nodes, s_coll=s_coll,
                       kappa_coll=kappa_c, w_left_coll=wl_c, w_right_coll=wr_c,
                       x_scale=x_scale, u_scale=u_scale, z_scale=z_scale, algebraic_loads=algebraic,
                       nlp={"x": w, "f": J, "g": g}, derivatives=derivatives,
                       lbx=np.empty(0), ubx=np.empty(0), lbg=lbg, ubg=ubg, outputs=outputs,
                       obstacles=obstacle_info)
    xc_lo = np.broadcast_to(x_lo, (N, d, NX)); xc_hi = np.broadcast_to(x_hi, (N, d, NX))
    tr.lbx = tr.pack(x_nodes_lo, xc_lo, np.tile(u_lo, (N, 1)), np.broadcast_to(z_lo, (N, d, NZ)))
    tr.ubx = tr.pack(x_nodes_hi, xc_hi, np.tile(u_hi, (N, 1)), np.broadcast_to(z_hi, (N, d, NZ)))
    return tr
