"""Static obstacles on a road: the shapes, their strict loading and the exact
distances from the car's footprint to them.

File format (an ``obstacles:`` list in a segment YAML track, or a sidecar
YAML file that holds only ``obstacles:`` and an optional ``description``,
for any track). Each item is a one-key mapping, as the track's segments are;
the key is the shape:

.. code-block:: yaml

    obstacles:
      - circle: {x_m: 42.6, y_m: 15.0, radius_m: 0.25}
      - circle: {s_m: 53.6, d_m: 2.4, radius_m: 0.25}            # road coordinates
      - rectangle: {x_m: 60, y_m: -2, length_m: 4.5, width_m: 1.9, heading_rad: 0.0}
      - rectangle: {s_m: 50, d_m: -2.5, length_m: 4.5, width_m: 1.9}  # heading relative to the road
      - polygon: {points: [[0, 0], [2, 0], [1, 1.5]]}             # [x_m, y_m] vertices
      - polygon: {sd_points: [[20, -5], [21, -5], [21, 5], [20, 5]]}  # [s_m, d_m] vertices

* ``circle``: centre and ``radius_m`` [m] > 0;
* ``rectangle``: centre, ``length_m`` and ``width_m`` [m] > 0, and
  ``heading_rad`` [rad] of its length axis (optional, default 0): from the
  x axis, counter-clockwise, when placed by ``x_m``/``y_m``; from the road's
  tangent at ``s_m`` when placed by ``s_m``/``d_m``;
* ``polygon``: at least 3 vertices, a simple polygon (its edges do not cross;
  either orientation), given as ``points`` ([x_m, y_m] pairs) or
  ``sd_points`` ([s_m, d_m] pairs, each mapped to x, y; the edges are
  straight in x, y between the mapped vertices).

Every shape may also carry ``side: left`` or ``side: right``: the side on
which an optimiser (the OCP, the refinement) must pass it, instead of the
side of its reference path (:mod:`planner.road.obstacle_constraints`).

A centre is given either by ``x_m`` and ``y_m`` [m] or by ``s_m`` and
``d_m`` [m] (arc length and lateral offset, left positive; MODEL.md section
3), never by both. Everything is resolved into x, y once, when the file is
loaded. Obstacles are numbered from 1 in their file; every error names the
file, the obstacle's number (and line) and the field: unknown or missing
keys, a size that is not > 0, a polygon that crosses itself, and an obstacle
that lies wholly off the road. (An obstacle that overlaps the car's start
pose is an error of the drive, :func:`planner.drive.drive`, which knows the
start.)

Geometry. Every shape keeps its exact geometry (:attr:`Circle.x_m`,
:meth:`Rectangle.corners`, :attr:`Polygon.points`, :meth:`Obstacle.polygon`
as a shapely polygon) and its range of stations ``s`` on the road
(:attr:`Obstacle.s_lo_m`, :attr:`Obstacle.s_hi_m`). For distances each is
split into convex pieces (a circle; a rectangle; a convex polygon, or the
triangles of a concave one). :func:`footprint_clearance` is the exact
distance [m] from car rectangles to the obstacles (closed form per piece:
point-to-box and point-to-segment distances plus a separating-axis test),
:class:`SweptCheck` the planner's test of a whole batch of primitives, with
the guarantee explained there.
"""
from __future__ import annotations

import ctypes
import dataclasses
import logging
import math
import weakref
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence, Union

import numpy as np

from esm.common.errors import ConfigError
from esm.common.strict_yaml import Field, check_mapping, read_yaml_mapping
from planner.errors import RoadError

if TYPE_CHECKING:
    from planner.road.frenet import Road

#: Spacing [m] of the boundary samples that place an obstacle on the road
#: (the off-road test and the s-range).
BOUNDARY_STEP_M = 0.05

#: Points of a circle's boundary used for the off-road test and the s-range
#: (at least; more for a large circle, to keep :data:`BOUNDARY_STEP_M`).
CIRCLE_SAMPLES = 64

#: Segments per quarter circle of :meth:`Circle.polygon` (a drawing; the
#: distances use the exact circle).
CIRCLE_QUAD_SEGS = 16

_CONVEX_TOL = 1e-12


# ------------------------------------------------------------------ pieces

@dataclasses.dataclass(frozen=True)
class ConvexPiece:
    """A convex part of an obstacle, for the distance kernels.

    Attributes:
        radius_m: > 0 for a disc (centre ``vertices[0]``), 0 for a polygon.
        vertices: (n, 2) vertices [m], counter-clockwise (one row for a disc).
        normals: (n, 2) outward unit normals of the edges ``i -> i+1`` (empty for a disc).
        centre: (2,) centre of the bounding circle [m].
        bound_m: radius of the bounding circle [m].
    """

    radius_m: float
    vertices: np.ndarray
    normals: np.ndarray
    centre: np.ndarray
    bound_m: float

    @classmethod
    def disc(cls, x_m: float, y_m: float, radius_m: float) -> "ConvexPiece":
        c = np.array([x_m, y_m], dtype=float)
        return cls(float(radius_m), c[None, :].copy(), np.zeros((0, 2)), c, float(radius_m))

    @classmethod
    def convex(cls, vertices: np.ndarray) -> "ConvexPiece":
        """A convex polygon from its vertices in counter-clockwise order."""
        v = np.ascontiguousarray(vertices, dtype=float)
        e = np.roll(v, -1, axis=0) - v
        n = np.column_stack([e[:, 1], -e[:, 0]]) / np.hypot(e[:, 0], e[:, 1])[:, None]
        centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
        return cls(0.0, v, n, centre, float(np.max(np.hypot(*(v - centre).T))))

    def moved(self, x0: float, y0: float, c0: float, s0: float) -> "ConvexPiece":
        """The piece in the frame at ``(x0, y0)`` [m] rotated by the angle of
        cosine ``c0`` and sine ``s0`` (world point ``p`` -> ``R^T (p - p0)``)."""
        def to_frame(p):
            dx, dy = p[..., 0] - x0, p[..., 1] - y0
            return np.stack([c0 * dx + s0 * dy, -s0 * dx + c0 * dy], axis=-1)

        n = self.normals
        normals = np.stack([c0 * n[:, 0] + s0 * n[:, 1], -s0 * n[:, 0] + c0 * n[:, 1]], axis=-1)
        return ConvexPiece(self.radius_m, to_frame(self.vertices), normals, to_frame(self.centre), self.bound_m)


