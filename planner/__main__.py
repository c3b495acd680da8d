"""Command line of the planner: ``python -m planner <command> ...``.

Commands:
    track   load a track, print a one-line summary, write its picture.
    drive   drive a track with the receding-horizon planner; write a summary,
            the trajectory and pictures. Exit code 1 (with the status and
            why on stderr) when the car did not finish on the road. On a
            terminal a progress bar on stderr shows the metres driven of the
            lap, the planning cycle, the elapsed time and an estimate of the
            time left (:mod:`planner.progress`); ``-q``/``--quiet`` turns it
            and the lap lines off.

Adding a command: write ``_add_<name>(subparsers)`` that creates its parser
and sets ``func`` (called with the parsed arguments, returns the exit code),
and list it in :data:`COMMANDS`. Errors of kind :class:`esm.common.errors.EsmError`
become one line on stderr and exit code 2.
"""
from __future__ import annotations

import argparse
import logging
import math
import re
import sys
from pathlib import Path

from esm.common.cli import run_cli
from esm.common.errors import EsmError
from esm.common.atomic_write import write_json


def track_summary(road) -> str:
    """One line: name, length, open/closed, min radius, width range."""
    w_lo, w_hi = road.width_range_m
    width = f"{w_lo:.2f} m" if abs(w_hi - w_lo) < 0.005 else f"{w_lo:.2f}-{w_hi:.2f} m"
    radius = "inf" if math.isinf(road.min_radius_m) else f"{road.min_radius_m:.2f} m"
    return (f"{road.name}: length {road.length_m:.3f} m, {'closed' if road.closed else 'open'}, "
            f"min radius {radius}, width {width}")


def _car_and_surface(args: argparse.Namespace):
    """The vehicle and surface of ``--vehicle``/``--surface`` (validated before anything is written)."""
    from esm.params import load_surface, load_vehicle

    return load_vehicle(args.vehicle), load_surface(args.surface)


def _add_obstacles(p) -> None:
    p.add_argument("--obstacles", metavar="NAME|FILE",
                   help="obstacle file (YAML with an 'obstacles:' list; or the name of a shipped one in "
                        "tracks/obstacles/) added to the track's own obstacles")


def _add_car_and_surface(p) -> None:
    p.add_argument("--vehicle", default="reference_car", metavar="NAME|FILE",
                   help="shipped vehicle name or YAML file (default reference_car)")
    p.add_argument("--surface", default="gravel", metavar="NAME|FILE",
                   help="shipped surface name or YAML file (default gravel; also asphalt, wet_asphalt, snow, ice)")


def _run_track(args: argparse.Namespace) -> int:
    from planner.road import load_road

    road = load_road(args.track, obstacles=args.obstacles)
    vehicle, surface = _car_and_surface(args)
    out = Path(args.out) if args.out else Path("out") / f"track_{re.sub(r'[^A-Za-z0-9_.-]+', '_', road.name)}.png"
    from planner.plots_road import save_road_plot

    try:
        save_road_plot(road, out, title_suffix=f"{vehicle.name} on {surface.name}")
    except OSError as exc:
        raise EsmError(f"{out}: cannot write the picture ({exc.strerror or exc})") from None
    print(f"{track_summary(road)}; picture: {out}")
    return 0


def _add_track(subparsers) -> None:
    p = subparsers.add_parser("track", help="load a track, print a summary and draw it",
                              description="Load a track (shipped name or .yaml/.csv file), print a "
                                          "one-line summary and write a picture of it.")
    p.add_argument("--track", required=True, metavar="NAME|FILE",
                   help="shipped track name (e.g. uturn) or path to a .yaml or .csv track file")
    p.add_argument("--out", metavar="FILE.png", help="picture to write (default out/track_<name>.png)")
    _add_obstacles(p)
    _add_car_and_surface(p)
    p.set_defaults(func=_run_track)


