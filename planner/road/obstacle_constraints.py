"""Obstacle constraints of the optimisation problems, one definition for both
the minimum-time OCP (:mod:`ocp.transcription`) and the planner's
refinement (:mod:`planner.refine`). The planner never imports ``ocp``, so
the builder lives here, beside the obstacles it is about
(:mod:`planner.road.obstacles`).

**The car as discs.** The ``length x width`` footprint is covered by ``n``
discs of radius ``rho = sqrt((width/2)^2 + (length/(2n))^2)`` centred on the
body axis at ``a_i = -length/2 + (i + 1/2) length/n`` (:class:`DiscCover`):
disc ``i`` holds the slice ``|x - a_i| <= length/(2n)`` of the rectangle
(its corners lie on the circle), so the union of the discs contains the
rectangle. A disc is clear of an obstacle when its centre keeps ``rho``
from it.

**The obstacle's distance.** Every convex piece of an obstacle
(:meth:`planner.road.obstacles.Obstacle.pieces`: a disc, or a convex
polygon) is passed as numbers in one layout (:func:`piece_parameters`):
``V`` vertices, the outward normal and offset of each edge, and a radius
(a disc is one vertex with its radius). :func:`signed_distance` is the
exact signed distance of a point from such a piece, in CasADi: outside,
the square root of the least squared distance to the edges (point-to-
segment, the nearest point clamped to the edge); inside a polygon, the
largest edge-line distance (negative). It is continuous everywhere and
continuously differentiable outside the piece, where the constraints live
(the edge and vertex regions meet with equal gradients).

**Between the evaluation points** (:func:`clearance_rows`). The constraints
are evaluated at poses ``P_0 .. P_M`` along the path. Between two
consecutive poses A and B, each disc centre is taken to move along its
chord, of length ``D``. The disc at any point of that chord lies inside
the union of the discs of radius ``R = sqrt(rho^2 + D^2/4)`` at the two
ends (the two circles cross on the chord's bisector at height ``rho``).
The distance is 1-Lipschitz, so the swept disc is clear if both ends keep
``R``, that is ``rho + delta`` with ``delta = sqrt(rho^2 + D^2/4) - rho``
(about ``D^2 / (8 rho)``: 7 mm for ``D = 0.25 m``). Each pose's row
subtracts the ``delta`` of both of its chords, which covers both:
``sd(c) - rho - delta_before - delta_after >= margin``. ``D`` is an
expression of the poses, so the inflation is exact for the solution,
not a bound guessed beforehand. What it leaves out is the bend of the
path between two poses (a sagitta of ``D^2 kappa / 8``, well under a
millimetre at the spacings used); the margin covers it.

**The side** (:func:`choose_sides`). Outside an obstacle is not convex, and
a solver that has to decide on which side to pass it may swing from one
to the other. So the side is decided beforehand, from a reference path
(a first guess, or a planned path): the sign of the path's lateral offset
from the middle of the obstacle's cross-section, over the stations the
obstacle covers. If that side leaves no room for the car and the other
does, the other side; an obstacle's own ``side`` key (a file's choice)
overrides both. The room the car needs beside an obstacle is the width of
its disc cover, a margin each side, and the sagitta of its length on the
road's curvature there, ``length^2 |kappa| / 8`` (a straight car on an
arc). The side then enters as
a lateral bound on the centre of gravity at every station where the
obstacle has a cross-section (:func:`cross_sections`): ``n >= d_hi(s)``
(left) or ``n <= d_lo(s)`` (right). The bound is implied by "no contact
and on that side" (the CoG is inside the car), so it removes only the
other side's solutions: it is linear and cuts nothing off.

Units: metres and radians throughout.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Sequence

import casadi as ca
import numpy as np

from planner.errors import RoadError
from planner.road.obstacles import ConvexPiece, Obstacle

#: Offset of a padded edge [m]: an edge line so far away that it never
#: decides the inside test (a polygon's padding, and the one edge of a disc).
_FAR_M = 1.0e6
#: Guard of the divisions and square roots of :func:`signed_distance` [m^2].
_TINY_M2 = 1.0e-12
#: Station step [m] of the cross-sections that choose a side.
SIDE_STEP_M = 0.1
#: How far beyond the road's edges a cross-section is looked for [m].
_CROSS_SLACK_M = 2.0
#: Allowed values of a side.
SIDES = ("left", "right")


@dataclasses.dataclass(frozen=True)
class DiscCover:
    """Discs whose union contains the car's footprint (module doc).

    Attributes:
        offsets_m: centres along the body axis from the CoG [m], rear to front.
        radius_m: radius of every disc [m].
    """

    offsets_m: tuple[float, ...]
    radius_m: float

    @classmethod
    def of(cls, length_m: float, width_m: float, n_discs: int) -> "DiscCover":
        """The cover of a ``length_m x width_m`` [m] rectangle centred on the
        CoG by ``n_discs`` equal discs on its axis."""
        if n_discs < 1:
            raise ValueError(f"a disc cover needs at least one disc, got {n_discs}")
        half = 0.5 * float(length_m) / n_discs
        offsets = tuple(-0.5 * float(length_m) + (2 * i + 1) * half for i in range(n_discs))
        return cls(offsets, math.hypot(0.5 * float(width_m), half))

    @property
    def reach_m(self) -> float:
        """Farthest point of the discs from the CoG [m]."""
        return max(abs(a) for a in self.offsets_m) + self.radius_m

    def centres(self, x, y, psi) -> tuple[np.ndarray, np.ndarray]:
        """Disc centres (..., n) [m] of cars at ``(x, y, psi)`` [m, m, rad] (numpy)."""
        x, y, psi = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x, y, psi)))
        a = np.asarray(self.offsets_m)
        return x[..., None] + a * np.cos(psi)[..., None], y[..., None] + a * np.sin(psi)[..., None]


# ------------------------------------------------------------------ pieces as numbers

def piece_vertex_count(piece: ConvexPiece) -> int:
    """Vertices of a piece in the layout of :func:`piece_parameters` (1 for a disc)."""
    return 1 if piece.radius_m > 0.0 else len(piece.vertices)


def piece_size(n_vertices: int) -> int:
    """Numbers of one piece in the layout of :func:`piece_parameters`."""
    return 5 * int(n_vertices) + 1


def piece_parameters(piece: ConvexPiece, n_vertices: int) -> np.ndarray:
    """The piece as ``5 V + 1`` numbers (``V = n_vertices`` >= its own
    count): vertex x [m] (V), vertex y [m] (V), edge normal x (V), edge
    normal y (V), edge offset [m] (V; the edge ``j -> j+1`` is the line
    ``n . p = b``, outward normal), radius [m]. Extra vertices repeat the
    last one; their zero-length edges have a zero normal and an offset that
    never decides the inside test. A disc is its centre (repeated), with
    its radius.

    Raises:
        ValueError: ``n_vertices`` below the piece's own count.
    """
    V = int(n_vertices)
    own = piece_vertex_count(piece)
    if V < own:
        raise ValueError(f"a piece of {own} vertices does not fit in {V}")
    v = np.asarray(piece.vertices, dtype=float)[:own]
    v = np.vstack([v, np.repeat(v[-1:], V - own, axis=0)])
    e = np.roll(v, -1, axis=0) - v
    length = np.hypot(e[:, 0], e[:, 1])
    real = length > 0.0
    nrm = np.zeros((V, 2))
    nrm[real] = np.column_stack([e[real, 1], -e[real, 0]]) / length[real, None]
    b = np.where(real, np.einsum("ij,ij->i", nrm, v), _FAR_M)
    if piece.radius_m > 0.0:
        b[0] = -_FAR_M                                  # a disc is never "inside" by the polygon rule
    return np.concatenate([v[:, 0], v[:, 1], nrm[:, 0], nrm[:, 1], b, [float(piece.radius_m)]])


def far_parameters(n_vertices: int, x_m: float = 1.0e5, y_m: float = 1.0e5) -> np.ndarray:
    """A point far away, ``(x_m, y_m)`` [m] (an unused slot of a fixed-size problem)."""
    p = piece_parameters(ConvexPiece.disc(x_m, y_m, 1.0), n_vertices)
    p[-1] = 0.0
    return p


def split_piece(piece: ConvexPiece, max_vertices: int) -> list[ConvexPiece]:
    """The piece as convex pieces of at most ``max_vertices`` (>= 3)
    vertices (a fan from its first vertex; a disc or a small polygon as it is)."""
    if piece.radius_m > 0.0 or len(piece.vertices) <= max_vertices:
        return [piece]
    v = np.asarray(piece.vertices, dtype=float)
    out, start = [], 1
    while start < len(v) - 1:
        stop = min(start + max_vertices - 2, len(v) - 1)
        out.append(ConvexPiece.convex(np.vstack([v[:1], v[start:stop + 1]])))
        start = stop
    return out


def signed_distance(px: Any, py: Any, p: Any, n_vertices: int) -> Any:
    """Signed distance [m] of the point ``(px, py)`` [m] from the piece of
    parameters ``p`` (:func:`piece_parameters`; numbers or CasADi
    symbols), as a CasADi expression: positive outside, negative inside
    (module doc)."""
    V = int(n_vertices)
    vx, vy, nx, ny, b, r = p[0:V], p[V:2 * V], p[2 * V:3 * V], p[3 * V:4 * V], p[4 * V:5 * V], p[5 * V]
    d2 = inside = None
    for j in range(V):
        k = (j + 1) % V
        ex, ey = vx[k] - vx[j], vy[k] - vy[j]
        wx, wy = px - vx[j], py - vy[j]
        t = ca.fmin(ca.fmax((wx * ex + wy * ey) / (ex * ex + ey * ey + _TINY_M2), 0.0), 1.0)
        qx, qy = wx - t * ex, wy - t * ey
        dj = qx * qx + qy * qy
        hj = nx[j] * px + ny[j] * py - b[j]
        d2 = dj if d2 is None else ca.fmin(d2, dj)
        inside = hj if inside is None else ca.fmax(inside, hj)
    return ca.if_else(inside < 0.0, inside, ca.sqrt(d2 + _TINY_M2)) - r


def clearance_rows(poses: Sequence[tuple[Any, Any, Any, Any]], cover: DiscCover, p: Any,
                   n_vertices: int) -> list[Any]:
    """The constraint rows of a path against one piece (module doc, "between
    the evaluation points"): for every pose ``(x, y, cos psi, sin psi)``
    (CoG [m] and heading, in path order) and every disc of ``cover``, in
    that order, ``sd(centre) - rho - delta_before - delta_after``, to be
    kept >= the margin [m]. ``p``: the piece's parameters
    (:func:`piece_parameters` of ``n_vertices``)."""
    rho = cover.radius_m
    centres = [[(x + a * c, y + a * s) for a in cover.offsets_m] for x, y, c, s in poses]
    delta = []
    for m in range(len(poses) - 1):
        row = []
        for (xa, ya), (xb, yb) in zip(centres[m], centres[m + 1]):
            dx, dy = xb - xa, yb - ya
            row.append(ca.sqrt(rho * rho + 0.25 * (dx * dx + dy * dy)) - rho)
        delta.append(row)
    out = []
    for m, cm in enumerate(centres):
        for i, (cx, cy) in enumerate(cm):
            g = signed_distance(cx, cy, p, n_vertices) - rho
            if m > 0:
                g = g - delta[m - 1][i]
            if m < len(delta):
                g = g - delta[m][i]
            out.append(g)
    return out


# ------------------------------------------------------------------ cross-sections and sides

def cross_sections(piece: ConvexPiece, cx: np.ndarray, cy: np.ndarray, nx: np.ndarray, ny: np.ndarray,
                   t_lo: np.ndarray, t_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where the lines ``(cx, cy) + t (nx, ny)`` (unit normals; arrays of one
    shape) cross the piece, for ``t`` in ``[t_lo, t_hi]`` [m]: ``(lo, hi)``
    [m], NaN where a line misses it (numpy)."""
    cx, cy, nx, ny, t_lo, t_hi = np.broadcast_arrays(*(np.asarray(a, dtype=float)
                                                       for a in (cx, cy, nx, ny, t_lo, t_hi)))
    if piece.radius_m > 0.0:
        qx, qy = piece.vertices[0, 0] - cx, piece.vertices[0, 1] - cy
        tc = qx * nx + qy * ny
        perp2 = qx * qx + qy * qy - tc * tc
        half = np.sqrt(np.maximum(piece.radius_m ** 2 - perp2, 0.0))
        lo, hi = tc - half, tc + half
        miss = perp2 > piece.radius_m ** 2
    else:
        lo, hi = np.full(cx.shape, -np.inf), np.full(cx.shape, np.inf)
        miss = np.zeros(cx.shape, dtype=bool)
        for (enx, eny), v in zip(piece.normals, piece.vertices):
            rate = enx * nx + eny * ny
            room = enx * v[0] + eny * v[1] - (enx * cx + eny * cy)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = room / rate
            hi = np.where(rate > 1e-12, np.minimum(hi, t), hi)
            lo = np.where(rate < -1e-12, np.maximum(lo, t), lo)
            miss |= (np.abs(rate) <= 1e-12) & (room < 0.0)
    lo, hi = np.maximum(lo, t_lo), np.minimum(hi, t_hi)
    miss |= ~(lo <= hi)
    return np.where(miss, np.nan, lo), np.where(miss, np.nan, hi)


def road_frames(road: Any, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Centreline point ``(cx, cy)`` [m] and unit left normal ``(nx, ny)`` of
    ``road`` at stations ``s`` [m] (as :meth:`planner.road.Road.to_cartesian` places offsets)."""
    s = np.asarray(s, dtype=float)
    cx, cy = (np.asarray(a, dtype=float) for a in road.to_cartesian(s, np.zeros_like(s)))
    lx, ly = (np.asarray(a, dtype=float) for a in road.to_cartesian(s, np.ones_like(s)))
    return cx, cy, lx - cx, ly - cy


def obstacle_cross_sections(obstacle: Obstacle, road: Any, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest lateral offset [m] of ``obstacle`` on the normal of
    the road at each station ``s`` [m] (within the road and
    :data:`_CROSS_SLACK_M` beyond), NaN where it has none."""
    s = np.asarray(s, dtype=float)
    cx, cy, nx, ny = road_frames(road, s)
    t_lo = -np.asarray(road.w_right(s), dtype=float) - _CROSS_SLACK_M
    t_hi = np.asarray(road.w_left(s), dtype=float) + _CROSS_SLACK_M
    lo, hi = np.full(s.shape, np.nan), np.full(s.shape, np.nan)
    for piece in obstacle.pieces():
        a, b = cross_sections(piece, cx, cy, nx, ny, t_lo, t_hi)
        lo, hi = np.fmin(lo, a), np.fmax(hi, b)
    return lo, hi


@dataclasses.dataclass(frozen=True)
class SideChoice:
    """On which side a path passes one obstacle.

    Attributes:
        index: the obstacle's position in ``road.obstacles``.
        side: ``"left"`` (the obstacle on the car's right) or ``"right"``.
        source: why: ``"file"`` (the obstacle's ``side`` key), ``"reference"``
            (the reference path's side), ``"room"`` (the reference's side
            leaves the car no room; the other does).
        reference_offset_m: the reference path's mean lateral offset from the
            middle of the obstacle's cross-sections [m] (NaN without one).
        room_left_m, room_right_m: the narrowest gap between the obstacle and
            the left and right edges over its stations [m].
        need_m: the largest room the car needs beside it there [m].
    """

    index: int
    side: str
    source: str
    reference_offset_m: float
    room_left_m: float
    room_right_m: float
    need_m: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (NaN as None)."""
        out = dataclasses.asdict(self)
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}


def _stations(obstacle: Obstacle, step_m: float) -> np.ndarray:
    lo, hi = float(obstacle.s_lo_m), float(obstacle.s_hi_m)
    n = max(3, int(math.ceil((hi - lo) / step_m)) + 1)
    return np.linspace(lo, hi, n)


def choose_sides(obstacles: Sequence[Obstacle], road: Any, reference_d: Callable[[np.ndarray], np.ndarray],
                 cover: DiscCover, length_m: float, margin_m: float,
                 indices: Sequence[int] | None = None) -> list[SideChoice]:
    """The side to pass each obstacle on (module doc, "the side").

    Args:
        obstacles: the road's obstacles.
        road: the road (stations, widths, curvature, ``to_cartesian``).
        reference_d: lateral offset [m] of the reference path at stations of
            the road (``s`` as in the obstacles' ``s_lo_m``..``s_hi_m``: the
            function does any unwrapping); NaN where it has none.
        cover: the car's disc cover; ``length_m``: its length [m];
            ``margin_m``: clearance kept on each side [m].
        indices: the obstacles to decide (default all).

    Raises:
        RoadError: an obstacle that leaves the car no room on either side
            (the message names it and the gaps).
    """
    out = []
    for k in (range(len(obstacles)) if indices is None else indices):
        o = obstacles[k]
        s = _stations(o, SIDE_STEP_M)
        lo, hi = obstacle_cross_sections(o, road, s)
        has = np.isfinite(lo)
        if not np.any(has):                      # thinner than the station step: look at its middle
            s = np.array([0.5 * (o.s_lo_m + o.s_hi_m)])
            lo, hi = obstacle_cross_sections(o, road, s)
            has = np.isfinite(lo)
        if not np.any(has):
            continue
        s, lo, hi = s[has], lo[has], hi[has]
        need_s = (2.0 * (cover.radius_m + float(margin_m))
                  + float(length_m) ** 2 * np.abs(np.asarray(road.kappa(s), dtype=float)) / 8.0)
        gap_left = np.asarray(road.w_left(s), dtype=float) - hi
        gap_right = lo + np.asarray(road.w_right(s), dtype=float)
        room_left, room_right, need = float(np.min(gap_left)), float(np.min(gap_right)), float(np.max(need_s))
        d = np.asarray(reference_d(s), dtype=float)
        ok = np.isfinite(d)
        offset = float(np.mean(d[ok] - 0.5 * (lo[ok] + hi[ok]))) if np.any(ok) else math.nan
        fits = {"left": bool(np.all(gap_left >= need_s)), "right": bool(np.all(gap_right >= need_s))}
        own = getattr(o, "side", None)
        if own is not None:
            side, source = own, "file"
            if not fits[side]:
                raise RoadError(f"{o.label or f'obstacle {k + 1}'}: its side '{side}' leaves the car no room "
                                f"(gap {room_left if side == 'left' else room_right:.2f} m, the car needs "
                                f"{need:.2f} m)")
        else:
            side = "left" if (offset > 0.0 if math.isfinite(offset) else room_left >= room_right) else "right"
            source = "reference"
            if not fits[side]:
                if not fits["right" if side == "left" else "left"]:
                    raise RoadError(f"{o.label or f'obstacle {k + 1}'}: leaves the car no room on either side "
                                    f"(gaps {room_left:.2f} m left and {room_right:.2f} m right, the car needs "
                                    f"{need:.2f} m)")
                side, source = ("right" if side == "left" else "left"), "room"
        out.append(SideChoice(k, side, source, offset, room_left, room_right, need))
    return out