def rectangle_piece_distance(px, py, psi, half_length_m: float, half_width_m: float,
                             piece: ConvexPiece) -> np.ndarray:
    """Exact distance [m] between rectangles (centre ``(px, py)`` [m],
    heading ``psi`` [rad], half-sides ``half_length_m`` along the heading and
    ``half_width_m`` across) and one convex piece; 0 where they touch or
    overlap. Arrays of one shape (any), answer of that shape.

    A disc: the distance from its centre to the box, less its radius. A
    convex polygon: 0 if no separating axis exists (the box's two axes and
    the polygon's edge normals), else the smallest distance from a polygon
    vertex to the box or from a box corner to a polygon edge (two disjoint
    convex polygons are nearest at a vertex of one of them)."""
    px, py, psi = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (px, py, psi)))
    shape = px.shape
    px, py, psi = px.reshape(-1, 1), py.reshape(-1, 1), psi.reshape(-1, 1)
    c, s = np.cos(psi), np.sin(psi)
    a, b = float(half_length_m), float(half_width_m)
    vx, vy = piece.vertices[:, 0][None, :] - px, piece.vertices[:, 1][None, :] - py
    qx, qy = c * vx + s * vy, -s * vx + c * vy                     # (N, n) in the box frame
    to_box = np.hypot(np.maximum(np.abs(qx) - a, 0.0), np.maximum(np.abs(qy) - b, 0.0))
    if piece.radius_m > 0.0:
        return np.maximum(to_box[:, 0] - piece.radius_m, 0.0).reshape(shape)
    d_vertex = to_box.min(axis=1)
    ex, ey = np.roll(qx, -1, axis=1) - qx, np.roll(qy, -1, axis=1) - qy
    e2 = ex * ex + ey * ey
    d_corner = np.full(len(qx), np.inf)
    for ca, cb in ((a, b), (a, -b), (-a, -b), (-a, b)):
        wx, wy = ca - qx, cb - qy
        t = np.clip((wx * ex + wy * ey) / e2, 0.0, 1.0)
        d_corner = np.minimum(d_corner, np.hypot(wx - t * ex, wy - t * ey).min(axis=1))
    nx = c * piece.normals[:, 0][None, :] + s * piece.normals[:, 1][None, :]
    ny = -s * piece.normals[:, 0][None, :] + c * piece.normals[:, 1][None, :]
    apart = ((qx.min(axis=1) > a) | (qx.max(axis=1) < -a) | (qy.min(axis=1) > b) | (qy.max(axis=1) < -b)
             | np.any(nx * qx + ny * qy < -(a * np.abs(nx) + b * np.abs(ny)), axis=1))
    return np.where(apart, np.minimum(d_vertex, d_corner), 0.0).reshape(shape)


# ------------------------------------------------------------------ shapes

@dataclasses.dataclass(frozen=True)
class _Placed:
    """What every shape carries besides its geometry.

    Attributes:
        label: where it was given, for messages: ``"<file>: obstacle 2 of 3, line 9 (circle)"``.
        position_fields: the fields that placed it (``("x_m", "y_m")``,
            ``("s_m", "d_m")``, ``("points",)`` or ``("sd_points",)``).
        s_lo_m, s_hi_m: range of stations [m] the obstacle covers on the road
            (from its boundary projected onto the centreline); on a closed
            road ``s_lo_m`` is in [0, length) and ``s_hi_m`` may exceed the
            length (an obstacle across the start line).
        side: the side an optimiser must pass it on, ``"left"`` or
            ``"right"`` (the file's optional ``side`` key), or None: chosen
            from a reference path (:func:`planner.road.obstacle_constraints.choose_sides`).
            The search ignores it.
    """

    label: str = dataclasses.field(default="", compare=False, kw_only=True)
    position_fields: tuple[str, ...] = dataclasses.field(default=(), compare=False, kw_only=True)
    s_lo_m: float = dataclasses.field(default=math.nan, compare=False, kw_only=True)
    s_hi_m: float = dataclasses.field(default=math.nan, compare=False, kw_only=True)
    side: str | None = dataclasses.field(default=None, kw_only=True)


@dataclasses.dataclass(frozen=True)
class Circle(_Placed):
    """A disc: centre ``(x_m, y_m)`` [m], ``radius_m`` [m] (a cone, a post)."""

    x_m: float
    y_m: float
    radius_m: float
    kind = "circle"

    def pieces(self) -> tuple[ConvexPiece, ...]:
        return (ConvexPiece.disc(self.x_m, self.y_m, self.radius_m),)

    def boundary(self, step_m: float = BOUNDARY_STEP_M) -> np.ndarray:
        """(n, 2) points of the circle [m], about ``step_m`` apart."""
        n = max(CIRCLE_SAMPLES, int(math.ceil(2.0 * math.pi * self.radius_m / step_m)))
        a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
        return np.column_stack([self.x_m + self.radius_m * np.cos(a), self.y_m + self.radius_m * np.sin(a)])

    def polygon(self):
        """A shapely polygon inscribed in the circle (for drawing and
        rough areas; exact distances: :func:`footprint_clearance`)."""
        import shapely
        return shapely.Point(self.x_m, self.y_m).buffer(self.radius_m, quad_segs=CIRCLE_QUAD_SEGS)


@dataclasses.dataclass(frozen=True)
class Rectangle(_Placed):
    """A rectangle: centre ``(x_m, y_m)`` [m], ``length_m`` along its
    heading ``heading_rad`` [rad] (from the x axis, counter-clockwise) and
    ``width_m`` across [m] (a parked car, a barrier)."""

    x_m: float
    y_m: float
    length_m: float
    width_m: float
    heading_rad: float = 0.0
    kind = "rectangle"

    def corners(self) -> np.ndarray:
        """(4, 2) corners [m], counter-clockwise: rear-right, front-right,
        front-left, rear-left."""
        a, b = 0.5 * self.length_m, 0.5 * self.width_m
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        local = np.array([[-a, -b], [a, -b], [a, b], [-a, b]])
        return np.column_stack([self.x_m + c * local[:, 0] - s * local[:, 1],
                                self.y_m + s * local[:, 0] + c * local[:, 1]])

    def pieces(self) -> tuple[ConvexPiece, ...]:
        return (ConvexPiece.convex(self.corners()),)

    def boundary(self, step_m: float = BOUNDARY_STEP_M) -> np.ndarray:
        return _ring_samples(self.corners(), step_m)

    def polygon(self):
        """The rectangle as a shapely polygon (exact)."""
        import shapely
        return shapely.Polygon(self.corners())


@dataclasses.dataclass(frozen=True)
class Polygon(_Placed):
    """A simple polygon: ``points``, its vertices [m], counter-clockwise."""

    points: tuple[tuple[float, float], ...]
    kind = "polygon"

    def vertices(self) -> np.ndarray:
        """(n, 2) vertices [m], counter-clockwise."""
        return np.array(self.points, dtype=float)

    def pieces(self) -> tuple[ConvexPiece, ...]:
        v = self.vertices()
        if _is_convex(v):
            return (ConvexPiece.convex(v),)
        return tuple(ConvexPiece.convex(t) for t in _ear_triangles(v))

    def boundary(self, step_m: float = BOUNDARY_STEP_M) -> np.ndarray:
        return _ring_samples(self.vertices(), step_m)

    def polygon(self):
        """The polygon as a shapely polygon (exact)."""
        import shapely
        return shapely.Polygon(self.vertices())


Obstacle = Union[Circle, Rectangle, Polygon]
"""One static obstacle: a :class:`Circle`, :class:`Rectangle` or :class:`Polygon`."""


def _ring_samples(vertices: np.ndarray, step_m: float) -> np.ndarray:
    """Points along the closed ring of ``vertices`` (n, 2) at most ``step_m`` apart."""
    out = []
    for p, q in zip(vertices, np.roll(vertices, -1, axis=0)):
        n = max(1, int(math.ceil(math.hypot(*(q - p)) / step_m)))
        t = np.arange(n)[:, None] / n
        out.append(p + t * (q - p))
    return np.vstack(out)


