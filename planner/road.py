"""Roads: centrelines with widths, the Frenet frame and the footprint rule.

A :class:`Road` is a centreline parametrised by arc length ``s`` [m] with a
left and a right width [m] (MODEL.md section 3). Lateral offset ``d`` [m] is
positive to the left of the direction of travel; heading ``theta`` [rad] is
measured from the x axis, counter-clockwise; curvature ``kappa`` [1/m] is
positive in left turns.

Two sources of roads:

* segment YAML (``tracks/*.yaml``): straights and circular arcs, exact
  geometry; open or closed (a closed one must close, see
  :data:`CLOSURE_TOL_M` / :data:`CLOSURE_TOL_DEG`);
* point CSV in the TUM racetrack-database convention (closed loop), smoothed
  into a curvature-continuous centreline (see :func:`road_from_points`).

Representation: the centreline is sampled at nodes at most 0.25 m apart
(uniform within runs; segment tracks put a node on every junction) holding
position, heading and curvature; between nodes
``x(s)`` and ``y(s)`` are cubic Hermite polynomials with slopes
``(cos theta_i, sin theta_i)``; ``theta(s)`` is the direction of their
tangent and the normal along which ``d`` is measured is perpendicular to it;
``kappa(s)`` is linear between the node values. The same interpolant serves
``(s, d) -> (x, y)`` and the projection ``(x, y) -> (s, d)`` (a nearby node
from a lookup grid, then Newton steps on ``(p - c(s)) . c'(s) = 0``), so the
round trip is exact to the Newton tolerance (about 1e-12 m in practice), far
below the 1 mm the planner needs.

An open road is extended by :data:`OPEN_EXTENSION_M` of straight road before
its start and after its end (and beyond that, by a straight line without
bound), so ``s < 0`` and ``s > length_m`` are valid. A closed road wraps:
``s`` is taken modulo ``length_m``.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from esm.common.strict_yaml import Field, check_mapping, check_value, read_yaml_mapping, resolve_named_file
from esm.common.errors import ConfigError
from planner.errors import RoadError
from planner.tracks_location import shipped_tracks_dir

log = logging.getLogger(__name__)

TRACKS_DIR = shipped_tracks_dir()
"""Folder of the shipped track files (``tracks/`` in the source tree, ``planner/tracks`` in a wheel)."""

NODE_SPACING_M = 0.25
"""Target spacing of the centreline nodes [m]."""

OPEN_EXTENSION_M = 200.0
"""Straight road added before the start and after the end of an open road [m]."""

CLOSURE_TOL_M = 0.01
"""A closed segment track must end within this distance of its start [m] ..."""

CLOSURE_TOL_DEG = 0.05
"""... and with its start heading to within this angle [deg]."""

CSV_SMOOTHING_RMS_M = 0.05
"""Target RMS distance of a smoothed CSV centreline from its points [m]."""

CSV_SPLINE_DEGREE = 5
"""Degree of the periodic smoothing spline through CSV points (5: curvature is C2)."""

MAX_INNER_WIDTH_OF_RADIUS = 0.9
"""CSV tracks: the width on the inside of a corner is clipped to this share
of the smallest radius of curvature within one road width along the
centreline (the Frenet frame folds at a centre of curvature)."""

TUM_HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m"

_NEWTON_MAX_STEPS = 12
_NEWTON_TOL_M = 1e-7
_NEWTON_MAX_STEP_M = 4.0
_HINT_WINDOW_M = 10.0
_HINT_STRIDE_M = 1.0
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

    Build one with :func:`load_road`, :func:`straight_road`,
    :func:`road_from_segments` or :func:`road_from_points`; the constructor
    takes the node arrays directly.

    Attributes:
        name: track name.
        closed: True for a loop (``s`` wraps modulo ``length_m``).
        length_m: nominal length [m] (one lap, or start to end line).
        finish_s_m: arc length of the end line [m] (== ``length_m``; for a
            closed road, the end of a lap).
        source: file the road was read from ("" if built in code).
        fit_rms_m, fit_max_m: for CSV tracks, RMS and largest distance of the
            smoothed centreline from the file's points [m] (0 otherwise).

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
        self._turn = float(self._thn[-1] - self._thn[0]) if self.closed else 0.0
        self._cxy = self._hermite_coefficients()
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
        return nodes[i] * (1.0 - t) + nodes[i + 1] * t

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
        k = self._k01[i]
        return k[..., 0] * (1.0 - t) + k[..., 1] * t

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
            nx, ny = int(span_x / cell) + 1, int(span_y / cell) + 1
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
            if self.closed:
                ds = np.mod(ds + 0.5 * self.length_m, self.length_m) - 0.5 * self.length_m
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

    def _window_nearest_node(self, x, y, hint, window_m: float) -> np.ndarray:
        """Index of the nearest node to (x, y) among nodes every
        ``_HINT_STRIDE_M`` within +/- window_m of the stations ``hint``."""
        n, stride = self._n, self._stride
        k = max(1, int(math.ceil(window_m / _HINT_STRIDE_M)))
        offsets = np.arange(-k, k + 1) * stride
        base = self._node_index(hint)
        if self.closed:
            cand = np.mod(base[..., None] + offsets, n)
        else:
            cand = np.clip(base[..., None] + offsets, 0, n)
        dist2 = (self._xn[cand] - x[..., None]) ** 2 + (self._yn[cand] - y[..., None]) ** 2
        return np.take_along_axis(cand, np.argmin(dist2, axis=-1)[..., None], axis=-1)[..., 0]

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

    def to_frenet(self, x, y, s_hint=None, *, hint_window_m: float = _HINT_WINDOW_M):
        """Project points (x, y) [m] onto the centreline: (s, d) [m].

        Vectorised over any array shape. Without ``s_hint``: the globally
        nearest centreline point (a node near it from a lookup grid or k-d
        tree, then Newton steps). With ``s_hint`` (broadcastable to x): where
        the global nearest node is more than ``hint_window_m`` [m] from the
        hint, the nearest node within +/- hint_window_m of the hint is used
        instead; this picks the right branch on a track that passes close
        to itself, at almost no cost when the hint agrees.

        The Newton steps solve ``(p - c(s)) . c'(s) = 0`` on the same
        interpolant as :meth:`to_cartesian`, so ``to_frenet(to_cartesian(s,
        d))`` returns (s, d) to ~1e-9 m. A closed road returns s in [0,
        length_m); an open road may return s outside [0, length_m] (its
        straight extensions). Points are assumed to lie closer to the
        centreline than its local radius of curvature (true on the road).
        """
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        n = self._n
        idx = self._nearest_node(x, y)
        if s_hint is not None:
            hint = np.broadcast_to(np.asarray(s_hint, dtype=float), x.shape)
            gap = self._sn[idx] - hint
            if self.closed:
                gap = np.mod(gap + 0.5 * self.length_m, self.length_m) - 0.5 * self.length_m
            far = np.abs(gap) > hint_window_m
            if np.any(far):
                idx = idx.copy()
                idx[far] = self._window_nearest_node(x[far], y[far], hint[far], hint_window_m)
        s = self._sn[idx]
        if not self.closed:
            # Beyond the end nodes the road is a straight line: start there.
            for end in (0, n):
                at = idx == end
                if np.any(at):
                    th = self._thn[end]
                    along = (x - self._xn[end]) * np.cos(th) + (y - self._yn[end]) * np.sin(th)
                    s = np.where(at, self._sn[end] + along, s)
        s, d = self._newton(x, y, s)
        if self.closed:
            s = self.wrap_s(s)
        return s, d

    # ------------------------------------------------------------- footprint

    @staticmethod
    def footprint_corners_xy(x, y, psi, length_m: float, width_m: float):
        """Corners (x, y) [m] of a length_m x width_m rectangle centred on
        (x, y) with heading psi [rad]; arrays of shape (..., 4) in the order
        front-left, front-right, rear-right, rear-left."""
        x, y, psi = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (x, y, psi)))
        a = 0.5 * length_m * np.array([1.0, 1.0, -1.0, -1.0])
        b = 0.5 * width_m * np.array([1.0, -1.0, -1.0, 1.0])
        c, s = np.cos(psi)[..., None], np.sin(psi)[..., None]
        return x[..., None] + a * c - b * s, y[..., None] + a * s + b * c

    def footprint_corners_frenet(self, x, y, psi, length_m: float, width_m: float, s_hint=None):
        """Frenet coordinates (s, d) [m] of the four footprint corners (see
        :meth:`footprint_corners_xy`) of a car whose CoG is at (x, y) [m] with
        heading psi [rad]; arrays of shape (..., 4). ``s_hint`` is the car's
        approximate s; without it the CoG is projected first and serves as
        the hint for its corners."""
        x, y, psi = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (x, y, psi)))
        if s_hint is None:
            s_hint, _ = self.to_frenet(x, y)
        s_hint = np.broadcast_to(np.asarray(s_hint, dtype=float), x.shape)
        cx, cy = self.footprint_corners_xy(x, y, psi, length_m, width_m)
        window = 0.5 * math.hypot(length_m, width_m) + 5.0
        return self.to_frenet(cx, cy, s_hint[..., None], hint_window_m=window)

    def on_road(self, s, d, margin_m: float = 0.0):
        """True where ``-w_right(s) + margin <= d <= w_left(s) - margin``."""
        s, d = np.asarray(s, dtype=float), np.asarray(d, dtype=float)
        return (d <= self.w_left(s) - margin_m) & (d >= margin_m - self.w_right(s))

    def footprint_on_road(self, x, y, psi, length_m: float, width_m: float, s_hint=None,
                          margin_m: float = 0.0):
        """True where all four footprint corners of the car at (x, y, psi)
        [m, m, rad] lie on the road, at least ``margin_m`` [m] inside the
        edges (MODEL.md section 3). Boolean array of the broadcast shape of
        x, y, psi."""
        s, d = self.footprint_corners_frenet(x, y, psi, length_m, width_m, s_hint)
        return np.all(self.on_road(s, d, margin_m), axis=-1)

    def edge_distance(self, s, d):
        """Signed distance [m] from lateral offset d to the nearer edge at s,
        measured along the normal: positive inside the road."""
        s, d = np.asarray(s, dtype=float), np.asarray(d, dtype=float)
        return np.minimum(self.w_left(s) - d, self.w_right(s) + d)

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

    def __repr__(self) -> str:
        return (f"Road(name={self.name!r}, closed={self.closed}, length_m={self.length_m:.3f}, "
                f"nodes={self._n + 1})")


# ---------------------------------------------------------------- segment tracks

_TRACK_SCHEMA = {
    "name": Field(str),
    "description": Field(str, required=False, default=""),
    "closed": Field(bool),
    "width_m": Field(float, "m", positive=True, required=False),
    "width_left_m": Field(float, "m", positive=True, required=False),
    "width_right_m": Field(float, "m", positive=True, required=False),
    "segments": Field(list),
}
_STRAIGHT_SCHEMA = {"length_m": Field(float, "m", positive=True)}
_ARC_SCHEMA = {
    "radius_m": Field(float, "m", positive=True),
    "angle_deg": Field(float, "deg", positive=True, high=360.0),
    "direction": Field(str, choices=("left", "right")),
}


def _segment_lines(path: Path) -> list[int]:
    """Line numbers (1-based) of the items of the 'segments' list, if the
    file can be composed; [] otherwise. For error messages only."""
    import yaml
    try:
        root = yaml.compose(path.read_text())
        for key, value in root.value:
            if key.value == "segments" and isinstance(value, yaml.SequenceNode):
                return [item.start_mark.line + 1 for item in value.value]
    except Exception:  # noqa: BLE001 - line numbers are a courtesy
        pass
    return []


def _parse_segments(where: str, segments: Sequence[Any], lines: Sequence[int] = ()) -> list[tuple]:
    """Validate a 'segments' list; return tuples (kind, length_m, kappa_1pm,
    description). Errors name the segment by its 1-based number (and line)."""
    if len(segments) == 0:
        raise RoadError(f"{where}: 'segments' is empty; give at least one straight or arc")
    out = []
    for k, item in enumerate(segments):
        line = f", line {lines[k]}" if k < len(lines) else ""
        tag = f"{where}: segment {k + 1} of {len(segments)}{line}"
        if not isinstance(item, dict) or len(item) != 1:
            raise RoadError(f"{tag}: each segment must be a single 'straight: {{length_m: ...}}' "
                            f"or 'arc: {{radius_m: ..., angle_deg: ..., direction: left|right}}', got {item!r}")
        (kind, body), = item.items()
        if kind == "straight":
            v = check_mapping(f"{tag} (straight)", body, _STRAIGHT_SCHEMA)
            out.append(("straight", v["length_m"], 0.0, f"segment {k + 1}{line} (straight)"))
        elif kind == "arc":
            v = check_mapping(f"{tag} (arc)", body, _ARC_SCHEMA)
            sign = 1.0 if v["direction"] == "left" else -1.0
            length = v["radius_m"] * math.radians(v["angle_deg"])
            out.append(("arc", length, sign / v["radius_m"], f"segment {k + 1}{line} (arc)"))
        else:
            raise RoadError(f"{tag}: unknown segment kind {kind!r}; allowed: straight, arc")
    return out


def _segment_geometry(pieces: Sequence[tuple], s: np.ndarray):
    """Exact centreline of straights/arcs starting at the origin heading +x.

    Returns x, y, theta, kappa at stations s (s < 0 and s > total length lie
    on straight extensions), plus the end pose (x, y, theta)."""
    lengths = np.array([p[1] for p in pieces])
    kappas = np.array([p[2] for p in pieces])
    starts = np.concatenate([[0.0], np.cumsum(lengths)])
    # Start pose of every piece (a loop over pieces, not over points).
    px, py, pth = np.zeros(len(pieces) + 1), np.zeros(len(pieces) + 1), np.zeros(len(pieces) + 1)
    for j, (ln, kp) in enumerate(zip(lengths, kappas)):
        px[j + 1], py[j + 1], pth[j + 1] = _advance(px[j], py[j], pth[j], ln, kp)
    total = starts[-1]
    j = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(pieces) - 1)
    before, after = s < 0.0, s > total
    j0 = np.where(before, 0, j)
    u = np.where(before, s, s - starts[j0])
    kap = np.where(before | after, 0.0, kappas[j0])
    # Beyond the end: straight from the end pose.
    x0 = np.where(after, px[-1], px[j0])
    y0 = np.where(after, py[-1], py[j0])
    th0 = np.where(after, pth[-1], pth[j0])
    u = np.where(after, s - total, u)
    x, y, th = _advance(x0, y0, th0, u, kap)
    return x, y, th, kap, (px[-1], py[-1], pth[-1])


def _advance(x0, y0, th0, length, kappa):
    """Pose after driving ``length`` [m] at constant curvature ``kappa`` [1/m]
    from (x0, y0, th0); vectorised."""
    x0, y0, th0, length, kappa = np.broadcast_arrays(
        *(np.asarray(a, dtype=float) for a in (x0, y0, th0, length, kappa)))
    th = th0 + kappa * length
    curved = kappa != 0.0
    k = np.where(curved, kappa, 1.0)
    x = np.where(curved, x0 + (np.sin(th) - np.sin(th0)) / k, x0 + length * np.cos(th0))
    y = np.where(curved, y0 - (np.cos(th) - np.cos(th0)) / k, y0 + length * np.sin(th0))
    if x.ndim == 0:
        return float(x), float(y), float(th)
    return x, y, th


def road_from_segments(name: str, segments: Sequence[Any], *, closed: bool, width_left_m: float,
                       width_right_m: float, where: str | None = None, lines: Sequence[int] = (),
                       source: str = "") -> Road:
    """Build a road from a list of segments in the YAML form
    (``[{"straight": {"length_m": 30}}, {"arc": {"radius_m": 15, "angle_deg":
    180, "direction": "left"}}, ...]``), starting at the origin heading +x.

    Raises:
        RoadError: bad segment; a closed road that does not close (the message
            says by how much); an arc tighter than the road's inner half-width.
    """
    where = where or name
    for key, w in (("width_left_m", width_left_m), ("width_right_m", width_right_m)):
        try:
            check_value(where, key, w, Field(float, "m", positive=True))
        except ConfigError as exc:
            raise RoadError(str(exc)) from None
    try:
        pieces = _parse_segments(where, segments, lines)
    except RoadError:
        raise
    except ConfigError as exc:
        raise RoadError(str(exc)) from None
    for kind, _, kap, label in pieces:
        inner = width_left_m if kap > 0 else width_right_m
        if kap != 0.0 and abs(kap) * inner >= 1.0:
            raise RoadError(f"{where}: {label}: radius {1 / abs(kap):g} m is not larger than the "
                            f"road's half-width on the inside ({inner:g} m); the edge would fold")
    length = float(sum(p[1] for p in pieces))
    runs = [(p[1], p[2]) for p in pieces]
    if not closed:
        runs = [(OPEN_EXTENSION_M, 0.0)] + runs + [(OPEN_EXTENSION_M, 0.0)]
    s, breaks, k_int = _run_nodes(runs, -OPEN_EXTENSION_M if not closed else 0.0)
    x, y, th, kap, (ex, ey, eth) = _segment_geometry(pieces, s)
    if closed:
        gap = math.hypot(ex, ey)
        dth = eth - 2.0 * math.pi * round(eth / (2.0 * math.pi))
        if gap > CLOSURE_TOL_M or abs(math.degrees(dth)) > CLOSURE_TOL_DEG:
            raise RoadError(
                f"{where}: closed track does not close: its end is {gap:.3f} m from its start "
                f"(dx={ex:+.3f} m, dy={ey:+.3f} m) and its end heading is off by "
                f"{math.degrees(dth):+.3f} deg (tolerance {CLOSURE_TOL_M} m, {CLOSURE_TOL_DEG} deg)")
        # Spread the (tiny, within tolerance) closure error along the lap.
        frac = s / length
        x, y, th = x - frac * ex, y - frac * ey, th - frac * dth
        x[-1], y[-1] = x[0], y[0]
    return Road(name, closed, length, s, x, y, th, kap, np.full_like(s, width_left_m),
                np.full_like(s, width_right_m), breaks=breaks, kappa_interval_1pm=k_int,
                source=source)


def _run_nodes(runs: Sequence[tuple[float, float]], s_start: float):
    """Node stations for consecutive runs (length [m], curvature [1/m]),
    each split into equal intervals of at most :data:`NODE_SPACING_M`, so
    that every run boundary is a node. Returns stations, break indices and
    the (n, 2) curvature of each interval."""
    stations, breaks, k_int = [], [0], []
    start = s_start
    for length, kap in runs:
        count = max(1, int(math.ceil(length / NODE_SPACING_M - 1e-9)))
        stations.append(start + np.arange(count) * (length / count))
        breaks.append(breaks[-1] + count)
        k_int.append(np.full(count, kap))
        start += length
    s = np.concatenate(stations + [np.array([start])])
    k = np.concatenate(k_int)
    return s, breaks, np.column_stack([k, k])


def straight_road(length_m: float, width_m: float, name: str = "straight") -> Road:
    """An open straight road along +x from the origin, width_m [m] wide
    (half on each side), length_m [m] long (plus the usual extensions)."""
    try:
        check_value(name, "length_m", length_m, Field(float, "m", positive=True))
        check_value(name, "width_m", width_m, Field(float, "m", positive=True))
    except ConfigError as exc:
        raise RoadError(str(exc)) from None
    return road_from_segments(name, [{"straight": {"length_m": float(length_m)}}], closed=False,
                              width_left_m=0.5 * width_m, width_right_m=0.5 * width_m)


def load_segment_yaml(path: str | Path) -> Road:
    """Read a segment track file (see ``tracks/README`` in the docstring of
    this module): ``name``, ``closed``, ``width_m`` or ``width_left_m`` and
    ``width_right_m``, optional ``description``, ``segments``."""
    path = Path(path)
    where = str(path)
    try:
        data = read_yaml_mapping(path)
        v = check_mapping(where, data, _TRACK_SCHEMA)
    except RoadError:
        raise
    except ConfigError as exc:
        raise RoadError(str(exc)) from None
    if v["width_m"] is not None:
        if v["width_left_m"] is not None or v["width_right_m"] is not None:
            raise RoadError(f"{where}: give either 'width_m' or both 'width_left_m' and "
                            f"'width_right_m', not both")
        wl = wr = 0.5 * v["width_m"]
    elif v["width_left_m"] is not None and v["width_right_m"] is not None:
        wl, wr = v["width_left_m"], v["width_right_m"]
    else:
        raise RoadError(f"{where}: missing field 'width_m' [m] (or both 'width_left_m' and "
                        f"'width_right_m')")
    try:
        return road_from_segments(v["name"], v["segments"], closed=v["closed"], width_left_m=wl,
                                  width_right_m=wr, where=where, lines=_segment_lines(path),
                                  source=where)
    except RoadError:
        raise
    except ConfigError as exc:
        raise RoadError(str(exc)) from None


# -------------------------------------------------------------------- CSV tracks

def read_tum_csv(path: str | Path) -> np.ndarray:
    """Read a TUM racetrack-database CSV: rows ``x_m, y_m, w_tr_right_m,
    w_tr_left_m``; lines starting with '#' and blank lines are skipped.

    Returns an (m, 4) array. Raises RoadError naming the file and line of a
    bad row (wrong number of fields, not a number, not finite, negative
    width), or if fewer than 8 points remain."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise RoadError(f"{path}: cannot read file ({exc.strerror})") from None
    rows = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        parts = [p.strip() for p in line.split(",")]
        if len(parts) != 4:
            raise RoadError(f"{path}:{lineno}: expected 4 comma-separated numbers "
                            f"(x_m, y_m, w_tr_right_m, w_tr_left_m), got {len(parts)} fields: {raw!r}")
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise RoadError(f"{path}:{lineno}: not a number in {raw!r}") from None
        if not all(math.isfinite(v) for v in vals):
            raise RoadError(f"{path}:{lineno}: values must be finite, got {raw!r}")
        if vals[2] <= 0 or vals[3] <= 0:
            raise RoadError(f"{path}:{lineno}: widths w_tr_right_m, w_tr_left_m must be > 0, got {raw!r}")
        rows.append(vals)
    if len(rows) < 8:
        raise RoadError(f"{path}: needs at least 8 centreline points, found {len(rows)}")
    return np.array(rows)


