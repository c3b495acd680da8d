"""Bounds on the progress the car can still make in the remaining horizon.

Two bounds, both as a distance ``D(s, v, T)`` [m] the car could cover along
the road in ``T`` [s] from station ``s`` [m] at speed ``v`` [m/s]:

* :class:`TopSpeedBound` -- accelerate at the traction limit along the
  centreline up to ``v_max`` (the paper's heuristic; admissible on the
  centreline, exact on a straight at top speed);
* :class:`EnvelopeBound` -- the same, but never faster than a speed envelope
  ``v_env(s)``: the ESM's top steady-state speed on a generous radius (the
  centreline radius, smoothed over a window, plus the usable road width),
  reduced ahead of each corner by the braking limit. This knows that corners
  are slow, so the search stops spending its node budget on branches that
  arrive too fast, at the price of admissibility (an augmentation).

The envelope bound is tabulated once per road on a grid of ``(s, v)`` for
every remaining number of primitives, and looked up bilinearly.
"""
from __future__ import annotations

import numpy as np

from esm.limits import DriftBraking, braking_pass
from esm.manifold import Manifold
from planner.road import OPEN_EXTENSION_M, Road


def top_speed_distance_m(v0: np.ndarray, t_s, a_mps2: float, v_max: float) -> np.ndarray:
    """Distance [m] covered in ``t_s`` [s] from ``v0`` [m/s] accelerating at
    ``a_mps2`` up to ``v_max`` [m/s], then holding it."""
    v0 = np.minimum(v0, v_max)
    t_acc = np.minimum(t_s, (v_max - v0) / a_mps2)
    return v0 * t_acc + 0.5 * a_mps2 * t_acc ** 2 + v_max * (t_s - t_acc)


class TopSpeedBound:
    """The paper's bound: full acceleration up to ``v_max`` along the centreline."""

    def __init__(self, accel_mps2: float, v_max_mps: float, duration_s: float):
        self.a, self.v_max, self.Ts = accel_mps2, v_max_mps, duration_s

    def distance(self, s_m: np.ndarray, v_mps: np.ndarray, k_rem: int) -> np.ndarray:
        """Bound [m] with ``k_rem`` primitives to go."""
        return top_speed_distance_m(np.asarray(v_mps, dtype=float), k_rem * self.Ts, self.a, self.v_max)


def straight_braking_friction(surface, lam_brake: float) -> float:
    """``|mu_x|`` [-] of the tyre at the straight-line braking slip ``lam_brake`` (no slip angle)."""
    from esm.model import tyre_friction
    return float(-tyre_friction(surface, np.float64(lam_brake), np.float64(0.0))[0])


def rear_braking_share(surface, lam_brake: float, mu_y: np.ndarray, mu_x: float | None = None) -> np.ndarray:
    """Share [-] of the straight-line braking a tyre can keep while it also
    carries the lateral friction ``mu_y`` [-]: the friction circle of the
    isotropic Magic Formula leaves ``sqrt(D^2 - mu_y^2)`` for braking, against
    the ``mu_x`` that straight-line braking uses at its slip ``lam_brake``
    (:func:`esm.limits.longitudinal_limits`), at most 1. Where braking is
    limited by the slip bound (gravel: the friction still rises there) the
    share stays 1 until the circle binds; where the braking slip sits at the
    tyre's peak (snow) it falls as ``sqrt(1 - (mu_y / D)^2)``. ``mu_x`` may
    be given (:func:`straight_braking_friction`) to save computing it again."""
    if mu_x is None:
        mu_x = straight_braking_friction(surface, lam_brake)
    left = np.sqrt(np.maximum(surface.D ** 2 - np.asarray(mu_y, dtype=float) ** 2, 0.0))
    return np.minimum(left / max(mu_x, 1e-12), 1.0)


def _combined_braking_pass(v_cap_mps, ds_m, brake_mps2, kappa_1pm, surface, lam_brake, g_mps2,
                           drift: DriftBraking | None = None):
    """Backward braking pass: at station ``i`` the deceleration ``brake_mps2``
    [m/s^2] is scaled by :func:`rear_braking_share` of the lateral friction
    ``v^2 kappa / g`` the car needs there at the speed it must reach
    (``lam_brake`` None: not scaled). With ``drift``
    (:class:`esm.limits.DriftBraking`) the deceleration is at least the
    quasi-steady braking drift's at that lateral acceleration ``v^2 kappa``.
    ``ds_m``: the distance driven from one station to the next [m], one
    number or one per step."""
    v = np.array(v_cap_mps, dtype=float)
    h = np.broadcast_to(np.asarray(ds_m, dtype=float), (max(len(v) - 1, 0),))
    mu_x = straight_braking_friction(surface, lam_brake) if lam_brake is not None else None
    for i in range(len(v) - 2, -1, -1):
        b = brake_mps2
        a_lat = v[i + 1] ** 2 * kappa_1pm[i]
        if kappa_1pm[i] > 0 and lam_brake is not None:
            b = brake_mps2 * float(rear_braking_share(surface, lam_brake, a_lat / g_mps2, mu_x))
        if drift is not None and kappa_1pm[i] > 0:
            b = max(b, float(drift.at(a_lat)))
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2.0 * b * h[i]))
    return v