def _signed_area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _is_convex(v: np.ndarray) -> bool:
    """True if the counter-clockwise ring ``v`` turns left (or straight) at every vertex."""
    e = np.roll(v, -1, axis=0) - v
    cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    return bool(np.all(cross >= -_CONVEX_TOL * np.max(np.abs(v)) ** 2))


def _ear_triangles(v: np.ndarray) -> list[np.ndarray]:
    """Triangles (each (3, 2), counter-clockwise) of the simple
    counter-clockwise polygon ``v`` by ear clipping (O(n^2); obstacles have
    few vertices)."""
    idx = list(range(len(v)))
    tris = []

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    guard = 0
    while len(idx) > 3 and guard < 10 * len(v) ** 2:
        guard += 1
        n = len(idx)
        for k in range(n):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % n]
            a, b, c = v[i0], v[i1], v[i2]
            if cross(a, b, c) <= 0.0:
                continue                                   # a reflex (or straight) corner
            inside = False
            for j in idx:
                if j in (i0, i1, i2):
                    continue
                p = v[j]
                if cross(a, b, p) >= 0.0 and cross(b, c, p) >= 0.0 and cross(c, a, p) >= 0.0:
                    inside = True
                    break
            if not inside:
                tris.append(np.array([a, b, c]))
                del idx[k]
                break
        else:
            break                                         # only straight corners left
    if len(idx) == 3:
        tri = v[idx]
        if abs(_signed_area(tri)) > 0.0:
            tris.append(tri)
    return tris


# ----------------------------------------------------------------- loading

_XY = {"x_m": Field(float, "m", required=False), "y_m": Field(float, "m", required=False)}
_SD = {"s_m": Field(float, "m", required=False), "d_m": Field(float, "m", required=False)}
#: The optional side an optimiser passes the obstacle on (the search ignores it).
_SIDE = {"side": Field(str, required=False, choices=("left", "right"))}
_SCHEMAS = {
    "circle": {**_XY, **_SD, "radius_m": Field(float, "m", positive=True), **_SIDE},
    "rectangle": {**_XY, **_SD, "length_m": Field(float, "m", positive=True),
                  "width_m": Field(float, "m", positive=True),
                  "heading_rad": Field(float, "rad", required=False, default=0.0), **_SIDE},
    "polygon": {"points": Field(list, required=False), "sd_points": Field(list, required=False), **_SIDE},
}
_SIDECAR_SCHEMA = {"description": Field(str, required=False, default=""), "obstacles": Field(list)}


def _centre(tag: str, v: dict[str, Any], road: "Road") -> tuple[float, float, tuple[str, str], float | None]:
    """The centre (x, y) [m] of a circle or rectangle, the fields that gave
    it, and the road heading there [rad] (None when placed by x, y)."""
    xy = [k for k in ("x_m", "y_m") if v[k] is not None]
    sd = [k for k in ("s_m", "d_m") if v[k] is not None]
    if xy and sd:
        raise RoadError(f"{tag}: give the centre either by 'x_m' and 'y_m' or by 's_m' and 'd_m', "
                        f"not both (got {', '.join(xy + sd)})")
    if not xy and not sd:
        raise RoadError(f"{tag}: missing field 'x_m' [m] and 'y_m' [m] (or 's_m' [m] and 'd_m' [m])")
    if xy:
        for k in ("x_m", "y_m"):
            if v[k] is None:
                raise RoadError(f"{tag}: missing field '{k}' [m] (the centre is given by 'x_m' and 'y_m')")
        return v["x_m"], v["y_m"], ("x_m", "y_m"), None
    for k in ("s_m", "d_m"):
        if v[k] is None:
            raise RoadError(f"{tag}: missing field '{k}' [m] (the centre is given by 's_m' and 'd_m')")
    x, y = road.to_cartesian(v["s_m"], v["d_m"])
    return float(x), float(y), ("s_m", "d_m"), float(road.theta(v["s_m"]))


def _vertices(tag: str, v: dict[str, Any], road: "Road") -> tuple[np.ndarray, str]:
    """The vertices (n, 2) [m] of a polygon, counter-clockwise, simple, and
    the field that gave them."""
    given = [k for k in ("points", "sd_points") if v[k] is not None]
    if len(given) != 1:
        raise RoadError(f"{tag}: give the vertices either as 'points' ([x_m, y_m] pairs) or as 'sd_points' "
                        f"([s_m, d_m] pairs)" + (", not both" if given else ": missing field 'points'"))
    key = given[0]
    pts = v[key]
    rows = []
    for j, p in enumerate(pts):
        ok = (isinstance(p, (list, tuple)) and len(p) == 2
              and all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in p))
        if not ok:
            raise RoadError(f"{tag}: field '{key}': vertex {j + 1} must be a pair of finite numbers [m], got {p!r}")
        rows.append((float(p[0]), float(p[1])))
    arr = np.array(rows, dtype=float).reshape(-1, 2)
    if len(arr):
        keep = np.any(arr != np.roll(arr, 1, axis=0), axis=1)      # drop repeated consecutive vertices
        arr = arr[keep] if np.any(keep) else arr[:1]
    if len(arr) < 3:
        raise RoadError(f"{tag}: field '{key}': a polygon needs at least 3 distinct vertices, got {len(arr)}")
    if key == "sd_points":
        x, y = road.to_cartesian(arr[:, 0], arr[:, 1])
        arr = np.column_stack([x, y])
    import shapely
    from shapely.validation import explain_validity
    poly = shapely.Polygon(arr)
    if not poly.is_valid:
        why = explain_validity(poly)
        raise RoadError(f"{tag}: field '{key}': the polygon crosses itself ({why}); give its vertices in "
                        f"order round the boundary")
    area = _signed_area(arr)
    if not abs(area) > 0.0:
        raise RoadError(f"{tag}: field '{key}': the polygon has no area")
    if area < 0.0:
        arr = arr[::-1].copy()
    return arr, key


def _place_on_road(tag: str, fields: Sequence[str], boundary: np.ndarray, piece_test, road: "Road",
                   s_hint: float | None) -> tuple[float, float]:
    """The obstacle's s-range [m] on the road; a RoadError if no point of
    its boundary is on the road and no centreline point is inside it."""
    bx, by = boundary[:, 0], boundary[:, 1]
    s, d = road.to_frenet(bx, by, s_hint=s_hint)
    on = road.on_road(s, d)
    if not np.any(on):
        smp = road.sample(0.25)
        if not np.any(piece_test(smp.x_m, smp.y_m)):
            gap = float(np.min(-road.edge_distance(s, d)))
            raise RoadError(f"{tag}: field{'s' if len(fields) > 1 else ''} "
                            f"{', '.join(repr(f) for f in fields)}: the obstacle lies wholly off the road "
                            f"(its nearest point is {gap:.2f} m beyond an edge)")
    return _stations_covered(road, s, s_hint)


def _stations_covered(road: "Road", s: np.ndarray, s_hint: float | None = None) -> tuple[float, float]:
    """The range [m] of the boundary stations ``s`` (unwrapped about
    ``s_hint``, default the first), with ``lo`` in [0, length) on a closed road."""
    ref = s[0] if s_hint is None else s_hint
    su = np.asarray(road.unwrap_progress(s, ref), dtype=float)
    lo, hi = float(np.min(su)), float(np.max(su))
    if road.closed:
        shift = math.floor(lo / road.length_m) * road.length_m
        lo, hi = lo - shift, hi - shift
    return lo, hi


