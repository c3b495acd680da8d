"""Longitudinal acceleration limits of the car on a surface, from the model.

Rear-wheel drive and rear-only braking (the front wheel rolls freely, as in
the paper), so both limits come from the rear tyre with the exact load
transfer: accelerating moves load to the rear, braking moves it off it.
A car sliding round a curve brakes with both axles' side forces as well:
:func:`drift_braking` tabulates those quasi-steady braking drifts.
"""
from __future__ import annotations

import functools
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


@dataclass(frozen=True)
class DriftBraking:
    """Quasi-steady braking drifts: the largest deceleration the car holds
    on a curve while its side-slip and yaw rate stay put, by lateral
    acceleration.

    At a lateral acceleration ``a`` [m/s^2] and speed ``v`` the path's
    course turns at ``a / v``; with ``beta_dot = 0`` that is the yaw rate,
    and ``r_dot = 0`` keeps it. Of the inputs ``(delta, lam)`` in the box
    that solve both, for side-slips ``|beta| <= beta_max_rad``, the one that
    slows the car most gives :attr:`brake_mps2`. A straight car brakes with
    its rear axle alone (:func:`longitudinal_limits`); a car sliding round a
    curve also brakes with both axles' side forces, on gravel at 4-5.6 m/s^2
    against 2.4 (see :func:`drift_braking`).

    Attributes:
        a_lat_mps2: (N,) lateral accelerations of the table [m/s^2], from 0, evenly spaced.
        brake_mps2: (N,) the largest quasi-steady deceleration [m/s^2] (positive),
            the least over the speeds of the table; 0 where no quasi-steady
            state exists at some speed.
        beta_rad, delta_rad, lam: (N,) the state and inputs giving it at the
            first speed (a left turn; a right turn mirrors beta and delta).
        speeds_mps: the speeds it was solved at [m/s].
    """

    a_lat_mps2: np.ndarray
    brake_mps2: np.ndarray
    beta_rad: np.ndarray
    delta_rad: np.ndarray
    lam: np.ndarray
    speeds_mps: tuple[float, ...]

    def at(self, a_lat_mps2) -> np.ndarray:
        """Deceleration [m/s^2] at lateral accelerations ``a_lat_mps2``
        (either sign): the lesser of the two neighbouring table entries, so
        that no value between the grid points is read above both; 0 beyond
        the table."""
        a = np.abs(np.asarray(a_lat_mps2, dtype=float))
        da = self.a_lat_mps2[1] - self.a_lat_mps2[0]
        n = len(self.a_lat_mps2)
        f = a / da
        f = np.where(np.abs(f - np.round(f)) < 1e-9, np.round(f), f)     # on a grid point: that entry
        lo = np.clip(np.floor(f).astype(np.intp), 0, n - 1)
        hi = np.clip(np.ceil(f).astype(np.intp), 0, n - 1)
        out = np.minimum(self.brake_mps2[lo], self.brake_mps2[hi])
        return np.where(f > n - 1 + 1e-9, 0.0, out)


def _quasi_steady_inputs(vehicle: Vehicle, surface: Surface, v: float, r: np.ndarray, beta: np.ndarray,
                         delta0: np.ndarray, lam0: np.ndarray, iterations: int = 30):
    """Newton's method, vectorised: the ``(delta, lam)`` in the input box
    with ``beta_dot = r_dot = 0`` at ``(v, beta, r)``, from each start
    ``(delta0, lam0)``. Returns ``delta, lam, ok`` (ok: converged inside the box)."""
    d, lam = np.array(delta0, dtype=float), np.array(lam0, dtype=float)
    lo = np.array([-vehicle.delta_max_rad, vehicle.lam_min])
    hi = np.array([vehicle.delta_max_rad, vehicle.lam_max])
    vv = np.full_like(beta, v)

    def residual(d_, l_):
        dyn = dynamics(vehicle, surface, vv, beta, r, d_, l_)
        return dyn.beta_dot, dyn.r_dot

    eps = 1e-7
    for _ in range(iterations):
        f1, f2 = residual(d, lam)
        a1, a2 = residual(d + eps, lam)
        b1, b2 = residual(d, lam + eps)
        j11, j21 = (a1 - f1) / eps, (a2 - f2) / eps
        j12, j22 = (b1 - f1) / eps, (b2 - f2) / eps
        det = j11 * j22 - j12 * j21
        det = np.where(np.abs(det) < 1e-12, 1e-12, det)
        step_d = (j22 * f1 - j12 * f2) / det
        step_l = (-j21 * f1 + j11 * f2) / det
        d = np.clip(d - np.clip(step_d, -0.2, 0.2), lo[0], hi[0])
        lam = np.clip(lam - np.clip(step_l, -0.5, 0.5), lo[1], hi[1])
    f1, f2 = residual(d, lam)
    ok = (np.abs(f1) < 1e-8) & (np.abs(f2) < 1e-7)
    return d, lam, ok


