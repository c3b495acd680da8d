"""A raster of the road for the planner's hot loop.

The search checks tens of thousands of footprint corners per cycle; projecting
each onto the centreline (:meth:`planner.road.Road.to_frenet`) is exact but
slow. :class:`RoadRaster` samples the exact Frenet coordinates ``s``, ``d``
and the signed edge distance ``e`` (positive inside the road) once, on a
regular grid of nodes covering the road, and interpolates them bilinearly.
``e`` is piecewise linear in ``d`` and ``d`` is smooth on the road, so the
interpolation error of ``d`` and, near the edges, of ``e`` is at most about
``cell^2 / (8 R)``, R the distance to the centre of curvature (millimetres
for a 0.5 m cell and R >= 10 m; derived and checked in
``tests/planner/test_raster.py``); along the centreline, where ``e`` has a
ridge, the raster's ``e`` is lower than the exact one (on the safe side).
``s`` has an error of the same order where the curvature is smooth, but
across a straight/arc junction of a segment track its gradient jumps, and
there its error reaches a few centimetres (up to ``cell sqrt(2) / 4 * (g -
1)``, ``g = 1 / (1 - kappa d)``). The planner keeps a small margin on top
and the chosen plan is re-checked with the exact rule.

The grid is stored as square tiles (only tiles near the road exist), so a
long circuit costs memory in proportion to its length, not its bounding box.
Points outside every tile count as far off the road.
"""
from __future__ import annotations

import ctypes
import logging

import numpy as np

from esm.common.compiled import compiled_library
from planner.road import OPEN_EXTENSION_M, Road

log = logging.getLogger(__name__)

#: Edge distance [m] reported off the raster (far off the road).
OFF_RASTER_E_M = -100.0

#: C of :meth:`RoadRaster.placed_min_edge`: the numpy arithmetic of
#: :meth:`RoadRaster.edge_distance` on rotated and shifted points, in the same
#: order, so the same numbers (compiled without fused multiply-adds); a row's
#: minimum is NaN if any of its points is not finite, as numpy's.
_PLACED_MIN_EDGE_C = r"""
#include <math.h>

static long long floor_div(long long a, long long b) {
  long long q = a / b;
  return (a % b != 0 && a < 0) ? q - 1 : q;
}

int placed_min_edge(const double* bx, const double* by, long long rows, long long cols,
                    double x0, double y0, double c0, double s0,
                    const double* table, const long long* tile_base, long long ntx, long long nty,
                    double ox, double oy, double h, long long T, long long stride, int shift, double* out) {
  long long i, j;
  for (i = 0; i < rows; ++i) {
    double m = INFINITY;
    int nan = 0;
    for (j = 0; j < cols; ++j) {
      double px = bx[i * cols + j], py = by[i * cols + j];
      double x = x0 + c0 * px - s0 * py;
      double y = y0 + s0 * px + c0 * py;
      double gx = (x - ox) / h, gy = (y - oy) / h;
      double fx0, fy0, fx, fy, v00, v10, v01, v11, e;
      long long ix, iy, tx, ty, row, col, base;
      if (!(fabs(gx) < 4e18) || !(fabs(gy) < 4e18)) { nan = 1; continue; }
      fx0 = floor(gx); fy0 = floor(gy);
      fx = gx - fx0; fy = gy - fy0;
      ix = (long long) fx0; iy = (long long) fy0;
      if (shift >= 0) { tx = ix >> shift; ty = iy >> shift; }   /* GCC and Clang: arithmetic shift */
      else { tx = floor_div(ix, T); ty = floor_div(iy, T); }
      row = (ty < -1 ? -1 : (ty > nty ? nty : ty)) + 1;
      col = (tx < -1 ? -1 : (tx > ntx ? ntx : tx)) + 1;
      base = tile_base[row * (ntx + 2) + col] + (iy - ty * T) * stride + (ix - tx * T);
      v00 = table[base]; v10 = table[base + 1]; v01 = table[base + stride]; v11 = table[base + stride + 1];
      e = (v00 + (v10 - v00) * fx) * (1.0 - fy) + (v01 + (v11 - v01) * fx) * fy;
      if (e != e) nan = 1;
      else if (e < m) m = e;
    }
    out[i] = nan ? NAN : m;
  }
  return 0;
}
"""


