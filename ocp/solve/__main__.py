"""``python -m ocp.solve``: minimum time of a reference scenario.

    python -m ocp.solve --track NAME|FILE [--obstacles NAME|FILE] [--v0 MPS] [--N INT] [--out DIR]
                        [--d0 M] [--config SETTINGS.yaml]
                        [--vehicle NAME|FILE] [--surface NAME|FILE]
                        [--guess centreline|profile|planner] [--max-wall-time S]
                        [--export tum|forzaeth[,...]] [--tum-heading north|east]

Writes ``DIR/summary.json`` (``min_time_s``, ``solver_status``, ``N``,
``solve_time_s``, ``max_abs_beta_rad``, ..., and on a road with obstacles
``obstacles``: each one's side, why it was chosen and the solution's
clearance from it, and ``obstacle_clearance_m``, the smallest at the nodes,
``obstacle_clearance_between_m``, between them), ``DIR/trajectory.csv``
(:meth:`planner.trajectory.Trajectory.to_csv`), ``DIR/mesh.csv`` and
``DIR/problem.json``; default ``DIR`` is ``out/ocp/<track>``. With
``--export``, a solved OCP's trajectory also goes to ``DIR/raceline_tum.csv``
and ``DIR/raceline_states.csv`` (``tum``) and ``DIR/raceline_forzaeth.json``
(``forzaeth``); see :mod:`planner.export`. Exit codes:
0 solved, 1 Ipopt failed (its status on stderr; no trajectory written),
2 bad input (one line on stderr, nothing written).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from esm.common.cli import EXIT_OK, EXIT_SOLVER_FAILED, run_cli
from ocp.cli import planner_warm_start, scenario_parser, with_car_and_surface, with_solve_flags, write_ocp_exports

PROG = "ocp.solve"


def parser() -> argparse.ArgumentParser:
    ap = scenario_parser(PROG, "Minimum-time OCP of a scenario.", "out/ocp/<track>")
    ap.add_argument("--s0", type=float, default=0.0, metavar="M",
                    help="start arc length on the centreline, m (default 0); a closed lap ends there again")
    ap.add_argument("--d0", type=float, default=0.0, metavar="M", help="start lateral offset, m (default 0)")
    return ap


def _body(argv: Sequence[str] | None) -> int:
    from ocp.optimize import scenario, solve
    from ocp.problem import load_settings
    from ocp.result import save_result

    args = parser().parse_args(argv)
    settings = load_settings(args.config) if args.config is not None else None
    problem = scenario(args.track, v0_mps=args.v0, n_intervals=args.N, d0_m=args.d0, settings=settings,
                       s0_m=args.s0, obstacles=args.obstacles)
    problem = with_solve_flags(with_car_and_surface(problem, args.vehicle, args.surface), args.guess,
                               args.max_wall_time)
    warm = (planner_warm_start(problem, args.track, args.vehicle, args.surface, args.obstacles)
            if args.guess == "planner" else None)
    result = solve(problem, warm_start=warm)
    out = args.out if args.out is not None else Path("out") / "ocp" / str(problem.road.name)
    save_result(result, out)
    write_ocp_exports(out, result, problem.road, args,
                      f"sbmp ocp.solve minimum-time optimum: {problem.road.name}, {problem.vehicle.name} on "
                      f"{problem.surface.name}, {result.last_iterate_time_s:.4f} s")
    if not result.success:
        hint = (f": no trajectory of {problem.vehicle.name} on {problem.surface.name} from v0 = "
                f"{problem.start.v_mps:g} m/s stays on the road (the scenario is infeasible on this surface, "
                "e.g. the car cannot brake in time)") if result.status == "Infeasible_Problem_Detected" else ""
        print(f"{PROG}: Ipopt failed: {result.status} after {result.iterations} iterations{hint} "
              f"(no optimum; see {out / 'summary.json'}); what to try: {result.advice}", file=sys.stderr)
        return EXIT_SOLVER_FAILED
    clear = ""
    if result.obstacle_clearance_m is not None:
        passed = ", ".join(f"{o['obstacle']} on the {o['side']}" for o in result.obstacles)
        clear = (f"; obstacles passed {passed or '(none in the window)'}, smallest clearance "
                 f"{min(result.obstacle_clearance_m, result.obstacle_clearance_between_m):.3f} m")
    print(f"{PROG}: {problem.road.name} ({problem.vehicle.name} on {problem.surface.name}): minimum time "
          f"{result.min_time_s:.4f} s ({result.status}, N = {problem.n_intervals}, {result.iterations} iterations, "
          f"build {result.build_time_s:.2f} s, Ipopt {result.solve_time_s:.2f} s{clear}); wrote {out}",
          file=sys.stderr)
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    return run_cli(PROG, _body, argv)


if __name__ == "__main__":
    sys.exit(main())
