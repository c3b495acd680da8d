"""Steady-state cornering equilibria of the single-track model (MODEL.md section 2).

For a circle of signed radius ``R`` (positive = left) an equilibrium is
``(v, beta, r, delta, lam)`` with ``v' = beta' = r' = 0`` and ``r = v / R``.
For each radius the equilibria form curves (branches) in
``x = (v, beta, delta, lam)``: three equations in four unknowns.

On a peaky tyre (C about 2, E near 1: the tarmac and snow sets) a branch
folds: ``beta`` turns back while ``v``, ``delta`` and ``lam`` go on, so
stepping in ``beta`` cannot pass it. The branches are therefore followed by
pseudo-arclength continuation: predictor along the tangent (the null vector
of the 3x4 Jacobian), corrector ``F(x) = 0`` on the plane through the
prediction normal to the tangent, solved with CasADi's Newton rootfinder.
Where ``beta`` is the unknown that moves fastest along the branch the step
is a natural one to the next value of the side-slip grid (cheaper, and the
point is kept as it is). Each branch starts at half the lowest modelled
speed (nearly kinematic cornering) and ends where it returns to
``beta * r >= 0`` (the low-speed branch is dropped, paper rule ii), passes
``beta_limit_rad``, or leaves the inputs' and speed's reach. On peaky tyres
the drift branch need not join straight running at all; it is found from
seeds at a few side-slips (the previous radius's points there, or rough
drift states) and followed both ways.

The kept equilibria are the branches' crossings of the side-slip grid
``beta = sign (k + 1/2) beta_step`` inside the vehicle's bounds; a folded
branch can cross one grid value two or three times, so one ``(R, beta)``
may hold several equilibria (at different speeds). The folds, where
``beta`` turns back, are located by solving ``F = 0`` with
``det(dF/d(v, delta, lam)) = 0`` and reported.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np

from esm.common.strict_yaml import field as cfg_field
from esm.common.errors import SolveError
from esm.model import dynamics
from esm.params import Surface, Vehicle

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class BuildSettings:
    """Settings of an ESM build (all have defaults; a YAML file may set any)."""

    radius_min_m: float = cfg_field(float, "m", positive=True, required=False, default=10.0,
                                    doc="smallest |R| (paper: R_c,min = 10 m)")
    radius_max_m: float = cfg_field(float, "m", positive=True, required=False, default=500.0,
                                    doc="largest |R| (>= 200 m)")
    n_radii: int = cfg_field(int, "", low=2, high=2000, required=False, default=40,
                             doc="radii per turn direction, geometrically spaced")
    beta_step_rad: float = cfg_field(float, "rad", positive=True, high=0.1, required=False, default=0.01,
                                     doc="continuation step in side-slip")
    beta_limit_rad: float = cfg_field(float, "rad", positive=True, high=1.55, required=False, default=1.5,
                                      doc="largest |beta| searched")
    residual_tol: float = cfg_field(float, "", positive=True, required=False, default=1e-9,
                                    doc="largest accepted scaled residual |v'|/g, |beta'|, |r'|")
    v_step_mps: float = cfg_field(float, "m/s", positive=True, required=False, default=1.0,
                                  doc="largest change of v in one continuation step")
    input_step_rad: float = cfg_field(float, "rad", positive=True, required=False, default=0.1,
                                      doc="largest change of delta (rad) or lam (-) in one continuation step")
    reach_margin_delta_rad: float = cfg_field(float, "rad", positive=True, required=False, default=0.3,
                                              doc="a branch is followed until |delta| exceeds delta_max by this")
    reach_margin_lam: float = cfg_field(float, "", positive=True, required=False, default=0.3,
                                        doc="... or lam leaves [lam_min, lam_max] by this")
    reach_margin_v: float = cfg_field(float, "", positive=True, required=False, default=0.2,
                                      doc="... or v exceeds v_max by this fraction of v_max")
    max_halvings: int = cfg_field(int, "", low=0, high=30, required=False, default=6,
                                  doc="step halvings before a point counts as failed")
    seed_spacing_rad: float = cfg_field(float, "rad", positive=True, required=False, default=0.2,
                                        doc="branches not connected to straight running are sought at "
                                            "|beta| = 1, 2, 3, ... times this, below beta_limit_rad")
    max_steps_per_radius: int = cfg_field(int, "", low=10, required=False, default=5000,
                                          doc="continuation steps per radius before the branch counts as failed")

    def radii(self) -> np.ndarray:
        """Signed radii, m: left turns (positive) then right turns (negative)."""
        left = np.geomspace(self.radius_min_m, self.radius_max_m, self.n_radii)
        return np.concatenate([left, -left])

    def validate(self, where: str) -> None:
        from esm.common.errors import ConfigError
        if not self.radius_min_m < self.radius_max_m:
            raise ConfigError(f"{where}: field 'radius_min_m' must be < 'radius_max_m'")

    def to_dict(self) -> dict:
        import dataclasses
        return dataclasses.asdict(self)


@dataclass
class EquilibriumSet:
    """Equilibria found by :func:`solve_equilibria` (1-D arrays of equal length)
    and the points where the solve failed."""

    R_m: np.ndarray
    v_mps: np.ndarray
    beta_rad: np.ndarray
    yaw_rate_radps: np.ndarray
    delta_rad: np.ndarray
    lam: np.ndarray
    Fzf_N: np.ndarray
    Fzr_N: np.ndarray
    residual: np.ndarray
    failures: list[tuple[float, float]] = field(default_factory=list)  # (R_m, beta_rad) with no converged solution
    stops: list[tuple[float, float, str]] = field(default_factory=list)  # (R_m, last beta_rad, why the branch ended)
    folds: list["Fold"] = field(default_factory=list)                    # where a branch's beta turned back

    def __len__(self) -> int:
        return len(self.R_m)


def _residual_function(vehicle: Vehicle, surface: Surface) -> ca.Function:
    """g(z, p) with z = (v, delta, lam), p = (beta, R): scaled steady-state residual."""
    z = ca.SX.sym("z", 3)
    p = ca.SX.sym("p", 2)
    v, delta, lam = z[0], z[1], z[2]
    beta, R = p[0], p[1]
    d = dynamics(vehicle, surface, v, beta, v / R, delta, lam)
    return ca.Function("steady", [z, p], [ca.vertcat(d.v_dot / vehicle.gravity_mps2, d.beta_dot, d.r_dot)])


def scaled_residual(vehicle: Vehicle, surface: Surface, R_m, v_mps, beta_rad, delta_rad, lam) -> np.ndarray:
    """Largest of ``|v'|/g, |beta'|, |r'|`` of equilibria re-evaluated by the numpy model."""
    d = dynamics(vehicle, surface, np.asarray(v_mps), np.asarray(beta_rad),
                 np.asarray(v_mps) / np.asarray(R_m), np.asarray(delta_rad), np.asarray(lam))
    return np.max(np.abs(np.stack([d.v_dot / vehicle.gravity_mps2, d.beta_dot, d.r_dot])), axis=0)


