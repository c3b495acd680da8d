"""Corners of a road and how a trajectory drives through them: the
per-corner table of ``python -m ocp.report``.

**The corner rule** (:func:`find_corners`). The curvature ``kappa(s)`` of the
centreline is sampled every ``ds_m`` over the lap window (``[s0, s0 + L]`` of
a closed road, ``[s0, finish]`` of an open one) and smoothed with a centred
moving average over ``smooth_m`` metres (periodic on a closed road; an open
road's straight extensions count as straight). A corner is a maximal run where
the smoothed ``abs(kappa)`` exceeds ``1 / radius_max_m`` with one sign of
``kappa`` (a left and a right turn are two corners even when they touch, as in
an S-bend). Runs of the same sign separated by less than ``merge_gap_m`` are
merged (a corner with two apexes is one corner); runs that turn the heading by
less than ``min_turn_rad`` in total are dropped (kinks of a noisy centreline).
The smoothing only decides which corners there are: each boundary is then
moved to where the raw curvature crosses the threshold (searched within
``smooth_m / 2`` outside the smoothed run, located by bisection on
``road.kappa``), so a corner of a segment track starts and ends exactly at
its arc. Entry is the start of the run, exit its end. A corner through the
start line of a closed lap is split by the line (the lap starts and ends
inside it).

**Passages** (:func:`passage`). A trajectory is mapped to the lap window by
its ``s_m`` column, shifted by whole laps so that its first sample lies near
``s0`` (the planner counts the progress of a start past half a lap from
``s0 - L``, the OCP from ``s0``). The entry and exit times are the first
crossings of the corner's boundaries (linear interpolation in the samples, so
a projection that steps back for a moment does not count twice); the entry
and exit speeds are the speeds at those times; the apex speed is the lowest
speed between them, and the apex is where it occurs.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

import numpy as np

from planner.road import RoadLike

#: Defaults of the corner rule (see the module docstring).
RADIUS_MAX_M = 60.0
SMOOTH_M = 10.0
MERGE_GAP_M = 10.0
MIN_TURN_RAD = 0.2
SAMPLE_DS_M = 0.25


@dataclasses.dataclass(frozen=True)
class Corner:
    """One corner of the lap window.

    Attributes:
        number: 1, 2, ... in driving order from the start.
        s_start_m, s_end_m: entry and exit arc lengths in the lap window, m
            (``s0 <= s_start_m < s_end_m <= s0 + L``; may exceed the road
            length on a closed road started at ``s0 > 0``).
        direction: ``"left"`` or ``"right"``.
        min_radius_m: smallest radius of the centreline in the corner, m.
        turning_rad: heading change of the centreline over the corner, rad (abs).
    """

    number: int
    s_start_m: float
    s_end_m: float
    direction: str
    min_radius_m: float
    turning_rad: float

    @property
    def length_m(self) -> float:
        """Centreline length of the corner, m."""
        return self.s_end_m - self.s_start_m


@dataclasses.dataclass(frozen=True)
class Passage:
    """How one trajectory drives through one corner (``None``: not reached).

    Attributes:
        t_entry_s, t_exit_s: times of the first crossings of entry and exit, s.
        entry_v_mps, exit_v_mps: speeds there, m/s.
        apex_v_mps: lowest speed between entry and exit, m/s.
        apex_s_m: lap-window arc length of that lowest speed, m.
    """

    t_entry_s: float
    t_exit_s: float
    entry_v_mps: float
    exit_v_mps: float
    apex_v_mps: float
    apex_s_m: float

    @property
    def time_s(self) -> float:
        """Time spent in the corner, s."""
        return self.t_exit_s - self.t_entry_s


def lap_window(road: RoadLike, s0_m: float = 0.0) -> tuple[float, float]:
    """Arc-length window of the lap from ``s0_m``, m: ``(s0, s0 + L)`` on a
    closed road, ``(s0, finish)`` on an open one."""
    s0 = float(s0_m)
    end = s0 + float(road.length_m) if road.closed else float(road.finish_s_m)
    return s0, end


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges ``[i, j]`` (inclusive) of the True runs of ``mask``."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))


def _crossing(road: RoadLike, lo: float, hi: float, threshold: float, sign: float, iters: int = 30) -> float:
    """Bisection for the arc length in ``[lo, hi]`` where ``sign * kappa``
    crosses ``threshold`` (``lo`` side below, ``hi`` side above, or the
    reverse); ``road.kappa`` is evaluated at wrapped stations."""
    def above(s: float) -> bool:
        return bool(sign * float(_kappa(road, np.array([s]))[0]) > threshold)

    a_lo = above(lo)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if above(mid) == a_lo:
            lo = mid
        else:
            hi = mid
    return hi if not a_lo else lo


def _kappa(road: RoadLike, s: np.ndarray) -> np.ndarray:
    """Curvature at lap-window stations (wrapped on a closed road), 1/m."""
    if road.closed:
        s = np.mod(s, float(road.length_m))
    return np.asarray(road.kappa(s), dtype=float)


def find_corners(road: RoadLike, s0_m: float = 0.0, *, radius_max_m: float = RADIUS_MAX_M,
                 smooth_m: float = SMOOTH_M, merge_gap_m: float = MERGE_GAP_M,
                 min_turn_rad: float = MIN_TURN_RAD, ds_m: float = SAMPLE_DS_M) -> list[Corner]:
    """Corners of the lap from ``s0_m`` (the rule in the module docstring).

    Args:
        road: the road.
        s0_m: start of the lap, m.
        radius_max_m: a corner is tighter than this (smoothed), m.
        smooth_m: width of the moving average of the curvature, m.
        merge_gap_m: runs of one sign closer than this are one corner, m.
        min_turn_rad: smallest heading change of a corner, rad.
        ds_m: sampling step of the curvature, m.

    Returns:
        The corners in driving order, numbered from 1.
    """
    if not (radius_max_m > 0 and smooth_m >= 0 and merge_gap_m >= 0 and ds_m > 0):
        raise ValueError("radius_max_m and ds_m must be > 0, smooth_m and merge_gap_m >= 0")
    lo, hi = lap_window(road, s0_m)
    n = max(2, int(math.ceil((hi - lo) / ds_m)) + 1)
    s = np.linspace(lo, hi, n)
    h = s[1] - s[0]
    half = int(round(0.5 * smooth_m / h))
    pad = np.arange(1, half + 1) * h
    s_ext = np.concatenate([lo - pad[::-1], s, hi + pad])
    k_ext = _kappa(road, s_ext)
    if half:
        kernel = np.full(2 * half + 1, 1.0 / (2 * half + 1))
        k_smooth = np.convolve(k_ext, kernel, mode="valid")
    else:
        k_smooth = k_ext
    k_raw = k_ext[half:half + n]
    threshold = 1.0 / radius_max_m

    runs: list[list[Any]] = []       # [i0, i1, sign]
    for sign in (1.0, -1.0):
        for i0, i1 in _runs(sign * k_smooth > threshold):
            runs.append([i0, i1, sign])
    runs.sort(key=lambda r: r[0])
    merged: list[list[Any]] = []
    gap = int(round(merge_gap_m / h))
    for r in runs:
        if merged and merged[-1][2] == r[2] and r[0] - merged[-1][1] - 1 < gap:
            merged[-1][1] = r[1]
        else:
            merged.append(list(r))

    corners: list[Corner] = []
    for i0, i1, sign in merged:
        # Refine the boundaries on the raw curvature, within smooth_m / 2 outside the run.
        j_lo, j_hi = max(0, i0 - half), min(n - 1, i1 + half)
        above = sign * k_raw[j_lo:j_hi + 1] > threshold
        if not np.any(above):
            continue
        a = j_lo + int(np.argmax(above))
        b = j_lo + len(above) - 1 - int(np.argmax(above[::-1]))
        s_a = lo if a == 0 else _crossing(road, float(s[a - 1]), float(s[a]), threshold, sign)
        s_b = hi if b == n - 1 else _crossing(road, float(s[b]), float(s[b + 1]), threshold, sign)
        seg = (s >= s_a) & (s <= s_b)
        k_seg = k_raw[seg]
        if k_seg.size < 2:
            continue
        turning = abs(float(np.diff(np.asarray(road.theta(np.array([s_a, s_b])), dtype=float))[0]))
        if turning < min_turn_rad:
            continue
        kmax = float(np.max(np.abs(k_seg)))
        corners.append(Corner(number=len(corners) + 1, s_start_m=float(s_a), s_end_m=float(s_b),
                              direction="left" if sign > 0 else "right",
                              min_radius_m=math.inf if kmax == 0 else 1.0 / kmax, turning_rad=turning))
    return corners


def to_lap_window(road: RoadLike, s_m: np.ndarray, s0_m: float = 0.0) -> np.ndarray:
    """Progress ``s_m`` of a trajectory (unwrapped, starting near the lap's
    start) in the lap window: shifted by whole laps of a closed road so that
    its first sample lies within half a lap of ``s0_m``."""
    s = np.asarray(s_m, dtype=float)
    if not road.closed or not s.size:
        return s
    L = float(road.length_m)
    return s + L * round((float(s0_m) - float(s[0])) / L)


def _first_crossing(t: np.ndarray, s: np.ndarray, s_line: float) -> float | None:
    """Time of the first sample interval where ``s`` reaches ``s_line``
    (linear interpolation), or None if it never does."""
    hit = s >= s_line
    if not np.any(hit):
        return None
    k = int(np.argmax(hit))
    if k == 0:
        return float(t[0])
    s0, s1 = s[k - 1], s[k]
    w = (s_line - s0) / (s1 - s0) if s1 != s0 else 1.0
    return float(t[k - 1] + w * (t[k] - t[k - 1]))


def passage(corner: Corner, t_s: np.ndarray, s_m: np.ndarray, v_mps: np.ndarray) -> Passage | None:
    """How a trajectory (times, lap-window arc lengths, speeds) drives
    through ``corner`` (None if it does not reach the exit)."""
    t, s, v = (np.asarray(a, dtype=float) for a in (t_s, s_m, v_mps))
    t_in = _first_crossing(t, s, corner.s_start_m)
    t_out = _first_crossing(t, s, corner.s_end_m)
    if t_in is None or t_out is None:
        return None
    v_in, v_out = float(np.interp(t_in, t, v)), float(np.interp(t_out, t, v))
    inside = (t > t_in) & (t < t_out)
    cand_v = np.concatenate([[v_in, v_out], v[inside]])
    cand_s = np.concatenate([[corner.s_start_m, corner.s_end_m], s[inside]])
    k = int(np.argmin(cand_v))
    return Passage(t_entry_s=t_in, t_exit_s=t_out, entry_v_mps=v_in, exit_v_mps=v_out,
                   apex_v_mps=float(cand_v[k]), apex_s_m=float(cand_s[k]))


def _passage_keys(prefix: str, p: Passage | None) -> dict[str, float | None]:
    keys = ("entry_v_mps", "apex_v_mps", "apex_s_m", "exit_v_mps", "time_s")
    if p is None:
        return {f"{prefix}_{k}": None for k in keys}
    return {f"{prefix}_entry_v_mps": p.entry_v_mps, f"{prefix}_apex_v_mps": p.apex_v_mps,
            f"{prefix}_apex_s_m": p.apex_s_m, f"{prefix}_exit_v_mps": p.exit_v_mps, f"{prefix}_time_s": p.time_s}


def corner_table(corners: Sequence[Corner], planner: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
                 ocp: tuple[np.ndarray, np.ndarray, np.ndarray] | None) -> list[dict[str, Any]]:
    """Rows of the per-corner table (JSON-ready, units in the keys).

    Args:
        corners: from :func:`find_corners`.
        planner, ocp: ``(t_s, s_m, v_mps)`` of each trajectory, ``s_m`` in
            the lap window (:func:`to_lap_window`), or None.

    Each row holds the corner (``corner``, ``direction``, ``s_start_m``,
    ``s_end_m``, ``length_m``, ``min_radius_m``, ``turning_deg``), for
    ``planner_`` and ``ocp_`` the entry, apex and exit speed, the apex's
    arc length and the time in the corner, and ``time_lost_s`` (planner's
    time in the corner minus the OCP's) and ``gap_at_exit_s`` (planner's
    time at the exit minus the OCP's: the time lost since the start). Figures
    of a trajectory that does not reach the exit are None.
    """
    rows = []
    for c in corners:
        pp = passage(c, *planner) if planner is not None else None
        po = passage(c, *ocp) if ocp is not None else None
        row: dict[str, Any] = {"corner": c.number, "direction": c.direction, "s_start_m": c.s_start_m,
                               "s_end_m": c.s_end_m, "length_m": c.length_m, "min_radius_m": c.min_radius_m,
                               "turning_deg": math.degrees(c.turning_rad)}
        row.update(_passage_keys("planner", pp))
        row.update(_passage_keys("ocp", po))
        both = pp is not None and po is not None
        row["time_lost_s"] = pp.time_s - po.time_s if both else None
        row["gap_at_exit_s"] = pp.t_exit_s - po.t_exit_s if both else None
        rows.append(row)
    return rows


def time_lost_split(rows: Sequence[dict[str, Any]], planner_time_s: float | None,
                    ocp_time_s: float | None) -> dict[str, float | None]:
    """Total time lost (planner minus OCP), s, split into the corners (sum of
    ``time_lost_s``) and the rest of the lap (straights, and what is outside
    every corner); None where a figure is missing."""
    total = planner_time_s - ocp_time_s if planner_time_s is not None and ocp_time_s is not None else None
    lost = [r["time_lost_s"] for r in rows]
    in_corners = float(sum(lost)) if lost and all(x is not None for x in lost) else (0.0 if not lost else None)
    rest = total - in_corners if total is not None and in_corners is not None else None
    return {"time_lost_total_s": total, "time_lost_corners_s": in_corners, "time_lost_elsewhere_s": rest}
