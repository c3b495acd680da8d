"""``python -m ocp.sweep``: many scenarios on a Dask cluster.

    python -m ocp.sweep --tracks T1,T2 [--surfaces S1,S2] [--vehicles V1] [--configs F1,F2] [--plants P1,P2]
                        [--obstacles F1,F2|none]
                        [--starts N] [--straight-starts] [--v0 MPS] [--ocp] [--N INT] [--ocp-config YAML]
                        [--scheduler ADDRESS | --workers N] [--esm-cache DIR] [--retry-errors] [--dry-run]
                        [--trajectories none|failed|all] [-q|--quiet] --out DIR

One task per track x surface x vehicle x config x plant x obstacle file x
start point; each drives the planner once (and with ``--ocp`` the OCP from
the same start is solved, once per start and obstacle file whatever the
configs and plants).
Writes ``DIR/results.csv`` row by row (a rerun with the same ``--out`` skips
the rows already there), then ``DIR/summary.md`` and the pictures; with
``--trajectories failed`` (or ``all``) also the ``trajectory.csv`` of each
drive that did not finish (or of every drive) in ``DIR/trajectories/``,
named after the row's key (:meth:`ocp.sweep.tasks.SweepTask.trajectory_name`). Progress
goes to stderr: a line per finished task and, on a terminal, a bar of the
tasks done out of those to run with the elapsed time and an estimate of the
time left (:mod:`planner.progress`); ``-q``/``--quiet`` turns both (and the
INFO log lines) off. Exit codes: 0 done, 1 done but some task raised (its row has
status ``error``), 2 bad input (nothing run, nothing written) or a results
folder that cannot be written, 130 interrupted (Ctrl-C: ``results.csv``
holds the rows done so far; the same command again resumes).
"""
from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
from pathlib import Path
from typing import Sequence

from esm.common.cli import EXIT_OK, EXIT_SOLVER_FAILED, run_cli
from ocp.sweep.errors import SweepError
from ocp.sweep.tasks import TRAJECTORY_CHOICES
from planner.progress import TaskProgress, add_quiet_argument

PROG = "ocp.sweep"
EXIT_INTERRUPTED = 130
#: The folder under ``--out`` the trajectories go to.
TRAJECTORY_DIR = "trajectories"


def _list(text: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise argparse.ArgumentTypeError("give a comma-separated list of one or more names or files")
    return items


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=f"python -m {PROG}", description="Sweep scenarios over a Dask cluster: "
                                 "planner drives (and OCP solves) for every track, surface, vehicle, config and start.")
    ap.add_argument("--tracks", type=_list, required=True, metavar="T1,T2",
                    help="shipped track names or .yaml/.csv track files")
    ap.add_argument("--surfaces", type=_list, default=["gravel"], metavar="S1,S2",
                    help="surface names or YAML files (default gravel)")
    ap.add_argument("--vehicles", type=_list, default=["reference_car"], metavar="V1,V2",
                    help="vehicle names or YAML files (default reference_car)")
    ap.add_argument("--configs", type=_list, default=["default"], metavar="F1,F2",
                    help="planner config files or names in planner/configs (default: default)")
    ap.add_argument("--plants", type=_list, default=["ideal"], metavar="P1,P2",
                    help="the true car: plant names in planner/plants (ideal, lagged, mismatch_...) or plant "
                         "YAML files (default ideal: perfect actuation); any other plant is tracked in closed loop")
    ap.add_argument("--obstacles", type=_list, default=["none"], metavar="F1,F2",
                    help="obstacle sidecar files (or names of shipped ones in tracks/obstacles/), each added to "
                         "every track's own obstacles, or 'none' (default none: the tracks' own only)")
    ap.add_argument("--starts", type=int, default=1, metavar="N",
                    help="start points per closed lap, s0 = k L / N (default 1); an open road starts at 0 only")
    ap.add_argument("--straight-starts", action="store_true",
                    help="move each start of a closed lap forward to the first place where abs(kappa) <= 0.01 1/m "
                         "for the next 40 m (both starts are recorded)")
    ap.add_argument("--v0", type=float, default=None, metavar="MPS",
                    help="start speed, m/s (default 13 on closed tracks, 12 on open)")
    ap.add_argument("--ocp", action="store_true", help="also solve the minimum-time OCP from each start")
    ap.add_argument("--N", type=int, default=None, metavar="INT", help="OCP mesh intervals (default: chosen for accuracy, one interval per 0.25 s of the guessed lap)")
    ap.add_argument("--ocp-config", type=Path, default=None, metavar="YAML",
                    help="OCP settings file (sections weights/options/ipopt, see ocp.problem)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="address of a running Dask scheduler, e.g. tcp://127.0.0.1:8786 "
                         "(default: start a local cluster)")
    ap.add_argument("--workers", type=int, default=None, metavar="N",
                    help="worker processes of the local cluster (default one per core)")
    ap.add_argument("--esm-cache", type=Path, default=None, metavar="DIR",
                    help="ESM cache folder the workers use (default their $XDG_CACHE_HOME/sbmp/esm)")
    ap.add_argument("--retry-errors", action="store_true", help="run again the tasks whose stored row is an error")
    ap.add_argument("--dry-run", action="store_true", help="print the task list and stop (nothing is run or written)")
    ap.add_argument("--out", type=Path, required=True, metavar="DIR", help="results folder")
    ap.add_argument("--trajectories", choices=TRAJECTORY_CHOICES, default="none",
                    help="also write the trajectory.csv of these drives to DIR/trajectories/ (failed = those "
                         "that did not finish; default none), one file per row, named after its key")
    add_quiet_argument(ap)
    return ap