def drift_braking(vehicle: Vehicle, surface: Surface, beta_max_rad: float = 1.0, da_mps2: float = 0.2,
                  speeds_mps: tuple[float, ...] = (12.0, 24.0), n_beta: int = 41) -> DriftBraking:
    """The :class:`DriftBraking` table of the car on the surface.

    For each lateral acceleration on a grid of step ``da_mps2`` [m/s^2] up to
    the friction limit ``D g``, and each speed of ``speeds_mps`` [m/s], the
    quasi-steady states on ``n_beta`` side-slips in ``[-beta_max_rad,
    beta_max_rad]`` are solved for their inputs (Newton's method from six
    starts in the input box; only converged solutions inside the box count),
    and the largest deceleration among them is kept. The table holds the
    least over the speeds (the model has no drag, so it hardly depends on
    the speed). At zero lateral acceleration it is the straight-line braking
    limit, found as the state with ``beta = 0``. Deterministic; a few
    seconds on one core, so a planner builds it only where it is asked for.
    """
    g = vehicle.gravity_mps2
    a_grid = np.arange(0.0, surface.D * g + 1e-9, da_mps2)
    betas = np.linspace(-beta_max_rad, beta_max_rad, n_beta)
    starts = [(d0, l0) for d0 in (0.0, 0.3) for l0 in (vehicle.lam_min, 0.2, 1.0)]
    A, Bt, S = np.meshgrid(a_grid, betas, np.arange(len(starts)), indexing="ij")
    d0 = np.array([s[0] for s in starts])[S]
    l0 = np.array([s[1] for s in starts])[S]
    n_a = len(a_grid)
    rows = np.arange(n_a)
    best = np.full(n_a, np.inf)
    first = None                  # (beta, delta, lam) of each entry at the first speed
    for v in speeds_mps:
        r = A / v
        d, lam, ok = _quasi_steady_inputs(vehicle, surface, float(v), r.ravel(), Bt.ravel(), d0.ravel(), l0.ravel())
        vdot = dynamics(vehicle, surface, np.full(d.shape, float(v)), Bt.ravel(), r.ravel(), d, lam).v_dot
        decel = np.where(ok, -vdot, -np.inf).reshape(n_a, -1)      # per entry: every side-slip and start
        k = np.argmax(decel, axis=1)
        if first is None:
            first = tuple(x.reshape(n_a, -1)[rows, k] for x in (Bt, d, lam))
        best = np.minimum(best, np.maximum(decel[rows, k], 0.0))
    return DriftBraking(a_grid, best, *first, tuple(float(v) for v in speeds_mps))


@functools.lru_cache(maxsize=16)
def drift_braking_cached(vehicle: Vehicle, surface: Surface, beta_max_rad: float = 1.0) -> DriftBraking:
    """:func:`drift_braking` with its defaults, solved once per car, surface
    and side-slip bound in a process (the table is never changed; a planner
    per friction scale, or a sweep worker's next drive, takes it again)."""
    return drift_braking(vehicle, surface, beta_max_rad=beta_max_rad)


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