def _run_drive(args: argparse.Namespace) -> int:

    import numpy as np

    from planner.config import load_planner_config, shipped_or_file
    from planner.drive import drive_scenario
    from planner.errors import PlannerError
    from planner.plant import load_plant
    from planner.road import load_road

    # Validate everything before any file is written.
    road = load_road(args.track, obstacles=args.obstacles)
    if args.config is not None:
        args.config = str(shipped_or_file(args.config))
    config = load_planner_config(args.config)
    vehicle, surface = _car_and_surface(args)
    plant = load_plant(args.plant).on_nominal(vehicle, surface)
    if args.laps < 1:
        raise PlannerError(f"--laps must be >= 1, got {args.laps}")
    v0 = args.v0 if args.v0 is not None else (13.0 if road.closed else 12.0)
    if not (math.isfinite(v0) and v0 > 0):
        raise PlannerError(f"--v0 must be a positive speed in m/s, got {v0}")
    out = Path(args.out) if args.out else Path("out") / "drive" / re.sub(r"[^A-Za-z0-9_.-]+", "_", road.name)
    # Lap progress on stderr; with --quiet only if -v asks for every INFO line.
    logging.getLogger("planner.drive").setLevel(logging.NOTSET if args.quiet else logging.INFO)
    s_last = road.length_m if road.closed else road.finish_s_m
    if not (math.isfinite(args.s0) and 0.0 <= args.s0 < s_last):
        raise PlannerError(f"--s0 must be an arc length on the road, in [0, {s_last:.3f}) m, got {args.s0}")
    from planner.progress import drive_progress

    with drive_progress(quiet=args.quiet, desc=road.name) as progress:
        result = drive_scenario(args.track, v0, laps=args.laps, config_path=args.config, keep_plans=True,
                                s0_m=args.s0, tree_cycles=None, vehicle=args.vehicle, surface=args.surface,
                                plant=plant, obstacles=args.obstacles, progress=progress)
    pt = result.cycle_time_ms
    summary = {
        "track": road.name, "vehicle": vehicle.name, "surface": surface.name,
        "vehicle_file": args.vehicle, "surface_file": args.surface,
        "closed": road.closed, "laps": args.laps, "v0_mps": v0,
        "status": result.status, "reason": result.reason, "completed": result.completed, "on_road": result.on_road,
        "finish_time_s": result.finish_time_s, "lap_times_s": list(result.lap_times_s),
        "max_abs_beta_rad": result.max_abs_beta_rad, "drift_time_share": result.drift_time_share,
        "plan_time_ms": {"median": float(np.median(pt)) if len(pt) else None,
                         "p95": float(np.percentile(pt, 95)) if len(pt) else None,
                         "max": float(np.max(pt)) if len(pt) else None,
                         "max_cycle_cpu": result.slowest_cycle_cpu_ms,
                         "max_cycle_search": result.slowest_cycle_search_ms},
        "first_plan_ms": result.first_plan_ms,
        "s0_m": args.s0, "replans": result.replans, "failed_plans": result.failed_plans,
        "unsafe_plans": result.unsafe_plans, "late_plans": result.late_plans,
        "extended_plans": result.extended_plans, "family_share": result.family_share,
        "refined_plans": result.refined_plans, "refine_fallbacks": result.refine_fallbacks,
        "config": config.to_dict(), "config_file": str(args.config) if args.config else "planner/configs/default.yaml",
        "plant": plant.to_dict(),
        "tracking": (result.tracking.summary() | {"unrealised_plans": result.unrealised_plans,
                                                  "reference_plans": result.reference_plans,
                                                  "alternative_plans": result.alternative_plans,
                                                  "stress_waived_plans": result.stress_waived_plans,
                                                  "prefix_plans": result.prefix_plans,
                                                  "recovered_plans": result.recovered_plans}
                     if result.tracking is not None else None),
        "obstacles_file": args.obstacles, "obstacles": len(road.obstacles), "obstacle_free": result.obstacle_free,
        "obstacle_clearance_m": result.obstacle_clearance_m if math.isfinite(result.obstacle_clearance_m) else None,
    }
    try:
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "summary.json", summary | {"kept_plans": result.kept_plans})
        result.trajectory.to_csv(out / "trajectory.csv")
        if args.export:
            from planner.export import export_formats, write_exports

            try:
                write_exports(out, result.trajectory, road, export_formats(args.export), args.tum_heading,
                              description=f"sbmp planner drive: {road.name}, {vehicle.name} on {surface.name}, "
                                          f"status {result.status}")
            except ValueError as exc:       # e.g. a drive that ended before its second sample
                logging.getLogger("planner.export").warning("--export skipped: %s", exc)
        from planner.plots import save_all

        save_all(result, road, out, car=(vehicle.length_m, vehicle.width_m))
        if result.tracking is not None:
            from planner.plots_tracking import plot_tracking

            plot_tracking(result, road, out / "tracking.png")
    except OSError as exc:
        raise EsmError(f"{out}: cannot write results ({exc.strerror or exc})") from None
    if not result.completed:
        print(f"{PROG}: {road.name} not driven to the end ({vehicle.name} on {surface.name}, v0 {v0:g} m/s): "
              f"status {result.status}: {_WHY_NOT_FINISHED.get(result.status, result.status)}", file=sys.stderr)
    t = f"{result.finish_time_s:.2f} s" if result.finish_time_s is not None else "not finished"
    tracked = ""
    if result.tracking is not None:
        tk = result.tracking
        tracked = (f", plant {plant.name}: lateral error rms {tk.lateral_error_rms_m:.3f} m, max "
                   f"{tk.lateral_error_max_m:.3f} m, beta error rms {tk.beta_error_rms_rad:.3f} rad")
        if tk.friction is not None:
            fr = tk.friction
            tracked += (f", grip estimate D x {fr['D_scale_estimate']:.3f}, planned on D x {fr['D_scale_model']:.2f} "
                        f"({len(fr['switches'])} switches)")
    med = summary["plan_time_ms"]["median"]
    timing = (f"plan time median {med:.0f} ms" if med is not None
              else f"first plan {result.first_plan_ms:.0f} ms, no replanning cycle")
    print(f"{road.name} ({vehicle.name} on {surface.name}): {result.status}, {t}, on road {result.on_road}, max |beta| "
          f"{result.max_abs_beta_rad:.2f} rad, drift share {100 * result.drift_time_share:.0f} %, "
          f"{timing}{tracked}; results in {out}")
    return 0 if result.completed else 1


