"""The result files of a sweep: ``results.csv`` (one row per task, written
atomically, read back to resume) and ``summary.md``.

Cells: numbers in full precision (Python's shortest round-trip form),
booleans ``true``/``false``, nothing for a missing value.
"""
from __future__ import annotations

import csv
import io
import math
import statistics
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from esm.common.atomic_write import write_text
from ocp.sweep.errors import SweepError

#: The columns every ``results.csv`` starts with, in this order.
COLUMNS = ("track", "vehicle", "surface", "config", "s0_m", "v0_mps", "status", "completed", "finish_time_s",
           "ocp_time_s", "ratio", "max_abs_beta_rad", "drift_time_share", "plan_time_median_ms",
           "plan_time_p95_ms", "plan_time_max_ms", "failed_plans", "wall_s", "error")
#: Further columns, after :data:`COLUMNS`: the start before the straight-start
#: rule [m], the surface's friction D [-], fail-safe and total cycles, the
#: footprint check, the OCP's Ipopt status (``error`` if it raised) and
#: iterations, the wall time of the drive and of the OCP [s], and the
#: cycles whose plan was refined and the refinements not committed, by reason
#: (``reason:count`` joined by ``;``; empty without refinement).
EXTRA_COLUMNS = ("s0_nominal_m", "surface_D", "unsafe_plans", "replans", "on_road", "ocp_status",
                 "ocp_iterations", "drive_wall_s", "ocp_wall_s", "refined_plans", "refine_fallbacks")
ALL_COLUMNS = COLUMNS + EXTRA_COLUMNS

RESULTS_NAME = "results.csv"
SUMMARY_NAME = "summary.md"


def cell(value: Any) -> str:
    """A value as a CSV cell."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def number(text: Any) -> float | None:
    """A cell as a float (None if empty or not a number)."""
    if text is None or text == "":
        return None
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def row_key(row: Mapping[str, Any]) -> tuple:
    """What identifies a row: track, vehicle, surface, config, the nominal
    start and the start used [m] (the nominal is ``s0_m`` where there is no
    ``s0_nominal_m``) and v0 [m/s] (as :meth:`ocp.sweep.tasks.SweepTask.key`)."""
    def r6(x: float | None) -> float:
        return round(x, 6) if x is not None else math.nan

    s0 = number(row.get("s0_m"))
    s0n = number(row.get("s0_nominal_m"))
    return (str(row["track"]), str(row["vehicle"]), str(row["surface"]), str(row["config"]),
            r6(s0 if s0n is None else s0n), r6(s0), r6(number(row["v0_mps"])))


def to_cells(row: Mapping[str, Any]) -> dict[str, str]:
    """A result row (values) as cells of :data:`ALL_COLUMNS`."""
    return {c: cell(row.get(c)) for c in ALL_COLUMNS}


def read_results(path: str | Path) -> list[dict[str, str]]:
    """The rows of an existing ``results.csv`` (none if there is no file).

    Raises:
        SweepError: a file whose header does not start with :data:`COLUMNS`.
    """
    path = Path(path)
    if not path.is_file():
        return []
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        header = tuple(reader.fieldnames or ())
        if header[:len(COLUMNS)] != COLUMNS:
            raise SweepError(f"{path}: not a sweep results file (its header does not start with "
                             f"{', '.join(COLUMNS[:4])}, ...); give another --out")
        return [{c: r.get(c) or "" for c in ALL_COLUMNS} for r in reader]


def csv_text(rows: Iterable[Mapping[str, str]]) -> str:
    """The CSV text of rows of cells (header :data:`ALL_COLUMNS`)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(ALL_COLUMNS), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: r.get(c, "") for c in ALL_COLUMNS})
    return buf.getvalue()


def write_results(path: str | Path, rows: Iterable[Mapping[str, str]]) -> None:
    """Write ``results.csv`` atomically (a reader sees the old or the new file, never a half)."""
    write_text(path, csv_text(rows))


#: Prefix of the error of a row whose task never returned (its worker died,
#: or the task function raised outside the task): not an answer, so a rerun
#: runs such a task again, even without ``retry_errors``.
WORKER_ERROR_PREFIX = "worker: "


def is_done(row: Mapping[str, str], *, want_ocp: bool, retry_errors: bool) -> bool:
    """True if a stored row answers its task: not a worker's error row
    (:data:`WORKER_ERROR_PREFIX`), not an error row when errors are retried,
    and with an OCP result when one is asked for."""
    if row.get("status") == "error" and str(row.get("error") or "").startswith(WORKER_ERROR_PREFIX):
        return False
    if retry_errors and (row.get("status") == "error" or row.get("ocp_status") == "error"):
        return False
    if want_ocp and row.get("status") != "error" and not row.get("ocp_status"):
        return False
    return True


# --------------------------------------------------------------------------- summary

def _fmt(x: float | None, spec: str = ".3f") -> str:
    return "–" if x is None else format(x, spec)


def _is_true(text: Any) -> bool:
    return str(text).lower() == "true"


def _combo(row: Mapping[str, str], show_vehicle: bool, show_config: bool) -> str:
    parts = [row["surface"]] + ([row["vehicle"]] if show_vehicle else []) + ([row["config"]] if show_config else [])
    return " / ".join(parts)


def _ordered(values: Iterable[str]) -> list[str]:
    return list(dict.fromkeys(values))


