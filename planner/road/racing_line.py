"""A smooth line within the road: least squared second differences.

The line's points are ``c(s_i) + n_i normal(s_i)``, ``c`` the centreline at
stations ``s_i``, ``n_i`` the lateral offsets (positive left). It minimises
the sum of the squared second differences of those points. A second
difference is the line's curvature times the square of its local station
spacing, so the objective trades curvature against length: through a long
arc the line keeps to the inside (on a circle of radius ``rho`` the term is
``rho dtheta^2``), into and out of it it straightens. The offsets stay in
the bounds ``lo_i <= n_i <= hi_i``. It is a convex QP in the offsets,
solved by OSQP through ``casadi.conic`` (a bounded least squares: SciPy's
``lsq_linear`` took 25 s on Norisring, OSQP 0.15 s).

Two users: the planner's line guidance (:func:`road_line`, the whole road,
closed into a loop on a closed road) and the OCP's first guess
(:func:`ocp.guess.racing_line`, from the problem's start, with the start's
offset fixed and obstacles as bounds), both through :class:`SmoothLineQP`.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp

from planner.road.obstacles import station_range



def _sparse_dm(m: sp.spmatrix) -> ca.DM:
    m = sp.csc_matrix(m)
    m.sum_duplicates()
    m.sort_indices()
    return ca.DM(ca.Sparsity(m.shape[0], m.shape[1], m.indptr.tolist(), m.indices.tolist()), m.data)


class SmoothLineQP:
    """The line's QP on one road's stations (module doc), built once and
    solved for any bounds (a second solve starts from the first's answer).

    Args:
        cx_m, cy_m: (m,) centreline points at the stations [m].
        theta_rad: (m,) centreline heading there [rad].
        closed: the stations go once round a loop (the last is followed by
            the first again, not repeated): the second differences wrap.
    """

    def __init__(self, cx_m: np.ndarray, cy_m: np.ndarray, theta_rad: np.ndarray, closed: bool = False):
        m = len(cx_m)
        if closed:
            i = np.arange(m)
            D = sp.csr_matrix((np.tile([1.0, -2.0, 1.0], m),
                               (np.repeat(i, 3), np.column_stack([i, (i + 1) % m, (i + 2) % m]).ravel())),
                              shape=(m, m))
        else:
            D = sp.diags([np.ones(m - 2), -2.0 * np.ones(m - 2), np.ones(m - 2)], [0, 1, 2], shape=(m - 2, m))
        A = sp.vstack([D @ sp.diags(-np.sin(theta_rad)), D @ sp.diags(np.cos(theta_rad))]).tocsr()
        b = np.concatenate([D @ cx_m, D @ cy_m])
        self._H = _sparse_dm((A.T @ A).tocsc())
        self._g = A.T @ b
        self._qp = ca.conic("racing_line", "osqp", {"h": self._H.sparsity(), "a": ca.Sparsity(0, m)},
                            {"print_time": False, "error_on_fail": False,
                             "osqp": {"verbose": False, "eps_abs": 1e-4, "eps_rel": 1e-4, "max_iter": 20000,
                                      "polish": True}})

    def offsets(self, lo_m: np.ndarray, hi_m: np.ndarray) -> np.ndarray:
        """(m,) offsets [m] of the line within ``lo_m <= n <= hi_m`` (equal bounds fix one)."""
        sol = self._qp(h=self._H, g=self._g, lbx=lo_m, ubx=hi_m)
        return np.clip(np.asarray(sol["x"], dtype=float).ravel(), lo_m, hi_m)


def road_line(road, half_width_m: float, ds_m: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """The smooth line of a whole road, ``half_width_m`` [m] inside each
    edge (half the car's width plus a margin), at stations about ``ds_m``
    [m] apart: on a closed road once round the lap, closed into a loop; on
    an open road from its start to its finish, the ends free. Where the
    road is narrower than ``2 half_width_m`` the line runs down its middle.

    Returns:
        ``(s_m, d_m)``: stations and lateral offsets [m].
    """
    length = road.length_m if road.closed else road.finish_s_m
    n = max(3, int(round(length / ds_m)))
    s = np.linspace(0.0, length, n, endpoint=not road.closed)
    wl, wr = road.w_left(s), road.w_right(s)
    hi = wl - half_width_m
    lo = -wr + half_width_m
    tight = lo > hi                      # narrower than 2 half_width_m: the line keeps to the middle there
    lo[tight] = hi[tight] = 0.5 * (wl[tight] - wr[tight])
    cx, cy = road.to_cartesian(s, np.zeros_like(s))
    qp = SmoothLineQP(np.asarray(cx, dtype=float), np.asarray(cy, dtype=float),
                      np.asarray(road.theta(s), dtype=float), closed=road.closed)
    return s, qp.offsets(lo, hi)


def clear_of_obstacles(road, s_m: np.ndarray, reach_m: float) -> np.ndarray:
    """(n,) True at the stations ``s_m`` [m] that lie more than ``reach_m``
    [m] before and after every obstacle of ``road`` (its station range,
    :func:`planner.road.obstacles.station_range`; wrapped round a closed
    road): the line knows nothing of obstacles, so near one it should say
    nothing. All True on a road without obstacles."""
    s_m = np.asarray(s_m, dtype=float)
    clear = np.ones(s_m.shape, dtype=bool)
    L = road.length_m
    for o in getattr(road, "obstacles", ()) or ():
        lo, hi = station_range(o, road)
        if road.closed:
            span = (hi - lo) % L
            after_lo = np.mod(s_m - (lo - reach_m), L)      # distance past the window's start
            clear &= after_lo > span + 2.0 * reach_m
        else:
            clear &= (s_m < lo - reach_m) | (s_m > hi + reach_m)
    return clear