#: Why a drive did not finish, by status (printed with the status on stderr).
_WHY_NOT_FINISHED = {
    "no_plan": "no plan keeps the car on the road (and clear of any obstacle) within its input bounds from there; "
               "the scenario may be infeasible on this surface (for example the car cannot brake in time for the "
               "first corner), or an obstacle blocks the road (summary.json gives the reason)",
    "off_road": "the driven car left the road",
    "collision": "the driven car touched an obstacle",
    "spin": "the true car spun (|side-slip| above 90 deg): the tracking controller lost it",
    "time_limit": "the time limit ran out before the finish",
}


def _add_drive(subparsers) -> None:
    p = subparsers.add_parser("drive", help="drive a track with the receding-horizon planner",
                              description="Drive a track (default: reference car on gravel) with the hybrid A* "
                                          "planner replanning every T_rep; write summary.json, "
                                          "trajectory.csv and pictures.")
    p.add_argument("--track", required=True, metavar="NAME|FILE",
                   help="shipped track name (e.g. uturn) or path to a .yaml or .csv track file")
    p.add_argument("--v0", type=float, metavar="MPS", help="start speed [m/s] (default 12 open, 13 closed)")
    p.add_argument("--s0", type=float, default=0.0, metavar="M",
                   help="start arc length on the centreline [m] (default 0); a closed lap ends there again")
    p.add_argument("--laps", type=int, default=1, metavar="N", help="laps of a closed track (default 1)")
    p.add_argument("--config", metavar="NAME|FILE", help="planner config YAML, or the name of a shipped one in "
                        "planner/configs (e.g. no_deadline; default planner/configs/default.yaml); a file may "
                        "start with 'base: default' and give only the keys it changes")
    p.add_argument("--out", metavar="DIR", help="output folder (default out/drive/<track>)")
    p.add_argument("--plant", default="ideal", metavar="NAME|FILE",
                   help="the true car: shipped plant name (ideal, lagged) or YAML file (default ideal: perfect "
                        "actuation); any other plant is tracked in closed loop by an LQR")
    _add_obstacles(p)
    _add_car_and_surface(p)
    from planner.export import add_export_arguments
    from planner.progress import add_quiet_argument

    add_export_arguments(p, "the driven trajectory")
    add_quiet_argument(p)
    p.set_defaults(func=_run_drive)


COMMANDS = (_add_track, _add_drive)
"""Functions adding one subcommand each to the ``python -m planner`` parser."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m planner", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress (INFO level)")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in COMMANDS:
        add(subparsers)
    return parser


PROG = "planner"


def _body(argv) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.getLogger().setLevel(logging.INFO if args.verbose else logging.WARNING)
    if getattr(args, "func", None) is None:
        parser.print_usage(sys.stderr)
        raise EsmError("give a command: track or drive")
    return int(args.func(args))


def main(argv=None) -> int:
    """Run the command line; return the exit code (0 ok, 2 user error)."""
    return run_cli(PROG, _body, argv, level=logging.WARNING)


if __name__ == "__main__":
    sys.exit(main())
