"""Planning-time benchmark of the hybrid A* planner (paper settings: 8 x 0.8 s
horizon, T_rep 0.8 s). Drives each track a few times and prints the median,
p95 and max planning time per replanning cycle (each the median over the
runs; the plan made before the start, while the car waits, apart) as
ratios to the targets (median 50 ms, p95 200 ms, max T_rep = 800 ms), the
lap time, the cycles whose search stopped on the deadline
(``timing.search_deadline_s``; their laps depend on the machine), and the
one-off cost of compiling the transient rollouts (measured with an empty
compile cache, outside every planning loop).

    .venv/bin/python bench/bench_planner.py [--runs N] [--tracks uturn ...] [--config FILE]
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from esm.manifold import load_or_build
from esm.params import load_surface, load_vehicle
from planner.config import load_planner_config
from planner.drive import drive, start_state
from planner.road import load_road
from planner.search import Planner

TARGET_MEDIAN_MS = 50.0
TARGET_P95_MS = 200.0
#: The shared track data beside the checkout (../shared/data/tracks).
SHARED_TRACKS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tracks"


def first_run_compile_s(manifold, vehicle, surface, cfg, road) -> tuple[float, float]:
    """Seconds to build a planner with an empty compile cache, and with the
    cache filled (the difference is the one-off compile)."""
    old = os.environ.get("XDG_CACHE_HOME")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["XDG_CACHE_HOME"] = tmp
        try:
            t0 = time.perf_counter()
            Planner(manifold, road, vehicle, surface, cfg)
            cold = time.perf_counter() - t0
            t0 = time.perf_counter()
            Planner(manifold, road, vehicle, surface, cfg)
            warm = time.perf_counter() - t0
        finally:
            if old is None:
                os.environ.pop("XDG_CACHE_HOME", None)
            else:
                os.environ["XDG_CACHE_HOME"] = old
    return cold, warm


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--tracks", nargs="*", default=["uturn", str(SHARED_TRACKS / "sbmp_circuit.csv"),
                                                     "mixed_circuit"])
    ap.add_argument("--config", default=None)
    ap.add_argument("--no-compile", action="store_true", help="run the rollouts in CasADi's virtual machine")
    args = ap.parse_args()
    veh, sur = load_vehicle(), load_surface()
    m = load_or_build(veh, sur)
    cfg = load_planner_config(args.config)
    target_max = cfg.timing.replan_period_s * 1e3
    if not args.no_compile:
        cold, warm = first_run_compile_s(m, veh, sur, cfg, load_road("uturn"))
        print(f"planner build: {cold:.2f} s with an empty compile cache, {warm:.2f} s cached "
              f"(one-off compile {cold - warm:.2f} s, never inside a planning cycle)")
    for track in args.tracks:
        road = load_road(track)
        v0 = 13.0 if road.closed else 12.0
        med, p95, mx, times, walls, late, first = [], [], [], [], [], [], []
        for _ in range(args.runs):
            planner = Planner(m, road, veh, sur, cfg, compiled=not args.no_compile)   # cold primitive cache
            t0 = time.perf_counter()
            res = drive(planner, start_state(road, v0))
            walls.append(time.perf_counter() - t0)
            pt = res.cycle_time_ms                   # the replanning cycles
            first.append(res.first_plan_ms)
            med.append(np.median(pt)); p95.append(np.percentile(pt, 95)); mx.append(pt.max())
            times.append(res.finish_time_s if res.finish_time_s is not None else float("nan"))
            late.append(res.late_plans)
        M, P, X = np.median(med), np.median(p95), np.median(mx)
        print(f"{road.name:>14s}: {res.replans:4d} cycles, {res.status}, finish {np.median(times):.2f} s | "
              f"plan time median {M:6.1f} ms ({M / TARGET_MEDIAN_MS:.2f} x target), "
              f"p95 {P:6.1f} ms ({P / TARGET_P95_MS:.2f} x), max {X:6.1f} ms ({X / target_max:.2f} x T_rep) | "
              f"drive wall {np.median(walls):.1f} s (runs: median {', '.join(f'{v:.0f}' for v in med)} ms; "
              f"late cycles {', '.join(str(n) for n in late)}; laps {', '.join(f'{t:.2f}' for t in times)} s; "
              f"the plan before the start {np.median(first):.0f} ms, not a cycle)")


if __name__ == "__main__":
    main()