def _start_guess(vehicle: Vehicle, surface: Surface, R: float) -> np.ndarray:
    """Rough equilibrium near straight running on radius R: lateral acceleration
    near the friction limit, kinematic steering, a little drive slip."""
    v = min(math.sqrt(0.9 * surface.D * vehicle.gravity_mps2 * abs(R)), 0.95 * vehicle.v_max_mps)
    return np.array([v, vehicle.wheelbase_m / R, 0.02])


#: Order of the unknowns of the continuation, x = (v, beta, delta, lam).
_V, _BETA, _DELTA, _LAM = range(4)


class _Branch:
    """Numerical pieces of the continuation on one surface.

    The branch of a radius is the curve ``F(x; R) = 0`` in
    ``x = (v, beta, delta, lam)`` (three equations, four unknowns). Every
    corrector solves the square system ``F(x; R) = 0, w . x = c`` with CasADi's
    Newton rootfinder: ``w`` the tangent for a pseudo-arclength step, or the
    unit vector of ``beta`` for a solve at a given side-slip. A fold (where
    ``beta`` turns back) is where the 3x3 Jacobian in ``(v, delta, lam)`` is
    singular; :meth:`fold` solves ``F = 0, det = 0`` for it directly.
    """

    def __init__(self, vehicle: Vehicle, surface: Surface):
        x = ca.SX.sym("x", 4)
        R = ca.SX.sym("R")
        w = ca.SX.sym("w", 4)
        c = ca.SX.sym("c")
        g = _residual_function(vehicle, surface)
        F = g(ca.vertcat(x[_V], x[_DELTA], x[_LAM]), ca.vertcat(x[_BETA], R))
        J = ca.jacobian(F, x)
        # null vector of the 3x4 Jacobian by cofactors: t_i = (-1)^i det(J without column i)
        null = ca.vertcat(*[(-1) ** i * ca.det(J[:, [j for j in range(4) if j != i]]) for i in range(4)])
        self.F = ca.Function("F", [x, R], [F])
        F_null = ca.Function("F_null", [x, R], [ca.mmax(ca.fabs(F)), null])
        opts = {"error_on_fail": False, "abstol": 1e-13, "max_iter": 30, "show_eval_warnings": False}
        rf = ca.rootfinder("palc", "newton",
                           ca.Function("Fw", [x, ca.vertcat(R, w, c)], [ca.vertcat(F, ca.dot(w, x) - c)]), opts)
        # one call: the corrector, the residual at its answer and the null vector there
        guess, par = ca.MX.sym("guess", 4), ca.MX.sym("par", 6)
        xr = rf(guess, par)
        res, nv = F_null(xr, par[0])
        self.step = ca.Function("step", [guess, par], [xr, res, nv])
        Jvdl = J[:, [_V, _DELTA, _LAM]]
        self.fold_solver = ca.rootfinder("fold", "newton",
                                         ca.Function("Ffold", [x, R], [ca.vertcat(F, ca.det(Jvdl))]),
                                         {"error_on_fail": False, "abstol": 1e-12, "max_iter": 40,
                                          "show_eval_warnings": False})

    def solve(self, guess: np.ndarray, R: float, w: np.ndarray, c: float) -> tuple[np.ndarray, float, np.ndarray]:
        """Corrector from ``guess``: ``(x, largest scaled residual, null vector of dF/dx)``."""
        x, res, nv = self.step(guess, np.concatenate([[R], w, [c]]))
        x = np.array(x).ravel()
        res = float(res)
        if not (np.all(np.isfinite(x)) and math.isfinite(res)):
            return x, math.inf, np.zeros(4)
        return x, res, np.array(nv).ravel()

    @staticmethod
    def tangent(null: np.ndarray, scale: np.ndarray, previous: np.ndarray | None, sign: float) -> np.ndarray:
        """Unit tangent in the scaled coordinates ``x / scale`` from the null
        vector of ``dF/dx``, oriented along ``previous`` (or, at the start, so
        that ``beta`` moves in the direction ``sign``)."""
        t = null / scale
        n = float(np.linalg.norm(t))
        if not n > 0.0:
            return np.zeros(4)
        t = t / n
        ref = previous if previous is not None else np.eye(4)[_BETA] * sign
        return t if float(t @ ref) >= 0.0 else -t

    def fold(self, guess: np.ndarray, R: float) -> np.ndarray | None:
        """The fold point near ``guess`` (``F = 0`` and ``dbeta/ds = 0``), or None."""
        x = np.array(self.fold_solver(guess, R)).ravel()
        if not np.all(np.isfinite(x)):
            return None
        if float(np.max(np.abs(np.array(self.F(x, R)).ravel()))) > 1e-9:
            return None
        return x


