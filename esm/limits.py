"""Longitudinal acceleration limits of the car on a surface, from the model.

Rear-wheel drive and rear-only braking (the front wheel rolls freely, as in
the paper), so both limits come from the rear tyre with the exact load
transfer: accelerating moves load to the rear, braking moves it off it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from esm.model import dynamics
from esm.params import Surface, Vehicle


@dataclass(frozen=True)
class LongitudinalLimits:
    """Straight-line limits (beta = r = delta = 0).

    Attributes:
        accel_max_mps2: largest forward acceleration, m/s^2.
        brake_max_mps2: largest deceleration, m/s^2 (a positive number).
        lam_accel: rear slip giving ``accel_max_mps2``.
        lam_brake: rear slip giving ``brake_max_mps2``.
    """

    accel_max_mps2: float
    brake_max_mps2: float
    lam_accel: float
    lam_brake: float


def longitudinal_limits(vehicle: Vehicle, surface: Surface, samples: int = 4001) -> LongitudinalLimits:
    """Scan the rear slip over its bounds on the straight and return the extremes."""
    lam = np.linspace(vehicle.lam_min, vehicle.lam_max, samples)
    zeros = np.zeros_like(lam)
    v = np.full_like(lam, 0.5 * (vehicle.v_min_mps + vehicle.v_max_mps))
    a = dynamics(vehicle, surface, v, zeros, zeros, zeros, lam).v_dot
    i_max, i_min = int(np.argmax(a)), int(np.argmin(a))
    return LongitudinalLimits(float(a[i_max]), float(-a[i_min]), float(lam[i_max]), float(lam[i_min]))


def sliding_brake_limit(vehicle: Vehicle, surface: Surface, beta_max_rad: float = 1.4,
                        samples: tuple[int, int, int] = (57, 25, 41)) -> float:
    """Largest deceleration (m/s^2, positive) of the car sliding sideways:
    the minimum of ``v_dot`` over side-slips ``|beta| <= beta_max_rad`` [rad],
    the steering range and the rear-slip range, at zero yaw rate (a grid
    scan of ``samples`` points in beta, delta and lambda).

    On a low-grip surface a rear-wheel-drive car brakes with its rear axle
    only when straight (:func:`longitudinal_limits`), but with both axles'
    side forces when it slides: on the reference car on gravel 5.8 against
    2.4 m/s^2. A drifting lap brakes between the two.
    """
    b, d, lam = np.meshgrid(np.linspace(-beta_max_rad, beta_max_rad, samples[0]),
                            np.linspace(-vehicle.delta_max_rad, vehicle.delta_max_rad, samples[1]),
                            np.linspace(vehicle.lam_min, vehicle.lam_max, samples[2]), indexing="ij")
    v = np.full_like(b, 0.5 * (vehicle.v_min_mps + vehicle.v_max_mps))
    a = dynamics(vehicle, surface, v, b, np.zeros_like(b), d, lam).v_dot
    return float(max(-np.min(a), 0.0))


def traction_pass(v_limit_mps: np.ndarray, step_m, accel_mps2: float) -> np.ndarray:
    """Forward pass: the fastest profile (m/s) under the cap ``v_limit_mps``
    that speeds up by at most ``accel_mps2`` (positive) from one station to
    the next, the first speed kept as given.

    ``step_m``: distance between consecutive stations (m), one per interval
    or a single number for evenly spaced stations.
    """
    v = np.array(v_limit_mps, dtype=float)
    h = np.broadcast_to(np.asarray(step_m, dtype=float), (max(len(v) - 1, 0),))
    for i in range(1, len(v)):
        v[i] = min(v[i], np.sqrt(v[i - 1] ** 2 + 2.0 * accel_mps2 * h[i - 1]))
    return v


def braking_pass(v_limit_mps: np.ndarray, step_m, brake_mps2: float, *, hold_start: bool = False) -> np.ndarray:
    """Backward pass: the fastest profile (m/s) under the cap ``v_limit_mps``
    that slows down by at most ``brake_mps2`` (positive) from one station to
    the next, i.e. ``v[i] <= sqrt(v[i+1]^2 + 2 b h_i)``; the last speed kept.
    With ``hold_start`` the first speed is kept too.

    ``step_m`` as for :func:`traction_pass`.
    """
    v = np.array(v_limit_mps, dtype=float)
    h = np.broadcast_to(np.asarray(step_m, dtype=float), (max(len(v) - 1, 0),))
    stop = 0 if hold_start else -1
    for i in range(len(v) - 2, stop, -1):
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2.0 * brake_mps2 * h[i]))
    return v


def traction_braking_passes(s_m: np.ndarray, v_limit_mps: np.ndarray, v_start_mps: float,
                            accel_mps2: float, brake_mps2: float, *, hold_start: bool) -> np.ndarray:
    """Fastest speed profile (m/s) under a speed cap along increasing stations.

    Starts at ``v_start_mps``, then a forward pass limits speeding up to
    ``accel_mps2`` and a backward pass limits slowing down to ``brake_mps2``
    (both positive; :func:`traction_pass`, :func:`braking_pass`). With
    ``hold_start`` the start speed is kept as given (it is the car's state);
    otherwise the backward pass may lower it too.
    """
    v = np.array(v_limit_mps, dtype=float)
    v[0] = v_start_mps
    h = np.diff(np.asarray(s_m, dtype=float))
    return braking_pass(traction_pass(v, h, accel_mps2), h, brake_mps2, hold_start=hold_start)
