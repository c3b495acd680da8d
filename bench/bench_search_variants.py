"""The search's effort against the laps: planner config variants on the laps
of the laps issue.

Every variant (and the default, first) drives each track once from the
reference start (s0 = 0, v0 = 13 m/s on a closed road, 12 m/s on an open
one). The lap time and the cache misses per cycle are deterministic; the
planning time per cycle is one drive's (noisy on a shared machine: use
bench_planner.py for the medians of several drives). A batch computation
(cache miss) costs about 1 ms of wall time, so the misses of a cycle set its
planning time; the bench prints them beside the lap time, so that a search
that plans faster can be judged by what it costs on the laps.

    .venv/bin/python bench/bench_search_variants.py [--tracks T ...] [--set section.field=value[,...] ...]
                                                    [--study levers] [--ocp]

Each ``--set`` is one variant (assignments joined by commas, values in YAML,
checked by :meth:`planner.config.PlannerConfig.overridden`); without any, the
variants are a greedier heuristic weight (2 and 3) and a narrower
corner-speed envelope (0.8 and 0.6 of the usable width).

``--study levers`` replaces that default list by the lever study
(:data:`STUDIES`): one setting of the search changed at a time, to see what
each costs or buys on the laps. Primitive length (0.4 and 1.6 s, the horizon
kept at 6.4 s; the replanning period and planning-time offset stay 0.8 s,
which the timing rules allow), the transients' input ramp (0.12 and 0.4 s,
so a longer and a shorter hold), a denser transient input grid (17 steering
or 9 slip targets, each a superset of the default 9 x 5), each of the s, v and
d cells halved, heuristic weights 1.0 and 1.2, node budgets of 2000 and 4000,
horizons of 6 and 10 primitives, and the fail-safe tail off. ``--set``
variants given as well run after the study's.

``--ocp`` also solves the minimum-time OCP once per track, from the same
start, through the library behind ``python -m ocp.report``
(:func:`ocp.compare.run_comparison`, which drives the default config; its
mesh study is skipped, so the OCP is solved once on the default mesh rule's
N), and reuses it for every variant. Each variant's line is then followed by
its lap / OCP ratio, the failed and unsafe cycles, the share of cycles whose
search spent its node budget, and the time lost against the optimum in the
corners and elsewhere (:func:`ocp.corners.time_lost_split` of
:meth:`ocp.compare.Comparison.corner_rows`), with the three corners that
lose most (s-range and seconds). The default's full per-corner list is
printed once per track.

Exit code 2, with one line on stderr, for a bad ``--set`` or ``--study``.
"""
from __future__ import annotations

import argparse
import dataclasses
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

PROG = "bench_search_variants"
SHARED_TRACKS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tracks"
DEFAULT_TRACKS = ("uturn", str(SHARED_TRACKS / "sbmp_circuit.csv"), "mixed_circuit",
                  str(SHARED_TRACKS / "Oschersleben.csv"))
DEFAULT_VARIANTS = ("costs.heuristic_weight=2.0", "costs.heuristic_weight=3.0",
                    "costs.envelope_width_share=0.8", "costs.envelope_width_share=0.6")
#: Named variant lists for ``--study`` (one ``--set`` string each).
STUDIES: dict[str, tuple[str, ...]] = {
    "levers": (
        # primitive length, horizon kept at 6.4 s (T_rep = T_plan = 0.8 s stay: the rules allow it)
        "timing.primitive_duration_s=0.4,timing.horizon_primitives=16",
        "timing.primitive_duration_s=1.6,timing.horizon_primitives=4",
        # the transients' ramp to their target inputs (the rest of the primitive holds them)
        "primitives.transient_ramp_s=0.12",
        "primitives.transient_ramp_s=0.4",
        # denser transient input grids (supersets of the default 9 x 5)
        "primitives.transient_n_delta=17",
        "primitives.transient_n_lam=9",
        # grid cells halved, one at a time
        "grid.cell_s_m=1.5",
        "grid.cell_v_mps=0.75",
        "grid.cell_d_m=0.75",
        # heuristic weight (default 1.5)
        "costs.heuristic_weight=1.0",
        "costs.heuristic_weight=1.2",
        # node budget (default 1000)
        "timing.max_expansions=2000",
        "timing.max_expansions=4000",
        # horizon length (default 8 primitives, 6.4 s)
        "timing.horizon_primitives=6",
        "timing.horizon_primitives=10",
        # no fail-safe tail
        "terminal.failsafe_enabled=false",
    ),
}
TOP_CORNERS = 3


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


