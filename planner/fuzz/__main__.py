"""``python -m planner.fuzz``: drive the planner on many random tracks.

    python -m planner.fuzz [--closed N] [--open N] [--csv N] [--seed S] [--small] [--workers N] [--out DIR]

Draws ``--closed`` closed segment tracks, ``--open`` open roads and
``--csv`` TUM-style CSV laps (planner.road.random_tracks; case k of a kind
comes from seed ``S + k``, so a case is reproduced by its seed; ``--small``:
the shorter tracks of the test suite), drives each
once and judges it (planner.fuzz.checks). Prints a line per case and a
summary of what held; writes ``DIR/record.json`` (counts, and every case
that failed a property) and the failing cases' track files into
``DIR/failures/``. ``--workers N`` (N > 1) runs the cases on a local Dask
cluster of N single-threaded processes. Exit code 0 if every property held,
1 if one failed, 2 for bad arguments.
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path
from typing import Sequence

from esm.common.atomic_write import write_json, write_text
from esm.common.cli import EXIT_OK, EXIT_SOLVER_FAILED, run_cli
from esm.common.errors import EsmError
from planner.fuzz.checks import ROUND_TRIP_TOL_M, run_one

PROG = "planner.fuzz"
KINDS = ("closed", "open", "csv")


def _cases(counts: dict[str, int], seed: int, small: bool = False):
    """(kind, seed, case) of every case, in order."""
    from planner.road import random_tracks as rt

    for kind in KINDS:
        for k in range(counts[kind]):
            s = seed + k
            yield kind, s, rt.sample(kind, rt.NumpyDraw(s), name=f"fuzz_{kind}_{s}", small=small)


def _failed(outcome) -> list[str]:
    """The properties a case broke."""
    bad = []
    if outcome.status == "exception":
        bad.append("exception")
    if outcome.status not in ("finished", "no_plan", "exception"):
        bad.append(f"status {outcome.status}")
    if outcome.status == "no_plan" and not outcome.reason:
        bad.append("no_plan without reason")
    if outcome.unnoticed_off_road:
        bad.append("unnoticed off_road")
    if outcome.false_off_road:
        bad.append("false off_road")
    if outcome.round_trip_error_m > ROUND_TRIP_TOL_M:              # (nan: the road did not load)
        bad.append(f"round trip {outcome.round_trip_error_m:.2e} m")
    if outcome.closed and outcome.status == "finished" and not outcome.lap_end_error_m < 1.0:
        bad.append(f"lap ends {outcome.lap_end_error_m:.2f} m from s0")
    return bad


def _line(i: int, n: int, kind: str, seed: int, o, bad: list[str]) -> str:
    what = o.status + (f" {o.finish_time_s:.2f} s" if o.finish_time_s is not None else "")
    if o.reason:
        what += f" ({o.reason})"
    if o.exception:
        what += f" ({o.exception})"
    length = f"{o.length_m:.0f} m" if o.length_m == o.length_m else "?"
    held = "FAILED " + ", ".join(bad) if bad else "ok"
    return f"{PROG}: [{i}/{n}] {kind} seed {seed}, {length}, s0 {o.s0_m:.1f} m: {what}; {held} ({o.wall_s:.0f} s)"


def _body(argv: Sequence[str] | None) -> int:
    ap = argparse.ArgumentParser(prog=f"python -m {PROG}", description=__doc__.splitlines()[0])
    ap.add_argument("--closed", type=int, default=100, metavar="N", help="closed segment tracks (default 100)")
    ap.add_argument("--open", type=int, default=None, metavar="N", help="open roads (default 30 %% of --closed)")
    ap.add_argument("--csv", type=int, default=None, metavar="N", help="CSV laps (default 30 %% of --closed)")
    ap.add_argument("--seed", type=int, default=0, help="first seed of each kind (default 0)")
    ap.add_argument("--small", action="store_true", help="shorter tracks (those of the test suite's drives)")
    ap.add_argument("--workers", type=int, default=1, metavar="N",
                    help="processes (default 1: in this process; more: a local Dask cluster)")
    ap.add_argument("--out", type=Path, default=Path("out") / "fuzz", metavar="DIR",
                    help="folder of record.json and failures/ (default out/fuzz)")
    args = ap.parse_args(argv)
    counts = {"closed": args.closed,
              "open": args.open if args.open is not None else max(1, (3 * args.closed) // 10),
              "csv": args.csv if args.csv is not None else max(1, (3 * args.closed) // 10)}
    for kind, n in counts.items():
        if n < 0:
            raise EsmError(f"--{kind} must be >= 0, got {n}")
    if args.workers < 1:
        raise EsmError(f"--workers must be >= 1, got {args.workers}")
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise EsmError(f"{args.out}: cannot create the folder ({exc.strerror or exc})") from None
    cases = list(_cases(counts, args.seed, args.small))
    n = len(cases)
    print(f"{PROG}: {counts['closed']} closed tracks, {counts['open']} open roads, {counts['csv']} CSV laps "
          f"(seeds from {args.seed}) on {args.workers} worker(s)", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    results = []
    for i, (kind, seed, case, outcome) in enumerate(_run(cases, args.workers), start=1):
        bad = _failed(outcome)
        results.append((kind, seed, case, outcome, bad))
        print(_line(i, n, kind, seed, outcome, bad), file=sys.stderr, flush=True)
    record = _record(counts, results, args.out, time.perf_counter() - t0)
    write_json(args.out / "record.json", record)
    print(_summary(record), file=sys.stderr)
    print(json.dumps({k: record[k] for k in RECORD_KEYS}))
    return EXIT_SOLVER_FAILED if record["failures"] else EXIT_OK


def _run(cases, workers: int):
    """(kind, seed, case, outcome) as the cases finish."""
    if workers == 1:
        for kind, seed, case in cases:
            yield kind, seed, case, run_one(case)
        return
    from distributed import Client, LocalCluster, as_completed

    logging.getLogger("distributed").setLevel(logging.WARNING)
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0") as cl, \
            Client(cl) as client:
        futures = {client.submit(run_one, case, pure=False): (kind, seed, case) for kind, seed, case in cases}
        for fut in as_completed(list(futures)):
            kind, seed, case = futures.pop(fut)
            yield kind, seed, case, fut.result()


RECORD_KEYS = ("closed_tracks", "open_roads", "csv_tracks", "completed", "no_plan", "no_plan_without_reason",
               "exceptions", "unnoticed_off_road", "false_off_road")


def _record(counts, results, out: Path, wall_s: float) -> dict:
    """The record: the counts of :data:`RECORD_KEYS`, the other statuses, and
    every failing case (its file written to ``out/failures``)."""
    outcomes = [r[3] for r in results]
    failures = []
    for kind, seed, case, o, bad in results:
        if bad:
            path = out / "failures" / f"{case.name}{case.suffix}"
            write_text(path, case.text)
            failures.append({"kind": kind, "seed": seed, "file": str(path), "broke": bad} | o.to_dict())
    finished = [o for o in outcomes if o.status == "finished"]
    return {
        "closed_tracks": counts["closed"], "open_roads": counts["open"], "csv_tracks": counts["csv"],
        "completed": len(finished),
        "no_plan": sum(o.status == "no_plan" for o in outcomes),
        "no_plan_without_reason": sum(o.status == "no_plan" and not o.reason for o in outcomes),
        "exceptions": sum(o.status == "exception" for o in outcomes),
        "unnoticed_off_road": sum(o.unnoticed_off_road for o in outcomes),
        "false_off_road": sum(o.false_off_road for o in outcomes),
        "off_road": sum(o.status == "off_road" for o in outcomes),
        "time_limit": sum(o.status == "time_limit" for o in outcomes),
        "max_round_trip_error_m": max((o.round_trip_error_m for o in outcomes
                                       if o.round_trip_error_m == o.round_trip_error_m), default=None),
        "max_lap_end_error_m": max((o.lap_end_error_m for o in finished if o.closed), default=None),
        "wall_s": wall_s,
        "failures": failures,
    }


def _summary(rec: dict) -> str:
    tried = rec["closed_tracks"] + rec["open_roads"] + rec["csv_tracks"]
    lines = [f"{PROG}: tried {tried} tracks ({rec['closed_tracks']} closed, {rec['open_roads']} open, "
             f"{rec['csv_tracks']} CSV) in {rec['wall_s']:.0f} s",
             f"{PROG}: {rec['completed']} finished, {rec['no_plan']} no_plan "
             f"({rec['no_plan_without_reason']} without a reason), {rec['off_road']} off_road, "
             f"{rec['time_limit']} time_limit, {rec['exceptions']} exceptions",
             f"{PROG}: footprint: {rec['unnoticed_off_road']} unnoticed off-road, {rec['false_off_road']} false off-road;"
             f" largest round-trip error {rec['max_round_trip_error_m']:.1e} m" if rec["max_round_trip_error_m"]
             is not None else f"{PROG}: footprint: {rec['unnoticed_off_road']} unnoticed, {rec['false_off_road']} false",
             f"{PROG}: " + (f"{len(rec['failures'])} cases broke a property (files in failures/)" if rec["failures"]
                            else "every property held")]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    return run_cli(PROG, _body, argv, level=logging.WARNING)


if __name__ == "__main__":
    sys.exit(main())
