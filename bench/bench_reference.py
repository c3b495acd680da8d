"""How far each plan is a full reference: drives each track once, keeps
every cycle's plan, and feeds each 0.8 s primitive's inputs open loop to the
model (a fine simulation, 2 ms steps) from the plan's own state at the
primitive's start. Prints, per primitive family, the end's position and
heading error (median, p95, max) and the share within the issue's bounds
(0.05 m and 0.01 rad), and the largest input rates of the plans.

    .venv/bin/python bench/bench_reference.py [--tracks uturn ...] [--config FILE]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from esm.manifold import load_or_build
from esm.model import InputIndex as U
from esm.model import StateIndex as S
from esm.params import load_surface, load_vehicle
from esm.simulate import simulate
from planner.config import load_planner_config
from planner.drive import drive, start_state
from planner.primitives import Family
from planner.road import load_road
from planner.search import Planner

SHARED_TRACKS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tracks"
POS_BOUND_M, PSI_BOUND_RAD = 0.05, 0.01


def primitive_errors(plan, vehicle, surface, steps: int) -> list[tuple[int, float, float]]:
    """(family, position error [m], heading error [rad]) at the end of each
    primitive of ``plan``, fed open loop from the plan's state at its start."""
    out = []
    for j in range(len(plan.families)):
        sl = slice(j * steps, (j + 1) * steps + 1)
        x = plan.states[sl]
        sim = simulate(vehicle, surface, x[0], plan.t_s[sl], plan.inputs[sl], dt_max_s=0.002)
        e = sim.states[-1] - x[-1]
        out.append((int(plan.families[j]), float(np.hypot(e[S.X], e[S.Y])), float(abs(e[S.PSI]))))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracks", nargs="*", default=["uturn", str(SHARED_TRACKS / "sbmp_circuit.csv"),
                                                     "mixed_circuit"])
    ap.add_argument("--config", default=None)
    args = ap.parse_args()
    vehicle, surface = load_vehicle(), load_surface()
    manifold = load_or_build(vehicle, surface)
    cfg = load_planner_config(args.config)
    steps = cfg.timing.steps_per_primitive
    print(f"{'track':<16}{'family':<11}{'n':>6}{'pos med':>9}{'p95':>8}{'max':>8}{'psi med':>9}{'p95':>8}"
          f"{'max':>8}{'within':>8}")
    for track in args.tracks:
        road = load_road(track)
        res = drive(Planner(manifold, road, vehicle, surface, cfg), start_state(road, 13.0 if road.closed else 12.0),
                    keep_plans=True)
        rows = [r for p in res.plans if p.feasible for r in primitive_errors(p, vehicle, surface, steps)]
        fam = np.array([r[0] for r in rows])
        pos, psi = np.array([r[1] for r in rows]), np.array([r[2] for r in rows])
        for f in sorted(set(fam.tolist())):
            m = fam == f
            within = np.mean((pos[m] <= POS_BOUND_M) & (psi[m] <= PSI_BOUND_RAD))
            print(f"{road.name:<16}{Family(f).name.lower():<11}{int(m.sum()):>6}{np.median(pos[m]):>9.3f}"
                  f"{np.percentile(pos[m], 95):>8.3f}{pos[m].max():>8.3f}{np.median(psi[m]):>9.4f}"
                  f"{np.percentile(psi[m], 95):>8.4f}{psi[m].max():>8.4f}{within:>8.0%}")
        rates = [np.max(np.abs(np.diff(p.inputs, axis=0)) / np.diff(p.t_s)[:, None], axis=0)
                 for p in res.plans if p.feasible]
        r = np.max(np.array(rates), axis=0)
        print(f"{road.name:<16}lap {res.finish_time_s:.2f} s ({res.status}); largest plan rates: steering "
              f"{r[U.DELTA]:.2f} rad/s, rear slip {r[U.LAM]:.2f} 1/s")


if __name__ == "__main__":
    main()
