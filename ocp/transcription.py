"""Direct collocation of the minimum-time problem in the spatial domain.

Independent variable: the arc length ``s`` of the road. States (see
:class:`ocp.problem.SpatialState`) ``n, xi, v, beta, r``; inputs
``delta, lam`` held constant over each mesh interval; the axle loads
``Fzf, Fzr`` are algebraic variables at every collocation point, tied to the
forces by the exact implicit load transfer (:func:`esm.model.load_residual`)
and fed to :func:`esm.model.dynamics` (``loads=``). With
``dt/ds = (1 - n kappa) / (v cos(xi + beta))``:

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

Curvature and widths enter at the collocation points only, whose ``s`` are
fixed by the mesh, so they are numbers evaluated from the road (exactly,
or from CasADi linear interpolants of ``road.sample``; option ``road_eval``).
Mesh nodes are moved onto curvature discontinuities (option
``snap_to_breaks``) so that no interval straddles a straight-to-arc joint.

Scaling: every decision variable is divided by a typical magnitude (lateral
offsets by the half-width, speeds by 10 m/s, loads by half the weight, ...),
every equality by the magnitude of its terms.
"""
from __future__ import annotations

import dataclasses
import logging
import math

import casadi as ca
import numpy as np

from esm.model import dynamics, load_residual
from ocp.errors import OcpError
from ocp.problem import LoadIndex, OcpOptions, OcpProblem, SpatialInput, SpatialState
from planner.road import RoadLike
from planner.road.footprint import corner_offsets

log = logging.getLogger(__name__)

NX = len(SpatialState)
NU = len(SpatialInput)
NZ = len(LoadIndex)
#: Share of an interval by which the right-end collocation point is moved
#: inside the interval when the road is evaluated there (left limit at a break).
_INSIDE = 1e-7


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


def point_function(problem: OcpProblem) -> ca.Function:
    """CasADi function of one collocation point:
    ``(x[NX], u[NU], z[NZ], kappa) -> (dx_ds[NX], dt_ds, load_res[NZ], corners[4], course)``.

    ``load_res`` are the residuals of the load transfer in N; ``course`` is
    ``xi + beta`` in rad; ``dt_ds`` in s/m.
    """
    veh, surf = problem.vehicle, problem.surface
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    z = ca.SX.sym("z", NZ)
    kappa = ca.SX.sym("kappa")
    S, U, Z = SpatialState, SpatialInput, LoadIndex
    n, xi, v, beta, r = x[S.N], x[S.XI], x[S.V], x[S.BETA], x[S.R]
    delta, lam = u[U.DELTA], u[U.LAM]
    loads = (z[Z.FZF], z[Z.FZR])
    dyn = dynamics(veh, surf, v, beta, r, delta, lam, loads=loads)
    res_f, res_r = load_residual(veh, surf, v, beta, r, delta, lam, *loads)
    course = xi + beta
    dt_ds = (1.0 - n * kappa) / (v * ca.cos(course))
    dx = [None] * NX
    dx[S.N] = v * ca.sin(course) * dt_ds
    dx[S.XI] = r * dt_ds - kappa
    dx[S.V] = dyn.v_dot * dt_ds
    dx[S.BETA] = dyn.beta_dot * dt_ds
    dx[S.R] = dyn.r_dot * dt_ds
    res = [None] * NZ
    res[Z.FZF], res[Z.FZR] = res_f, res_r
    corners = corner_offsets(n, xi, kappa, veh.length_m, veh.width_m, ops=ca)
    return ca.Function("spatial_point", [x, u, z, kappa],
                       [ca.vertcat(*dx), dt_ds, ca.vertcat(*res), ca.vertcat(*corners), course],
                       ["x", "u", "z", "kappa"], ["dx_ds", "dt_ds", "load_res", "corners", "course"])


