"""The one vehicle model of the project (MODEL.md section 1).

Planar single-track, rear-wheel-drive car with an isotropic combined-slip
Magic Formula tyre and exact (implicit, solved in closed form) longitudinal
load transfer. Each function is written once and evaluates on

* numpy arrays (any broadcastable shape; the planner's hot loop), or
* CasADi symbols (``SX``/``MX``; Ipopt and rootfinder problems),

chosen automatically from the argument types.

Units: SI. Angles in rad, speeds in m/s, yaw rate in rad/s, forces in N.
Sign conventions: ``beta`` is the angle from the body x-axis to the velocity,
positive counter-clockwise; positive slip angle gives positive lateral force;
``R > 0`` is a left (counter-clockwise) turn.

Why the load transfer has a closed form: the Magic Formula here has no load
dependence, so the friction coefficients depend on slips only, and the
body-x force ``X = a Fzf + b Fzr`` with ``a = mu_xf cos(delta) - mu_yf sin(delta)``
and ``b = mu_xr`` is linear in the loads. Substituting
``Fzf = (m g lr - h X)/L`` and ``Fzr = (m g lf + h X)/L`` gives
``X = m g (a lr + b lf) / (L + h (a - b))`` exactly. :func:`load_residual`
exposes the implicit form for solvers that keep the loads as unknowns.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from esm.params import Surface, Vehicle

#: Regularisation of the combined slip magnitude at zero slip (mu -> 0 there).
SLIP_EPS = 1e-9


class StateIndex(enum.IntEnum):
    """Position of each state in a full state vector ``(..., 6)``."""

    X = 0       # m, global x of the CoG
    Y = 1       # m, global y of the CoG
    PSI = 2     # rad, yaw angle
    V = 3       # m/s, CoG speed
    BETA = 4    # rad, side-slip angle
    R = 5       # rad/s, yaw rate


class InputIndex(enum.IntEnum):
    """Position of each input in an input vector ``(..., 2)``."""

    DELTA = 0   # rad, front steering angle
    LAM = 1     # -, rear-wheel longitudinal slip


STATE_NAMES = ("x_m", "y_m", "psi_rad", "v_mps", "beta_rad", "yaw_rate_radps")
INPUT_NAMES = ("delta_rad", "lambda")


@dataclass(frozen=True)
class _Ops:
    """Elementary functions of one backend."""

    sin: Any
    cos: Any
    tan: Any
    atan: Any
    atan2: Any
    sqrt: Any


NUMPY_OPS = _Ops(np.sin, np.cos, np.tan, np.arctan, np.arctan2, np.sqrt)
CASADI_OPS = _Ops(ca.sin, ca.cos, ca.tan, ca.atan, ca.atan2, ca.sqrt)


def ops_for(*args: Any) -> _Ops:
    """CasADi functions if any argument is a CasADi type, else numpy."""
    for a in args:
        if isinstance(a, (ca.SX, ca.MX, ca.DM)):
            return CASADI_OPS
    return NUMPY_OPS


class AxleFriction(NamedTuple):
    """Friction coefficients of both axles (dimensionless, wheel frames)."""

    mu_xf: Any
    mu_yf: Any
    mu_xr: Any
    mu_yr: Any


class Dynamics(NamedTuple):
    """Result of :func:`dynamics`: derivatives, loads, forces and slips."""

    v_dot: Any          # m/s^2
    beta_dot: Any       # rad/s
    r_dot: Any          # rad/s^2
    Fzf: Any            # N, front axle load
    Fzr: Any            # N, rear axle load
    Fxf: Any            # N, front longitudinal force (wheel frame), 0 for a free-rolling wheel
    Fyf: Any            # N, front lateral force (wheel frame)
    Fxr: Any            # N, rear longitudinal force
    Fyr: Any            # N, rear lateral force
    alpha_f: Any        # rad, front slip angle
    alpha_r: Any        # rad, rear slip angle


def magic_formula(surface: Surface, s: Any, ops: _Ops | None = None) -> Any:
    """MF(s) = D sin(C atan(B s - E (B s - atan(B s)))), dimensionless."""
    o = ops or ops_for(s)
    Bs = surface.B * s
    return surface.D * o.sin(surface.C * o.atan(Bs - surface.E * (Bs - o.atan(Bs))))


def tyre_friction(surface: Surface, lam: Any, alpha: Any, ops: _Ops | None = None) -> tuple[Any, Any]:
    """Combined-slip isotropic Magic Formula: ``(mu_x, mu_y)`` of one wheel.

    Args:
        lam: longitudinal slip (dimensionless, > -1).
        alpha: slip angle, rad.
    """
    o = ops or ops_for(lam, alpha)
    sx = lam / (1.0 + lam)
    sy = o.tan(alpha) / (1.0 + lam)
    s = o.sqrt(sx * sx + sy * sy + SLIP_EPS * SLIP_EPS)
    ratio = magic_formula(surface, s, o) / s
    return sx * ratio, sy * ratio


def slip_angles(vehicle: Vehicle, v: Any, beta: Any, r: Any, delta: Any,
                ops: _Ops | None = None) -> tuple[Any, Any]:
    """Front and rear slip angles ``(alpha_f, alpha_r)`` in rad."""
    o = ops or ops_for(v, beta, r, delta)
    vx = v * o.cos(beta)
    vy = v * o.sin(beta)
    alpha_f = delta - o.atan2(vy + vehicle.lf_m * r, vx)
    alpha_r = -o.atan2(vy - vehicle.lr_m * r, vx)
    return alpha_f, alpha_r


def axle_friction(vehicle: Vehicle, surface: Surface, v: Any, beta: Any, r: Any,
                  delta: Any, lam: Any, ops: _Ops | None = None) -> tuple[AxleFriction, Any, Any]:
    """Friction coefficients of both axles, and the slip angles.

    The front wheel rolls freely (``lam_f = 0``); the rear is driven at ``lam``.
    """
    o = ops or ops_for(v, beta, r, delta, lam)
    alpha_f, alpha_r = slip_angles(vehicle, v, beta, r, delta, o)
    mu_xf, mu_yf = tyre_friction(surface, 0.0, alpha_f, o)   # free-rolling front: no drive slip
    mu_xr, mu_yr = tyre_friction(surface, lam, alpha_r, o)
    return AxleFriction(mu_xf, mu_yf, mu_xr, mu_yr), alpha_f, alpha_r


def static_loads(vehicle: Vehicle) -> tuple[float, float]:
    """Axle loads at rest ``(Fzf, Fzr)`` in N."""
    mg = vehicle.mass_kg * vehicle.gravity_mps2
    L = vehicle.wheelbase_m
    return mg * vehicle.lr_m / L, mg * vehicle.lf_m / L


def loads_from_body_force(vehicle: Vehicle, X: Any) -> tuple[Any, Any]:
    """Axle loads for a total body-x force ``X`` (N): ``(Fzf, Fzr)`` in N."""
    mg = vehicle.mass_kg * vehicle.gravity_mps2
    L = vehicle.wheelbase_m
    h = vehicle.cog_height_m
    return (mg * vehicle.lr_m - h * X) / L, (mg * vehicle.lf_m + h * X) / L


def exact_loads(vehicle: Vehicle, mu: AxleFriction, delta: Any, ops: _Ops | None = None) -> tuple[Any, Any]:
    """Axle loads solving the implicit load transfer exactly (closed form).

    See the module docstring for the derivation.
    """
    o = ops or ops_for(delta, *mu)
    a = mu.mu_xf * o.cos(delta) - mu.mu_yf * o.sin(delta)
    b = mu.mu_xr
    mg = vehicle.mass_kg * vehicle.gravity_mps2
    X = mg * (a * vehicle.lr_m + b * vehicle.lf_m) / (vehicle.wheelbase_m + vehicle.cog_height_m * (a - b))
    return loads_from_body_force(vehicle, X)


def body_force_x(Fxf: Any, Fyf: Any, Fxr: Any, delta: Any, ops: _Ops) -> Any:
    """Total body-x force ``X = Fxf cos(delta) - Fyf sin(delta) + Fxr`` in N."""
    return Fxf * ops.cos(delta) - Fyf * ops.sin(delta) + Fxr


def load_residual(vehicle: Vehicle, surface: Surface, v: Any, beta: Any, r: Any, delta: Any,
                  lam: Any, Fzf: Any, Fzr: Any) -> tuple[Any, Any]:
    """Residuals of the implicit load transfer for given loads (N).

    Zero exactly when ``(Fzf, Fzr)`` are the loads the forces they produce
    imply: the form for solvers that carry the loads as algebraic unknowns.
    """
    o = ops_for(v, beta, r, delta, lam, Fzf, Fzr)
    mu, _, _ = axle_friction(vehicle, surface, v, beta, r, delta, lam, o)
    X = body_force_x(Fzf * mu.mu_xf, Fzf * mu.mu_yf, Fzr * mu.mu_xr, delta, o)
    Fzf_implied, Fzr_implied = loads_from_body_force(vehicle, X)
    return Fzf - Fzf_implied, Fzr - Fzr_implied


def rigid_body(vehicle: Vehicle, v: Any, beta: Any, r: Any, delta: Any,
               Fxf: Any, Fyf: Any, Fxr: Any, Fyr: Any, ops: _Ops) -> tuple[Any, Any, Any]:
    """Full planar single-track equations (Velenis et al.): ``(v', beta', r')``."""
    m = vehicle.mass_kg
    db = delta - beta
    v_dot = (Fxf * ops.cos(db) - Fyf * ops.sin(db) + Fxr * ops.cos(beta) + Fyr * ops.sin(beta)) / m
    beta_dot = (Fxf * ops.sin(db) + Fyf * ops.cos(db) - Fxr * ops.sin(beta) + Fyr * ops.cos(beta)) / (m * v) - r
    r_dot = (vehicle.lf_m * (Fyf * ops.cos(delta) + Fxf * ops.sin(delta)) - vehicle.lr_m * Fyr) / vehicle.yaw_inertia_kgm2
    return v_dot, beta_dot, r_dot


def dynamics(vehicle: Vehicle, surface: Surface, v: Any, beta: Any, r: Any, delta: Any, lam: Any,
             loads: tuple[Any, Any] | None = None) -> Dynamics:
    """Body dynamics of the full nonlinear model.

    Args:
        v, beta, r: speed (m/s), side-slip (rad), yaw rate (rad/s).
        delta, lam: steering (rad) and rear longitudinal slip (-).
        loads: optional ``(Fzf, Fzr)`` in N to use instead of the exact
            load transfer (for solvers with the loads as unknowns; pair with
            :func:`load_residual`).

    Returns:
        :class:`Dynamics` with ``v', beta', r'``, loads, forces and slip angles.
    """
    o = ops_for(v, beta, r, delta, lam, *(loads or ()))
    mu, alpha_f, alpha_r = axle_friction(vehicle, surface, v, beta, r, delta, lam, o)
    Fzf, Fzr = loads if loads is not None else exact_loads(vehicle, mu, delta, o)
    Fxf, Fyf = Fzf * mu.mu_xf, Fzf * mu.mu_yf
    Fxr, Fyr = Fzr * mu.mu_xr, Fzr * mu.mu_yr
    v_dot, beta_dot, r_dot = rigid_body(vehicle, v, beta, r, delta, Fxf, Fyf, Fxr, Fyr, o)
    return Dynamics(v_dot, beta_dot, r_dot, Fzf, Fzr, Fxf, Fyf, Fxr, Fyr, alpha_f, alpha_r)


@dataclass(frozen=True)
class LinearTyre:
    """Linearised tyre stiffnesses about zero slip at the static loads, in N
    per unit slip (per rad for the cornering stiffnesses): the slopes of the
    Magic Formula, ``B C D Fz``, so the linear model matches the full one
    near straight driving."""

    C_front: float   # N/rad, front cornering stiffness
    C_rear: float    # N/rad, rear cornering stiffness
    C_long: float    # N, rear longitudinal slip stiffness


def linear_tyre(vehicle: Vehicle, surface: Surface) -> LinearTyre:
    """Stiffnesses of the linear bicycle model consistent with the Magic Formula."""
    Fzf, Fzr = static_loads(vehicle)
    k = surface.B * surface.C * surface.D
    return LinearTyre(k * Fzf, k * Fzr, k * Fzr)


def linear_dynamics(vehicle: Vehicle, tyre: LinearTyre, v: Any, beta: Any, r: Any,
                    delta: Any, lam: Any) -> tuple[Any, Any, Any]:
    """Bicycle model with linear tyre forces (paper eq. 8): ``(v', beta', r')``.

    ``Fyf = C_f (delta - beta - lf r / v)``, ``Fyr = C_r (lr r / v - beta)``,
    ``Fxr = C_x lam``, inserted in the same rigid-body equations as the full
    model (valid for small ``beta``, ``r``, ``delta``, ``lam``).
    """
    o = ops_for(v, beta, r, delta, lam)
    Fyf = tyre.C_front * (delta - beta - vehicle.lf_m * r / v)
    Fyr = tyre.C_rear * (vehicle.lr_m * r / v - beta)
    Fxr = tyre.C_long * lam
    return rigid_body(vehicle, v, beta, r, delta, 0.0 * Fyf, Fyf, Fxr, Fyr, o)


def kinematics(v: Any, beta: Any, psi: Any) -> tuple[Any, Any]:
    """Paper eq. 1: ``(x', y')`` in m/s."""
    o = ops_for(v, beta, psi)
    return v * o.cos(psi + beta), v * o.sin(psi + beta)


def state_derivative(vehicle: Vehicle, surface: Surface, state: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """Time derivative of full states ``(..., 6)`` under inputs ``(..., 2)``
    (numpy), ordered as :class:`StateIndex`."""
    S, U = StateIndex, InputIndex
    v, beta, psi, r = state[..., S.V], state[..., S.BETA], state[..., S.PSI], state[..., S.R]
    dyn = dynamics(vehicle, surface, v, beta, r, inputs[..., U.DELTA], inputs[..., U.LAM])
    x_dot, y_dot = kinematics(v, beta, psi)
    out = np.empty(np.broadcast_shapes(state.shape, inputs.shape[:-1] + (6,)))
    out[..., S.X] = x_dot
    out[..., S.Y] = y_dot
    out[..., S.PSI] = r
    out[..., S.V] = dyn.v_dot
    out[..., S.BETA] = dyn.beta_dot
    out[..., S.R] = dyn.r_dot
    return out


def casadi_dynamics_function(vehicle: Vehicle, surface: Surface) -> ca.Function:
    """CasADi function ``f(v, beta, r, delta, lam) -> (v', beta', r', Fzf, Fzr)``."""
    v, beta, r, delta, lam = (ca.SX.sym(n) for n in ("v", "beta", "r", "delta", "lam"))
    d = dynamics(vehicle, surface, v, beta, r, delta, lam)
    return ca.Function("single_track", [v, beta, r, delta, lam],
                       [d.v_dot, d.beta_dot, d.r_dot, d.Fzf, d.Fzr],
                       ["v", "beta", "r", "delta", "lam"], ["v_dot", "beta_dot", "r_dot", "Fzf", "Fzr"])


def casadi_state_derivative(vehicle: Vehicle, surface: Surface, state: Any, inputs: Any) -> Any:
    """Time derivative of one full state as a CasADi column (6 x 1), ordered
    as :class:`StateIndex`: the symbolic face of :func:`state_derivative`.

    Args:
        state: CasADi column (6 x 1) ordered as :class:`StateIndex`.
        inputs: CasADi column (2 x 1) ordered as :class:`InputIndex`
            (steering rad, rear slip -).

    The same :func:`dynamics` and :func:`kinematics` as the numpy face, so
    the two agree to rounding (for Jacobians, shooting and compiled steps).
    """
    S, U = StateIndex, InputIndex
    v, beta, psi, r = state[S.V], state[S.BETA], state[S.PSI], state[S.R]
    dyn = dynamics(vehicle, surface, v, beta, r, inputs[U.DELTA], inputs[U.LAM])
    x_dot, y_dot = kinematics(v, beta, psi)
    out: list[Any] = [None] * len(S)
    out[S.X], out[S.Y], out[S.PSI] = x_dot, y_dot, r
    out[S.V], out[S.BETA], out[S.R] = dyn.v_dot, dyn.beta_dot, dyn.r_dot
    return ca.vertcat(*out)
