"""``python -m ocp.report``: the planner against the minimum-time optimum.

    python -m ocp.report --track NAME|FILE [--obstacles NAME|FILE] [--v0 MPS] [--s0 M] [--N INT] [--out DIR]
                         [--planner-config YAML] [--config SETTINGS.yaml]
                         [--vehicle NAME|FILE] [--surface NAME|FILE]
                         [--refine-config YAML | --no-refine]
                         [--export tum|forzaeth[,...]] [--tum-heading north|east] [-q|--quiet]

Drives the planner and solves the OCP on the same scenario, both from arc
length ``--s0`` on the centreline (default 0; heading along the road, at
``--v0``, beta = r = 0; a closed lap ends back there), then writes
``DIR/report.md`` (figures as PNG beside it), a self-contained
``DIR/report.html``, ``DIR/summary.json`` (``planner_time_s``,
``ocp_time_s``, ``ratio``, the per-corner table ``corners``, the planner's
``planner_family_time_share``, ...) and both trajectories
(``planner_trajectory.csv``, ``ocp_trajectory.csv``); default ``DIR`` is
``out/report/<track>``. Unless ``--no-refine``, the scenario is driven a
second time with the refinement stage on (``--refine-config``, default the
shipped ``planner/configs/refine.yaml``): the report shows its lap, ratio
and corner table beside the first, ``summary.json`` holds them under
``refined``, and its trajectory is ``refined_trajectory.csv``. With
``--export``, the OCP's optimal trajectory (not the planner's laps, whose
trajectories stay in the CSVs above) also goes to ``DIR/raceline_tum.csv``
and ``DIR/raceline_states.csv`` (``tum``) and ``DIR/raceline_forzaeth.json``
(``forzaeth``), when Ipopt solved it; see :mod:`planner.export`.
Progress goes to stderr: on a terminal a bar per planner drive (metres of
the lap, planning cycle, elapsed time, estimate of the time left;
:mod:`planner.progress`), and the log lines (the drives' laps, the OCP
solve's iteration, objective and infeasibility every
``options.progress_every_s``). ``-q``/``--quiet`` turns all of it off (no
bars, no INFO lines: warnings, errors and the result line remain).
Exit codes: 0 written, 1 Ipopt failed on the main solve (report written,
with the status and no optimum), 2 bad input (nothing written).
"""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Sequence

from esm.common.cli import EXIT_OK, EXIT_SOLVER_FAILED, run_cli
from ocp.cli import scenario_parser, write_ocp_exports
from planner.progress import add_quiet_argument, drive_progress

PROG = "ocp.report"


def parser() -> argparse.ArgumentParser:
    ap = scenario_parser(PROG, "Planner against the OCP optimum.", "out/report/<track>")
    ap.add_argument("--planner-config", type=Path, default=None, metavar="YAML", help="planner settings file")
    ap.add_argument("--refine-config", type=Path, default=None, metavar="YAML",
                    help="planner settings of the second drive, with the refinement on "
                         "(default: the shipped planner/configs/refine.yaml)")
    ap.add_argument("--no-refine", action="store_true", help="drive once, without the refined second drive")
    ap.add_argument("--s0", type=float, default=0.0, metavar="M",
                    help="start arc length on the centreline, m (default 0); a closed lap ends there again")
    add_quiet_argument(ap)
    return ap


def _drive_with_bar(quiet: bool):
    """A ``drive_fn`` for :func:`ocp.compare.run_comparison`: each drive
    (the planner's, then the refined one) with a progress bar of its own
    (:func:`planner.progress.drive_progress`; none with ``quiet``)."""
    from planner.drive import drive_scenario

    labels = iter(("planner", "refined"))

    def drive_fn(*args, **kwargs):
        """:func:`planner.drive.drive_scenario` with a progress bar."""
        with drive_progress(quiet=quiet, desc=next(labels, "planner")) as progress:
            return drive_scenario(*args, progress=progress, **kwargs)

    return drive_fn


def _body(argv: Sequence[str] | None) -> int:
    from ocp import plots
    from ocp.compare import run_comparison, write_report
    from ocp.problem import load_settings

    args = parser().parse_args(argv)
    if args.quiet:
        logging.getLogger().setLevel(logging.WARNING)   # the INFO lines are progress (run_cli restores the level)
    settings = load_settings(args.config) if args.config is not None else None
    from planner.config import CONFIG_DIR, load_planner_config

    refine_config = None if args.no_refine else (args.refine_config or CONFIG_DIR / "refine.yaml")
    if refine_config is not None:
        load_planner_config(refine_config)          # a bad file is exit 2 before any drive
    comp = run_comparison(args.track, args.v0, args.N, planner_config=args.planner_config, settings=settings,
                          s0_m=args.s0, vehicle=args.vehicle, surface=args.surface, refine_config=refine_config,
                          guess=args.guess, max_wall_time_s=args.max_wall_time, obstacles=args.obstacles,
                          drive_fn=_drive_with_bar(args.quiet))
    out = args.out if args.out is not None else Path("out") / "report" / str(comp.road.name)
    note = "" if comp.ocp.success else (f"Ipopt did not converge ({comp.ocp.status}): "
                                        "there is no optimum to compare against.")
    write_report(comp, out, plots.report_figures(comp), note=note)
    names = {key: comp.ocp.problem.get(key, {}).get("name", "?") for key in ("vehicle", "surface")}
    write_ocp_exports(out, comp.ocp, comp.road, args,
                      f"sbmp ocp.report minimum-time optimum: {comp.road.name}, {names['vehicle']} on "
                      f"{names['surface']}, {comp.ocp.last_iterate_time_s:.4f} s")
    if not comp.ocp.success:
        print(f"{PROG}: Ipopt failed: {comp.ocp.status} (report without an optimum in {out})", file=sys.stderr)
        return EXIT_SOLVER_FAILED
    ratio = comp.ratio
    planner_s = "–" if comp.planner_time_s is None else format(comp.planner_time_s, ".2f")
    ref = comp.with_refinement()
    refined_s = "" if ref is None else (f", refined {'–' if ref.planner_time_s is None else format(ref.planner_time_s, '.2f')} s"
                                        f" (ratio {'–' if ref.ratio is None else format(ref.ratio, '.4f')})")
    print(f"{PROG}: {comp.road.name}: planner {planner_s} s, optimum {comp.ocp_time_s:.4f} s, "
          f"ratio {'–' if ratio is None else format(ratio, '.4f')}{refined_s}; wrote {out}", file=sys.stderr)
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    return run_cli(PROG, _body, argv)


if __name__ == "__main__":
    sys.exit(main())