def road_from_points(name: str, x_m, y_m, w_right_m, w_left_m, *, source: str = "",
                     rms_m: float = CSV_SMOOTHING_RMS_M) -> Road:
    """Closed road through noisy centreline points (in driving order; the
    loop closes from the last point back to the first).

    Method: a periodic smoothing B-spline of degree :data:`CSV_SPLINE_DEGREE`
    (quintic, so curvature is twice continuously differentiable) through the
    points, parametrised by chord length, from
    :func:`scipy.interpolate.splprep` with equal weights ``1 / rms_m`` and
    smoothing condition ``sum(w^2 |residual|^2) <= m``: the centreline stays
    within about ``rms_m`` (default 5 cm) RMS of the points (the largest
    deviation is reported in ``fit_max_m``, typically 3-6 times the RMS).
    The spline is then resampled at uniform arc length; heading and
    curvature come from its exact derivatives. Widths are kept per point and
    interpolated linearly in s between the points (measured from the
    smoothed centreline; they move with it by at most ``fit_max_m``), except
    that the width on the inside of a corner is clipped to
    :data:`MAX_INNER_WIDTH_OF_RADIUS` times the nearby radius of curvature,
    where the Frenet frame would otherwise fold (logged as a warning; of the
    shared tracks only Norisring's tightest hairpin is affected). Consecutive duplicate points (and a last point repeating the first) are
    dropped.
    """
    from scipy.interpolate import splev, splprep

    pts = np.column_stack([x_m, y_m, w_right_m, w_left_m]).astype(float)
    where = source or name
    step = np.hypot(*(np.roll(pts[:, :2], -1, axis=0) - pts[:, :2]).T)
    keep = step > 1e-6
    if not np.all(keep):
        log.warning("%s: dropping %d point(s) that repeat the next one", where, int((~keep).sum()))
        pts = pts[keep]
    m = len(pts)
    if m < 8:
        raise RoadError(f"{where}: needs at least 8 distinct centreline points, found {m}")
    closed_pts = np.vstack([pts, pts[:1]])
    chord = np.hypot(*np.diff(closed_pts[:, :2], axis=0).T)
    u = np.concatenate([[0.0], np.cumsum(chord)])
    weights = np.full(m + 1, 1.0 / rms_m)
    try:
        tck, _ = splprep([closed_pts[:, 0], closed_pts[:, 1]], w=weights, u=u,
                         k=CSV_SPLINE_DEGREE, s=float(m), per=1, quiet=1)
    except Exception as exc:  # noqa: BLE001 - FITPACK's errors are opaque
        raise RoadError(f"{where}: cannot fit a smooth centreline through the points ({exc})") from None
    # Arc length s(u) on a fine grid (Simpson on each sub-interval).
    period = u[-1]
    fine = np.linspace(0.0, period, 40 * m + 1)
    mids = 0.5 * (fine[:-1] + fine[1:])
    def speed(q):
        dx, dy = splev(q, tck, der=1)
        return np.hypot(dx, dy)
    sp0, spm = speed(fine), speed(mids)
    seg = (fine[1:] - fine[:-1]) / 6.0 * (sp0[:-1] + 4.0 * spm + sp0[1:])
    s_fine = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(s_fine[-1])
    count = max(8, int(round(length / NODE_SPACING_M)))
    h = length / count
    s_nodes = np.arange(count + 1) * h
    s_nodes[-1] = length
    u_nodes = np.interp(s_nodes, s_fine, fine)
    # One Newton step on s(u) = s_node, with the speed as derivative.
    s_at = np.interp(u_nodes, fine, s_fine)
    u_nodes = np.clip(u_nodes + (s_nodes - s_at) / speed(u_nodes), 0.0, period)
    u_nodes[-1] = period
    x, y = (np.asarray(a) for a in splev(u_nodes, tck))
    dx, dy = (np.asarray(a) for a in splev(u_nodes, tck, der=1))
    ddx, ddy = (np.asarray(a) for a in splev(u_nodes, tck, der=2))
    th = np.unwrap(np.arctan2(dy, dx))
    kap = (dx * ddy - dy * ddx) / np.hypot(dx, dy) ** 3
    x[-1], y[-1], kap[-1] = x[0], y[0], kap[0]
    th[-1] = th[0] + 2.0 * math.pi * round((th[-1] - th[0]) / (2.0 * math.pi))
    # Fit quality and per-point widths at each point's station.
    px, py = (np.asarray(a) for a in splev(u[:-1], tck))
    resid = np.hypot(px - pts[:, 0], py - pts[:, 1])
    s_pts = np.interp(u[:-1], fine, s_fine)
    w_right = np.interp(s_nodes, s_pts, pts[:, 2], period=length)
    w_left = np.interp(s_nodes, s_pts, pts[:, 3], period=length)
    w_left, w_right = _clip_inner_width(where, s_nodes, kap, w_left, w_right)
    return Road(name, True, length, s_nodes, x, y, th, kap, w_left, w_right, source=source,
                fit_rms_m=float(np.sqrt(np.mean(resid ** 2))), fit_max_m=float(resid.max()))