@dataclass(frozen=True)
class Fold:
    """A fold of one radius's branch: the side-slip turns back there [SI units]."""

    R_m: float
    beta_rad: float
    v_mps: float
    delta_rad: float
    lam: float
    located: bool       # True: solved exactly (F = 0, det = 0); False: the mid-point of the bracketing steps


def _beta_grid_between(b0: float, b1: float, step: float, sign: float) -> list[float]:
    """Side-slips ``sign * (k + 1/2) * step`` strictly past ``b0`` and up to
    and including ``b1`` in the direction from b0 to b1 (rad)."""
    a0, a1 = sign * b0 / step - 0.5, sign * b1 / step - 0.5     # grid index coordinates
    if a1 > a0:
        ks = range(math.floor(a0 + 1e-9) + 1, math.floor(a1 + 1e-9) + 1)
    else:
        ks = range(math.ceil(a0 - 1e-9) - 1, math.ceil(a1 - 1e-9) - 1, -1)
    return [sign * (k + 0.5) * step for k in ks if k >= 0]


def _in_bounds(vehicle: Vehicle, x: np.ndarray) -> bool:
    return bool(vehicle.v_min_mps <= x[_V] <= vehicle.v_max_mps and abs(x[_DELTA]) <= vehicle.delta_max_rad
                and vehicle.lam_min <= x[_LAM] <= vehicle.lam_max)


