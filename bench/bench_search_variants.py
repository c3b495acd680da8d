"""The search's effort against the laps: planner config variants on the laps
of the laps issue.

Every variant (and the default, first) drives each track once from the
reference start. The lap time and the cache misses per cycle are
deterministic; the planning time per cycle is one drive's (noisy on a shared
machine: use bench_planner.py for the medians of several drives). A batch
computation (cache miss) costs about 1 ms of wall time, so the misses of a
cycle set its planning time; the bench prints them beside the lap time, so
that a search that plans faster can be judged by what it costs on the laps.

    .venv/bin/python bench/bench_search_variants.py [--tracks T ...] [--set section.field=value[,...] ...]

Each ``--set`` is one variant (assignments joined by commas, values in YAML);
without any, the variants are a greedier heuristic weight (2 and 3) and a
narrower corner-speed envelope (0.8 and 0.6 of the usable width).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from esm.common.errors import ConfigError
from esm.manifold import load_or_build
from esm.params import load_surface, load_vehicle
from planner.config import PlannerConfig, load_planner_config
from planner.drive import drive, start_state
from planner.road import load_road
from planner.search import Planner

SHARED_TRACKS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tracks"
DEFAULT_TRACKS = ("uturn", str(SHARED_TRACKS / "sbmp_circuit.csv"), "mixed_circuit",
                  str(SHARED_TRACKS / "Oschersleben.csv"))
DEFAULT_VARIANTS = ("costs.heuristic_weight=2.0", "costs.heuristic_weight=3.0",
                    "costs.envelope_width_share=0.8", "costs.envelope_width_share=0.6")


def variant(base: PlannerConfig, spec: str) -> PlannerConfig:
    """``base`` with the assignments of ``spec`` (``section.field=value,...``,
    values in YAML), checked like a variant file
    (:meth:`planner.config.PlannerConfig.overridden`).

    Raises:
        ConfigError: a malformed assignment, an unknown section or field, or a bad value.
    """
    changes: dict[str, dict] = {}
    for item in spec.split(","):
        key, sep, raw = item.partition("=")
        section, dot, name = key.strip().partition(".")
        if not sep or not dot:
            raise ConfigError(f"--set {spec!r}: expected section.field=value, got {item!r}")
        changes.setdefault(section, {})[name] = yaml.safe_load(raw)
    return base.overridden(f"--set {spec!r}", changes)


def drive_once(manifold, road, vehicle, surface, cfg) -> dict:
    """One drive from the reference start: lap time, misses and times per cycle."""
    planner = Planner(manifold, road, vehicle, surface, cfg)
    res = drive(planner, start_state(road, 13.0 if road.closed else 12.0), keep_plans=True)
    misses = np.array([p.stats.cache_misses for p in res.plans], dtype=float)
    return {"status": res.status, "time_s": res.finish_time_s, "misses": misses, "ms": res.plan_time_ms}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracks", nargs="*", default=list(DEFAULT_TRACKS))
    ap.add_argument("--set", dest="variants", action="append", metavar="SECTION.FIELD=VALUE[,...]")
    args = ap.parse_args()
    veh, sur = load_vehicle(), load_surface()
    manifold = load_or_build(veh, sur)
    base = load_planner_config()
    specs = args.variants or list(DEFAULT_VARIANTS)
    try:
        configs = [("default", base)] + [(s, variant(base, s)) for s in specs]
    except ConfigError as exc:
        print(f"bench_search_variants: {exc}", file=sys.stderr)
        sys.exit(2)
    for track in args.tracks:
        if track.endswith(".csv") and not Path(track).is_file():
            print(f"bench_search_variants: {track} is absent; skipped", file=sys.stderr)
            continue
        road = load_road(track)
        ref = None
        for name, cfg in configs:
            t0 = time.perf_counter()
            r = drive_once(manifold, road, veh, sur, cfg)
            wall = time.perf_counter() - t0
            ref = r if ref is None else ref
            lap = f"{r['time_s']:7.2f} s" if r["time_s"] is not None else f"{r['status']:>9s}"
            delta = (f"{100.0 * (r['time_s'] / ref['time_s'] - 1.0):+5.1f} %"
                     if r["time_s"] is not None and ref["time_s"] is not None else "    -  ")
            m, t = r["misses"], r["ms"]
            print(f"{road.name:>14s} {name:>32s}: {lap} ({delta}) | misses per cycle median {np.median(m):4.0f}, "
                  f"p95 {np.percentile(m, 95):4.0f}, max {m.max():4.0f} | plan time median {np.median(t):5.0f} ms, "
                  f"p95 {np.percentile(t, 95):5.0f}, max {t.max():5.0f} | drive {wall:.1f} s", flush=True)


if __name__ == "__main__":
    main()
