"""Closed-loop benchmark: drives each track once with the ideal plant and
``--runs`` times with a given plant (default ``lagged``), and prints the
status, the lap and its ratio to the ideal lap, the tracking errors, the
control step's p50 / p99, the Riccati design time per plan and the planning
cycle's time (its searches, realisations and LQR design; medians over the runs;
wall-clock times, so run it on a quiet machine).

    .venv/bin/python bench/bench_tracking.py [--runs N] [--tracks uturn ...] [--plant NAME|FILE]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from planner.drive import drive_scenario

SHARED_TRACKS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tracks"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--tracks", nargs="*", default=["uturn", "mixed_circuit", str(SHARED_TRACKS / "sbmp_circuit.csv")])
    ap.add_argument("--plant", default="lagged")
    ap.add_argument("--config", default=None)
    args = ap.parse_args()
    for track in args.tracks:
        v0 = 12.0 if track == "uturn" else 13.0
        ideal = drive_scenario(track, v0, config_path=args.config)
        runs = [drive_scenario(track, v0, config_path=args.config, plant=args.plant) for _ in range(args.runs)]
        last = runs[-1]
        tk = [r.tracking.summary() for r in runs if r.tracking is not None]
        med = ({k: float(np.median([t[k] for t in tk])) for k, v in tk[0].items()
                if isinstance(v, (int, float)) and not isinstance(v, bool)} if tk else {})
        lap = last.finish_time_s
        ratio = f"{lap / ideal.finish_time_s:.3f}" if lap is not None and ideal.finish_time_s else "-"
        print(f"{Path(track).stem:>14}: {args.plant} {last.status}"
              f"{f' {lap:.2f} s' if lap is not None else ''} (ideal {ideal.finish_time_s:.2f} s, ratio {ratio})")
        if med:
            print(f"{'':>16}lateral error rms {med['lateral_error_rms_m']:.3f} m, max {med['lateral_error_max_m']:.3f} m;"
                  f" heading rms {med['heading_error_rms_rad']:.4f} rad; beta rms {med['beta_error_rms_rad']:.4f} rad;"
                  f" saturated {100 * med['saturation_share']:.0f} %")
            print(f"{'':>16}control step p50 {med['control_step_ms_p50']:.2f} ms, p99 {med['control_step_ms_p99']:.2f} ms;"
                  f" Riccati per plan median {med['riccati_ms_median']:.0f} ms, max {med['riccati_ms_max']:.0f} ms"
                  f" (medians of {len(tk)} runs)")
            cyc = [r.cycle_time_ms for r in runs]               # the replanning cycles
            print(f"{'':>16}planning cycle (searches, realisations, LQR design) median "
                  f"{np.median([np.median(c) for c in cyc]):.0f} ms, p95 "
                  f"{np.median([np.percentile(c, 95) for c in cyc]):.0f} ms, max "
                  f"{np.median([np.max(c) for c in cyc]):.0f} ms (medians of {len(cyc)} runs; T_rep 800 ms)")


if __name__ == "__main__":
    main()
