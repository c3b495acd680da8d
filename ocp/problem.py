"""The minimum-time problem as a description, separate from its solve.

An :class:`OcpProblem` names everything the optimum depends on: the car and
the surface (YAML data of :mod:`esm.params`), the road (a
:class:`planner.road.Road` or any :class:`planner.road.RoadLike`), the start state
in road coordinates, the arc length to reach, the mesh size, the cost
weights and the transcription/Ipopt options. :func:`ocp.optimize.solve`
turns it into an :class:`ocp.result.OcpResult`; :meth:`OcpProblem.to_dict`
is the resolved problem saved as JSON beside every result.

Weights and options can come from a strict YAML settings file
(:func:`load_settings`), with the same loader as the vehicle and surface.
:class:`RoadOnMesh` is the problem's road as the solve evaluates it (closed
roads wrapped, exact or interpolated per ``options.road_eval``).

This module imports no other module of the OCP but its errors: the chain is
problem -> guess -> mesh -> transcription -> scenario -> optimize.
"""
from __future__ import annotations

import dataclasses
import enum
from pathlib import Path
from typing import Any

from esm.common.strict_yaml import check_mapping, field, read_yaml_mapping, schema_of
from esm.common.errors import ConfigError
from esm.params import Surface, Vehicle
import casadi as ca
import numpy as np

from planner.road import RoadLike


class SpatialState(enum.IntEnum):
    """Position of each state of the spatial (arc-length) model in a state vector."""

    N = 0       # m, lateral offset of the CoG from the centreline, positive left
    XI = 1      # rad, heading relative to the road, psi - theta(s)
    V = 2       # m/s, CoG speed
    BETA = 3    # rad, side-slip angle
    R = 4       # rad/s, yaw rate


class SpatialInput(enum.IntEnum):
    """Position of each input in an input vector."""

    DELTA = 0   # rad, front steering angle
    LAM = 1     # -, rear longitudinal slip


class LoadIndex(enum.IntEnum):
    """Position of each algebraic variable (axle loads) in a load vector."""

    FZF = 0     # N, front axle load
    FZR = 1     # N, rear axle load


#: Sizes of the state, input and load vectors.
NX = len(SpatialState)
NU = len(SpatialInput)
NZ = len(LoadIndex)

#: Default start speeds of the reference scenarios (MODEL.md section 4), m/s.
DEFAULT_V0_OPEN_MPS = 12.0
DEFAULT_V0_CLOSED_MPS = 13.0


@dataclasses.dataclass(frozen=True)
class StartState:
    """Start of the manoeuvre in road coordinates.

    Attributes:
        s_m: arc length of the start, m.
        n_m: lateral offset of the CoG, m, positive left.
        xi_rad: heading relative to the road, rad.
        v_mps: speed, m/s.
        beta_rad: side-slip, rad.
        r_radps: yaw rate, rad/s.
    """

    s_m: float = 0.0
    n_m: float = 0.0
    xi_rad: float = 0.0
    v_mps: float = DEFAULT_V0_OPEN_MPS
    beta_rad: float = 0.0
    r_radps: float = 0.0

    def vector(self) -> list[float]:
        """State values ordered as :class:`SpatialState`."""
        return [self.n_m, self.xi_rad, self.v_mps, self.beta_rad, self.r_radps]


@dataclasses.dataclass(frozen=True)
class CostWeights:
    """Weights of the cost ``J = T + J_rate`` (T the time to the end, s).

    The input-rate penalty is the finite-difference form of
    ``w * ∫ (du/ds / u_range)^2 ds * l_ref`` with ``l_ref = 1 m``: over the
    piecewise-constant inputs of the mesh,
    ``J_rate = sum_k w ((u_{k+1} - u_k)/u_range)^2 (1 m / h_k)``, so each
    weight is in seconds and the penalty has a limit as the mesh is refined.
    ``u_range`` is ``2 delta_max`` for the steering and ``lam_max - lam_min``
    for the slip. Switch it off with ``rate_penalty: false``.
    """

    rate_penalty: bool = field(bool, required=False, default=True,
                               doc="add the input-rate penalty to the time")
    rate_delta_s: float = field(float, "s", required=False, default=1e-3, low=0.0,
                                doc="weight of the steering-rate penalty")
    rate_lam_s: float = field(float, "s", required=False, default=1e-3, low=0.0,
                              doc="weight of the slip-rate penalty")