def _out_of_reach(vehicle: Vehicle, settings: BuildSettings, x: np.ndarray) -> bool:
    """Beyond the input and speed bounds by more than the margins of
    ``settings``: the branch is not followed further."""
    return bool(abs(x[_DELTA]) > vehicle.delta_max_rad + settings.reach_margin_delta_rad
                or x[_LAM] > vehicle.lam_max + settings.reach_margin_lam
                or x[_LAM] < max(vehicle.lam_min - settings.reach_margin_lam, -0.9)
                or x[_V] > vehicle.v_max_mps * (1.0 + settings.reach_margin_v))


def _grid_index(beta: float, step: float, sign: float) -> int:
    """Index k of the side-slip grid value ``sign (k + 1/2) step`` nearest to ``beta``."""
    return int(round(sign * beta / step - 0.5))


class _Radius:
    """Continuation of every branch of one radius (see :func:`solve_equilibria`).

    Attributes after :meth:`run`: ``points`` (equilibria at side-slip grid
    values, any bounds), ``failures``, ``ends`` (``(R, beta, why)`` of every
    branch end) and ``folds``.
    """

    def __init__(self, br: _Branch, vehicle: Vehicle, surface: Surface, settings: BuildSettings, R: float):
        self.br, self.vehicle, self.surface, self.settings, self.R = br, vehicle, surface, settings, R
        self.sign = -1.0 if R > 0 else 1.0          # drifting branch: beta * r < 0
        self.step = settings.beta_step_rad
        #: one step moves no unknown by more than its scale
        self.scale = np.array([settings.v_step_mps, self.step, settings.input_step_rad, settings.input_step_rad])
        self.points: list[np.ndarray] = []
        self.by_index: dict[int, list[np.ndarray]] = {}
        self.failures: list[tuple[float, float]] = []
        self.ends: list[tuple[float, float, str]] = []
        self.folds: list[Fold] = []

    # -- bookkeeping -------------------------------------------------------------------
    def _known(self, x: np.ndarray) -> bool:
        """Is ``x`` (at a grid value of beta) a point already found?"""
        k = _grid_index(x[_BETA], self.step, self.sign)
        return any(np.max(np.abs((x - y) / self.scale)) < 1e-3 for y in self.by_index.get(k, ()))

    def _add(self, x: np.ndarray) -> None:
        self.points.append(x)
        self.by_index.setdefault(_grid_index(x[_BETA], self.step, self.sign), []).append(x)

    def _ok(self, x: np.ndarray, res: float) -> bool:
        return bool(res <= self.settings.residual_tol and x[_V] > 0.2)

    def _solve_at_beta(self, guess: np.ndarray, beta: float) -> tuple[np.ndarray, float, np.ndarray]:
        g = np.array(guess, dtype=float)
        g[_BETA] = beta
        return self.br.solve(g, self.R, np.eye(4)[_BETA], beta)

    # -- the continuation --------------------------------------------------------------
    def trace(self, x: np.ndarray, t: np.ndarray, entered: bool = True) -> None:
        """Follow the branch from ``x`` along the scaled unit tangent ``t``
        until it ends; keep its crossings of the side-slip grid. ``entered``:
        ``x`` is on the drifting side (``beta * r < 0``); if not, the branch
        ends on returning there only after it has crossed to the drifting side."""
        br, R, sign, step, scale, st = self.br, self.R, self.sign, self.step, self.scale, self.settings
        e_beta = np.eye(4)[_BETA]
        start = x
        h = 1.0
        for n in range(st.max_steps_per_radius):
            for attempt in range(st.max_halvings + 1):
                ts = t * scale                                    # tangent in physical units
                natural = h == 1.0 and abs(t[_BETA]) >= np.max(np.abs(t)) - 1e-12
                if natural:
                    # beta moves fastest: a natural step to the next grid value of beta
                    nxt = _beta_grid_between(x[_BETA], x[_BETA] + np.sign(ts[_BETA]) * 1.5 * step, step, sign)
                    target = nxt[0] if nxt else x[_BETA] + np.sign(ts[_BETA]) * step
                    pred = x + (target - x[_BETA]) / ts[_BETA] * ts
                    xn, res, nv = br.solve(pred, R, e_beta, target)
                else:
                    # pseudo-arclength step: corrector on the plane normal to the tangent
                    pred = x + h * ts
                    w = ts / scale ** 2
                    xn, res, nv = br.solve(pred, R, w, float(w @ pred))
                ok = self._ok(xn, res) and np.max(np.abs((xn - pred) / scale)) <= 0.5
                if ok:
                    tn = br.tangent(nv, scale, t, sign)
                    ok = float(tn @ t) >= 0.8                     # no jump to another sheet
                if ok:
                    break
                h *= 0.5
                if attempt == st.max_halvings:
                    self.failures.append((float(R), float(pred[_BETA])))
                    self.ends.append((float(R), float(x[_BETA]),
                                      f"Newton failed (no converged solution after {st.max_halvings} step halvings)"))
                    return
            if natural:
                if sign * xn[_BETA] > 0.0 and not self._known(xn):
                    self._add(xn)
            else:
                for b in _beta_grid_between(x[_BETA], xn[_BETA], step, sign):
                    f = (b - x[_BETA]) / (xn[_BETA] - x[_BETA])
                    guess = x + f * (xn - x)
                    xg, resg, _ = br.solve(guess, R, e_beta, b)
                    if not (self._ok(xg, resg) and np.max(np.abs((xg - guess) / scale)) <= 0.5):
                        self.failures.append((float(R), float(b)))
                        self.ends.append((float(R), float(b), "Newton failed at a side-slip grid point"))
                        return
                    if not self._known(xg):
                        self._add(xg)
            if t[_BETA] * tn[_BETA] < 0.0:                       # beta turned back: a fold
                self._fold(x, xn)
            x, t = xn, tn
            h = min(1.0, 2.0 * h)
            why = None
            entered = entered or sign * x[_BETA] > 0.0
            if entered and sign * x[_BETA] <= 0.0:
                why = "returned to beta * r >= 0"
            elif abs(x[_BETA]) > st.beta_limit_rad:
                why = "reached beta limit"
            elif _out_of_reach(self.vehicle, self.settings, x):
                why = "left the region the inputs can reach"
            elif n > 4 and np.max(np.abs((x - start) / scale)) < 1.0 and sign * x[_BETA] > 0.0:
                why = "closed loop back to its start"
            if why:
                self.ends.append((float(R), float(x[_BETA]), why))
                return
        self.failures.append((float(R), float(x[_BETA])))
        self.ends.append((float(R), float(x[_BETA]), f"step budget of {st.max_steps_per_radius} steps exhausted"))

    def _fold(self, x0: np.ndarray, x1: np.ndarray) -> None:
        mid = 0.5 * (x0 + x1)
        xf = self.br.fold(mid, self.R)
        located = xf is not None and np.max(np.abs((xf - mid) / self.scale)) <= 1.0
        xf = xf if located else mid
        self.folds.append(Fold(float(self.R), float(xf[_BETA]), float(xf[_V]), float(xf[_DELTA]),
                               float(xf[_LAM]), bool(located)))

    def _low_speed_start(self) -> tuple[np.ndarray, float, np.ndarray]:
        """The equilibrium at half the lowest modelled speed on this radius:
        nearly kinematic cornering (``beta = atan(lr / R)``, ``delta = atan(L / R)``,
        no drive slip), on the ``beta * r > 0`` side where every branch from
        straight running begins (on the linear tyre, ``beta`` changes sign at
        ``v^2 = C_r lr L / (m lf)``, about 3.6 m/s for the reference car on
        gravel, whatever the radius)."""
        veh, R = self.vehicle, self.R
        v = 0.5 * veh.v_min_mps
        guess = np.array([v, math.atan(veh.lr_m / R), math.atan(veh.wheelbase_m / R), 0.0])
        return self.br.solve(guess, R, np.eye(4)[_V], v)

    def run(self, seed_guesses: dict[int, list[np.ndarray]]) -> None:
        """The branch from near straight running, then every further branch
        found at the seed side-slips ``seed_guesses`` (grid index -> guesses)."""
        sign, step = self.sign, self.step
        x, res, nv = self._low_speed_start()
        if self._ok(x, res) and sign * x[_BETA] < 0.5 * step:
            self.trace(x, self.br.tangent(nv, self.scale, None, sign), entered=False)
        else:
            self.failures.append((float(self.R), float(x[_BETA])))
            self.ends.append((float(self.R), float(x[_BETA]), "Newton failed at the low-speed start"))
        for k, guesses in seed_guesses.items():
            beta_s = sign * (k + 0.5) * step
            for g in guesses:
                x, res, nv = self._solve_at_beta(g, beta_s)
                if not self._ok(x, res) or _out_of_reach(self.vehicle, self.settings, x) or self._known(x):
                    continue
                self._add(x)
                for d in (1.0, -1.0):          # both ways from the seed
                    self.trace(x, self.br.tangent(nv, self.scale, None, d * sign))