def _clip_inner_width(where: str, s: np.ndarray, kap: np.ndarray, w_left: np.ndarray,
                      w_right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Keep the inner edge within :data:`MAX_INNER_WIDTH_OF_RADIUS` of the
    smallest radius of curvature (same turning sense) found within one road
    width along the centreline: beyond a centre of curvature the Frenet
    frame folds (points there have no unique (s, d)). Clipped stretches are
    logged."""
    from scipy.ndimage import maximum_filter1d

    h = float(s[1] - s[0])
    reach = 2 * int(math.ceil(float(np.max(w_left + w_right)) / h)) + 1
    k_left = maximum_filter1d(np.maximum(kap[:-1], 0.0), reach, mode="wrap")
    k_right = maximum_filter1d(np.maximum(-kap[:-1], 0.0), reach, mode="wrap")
    k_left, k_right = np.append(k_left, k_left[0]), np.append(k_right, k_right[0])
    w_left_c = np.minimum(w_left, MAX_INNER_WIDTH_OF_RADIUS / np.maximum(k_left, 1e-12))
    w_right_c = np.minimum(w_right, MAX_INNER_WIDTH_OF_RADIUS / np.maximum(k_right, 1e-12))
    limit = np.where(kap > 0, w_left_c, w_right_c)
    cut = np.maximum(w_left - w_left_c, w_right - w_right_c)
    if np.any(cut > 0):
        i = int(np.argmax(cut))
        log.warning("%s: width on the inside of a corner clipped to %.0f%% of the nearby radius "
                    "of curvature over %.1f m of the centreline (most at s = %.1f m: width "
                    "%.2f -> %.2f m)", where, 100 * MAX_INNER_WIDTH_OF_RADIUS,
                    float(np.sum(cut > 0) * h), s[i], w_left[i] if kap[i] > 0 else w_right[i], limit[i])
    return w_left_c, w_right_c


def load_csv(path: str | Path) -> Road:
    """Read a TUM racetrack-database CSV (closed loop) into a smoothed road
    (see :func:`road_from_points`); the road is named after the file."""
    path = Path(path)
    rows = read_tum_csv(path)
    return road_from_points(path.stem, rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3], source=str(path))


# ----------------------------------------------------------------------- loading

def shipped_tracks() -> list[str]:
    """Names of the tracks in the project's ``tracks/`` folder."""
    return sorted({p.stem for p in TRACKS_DIR.glob("*.yaml")} | {p.stem for p in TRACKS_DIR.glob("*.csv")})


def load_road(name_or_path: str | Path) -> Road:
    """Load a track: a shipped name (``"uturn"``) or a path to a ``.yaml`` /
    ``.yml`` segment file or a ``.csv`` point file.

    Raises:
        RoadError: unknown name, missing file, wrong suffix, or bad content.
    """
    text = str(name_or_path)
    path = Path(text)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        if not path.is_file():
            raise RoadError(f"{path}: track file not found")
        return load_csv(path)
    if not suffix and "/" not in text and (TRACKS_DIR / f"{text}.csv").is_file():
        return load_csv(TRACKS_DIR / f"{text}.csv")
    if suffix and suffix not in (".yaml", ".yml"):
        raise RoadError(f"{path}: a track file must end in .yaml, .yml or .csv")
    try:
        resolved = resolve_named_file(name_or_path, TRACKS_DIR, "track")
    except ConfigError as exc:
        raise RoadError(str(exc)) from None
    return load_segment_yaml(resolved)