class RoadOnMesh:
    """The road evaluated where the transcription needs it (closed roads wrap)."""

    def __init__(self, road: RoadLike, options: OcpOptions) -> None:
        self.road = road
        self.closed = bool(road.closed)
        self.length_m = float(road.length_m)
        self._exact = {"kappa": road.kappa, "w_left": road.w_left, "w_right": road.w_right}
        self._interp = None
        if options.road_eval == "interpolant":
            smp = road.sample(options.road_sample_ds_m)
            grid = [np.asarray(smp.s_m, dtype=float)]
            self._interp = {
                "kappa": ca.interpolant("kappa", "linear", grid, np.asarray(smp.kappa_1pm, dtype=float)),
                "w_left": ca.interpolant("w_left", "linear", grid, np.asarray(smp.w_left_m, dtype=float)),
                "w_right": ca.interpolant("w_right", "linear", grid, np.asarray(smp.w_right_m, dtype=float)),
            }

    def wrap(self, s: np.ndarray) -> np.ndarray:
        """Arc length on the road's own range (modulo the length if closed), m."""
        s = np.asarray(s, dtype=float)
        if self.closed:
            return np.mod(s, self.length_m)
        return np.clip(s, 0.0, self.length_m)

    def _eval(self, name: str, s: np.ndarray) -> np.ndarray:
        s = np.asarray(s, dtype=float)
        sw = self.wrap(s)
        if self._interp is not None:
            return np.asarray(self._interp[name](sw.ravel())).reshape(s.shape)
        return np.asarray(self._exact[name](sw), dtype=float).reshape(s.shape)

    def kappa(self, s: np.ndarray) -> np.ndarray:
        """Curvature, 1/m, left positive."""
        return self._eval("kappa", s)

    def w_left(self, s: np.ndarray) -> np.ndarray:
        """Width left of the centreline, m."""
        return self._eval("w_left", s)

    def w_right(self, s: np.ndarray) -> np.ndarray:
        """Width right of the centreline, m."""
        return self._eval("w_right", s)

    def theta(self, s: np.ndarray) -> np.ndarray:
        """Heading of the centreline, rad (unwrapped along ``s``)."""
        th = np.asarray(self.road.theta(self.wrap(s)), dtype=float)
        return np.unwrap(th) if th.ndim == 1 and th.size > 1 else th

    def to_cartesian(self, s: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Global position of ``(s, d)``, m."""
        x, y = self.road.to_cartesian(self.wrap(s), np.asarray(d, dtype=float))
        return np.asarray(x, dtype=float), np.asarray(y, dtype=float)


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


def build_mesh(problem: OcpProblem, road: RoadOnMesh) -> np.ndarray:
    """Mesh nodes in s (N+1,), m: uniform, with nodes moved onto curvature
    breaks when ``options.snap_to_breaks`` (each moved node keeps both its
    intervals at least half the uniform spacing long)."""
    N = problem.n_intervals
    s0, s1 = problem.start.s_m, problem.s_end_m
    nodes = np.linspace(s0, s1, N + 1)
    if not problem.options.snap_to_breaks:
        return nodes
    h = (s1 - s0) / N
    moved = np.zeros(N + 1, dtype=bool)
    breaks = curvature_breaks(road, s0, s1, min(problem.options.road_sample_ds_m, h / 2), problem.options.break_tol_1pm)
    for s_b, _ in sorted(breaks, key=lambda b: -b[1]):
        j = int(np.argmin(np.abs(nodes - s_b)))
        if j == 0 or j == N or moved[j]:
            continue
        if s_b - nodes[j - 1] >= 0.5 * h and nodes[j + 1] - s_b >= 0.5 * h:
            nodes[j] = s_b
            moved[j] = True
    log.debug("mesh: %d intervals, %d nodes moved onto curvature breaks", N, int(moved.sum()))
    return nodes


@dataclasses.dataclass
class Transcription:
    """The NLP of one problem: CasADi solver inputs and the variable layout.

    Decision vector ``w`` (scaled) = node states (NX, N+1) | collocation
    states (NX, N*d) | inputs (NU, N) | loads (NZ, N*d), each block stored
    column by column. Use :meth:`pack` / :meth:`unpack` rather than indices.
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
    nlp: dict
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    outputs: ca.Function          # w -> (T_s, dt_k, J_rate, dt_ds_coll)

    @property
    def N(self) -> int:
        return len(self.s_nodes) - 1

    @property
    def d(self) -> int:
        return len(self.coll.tau)

    def _sizes(self) -> list[tuple[str, int, int]]:
        N, d = self.N, self.d
        return [("x", NX, N + 1), ("xc", NX, N * d), ("u", NU, N), ("z", NZ, N * d)]

    def pack(self, x: np.ndarray, xc: np.ndarray, u: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Scaled decision vector from physical blocks
        ``x (N+1, NX)``, ``xc (N, d, NX)``, ``u (N, NU)``, ``z (N, d, NZ)``."""
        N, d = self.N, self.d
        parts = [(np.asarray(x).reshape(N + 1, NX) / self.x_scale),
                 (np.asarray(xc).reshape(N * d, NX) / self.x_scale),
                 (np.asarray(u).reshape(N, NU) / self.u_scale),
                 (np.asarray(z).reshape(N * d, NZ) / self.z_scale)]
        return np.concatenate([p.ravel() for p in parts])

    def unpack(self, w: np.ndarray) -> dict[str, np.ndarray]:
        """Physical blocks ``x (N+1, NX)``, ``xc (N, d, NX)``, ``u (N, NU)``, ``z (N, d, NZ)``."""
        w = np.asarray(w, dtype=float).ravel()
        out, i = {}, 0
        scales = {"x": self.x_scale, "xc": self.x_scale, "u": self.u_scale, "z": self.z_scale}
        for name, rows, cols in self._sizes():
            block = w[i:i + rows * cols].reshape(cols, rows) * scales[name]
            i += rows * cols
            out[name] = block
        out["xc"] = out["xc"].reshape(self.N, self.d, NX)
        out["z"] = out["z"].reshape(self.N, self.d, NZ)
        return out


def transcribe(problem: OcpProblem) -> Transcription:
    """Build the collocation NLP of ``problem``."""
    veh = problem.vehicle
    opts = problem.options
    road = RoadOnMesh(problem.road, opts)
    coll = collocation(opts.scheme, opts.degree)
    N, d = problem.n_intervals, opts.degree
    s_nodes = build_mesh(problem, road)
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

    F = point_function(problem)
    nw = NX * (N + 1) + NX * N * d + NU * N + NZ * N * d
    w = ca.MX.sym("w", nw)
    i = 0

    def take(rows: int, cols: int, scale: np.ndarray) -> ca.MX:
        nonlocal i
        block = ca.reshape(w[i:i + rows * cols], rows, cols)
        i += rows * cols
        return block * ca.repmat(ca.DM(scale), 1, cols)

    X = take(NX, N + 1, x_scale)
    XC = take(NX, N * d, x_scale)
    Uk = take(NU, N, u_scale)
    Zc = take(NZ, N * d, z_scale)
    Uc = ca.reshape(ca.repmat(Uk, d, 1), NU, N * d)     # the interval's inputs at each of its points
    Fm = F.map(N * d)
    dx, dt_ds, res, corners, course = Fm(XC, Uc, Zc, ca.DM(kappa_c.reshape(1, -1)))

    inv_x = ca.DM(1.0 / x_scale)

    def per_state(expr: ca.MX) -> ca.MX:
        return expr * ca.repmat(inv_x, 1, expr.size2())
    hrow = ca.DM(h.reshape(1, -1))
    g, lbg, ubg = [], [], []

    def add(expr: ca.MX, lo: np.ndarray | float, hi: np.ndarray | float) -> None:
        g.append(ca.vec(expr))
        size = expr.numel()
        lbg.append(np.broadcast_to(np.asarray(lo, dtype=float).T.ravel() if np.ndim(lo) else lo, (size,)).copy())
        ubg.append(np.broadcast_to(np.asarray(hi, dtype=float).T.ravel() if np.ndim(hi) else hi, (size,)).copy())

    X_start = X[:, :N]
    cols = [XC[:, j::d] for j in range(d)]
    for j in range(d):
        poly_slope = coll.C[0, j] * X_start
        for r in range(1, d + 1):
            poly_slope = poly_slope + coll.C[r, j] * cols[r - 1]
        rhs = dx[:, j::d] * ca.repmat(hrow, NX, 1)
        add(per_state(poly_slope - rhs), 0.0, 0.0)
    x_end = coll.D[0] * X_start
    for r in range(1, d + 1):
        x_end = x_end + coll.D[r] * cols[r - 1]
    add(per_state(X[:, 1:] - x_end), 0.0, 0.0)
    add(res / mg, 0.0, 0.0)
    # corners (4, N*d): bounds per collocation point, same for each corner
    wl_row = np.tile(wl_c.reshape(1, -1), (4, 1))
    wr_row = np.tile(wr_c.reshape(1, -1), (4, 1))
    add(corners, -wr_row, wl_row)
    add(course, -opts.max_abs_course_rad, opts.max_abs_course_rad)

    # time and cost
    dt_k = (ca.DM(coll.B.reshape(1, -1)) @ ca.reshape(dt_ds, d, N)) * hrow   # (1, N)
    T = ca.sum2(dt_k)
    J_rate = ca.MX(0.0)
    if problem.weights.rate_penalty and N > 1:
        h_mid = 0.5 * (h[1:] + h[:-1])
        ranges = [2.0 * veh.delta_max_rad, veh.lam_max - veh.lam_min]
        weights = [problem.weights.rate_delta_s, problem.weights.rate_lam_s]
        for row, (rng, wgt) in enumerate(zip(ranges, weights)):
            if wgt > 0:
                du = (Uk[row, 1:] - Uk[row, :-1]) / rng
                J_rate = J_rate + wgt * ca.sum2(du ** 2 / ca.DM(h_mid.reshape(1, -1)))
    J = T + J_rate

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

    tr = Transcription(problem=problem, road=road, coll=coll, s_nodes=s_nodes, s_coll=s_coll,
                       kappa_coll=kappa_c, w_left_coll=wl_c, w_right_coll=wr_c,
                       x_scale=x_scale, u_scale=u_scale, z_scale=z_scale,
                       nlp={"x": w, "f": J, "g": ca.vertcat(*g)},
                       lbx=np.empty(0), ubx=np.empty(0),
                       lbg=np.concatenate(lbg), ubg=np.concatenate(ubg),
                       outputs=ca.Function("outputs", [w], [T, dt_k, J_rate, dt_ds], ["w"],
                                           ["T_s", "dt_k_s", "J_rate_s", "dt_ds_spm"]))
    xc_lo = np.broadcast_to(x_lo, (N, d, NX)); xc_hi = np.broadcast_to(x_hi, (N, d, NX))
    tr.lbx = tr.pack(x_nodes_lo, xc_lo, np.tile(u_lo, (N, 1)), np.broadcast_to(z_lo, (N, d, NZ)))
    tr.ubx = tr.pack(x_nodes_hi, xc_hi, np.tile(u_hi, (N, 1)), np.broadcast_to(z_hi, (N, d, NZ)))
    return tr
