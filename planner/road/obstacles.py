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

import dataclasses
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
    ref = s[0] if s_hint is None else s_hint
    su = np.asarray(road.unwrap_progress(s, ref), dtype=float)
    lo, hi = float(np.min(su)), float(np.max(su))
    if road.closed:
        shift = math.floor(lo / road.length_m) * road.length_m
        lo, hi = lo - shift, hi - shift
    return lo, hi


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
    for k, item in enumerate(items):
        line = f", line {lines[k]}" if k < len(lines) else ""
        head = f"{where}: obstacle {k + 1} of {len(items)}{line}"
        if not isinstance(item, dict) or len(item) != 1:
            raise RoadError(f"{head}: each obstacle must be a single 'circle: {{...}}', 'rectangle: {{...}}' "
                            f"or 'polygon: {{...}}', got {item!r}")
        (kind, body), = item.items()
        if kind not in _SCHEMAS:
            raise RoadError(f"{head}: unknown obstacle kind {kind!r}; allowed: {', '.join(_SCHEMAS)}")
        try:
            out.append(_parse_one(f"{head} ({kind})", kind, body, road))
        except RoadError:
            raise
        except ConfigError as exc:
            raise RoadError(str(exc)) from None
    return tuple(out)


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
    skipped (no obstacle near: one small vector operation). Then, per piece,
    a (child, check) pair whose CoG is farther than ``rho + R + stray + chord
    / 2 + margin`` from the piece's bounding circle (radius ``R``) passes
    without the exact test.

    Args:
        obstacles: the road's obstacles.
        length_m, width_m: the car's footprint [m].
        margin_m: extra clearance [m] beyond the guarantee.
    """

    _CACHE_MAX = 50_000

    def __init__(self, obstacles: Sequence[Obstacle], length_m: float, width_m: float, margin_m: float):
        self.pieces = tuple(p for _, p in all_pieces(obstacles))
        self.length_m, self.width_m = float(length_m), float(width_m)
        self.margin_m = float(margin_m)
        self.rho_m = 0.5 * math.hypot(length_m, width_m)
        self._centres = np.array([p.centre for p in self.pieces]).reshape(-1, 2)
        self._bounds = np.array([p.bound_m for p in self.pieces])
        self._reach: dict[int, tuple[weakref.ref, float]] = {}

    def reach_m(self, batch) -> float:
        """How far [m] from its node any child of ``batch`` may need the
        obstacles looked at (cached per batch)."""
        hit = self._reach.get(id(batch))
        if hit is not None and hit[0]() is batch:
            return hit[1]
        if len(batch) == 0:
            r = 0.0
        else:
            r = (float(np.max(np.hypot(batch.xc_m, batch.yc_m))) + self.rho_m + self.margin_m
                 + float(np.max(batch.stray_m + 0.5 * batch.chord_m)))
        if len(self._reach) >= self._CACHE_MAX:
            self._reach.clear()
        self._reach[id(batch)] = (weakref.ref(batch), r)
        return r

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
        ok = np.ones(len(rows), dtype=bool)
        if len(rows) == 0:
            return ok
        cand = self.candidates(x0, y0, self.reach_m(batch) + extra_m)
        if len(cand) == 0:
            return ok
        c0, s0 = math.cos(psi0), math.sin(psi0)
        local = [self.pieces[i].moved(x0, y0, c0, s0) for i in cand]
        xc, yc = batch.xc_m[rows], batch.yc_m[rows]
        coarse = batch.stray_m[rows] + 0.5 * batch.chord_m[rows] + (self.margin_m + extra_m)   # >= the requirement
        near = np.zeros((len(rows), xc.shape[1] + 1), dtype=bool)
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
