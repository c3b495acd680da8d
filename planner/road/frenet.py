"""The road's centreline as a Frenet frame: the :class:`Road` class.

A :class:`Road` is a centreline parametrised by arc length ``s`` [m] with a
left and a right width [m] (MODEL.md section 3). Lateral offset ``d`` [m] is
positive to the left of the direction of travel; heading ``theta`` [rad] is
measured from the x axis, counter-clockwise; curvature ``kappa`` [1/m] is
positive in left turns.

Representation: the centreline is sampled at nodes at most
:data:`NODE_SPACING_M` apart (uniform within runs; segment tracks put a node
on every junction) holding position, heading and curvature; between nodes
``x(s)`` and ``y(s)`` are cubic Hermite polynomials with slopes
``(cos theta_i, sin theta_i)``; ``theta(s)`` is the direction of their
tangent and the normal along which ``d`` is measured is perpendicular to it;
``kappa(s)`` is linear between the node values. The same interpolant serves
``(s, d) -> (x, y)`` and the projection ``(x, y) -> (s, d)`` (a nearby node
from a lookup grid, then Newton steps on ``(p - c(s)) . c'(s) = 0``), so the
round trip is exact to the Newton tolerance (about 1e-12 m in practice), far
below the 1 mm the planner needs. The projection returns the nearest foot
point; a hint only settles near-ties and, where the road crosses itself,
keeps a point on the hinted branch (see :meth:`Road.to_frenet`).

An open road is extended by :data:`OPEN_EXTENSION_M` of straight road before
its start and after its end (and beyond that, by a straight line without
bound), so ``s < 0`` and ``s > length_m`` are valid. A closed road wraps:
``s`` is taken modulo ``length_m``.

The footprint rule (:mod:`planner.road.footprint`) is reachable as methods
of :class:`Road`; the builders live in :mod:`planner.road.segments` and
:mod:`planner.road.tum_csv`.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from planner.road import footprint as fp

NODE_SPACING_M = 0.25
"""Target spacing of the centreline nodes [m]."""

OPEN_EXTENSION_M = 200.0
"""Straight road added before the start and after the end of an open road [m]."""

_NEWTON_MAX_STEPS = 12
_NEWTON_TOL_M = 1e-7
_NEWTON_MAX_STEP_M = 4.0
_HINT_WINDOW_M = 10.0
_HINT_STRIDE_M = 1.0
_HINT_TIE_M = 0.5            # a hinted foot point may be this much farther [m] ...
_HINT_TIE_SHARE = 0.05       # ... or this share of the nearest distance, if larger
_HINT_FOOT_TOL_M = 1e-6      # a hinted foot point must be this close to a true one [m]
_GRID_CELL_M = 1.0
_GRID_MARGIN_M = 5.0
_GRID_MAX_CELLS = 4_000_000
_GRID_BRANCH_GAP_M = 5.0

@dataclass(frozen=True)
class RoadSample:
    """The road sampled at stations ``s_m`` (all arrays of one length).

    Attributes:
        s_m: arc length [m], from 0 to ``length_m`` inclusive.
        x_m, y_m: centreline position [m].
        theta_rad: heading [rad], continuous (unwrapped) along ``s``.
        kappa_1pm: curvature [1/m], left turns positive.
        w_left_m, w_right_m: distance from the centreline to the left / right
            edge [m], both positive.
    """

    s_m: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    theta_rad: np.ndarray
    kappa_1pm: np.ndarray
    w_left_m: np.ndarray
    w_right_m: np.ndarray


class Road:
    """A centreline with widths, its Frenet frame and the footprint rule.

    Build one with :func:`planner.road.load_road`,
    :func:`~planner.road.straight_road`, :func:`~planner.road.road_from_segments`
    or :func:`~planner.road.road_from_points`; the constructor takes the node
    arrays directly. The footprint methods delegate to
    :mod:`planner.road.footprint`.

    Attributes:
        name: track name.
        closed: True for a loop (``s`` wraps modulo ``length_m``).
        length_m: nominal length [m] (one lap, or start to end line).
        finish_s_m: arc length of the end line [m] (== ``length_m``; for a
            closed road, the end of a lap).
        source: file the road was read from ("" if built in code).
        fit_rms_m, fit_max_m: for CSV tracks, RMS and largest distance of the
            smoothed centreline from the file's points [m] (0 otherwise).
        obstacles: the static obstacles on the road, resolved into x, y
            (:mod:`planner.road.obstacles`; an empty tuple by default). A
            loader attaches them with :meth:`with_obstacles`.

    Args (constructor):
        s_m: stations of the nodes ``i = 0 .. n`` [m], increasing; closed
            roads run from 0 to ``length_m``, open ones may start below 0 and
            end beyond ``length_m`` (their straight extensions).
        x_m, y_m, theta_rad, kappa_1pm, w_left_m, w_right_m: node values, each
            ``n + 1`` long. For a closed road node ``n`` is node 0 again (same
            position, heading plus the total turning).
        breaks: node indices where runs of equal node spacing start and end
            (``[0, ..., n]``; default ``[0, n]``: uniform spacing). Segment
            tracks put a break at every segment junction, so no node interval
            straddles a jump of curvature.
        kappa_interval_1pm: optional (n, 2) curvature at the start and end of
            each node interval (default: the node values); segment tracks
            give each interval the exact curvature of its segment.
    """

    def __init__(self, name: str, closed: bool, length_m: float, s_m: np.ndarray,
                 x_m: np.ndarray, y_m: np.ndarray, theta_rad: np.ndarray, kappa_1pm: np.ndarray,
                 w_left_m: np.ndarray, w_right_m: np.ndarray, *, breaks: Sequence[int] | None = None,
                 kappa_interval_1pm: np.ndarray | None = None, source: str = "",
                 fit_rms_m: float = 0.0, fit_max_m: float = 0.0):
        self.name = name
        self.closed = bool(closed)
        self.length_m = float(length_m)
        self.finish_s_m = float(length_m)
        self.source = source
        self.fit_rms_m = float(fit_rms_m)
        self.fit_max_m = float(fit_max_m)
        self.obstacles: tuple = ()
        arrays = [np.ascontiguousarray(a, dtype=float) for a in
                  (s_m, x_m, y_m, theta_rad, kappa_1pm, w_left_m, w_right_m)]
        self._sn, self._xn, self._yn, self._thn, self._kn, self._wln, self._wrn = arrays
        n = self._n = len(self._xn) - 1
        if n < 2 or any(len(a) != n + 1 for a in arrays):
            raise ValueError("node arrays must all have the same length >= 3")
        hi = np.diff(self._sn)
        if not np.all(hi > 0):
            raise ValueError("node stations must increase")
        self._hi = hi
        b = np.unique(np.asarray([0, n] if breaks is None else breaks, dtype=np.intp))
        if b[0] != 0 or b[-1] != n:
            raise ValueError("breaks must start at node 0 and end at node n")
        self._piece_node = b[:-1]
        self._piece_count = np.diff(b)
        self._piece_s = self._sn[b[:-1]]
        self._piece_h = (self._sn[b[1:]] - self._sn[b[:-1]]) / self._piece_count
        if kappa_interval_1pm is None:
            self._k01 = np.column_stack([self._kn[:-1], self._kn[1:]])
        else:
            self._k01 = np.ascontiguousarray(kappa_interval_1pm, dtype=float).reshape(n, 2)
        self._stride = max(1, int(round(_HINT_STRIDE_M / float(np.median(hi)))))
        self._stride_m = self._stride * float(hi.max())
        self._turn = float(self._thn[-1] - self._thn[0]) if self.closed else 0.0
        self._cxy = self._hermite_coefficients()
        self._w_max = float(max(self._wln.max(), self._wrn.max()))
        self._kdtree = None
        self._grid = None

    # ------------------------------------------------------------------ build

    def _hermite_coefficients(self) -> np.ndarray:
        """Per-interval cubic Hermite coefficients of x(s) and y(s) in the
        local parameter t in [0, 1] (``s = s_i + t h``), slopes ``h cos
        theta_i``, ``h sin theta_i``: an (n, 8) array ``[x a b c d, y a b c
        d]`` for ``a + b t + c t^2 + d t^3``."""
        h = self._hi
        cols = []
        for p, m in ((self._xn, np.cos(self._thn)), (self._yn, np.sin(self._thn))):
            p0, p1 = p[:-1], p[1:]
            m0, m1 = h * m[:-1], h * m[1:]
            cols += [p0, m0, 3.0 * (p1 - p0) - 2.0 * m0 - m1, 2.0 * (p0 - p1) + m0 + m1]
        return np.ascontiguousarray(np.stack(cols, axis=1))

    # --------------------------------------------------------------- evaluate

    def _locate(self, s: np.ndarray):
        """Interval index i, local parameter t in [0, 1], laps done (closed
        roads, else None) and distance beyond the node range along the end
        straight (open roads, else None) for stations s [m]."""
        laps = None
        if self.closed:
            laps = np.floor(s / self.length_m)
            s = s - laps * self.length_m
        if len(self._piece_s) == 1:
            u = (s - self._piece_s[0]) / self._piece_h[0]
            uc = np.clip(u, 0.0, self._n)
            i = np.minimum(uc.astype(np.intp), self._n - 1)
            t = uc - i
            beyond = None if self.closed else (u - uc) * self._piece_h[0]
            return i, t, laps, beyond
        j = np.clip(np.searchsorted(self._piece_s, s, side="right") - 1, 0, len(self._piece_s) - 1)
        h = self._piece_h[j]
        count = self._piece_count[j]
        u = (s - self._piece_s[j]) / h
        uc = np.clip(u, 0.0, count)
        k = np.minimum(uc.astype(np.intp), count - 1)
        beyond = None if self.closed else (u - uc) * h
        return self._piece_node[j] + k, uc - k, laps, beyond

    def _point_tangent(self, i, t, beyond):
        """Centreline point c and dc/dt (= h dc/ds, length ~h) in interval i at
        local parameter t, continued along the end straight by ``beyond``."""
        c = self._cxy[i]
        cx = ((c[..., 3] * t + c[..., 2]) * t + c[..., 1]) * t + c[..., 0]
        cy = ((c[..., 7] * t + c[..., 6]) * t + c[..., 5]) * t + c[..., 4]
        tx = (3.0 * c[..., 3] * t + 2.0 * c[..., 2]) * t + c[..., 1]
        ty = (3.0 * c[..., 7] * t + 2.0 * c[..., 6]) * t + c[..., 5]
        if beyond is not None:
            scale = beyond / self._hi[i]
            cx, cy = cx + scale * tx, cy + scale * ty
        return c, cx, cy, tx, ty

    def _eval(self, s):
        """Centreline at stations s [m]: x, y [m] and theta [rad]."""
        s = np.asarray(s, dtype=float)
        i, t, laps, beyond = self._locate(s)
        _, x, y, tx, ty = self._point_tangent(i, t, beyond)
        return x, y, self._heading(i, laps, tx, ty)

    def _heading(self, i, laps, tx, ty):
        """Direction of the tangent (tx, ty) of interval i, unwrapped next to
        the node heading (plus the total turning per lap on closed roads)."""
        base = self._thn[i]
        th = base + (np.mod(np.arctan2(ty, tx) - base + math.pi, 2.0 * math.pi) - math.pi)
        if laps is not None:
            th = th + laps * self._turn
        return th

    def _node_index(self, s) -> np.ndarray:
        """Index of the node nearest in s to stations s [m]."""
        i, t, _, _ = self._locate(np.asarray(s, dtype=float))
        return i + (t > 0.5)

    def _node_interp(self, nodes: np.ndarray, s) -> np.ndarray:
        s = np.asarray(s, dtype=float)
        i, t, _, _ = self._locate(s)
        return self._between_nodes(nodes, i, t)

    @staticmethod
    def _between_nodes(nodes: np.ndarray, i, t) -> np.ndarray:
        """Node values ``nodes`` linear in interval i at local parameter t."""
        return nodes[i] * (1.0 - t) + nodes[i + 1] * t

    def _kappa_at(self, i, t) -> np.ndarray:
        """Curvature [1/m] in interval i at local parameter t."""
        k = self._k01[i]
        return k[..., 0] * (1.0 - t) + k[..., 1] * t

    def xy(self, s):
        """Centreline position (x, y) [m] at arc length s [m] (array-like)."""
        s = np.asarray(s, dtype=float)
        i, t, _, beyond = self._locate(s)
        _, x, y, _, _ = self._point_tangent(i, t, beyond)
        return x, y

    def theta(self, s):
        """Heading of the centreline [rad] at s [m]: the direction of the
        interpolant's tangent (the frame :meth:`to_cartesian` uses),
        continuous along s (a closed road adds its total turning per lap)."""
        return self._eval(s)[2]

    def kappa(self, s):
        """Curvature [1/m] at s [m], left turns positive (linear between
        nodes, so never beyond the node values; 0 on open-road extensions)."""
        s = np.asarray(s, dtype=float)
        i, t, _, _ = self._locate(s)
        return self._kappa_at(i, t)

    def lateral_profile(self, s):
        """Curvature [1/m], heading [rad] and the distances to the left and
        right edges [m] at stations s [m]: :meth:`kappa`, :meth:`theta`,
        :meth:`w_left` and :meth:`w_right` from one interval lookup (the
        same numbers, bit for bit)."""
        s = np.asarray(s, dtype=float)
        i, t, laps, beyond = self._locate(s)
        _, _, _, tx, ty = self._point_tangent(i, t, beyond)
        return (self._kappa_at(i, t), self._heading(i, laps, tx, ty),
                self._between_nodes(self._wln, i, t), self._between_nodes(self._wrn, i, t))

    def w_left(self, s):
        """Distance from the centreline to the left edge [m] at s [m]."""
        return self._node_interp(self._wln, s)

    def w_right(self, s):
        """Distance from the centreline to the right edge [m] at s [m]."""
        return self._node_interp(self._wrn, s)

    def wrap_s(self, s):
        """s modulo the lap length into [0, length_m) for a closed road; s
        unchanged for an open road."""
        s = np.asarray(s, dtype=float)
        if not self.closed:
            return s
        w = np.mod(s, self.length_m)
        return np.where(w >= self.length_m, 0.0, w)

    def unwrap_progress(self, s, s_ref=None):
        """Continuous progress [m] from wrapped stations of a closed road.

        With ``s_ref``: the representative of ``s`` (modulo the lap length)
        nearest to ``s_ref`` (e.g. the car's previous unwrapped progress).
        Without: ``s`` is a sequence along its last axis, unwrapped so that no
        step exceeds half a lap. Open roads: ``s`` unchanged.
        """
        s = np.asarray(s, dtype=float)
        if not self.closed:
            return s
        L = self.length_m
        if s_ref is not None:
            s_ref = np.asarray(s_ref, dtype=float)
            return s_ref + (np.mod(s - s_ref + 0.5 * L, L) - 0.5 * L)
        return np.unwrap(s, period=L, axis=-1)

    # ---------------------------------------------------------------- Frenet

    def to_cartesian(self, s, d):
        """(s, d) [m] -> (x, y) [m]: the point at lateral offset d (left
        positive) along the unit normal of the centreline at s, i.e. at
        heading ``theta(s) + pi/2``. Broadcasts s and d."""
        s, d = np.broadcast_arrays(np.asarray(s, dtype=float), np.asarray(d, dtype=float))
        i, t, _, beyond = self._locate(s)
        _, cx, cy, tx, ty = self._point_tangent(i, t, beyond)
        k = d / np.sqrt(tx * tx + ty * ty)
        return cx - k * ty, cy + k * tx

    def _tree(self):
        if self._kdtree is None:
            from scipy.spatial import cKDTree
            self._kdtree = cKDTree(np.column_stack([self._xn, self._yn]))
        return self._kdtree

    def _lookup_grid(self):
        """Raster of square cells over the road's band (road plus
        :data:`_GRID_MARGIN_M`) holding the index of the node nearest to each
        cell's centre (-1 outside the band). Built on first use."""
        if self._grid is None:
            band = float(max(self._wln.max(), self._wrn.max())) + _GRID_MARGIN_M
            x0, y0 = self._xn.min() - band, self._yn.min() - band
            span_x, span_y = self._xn.max() + band - x0, self._yn.max() + band - y0
            cell = max(_GRID_CELL_M, math.sqrt(span_x * span_y / _GRID_MAX_CELLS))
            # The offsets below reach a quarter cell beyond the band: two
            # spare cells per axis keep every sampled cell inside the table.
            nx, ny = int(span_x / cell) + 2, int(span_y / cell) + 2
            offs = np.arange(-band, band + 0.25 * cell, 0.5 * cell)
            px = self._xn[:, None] - offs * np.sin(self._thn)[:, None]
            py = self._yn[:, None] + offs * np.cos(self._thn)[:, None]
            flat = np.unique(((py - y0) / cell).astype(np.intp) * nx + ((px - x0) / cell).astype(np.intp))
            iy, ix = flat // nx, flat % nx
            centres = np.column_stack([x0 + (ix + 0.5) * cell, y0 + (iy + 0.5) * cell])
            tree = self._tree()
            _, nearest = tree.query(centres, workers=-1)
            # A cell whose corners have their nearest node far (in s) from its
            # centre's straddles a branch switch (medial axis): leave it to the
            # exact k-d tree.
            corner_ids = np.stack([(iy + a) * (nx + 1) + (ix + b) for a in (0, 1) for b in (0, 1)], axis=1)
            verts, inverse = np.unique(corner_ids, return_inverse=True)
            vxy = np.column_stack([x0 + (verts % (nx + 1)) * cell, y0 + (verts // (nx + 1)) * cell])
            _, v_nearest = tree.query(vxy, workers=-1)
            ds = self._sn[v_nearest[inverse.reshape(corner_ids.shape)]] - self._sn[nearest][:, None]
            ds = self.unwrap_progress(ds, 0.0)                # closed road: shortest way round
            clear = np.max(np.abs(ds), axis=1) <= _GRID_BRANCH_GAP_M
            table = np.full(nx * ny, -1, dtype=np.int32)
            table[flat[clear]] = nearest[clear]
            self._grid = (x0, y0, cell, nx, ny, table)
        return self._grid

    def _nearest_node(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Index of a node near the globally nearest one (grid lookup; k-d
        tree for points off the grid)."""
        x0, y0, cell, nx, ny, table = self._lookup_grid()
        ix = np.floor((x - x0) / cell)
        iy = np.floor((y - y0) / cell)
        inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        flat = np.where(inside, iy * nx + ix, 0).astype(np.intp)
        idx = np.where(inside, table[flat], -1).astype(np.intp)
        miss = idx < 0
        if np.any(miss):
            _, idx[miss] = self._tree().query(np.column_stack([x[miss], y[miss]]), workers=-1)
        return idx

    def _window_nearest_node(self, x, y, hint, window_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Index of the nearest node to (x, y) among nodes every
        ``_HINT_STRIDE_M`` within +/- window_m of the stations ``hint``, and
        its distance [m]."""
        n, stride = self._n, self._stride
        k = max(1, int(math.ceil(window_m / _HINT_STRIDE_M)))
        offsets = np.arange(-k, k + 1) * stride
        base = self._node_index(hint)
        if self.closed:
            cand = np.mod(base[..., None] + offsets, n)
        else:
            cand = np.clip(base[..., None] + offsets, 0, n)
        dist2 = (self._xn[cand] - x[..., None]) ** 2 + (self._yn[cand] - y[..., None]) ** 2
        best = np.argmin(dist2, axis=-1)[..., None]
        return (np.take_along_axis(cand, best, axis=-1)[..., 0],
                np.sqrt(np.take_along_axis(dist2, best, axis=-1)[..., 0]))

    def _settle_near_ties(self, x, y, s, d, hint, window_m: float):
        """(s, d) [m] of points (x, y) [m] whose nearest foot point (s, d) lies
        more than window_m [m] from the stations ``hint``: replaced by the foot
        point near the hint where that one is about as near (see
        :meth:`to_frenet`). 1-D arrays; s and d are modified in place."""
        near, node_dist = self._window_nearest_node(x, y, hint, window_m)
        dist = np.abs(d)
        slack = np.maximum(_HINT_TIE_M, _HINT_TIE_SHARE * dist)
        # Every centreline point in the window is within half a stride (in s)
        # of a sampled node, so it is at least node_dist - stride / 2 away:
        # Newton runs only where the hinted part of the road can be near, or
        # where the point can be on the hinted part of the road.
        near_tie = node_dist <= dist + slack + 0.5 * self._stride_m
        if not self.closed:
            near_tie |= (near == 0) | (near == self._n)       # the unbounded end straights
        maybe = np.flatnonzero(near_tie | (node_dist <= self._w_max + 0.5 * self._stride_m))
        if maybe.size == 0:
            return s, d
        xm, ym = x[maybe], y[maybe]
        s_h, d_h = self._newton(xm, ym, self._start_stations(near[maybe], xm, ym))
        # Distance to the hinted centreline point, and how far that point is
        # from the foot of the normal (Newton may not reach it in its steps).
        cx, cy = self.xy(s_h)
        off = np.hypot(xm - cx, ym - cy)
        slip = np.sqrt(np.maximum(off * off - d_h * d_h, 0.0))
        # The hinted foot point wins a near-tie, and wherever the point lies on
        # the hinted part of the road (only where the road overlaps itself:
        # at the crossing of a figure-eight, both parts hold the point).
        # (Where Newton from the hinted window found the global foot point
        # again, the global answer stays as it was, to the last bit.)
        on_hinted = (d_h <= self.w_left(s_h)) & (d_h >= -self.w_right(s_h))
        elsewhere = np.abs(self.unwrap_progress(s_h, s[maybe]) - s[maybe]) > _HINT_FOOT_TOL_M
        tie = (((off <= dist[maybe] + slack[maybe]) & near_tie[maybe]) | (on_hinted & elsewhere)) \
            & (slip <= _HINT_FOOT_TOL_M)
        s[maybe[tie]], d[maybe[tie]] = s_h[tie], d_h[tie]
        return s, d

    def _newton(self, x: np.ndarray, y: np.ndarray, s: np.ndarray):
        """Newton iteration on (p - c(s)) . c'(s) = 0 from stations s; points
        drop out once their step is below :data:`_NEWTON_TOL_M`. Returns (s, d)."""
        shape = x.shape
        x, y, s = x.ravel(), y.ravel(), np.array(s, dtype=float).ravel()
        d = np.empty_like(s)
        active = None                                         # None: all points
        for _ in range(_NEWTON_MAX_STEPS):
            xa, ya, sa = (x, y, s) if active is None else (x[active], y[active], s[active])
            i, t, _, beyond = self._locate(sa)
            c, cx, cy, tx, ty = self._point_tangent(i, t, beyond)
            ex, ey = xa - cx, ya - cy
            f = ex * tx + ey * ty
            ux = 6.0 * c[..., 3] * t + 2.0 * c[..., 2]
            uy = 6.0 * c[..., 7] * t + 2.0 * c[..., 6]
            t2 = tx * tx + ty * ty                            # h_i^2 (tangent in units of t)
            g = t2 - (ex * ux + ey * uy)                      # -df/dt, ~h_i^2 (1 - kappa d)
            da = (ey * tx - ex * ty) / np.sqrt(t2)
            h = self._hi[i]
            step = np.clip(h * f / np.maximum(g, 0.05 * t2), -_NEWTON_MAX_STEP_M, _NEWTON_MAX_STEP_M)
            if active is None:
                d, s = da, s + step
                moving = np.flatnonzero(np.abs(step) > _NEWTON_TOL_M)
                active = moving
            else:
                d[active], s[active] = da, sa + step
                active = active[np.abs(step) > _NEWTON_TOL_M]
            if active.size == 0:
                break
        return s.reshape(shape), d.reshape(shape)

    def _start_stations(self, idx: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Newton start [m] for points (x, y) [m] near node idx: the node's
        station, or on an open road, for the end nodes, the station along the
        end straight (beyond the node range the road is a straight line)."""
        s = self._sn[idx]
        if not self.closed:
            for end in (0, self._n):
                at = idx == end
                if np.any(at):
                    th = self._thn[end]
                    along = (x - self._xn[end]) * np.cos(th) + (y - self._yn[end]) * np.sin(th)
                    s = np.where(at, self._sn[end] + along, s)
        return s

    def to_frenet(self, x, y, s_hint=None, *, hint_window_m: float = _HINT_WINDOW_M):
        """Project points (x, y) [m] onto the centreline: (s, d) [m].

        Vectorised over any array shape. The answer is the nearest foot
        point on the centreline (a node near the globally nearest one from a
        lookup grid or k-d tree, then Newton steps), so ``|d|`` is the
        distance to the centreline.

        ``s_hint`` [m] (broadcastable to x) only settles near-ties, where the
        track passes close to itself (a hairpin, the seam of a loop, an open
        road's extensions): if the global foot point lies more than
        ``hint_window_m`` [m] (in s) from the hint, the nearest node within
        +/- ``hint_window_m`` of the hint gives a second foot point, which is
        returned instead when its distance exceeds the global one by at most
        ``max(0.5 m, 5 %)`` of the global distance, or when the point lies on
        the road there (within its widths; and Newton really reached the
        foot of the normal there). A hint never overrides a clearly closer
        part of the road unless the point is on the hinted part too, which
        happens only where the road overlaps itself (the crossing of a
        figure-eight): there the hint keeps the point on its own branch.
        Where the hint agrees with the nearest foot point, it costs nothing.

        The Newton steps solve ``(p - c(s)) . c'(s) = 0`` on the same
        interpolant as :meth:`to_cartesian`, so ``to_frenet(to_cartesian(s,
        d))`` returns (s, d) to ~1e-9 m. A closed road returns s in [0,
        length_m); an open road may return s outside [0, length_m] (its
        straight extensions). Points are assumed to lie closer to the
        centreline than its local radius of curvature (true on the road).
        """
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        idx = self._nearest_node(x, y)
        s, d = self._newton(x, y, self._start_stations(idx, x, y))
        if s_hint is not None:
            hint = np.broadcast_to(np.asarray(s_hint, dtype=float), x.shape)
            far = np.abs(self.unwrap_progress(self._sn[idx], hint) - hint) > hint_window_m
            if np.any(far):
                s[far], d[far] = self._settle_near_ties(x[far], y[far], s[far], d[far], hint[far],
                                                        hint_window_m)
        return self.wrap_s(s), d

    # ------------------------------------------------------------- footprint

    footprint_corners_xy = staticmethod(fp.footprint_corners_xy)

    def footprint_corners_frenet(self, x, y, psi, length_m: float, width_m: float, s_hint=None):
        """Frenet (s, d) [m] of the footprint corners of a car at (x, y, psi)
        [m, m, rad]; see :func:`planner.road.footprint.footprint_corners_frenet`."""
        return fp.footprint_corners_frenet(self, x, y, psi, length_m, width_m, s_hint)

    def on_road(self, s, d, margin_m: float = 0.0):
        """True where (s, d) [m] is on the road, ``margin_m`` [m] inside the
        edges; see :func:`planner.road.footprint.on_road`."""
        return fp.on_road(self, s, d, margin_m)

    def footprint_on_road(self, x, y, psi, length_m: float, width_m: float, s_hint=None,
                          margin_m: float = 0.0):
        """True where the whole footprint of a car at (x, y, psi) [m, m, rad]
        is on the road; see :func:`planner.road.footprint.footprint_on_road`."""
        return fp.footprint_on_road(self, x, y, psi, length_m, width_m, s_hint, margin_m)

    def edge_distance(self, s, d):
        """Signed distance [m] from (s, d) to the nearer edge, positive
        inside; see :func:`planner.road.footprint.edge_distance`."""
        return fp.edge_distance(self, s, d)

    # ---------------------------------------------------------------- sample

    def sample(self, ds_m: float = 0.5) -> RoadSample:
        """The road at uniform stations over [0, length_m] (both ends
        included; for a closed road the last station is the first again,
        with heading advanced by the total turning), spacing <= ds_m [m]."""
        if not ds_m > 0:
            raise ValueError("ds_m must be > 0")
        count = max(1, int(math.ceil(self.length_m / ds_m - 1e-9)))
        s = np.linspace(0.0, self.length_m, count + 1)
        x, y, th = self._eval(s)
        if self.closed:
            th[-1] = th[0] + self._turn
        return RoadSample(s, x, y, th, self.kappa(s), self.w_left(s), self.w_right(s))

    @property
    def total_turning_rad(self) -> float:
        """Heading change over [0, length_m] [rad] (+-2 pi for a simple loop)."""
        if self.closed:
            return self._turn
        return float(self.theta(self.length_m) - self.theta(0.0))

    @property
    def min_radius_m(self) -> float:
        """Smallest radius of curvature of the centreline over [0, length_m] [m]
        (inf for a straight road)."""
        kmax = float(np.max(np.abs(self._k01)))
        return math.inf if kmax == 0.0 else 1.0 / kmax

    @property
    def width_range_m(self) -> tuple[float, float]:
        """Smallest and largest total width w_left + w_right over the road [m]."""
        smp = self.sample(NODE_SPACING_M)
        w = smp.w_left_m + smp.w_right_m
        return float(w.min()), float(w.max())

    def with_obstacles(self, obstacles) -> "Road":
        """A copy of this road (sharing its node arrays) that carries
        ``obstacles`` (:mod:`planner.road.obstacles` shapes) instead of its own."""
        twin = copy.copy(self)
        twin.obstacles = tuple(obstacles)
        return twin

    def __repr__(self) -> str:
        return (f"Road(name={self.name!r}, closed={self.closed}, length_m={self.length_m:.3f}, "
                f"nodes={self._n + 1})")

