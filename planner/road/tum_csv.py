"""Point tracks: TUM racetrack-database CSV files, smoothed into a road.

A file (as in ``../shared/data/tracks/``) has the header
:data:`TUM_HEADER` and rows ``x_m, y_m, w_tr_right_m, w_tr_left_m`` [m]: the
centreline of a closed loop in driving order and the distance from it to the
right and left edges. :func:`road_from_points` smooths the points into a
curvature-continuous centreline (periodic quintic smoothing spline) and
clips the width on the inside of a corner where the Frenet frame would fold.
"""
from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np

from planner.errors import RoadError
from planner.road.frenet import NODE_SPACING_M, Road

log = logging.getLogger(__name__)

CSV_SMOOTHING_RMS_M = 0.05
"""Target RMS distance of a smoothed CSV centreline from its points [m]."""

CSV_SPLINE_DEGREE = 5
"""Degree of the periodic smoothing spline through CSV points (5: curvature is C2)."""

MAX_INNER_WIDTH_OF_RADIUS = 0.9
"""CSV tracks: the width on the inside of a corner is clipped to this share
of the smallest radius of curvature within one road width along the
centreline (the Frenet frame folds at a centre of curvature)."""

TUM_HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m"
"""Header line of a TUM racetrack-database CSV."""


def read_tum_csv(path: str | Path) -> np.ndarray:
    """Read a TUM racetrack-database CSV: rows ``x_m, y_m, w_tr_right_m,
    w_tr_left_m``; lines starting with '#' and blank lines are skipped.

    Returns an (m, 4) array. Raises RoadError naming the file and line of a
    bad row (wrong number of fields, not a number, not finite, negative
    width), or if fewer than 8 points remain."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8-sig")         # a byte-order mark is not part of the header
    except OSError as exc:
        raise RoadError(f"{path}: cannot read file ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        line = path.read_bytes()[:exc.start].count(b"\n") + 1
        raise RoadError(f"{path}:{line}: not a text file (byte {exc.start} is not UTF-8)") from None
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