def station_range(obstacle: Obstacle, road: "Road") -> tuple[float, float]:
    """The obstacle's ``(s_lo_m, s_hi_m)`` [m]: as the loader placed it, or,
    for a shape built by hand, its boundary projected onto ``road`` by the
    loader's rule."""
    if math.isfinite(obstacle.s_lo_m) and math.isfinite(obstacle.s_hi_m):
        return float(obstacle.s_lo_m), float(obstacle.s_hi_m)
    b = obstacle.boundary()
    s, _ = road.to_frenet(b[:, 0], b[:, 1])
    return _stations_covered(road, np.asarray(s, dtype=float))


def _inside_test(pieces: Sequence[ConvexPiece]):
    """Function (x, y) -> True where the point lies in one of ``pieces``."""
    def test(x, y):
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        hit = np.zeros(x.shape, dtype=bool)
        for p in pieces:
            if p.radius_m > 0.0:
                hit |= np.hypot(x - p.centre[0], y - p.centre[1]) <= p.radius_m
            else:
                h = np.einsum("ij,ij->i", p.normals, p.vertices)
                hit |= np.all(x[..., None] * p.normals[:, 0] + y[..., None] * p.normals[:, 1] <= h, axis=-1)
        return hit
    return test


def _parse_one(tag: str, kind: str, body: Any, road: "Road") -> Obstacle:
    v = check_mapping(f"{tag}", body, _SCHEMAS[kind])
    if kind == "polygon":
        arr, key = _vertices(tag, v, road)
        shape = Polygon(points=tuple((float(a), float(b)) for a, b in arr))
        fields: tuple[str, ...] = (key,)
        hint = None
        if key == "sd_points":
            hint = float(road.wrap_s(float(np.mean([p[0] for p in v[key]]))))
    else:
        x, y, fields, theta = _centre(tag, v, road)
        hint = float(road.wrap_s(v["s_m"])) if theta is not None else None
        if kind == "circle":
            shape = Circle(x_m=x, y_m=y, radius_m=v["radius_m"])
        else:
            heading = v["heading_rad"] + (theta if theta is not None else 0.0)
            shape = Rectangle(x_m=x, y_m=y, length_m=v["length_m"], width_m=v["width_m"], heading_rad=heading)
    lo, hi = _place_on_road(tag, fields, shape.boundary(), _inside_test(shape.pieces()), road, hint)
    return dataclasses.replace(shape, label=tag, position_fields=fields, s_lo_m=lo, s_hi_m=hi, side=v["side"])


def parse_obstacles(where: str, items: Any, road: "Road", lines: Sequence[int] = ()) -> tuple[Obstacle, ...]:
    """Check and resolve an ``obstacles`` list (the YAML form, module
    docstring) against ``road``; ``where`` names the file, ``lines`` the
    line of each item (for messages).

    Raises:
        RoadError: not a list, an item that is not a one-key mapping of a
            known shape, an unknown or missing field, a size that is not > 0,
            a polygon that crosses itself, an obstacle wholly off the road.
            The message names ``where``, the obstacle's number and the field.
    """
    if not isinstance(items, list):
        raise RoadError(f"{where}: field 'obstacles' must be a list of obstacles, got {items!r}")
    out = []
    forms = "'circle: {...}', 'rectangle: {...}' or 'polygon: {...}'"
    for _, head, _, kind, body in one_key_items(where, "obstacle", items, lines, forms):
        if kind not in _SCHEMAS:
            raise RoadError(f"{head}: unknown obstacle kind {kind!r}; allowed: {', '.join(_SCHEMAS)}")
        try:
            out.append(_parse_one(f"{head} ({kind})", kind, body, road))
        except RoadError:
            raise
        except ConfigError as exc:
            raise RoadError(str(exc)) from None
    return tuple(out)


def one_key_items(where: str, noun: str, items: Sequence[Any], lines: Sequence[int], forms: str):
    """The items of a YAML list whose every item is a one-key mapping
    ``{kind: body}`` (segments, obstacles): yields ``(k, head, line, kind,
    body)``, ``k`` the 0-based index, ``head`` the message prefix naming
    ``where``, the item's 1-based number and its line (``lines``, if known)
    and ``line`` that line's suffix (``", line 7"`` or ``""``).

    Raises:
        RoadError: an item that is not a one-key mapping; the message names
            it and the allowed ``forms``.
    """
    for k, item in enumerate(items):
        line = f", line {lines[k]}" if k < len(lines) else ""
        head = f"{where}: {noun} {k + 1} of {len(items)}{line}"
        if not isinstance(item, dict) or len(item) != 1:
            raise RoadError(f"{head}: each {noun} must be a single {forms}, got {item!r}")
        (kind, body), = item.items()
        yield k, head, line, kind, body


def list_item_lines(path: Path, key: str) -> list[int]:
    """Line numbers (1-based) of the items of the top-level list ``key`` of
    the YAML file ``path``, if it can be composed; [] otherwise (messages only)."""
    import yaml
    try:
        root = yaml.compose(Path(path).read_text())
        for k, value in root.value:
            if k.value == key and isinstance(value, yaml.SequenceNode):
                return [item.start_mark.line + 1 for item in value.value]
    except Exception:  # noqa: BLE001 - line numbers are a courtesy
        pass
    return []


def load_obstacles(path: str | Path, road: "Road") -> tuple[Obstacle, ...]:
    """Read an obstacle sidecar file (``obstacles:`` and an optional
    ``description``) and resolve its obstacles on ``road``.

    Raises:
        RoadError: missing or unreadable file, bad YAML, unknown key, or a bad
            obstacle (:func:`parse_obstacles`).
    """
    path = Path(path)
    try:
        v = check_mapping(str(path), read_yaml_mapping(path), _SIDECAR_SCHEMA)
    except ConfigError as exc:
        raise RoadError(str(exc)) from None
    return parse_obstacles(str(path), v["obstacles"], road, list_item_lines(path, "obstacles"))


# --------------------------------------------------------------- distances

def all_pieces(obstacles: Sequence[Obstacle]) -> tuple[tuple[int, ConvexPiece], ...]:
    """``(obstacle index, piece)`` of every convex piece of ``obstacles``."""
    return tuple((i, p) for i, o in enumerate(obstacles) for p in o.pieces())


def footprint_clearance(obstacles: Sequence[Obstacle], x, y, psi, length_m: float, width_m: float,
                        horizon_m: float = math.inf, pieces=None) -> np.ndarray:
    """Exact distance [m] from the footprints of cars at ``(x, y, psi)`` [m,
    m, rad] (``length_m x width_m`` rectangles centred on the CoG) to the
    nearest obstacle: 0 where a footprint touches or overlaps one, ``inf``
    without obstacles. Pieces whose bounding circle is farther than
    ``horizon_m`` [m] from every footprint's circumcircle are skipped (the
    answer is then only known to exceed ``horizon_m`` there: it is returned
    as ``inf``). ``pieces``: :func:`all_pieces` of ``obstacles``, if at hand.
    Arrays of one shape; answer of that shape."""
    x, y, psi = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x, y, psi)))
    out = np.full(x.shape, np.inf)
    rho = 0.5 * math.hypot(length_m, width_m)
    for _, p in (all_pieces(obstacles) if pieces is None else pieces):
        lower = np.hypot(x - p.centre[0], y - p.centre[1]) - p.bound_m - rho
        near = lower <= horizon_m
        if np.any(near):
            out[near] = np.minimum(out[near], rectangle_piece_distance(x[near], y[near], psi[near], 0.5 * length_m,
                                                                       0.5 * width_m, p))
    return out


