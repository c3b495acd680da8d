"""What a tracked planning cycle spends on its controller, by route.

A closed-loop cycle realises its plan before committing it (one LQR design
and three closed-loop rollouts: the nominal car, D -5 % and D +5 %) and
then designs the LQR of the committed reference. Both run on CasADi
functions: the step Jacobians (mapped over the samples) and the closed-loop
step (accumulated over them). This times, on a 6.4 s U-turn plan (321
samples) under each plant given, the design and the realisation with those
functions in CasADi's virtual machine and compiled to C
(``TrackingExecutor(compiled=True)``, what the drive uses), checks that both
routes give the same gains and realisations bit for bit, and prints the
medians of ``--repeats`` runs (wall time; run it on a quiet machine) and
their ratios.

    .venv/bin/python bench/bench_controller.py [--repeats N] [--plants lagged mismatch_dead_time_100ms]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from esm.manifold import load_or_build
from esm.params import load_surface, load_vehicle
from planner.config import load_planner_config
from planner.drive import start_state
from planner.plant import load_plant
from planner.road import load_road
from planner.search import Planner
from planner.tracking import TrackingExecutor

STRESS_SHARE = 0.05


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--plants", nargs="*", default=["lagged", "mismatch_dead_time_100ms"])
    args = ap.parse_args()
    veh, sur = load_vehicle(), load_surface()
    road = load_road("uturn")
    planner = Planner(load_or_build(veh, sur), road, veh, sur, load_planner_config())
    plan = planner.plan(start_state(road, 12.0), realtime=False)
    t, x, u = plan.t_s, plan.states, plan.inputs
    print(f"U-turn plan: {len(t)} samples over {t[-1] - t[0]:.1f} s; medians of {args.repeats} runs")
    for name in args.plants:
        plant = load_plant(name)
        rows, outputs = {}, {}
        for compiled in (False, True):
            t0 = time.perf_counter()
            ex = TrackingExecutor(plant, veh, sur, planner.config.timing.integration_step_s, x[0], u[0],
                                  stress_friction_share=STRESS_SHARE, compiled=compiled)
            build_s = time.perf_counter() - t0
            ex.realise(t, x, u)                                   # the mapped functions are built on first use
            design = _median_ms(lambda: ex.controller.design(t, x, u), args.repeats)
            realise = _median_ms(lambda: ex.realise(t, x, u), args.repeats)
            rows[compiled] = (build_s, design, realise)
            outputs[compiled] = (ex.controller.design(t, x, u).K, ex.realise(t, x, u))
        (k0, r0), (k1, r1) = outputs[False], outputs[True]
        same = (np.array_equal(k0, k1) and np.array_equal(r0.states, r1.states)
                and all(np.array_equal(a, b) for a, b in zip(r0.stressed, r1.stressed)))
        print(f"{name} (delay {ex.controller.delay} steps, state {ex.controller.nz}):")
        for compiled, label in ((False, "virtual machine"), (True, "compiled to C")):
            b, d, r = rows[compiled]
            print(f"  {label:>16}: build {b:5.2f} s, LQR design {d:6.1f} ms, realisation (design + 3 rollouts) "
                  f"{r:6.1f} ms, a cycle's both {d + r:6.1f} ms")
        (_, d0, q0), (_, d1, q1) = rows[False], rows[True]
        print(f"  {'ratio':>16}: design {d0 / d1:.2f} x, realisation {q0 / q1:.2f} x, both {(d0 + q0) / (d1 + q1):.2f} x;"
              f" same gains and realisations bit for bit: {same}")


if __name__ == "__main__":
    main()
