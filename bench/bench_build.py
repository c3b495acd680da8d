"""Benchmark of building a planner, and of a drive's animation.

Building a :class:`planner.search.Planner` builds the symbolic functions of
its primitives (transient rollouts, the ramp families' poses); a tracked one
(``planner_for_plant`` with ``--plant lagged``) also builds the plant's
step, the friction estimator's window and the controller's Jacobians. Those
functions are built once per car, surface and numbers in a process
(:mod:`esm.common.memo`): the first planner of a process pays for them, the
next ones take them. Prints, for the ideal and the lagged car on the U-turn,
the first build in this process and the median of ``--runs`` builds after it,
and their ratio. Then drives the U-turn once and prints the median time of
``planner.plots.animate`` (the drive's ``drive.gif``) over ``--runs`` runs.

Run: ``.venv/bin/python bench/bench_build.py [--runs N] [--track NAME|FILE]``.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    sys.path.insert(0, str(ROOT))
    from esm.manifold import load_or_build
    from esm.params import load_surface, load_vehicle
    from planner.config import load_planner_config
    from planner.drive import drive, planner_for_plant, start_state
    from planner.plant import load_plant
    from planner.plots import animate
    from planner.road import load_road

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--track", default="uturn")
    args = parser.parse_args(argv)

    vehicle, surface = load_vehicle("reference_car"), load_surface("gravel")
    manifold = load_or_build(vehicle, surface)
    road, config = load_road(args.track), load_planner_config()
    start = start_state(road, 12.0)
    planner = None
    for plant_name in ("ideal", "lagged"):
        plant = load_plant(plant_name)
        times = []
        for _ in range(1 + args.runs):
            t0 = time.perf_counter()
            built, _ = planner_for_plant(manifold, road, vehicle, surface, config, plant, start)
            times.append(time.perf_counter() - t0)
            if plant_name == "ideal":
                planner = built
        later = statistics.median(times[1:])
        print(f"build a planner, {plant_name:6s} car on {road.name}: first {times[0]:.2f} s, "
              f"then median {later:.2f} s (of {args.runs}); first / later {times[0] / later:.1f}")

    result = drive(planner, start, keep_plans=True)
    with tempfile.TemporaryDirectory() as tmp:
        times = []
        for _ in range(args.runs):
            t0 = time.perf_counter()
            animate(result, road, Path(tmp) / "drive.gif")
            times.append(time.perf_counter() - t0)
    print(f"animate the {road.name} drive ({len(result.trajectory)} samples, up to 150 frames): "
          f"median {statistics.median(times):.2f} s (of {args.runs})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
