"""Obstacles as gates: the search's early test for a child that can no longer
pass an obstacle ahead.

An obstacle on the road splits each of its cross-sections (where the road's
normal line at a station crosses it) into the room to its left and the room
to its right. The car's centre of gravity passes station ``sigma`` on the
left only at ``d >= hi(sigma) + w/2 + margin`` and on the right only at ``d
<= lo(sigma) - w/2 - margin``: the footprint's chord through the centre of
gravity along the road's normal is at least the car's width ``w`` long,
whatever the yaw. A side also needs the road beyond it: ``hi + w/2 + margin
<= w_left - w/2`` (left), ``lo - w/2 - margin >= -(w_right - w/2)`` (right).
A station that leaves neither side is not a gate (the swept test and the
drive's ``blocked`` reason deal with a wall), nor is one where the obstacle
lies beside the road (the road's edge is nearer).

A child at station ``s`` with lateral offset ``d``, lateral speed ``u`` and
speed along the road ``w`` reaches a gate ``Delta = sigma - s`` ahead at some
time ``t`` no later than ``T``: the time to cover ``Delta`` braking at the
friction limit ``a`` (no bound at all if it can stop before). With lateral
acceleration at the full friction limit as well, its offset at ``t`` lies in
``d + u t +/- a t^2 / 2``, and over all ``t`` in ``[0, T]`` within ``[min(d, d
+ u T - a T^2 / 2), max(d, d + u T + a T^2 / 2)]`` (each bound is convex in
``t``, so its extreme lies at an end). That counts the friction twice and
lets the car arrive at any time up to ``T``, so the test is optimistic: a
child that can reach neither side of some gate even so is doomed, and the
search drops it like a collision (:meth:`planner.search.Planner._children`,
``costs.prune_obstacles``). A child already beside a gate's side line is never
dropped for that gate.
Without the test the search finds that out only by expanding it, and every
node after it, until each child meets the obstacle: behind a parked car on
the exit of a drift that took a thousand expansions and a second and a half
per cycle.

The road's curvature is left out (the curvature term of the edge rule,
:meth:`planner.search.Planner.laterally_viable`, helps on one side and hurts
on the other); the test is for the short reach (``costs.obstacle_reach_m``)
in which it decides.
"""
from __future__ import annotations

import numpy as np

from planner.road.obstacle_constraints import obstacle_cross_sections
from planner.road.obstacles import station_range

#: Largest station spacing of the gates over an obstacle's range [m] (at least three: its ends and middle).
GATE_STEP_M = 0.25


class ObstacleGates:
    """The gates of a road's obstacles (module docstring).

    Args:
        road: the road (its ``obstacles`` give the gates).
        half_width_m: half the car's width [m].
        margin_m: clearance kept from an obstacle [m] (the search margin).
        reach_m: how far ahead of a child gates are tested [m].
        accel_mps2: the friction limit ``a`` [m/s^2] (braking and turning).
    """

    def __init__(self, road, half_width_m: float, margin_m: float, reach_m: float, accel_mps2: float):
        self.reach_m, self.accel_mps2 = float(reach_m), float(accel_mps2)
        self.closed, self.length_m = bool(road.closed), float(road.length_m)
        sig, left, right = [], [], []
        for o in road.obstacles:
            s_lo, s_hi = station_range(o, road)
            n = max(3, int(np.ceil((s_hi - s_lo) / GATE_STEP_M)) + 1)    # its middle too
            s = np.linspace(s_lo, s_hi, n)
            sw = road.wrap_s(s)
            lo, hi = obstacle_cross_sections(o, road, sw)
            w_l, w_r = np.asarray(road.w_left(sw), dtype=float), np.asarray(road.w_right(sw), dtype=float)
            on_road = (lo < w_l) & (hi > -w_r)                   # beside the road it is the edge's business
            wl, wr = w_l - half_width_m, w_r - half_width_m
            l_min = hi + half_width_m + margin_m                 # the centre of gravity's least d on the left
            r_max = lo - half_width_m - margin_m                 # its largest d on the right
            l_ok, r_ok = l_min <= wl, r_max >= -wr
            gate = np.isfinite(lo) & on_road & (l_ok | r_ok)
            sig.append(np.where(self.closed, np.mod(s, self.length_m), s)[gate])
            left.append(np.where(l_ok, l_min, np.inf)[gate])
            right.append(np.where(r_ok, r_max, -np.inf)[gate])
        sig_a = np.concatenate(sig) if sig else np.zeros(0)
        left_a = np.concatenate(left) if left else np.zeros(0)
        right_a = np.concatenate(right) if right else np.zeros(0)
        if self.closed and len(sig_a):                   # a second lap of gates: a reach across the start line
            sig_a, left_a, right_a = (np.concatenate([sig_a, sig_a + self.length_m]),
                                      np.concatenate([left_a, left_a]), np.concatenate([right_a, right_a]))
        order = np.argsort(sig_a, kind="stable")
        #: Gate stations [m] (sorted; on a closed road in [0, 2 L)), the least
        #: d [m] of a pass on the left (inf: no room) and the largest of a pass
        #: on the right (-inf: no room).
        self.s_m, self.left_min_m, self.right_max_m = sig_a[order], left_a[order], right_a[order]

    def __len__(self) -> int:
        return len(self.s_m)

    def passable(self, s_m: np.ndarray, d_m: np.ndarray, lateral_mps: np.ndarray,
                 along_mps: np.ndarray) -> np.ndarray:
        """True where a child (station ``s_m`` [m], unwrapped on a closed road;
        offset ``d_m`` [m]; speed across the road ``lateral_mps``, positive to
        the left, and along it ``along_mps``) can still reach a side of every
        gate within the reach ahead (module docstring)."""
        s = np.asarray(s_m, dtype=float)
        ok = np.ones(s.shape, dtype=bool)
        if len(self.s_m) == 0 or s.size == 0:
            return ok
        sq = np.mod(s, self.length_m) if self.closed else s
        lo_i = int(np.searchsorted(self.s_m, sq.min(), side="right"))
        hi_i = int(np.searchsorted(self.s_m, sq.max() + self.reach_m, side="right"))
        if hi_i <= lo_i:
            return ok
        g_s, g_l, g_r = self.s_m[lo_i:hi_i], self.left_min_m[lo_i:hi_i], self.right_max_m[lo_i:hi_i]
        delta = g_s[None, :] - sq[:, None]
        near = (delta > 0.0) & (delta <= self.reach_m)
        if not near.any():
            return ok
        a = self.accel_mps2
        w = np.maximum(np.asarray(along_mps, dtype=float), 0.0)[:, None]
        disc = w * w - 2.0 * a * delta
        with np.errstate(invalid="ignore"):
            T = (w - np.sqrt(np.maximum(disc, 0.0))) / a        # braking flat out: the latest arrival
        timed = near & (disc > 0.0)                              # can it stop first? then no bound
        d = np.asarray(d_m, dtype=float)[:, None]
        mid = d + np.asarray(lateral_mps, dtype=float)[:, None] * T
        spread = 0.5 * a * T * T
        reach_hi = np.maximum(d, mid + spread)                   # over every arrival time in [0, T]
        reach_lo = np.minimum(d, mid - spread)
        doomed = timed & (reach_hi < g_l[None, :]) & (reach_lo > g_r[None, :])
        return ~doomed.any(axis=1)