def _seed_guesses(vehicle: Vehicle, surface: Surface, settings: BuildSettings, R: float,
                  previous: "_Radius | None") -> dict[int, list[np.ndarray]]:
    """Starting guesses for branches not connected to straight running, at
    the seed side-slips: the points of the previous radius there (speed
    scaled by sqrt of the radius ratio), or a few rough drift states where
    the previous radius had none there."""
    sign = -1.0 if R > 0 else 1.0
    vs = min(math.sqrt(surface.D * vehicle.gravity_mps2 * abs(R)), vehicle.v_max_mps)
    turn = -sign                                   # +1 left, -1 right
    rough = [(0.9, 0.05, 0.3), (0.7, -0.1, 0.6), (0.5, 0.3, 0.2), (0.8, 0.0, 1.0)]
    out: dict[int, list[np.ndarray]] = {}
    seeds = np.arange(1, int(settings.beta_limit_rad / settings.seed_spacing_rad) + 1) * settings.seed_spacing_rad
    for b in seeds[seeds < settings.beta_limit_rad]:
        k = _grid_index(sign * b, settings.beta_step_rad, sign)
        beta = sign * (k + 0.5) * settings.beta_step_rad
        known = previous.by_index.get(k, []) if previous is not None else []
        if known:
            ratio = math.sqrt(abs(R / previous.R))
            gs = [np.array([y[_V] * ratio, beta, y[_DELTA], y[_LAM]]) for y in known]
        else:
            gs = [np.array([f * vs, beta, turn * d, lam]) for f, d, lam in rough]
        out[k] = gs
    return out


