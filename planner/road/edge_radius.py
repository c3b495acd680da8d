"""How tightly the inside edges curve near a point: the search's sagitta bound.

The search checks a primitive's footprint corners at a few sub-steps and
keeps them ``chord^2 / (8 R)`` further inside the edges than the margin, so
that the straight chord between two checked positions cannot cut into an
inside edge of radius ``R`` or more (``chord`` the longest distance between
two checked positions of one corner, [m]). Only an inside edge can be cut:
the outside edge of a bend bounds a convex region.

With ``R`` the tightest inside edge of the whole road, one hairpin sets it
for every straight: on Norisring the hairpin's inside edge has a radius of
0.92 m, so every primitive at 27 m/s had to keep 0.9 m more clearance
everywhere on the lap. :class:`InsideEdgeRadius` gives the tightest
inside-edge radius within a reach [m] of a point instead. The chords of a
primitive from a node lie within the primitive's reach of the node's centre
of gravity, and the edge that a chord could cut lies within a chord's length
of it, so the local value bounds every sagitta the global one did.

It is a coarse grid (``cell_m``) of the inside-edge radii of the road's
sampled edge points, each cell holding the smallest radius of the points
within ``reach_m`` of any point of the cell (a square neighbourhood, which
holds the disc). The grid covers every curved edge point and its reach, so
a point off the grid has no bend within reach (inf).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import minimum_filter

from planner.road.protocol import RoadLike


def inside_edge_points(road: RoadLike, ds_m: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions ``x, y`` [m] of the inside edge at the road's stations ``ds_m``
    [m] apart and its radius there [m] (``1/|kappa| - w_inside``; inf on a
    straight)."""
    smp = road.sample(ds_m)
    k = np.abs(smp.kappa_1pm)
    left = smp.kappa_1pm > 0
    w_in = np.where(left, smp.w_left_m, smp.w_right_m)
    r_in = np.where(k > 1e-9, 1.0 / np.maximum(k, 1e-9) - w_in, np.inf)
    side = np.where(left, 1.0, -1.0) * w_in
    x = smp.x_m - np.sin(smp.theta_rad) * side
    y = smp.y_m + np.cos(smp.theta_rad) * side
    return x, y, r_in


class InsideEdgeRadius:
    """Tightest inside-edge radius [m] within ``reach_m`` [m] of a point,
    floored at ``floor_m`` [m] (module docstring).

    Args:
        road: the road.
        reach_m: how far from the queried point an edge counts [m].
        cell_m: the grid's cell [m] (a cell's value holds for every point in it).
        floor_m: lower bound of every value [m].
        ds_m: spacing of the sampled edge points [m].
    """

    def __init__(self, road: RoadLike, reach_m: float, cell_m: float = 4.0, floor_m: float = 1.0,
                 ds_m: float = 0.5) -> None:
        if not (reach_m >= 0.0 and cell_m > 0.0):
            raise ValueError(f"reach_m must be >= 0 and cell_m > 0, got {reach_m} and {cell_m}")
        x, y, r = inside_edge_points(road, ds_m)
        self.floor_m = float(floor_m)
        self.reach_m = float(reach_m)
        self.cell_m = float(cell_m)
        #: The road's tightest inside edge [m] (floored; inf on a straight road).
        self.global_m = max(self.floor_m, float(np.min(r))) if len(r) else math.inf
        curved = np.isfinite(r)
        x, y, r = x[curved], y[curved], r[curved]
        if not len(r):
            self._grid = None
            return
        # The grid covers every curved edge point and its reach, plus a cell.
        pad = self.reach_m + 2.0 * self.cell_m
        self._x0, self._y0 = float(np.min(x)) - pad, float(np.min(y)) - pad
        nx = int(math.ceil((float(np.max(x)) + pad - self._x0) / self.cell_m)) + 1
        ny = int(math.ceil((float(np.max(y)) + pad - self._y0) / self.cell_m)) + 1
        cells = np.full((nx, ny), np.inf)
        ix = ((x - self._x0) / self.cell_m).astype(np.intp)
        iy = ((y - self._y0) / self.cell_m).astype(np.intp)
        np.minimum.at(cells, (ix, iy), r)
        # A point anywhere in a cell is within reach of an edge point in any
        # cell up to ceil(reach / cell) cells away (in each axis).
        n = int(math.ceil(self.reach_m / self.cell_m))
        self._grid = np.maximum(minimum_filter(cells, size=2 * n + 1, mode="constant", cval=np.inf), self.floor_m)

    def at(self, x_m: float, y_m: float) -> float:
        """The tightest inside-edge radius [m] within the reach of ``(x_m, y_m)``
        (inf where no bend is that near, as everywhere off the grid)."""
        g = self._grid
        if g is None:
            return math.inf
        i = math.floor((x_m - self._x0) / self.cell_m)
        j = math.floor((y_m - self._y0) / self.cell_m)
        if not (0 <= i < g.shape[0] and 0 <= j < g.shape[1]):
            return math.inf
        return float(g[i, j])
