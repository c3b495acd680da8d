"""The options every ``ocp`` scenario command shares. The frame (logging to
stderr, exit codes 0 done, 1 Ipopt failed, 2 user error) is
:func:`esm.common.cli.run_cli`."""
from __future__ import annotations

import argparse
from pathlib import Path

def scenario_parser(prog: str, description: str, out_default: str) -> argparse.ArgumentParser:
    """Parser with the options every scenario command shares: ``--track``,
    ``--obstacles``, ``--v0``, ``--N``, ``--out``, ``--config`` (OCP
    settings), ``--vehicle``, ``--surface``, ``--guess``,
    ``--max-wall-time``, and ``--export`` / ``--tum-heading``
    (:func:`write_ocp_exports`)."""
    ap = argparse.ArgumentParser(prog=f"python -m {prog}", description=description)
    ap.add_argument("--track", required=True, help="shipped track name or a .yaml/.csv track file")
    ap.add_argument("--obstacles", default=None, metavar="NAME|FILE",
                    help="obstacle file (YAML with an 'obstacles:' list; or the name of a shipped one in "
                         "tracks/obstacles/) added to the track's own obstacles (planner.road.load_road)")
    ap.add_argument("--v0", type=float, default=None, metavar="MPS",
                    help="start speed, m/s (default 12 on open tracks, 13 on closed)")
    ap.add_argument("--N", type=int, default=None, metavar="INT", help="OCP mesh intervals (default: chosen for accuracy, one interval per 0.25 s of the guessed lap)")
    ap.add_argument("--out", type=Path, default=None, metavar="DIR", help=f"output folder (default {out_default})")
    ap.add_argument("--config", type=Path, default=None, metavar="YAML",
                    help="OCP settings file with sections weights/options/ipopt (see ocp.problem)")
    ap.add_argument("--vehicle", default="reference_car", metavar="NAME|FILE",
                    help="shipped vehicle name or YAML file (default reference_car)")
    ap.add_argument("--surface", default="gravel", metavar="NAME|FILE",
                    help="shipped surface name or YAML file (default gravel; also asphalt, wet_asphalt, snow, ice)")
    ap.add_argument("--guess", choices=GUESS_CHOICES, default=None,
                    help="first guess of the OCP: 'profile' (a smooth racing line, the ESM's speeds and "
                         "side-slips), 'centreline' (curvature-limited speed on the centreline) or 'planner' "
                         "(the planner's own lap from the same start; falls back to the settings' guess if it "
                         "does not finish); default: the settings' options.guess (profile)")
    ap.add_argument("--max-wall-time", type=_positive_seconds, default=DEFAULT_MAX_WALL_TIME_S, metavar="S",
                    help=f"wall-clock limit of each Ipopt run, s (default {DEFAULT_MAX_WALL_TIME_S:g}); a solve "
                         "that reaches it ends with Maximum_WallTime_Exceeded and advice")
    from planner.export import add_export_arguments

    add_export_arguments(ap, "the OCP's optimal trajectory (only when Ipopt solved it)")
    return ap


#: Values of ``--guess``: the kinds of :mod:`ocp.guess` and the planner's lap.
GUESS_CHOICES = ("centreline", "profile", "planner")
#: Default of ``--max-wall-time``, s: about 4 x the slowest converged solve of the
#: README's TUM table (Spa from the profile guess, 830 s on a loaded 2-core machine).
DEFAULT_MAX_WALL_TIME_S = 3600.0


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, a positive number; got {text!r}") from None
    if not (value > 0.0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"expected seconds, a positive finite number; got {text!r}")
    return value


def with_solve_flags(problem, guess: str | None, max_wall_time_s: float | None):
    """``problem`` with a first guess (``--guess``; ``None`` or 'planner',
    which the command handles, keep the settings' guess) and a wall-clock
    limit per Ipopt run (``--max-wall-time``, s; ``None`` keeps the settings')."""
    import dataclasses

    if guess not in (None, "planner"):
        problem = dataclasses.replace(problem, options=dataclasses.replace(problem.options, guess=guess))
    if max_wall_time_s is not None:
        problem = dataclasses.replace(problem, ipopt=dataclasses.replace(problem.ipopt,
                                                                         max_wall_time=float(max_wall_time_s)))
    return problem


def planner_warm_start(problem, track: str, vehicle: str, surface: str, obstacles: str | None = None):
    """The planner's lap from the problem's start as a warm start
    (``--guess planner``), or ``None`` (with a warning) if it does not finish.
    ``obstacles``: the obstacle file of ``--obstacles`` (the drive sees the same road)."""
    import logging

    from planner.drive import drive_scenario

    log = logging.getLogger(__name__)
    log.info("--guess planner: driving the planner from s0 = %.1f m for the OCP's first guess",
             problem.start.s_m)
    drive = drive_scenario(track, problem.start.v_mps, laps=1, s0_m=problem.start.s_m, vehicle=vehicle,
                           surface=surface, obstacles=obstacles)
    if drive.status != "finished":
        log.warning("--guess planner: the planner ended '%s'; starting from the %s guess instead",
                    drive.status, problem.options.guess)
        return None
    return drive.trajectory


def with_car_and_surface(problem, vehicle: str, surface: str):
    """``problem`` (an :class:`ocp.problem.OcpProblem`) with the vehicle and
    surface loaded from shipped names or YAML files.

    Raises:
        esm.common.errors.ConfigError: unknown name, bad file.
    """
    import dataclasses

    from esm.params import load_surface, load_vehicle

    return dataclasses.replace(problem, vehicle=load_vehicle(vehicle), surface=load_surface(surface))


def write_ocp_exports(out_dir: Path, result, road, args: argparse.Namespace, description: str) -> list[Path]:
    """Write the exports of ``--export`` (:func:`planner.export.write_exports`)
    of an OCP result's optimal trajectory into ``out_dir``; a failed solve
    has no optimum, so it writes nothing and removes the export files an
    earlier run left there. Returns the paths written.

    Raises:
        esm.common.errors.EsmError: the trajectory cannot be exported.
    """
    from esm.common.errors import EsmError
    from planner.export import export_formats, export_paths, write_exports

    formats = export_formats(args.export)
    if not formats:
        return []
    if not result.success:
        for path in export_paths(out_dir, formats):
            path.unlink(missing_ok=True)
        return []
    try:
        return write_exports(out_dir, result.trajectory, road, formats, args.tum_heading, description=description)
    except ValueError as exc:
        raise EsmError(f"--export: cannot export the optimal trajectory: {exc}") from None
