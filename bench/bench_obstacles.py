"""Planning-time cost of static obstacles: a lap of a track with 0, 10 and
50 obstacles (medians of a few runs, interleaved so that a busy machine
slows every count alike), printed as ratios to the lap without obstacles,
with the share of the planning time spent in the obstacle test itself
(:meth:`planner.road.obstacles.SweptCheck.clear`, timed inside the same
runs, so that share does not depend on the machine's load).

The obstacles are spread evenly along the lap, alternately on the left and
the right: cones of 0.5 m across, and every fifth a parked car (4.5 m x 1.9
m) along the road. Two placements:

* ``beside``: centres 6.5 m from the centreline of the 10 m road, just off
  it (built directly, not through the loader, which refuses obstacles
  wholly off the road). They are within reach of the primitives whenever the
  car is near that edge, so the test runs in full (broad phase,
  bounding-circle filter, exact distances), and they refuse almost no child
  (a handful, since the improvement searches explore nearer the edges): the
  laps are the same as without them, and the difference in planning time is
  the test's own cost;
* ``road``: centres 3.5 m from the centreline, on the road. They take the
  outer part of the road away from the racing line, so the search also has
  more to do (more expansions), on top of the test's cost.

The acceptance is at most +20 % for 10 obstacles. Besides the wall-clock
planning time, the bench prints each drive's CPU time (``time.process_time``,
both threads; a shared machine's stolen time does not count) and the
primitive batches the searches computed (deterministic), since on a busy
virtual machine the same drive's wall time moves by up to 20-40 % from run
to run.

The test runs in C, as in the search (``compiled``); ``--numpy-check`` runs
its numpy path instead, as without a C compiler (the same answers, so the
same plans).

    .venv/bin/python bench/bench_obstacles.py [--runs N] [--track mixed_circuit] [--counts 0 10 50]
        [--placements beside road] [--numpy-check]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from esm.manifold import load_or_build
from esm.params import load_surface, load_vehicle
from planner.config import load_planner_config
from planner.drive import drive, start_state
from planner.road import Circle, Rectangle, load_road, parse_obstacles
from planner.road.obstacles import SweptCheck
from planner.search import Planner

ACCEPT_RATIO_10 = 1.20
#: Lateral offset of the obstacles' centres [m] (alternately left and right), by placement.
OFFSET_M = {"beside": 6.5, "road": 3.5}
#: The lap's first and last metres stay free (the start and the finish line).
CLEAR_ENDS_M = 30.0


def strewn(road, count: int, placement: str) -> tuple:
    """``count`` obstacles along the lap (module docstring)."""
    span = road.length_m - 2.0 * CLEAR_ENDS_M
    items = []
    for k in range(count):
        s = CLEAR_ENDS_M + span * (k + 0.5) / count
        d = OFFSET_M[placement] * (1.0 if k % 2 == 0 else -1.0)
        if k % 5 == 4:
            items.append({"rectangle": {"s_m": s, "d_m": d, "length_m": 4.5, "width_m": 1.9}})
        else:
            items.append({"circle": {"s_m": s, "d_m": d, "radius_m": 0.25}})
    if placement == "road":
        return parse_obstacles(f"{count} obstacles on the road", items, road)
    out = []                                   # off the road: placed by hand (the loader refuses them)
    for it in items:
        (kind, v), = it.items()
        x, y = (float(c) for c in road.to_cartesian(v["s_m"], v["d_m"]))
        if kind == "circle":
            out.append(Circle(x, y, v["radius_m"]))
        else:
            out.append(Rectangle(x, y, v["length_m"], v["width_m"], float(road.theta(v["s_m"]))))
    return tuple(out)


class TimedCheck:
    """Wraps a planner's obstacle test and adds up the time spent in it [s]."""

    def __init__(self, check):
        self.check, self.seconds = check, 0.0

    def __getattr__(self, name):
        return getattr(self.check, name)

    def clear(self, *args, **kw):
        t0 = time.perf_counter()
        try:
            return self.check.clear(*args, **kw)
        finally:
            self.seconds += time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--track", default="mixed_circuit")
    ap.add_argument("--counts", type=int, nargs="*", default=[0, 10, 50])
    ap.add_argument("--placements", nargs="*", default=["beside", "road"], choices=sorted(OFFSET_M))
    ap.add_argument("--numpy-check", action="store_true", help="the obstacle test's numpy path, not its C")
    args = ap.parse_args()
    veh, sur = load_vehicle(), load_surface()
    m = load_or_build(veh, sur)
    cfg = load_planner_config()
    base = load_road(args.track)
    cases = [(0, "")] + [(n, p) for p in args.placements for n in args.counts if n > 0]
    roads = {(n, p): base.with_obstacles(strewn(base, n, p)) if n else base for n, p in cases}
    v0 = 13.0 if base.closed else 12.0
    stats = {c: {"median": [], "total": [], "lap": [], "clear": [], "failed": [], "expanded": [], "share": [],
                 "cpu": [], "batches": []}
             for c in cases}
    for run in range(args.runs):
        for case in cases:
            road = roads[case]
            planner = Planner(m, road, veh, sur, cfg)                  # cold primitive cache, as a new drive
            timed = None
            if planner.obstacle_check is not None:
                if args.numpy_check:
                    planner.obstacle_check = SweptCheck(road.obstacles, veh.length_m, veh.width_m,
                                                        cfg.road.road_margin_m)
                timed = planner.obstacle_check = TimedCheck(planner.obstacle_check)
            t0, c0 = time.perf_counter(), time.process_time()
            res = drive(planner, start_state(road, v0), keep_plans=True)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            st = stats[case]
            total = float(np.sum(res.plan_time_ms)) / 1e3
            st["median"].append(float(np.median(res.plan_time_ms)))
            st["total"].append(total)
            st["lap"].append(res.finish_time_s if res.finish_time_s is not None else float("nan"))
            st["clear"].append(res.obstacle_clearance_m)
            st["failed"].append(res.failed_plans)
            st["expanded"].append(sum(p.stats.nodes_expanded for p in res.plans))
            st["share"].append(timed.seconds / total if timed is not None else 0.0)
            st["cpu"].append(cpu)
            st["batches"].append(sum(p.stats.cache_misses for p in res.plans))
            print(f"run {run + 1}, {case[0]:3d} obstacles {case[1] or '-':6s}: {res.status}, lap "
                  f"{st['lap'][-1]:.2f} s, {res.replans} cycles ({res.failed_plans} failed), "
                  f"{st['expanded'][-1]} expanded, plan time median {st['median'][-1]:.1f} ms, per lap "
                  f"{total:.2f} s ({100 * st['share'][-1]:.1f} % in the obstacle test), smallest clearance "
                  f"{res.obstacle_clearance_m:.2f} m, drive wall {wall:.1f} s, CPU {cpu:.1f} s, "
                  f"{st['batches'][-1]} batches", flush=True)
    med0, tot0 = np.median(stats[(0, "")]["median"]), np.median(stats[(0, "")]["total"])
    cpu0, bat0 = np.median(stats[(0, "")]["cpu"]), np.median(stats[(0, "")]["batches"])
    how = "numpy" if args.numpy_check else "C"
    print(f"\n{base.name}, obstacle test in {how}, medians of {args.runs} runs (ratios to no obstacles):")
    for case in cases:
        st = stats[case]
        med, tot = np.median(st["median"]), np.median(st["total"])
        note = ""
        if case[0] == 10:
            note = f"  [<= {ACCEPT_RATIO_10:.2f}: {'met' if med / med0 <= ACCEPT_RATIO_10 else 'NOT met'}]"
        print(f"  {case[0]:3d} obstacles {case[1] or '-':6s}: plan time median {med:6.1f} ms ({med / med0:.2f} x), "
              f"per lap {tot:6.2f} s ({tot / tot0:.2f} x), drive CPU {np.median(st['cpu']):6.1f} s "
              f"({np.median(st['cpu']) / cpu0:.2f} x), batches {int(np.median(st['batches']))} "
              f"({np.median(st['batches']) / bat0:.2f} x), in the test {100 * np.median(st['share']):4.1f} %, "
              f"{int(np.median(st['expanded']))} expanded, lap {np.median(st['lap']):.2f} s, smallest clearance "
              f"{np.min(st['clear']):.2f} m, failed cycles {int(np.max(st['failed']))}{note}")


if __name__ == "__main__":
    main()
