"""Quasi-steady-state (QSS) lap-time estimate: a sanity figure, not a planner.

The speed limit at each station is the fastest ESM equilibrium on a circle of
the centreline's radius there (:meth:`esm.manifold.Manifold.steady_top_speed`;
straights: the top speed). A forward pass limits acceleration to the model's
traction limit and a backward pass limits deceleration to its braking limit
(:func:`esm.limits.traction_braking_passes` with the limits of
:func:`esm.limits.longitudinal_limits`).
Driving the centreline this way ignores the road width (no racing line) and
the transients; a planner using the whole road can beat it, the minimum-time
OCP must.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from esm.limits import longitudinal_limits, traction_braking_passes
from esm.manifold import Manifold
from planner.road import Road


@dataclass(frozen=True)
class QuasiSteadyProfile:
    """Speed profile along the centreline.

    Attributes:
        s_m: stations, m.
        v_limit_mps: steady-state cornering limit at each station, m/s.
        v_mps: the profile after the traction and braking passes, m/s.
        time_s: time to cover ``[s_m[0], s_m[-1]]``, s.
    """

    s_m: np.ndarray
    v_limit_mps: np.ndarray
    v_mps: np.ndarray
    time_s: float


def max_equilibrium_speed(manifold: Manifold, radius_m: np.ndarray) -> np.ndarray:
    """Fastest equilibrium speed (m/s) on circles of the given |radius|,
    interpolated in log-radius between the built radii; the top speed beyond
    the largest radius, and NaN below the smallest (no equilibrium)."""
    radii, vmax = manifold.steady_top_speed()
    R = np.abs(np.asarray(radius_m, dtype=float))
    with np.errstate(divide="ignore"):
        v = np.interp(np.log(R), np.log(radii), vmax, left=np.nan, right=manifold.vehicle.v_max_mps)
    return np.where(R > radii[-1], manifold.vehicle.v_max_mps, v)


def quasi_steady_profile(road: Road, manifold: Manifold, v0_mps: float, s_end_m: float | None = None,
                         ds_m: float = 0.5) -> QuasiSteadyProfile:
    """QSS speed profile from ``s = 0`` at speed ``v0_mps`` to ``s_end_m``
    (default: the road's finish), with no end-speed constraint."""
    s_end = road.finish_s_m if s_end_m is None else s_end_m
    s = np.linspace(0.0, s_end, int(np.ceil(s_end / ds_m)) + 1)
    kappa = np.abs(road.kappa(s))
    with np.errstate(divide="ignore"):
        radius = np.where(kappa > 1e-9, 1.0 / np.maximum(kappa, 1e-12), np.inf)
    v_lim = max_equilibrium_speed(manifold, radius)
    v_lim = np.where(np.isnan(v_lim), manifold.vehicle.v_min_mps, v_lim)
    v_lim = np.minimum(v_lim, manifold.vehicle.v_max_mps)
    lim = longitudinal_limits(manifold.vehicle, manifold.surface)
    v = traction_braking_passes(s, v_lim, min(v0_mps, v_lim[0]), lim.accel_max_mps2, lim.brake_max_mps2,
                                hold_start=False)
    h = np.diff(s)
    time = float(np.sum(2 * h / (v[1:] + v[:-1])))
    return QuasiSteadyProfile(s, v_lim, v, time)