def solve_equilibria(vehicle: Vehicle, surface: Surface, settings: BuildSettings,
                     progress: Callable[[int, int], None] | None = None) -> EquilibriumSet:
    """Solve the ESM equilibria for every radius of ``settings``.

    Each radius's branch is followed from near straight running by
    pseudo-arclength continuation in ``(v, beta, delta, lam)`` (natural
    steps in ``beta`` where ``beta`` moves fastest along the branch), so it
    passes folds where ``beta`` turns back. Branches not connected to
    straight running (on peaky tyres the drift branch is one) are found from
    seeds at the side-slips ``settings.seed_beta_rad`` and followed both
    ways. The kept equilibria are the branches' crossings of the side-slip
    grid ``beta = sign (k + 1/2) beta_step`` within the vehicle's bounds; a
    folded branch gives several at one ``(R, beta)``.

    Args:
        progress: optional callback ``progress(done_radii, total_radii)``.

    Returns:
        The equilibria within the vehicle's bounds, with failures, folds and
        the reason each branch ended.
    """
    br = _Branch(vehicle, surface)
    cols: dict[str, list[float]] = {k: [] for k in ("R", "v", "beta", "delta", "lam")}
    failures: list[tuple[float, float]] = []
    stops: list[tuple[float, float, str]] = []
    folds: list[Fold] = []
    radii = settings.radii()
    previous: dict[float, _Radius] = {}
    for i, R in enumerate(radii):
        side = float(np.sign(R))
        rad = _Radius(br, vehicle, surface, settings, float(R))
        rad.run(_seed_guesses(vehicle, surface, settings, float(R), previous.get(side)))
        previous[side] = rad
        for x in rad.points:
            if _in_bounds(vehicle, x):
                for k, val in zip(("R", "v", "beta", "delta", "lam"), (R, x[_V], x[_BETA], x[_DELTA], x[_LAM])):
                    cols[k].append(float(val))
        failures.extend(rad.failures)
        folds.extend(rad.folds)
        stops.extend(rad.ends)
        if progress is not None:
            progress(i + 1, len(radii))
    arr = {k: np.asarray(v, dtype=float) for k, v in cols.items()}
    r = arr["v"] / arr["R"] if len(arr["R"]) else np.zeros(0)
    d = dynamics(vehicle, surface, arr["v"], arr["beta"], r, arr["delta"], arr["lam"])
    residual = scaled_residual(vehicle, surface, arr["R"], arr["v"], arr["beta"], arr["delta"], arr["lam"]) \
        if len(arr["R"]) else np.zeros(0)
    log.info("solved %d equilibria on %d radii, %d folds, %d failed points",
             len(arr["R"]), len(radii), len(folds), len(failures))
    return EquilibriumSet(arr["R"], arr["v"], arr["beta"], r, arr["delta"], arr["lam"],
                          np.asarray(d.Fzf, dtype=float), np.asarray(d.Fzr, dtype=float), residual,
                          failures, stops, folds)


def solve_point(vehicle: Vehicle, surface: Surface, R_m: float, beta_rad: float,
                guess: tuple[float, float, float]) -> tuple[float, float, float]:
    """One equilibrium ``(v, delta, lam)`` at ``(R, beta)`` from a guess.

    Raises:
        SolveError: Newton did not converge.
    """
    g = _residual_function(vehicle, surface)
    rf = ca.rootfinder("steady_point", "newton", g, {"error_on_fail": False, "abstol": 1e-13, "max_iter": 60})
    z = np.array(rf(np.asarray(guess, dtype=float), [beta_rad, R_m])).ravel()
    res = float(np.max(np.abs(np.array(g(z, [beta_rad, R_m])).ravel())))
    if not (np.all(np.isfinite(z)) and res < 1e-9):
        raise SolveError(f"no equilibrium found at R = {R_m} m, beta = {beta_rad} rad (residual {res:.3g})")
    return float(z[0]), float(z[1]), float(z[2])