def variant_specs(study: str | None, sets: list[str] | None) -> list[str]:
    """The variants to drive after the default: the study's (if any) and then
    the ``--set`` ones; with neither, :data:`DEFAULT_VARIANTS`.

    Raises:
        ConfigError: an unknown study name.
    """
    if study is not None and study not in STUDIES:
        raise ConfigError(f"unknown --study {study!r}; known: {', '.join(STUDIES)}")
    specs = list(STUDIES[study]) if study is not None else []
    specs += list(sets or [])
    return specs or list(DEFAULT_VARIANTS)


def start_speed(road) -> float:
    """The reference start speed: 13 m/s on a closed road, 12 m/s on an open one."""
    return 13.0 if road.closed else 12.0


def drive_once(manifold, road, vehicle, surface, cfg) -> dict:
    """One drive from the reference start: lap time, misses and times per
    cycle, and the drive itself (``result``)."""
    planner = Planner(manifold, road, vehicle, surface, cfg)
    res = drive(planner, start_state(road, start_speed(road)), keep_plans=True)
    misses = np.array([p.stats.cache_misses for p in res.plans], dtype=float)
    budget = float(np.mean([p.stats.stop_reason == "budget" for p in res.plans])) if res.plans else 0.0
    return {"status": res.status, "time_s": res.finish_time_s, "misses": misses, "ms": res.plan_time_ms,
            "budget_share": budget, "result": res}


def line(road_name: str, name: str, r: dict, ref: dict, wall: float) -> str:
    """The bench's line of one drive (lap, change against the default,
    misses and planning time per cycle, wall time of the drive)."""
    lap = f"{r['time_s']:7.2f} s" if r["time_s"] is not None else f"{r['status']:>9s}"
    delta = (f"{100.0 * (r['time_s'] / ref['time_s'] - 1.0):+5.1f} %"
             if r["time_s"] is not None and ref["time_s"] is not None else "    -  ")
    m, t = r["misses"], r["ms"]
    return (f"{road_name:>14s} {name:>32s}: {lap} ({delta}) | misses per cycle median {np.median(m):4.0f}, "
            f"p95 {np.percentile(m, 95):4.0f}, max {m.max():4.0f} | plan time median {np.median(t):5.0f} ms, "
            f"p95 {np.percentile(t, 95):5.0f}, max {t.max():5.0f} | drive {wall:.1f} s")


def solve_ocp(track: str, road, manifold, vehicle, surface, cfg):
    """The OCP from the reference start and the default drive, through
    :func:`ocp.compare.run_comparison` (no mesh study: one solve). Returns
    the :class:`ocp.compare.Comparison`, the default's bench figures and the
    drive's wall time."""
    from ocp.compare import run_comparison

    got: dict = {}

    def drive_fn(track_, v0_mps, laps=1, config_path=None, s0_m=0.0, **_):
        assert laps == 1 and config_path is None and s0_m == 0.0 and v0_mps == start_speed(road)
        t0 = time.perf_counter()
        got["r"] = drive_once(manifold, road, vehicle, surface, cfg)
        got["wall"] = time.perf_counter() - t0
        return got["r"]["result"]

    comp = run_comparison(track, start_speed(road), drive_fn=drive_fn, study_factors=(1,), s0_m=0.0)
    return comp, got["r"], got["wall"]