@dataclasses.dataclass(frozen=True)
class IpoptOptions:
    """The Ipopt options the solve sets (every other option at Ipopt's default)."""

    max_iter: int = field(int, required=False, default=3000, low=1, doc="iteration limit")
    tol: float = field(float, required=False, default=1e-8, positive=True, doc="convergence tolerance")
    mu_strategy: str = field(str, required=False, default="monotone", choices=("adaptive", "monotone"),
                             doc="barrier parameter update")
    mu_init: float = field(float, required=False, default=0.01, positive=True,
                           doc="initial barrier parameter")
    mu_linear_decrease_factor: float = field(float, required=False, default=0.1, positive=True, high=0.999,
                                             doc="factor of the monotone barrier decrease")
    linear_solver: str = field(str, required=False, default="mumps", doc="sparse linear solver")
    print_level: int = field(int, required=False, default=0, low=0, high=12, doc="Ipopt output level")
    max_wall_time: float = field(float, "s", required=False, default=1e20, positive=True,
                                 doc="wall-clock limit of one Ipopt run (status Maximum_WallTime_Exceeded)")

    def as_ipopt(self) -> dict[str, Any]:
        """Options dict for ``casadi.nlpsol(..., {'ipopt': ...})``."""
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class OcpOptions:
    """Transcription options.

    Attributes (see each field's doc): collocation scheme and degree, the
    road evaluation, curvature-break snapping, the bound on the course angle
    ``xi + beta``, the mesh rule, the mesh continuation, the first guess
    and its parameters, the BLAS threads, the progress log and the
    obstacle constraints (only on a road with obstacles).
    """

    scheme: str = field(str, required=False, default="radau", choices=("radau", "legendre"),
                        doc="collocation points of each interval")
    degree: int = field(int, required=False, default=3, low=1, high=9, doc="collocation polynomial degree")
    road_eval: str = field(str, required=False, default="exact", choices=("exact", "interpolant"),
                           doc="curvature and widths at the collocation points: the road's own "
                               "functions ('exact'), or CasADi linear interpolants of road.sample")
    road_sample_ds_m: float = field(float, "m", required=False, default=0.25, positive=True,
                                    doc="sample spacing of the road for the interpolants and break search")
    snap_to_breaks: bool = field(bool, required=False, default=True,
                                 doc="move mesh nodes onto curvature discontinuities")
    break_tol_1pm: float = field(float, "1/m", required=False, default=1e-3, positive=True,
                                 doc="curvature jump between road samples treated as a discontinuity")
    max_abs_course_rad: float = field(float, "rad", required=False, default=1.4, positive=True, high=1.55,
                                      doc="bound on abs(xi + beta) (the s-domain needs < pi/2)")
    guess_lat_acc_g: float = field(float, "g", required=False, default=0.55, positive=True,
                                   doc="lateral acceleration of the guess speed profile v <= sqrt(a g / |kappa|)")
    loads: str = field(str, required=False, default="algebraic", choices=("algebraic", "closed_form"),
                       doc="axle loads at the collocation points: the exact closed-form load transfer, or "
                           "algebraic variables tied by its implicit residual (both exact)")
    mesh: str = field(str, required=False, default="time", choices=("time", "uniform"),
                      doc="mesh rule: intervals of equal guessed travel time ('time'), or of equal length")
    mesh_dt_s: float = field(float, "s", required=False, default=0.25, positive=True,
                             doc="guessed travel time per interval of the 'time' mesh (sets the default N)")
    mesh_ds_min_m: float = field(float, "m", required=False, default=0.5, positive=True,
                                 doc="shortest interval of the 'time' mesh")
    mesh_ds_max_m: float = field(float, "m", required=False, default=8.0, positive=True,
                                 doc="longest interval of the 'time' mesh; the interval of the 'uniform' mesh")
    continuation: int = field(int, required=False, default=1, low=1,
                              doc="mesh continuation: first solve N // continuation intervals and "
                                  "warm-start from them (1: off)")
    continuation_duals: bool = field(bool, required=False, default=False,
                                     doc="mesh continuation also carries the coarse multipliers onto the "
                                         "fine mesh, with Ipopt's warm-start options set")
    guess: str = field(str, required=False, default="profile", choices=("centreline", "profile"),
                       doc="first guess without a warm start: a smooth racing line with the ESM's "
                           "speeds and side-slips ('profile'), or the centreline with a "
                           "curvature-limited speed ('centreline'); see ocp.guess")
    guess_line_ds_m: float = field(float, "m", required=False, default=2.0, positive=True,
                                   doc="station spacing of the profile guess's racing line")
    guess_line_margin_m: float = field(float, "m", required=False, default=0.5, low=0.0,
                                       doc="clearance of the profile guess's footprint from the edges")
    guess_accel_share: float = field(float, required=False, default=0.8, positive=True, high=1.0,
                                     doc="share of the straight-line traction limit the profile guess uses")
    guess_brake_share: float = field(float, required=False, default=0.7, positive=True, high=1.0,
                                     doc="share of the sliding deceleration limit (esm.limits) the profile "
                                         "guess brakes with")
    compiled: bool = field(bool, required=False, default=True,
                           doc="evaluate the interval functions (constraints, time, their Jacobian, gradient "
                               "and Lagrangian Hessian) as compiled C (esm.common.compiled; the same "
                               "arithmetic, so the same iterates) instead of in CasADi's virtual machine; "
                               "without a C compiler the virtual machine is used, with a warning")
    blas_threads: int = field(int, required=False, default=1, low=1, high=64,
                              doc="threads of the BLAS under the linear solver (1: the same iterates on "
                                  "every machine and run)")
    progress_every_s: float = field(float, "s", required=False, default=5.0, low=0.0,
                                    doc="log the iteration, objective, infeasibility and elapsed time at "
                                        "most this often during a solve (0: never)")
    obstacle_discs: int = field(int, required=False, default=5, low=1, high=16,
                                doc="discs on the body axis whose union covers the footprint in the obstacle "
                                    "constraints (planner.road.obstacle_constraints)")
    obstacle_margin_m: float = field(float, "m", required=False, default=0.05, low=0.0,
                                     doc="clearance the footprint keeps from every obstacle, beyond the "
                                         "between-point inflation")
    obstacle_step_m: float = field(float, "m", required=False, default=0.25, positive=True,
                                   doc="largest station step between the points of an interval where the "
                                       "obstacle constraints are evaluated (only intervals near an obstacle)")


