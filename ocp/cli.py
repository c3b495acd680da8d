"""The options every ``ocp`` scenario command shares. The frame (logging to
stderr, exit codes 0 done, 1 Ipopt failed, 2 user error) is
:func:`esm.common.cli.run_cli`."""
from __future__ import annotations

import argparse
from pathlib import Path

def scenario_parser(prog: str, description: str, out_default: str) -> argparse.ArgumentParser:
    """Parser with the options every scenario command shares: ``--track``,
    ``--v0``, ``--N``, ``--out``, ``--config`` (OCP settings), ``--vehicle``
    and ``--surface``."""
    ap = argparse.ArgumentParser(prog=f"python -m {prog}", description=description)
    ap.add_argument("--track", required=True, help="shipped track name or a .yaml/.csv track file")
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
    return ap


def with_car_and_surface(problem, vehicle: str, surface: str):
    """``problem`` (an :class:`ocp.problem.OcpProblem`) with the vehicle and
    surface loaded from shipped names or YAML files.

    Raises:
        esm.common.errors.ConfigError: unknown name, bad file.
    """
    import dataclasses

    from esm.params import load_surface, load_vehicle

    return dataclasses.replace(problem, vehicle=load_vehicle(vehicle), surface=load_surface(surface))