def first_contact(obstacles: Sequence[Obstacle], x: float, y: float, psi: float, length_m: float,
                  width_m: float) -> int | None:
    """Index of the first obstacle that the footprint at ``(x, y, psi)``
    [m, m, rad] touches or overlaps (distance 0), None if it is clear."""
    for i, p in all_pieces(obstacles):
        if float(rectangle_piece_distance(x, y, psi, 0.5 * length_m, 0.5 * width_m, p)) <= 0.0:
            return i
    return None


# ------------------------------------------------------- the search's test

#: C of :class:`SweptCheck` with ``compiled``. ``piece_distance`` is
#: :func:`rectangle_piece_distance` for one box and one piece, and
#: ``requirement`` is :meth:`SweptCheck.requirement_m` for one child: the
#: numpy arithmetic in the same order, compiled without fused multiply-adds,
#: with numpy's cosines and sines, so the same numbers for finite input.
#: ``swept_clear`` is all of :meth:`SweptCheck.clear`: the broad phase, the
#: candidate pieces in the node frame, the bounding-circle filter of each
#: (child, check, piece) triple, the requirement (once per child, only if a
#: triple is near) and the exact distance. A child stops at its first failed
#: check, and a distance stops as soon as it is known to be short.
#: ``piece_distances`` and ``requirements`` run the two kernels over arrays,
#: for the tests.
_SWEPT_C = r"""
#include <math.h>
#include <stdlib.h>

/* The distance, or as soon as it is known to be below `below`, a value below it (with below = -inf:
   the distance). qx, qy: scratch of n doubles each. */
static double piece_distance(double px, double py, double c, double s, double a, double b,
                             const double* vx, const double* vy, const double* nx, const double* ny,
                             long long n, double radius, double below, double* qx, double* qy) {
  double d_vertex = INFINITY, d_corner = INFINITY;
  double xlo = INFINITY, xhi = -INFINITY, ylo = INFINITY, yhi = -INFINITY;
  long long i;
  int apart;
  for (i = 0; i < n; ++i) {
    double dx = vx[i] - px, dy = vy[i] - py;
    double x = c * dx + s * dy, y = -s * dx + c * dy;
    double ux = fabs(x) - a, uy = fabs(y) - b, t;
    t = hypot(ux > 0.0 ? ux : 0.0, uy > 0.0 ? uy : 0.0);
    if (radius > 0.0) { t -= radius; return t > 0.0 ? t : 0.0; }
    if (t < below) return t;                             /* the distance is at most t */
    if (t < d_vertex) d_vertex = t;
    qx[i] = x; qy[i] = y;
    if (x < xlo) xlo = x;
    if (x > xhi) xhi = x;
    if (y < ylo) ylo = y;
    if (y > yhi) yhi = y;
  }
  apart = xlo > a || xhi < -a || ylo > b || yhi < -b;
  for (i = 0; i < n && !apart; ++i) {
    double mx = c * nx[i] + s * ny[i], my = -s * nx[i] + c * ny[i];
    apart = mx * qx[i] + my * qy[i] < -(a * fabs(mx) + b * fabs(my));
  }
  if (!apart) return 0.0;
  for (i = 0; i < n; ++i) {
    long long j = i + 1 < n ? i + 1 : 0;
    double ex = qx[j] - qx[i], ey = qy[j] - qy[i];
    double e2 = ex * ex + ey * ey;
    int k;
    for (k = 0; k < 4; ++k) {
      double wx = (k < 2 ? a : -a) - qx[i], wy = (k == 0 || k == 3 ? b : -b) - qy[i];
      double t = (wx * ex + wy * ey) / e2, d;
      t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
      d = hypot(wx - t * ex, wy - t * ey);
      if (d < below) return d;
      if (d < d_corner) d_corner = d;
    }
  }
  return d_vertex < d_corner ? d_vertex : d_corner;
}

int piece_distances(const double* px, const double* py, const double* c, const double* s, long long m,
                    double a, double b, const double* vx, const double* vy, const double* nx,
                    const double* ny, long long n, double radius, double* out) {
  long long i;
  double* q = (double*) malloc(2 * (size_t) n * sizeof(double));
  if (!q) return 1;
  for (i = 0; i < m; ++i)
    out[i] = piece_distance(px[i], py[i], c[i], s[i], a, b, vx, vy, nx, ny, n, radius, -INFINITY, q, q + n);
  free(q);
  return 0;
}

/* SweptCheck.requirement_m of one child: check poses x, y (K,) with the cosines and sines of their
   headings c, s and the headings psi, in the node frame (the node itself, the origin, comes first);
   out (K + 1,). The numpy arithmetic in the same order. */
static void requirement(const double* x, const double* y, const double* c, const double* s, const double* psi,
                        long long K, double stray, double chord, double length, double width, double two_rho,
                        double margin, double* out) {
  double prev = 0.0;
  long long k;
  for (k = 0; k < K; ++k) {
    double xa = k ? x[k - 1] : 0.0, ya = k ? y[k - 1] : 0.0, pa = k ? psi[k - 1] : 0.0;
    double ca = k ? c[k - 1] : 1.0, sa = k ? s[k - 1] : 0.0;
    double dx = x[k] - xa, dy = y[k] - ya, dpsi = fabs(psi[k] - pa);
    double ux = fabs(ca * dx + sa * dy), uy = fabs(ca * dy - sa * dx), sum = ux + uy, g, gap, need;
    if (ux <= length && uy <= width) g = ux * uy / (sum > 1e-300 ? sum : 1e-300);
    else g = 0.5 * hypot(dx, dy);
    gap = g + two_rho * dpsi;
    if (0.5 * chord < gap) gap = 0.5 * chord;
    need = stray + gap + margin;
    out[k] = k == 0 || need > prev ? need : prev;
    prev = need;
  }
  out[K] = prev;
}

/* The pieces, in the world frame: P of them; piece j's vertices and outward edge normals at
   [first[j], first[j + 1]) of vx, vy, nx, ny (a disc: its centre and an unused normal), its radius
   (0 for a polygon) and bounding circle (cx, cy, bound); and the car and margin. */
typedef struct {
  long long P;
  const long long* first;
  const double *vx, *vy, *nx, *ny, *radius, *cx, *cy, *bound;
  double length, width, rho, margin;
} pieces_t;

/* A batch of C children with K checks: the check poses xc, yc, psic in the node frame with the
   cosines cp and sines sp of their headings ((C, K) each, row by row); stray, chord ((C,) each). */
typedef struct {
  long long C, K;
  const double *xc, *yc, *cp, *sp, *psic, *stray, *chord;
} batch_t;

#define BATCH_ARRAYS(bt) \
  long long C = (bt)->C, K = (bt)->K; \
  const double *xc = (bt)->xc, *yc = (bt)->yc, *cp = (bt)->cp, *sp = (bt)->sp, *psic = (bt)->psic, \
               *stray = (bt)->stray, *chord = (bt)->chord

int requirements(const pieces_t* pc, const batch_t* bt, double* out) {
  BATCH_ARRAYS(bt);
  long long i;
  for (i = 0; i < C; ++i)
    requirement(xc + i * K, yc + i * K, cp + i * K, sp + i * K, psic + i * K, K, stray[i], chord[i], pc->length,
                pc->width, 2.0 * pc->rho, pc->margin, out + i * (K + 1));
  return 0;
}

/* SweptCheck.clear: ok[i] = 0 if child rows[i] of the batch, placed at the node (x0, y0) turned by
   (c0, s0), is refused, else 1. Pieces whose bounding circle is reach or more from the node are
   skipped. Returns 1 if out of memory. */
int swept_clear(const pieces_t* pc, const batch_t* bt, const long long* rows, long long nrows,
                double x0, double y0, double c0, double s0, double reach, double extra, unsigned char* ok) {
  BATCH_ARRAYS(bt);
  long long j, m, i, k, n = 0, nv = 0, nmax = 0, at = 0;
  double a = 0.5 * pc->length, b = 0.5 * pc->width, two_rho = 2.0 * pc->rho, margin_extra = pc->margin + extra;
  double *buf, *mvx, *mvy, *mnx, *mny, *mcx, *mcy, *pad, *qx, *qy, *req;
  long long *cand, *v0;
  (void) C;
  for (i = 0; i < nrows; ++i) ok[i] = 1;
  for (j = 0; j < pc->P; ++j)                                        /* the broad phase (candidates) */
    if (hypot(pc->cx[j] - x0, pc->cy[j] - y0) - pc->bound[j] < reach) {
      long long len = pc->first[j + 1] - pc->first[j];
      ++n; nv += len;
      if (len > nmax) nmax = len;
    }
  if (n == 0 || nrows == 0) return 0;
  buf = (double*) malloc((size_t) (4 * nv + 3 * n + 2 * nmax + K + 1) * sizeof(double));
  cand = (long long*) malloc((size_t) (2 * n + 1) * sizeof(long long));
  if (!buf || !cand) { free(buf); free(cand); return 1; }
  mvx = buf; mvy = mvx + nv; mnx = mvy + nv; mny = mnx + nv;
  mcx = mny + nv; mcy = mcx + n; pad = mcy + n; qx = pad + n; qy = qx + nmax; req = qy + nmax;
  v0 = cand + n;
  /* the candidates in the node frame (ConvexPiece.moved); candidate m's vertices at [v0[m], v0[m + 1]) */
  for (j = 0, m = 0; j < pc->P; ++j) {
    long long v;
    double dx, dy;
    if (!(hypot(pc->cx[j] - x0, pc->cy[j] - y0) - pc->bound[j] < reach)) continue;
    cand[m] = j; v0[m] = at;
    for (v = pc->first[j]; v < pc->first[j + 1]; ++v, ++at) {
      dx = pc->vx[v] - x0; dy = pc->vy[v] - y0;
      mvx[at] = c0 * dx + s0 * dy; mvy[at] = -s0 * dx + c0 * dy;
      mnx[at] = c0 * pc->nx[v] + s0 * pc->ny[v]; mny[at] = -s0 * pc->nx[v] + c0 * pc->ny[v];
    }
    dx = pc->cx[j] - x0; dy = pc->cy[j] - y0;
    mcx[m] = c0 * dx + s0 * dy; mcy[m] = -s0 * dx + c0 * dy;
    pad[m] = pc->bound[j] + pc->rho;
    ++m;
  }
  v0[n] = at;
  for (i = 0; i < nrows; ++i) {
    long long r = rows[i], o = r * K;
    double coarse = stray[r] + 0.5 * chord[r] + margin_extra;      /* >= the requirement */
    int have_req = 0;
    for (k = 0; k <= K && ok[i]; ++k) {
      double px = k ? xc[o + k - 1] : 0.0, py = k ? yc[o + k - 1] : 0.0;
      double c = k ? cp[o + k - 1] : 1.0, s = k ? sp[o + k - 1] : 0.0;
      for (m = 0; m < n; ++m) {
        double dx = px - mcx[m], dy = py - mcy[m], need;
        /* far from the bounding circle? (hypot >= |dx|, |dy|: the first two tests only save time) */
        if (fabs(dx) - pad[m] >= coarse || fabs(dy) - pad[m] >= coarse || !(hypot(dx, dy) - pad[m] < coarse))
          continue;
        if (!have_req) {
          requirement(xc + o, yc + o, cp + o, sp + o, psic + o, K, stray[r], chord[r], pc->length, pc->width,
                      two_rho, pc->margin, req);
          have_req = 1;
        }
        need = req[k] + extra;
        if (piece_distance(px, py, c, s, a, b, mvx + v0[m], mvy + v0[m], mnx + v0[m], mny + v0[m],
                           v0[m + 1] - v0[m], pc->radius[cand[m]], need, qx, qy) < need) {
          ok[i] = 0;
          break;
        }
      }
    }
  }
  free(buf);
  free(cand);
  return 0;
}
"""