def summary_markdown(rows: Sequence[Mapping[str, str]], *, timing: Mapping[str, Any] | None = None,
                     figures: Sequence[tuple[str, str]] = ()) -> str:
    """``summary.md``: the completion matrix (completed laps / tasks per
    track and surface, vehicle and config), ratio statistics per track and
    surface, the table of every task, the timing of the run and the figures.

    Args:
        rows: rows of cells (as read back from ``results.csv``).
        timing: ``wall_s`` (this run), ``task_wall_s`` (sum of its tasks'
            wall times), ``tasks_run``, ``workers``.
        figures: (title, PNG file name beside the summary).
    """
    show_v = len(_ordered(r["vehicle"] for r in rows)) > 1
    show_c = len(_ordered(r["config"] for r in rows)) > 1
    tracks = _ordered(r["track"] for r in rows)
    combos = _ordered(_combo(r, show_v, show_c) for r in rows)
    md = ["# Sweep summary", ""]
    n_err = sum(r["status"] == "error" for r in rows)
    n_done = sum(_is_true(r["completed"]) for r in rows)
    md += [f"{len(rows)} tasks: {n_done} completed, {n_err} raised an error.", ""]
    if timing:
        md += [_timing_text(timing), ""]
    md += ["## Completion", "", "Completed laps (finish line crossed, on the road) out of the tasks; "
           "errors in brackets.", ""]
    md += ["| track | " + " | ".join(combos) + " |", "|---|" + "---|" * len(combos)]
    for t in tracks:
        cells = []
        for c in combos:
            sel = [r for r in rows if r["track"] == t and _combo(r, show_v, show_c) == c]
            if not sel:
                cells.append("–")
                continue
            e = sum(r["status"] == "error" for r in sel)
            cells.append(f"{sum(_is_true(r['completed']) for r in sel)}/{len(sel)}" + (f" ({e} error)" if e else ""))
        md.append(f"| {t} | " + " | ".join(cells) + " |")
    md += ["", "## Ratio to the optimum", "",
           "Planner lap time over the OCP's from the same start, over the tasks where both finished. "
           "'OCP failed' counts starts where Ipopt found no optimum (or the OCP raised): they do not count.", "",
           "| track | surface | tasks | completed | OCP solved | OCP failed | ratios | mean | median | min | max |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for t in tracks:
        for s in _ordered(r["surface"] for r in rows if r["track"] == t):
            sel = [r for r in rows if r["track"] == t and r["surface"] == s]
            asked = [r for r in sel if r.get("ocp_status")]
            solved = [r for r in asked if number(r["ocp_time_s"]) is not None]
            ratios = [x for x in (number(r["ratio"]) for r in sel) if x is not None]
            stats = ((statistics.fmean(ratios), statistics.median(ratios), min(ratios), max(ratios))
                     if ratios else (None,) * 4)
            md.append(f"| {t} | {s} | {len(sel)} | {sum(_is_true(r['completed']) for r in sel)} | "
                      f"{len(solved) if asked else '–'} | {len(asked) - len(solved) if asked else '–'} | "
                      f"{len(ratios)} | " + " | ".join(_fmt(x, ".3f") for x in stats) + " |")
    md += ["", "## Every task", "",
           "| track | surface | vehicle | config | s0 nominal (m) | s0 (m) | status | lap time (s) | OCP (s) | "
           "ratio | failed / unsafe cycles | plan time median / p95 / max (ms) | wall (s) | error |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        s0n = number(r.get("s0_nominal_m"))
        ocp = _fmt(number(r["ocp_time_s"]))
        if r.get("ocp_status") and number(r["ocp_time_s"]) is None:
            ocp = f"no optimum ({r['ocp_status']})"
        md.append(
            f"| {r['track']} | {r['surface']} | {r['vehicle']} | {r['config']} | {_fmt(s0n, '.1f')} | "
            f"{_fmt(number(r['s0_m']), '.1f')} | {r['status']} | {_fmt(number(r['finish_time_s']), '.2f')} | "
            f"{ocp} | {_fmt(number(r['ratio']), '.3f')} | {r['failed_plans'] or '–'} / {r.get('unsafe_plans') or '–'} | "
            f"{_fmt(number(r['plan_time_median_ms']), '.0f')} / {_fmt(number(r['plan_time_p95_ms']), '.0f')} / "
            f"{_fmt(number(r['plan_time_max_ms']), '.0f')} | {_fmt(number(r['wall_s']), '.1f')} | "
            f"{(r['error'] or '').replace('|', '/')} |")
    for title, name in figures:
        md += ["", f"## {title}", "", f"![{title}]({name})"]
    return "\n".join(md) + "\n"


def _timing_text(timing: Mapping[str, Any]) -> str:
    wall, busy = timing.get("wall_s"), timing.get("task_wall_s")
    n, workers = timing.get("tasks_run", 0), timing.get("workers")
    text = f"This run: {n} tasks on {workers if workers is not None else '?'} workers in {_fmt(wall, '.1f')} s"
    if wall and busy:
        text += (f"; the tasks' own wall times add up to {busy:.1f} s, {busy / wall:.2f} x the run "
                 "(an estimate of the speed-up over running them one after another)")
    return text + "."


def write_summary(path: str | Path, rows: Sequence[Mapping[str, str]], **kwargs: Any) -> None:
    """Write :func:`summary_markdown` atomically."""
    write_text(path, summary_markdown(rows, **kwargs))