class RoadRaster:
    """Bilinear raster of (s, d, edge distance) over the road.

    Args:
        road: the road.
        cell_m: node spacing of the raster [m].
        tile_cells: cells per tile side.
        pad_m: extra width around the road edges that is rastered [m].
        compiled: compile :meth:`placed_min_edge` to C (cached on disk;
            the same numbers as numpy); without a compiler numpy is used.
    """

    def __init__(self, road: Road, cell_m: float = 0.5, tile_cells: int = 64, pad_m: float = 4.0,
                 compiled: bool = False):
        self.road = road
        self.cell_m = float(cell_m)
        self.tile_cells = int(tile_cells)
        T, h = self.tile_cells, self.cell_m
        tile_m = T * h
        # Which tiles does the road touch?  Sample the road surface densely.
        if road.closed:
            s_lo, s_hi = 0.0, road.length_m
        else:
            s_lo, s_hi = -OPEN_EXTENSION_M, road.length_m + OPEN_EXTENSION_M
        s = np.arange(s_lo, s_hi + 1.0, 1.0)
        frac = np.linspace(0.0, 1.0, 13)
        d = (-(road.w_right(s) + pad_m))[:, None] + (road.w_left(s) + road.w_right(s) + 2 * pad_m)[:, None] * frac
        px, py = road.to_cartesian(np.broadcast_to(s[:, None], d.shape), d)
        tx, ty = np.floor(px / tile_m).astype(np.int64), np.floor(py / tile_m).astype(np.int64)
        # Include the 8 neighbours so footprints near a tile border are covered.
        pairs = set()
        for a, b in set(zip(tx.ravel().tolist(), ty.ravel().tolist())):
            for da in (-1, 0, 1):
                for db in (-1, 0, 1):
                    pairs.add((a + da, b + db))
        pairs = sorted(pairs)
        ta = np.array([p[0] for p in pairs]); tb = np.array([p[1] for p in pairs])
        self._tx0, self._ty0 = int(ta.min()), int(tb.min())
        ntx, nty = int(ta.max()) - self._tx0 + 1, int(tb.max()) - self._ty0 + 1
        self._ntx, self._nty = ntx, nty
        # Tile ids (0 = no tile), flat, with a border of empty tiles all round:
        # a tile index clipped to [-1, ntx] x [-1, nty] then never misses the table.
        n = len(pairs)
        tile_id = np.zeros((nty + 2, ntx + 2), dtype=np.int64)
        tile_id[tb - self._ty0 + 1, ta - self._tx0 + 1] = np.arange(1, n + 1)
        self._tile_id_flat = tile_id.ravel()
        # Tiles of a power-of-two side locate with shifts and masks (the same
        # integers as floor division and remainder, negative ones included).
        self._shift = T.bit_length() - 1 if T & (T - 1) == 0 else None
        # Node coordinates of every tile: (n, T+1, T+1) [row = y, column = x].
        k = np.arange(T + 1) * h
        nx = (ta * tile_m)[:, None, None] + k[None, None, :]
        ny = (tb * tile_m)[:, None, None] + k[None, :, None]
        nx, ny = np.broadcast_arrays(nx, ny)
        ns, nd = road.to_frenet(nx, ny)
        ne = road.edge_distance(ns, nd)
        # Far from the road the projection means nothing: clamp to "off road".
        ne = np.maximum(ne, OFF_RASTER_E_M)
        if road.closed:
            # Unwrap s inside each tile around its most on-road node, so the
            # bilinear interpolation never mixes s ~ 0 with s ~ length.
            ref = ns.reshape(n, -1)[np.arange(n), np.argmax(ne.reshape(n, -1), axis=1)]
            ns = road.unwrap_progress(ns, ref[:, None, None])
        self._stride = T + 1
        size = (T + 1) * (T + 1)
        pad = np.zeros(size)
        self._s = np.concatenate([pad, ns.ravel()])
        self._d = np.concatenate([pad, nd.ravel()])
        self._e = np.concatenate([np.full(size, OFF_RASTER_E_M), ne.ravel()])
        self._origin_x = self._tx0 * tile_m
        self._origin_y = self._ty0 * tile_m
        self._tile_size = size
        self._tile_base_flat = self._tile_id_flat * size                # first node of each tile
        self._placed_c = None
        if compiled:
            built = compiled_library("placed_min_edge", _PLACED_MIN_EDGE_C)
            if built.library is None:
                log.warning("road raster: numpy for the footprint check (%s)", built.reason)
            else:
                fn = ctypes.CDLL(str(built.library)).placed_min_edge
                i64 = ctypes.c_longlong
                vp = ctypes.c_void_p                            # addresses of float64 / int64 arrays
                fn.argtypes = [vp, vp, i64, i64, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                               ctypes.c_double, vp, vp, i64, i64, ctypes.c_double,
                               ctypes.c_double, ctypes.c_double, i64, i64, ctypes.c_int, vp]
                self._placed_c = fn
                self._c_table = self._e.ctypes.data                 # the arrays live as long as the raster
                self._c_tiles = self._tile_base_flat.ctypes.data
        log.debug("road raster of %s: %d tiles of %.0f m, %d nodes", road.name, n, tile_m, n * size)

    def _locate(self, x: np.ndarray, y: np.ndarray):
        """Flat index of the lower-left node of each point's cell, and the
        fractional position inside the cell."""
        h, T = self.cell_m, self.tile_cells
        gx = (x - self._origin_x) / h
        gy = (y - self._origin_y) / h
        ix = np.floor(gx)
        iy = np.floor(gy)
        fx = gx - ix
        fy = gy - iy
        ix = ix.astype(np.int64)
        iy = iy.astype(np.int64)
        if self._shift is not None:
            tx, ty = ix >> self._shift, iy >> self._shift
            lx, ly = ix & (T - 1), iy & (T - 1)
        else:
            tx, ty = ix // T, iy // T
            lx, ly = ix - tx * T, iy - ty * T
        # Tiles beyond the table clip onto its empty border (tile 0).
        row = np.minimum(np.maximum(ty, -1), self._nty) + 1
        col = np.minimum(np.maximum(tx, -1), self._ntx) + 1
        base = self._tile_base_flat[row * (self._ntx + 2) + col] + ly * self._stride + lx
        return base, fx, fy

    def _interp(self, table: np.ndarray, base, fx, fy):
        st = self._stride
        v00 = table[base]
        v10 = table[base + 1]
        v01 = table[base + st]
        v11 = table[base + st + 1]
        return (v00 + (v10 - v00) * fx) * (1.0 - fy) + (v01 + (v11 - v01) * fx) * fy

    def edge_distance(self, x, y) -> np.ndarray:
        """Signed distance [m] of points (x, y) [m] to the nearer road edge,
        positive inside (interpolated)."""
        base, fx, fy = self._locate(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        return self._interp(self._e, base, fx, fy)

    def placed_min_edge(self, x0: float, y0: float, c0: float, s0: float, bx: np.ndarray,
                        by: np.ndarray) -> np.ndarray:
        """(C,) smallest :meth:`edge_distance` [m] over each row of points
        ``(bx, by)`` (C, P) [m] given in a frame at ``(x0, y0)`` [m] rotated
        by the angle whose cosine and sine are ``c0, s0`` (the point is
        ``(x0 + c0 bx - s0 by, y0 + s0 bx + c0 by)``). Compiled when the raster
        was built with ``compiled``: the same numbers."""
        if self._placed_c is None:
            return self.edge_distance(x0 + c0 * bx - s0 * by, y0 + s0 * bx + c0 * by).min(axis=1)
        bx = np.ascontiguousarray(bx, dtype=np.float64)
        by = np.ascontiguousarray(by, dtype=np.float64)
        if bx.ndim != 2 or by.shape != bx.shape:
            raise ValueError(f"bx and by must be (C, P) arrays of one shape, got {bx.shape} and {by.shape}")
        rows, cols = bx.shape
        out = np.empty(rows)
        if rows == 0:
            return out
        self._placed_c(bx.ctypes.data, by.ctypes.data, rows, cols, x0, y0, c0, s0,
                       self._c_table, self._c_tiles, self._ntx, self._nty, self._origin_x, self._origin_y,
                       self.cell_m, self.tile_cells, self._stride,
                       -1 if self._shift is None else self._shift, out.ctypes.data)
        return out

    def frenet(self, x, y):
        """Interpolated ``(s, d, e)`` [m] at points (x, y) [m]; for a closed
        road ``s`` is within a few metres of [0, length) (wrap it, or unwrap
        it against a reference, before use)."""
        base, fx, fy = self._locate(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        return (self._interp(self._s, base, fx, fy), self._interp(self._d, base, fx, fy),
                self._interp(self._e, base, fx, fy))