class _CPieces(ctypes.Structure):
    """``pieces_t`` of :data:`_SWEPT_C`."""

    _fields_ = ([("P", ctypes.c_longlong)]
                + [(name, ctypes.c_void_p)
                   for name in ("first", "vx", "vy", "nx", "ny", "radius", "cx", "cy", "bound")]
                + [(name, ctypes.c_double) for name in ("length", "width", "rho", "margin")])


def _swept_kernels() -> dict | None:
    """The functions of :data:`_SWEPT_C` by name (compiled once, cached on
    disk, loaded once per process), or None without a C compiler or if it
    fails (a warning, once; numpy then does the same)."""
    global _KERNELS
    if _KERNELS is None:
        from esm.common.compiled import compiled_library
        built = compiled_library("swept_check", _SWEPT_C)
        if built.library is None:
            logging.getLogger(__name__).warning("obstacle test: numpy, not C (%s)", built.reason)
            _KERNELS = {}
        else:
            lib = ctypes.CDLL(str(built.library))
            vp, i64, f64 = ctypes.c_void_p, ctypes.c_longlong, ctypes.c_double   # vp: addresses of arrays
            lib.swept_clear.argtypes = [vp, vp, vp, i64] + [f64] * 6 + [vp]
            lib.requirements.argtypes = [vp, vp, vp]
            lib.piece_distances.argtypes = [vp] * 4 + [i64, f64, f64] + [vp] * 4 + [i64, f64, vp]
            _KERNELS = {"clear": lib.swept_clear, "requirements": lib.requirements,
                        "distances": lib.piece_distances}
    return _KERNELS or None


_KERNELS: dict | None = None


class _CBatch(ctypes.Structure):
    """``batch_t`` of :data:`_SWEPT_C`."""

    _fields_ = ([("C", ctypes.c_longlong), ("K", ctypes.c_longlong)]
                + [(name, ctypes.c_void_p) for name in ("xc", "yc", "cp", "sp", "psic", "stray", "chord")])


