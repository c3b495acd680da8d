"""Steady-state cornering equilibria of the single-track model (MODEL.md section 2).

For a circle of signed radius ``R`` (positive = left) an equilibrium is
``(v, beta, r, delta, lam)`` with ``v' = beta' = r' = 0`` and ``r = v / R``.
For each radius the equilibria form a one-parameter family, parameterised
here by the side-slip ``beta``: for given ``(beta, R)`` the three unknowns
``(v, delta, lam)`` solve three equations. They are found with CasADi's
Newton rootfinder, warm-started by continuation along ``beta`` from near
straight running (``beta`` ~ 0) towards deep drift, on the branch where
``beta * r < 0`` (the low-speed ``beta * r > 0`` branch is dropped, paper
rule ii). Points outside the vehicle's input and speed bounds are stepped
through (continuation needs them) but not kept.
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


def solve_equilibria(vehicle: Vehicle, surface: Surface, settings: BuildSettings,
                     progress: Callable[[int, int], None] | None = None) -> EquilibriumSet:
    """Solve the ESM equilibria for every radius of ``settings``.

    Args:
        progress: optional callback ``progress(done_radii, total_radii)``.

    Returns:
        The equilibria within the vehicle's bounds, with failures and the
        reason each branch ended.
    """
    g = _residual_function(vehicle, surface)
    rf = ca.rootfinder("steady_newton", "newton", g,
                       {"error_on_fail": False, "abstol": 1e-13, "max_iter": 40})
    cols: dict[str, list[float]] = {k: [] for k in ("R", "v", "beta", "delta", "lam")}
    failures: list[tuple[float, float]] = []
    stops: list[tuple[float, float, str]] = []
    radii = settings.radii()
    tol = settings.residual_tol
    for i, R in enumerate(radii):
        sign = -1.0 if R > 0 else 1.0          # drifting branch: beta * r < 0
        z = _start_guess(vehicle, surface, R)
        beta = sign * 0.5 * settings.beta_step_rad
        step = settings.beta_step_rad
        reason = "reached beta limit"
        while abs(beta) <= settings.beta_limit_rad:
            # try the step, halving it up to four times before giving up
            for attempt in range(5):
                zz = np.array(rf(z, [beta, R])).ravel()
                res = float(np.max(np.abs(np.array(g(zz, [beta, R])).ravel())))
                if np.all(np.isfinite(zz)) and res <= tol and zz[0] > 0.2:
                    break
                if attempt == 4:
                    zz = None
                    break
                beta -= sign * step / 2 ** (attempt + 1)
            if zz is None:
                failures.append((float(R), float(beta)))
                reason = "Newton failed (no converged solution after 4 step halvings)"
                break
            z = zz
            v, delta, lam = z
            if (vehicle.v_min_mps <= v <= vehicle.v_max_mps and abs(delta) <= vehicle.delta_max_rad
                    and vehicle.lam_min <= lam <= vehicle.lam_max):
                for k, val in zip(("R", "v", "beta", "delta", "lam"), (R, v, beta, delta, lam)):
                    cols[k].append(float(val))
            if abs(delta) > 1.4 or lam > vehicle.lam_max + 1.0 or lam < -0.9 or v > 3 * vehicle.v_max_mps:
                reason = "left the region the inputs can reach"
                break
            beta += sign * step
        stops.append((float(R), float(beta), reason))
        if progress is not None:
            progress(i + 1, len(radii))
    arr = {k: np.asarray(v, dtype=float) for k, v in cols.items()}
    r = arr["v"] / arr["R"] if len(arr["R"]) else np.zeros(0)
    d = dynamics(vehicle, surface, arr["v"], arr["beta"], r, arr["delta"], arr["lam"])
    residual = scaled_residual(vehicle, surface, arr["R"], arr["v"], arr["beta"], arr["delta"], arr["lam"]) \
        if len(arr["R"]) else np.zeros(0)
    log.info("solved %d equilibria on %d radii, %d failed points", len(arr["R"]), len(radii), len(failures))
    return EquilibriumSet(arr["R"], arr["v"], arr["beta"], r, arr["delta"], arr["lam"],
                          np.asarray(d.Fzf, dtype=float), np.asarray(d.Fzr, dtype=float), residual,
                          failures, stops)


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
