"""Benchmark of the minimum-time OCP (issue 11 acceptance).

* ``uturn`` (v0 12 m/s): build + Ipopt aim 0.6 s; minimum time within 1 % of
  the independent 9.74 s (MODEL.md section 4).
* ``sbmp_circuit.csv`` lap (v0 13 m/s): build + Ipopt aim 8 s; lap time
  within 0.05 % of the 1 m reference 73.8200 s (N = 1110, uniform mesh).
* ``--tum``: one solve of each TUM circuit (Norisring, BrandsHatch,
  Oschersleben, Spa; reference car, gravel, v0 13 m/s) per first guess of
  ``--guess`` (default: the settings' default), printed as the README's
  table (length, guess and its own lap time, lap time, Ipopt status,
  iterations, build and solve time, max abs(beta), drift share).
  ``--circuits`` picks some of them.

Default mesh and settings of :func:`ocp.optimize.scenario` (with
``--guess``, ``--blas-threads``, ``--continuation`` and ``--vm`` applied); median of
``--runs`` runs, with the ratio to the aim (below 1 meets it).

    .venv/bin/python bench/bench_ocp.py [--runs 3] [--only uturn|sbmp_circuit] [--tum] [--N INT]
        [--guess centreline,profile] [--circuits Norisring,Spa] [--blas-threads 1]
        [--continuation 2 [--duals]] [--vm]
"""
from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import dataclasses

from ocp.optimize import scenario, solve

TRACKS = Path(__file__).resolve().parents[2] / "shared" / "data" / "tracks"
#: name -> (track, aim on build + solve in s, reference time in s, tolerance on it)
CASES = {"uturn": ("uturn", 0.6, 9.74, 0.01),
         "sbmp_circuit": (str(TRACKS / "sbmp_circuit.csv"), 8.0, 73.8200, 0.0005)}
TUM = ("Norisring", "BrandsHatch", "Oschersleben", "Spa")


def _with(problem, **options):
    return dataclasses.replace(problem, options=dataclasses.replace(problem.options, **options))


def _bench_case(name: str, runs: int, n_intervals: int | None, options: dict) -> bool:
    track, aim_s, ref_s, tol = CASES[name]
    problem = _with(scenario(track, n_intervals=n_intervals), **options)
    results = [solve(problem) for _ in range(runs)]
    total = [r.build_time_s + r.solve_time_s for r in results]
    med = statistics.median(total)
    last = results[-1]
    ok = last.success
    if ok:
        err = last.min_time_s / ref_s - 1.0
        ok = abs(err) <= tol
        t_txt = f"min time {last.min_time_s:.4f} s ({100 * err:+.3f} % of {ref_s} s, limit {100 * tol:g} %)"
    else:
        t_txt = f"no optimum ({last.status}: {last.advice})"
    coarse = f" (+{last.coarse_iterations} on N={last.coarse_intervals})" if last.coarse_intervals else ""
    print(f"{name:13s} guess={problem.options.guess:10s} N={problem.n_intervals:5d}  build+solve median {med:6.2f} s (aim {aim_s:4.1f} s, "
          f"ratio {med / aim_s:5.2f}; build {statistics.median(r.build_time_s for r in results):.2f} s, "
          f"solve {statistics.median(r.solve_time_s for r in results):.2f} s)  "
          f"iterations {last.iterations}{coarse}  {last.status}  {t_txt}  "
          f"runs: {', '.join(f'{t:.2f}' for t in total)}", flush=True)
    return ok and med <= aim_s


def _tum_table(circuits: list[str], guesses: list[str], options: dict) -> bool:
    print("| circuit | length | N | guess (its lap) | lap time | Ipopt | iterations | build | solve | "
          "max abs(beta) | drift share |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    ok = True
    for name in circuits:
        for guess in guesses:
            problem = _with(scenario(str(TRACKS / f"{name}.csv"), v0_mps=13.0), guess=guess, **options)
            res = solve(problem)
            s = res.summary()
            ok &= res.success
            lap = f"{res.min_time_s:.3f} s" if res.success else f"no optimum ({res.advice})"
            coarse = f" (+{res.coarse_iterations} coarse)" if res.coarse_intervals else ""
            print(f"| {name} | {problem.length_m:.0f} m | {problem.n_intervals} | {res.guess} "
                  f"({res.guess_time_s:.2f} s) | {lap} | {res.status} | "
                  f"{res.iterations}{coarse} | {res.build_time_s:.2f} s | {res.solve_time_s:.1f} s | "
                  f"{s['max_abs_beta_rad']:.2f} rad | {100 * s['drift_time_share']:.0f} % |", flush=True)
    return ok


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--only", choices=sorted(CASES), default=None)
    ap.add_argument("--N", type=int, default=None, help="mesh size override (default: the accuracy rule)")
    ap.add_argument("--tum", action="store_true", help="also solve the four TUM circuits once each")
    ap.add_argument("--circuits", default=",".join(TUM), help="TUM circuits of --tum (comma-separated)")
    ap.add_argument("--guess", default=None, help="first guesses, comma-separated (centreline, profile)")
    ap.add_argument("--blas-threads", type=int, default=None, help="options.blas_threads (default: the settings')")
    ap.add_argument("--continuation", type=int, default=None, help="options.continuation (default 1: off)")
    ap.add_argument("--duals", action="store_true", help="options.continuation_duals: carry the multipliers")
    ap.add_argument("--vm", action="store_true",
                    help="options.compiled = false: the interval functions in CasADi's virtual machine "
                         "(the default runs them as compiled C)")
    ap.add_argument("--skip-cases", action="store_true", help="only the --tum table")
    args = ap.parse_args(argv)
    options = {}
    if args.blas_threads is not None:
        options["blas_threads"] = args.blas_threads
    if args.continuation is not None:
        options["continuation"] = args.continuation
    if args.duals:
        options["continuation_duals"] = True
    if args.vm:
        options["compiled"] = False
    guesses = args.guess.split(",") if args.guess else [scenario("uturn").options.guess]
    ok = True
    for name in CASES:
        if args.skip_cases or (args.only and name != args.only):
            continue
        for guess in guesses:
            ok &= _bench_case(name, args.runs, args.N, {**options, "guess": guess})
    if args.tum:
        ok &= _tum_table([c for c in args.circuits.split(",") if c], guesses, options)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
