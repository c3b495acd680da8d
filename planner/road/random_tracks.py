"""Random tracks for property tests and the fuzz run: closed and open segment
tracks, TUM-style CSV laps and a figure-eight, each as the text of a track
file.

The drawing of parameters goes through a :class:`Draw` (two methods:
``uniform`` and ``integer``), so one sampling code serves both the tests
(a Hypothesis ``draw`` wrapped in tests/strategies.py, which shrinks) and the
fuzz command line (:class:`NumpyDraw`, from a seed). A sampler returns
``None`` when the drawn parameters give no acceptable track (the caller
rejects and draws again); every track returned loads with
:func:`planner.road.load_road` and keeps :data:`CLEARANCE_GAP_M` of ground
between parts of the road that are far apart along it.

Shapes (units in the names):

* closed segment tracks: 2-6 corners turning one way and up to two turning
  the other, radii 15-200 m, a straight of 10-150 m after every corner,
  8-14 m wide. The corner angles are scaled so that the lap turns by exactly
  +-360 deg; the straight lengths are then solved (a small linear programme)
  so that the lap closes exactly, staying as near to the drawn lengths as
  the bounds allow;
* open segment roads: 1-4 corners of either direction (20-150 deg), radii
  15-200 m, straights of 10-150 m between and around them;
* CSV laps: a smooth star-shaped closed curve (mean radius 60-160 m plus
  three harmonics), sampled at 2-6 m irregular spacing with 1-3 cm of
  Gaussian noise, started at a random point, in either direction, with a
  total width varying along the lap within 8-14 m;
* a figure-eight (lemniscate of Gerono) CSV whose centreline crosses itself.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Protocol, Sequence

import numpy as np

RADIUS_RANGE_M = (15.0, 200.0)
STRAIGHT_RANGE_M = (10.0, 150.0)
WIDTH_RANGE_M = (8.0, 14.0)
CLEARANCE_GAP_M = 6.0
"""Ground [m] required between the edges of two parts of a random road that
are more than :data:`CLEARANCE_NEIGHBOUR_M` apart along it."""
CLEARANCE_NEIGHBOUR_M = 60.0
"""Parts of the road closer than this along the centreline [m] are not
compared by the clearance check (on a 15 m radius their chord is still
wider than the road plus the gap)."""
CSV_NOISE_RANGE_M = (0.01, 0.03)
CSV_SPACING_RANGE_M = (2.0, 6.0)
CSV_MIN_RADIUS_M = 20.0
"""Smallest radius of curvature [m] of an accepted random CSV curve (before noise)."""


class Draw(Protocol):
    """Source of random parameters."""

    def uniform(self, low: float, high: float) -> float:
        """A float in [low, high]."""

    def integer(self, low: int, high: int) -> int:
        """An int in [low, high] (both included)."""


class NumpyDraw:
    """:class:`Draw` from a :class:`numpy.random.Generator` (seeded)."""

    def __init__(self, seed: int):
        self.rng = np.random.default_rng(seed)

    def uniform(self, low: float, high: float) -> float:
        return float(self.rng.uniform(low, high))

    def integer(self, low: int, high: int) -> int:
        return int(self.rng.integers(low, high + 1))


@dataclasses.dataclass(frozen=True)
class TrackCase:
    """A random track as file text, and where to start driving it.

    Attributes:
        kind: ``closed``, ``open`` or ``csv`` (``figure8`` for the crossing lap).
        name: the track's name (also the file stem).
        suffix: ``.yaml`` or ``.csv``.
        text: the file's content.
        s0_share: start station as a share of the lap (closed tracks; 0 for open roads).
    """

    kind: str
    name: str
    suffix: str
    text: str
    s0_share: float = 0.0

    def write(self, folder: str | Path) -> Path:
        """Write the file into ``folder``; return its path."""
        path = Path(folder) / f"{self.name}{self.suffix}"
        path.write_text(self.text)
        return path


# ----------------------------------------------------------------- segments

def _yaml_text(name: str, closed: bool, width_m: float, pieces: Sequence[tuple]) -> str:
    """Segment YAML of pieces ``("straight", length_m)`` / ``("arc", radius_m,
    signed_angle_deg)`` (left positive); floats in round-trip form."""
    lines = [f"name: {name}", f"closed: {'true' if closed else 'false'}", f"width_m: {width_m!r}", "segments:"]
    for p in pieces:
        if p[0] == "straight":
            lines.append(f"  - straight: {{length_m: {p[1]!r}}}")
        else:
            direction = "left" if p[2] > 0 else "right"
            lines.append(f"  - arc: {{radius_m: {p[1]!r}, angle_deg: {abs(p[2])!r}, direction: {direction}}}")
    return "\n".join(lines) + "\n"


def _arc_step(heading: float, radius_m: float, angle_rad: float) -> tuple[float, float]:
    """Displacement (dx, dy) [m] of an arc of ``radius_m`` turning by the
    signed ``angle_rad`` from ``heading`` [rad]."""
    sign = 1.0 if angle_rad > 0 else -1.0
    end = heading + angle_rad
    return (sign * radius_m * (math.sin(end) - math.sin(heading)),
            -sign * radius_m * (math.cos(end) - math.cos(heading)))


def close_lap(angles_deg: Sequence[float], preferred_radii_m: Sequence[float], preferred_lengths_m: Sequence[float],
              radius_range_m: tuple[float, float] = RADIUS_RANGE_M,
              straight_range_m: tuple[float, float] = STRAIGHT_RANGE_M) -> tuple[list[float], list[float]] | None:
    """Radii and straight lengths [m] that close a lap of ``[straight_0,
    arc_1, straight_1, ..., straight_{k-1}, arc_k]`` starting at the origin
    heading +x, with the arcs' signed angles ``angles_deg`` (left positive,
    adding up to +-360 deg).

    With the angles fixed, the end point is linear in the radii and the
    lengths, so closing the lap is a linear programme: the radii within
    ``radius_range_m`` and lengths within ``straight_range_m`` that close it
    with the smallest sum of relative changes from the preferred values.

    Returns:
        (radii, lengths), or None if no values within the ranges close the lap.
    """
    from scipy.optimize import linprog

    k = len(angles_deg)
    heading, cols_r, cols_l = 0.0, [], []
    for angle in angles_deg:
        a = math.radians(angle)
        cols_l.append((math.cos(heading), math.sin(heading)))
        cols_r.append(_arc_step(heading, 1.0, a))          # displacement per metre of radius
        heading += a
    a_eq = np.hstack([np.array(cols_r).T, np.array(cols_l).T, np.zeros((2, 2 * k))])
    pref = np.concatenate([np.asarray(preferred_radii_m, float), np.asarray(preferred_lengths_m, float)])
    # Variables: z = (R, L) (2k), then t (2k) >= |z - pref| / pref; minimise sum t.
    scale = np.diag(1.0 / pref)
    eye = np.eye(2 * k)
    a_ub = np.vstack([np.hstack([scale, -eye]), np.hstack([-scale, -eye])])
    b_ub = np.concatenate([np.ones(2 * k), -np.ones(2 * k)])
    c = np.concatenate([np.zeros(2 * k), np.ones(2 * k)])
    bounds = [radius_range_m] * k + [straight_range_m] * k + [(0.0, None)] * (2 * k)
    res = linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=np.zeros(2), bounds=bounds, method="highs")
    if res.status != 0:
        return None
    z = res.x[:2 * k]
    # Polish the closure to round-off (a correction of nanometres).
    m = a_eq[:, :2 * k]
    z = z - m.T @ np.linalg.solve(m @ m.T, m @ z)
    lo = np.array([radius_range_m[0]] * k + [straight_range_m[0]] * k)
    hi = np.array([radius_range_m[1]] * k + [straight_range_m[1]] * k)
    if np.any(z < lo - 1e-6) or np.any(z > hi + 1e-6):
        return None
    return [float(v) for v in z[:k]], [float(v) for v in z[k:]]


def sample_closed(draw: Draw, name: str = "random_closed", small: bool = False) -> TrackCase | None:
    """A closed segment track (module docstring), or None if the draw gives
    none (corner angles beyond 300 deg, no closing straights, the road
    passing too near itself). ``small``: 2-3 corners one way, at most one
    the other, radii 15-50 m, straights drawn at 10-40 m (laps of a few hundred metres,
    for drives inside the test suite)."""
    turn = 1.0 if draw.integer(0, 1) else -1.0
    n_main, n_counter = (draw.integer(2, 3), draw.integer(0, 1)) if small else (draw.integer(2, 6), draw.integer(0, 2))
    main = [draw.uniform(30.0, 180.0) for _ in range(n_main)]
    counter = [draw.uniform(20.0, 90.0) for _ in range(n_counter)]
    scale = (360.0 + sum(counter)) / sum(main)
    main = [a * scale for a in main]
    if max(main) > 300.0:
        return None
    angles = [turn * a for a in main] + [-turn * a for a in counter]
    # Counter-corners go between main corners, at drawn places (never first).
    order = list(range(n_main))
    for j in range(n_counter):
        order.insert(draw.integer(1, len(order)), n_main + j)
    radius_range = (RADIUS_RANGE_M[0], 50.0) if small else RADIUS_RANGE_M
    straight_range = (STRAIGHT_RANGE_M[0], 40.0) if small else STRAIGHT_RANGE_M
    turns = [angles[i] for i in order]
    radii = [draw.uniform(*radius_range) for _ in order]
    preferred = [draw.uniform(*straight_range) for _ in order]
    width = draw.uniform(*WIDTH_RANGE_M)
    s0_share = draw.uniform(0.0, 0.999)
    closed = close_lap(turns, radii, preferred, radius_range, STRAIGHT_RANGE_M if not small else (10.0, 60.0))
    if closed is None:
        return None
    pieces: list[tuple] = []
    for radius, length, angle in zip(*closed, turns):
        pieces += [("straight", length), ("arc", radius, angle)]
    case = TrackCase("closed", name, ".yaml", _yaml_text(name, True, width, pieces), s0_share)
    return case if clearance_ok(load_case(case)) else None


def sample_open(draw: Draw, name: str = "random_open", small: bool = False) -> TrackCase | None:
    """An open segment road (module docstring), or None if it passes too
    near itself (its straight extensions included). ``small``: 1-2 corners
    of radius 15-50 m and straights of 10-40 m."""
    n = draw.integer(1, 2) if small else draw.integer(1, 4)
    straight = (STRAIGHT_RANGE_M[0], 40.0) if small else STRAIGHT_RANGE_M
    pieces: list[tuple] = [("straight", draw.uniform(*straight))]
    radius = (RADIUS_RANGE_M[0], 50.0) if small else RADIUS_RANGE_M
    for _ in range(n):
        sign = 1.0 if draw.integer(0, 1) else -1.0
        pieces.append(("arc", draw.uniform(*radius), sign * draw.uniform(20.0, 150.0)))
        pieces.append(("straight", draw.uniform(*straight)))
    width = draw.uniform(*WIDTH_RANGE_M)
    case = TrackCase("open", name, ".yaml", _yaml_text(name, False, width, pieces))
    return case if clearance_ok(load_case(case)) else None


# --------------------------------------------------------------------- CSV

def _csv_text(name: str, x, y, w_right, w_left) -> str:
    rows = [f"{float(a)!r},{float(b)!r},{float(c)!r},{float(d)!r}" for a, b, c, d in zip(x, y, w_right, w_left)]
    return "\n".join([f"# {name}: random lap", "# x_m,y_m,w_tr_right_m,w_tr_left_m", *rows]) + "\n"


def _resample(xd: np.ndarray, yd: np.ndarray, seed: int) -> np.ndarray:
    """Irregular stations along a dense closed polyline: the points and the
    indices into it; spacing drawn in :data:`CSV_SPACING_RANGE_M`."""
    seg = np.hypot(np.diff(xd, append=xd[:1]), np.diff(yd, append=yd[:1]))
    s = np.concatenate([[0.0], np.cumsum(seg)])
    rng = np.random.default_rng(seed)
    lo, hi = CSV_SPACING_RANGE_M
    steps = rng.uniform(lo, hi, int(s[-1] / lo) + 2)
    st = np.cumsum(steps)
    st = st[st < s[-1] - lo]
    idx = np.searchsorted(s, st)
    return np.concatenate([[0], np.minimum(idx, len(xd) - 1)])


def sample_csv(draw: Draw, name: str = "random_csv", small: bool = False) -> TrackCase | None:
    """A TUM-style CSV lap (module docstring), or None if its curve is too
    tight (radius of curvature below :data:`CSV_MIN_RADIUS_M`). ``small``:
    mean radius 40-70 m (laps of 250-450 m)."""
    r0 = draw.uniform(40.0, 70.0) if small else draw.uniform(60.0, 160.0)
    harmonics = [(k, draw.uniform(0.0, 0.35 / k), draw.uniform(0.0, 2 * math.pi)) for k in (2, 3, 4)]
    w_mean = draw.uniform(9.0, 13.0)
    w_amp = draw.uniform(0.0, min(w_mean - WIDTH_RANGE_M[0], WIDTH_RANGE_M[1] - w_mean))
    w_phase = draw.uniform(0.0, 2 * math.pi)
    side_share = draw.uniform(0.4, 0.6)
    noise = draw.uniform(*CSV_NOISE_RANGE_M)
    reverse = bool(draw.integer(0, 1))
    start_share = draw.uniform(0.0, 1.0)
    seed = draw.integer(0, 2**31 - 1)
    phi = np.linspace(0.0, 2 * math.pi, 20000, endpoint=False)
    r = r0 * (1.0 + sum(a * np.cos(k * phi + p) for k, a, p in harmonics))
    xd, yd = r * np.cos(phi), r * np.sin(phi)
    # Curvature of the dense curve (periodic central differences).
    dx, dy = (np.roll(xd, -1) - np.roll(xd, 1)) / 2, (np.roll(yd, -1) - np.roll(yd, 1)) / 2
    ddx, ddy = np.roll(xd, -1) - 2 * xd + np.roll(xd, 1), np.roll(yd, -1) - 2 * yd + np.roll(yd, 1)
    kappa = (dx * ddy - dy * ddx) / np.hypot(dx, dy) ** 3
    if np.max(np.abs(kappa)) * CSV_MIN_RADIUS_M > 1.0:
        return None
    idx = _resample(xd, yd, seed)
    rng = np.random.default_rng(seed + 1)
    w_total = w_mean + w_amp * np.sin(phi[idx] + w_phase)
    w_left, w_right = side_share * w_total, (1.0 - side_share) * w_total
    x = xd[idx] + rng.normal(0.0, noise, len(idx))
    y = yd[idx] + rng.normal(0.0, noise, len(idx))
    w_left = w_left + rng.normal(0.0, noise, len(idx))
    w_right = w_right + rng.normal(0.0, noise, len(idx))
    if reverse:                      # driving the other way swaps the sides
        x, y, w_left, w_right = x[::-1], y[::-1], w_right[::-1], w_left[::-1]
    shift = int(start_share * len(x)) % len(x)
    x, y, w_left, w_right = (np.roll(a, -shift) for a in (x, y, w_left, w_right))
    return TrackCase("csv", name, ".csv", _csv_text(name, x, y, w_right, w_left), draw.uniform(0.0, 0.999))


def figure_eight(draw: Draw, name: str = "figure8") -> TrackCase:
    """A CSV lap along the lemniscate of Gerono ``x = a sin t, y = b sin t
    cos t`` (a 140-200 m, b 70-100 m): its centreline crosses itself at the
    origin. 2 m spacing, 1 cm of noise, 10 m wide."""
    a, b = draw.uniform(140.0, 200.0), draw.uniform(70.0, 100.0)
    seed = draw.integer(0, 2**31 - 1)
    t = np.linspace(0.0, 2 * math.pi, 40000, endpoint=False) + 0.3
    xd, yd = a * np.sin(t), b * np.sin(t) * np.cos(t)
    idx = _resample(xd, yd, seed)
    rng = np.random.default_rng(seed + 1)
    x = xd[idx] + rng.normal(0.0, 0.01, len(idx))
    y = yd[idx] + rng.normal(0.0, 0.01, len(idx))
    w = np.full(len(idx), 5.0)
    return TrackCase("figure8", name, ".csv", _csv_text(name, x, y, w, w))


# ------------------------------------------------------------------ checks

def load_case(case: TrackCase):
    """The :class:`planner.road.Road` of a case, through the file loaders
    (written to a temporary folder)."""
    import tempfile

    from planner.road.loader import load_road

    with tempfile.TemporaryDirectory() as tmp:
        return load_road(case.write(tmp))


def clearance_ok(road, gap_m: float = CLEARANCE_GAP_M, neighbour_m: float = CLEARANCE_NEIGHBOUR_M) -> bool:
    """True if no two centreline points more than ``neighbour_m`` [m] apart
    along the road (the shorter way round a lap) are closer than the widest
    road plus ``gap_m`` [m]; an open road is checked with its straight
    extensions (100 m of each)."""
    from scipy.spatial import cKDTree

    lo, hi = (0.0, road.length_m) if road.closed else (-100.0, road.length_m + 100.0)
    s = np.arange(lo, hi, 1.0)
    x, y = road.xy(s)
    w = float(np.max(road.w_left(s) + road.w_right(s)))
    pairs = cKDTree(np.column_stack([x, y])).query_pairs(w + gap_m, output_type="ndarray")
    if len(pairs) == 0:
        return True
    ds = np.abs(s[pairs[:, 0]] - s[pairs[:, 1]])
    if road.closed:
        ds = np.minimum(ds, road.length_m - ds)
    return bool(np.all(ds <= neighbour_m))


SAMPLERS = {"closed": sample_closed, "open": sample_open, "csv": sample_csv}
"""The samplers of the three kinds of random track (each takes ``small``)."""


def sample(kind: str, draw: Draw, name: str | None = None, small: bool = False, tries: int = 200) -> TrackCase:
    """A case of ``kind`` (``closed``, ``open``, ``csv``; see :data:`SAMPLERS`)
    drawn again until one is accepted (at most ``tries`` draws; RuntimeError after)."""
    fn = SAMPLERS[kind]
    for _ in range(tries):
        case = fn(draw, name or f"random_{kind}", small=small)
        if case is not None:
            return case
    raise RuntimeError(f"no acceptable {kind} track in {tries} draws")