def _s(x, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def ocp_line(comp, r: dict) -> str:
    """Against the optimum: ratio, failed and unsafe cycles, budget-limited
    cycles, time lost in the corners and elsewhere, the worst corners."""
    from ocp.corners import time_lost_split

    c = dataclasses.replace(comp, drive=r["result"])
    rows = c.corner_rows()
    split = time_lost_split(rows, c.planner_time_s, c.ocp_time_s)
    worst = sorted((row for row in rows if row["time_lost_s"] is not None), key=lambda row: -row["time_lost_s"])
    top = ", ".join(f"#{row['corner']} {row['s_start_m']:.0f}-{row['s_end_m']:.0f} m {row['time_lost_s']:+.2f} s"
                    for row in worst[:TOP_CORNERS])
    d = r["result"]
    return (f"{'':>14s} {'':>32s}  ratio {_s(c.ratio, '.4f')} | failed {d.failed_plans}, unsafe {d.unsafe_plans}, "
            f"budget-limited {100.0 * r['budget_share']:.0f} % of {d.replans} cycles | lost "
            f"{_s(split['time_lost_total_s'], '.2f')} s: corners {_s(split['time_lost_corners_s'], '.2f')} s, "
            f"elsewhere {_s(split['time_lost_elsewhere_s'], '.2f')} s | worst: {top or '-'}")


def corner_lines(comp) -> list[str]:
    """The default's per-corner table, one line per corner."""
    out = []
    for row in comp.corner_rows():
        out.append(f"{'':>14s}   corner {row['corner']:2d} {row['direction']:>5s} "
                   f"s {row['s_start_m']:7.1f}-{row['s_end_m']:7.1f} m, min R {row['min_radius_m']:5.1f} m: "
                   f"apex v {_s(row['planner_apex_v_mps'], '.1f')} / {_s(row['ocp_apex_v_mps'], '.1f')} m/s, "
                   f"time {_s(row['planner_time_s'], '.2f')} / {_s(row['ocp_time_s'], '.2f')} s, "
                   f"lost {_s(row['time_lost_s'], '+.2f')} s, gap at exit {_s(row['gap_at_exit_s'], '+.2f')} s")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracks", nargs="*", default=list(DEFAULT_TRACKS))
    ap.add_argument("--set", dest="variants", action="append", metavar="SECTION.FIELD=VALUE[,...]")
    ap.add_argument("--study", default=None, metavar="NAME",
                    help=f"a named variant list instead of the default one ({', '.join(STUDIES)})")
    ap.add_argument("--ocp", action="store_true",
                    help="also solve the minimum-time OCP per track: ratio and time lost per corner")
    args = ap.parse_args()
    try:
        specs = variant_specs(args.study, args.variants)
        base = load_planner_config()
        configs = [("default", base)] + [(s, variant(base, s)) for s in specs]
    except ConfigError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        sys.exit(2)
    veh, sur = load_vehicle(), load_surface()
    manifold = load_or_build(veh, sur)
    for track in args.tracks:
        if track.endswith(".csv") and not Path(track).is_file():
            print(f"{PROG}: {track} is absent; skipped", file=sys.stderr)
            continue
        road = load_road(track)
        ref = comp = None
        if args.ocp:
            t0 = time.perf_counter()
            comp, ref, wall_ref = solve_ocp(track, road, manifold, veh, sur, base)
            o = comp.ocp
            print(f"{road.name:>14s} {'OCP':>32s}: {_s(comp.ocp_time_s, '7.3f')} s ({o.status}, "
                  f"{o.iterations} iterations, N = {len(o.mesh.s_m) - 1}, solve {o.solve_time_s:.1f} s; "
                  f"with the default drive {time.perf_counter() - t0:.1f} s); "
                  f"start s0 = {comp.s0_m:g} m, v0 = {comp.v0_mps:g} m/s", flush=True)
        for name, cfg in configs:
            if ref is not None and name == "default":
                r, wall = ref, wall_ref
            else:
                t0 = time.perf_counter()
                r = drive_once(manifold, road, veh, sur, cfg)
                wall = time.perf_counter() - t0
            ref = r if ref is None else ref
            print(line(road.name, name, r, ref, wall), flush=True)
            if comp is not None:
                print(ocp_line(comp, r), flush=True)
                if name == "default":
                    print("\n".join(corner_lines(comp)), flush=True)


if __name__ == "__main__":
    main()
