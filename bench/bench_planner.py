"""Planning-time benchmark of the hybrid A* planner (paper settings: 8 x 0.8 s
horizon, T_rep 0.8 s). Drives each track a few times and prints the median,
p95 and max planning time per cycle (medians over runs) and the ratios to the
targets (median < 150 ms, max < T_rep = 800 ms).

    .venv/bin/python bench/bench_planner.py [--runs N] [--tracks uturn ...]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from planner.drive import drive, start_state
from esm.manifold import load_or_build
from esm.params import load_surface, load_vehicle
from planner.config import load_planner_config
from planner.road import load_road
from planner.search import Planner

TARGET_MEDIAN_MS = 150.0
#: The shared track data beside the checkout (../shared/data/tracks).
SHARED_TRACKS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tracks"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--tracks", nargs="*", default=["uturn", str(SHARED_TRACKS / "sbmp_circuit.csv"),
                                                     "mixed_circuit"])
    ap.add_argument("--config", default=None)
    args = ap.parse_args()
    veh, sur = load_vehicle(), load_surface()
    m = load_or_build(veh, sur)
    cfg = load_planner_config(args.config)
    target_max = cfg.timing.replan_period_s * 1e3
    for track in args.tracks:
        road = load_road(track)
        v0 = 13.0 if road.closed else 12.0
        med, p95, mx, times = [], [], [], []
        for _ in range(args.runs):
            planner = Planner(m, road, veh, sur, cfg)      # cold primitive cache each run
            t0 = time.perf_counter()
            res = drive(planner, start_state(road, v0))
            wall = time.perf_counter() - t0
            pt = res.plan_time_ms
            med.append(np.median(pt)); p95.append(np.percentile(pt, 95)); mx.append(pt.max())
            times.append(res.finish_time_s if res.finish_time_s is not None else float("nan"))
        M, P, X = np.median(med), np.median(p95), np.median(mx)
        print(f"{road.name:>14s}: {res.replans:4d} cycles, status {res.status}, finish {np.median(times):.2f} s | "
              f"plan time median {M:6.1f} ms ({M / TARGET_MEDIAN_MS:.2f} x target), p95 {P:6.1f} ms, "
              f"max {X:6.1f} ms ({X / target_max:.2f} x T_rep) | drive wall {wall:.1f} s")


if __name__ == "__main__":
    main()