class _Prepared:
    """What :meth:`SweptCheck.clear` needs of a batch beyond the node, kept
    while the batch lives: ``reach_m`` (:meth:`SweptCheck.reach_m`) and, for
    the compiled test, once the batch first meets an obstacle (:meth:`fill`),
    the cosines and sines of its check headings (numpy's) and its
    ``batch_t`` for the C, at ``address``."""

    __slots__ = ("reach_m", "arrays", "c_batch", "address")

    def __init__(self, reach_m: float):
        self.reach_m, self.arrays, self.c_batch, self.address = reach_m, None, None, 0

    def fill(self, batch) -> None:
        f = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731 - the batch's own arrays, as a rule
        xc, yc, psi = f(batch.xc_m), f(batch.yc_m), f(batch.psic_rad)
        self.arrays = (xc, yc, np.cos(psi), np.sin(psi), psi, f(batch.stray_m), f(batch.chord_m))  # kept for the C
        self.c_batch = _CBatch(*xc.shape, *(a.ctypes.data for a in self.arrays))
        self.address = ctypes.addressof(self.c_batch)


class SweptCheck:
    """The planner's obstacle test of a batch of primitives placed at a node.

    The search knows each child only at its check sub-steps: poses ``P_k``,
    ``k = 1..K`` (``P_0`` is the node, the start of the batch), plus, per
    child, ``stray`` (the largest distance of a footprint corner, at any
    integration step, from the chord between the two checks around it) and
    ``chord`` (the longest such chord) [m]. Let ``A``, ``B`` be the
    footprints at two consecutive checks. At every integration step between
    them each corner lies within ``stray`` of its chord, so the car (the
    convex hull of its corners) lies within ``stray`` of ``conv(A u B)``.
    Every point of ``conv(A u B)`` lies within ``gap`` of ``A u B``, with

    * ``gap <= chord / 2`` (write the point as ``(1 - t) a + t b``; moving
      ``b`` back to its body point in ``A`` moves it by at most the largest
      corner displacement), and
    * ``gap <= g(u) + 2 |dpsi| rho``: ``u = (ux, uy)`` the CoG's displacement
      in ``A``'s frame, ``dpsi`` the turn, ``rho`` the half-diagonal; for a
      pure translation the hull misses the union only by two right
      triangles of legs ``ux, uy``, ``g = ux uy / (ux + uy)`` (while ``ux <=
      length`` and ``uy <= width``; else ``|u| / 2``), and the turn moves any
      point by at most ``|dpsi| rho`` (counted twice: into and out of the
      translated copy).

    The obstacles' distance is 1-Lipschitz, so the car clears every obstacle
    at every integration step of the interval if both ``A`` and ``B`` keep
    the clearance ``stray + gap + margin`` (``margin`` > 0 the search's own
    margin). Here each checked footprint is compared, exactly
    (:func:`rectangle_piece_distance`), with the larger requirement of its
    two intervals; the start footprint ``P_0`` is checked too (with the first
    interval's). There is no raster and no sampling of the rectangle: a cone
    between the corners is found as surely as one at a corner.

    Broad phase: a batch reaches at most ``reach`` (the farthest check CoG,
    plus the half-diagonal, plus the largest ``stray + chord / 2`` and the
    margin) from its node; pieces whose bounding circle is farther are
    skipped (without obstacles near, nothing else is done). Then a check
    whose CoG is farther than ``rho + R + stray + chord / 2 + margin`` from
    a piece's bounding circle (radius ``R``) keeps ``stray + chord / 2 +
    margin``, at least its requirement, from that piece, and skips its exact
    test: numpy skips the (child, check) pairs far from every candidate
    piece, the C each far (child, check, piece) triple.

    Cost: ``reach`` depends only on the batch and is computed once per batch.
    With ``compiled`` (the search's), :meth:`clear` is one C call
    (:data:`_SWEPT_C`) on the batch's own arrays, plus the cosines and sines
    of its check headings, computed when the batch first meets an obstacle
    (before that, the broad phase is one small vector operation). Its
    distances and requirements are numpy's numbers, and its filter only
    skips exact tests that could not fail, so it accepts and refuses the
    same children as the numpy path (tested). It reuses buffers of its own:
    one thread at a time per instance.

    Args:
        obstacles: the road's obstacles.
        length_m, width_m: the car's footprint [m].
        margin_m: extra clearance [m] beyond the guarantee.
        compiled: run :meth:`clear` in C (compiled once, cached on disk);
            without a C compiler numpy is used.
    """

    _CACHE_MAX = 50_000

    def __init__(self, obstacles: Sequence[Obstacle], length_m: float, width_m: float, margin_m: float,
                 compiled: bool = False):
        self.pieces = tuple(p for _, p in all_pieces(obstacles))
        self.length_m, self.width_m = float(length_m), float(width_m)
        self.margin_m = float(margin_m)
        self.rho_m = 0.5 * math.hypot(length_m, width_m)
        self._centres = np.array([p.centre for p in self.pieces]).reshape(-1, 2)
        self._bounds = np.array([p.bound_m for p in self.pieces])
        self._prepared: dict[int, tuple[weakref.ref, _Prepared]] = {}
        self._kernels = _swept_kernels() if compiled and self.pieces else None
        if self._kernels is not None:
            verts = [p.vertices for p in self.pieces]
            norms = [p.normals if len(p.normals) else np.zeros((1, 2)) for p in self.pieces]  # a disc: unused
            first = np.concatenate([[0], np.cumsum([len(v) for v in verts])]).astype(np.int64)
            columns = [np.ascontiguousarray(np.concatenate(c), dtype=np.float64)
                       for c in ([v[:, 0] for v in verts], [v[:, 1] for v in verts], [n[:, 0] for n in norms],
                                 [n[:, 1] for n in norms], [[p.radius_m] for p in self.pieces],
                                 [self._centres[:, 0]], [self._centres[:, 1]], [self._bounds])]
            self._c_arrays = (first, *columns)                        # kept: the C reads them
            self._c_pieces = _CPieces(len(self.pieces), *(a.ctypes.data for a in self._c_arrays),
                                      self.length_m, self.width_m, self.rho_m, self.margin_m)
            self._c_pieces_address = ctypes.addressof(self._c_pieces)
            self._grow(256)

    @property
    def compiled(self) -> bool:
        """True if :meth:`clear` runs in C."""
        return self._kernels is not None

    def _grow(self, n: int) -> None:
        """Buffers of the compiled call for ``n`` children (rows in, answers out)."""
        self._rows = np.empty(n, dtype=np.int64)
        self._ok = np.empty(n, dtype=bool)
        self._rows_address, self._ok_address = self._rows.ctypes.data, self._ok.ctypes.data

    def _prepare(self, batch) -> _Prepared:
        """The per-batch part of the test (cached while ``batch`` lives)."""
        key = id(batch)
        hit = self._prepared.get(key)
        if hit is not None and hit[0]() is batch:
            return hit[1]
        if len(batch) == 0:
            prep = _Prepared(0.0)
        else:
            xc, yc = batch.xc_m, batch.yc_m
            prep = _Prepared(math.sqrt(float(np.max(xc * xc + yc * yc))) + self.rho_m + self.margin_m
                             + float(np.max(batch.stray_m + 0.5 * batch.chord_m)))
        if len(self._prepared) >= self._CACHE_MAX:
            self._prepared.clear()
        # The entry goes with its batch (the callback; a reference dropped by clear() never calls back).
        self._prepared[key] = (weakref.ref(batch, lambda _, k=key, d=self._prepared: d.pop(k, None)), prep)
        return prep

    def reach_m(self, batch) -> float:
        """How far [m] from its node any child of ``batch`` may need the
        obstacles looked at (cached per batch)."""
        return self._prepare(batch).reach_m

    def candidates(self, x0: float, y0: float, reach_m: float) -> np.ndarray:
        """Indices of the pieces whose bounding circle comes within
        ``reach_m`` [m] of ``(x0, y0)`` [m]."""
        d = np.hypot(self._centres[:, 0] - x0, self._centres[:, 1] - y0) - self._bounds
        return np.flatnonzero(d < reach_m)

    def requirement_m(self, xc: np.ndarray, yc: np.ndarray, psic: np.ndarray, stray: np.ndarray,
                      chord: np.ndarray) -> np.ndarray:
        """(C, K+1) clearance [m] each checked footprint (the start's first)
        must keep from every obstacle: ``stray + gap + margin`` of the
        intervals it closes and opens (class docstring). ``xc, yc, psic``
        (C, K): the check poses in the start frame; ``stray, chord`` (C,)."""
        C = len(xc)
        X = np.concatenate([np.zeros((C, 1)), xc], axis=1)
        Y = np.concatenate([np.zeros((C, 1)), yc], axis=1)
        P = np.concatenate([np.zeros((C, 1)), psic], axis=1)
        dx, dy, dpsi = np.diff(X, axis=1), np.diff(Y, axis=1), np.abs(np.diff(P, axis=1))
        cp, sp = np.cos(P[:, :-1]), np.sin(P[:, :-1])
        ux, uy = np.abs(cp * dx + sp * dy), np.abs(cp * dy - sp * dx)
        overlap = (ux <= self.length_m) & (uy <= self.width_m)
        g = np.where(overlap, ux * uy / np.maximum(ux + uy, 1e-300), 0.5 * np.hypot(dx, dy))
        gap = np.minimum(0.5 * chord[:, None], g + 2.0 * self.rho_m * dpsi)
        need = stray[:, None] + gap + self.margin_m                                   # (C, K) per interval
        req = np.empty((C, need.shape[1] + 1))
        req[:, 0], req[:, -1] = need[:, 0], need[:, -1]
        req[:, 1:-1] = np.maximum(need[:, :-1], need[:, 1:])
        return req

    def clear(self, batch, rows: np.ndarray, x0: float, y0: float, psi0: float,
              extra_m: float = 0.0) -> np.ndarray:
        """(len(rows),) True where child ``rows`` of ``batch`` (a
        :class:`planner.primitives.PrimitiveBatch`: ``xc_m, yc_m, psic_rad,
        stray_m, chord_m``), placed at the node ``(x0, y0, psi0)`` [m, m,
        rad], keeps clear of every obstacle at every integration step, by the
        margin plus ``extra_m`` [m]."""
        n = len(rows)
        if n == 0 or not self.pieces:
            return np.ones(n, dtype=bool)
        prep = self._prepare(batch)
        reach = prep.reach_m + extra_m
        c0, s0 = math.cos(psi0), math.sin(psi0)
        if self._kernels is not None:
            if prep.c_batch is None:                           # the batch's first obstacle?
                if len(self.candidates(x0, y0, reach)) == 0:
                    return np.ones(n, dtype=bool)
                prep.fill(batch)
            if n > len(self._rows):
                self._grow(2 * n)
            self._rows[:n] = rows
            if self._kernels["clear"](self._c_pieces_address, prep.address, self._rows_address, n, x0, y0, c0, s0,
                                      reach, extra_m, self._ok_address):
                raise MemoryError("obstacle test: out of memory")
            return self._ok[:n].copy()
        ok = np.ones(n, dtype=bool)
        cand = self.candidates(x0, y0, reach)
        if len(cand) == 0:
            return ok
        local = [self.pieces[i].moved(x0, y0, c0, s0) for i in cand]
        xc, yc = batch.xc_m[rows], batch.yc_m[rows]
        coarse = batch.stray_m[rows] + 0.5 * batch.chord_m[rows] + (self.margin_m + extra_m)   # >= the requirement
        near = np.zeros((n, xc.shape[1] + 1), dtype=bool)                     # (child, check) near any piece
        for p in local:
            pad = p.bound_m + self.rho_m
            near[:, 1:] |= np.hypot(xc - p.centre[0], yc - p.centre[1]) - pad < coarse[:, None]
            near[:, 0] |= math.hypot(p.centre[0], p.centre[1]) - pad < coarse
        sub = np.flatnonzero(near.any(axis=1))
        if len(sub) == 0:
            return ok
        r = rows[sub]
        req = self.requirement_m(xc[sub], yc[sub], batch.psic_rad[r], batch.stray_m[r], batch.chord_m[r]) + extra_m
        nr = near[sub]
        X = np.concatenate([np.zeros((len(sub), 1)), xc[sub]], axis=1)[nr]
        Y = np.concatenate([np.zeros((len(sub), 1)), yc[sub]], axis=1)[nr]
        P = np.concatenate([np.zeros((len(sub), 1)), batch.psic_rad[r]], axis=1)[nr]
        dist = np.full(len(X), np.inf)
        for p in local:
            dist = np.minimum(dist, rectangle_piece_distance(X, Y, P, 0.5 * self.length_m, 0.5 * self.width_m, p))
        bad = np.zeros(nr.shape, dtype=bool)
        bad[nr] = dist < req[nr]
        ok[sub[bad.any(axis=1)]] = False
        return ok

    # ------------------------------------------------ the kernels, for tests

    def _compiled_kernels(self) -> dict:
        if self._kernels is None:
            raise RuntimeError("the obstacle test is not compiled")
        return self._kernels

    def requirement_c(self, batch) -> np.ndarray:
        """:meth:`requirement_m` of every child of ``batch`` by the C kernel.

        Raises:
            RuntimeError: the test is not compiled."""
        kernels = self._compiled_kernels()
        prep = _Prepared(0.0)
        prep.fill(batch)
        C, K = batch.xc_m.shape
        out = np.empty((C, K + 1))
        kernels["requirements"](self._c_pieces_address, prep.address, out.ctypes.data)
        return out

    def piece_distances_c(self, px, py, psi, piece: ConvexPiece) -> np.ndarray:
        """:func:`rectangle_piece_distance` of the car's footprints at ``(px,
        py, psi)`` (1-d arrays) and ``piece`` by the C kernel.

        Raises:
            RuntimeError: the test is not compiled."""
        kernels = self._compiled_kernels()
        px, py, psi = (np.ascontiguousarray(v, dtype=np.float64) for v in np.broadcast_arrays(px, py, psi))
        c, s = np.cos(psi), np.sin(psi)
        normals = piece.normals if len(piece.normals) else np.zeros((1, 2))
        vx, vy, nx, ny = (np.ascontiguousarray(v, dtype=np.float64) for v in (*piece.vertices.T, *normals.T))
        out = np.empty(len(px))
        if kernels["distances"](px.ctypes.data, py.ctypes.data, c.ctypes.data, s.ctypes.data, len(px),
                                0.5 * self.length_m, 0.5 * self.width_m, vx.ctypes.data, vy.ctypes.data,
                                nx.ctypes.data, ny.ctypes.data, len(vx), piece.radius_m, out.ctypes.data):
            raise MemoryError("obstacle test: out of memory")
        return out
