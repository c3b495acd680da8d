"""Segment tracks: straights and circular arcs, exact geometry.

A segment YAML file (``tracks/*.yaml``) holds ``name``, ``closed``,
``width_m`` (or ``width_left_m`` and ``width_right_m``) [m], an optional
``description`` and ``segments``, a list of ``- straight: {length_m: 30}``
and ``- arc: {radius_m: 15, angle_deg: 180, direction: left}``, and an
optional ``obstacles`` list (:mod:`planner.road.obstacles`, checked against
the road once it is built). The road starts at the origin heading +x. Every node interval carries the exact
curvature of its segment and every junction is a node, so no interval
straddles a jump of curvature. A closed track must close to within
:data:`CLOSURE_TOL_M` and :data:`CLOSURE_TOL_DEG`; the (tiny) remaining gap
is spread along the lap. Every error names the file and the segment (number
and line).
"""
from __future__ import annotations

import math
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from esm.common.errors import ConfigError
from esm.common.strict_yaml import Field, check_mapping, check_value, read_yaml_mapping
from planner.errors import RoadError
from planner.road.frenet import NODE_SPACING_M, OPEN_EXTENSION_M, Road
from planner.road.obstacles import list_item_lines, one_key_items, parse_obstacles

CLOSURE_TOL_M = 0.01
"""A closed segment track must end within this distance of its start [m] ..."""

CLOSURE_TOL_DEG = 0.05
"""... and with its start heading to within this angle [deg]."""


@contextmanager
def road_errors() -> Iterator[None]:
    """Re-raise a :class:`ConfigError` from the block (a bad field, a bad
    file) as a :class:`RoadError` with the same message; a RoadError passes
    unchanged."""
    try:
        yield
    except RoadError:
        raise
    except ConfigError as exc:
        raise RoadError(str(exc)) from None


_TRACK_SCHEMA = {
    "name": Field(str),
    "description": Field(str, required=False, default=""),
    "closed": Field(bool),
    "width_m": Field(float, "m", positive=True, required=False),
    "width_left_m": Field(float, "m", positive=True, required=False),
    "width_right_m": Field(float, "m", positive=True, required=False),
    "segments": Field(list),
    "obstacles": Field(list, required=False, default=[]),
}
_STRAIGHT_SCHEMA = {"length_m": Field(float, "m", positive=True)}
_ARC_SCHEMA = {
    "radius_m": Field(float, "m", positive=True),
    "angle_deg": Field(float, "deg", positive=True, high=360.0),
    "direction": Field(str, choices=("left", "right")),
}


def _parse_segments(where: str, segments: Sequence[Any], lines: Sequence[int] = ()) -> list[tuple]:
    """Validate a 'segments' list; return tuples (kind, length_m, kappa_1pm,
    description). Errors name the segment by its 1-based number (and line)."""
    if len(segments) == 0:
        raise RoadError(f"{where}: 'segments' is empty; give at least one straight or arc")
    out = []
    forms = "'straight: {length_m: ...}' or 'arc: {radius_m: ..., angle_deg: ..., direction: left|right}'"
    for k, tag, line, kind, body in one_key_items(where, "segment", segments, lines, forms):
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
    with road_errors():
        for key, w in (("width_left_m", width_left_m), ("width_right_m", width_right_m)):
            check_value(where, key, w, Field(float, "m", positive=True))
        pieces = _parse_segments(where, segments, lines)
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
    with road_errors():
        check_value(name, "length_m", length_m, Field(float, "m", positive=True))
        check_value(name, "width_m", width_m, Field(float, "m", positive=True))
    return road_from_segments(name, [{"straight": {"length_m": float(length_m)}}], closed=False,
                              width_left_m=0.5 * width_m, width_right_m=0.5 * width_m)


def _check_text(path: Path) -> None:
    """Raise a RoadError naming the line if the file is not UTF-8 text (the
    YAML reader would fail with a decoding error of its own)."""
    try:
        data = path.read_bytes()
    except OSError:
        return                                            # the YAML reader says why
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise RoadError(f"{path}:{line}: not a text file (byte {exc.start} is not UTF-8)") from None


def load_segment_yaml(path: str | Path) -> Road:
    """Read a segment track file (fields in the docstring of this module).

    Raises:
        RoadError: unreadable file, not UTF-8 text, bad YAML, bad or missing
            field, bad segment, a closed track that does not close.
    """
    path = Path(path)
    where = str(path)
    _check_text(path)
    with road_errors():
        v = check_mapping(where, read_yaml_mapping(path), _TRACK_SCHEMA)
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
    road = road_from_segments(v["name"], v["segments"], closed=v["closed"], width_left_m=wl,
                              width_right_m=wr, where=where, lines=list_item_lines(path, "segments"), source=where)
    if not v["obstacles"]:
        return road
    return road.with_obstacles(parse_obstacles(where, v["obstacles"], road, list_item_lines(path, "obstacles")))