@dataclasses.dataclass(frozen=True)
class OcpSettings:
    """Weights, transcription options and Ipopt options, as read from YAML."""

    weights: CostWeights = dataclasses.field(default_factory=CostWeights)
    options: OcpOptions = dataclasses.field(default_factory=OcpOptions)
    ipopt: IpoptOptions = dataclasses.field(default_factory=IpoptOptions)


def load_settings(path: str | Path) -> OcpSettings:
    """Read a settings YAML with optional sections ``weights``, ``options``,
    ``ipopt`` (each a mapping of the fields of :class:`CostWeights`,
    :class:`OcpOptions`, :class:`IpoptOptions`). Unknown keys are errors.

    Raises:
        ConfigError: naming the file, section and field.
    """
    data = read_yaml_mapping(path)
    sections = {"weights": CostWeights, "options": OcpOptions, "ipopt": IpoptOptions}
    unknown = sorted(set(data) - set(sections))
    if unknown:
        raise ConfigError(f"{path}: unknown section(s) {', '.join(unknown)}; allowed: {', '.join(sections)}")
    built = {}
    for key, cls in sections.items():
        values = check_mapping(f"{path} [{key}]", data.get(key) or {}, schema_of(cls))
        built[key] = cls(**values)
    return OcpSettings(**built)


@dataclasses.dataclass(frozen=True)
class OcpProblem:
    """Minimum time from ``start`` to the arc length ``s_end_m``.

    Attributes:
        vehicle, surface: car and road surface.
        road: the road (a :class:`planner.road.Road` or any :class:`planner.road.RoadLike`).
        start: start state in road coordinates.
        s_end_m: arc length to reach, m (for a closed road at most one lap
            beyond ``start.s_m``).
        n_intervals: mesh size N (intervals in s, distributed by the mesh
            rule of ``options``; :func:`ocp.scenario.scenario_problem` picks it from that
            rule unless given).
        weights: cost weights.
        options: transcription options.
        ipopt: Ipopt options.
    """

    vehicle: Vehicle
    surface: Surface
    road: RoadLike
    start: StartState
    s_end_m: float
    n_intervals: int
    weights: CostWeights = dataclasses.field(default_factory=CostWeights)
    options: OcpOptions = dataclasses.field(default_factory=OcpOptions)
    ipopt: IpoptOptions = dataclasses.field(default_factory=IpoptOptions)

    @property
    def length_m(self) -> float:
        """Arc length of the manoeuvre, m."""
        return self.s_end_m - self.start.s_m

    def with_mesh(self, n_intervals: int) -> "OcpProblem":
        """The same problem on another mesh size."""
        return dataclasses.replace(self, n_intervals=int(n_intervals))

    def to_dict(self) -> dict[str, Any]:
        """Every setting of the problem, JSON-ready (the road by name and size)."""
        road = self.road
        return {
            "vehicle": self.vehicle.to_dict(),
            "surface": self.surface.to_dict(),
            "road": {"name": road.name, "closed": bool(road.closed), "length_m": float(road.length_m),
                     "finish_s_m": float(road.finish_s_m)},
            "start": dataclasses.asdict(self.start),
            "s_end_m": float(self.s_end_m),
            "n_intervals": int(self.n_intervals),
            "weights": dataclasses.asdict(self.weights),
            "options": dataclasses.asdict(self.options),
            "ipopt": self.ipopt.as_ipopt(),
        }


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
