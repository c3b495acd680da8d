"""Command line: ``python -m esm.build [--vehicle NAME|FILE] [--surface NAME|FILE] [--out FILE]``.

Solves the steady-state equilibria, writes the ESM ``.npz`` (atomically), a
JSON summary beside it, and the two ESM pictures. Errors in the input give a
one-line message and exit code 2; nothing is written then.
"""
from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

from esm.common.cli import EXIT_OK, run_cli
from esm.common.strict_yaml import load_dataclass
from esm.equilibria import BuildSettings
from esm.common.errors import EsmError
from esm.common.atomic_write import write_json
from esm.manifold import build
from esm.params import load_surface, load_vehicle

DEFAULT_OUT = "out/esm/esm_{vehicle}_{surface}.npz"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m esm.build", description=__doc__.split("\n\n")[0])
    p.add_argument("--vehicle", default="reference_car", help="shipped vehicle name or YAML path (default: reference_car)")
    p.add_argument("--surface", default="gravel", help="shipped surface name or YAML path (default: gravel)")
    p.add_argument("--settings", default=None, help="YAML file of build settings (keys of esm.equilibria.BuildSettings)")
    p.add_argument("--out", default=None, help=f"output .npz (default: {DEFAULT_OUT})")
    p.add_argument("--no-plots", action="store_true", help="skip the pictures")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    return p.parse_args(argv)


PROG = "esm.build"


def _body(argv: list[str] | None) -> int:
    args = parse_args(argv)
    logging.getLogger().setLevel(logging.WARNING if args.quiet else logging.INFO)
    log = logging.getLogger(PROG)
    vehicle = load_vehicle(args.vehicle)
    surface = load_surface(args.surface)
    settings = load_dataclass(BuildSettings, args.settings) if args.settings else BuildSettings()
    out = Path(args.out or DEFAULT_OUT.format(vehicle=vehicle.name, surface=surface.name))
    if out.suffix != ".npz":
        raise EsmError(f"--out {out}: the ESM file must end in .npz")
    log.info("ESM: %s on %s, |R| %.0f..%.0f m, %d radii per direction",
             vehicle.name, surface.name, settings.radius_min_m, settings.radius_max_m, settings.n_radii)
    t0 = time.perf_counter()

    def progress(done: int, total: int) -> None:
        if done % max(1, total // 8) == 0 or done == total:
            log.info("  radii solved: %d/%d", done, total)

    m = build(vehicle, surface, settings, progress)
    elapsed = time.perf_counter() - t0
    m.save(out)
    summary = m.metadata() | {"build_time_s": elapsed, "file": str(out)}
    write_json(out.with_suffix(".json"), summary)
    log.info("%d equilibria in %.2f s -> %s", len(m), elapsed, out)
    if m.folds:
        log.info("%d folds (beta turns back; listed in %s); %d equilibria off the primary sheet",
                 len(m.folds), out.with_suffix(".json"), int((~m.primary).sum()))
    if m.failures:
        log.warning("%d points failed to converge:", len(m.failures))
        for R, b in m.failures:
            log.warning("  R = %.2f m, beta = %.3f rad", R, b)
    else:
        log.info("no failed points")
    if not args.no_plots:
        from esm.plots import write_pictures
        for p in write_pictures(m, out.parent, out.stem):
            log.info("picture -> %s", p)
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code (0 done, 2 bad input)."""
    return run_cli(PROG, _body, argv)


if __name__ == "__main__":
    sys.exit(main())