def _duration(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}h{s // 60 % 60:02d}m{s % 60:02d}s" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def _progress_line(p) -> str:
    r = p.row
    if r["status"] == "error":
        what = f"error: {r['error']}"
    else:
        what = r["status"] + (f" {float(r['finish_time_s']):.2f} s" if r["finish_time_s"] else "")
        if r.get("reason"):
            what += f" ({r['reason']})"
        elif r.get("end_s_m"):
            what += f" at s = {float(r['end_s_m']):.1f} m"
        if r.get("lateral_error_rms_m"):
            what += f", lateral error rms {float(r['lateral_error_rms_m']):.3f} m"
        if r.get("ocp_status"):
            what += f", OCP {float(r['ocp_time_s']):.2f} s" if r["ocp_time_s"] else f", OCP {r['ocp_status']}"
        if r["ratio"]:
            what += f", ratio {float(r['ratio']):.3f}"
        if r.get("error"):
            what += f" ({r['error']})"
    wall = f"{float(r['wall_s']):.0f} s" if r["wall_s"] else "–"
    return (f"{PROG}: [{p.done}/{p.total}] {p.task.label()}: {what} (task {wall}); "
            f"elapsed {_duration(p.elapsed_s)}, about {_duration(p.remaining_s)} left")


def _dry_run(tasks) -> None:
    print("task  track  surface  vehicle  config  s0_nominal_m  s0_m  v0_mps  ocp  plant  obstacles")
    for i, t in enumerate(tasks):
        print(f"{i:4d}  {t.track_name}  {t.surface_name}  {t.vehicle_name}  {t.config_name}  "
              f"{t.s0_nominal_m:.3f}  {t.s0_m:.3f}  {t.v0_mps:g}  {'yes' if t.ocp else 'no'}  {t.plant_name}  "
              f"{t.obstacles_name}")


def _body(argv: Sequence[str] | None) -> int:
    from ocp.sweep.runner import run_sweep
    from ocp.sweep.tasks import build_tasks

    args = parser().parse_args(argv)
    if args.quiet:
        logging.getLogger().setLevel(logging.WARNING)   # the INFO lines are progress (run_cli restores the level)
    if args.scheduler is not None and args.workers is not None:
        raise SweepError("--workers sets the size of the local cluster; with --scheduler the workers are "
                         "those started for that scheduler")
    if args.workers is not None and args.workers < 1:
        raise SweepError(f"--workers must be >= 1, got {args.workers}")
    tasks = build_tasks(args.tracks, surfaces=args.surfaces, vehicles=args.vehicles, configs=args.configs,
                        starts=args.starts, v0_mps=args.v0, straight_starts=args.straight_starts, ocp=args.ocp,
                        n_intervals=args.N, ocp_settings=args.ocp_config, cache_dir=args.esm_cache,
                        plants=args.plants, obstacles=args.obstacles)
    if args.trajectories != "none":
        folder = str((args.out / TRAJECTORY_DIR).expanduser().resolve())
        tasks = [dataclasses.replace(t, trajectories=args.trajectories, trajectory_dir=folder) for t in tasks]
    if args.dry_run:
        _dry_run(tasks)
        return EXIT_OK

    import distributed  # noqa: F401  (its import sets its loggers' levels; quieten them after it)

    logging.getLogger("distributed").setLevel(logging.WARNING)     # Dask's own INFO lines are noise here

    def figures(rows, out):
        from ocp.sweep.plots import save_figures

        return save_figures(rows, out)

    bar = TaskProgress(quiet=args.quiet, desc=PROG)
    errors = 0

    def on_progress(p) -> None:
        """A task's row is written: its line, and the bar one task on."""
        nonlocal errors
        errors += p.row["status"] == "error"
        bar.done(_progress_line(p), errors=errors)

    try:
        with bar:
            outcome = run_sweep(tasks, args.out, scheduler=args.scheduler, n_workers=args.workers,
                                retry_errors=args.retry_errors, figures=figures,
                                on_start=lambda n_run, n_skipped: bar.start(n_run), on_progress=on_progress)
    except KeyboardInterrupt:
        from ocp.sweep.results import RESULTS_NAME, read_results

        done = len(read_results(args.out / RESULTS_NAME))
        print(f"{PROG}: interrupted; {args.out / RESULTS_NAME} holds {done} rows; run the same command again "
              "to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    speed = (f" (the tasks' own times add up to {_duration(outcome.task_wall_s)}, "
             f"{outcome.task_wall_s / outcome.wall_s:.2f} x that)" if outcome.ran and outcome.wall_s > 0 else "")
    print(f"{PROG}: {outcome.ran} tasks run ({outcome.skipped} already in {outcome.results_path}, "
          f"{outcome.errors} errors) in {_duration(outcome.wall_s)} on {outcome.workers or 0} workers{speed}; "
          f"wrote {outcome.results_path} and {outcome.summary_path}", file=sys.stderr)
    return EXIT_SOLVER_FAILED if outcome.errors else EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    return run_cli(PROG, _body, argv)


if __name__ == "__main__":
    sys.exit(main())