def line_geometry(road: Road, s_line_m: np.ndarray, d_line_m: np.ndarray,
                  s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Curvature [1/m] of a line along ``road`` (lateral offsets ``d_line_m``
    [m] at the stations ``s_line_m`` [m], as :func:`planner.road.racing_line.road_line`
    gives them) and its progress along the centreline per metre driven on
    it [-], both at the (unwrapped) stations ``s_m`` [m]. On an open road,
    beyond the line's ends, the centreline's (curvature, and 1)."""
    x, y = road.to_cartesian(s_line_m, d_line_m)
    x, y, sl = np.asarray(x, dtype=float), np.asarray(y, dtype=float), np.asarray(s_line_m, dtype=float)
    if road.closed:
        x, y, sl = np.append(x, x[0]), np.append(y, y[0]), np.append(sl, road.length_m)
    dx, dy = np.diff(x), np.diff(y)
    dl = np.maximum(np.hypot(dx, dy), 1e-9)
    gain_seg = np.diff(sl) / dl                         # centreline metres per line metre, per segment
    phi = np.unwrap(np.arctan2(dy, dx))
    kap_pt = np.diff(phi) / (0.5 * (dl[1:] + dl[:-1]))  # at the inner points
    s_seg = 0.5 * (sl[1:] + sl[:-1])
    s_pt = sl[1:-1]
    if road.closed:
        L = road.length_m
        sw = np.mod(s_m, L)
        kap = np.interp(sw, s_pt, kap_pt, period=L)
        gain = np.interp(sw, s_seg, gain_seg, period=L)
        return kap, gain
    inside = (s_m >= sl[0]) & (s_m <= sl[-1])
    kap = np.where(inside, np.interp(s_m, s_pt, kap_pt), road.kappa(road.wrap_s(s_m)))
    gain = np.where(inside, np.interp(s_m, s_seg, gain_seg), 1.0)
    return kap, gain


class EnvelopeBound:
    """Acceleration-limited progress under a corner-speed envelope.

    Args:
        road: the road.
        manifold: the ESM (top steady speed per radius).
        accel_mps2, brake_mps2: longitudinal limits [m/s^2] (brake positive).
        v_max_mps: top speed [m/s].
        car_width_m: footprint width [m] (subtracted from the usable width).
        duration_s: primitive duration [s]; k_max: horizon in primitives.
        window_m: window over which |curvature| is averaged [m].
        width_share: share of the usable road width added to the radius.
        beta_max_rad: corner speeds from the equilibria with |beta| up to this [rad].
        ds_m, dv_mps: table spacing; dt_s: integration step of the table.
        drift_braking: a :class:`esm.limits.DriftBraking` table: into a
            curve the braking pass slows at least as fast as the car's
            quasi-steady braking drift at the lateral acceleration the
            envelope's radius asks for (None: the rear axle's braking alone).
        line: ``(s_m, d_m)`` of a smooth racing line (stations and lateral
            offsets [m]); with it the corner radius is the larger of the
            line's own (smoothed over the window) and the centreline's plus
            the usable width, the braking distances are the line's, and the
            car advances along the centreline at its speed times the line's
            centreline progress per metre (:func:`line_geometry`): looser
            than the centreline bound on kinks, which the line straightens,
            and on the inside of corners, where a metre driven gains more
            than a metre of centreline.
    """

    def __init__(self, road: Road, manifold: Manifold, accel_mps2: float, brake_mps2: float,
                 v_max_mps: float, car_width_m: float, duration_s: float, k_max: int,
                 window_m: float = 20.0, width_share: float = 1.0, beta_max_rad: float = np.inf, ds_m: float = 1.0,
                 dv_mps: float = 0.5, dt_s: float = 0.05, lam_brake: float | None = None,
                 line: tuple[np.ndarray, np.ndarray] | None = None, drift_braking: DriftBraking | None = None):
        self.road, self.Ts, self.v_max = road, duration_s, v_max_mps
        L = road.length_m
        if road.closed:
            s = np.arange(-L, 2 * L + ds_m, ds_m)        # three laps: wrap-safe passes
        else:
            s = np.arange(-OPEN_EXTENSION_M, L + OPEN_EXTENSION_M + ds_m, ds_m)
        sw = road.wrap_s(s)
        n = max(1, int(round(window_m / ds_m)))
        kern = np.ones(2 * n + 1) / (2 * n + 1)

        def smoothed_radius(kappa: np.ndarray) -> np.ndarray:
            ksm = np.convolve(np.pad(np.abs(kappa), n, mode="edge"), kern, mode="valid")
            with np.errstate(divide="ignore"):
                return np.where(ksm > 1e-9, 1.0 / np.maximum(ksm, 1e-9), np.inf)

        width = road.w_left(sw) + road.w_right(sw)
        usable = np.maximum(width - car_width_m, 0.0)
        R_eff = smoothed_radius(road.kappa(sw)) + width_share * usable
        gain = np.ones(len(s))
        if line is not None:
            kap_line, gain = line_geometry(road, line[0], line[1], s)
            R_eff = np.maximum(R_eff, smoothed_radius(kap_line))
        radii, vtop = manifold.steady_top_speed(beta_max_rad)
        # Beyond the largest radius: constant lateral acceleration of the last one.
        a_lat = vtop[-1] ** 2 / radii[-1]
        v_cap = np.where(R_eff <= radii[-1], np.interp(R_eff, radii, vtop),
                         np.sqrt(a_lat * np.minimum(R_eff, 1e9)))
        v_cap = np.minimum(v_cap, v_max_mps)
        # Backward pass: braking limit ahead of slow corners (over the
        # distance driven between stations: on the line, ds / gain).
        step = ds_m if line is None else ds_m / np.maximum(0.5 * (gain[1:] + gain[:-1]), 1e-3)
        if lam_brake is not None or drift_braking is not None:
            v_env = _combined_braking_pass(v_cap, step, brake_mps2, 1.0 / R_eff, manifold.surface,
                                           lam_brake, manifold.vehicle.gravity_mps2, drift_braking)
        else:
            v_env = braking_pass(v_cap, step, brake_mps2)
        self._s = s
        #: Corner-speed cap [m/s] at the table stations, before the braking pass.
        self.v_cap = v_cap
        self.v_env = v_env
        # Tabulate D(s, v, k) by integrating the bounded motion.
        v_grid = np.arange(0.0, v_max_mps + dv_mps, dv_mps)
        self._v = v_grid
        S0, V0 = np.meshgrid(s, v_grid, indexing="ij")
        pos = S0.copy()
        u = np.minimum(V0, np.interp(pos, s, v_env))
        steps = int(round(duration_s / dt_s))
        table = np.zeros((k_max + 1,) + S0.shape)
        for k in range(1, k_max + 1):
            for _ in range(steps):
                cap = np.interp(pos, s, v_env, right=v_max_mps)
                u_new = np.minimum(u + accel_mps2 * dt_s, cap)
                rate = 1.0 if line is None else np.interp(pos, s, gain, right=1.0)
                pos = pos + 0.5 * (u + u_new) * dt_s * rate
                u = np.minimum(u_new, np.interp(pos, s, v_env, right=v_max_mps))
            table[k] = pos - S0
        self._table = table
        self._s0, self._ds, self._dv = s[0], ds_m, dv_mps

    def _table_s(self, s_m: np.ndarray) -> np.ndarray:
        """Stations [m] as the table is looked up: modulo the lap on a closed
        road (the table spans the laps before and after, so it holds them)."""
        s = np.asarray(s_m, dtype=float)
        return np.mod(s, self.road.length_m) if self.road.closed else s

    def envelope_mps(self, s_m: np.ndarray) -> np.ndarray:
        """The braking envelope [m/s] at the stations ``s_m`` [m] (unwrapped
        ok), interpolated linearly in the table."""
        return np.interp(self._table_s(s_m), self._s, self.v_env)

    def overspeed_mps(self, s_m: np.ndarray, v_mps: np.ndarray) -> np.ndarray:
        """Speed [m/s] above the braking envelope at the stations ``s_m``:
        what even full braking cannot shed before the next corner's cap."""
        return np.maximum(0.0, np.asarray(v_mps, dtype=float) - self.envelope_mps(s_m))

    def distance(self, s_m: np.ndarray, v_mps: np.ndarray, k_rem: int) -> np.ndarray:
        """Bound [m] from stations ``s_m`` (unwrapped ok) at speeds ``v_mps``
        with ``k_rem`` primitives to go (bilinear in the table)."""
        s = self._table_s(s_m)
        t = self._table[k_rem]
        fs = np.clip((s - self._s0) / self._ds, 0.0, t.shape[0] - 1.000001)
        fv = np.clip(np.asarray(v_mps, dtype=float) / self._dv, 0.0, t.shape[1] - 1.000001)
        i = fs.astype(np.intp); j = fv.astype(np.intp)
        a = fs - i; b = fv - j
        return ((t[i, j] * (1 - a) + t[i + 1, j] * a) * (1 - b)
                + (t[i, j + 1] * (1 - a) + t[i + 1, j + 1] * a) * b)
