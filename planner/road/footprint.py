"""The footprint rule: a car is on the road when its four corners are.

The car is a ``length_m x width_m`` rectangle [m] centred on its centre of
gravity (CoG) with heading ``psi`` [rad]. Its corners, in the body frame,
are ``(a, b) = (sa length_m / 2, sb width_m / 2)`` with the signs of
:data:`CORNER_SIGNS`. The rule (MODEL.md section 3): every corner must have
``-w_right(s) <= d <= w_left(s)`` (optionally ``margin_m`` [m] inside), with
``(s, d)`` the corner's Frenet coordinates.

Two ways of getting a corner's ``d`` share that corner definition:

* :func:`footprint_corners_frenet` places the corners in the plane and
  projects them with :meth:`planner.road.Road.to_frenet` (exact on the road's
  interpolant; used by the planner);
* :func:`corner_offsets` computes them from the CoG's Frenet state
  ``(n, xi)`` in the *osculating circle* of the road at the CoG's ``s``, in
  closed form, on numpy or CasADi values (used by the OCP, whose constraints
  must be smooth expressions). With ``dx = a cos xi - b sin xi`` (along the
  road) and ``dy = n + a sin xi + b cos xi`` (across it), the corner lies at
  distance ``sqrt(dx^2 + (1/kappa - dy)^2)`` from the circle's centre, so

      d = (2 dy - kappa (dx^2 + dy^2)) / (1 + sqrt((1 - kappa dy)^2 + (kappa dx)^2))

  (the same thing, rationalised so that ``kappa = 0`` gives ``d = dy``). It
  is exact on straights and circular arcs and approximate only where the
  curvature changes within the car's half-length; the small-curvature form
  ``d = dy`` would be off by about ``kappa dx^2 / 2`` (17 cm at the corner
  of a 4.5 m car on a 15 m arc).

This module needs only numpy; the road is passed in (a
:class:`planner.road.Road`, whose footprint methods call these functions).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from planner.road.frenet import Road

CORNER_SIGNS = ((1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0))
"""Signs (longitudinal, lateral) of the footprint corners in the body frame,
in the order used everywhere: front-left, front-right, rear-right, rear-left
(going round the rectangle)."""

CORNER_HINT_SLACK_M = 5.0
"""Hint window of a corner's projection beyond the car's half-diagonal [m]."""


def corner_body_offsets(length_m: float, width_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame offsets ``(a, b)`` [m] (forward, left) of the corners of a
    ``length_m x width_m`` [m] rectangle centred on the CoG, (4,) each,
    ordered as :data:`CORNER_SIGNS`."""
    return (0.5 * length_m * np.array([sa for sa, _ in CORNER_SIGNS]),
            0.5 * width_m * np.array([sb for _, sb in CORNER_SIGNS]))


def footprint_corners_xy(x, y, psi, length_m: float, width_m: float):
    """Corners (x, y) [m] of a ``length_m x width_m`` [m] rectangle centred on
    (x, y) [m] with heading psi [rad]; arrays of shape (..., 4), ordered as
    :data:`CORNER_SIGNS`."""
    x, y, psi = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x, y, psi)))
    a, b = corner_body_offsets(length_m, width_m)
    c, s = np.cos(psi)[..., None], np.sin(psi)[..., None]
    return x[..., None] + a * c - b * s, y[..., None] + a * s + b * c


def corner_offsets(n: Any, xi: Any, kappa: Any, length_m: float, width_m: float,
                   ops: Any = np) -> list[Any]:
    """Lateral offsets d [m] of the four footprint corners, ordered as
    :data:`CORNER_SIGNS`, in the osculating circle of the road (module doc).

    Args:
        n: lateral offset of the CoG [m].
        xi: heading relative to the road, ``psi - theta(s)`` [rad].
        kappa: road curvature at the CoG's s [1/m], left turns positive.
        length_m, width_m: the car's footprint [m].
        ops: namespace with ``sin``, ``cos``, ``sqrt``: ``numpy`` (arrays,
            broadcast) or ``casadi`` (symbols).
    """
    out = []
    for sa, sb in CORNER_SIGNS:
        a, b = sa * length_m / 2.0, sb * width_m / 2.0
        dx = a * ops.cos(xi) - b * ops.sin(xi)
        dy = n + a * ops.sin(xi) + b * ops.cos(xi)
        q = dx * dx + dy * dy
        out.append((2.0 * dy - kappa * q) / (1.0 + ops.sqrt((1.0 - kappa * dy) ** 2 + (kappa * dx) ** 2)))
    return out


def footprint_corners_frenet(road: Road, x, y, psi, length_m: float, width_m: float, s_hint=None):
    """Frenet coordinates (s, d) [m] of the four footprint corners (see
    :func:`footprint_corners_xy`) of a car whose CoG is at (x, y) [m] with
    heading psi [rad]; arrays of shape (..., 4).

    ``s_hint`` [m] is the car's approximate s; without it the CoG is
    projected first and serves as the hint for its corners, with a window
    of the car's half-diagonal plus :data:`CORNER_HINT_SLACK_M`. As in
    :meth:`planner.road.Road.to_frenet`, the hint only settles near-ties: a
    corner is always projected onto the nearest part of the road."""
    x, y, psi = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x, y, psi)))
    if s_hint is None:
        s_hint, _ = road.to_frenet(x, y)
    s_hint = np.broadcast_to(np.asarray(s_hint, dtype=float), x.shape)
    cx, cy = footprint_corners_xy(x, y, psi, length_m, width_m)
    window = 0.5 * math.hypot(length_m, width_m) + CORNER_HINT_SLACK_M
    return road.to_frenet(cx, cy, s_hint[..., None], hint_window_m=window)


def on_road(road: Road, s, d, margin_m: float = 0.0):
    """True where ``-w_right(s) + margin_m <= d <= w_left(s) - margin_m``
    (s, d, margin in m)."""
    s, d = np.asarray(s, dtype=float), np.asarray(d, dtype=float)
    return (d <= road.w_left(s) - margin_m) & (d >= margin_m - road.w_right(s))


def footprint_on_road(road: Road, x, y, psi, length_m: float, width_m: float, s_hint=None,
                      margin_m: float = 0.0):
    """True where all four footprint corners of the car at (x, y, psi)
    [m, m, rad] lie on the road, at least ``margin_m`` [m] inside the edges
    (MODEL.md section 3). Boolean array of the broadcast shape of x, y, psi."""
    s, d = footprint_corners_frenet(road, x, y, psi, length_m, width_m, s_hint)
    return np.all(on_road(road, s, d, margin_m), axis=-1)


def edge_distance(road: Road, s, d):
    """Signed distance [m] from lateral offset d [m] to the nearer edge at s
    [m], measured along the normal: positive inside the road."""
    s, d = np.asarray(s, dtype=float), np.asarray(d, dtype=float)
    return np.minimum(road.w_left(s) - d, road.w_right(s) + d)
