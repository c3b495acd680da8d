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
#: iterations, the wall time of the drive and of the OCP [s] (one solve per
#: start, shared by its rows: see :mod:`ocp.sweep.runner`), and the
#: cycles whose plan was refined and the refinements not committed, by reason
#: (``reason:count`` joined by ``;``; empty without refinement); then the
#: plant (:mod:`planner.plant`, its name), why a ``no_plan`` drive stopped
#: (:attr:`planner.drive.DriveResult.reason`) and the station where a drive
#: that did not finish ended [m] (:func:`ocp.sweep.tasks.end_station`), and,
#: for a plant tracked in closed loop (empty with perfect actuation), the
#: tracking figures: lateral error RMS and max [m], heading and side-slip
#: error RMS [rad], the share of control steps with a saturated command [-]
#: and the plans not committed because their realisation failed [-]; then the obstacle
#: sidecar file of the task (its stem, or ``none``: the track's own obstacles only);
#: then, for a closed loop with the friction estimate
#: (``closed_loop.friction_adaptation``), the estimate of D over the
#: nominal D at the drive's end [-] and the D scale planned on then [-];
#: then, for a closed loop, the cycles planned from the committed
#: reference's state because the measured one gave no plan [-]; the
#: cycles that committed an alternative from the same search after their
#: plan's realisation failed (``closed_loop.alternatives``) [-]; last, the
#: cycles that committed a plan only a stressed car could not follow,
#: because the committed one ran out [-]; and the cycles in which a search
#: stopped on the wall-clock deadline (``timing.search_deadline_s``), whose
#: lap depends on the machine's speed [-]; and, for a closed loop, the
#: cycles that committed the fault-free first primitives of a plan whose
#: realisation failed, because the committed one ran out
#: (``closed_loop.commit_prefix``) [-]; the wall time of the plan
#: made before the start, while the car waits [ms] (the ``plan_time_*``
#: columns are the replanning cycles' alone); last, for a closed loop, the
#: cycles that committed the controller's stretch back onto the committed
#: reference and a plan searched from its end (``closed_loop.recovery_root``) [-];
#: the CPU time of the drive's thread in its slowest replanning cycle
#: [ms] (far below ``plan_time_max_ms``, that cycle waited for a core); and
#: the wall time of that cycle's searches [ms] (the rest of it went to the
#: realisations and the LQR design); and the cycles that extended the
#: committed reference, about to run out, by the fail-safe recovery from
#: its end (``terminal.failsafe_extend``) [-].
EXTRA_COLUMNS = ("s0_nominal_m", "surface_D", "unsafe_plans", "replans", "on_road", "ocp_status",
                 "ocp_iterations", "drive_wall_s", "ocp_wall_s", "refined_plans", "refine_fallbacks",
                 "plant", "reason", "end_s_m", "lateral_error_rms_m", "lateral_error_max_m", "heading_error_rms_rad",
                 "beta_error_rms_rad", "saturation_share", "unrealised_plans", "obstacles",
                 "D_scale_estimate", "D_scale_planned", "reference_plans", "alternative_plans",
                 "stress_waived_plans", "late_plans", "prefix_plans", "first_plan_ms", "recovered_plans",
                 "plan_time_max_cpu_ms", "plan_time_max_search_ms", "extended_plans")
ALL_COLUMNS = COLUMNS + EXTRA_COLUMNS
#: The plant of a stored row without one: a ``results.csv`` from before the
#: ``plant`` column was driven with perfect actuation.
DEFAULT_PLANT = "ideal"
#: The obstacle file of a stored row without one: a ``results.csv`` from
#: before the ``obstacles`` column had no sidecar obstacle file.
DEFAULT_OBSTACLES = "none"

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


def _r6(x: float | None) -> float:
    return round(x, 6) if x is not None else math.nan


def row_key(row: Mapping[str, Any]) -> tuple:
    """What identifies a row: track, vehicle, surface, config, the nominal
    start and the start used [m] (the nominal is ``s0_m`` where there is no
    ``s0_nominal_m``), v0 [m/s], the plant (:data:`DEFAULT_PLANT` where
    there is none) and the obstacle file (:data:`DEFAULT_OBSTACLES` where
    there is none) (as :meth:`ocp.sweep.tasks.SweepTask.key`)."""
    s0 = number(row.get("s0_m"))
    s0n = number(row.get("s0_nominal_m"))
    return (str(row["track"]), str(row["vehicle"]), str(row["surface"]), str(row["config"]),
            _r6(s0 if s0n is None else s0n), _r6(s0), _r6(number(row["v0_mps"])), str(row.get("plant") or DEFAULT_PLANT),
            _obstacles(row))


def ocp_row_key(row: Mapping[str, Any]) -> tuple:
    """The start a row's OCP was solved from: track, vehicle, surface, the
    start used [m], v0 [m/s] and the obstacle file (as
    :meth:`ocp.sweep.tasks.SweepTask.ocp_key`)."""
    return (str(row["track"]), str(row["vehicle"]), str(row["surface"]), _r6(number(row.get("s0_m"))),
            _r6(number(row.get("v0_mps"))), _obstacles(row))


def to_cells(row: Mapping[str, Any]) -> dict[str, str]:
    """A result row (values) as cells of :data:`ALL_COLUMNS`."""
    return {c: cell(row.get(c)) for c in ALL_COLUMNS}


def read_results(path: str | Path) -> list[dict[str, str]]:
    """The rows of an existing ``results.csv`` (none if there is no file).
    A file without a ``plant`` column (from before plants) holds drives with
    perfect actuation: its rows get the plant :data:`DEFAULT_PLANT`. One
    without an ``obstacles`` column (from before obstacle files) holds
    drives without a sidecar obstacle file: :data:`DEFAULT_OBSTACLES`.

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
        rows = [{c: r.get(c) or "" for c in ALL_COLUMNS} for r in reader]
    if "plant" not in header:
        for r in rows:
            r["plant"] = DEFAULT_PLANT
    if "obstacles" not in header:
        for r in rows:
            r["obstacles"] = DEFAULT_OBSTACLES
    return rows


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
#: Prefix of the error of a row whose shared OCP solve never returned (its
#: worker died): the row's OCP is no answer either.
OCP_WORKER_ERROR_PREFIX = "ocp: " + WORKER_ERROR_PREFIX


def is_done(row: Mapping[str, str], *, want_ocp: bool, retry_errors: bool) -> bool:
    """True if a stored row answers its task: not a worker's error row
    (:data:`WORKER_ERROR_PREFIX`, :data:`OCP_WORKER_ERROR_PREFIX`), not an
    error row when errors are retried, and with an OCP result when one is
    asked for."""
    if row.get("status") == "error" and str(row.get("error") or "").startswith(WORKER_ERROR_PREFIX):
        return False
    if want_ocp and str(row.get("error") or "").startswith(OCP_WORKER_ERROR_PREFIX):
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


def _combo(row: Mapping[str, str], show_vehicle: bool, show_config: bool, show_plant: bool = False,
           show_obstacles: bool = False) -> str:
    parts = [row["surface"]] + ([row["vehicle"]] if show_vehicle else []) + ([row["config"]] if show_config else [])
    return " / ".join(parts + ([_plant(row)] if show_plant else [])
                      + ([f"obstacles {_obstacles(row)}"] if show_obstacles else []))


def _plant(row: Mapping[str, str]) -> str:
    return row.get("plant") or DEFAULT_PLANT


def _obstacles(row: Mapping[str, Any]) -> str:
    return str(row.get("obstacles") or DEFAULT_OBSTACLES)


def _ordered(values: Iterable[str]) -> list[str]:
    return list(dict.fromkeys(values))


def summary_markdown(rows: Sequence[Mapping[str, str]], *, timing: Mapping[str, Any] | None = None,
                     figures: Sequence[tuple[str, str]] = ()) -> str:
    """``summary.md``: the completion matrix (completed laps / tasks per
    track and surface, vehicle, config and plant), ratio statistics per track
    and surface, the table of every task, the timing of the run and the
    figures. With a plant other than ``ideal``, the table of every task
    names the plant, and a section lists the drives that did not finish
    (status, reason, where) and the tracking figures of the closed loops.
    With an obstacle file other than ``none``, the matrix, the ratios and
    the table of every task name the obstacle file too.

    Args:
        rows: rows of cells (as read back from ``results.csv``).
        timing: ``wall_s`` (this run), ``task_wall_s`` (sum of its tasks'
            wall times), ``tasks_run``, ``workers``.
        figures: (title, PNG file name beside the summary).
    """
    show_v = len(_ordered(r["vehicle"] for r in rows)) > 1
    show_c = len(_ordered(r["config"] for r in rows)) > 1
    show_p = any(_plant(r) != DEFAULT_PLANT for r in rows)
    show_o = any(_obstacles(r) != DEFAULT_OBSTACLES for r in rows)
    tracks = _ordered(r["track"] for r in rows)
    combos = _ordered(_combo(r, show_v, show_c, show_p, show_o) for r in rows)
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
            sel = [r for r in rows if r["track"] == t and _combo(r, show_v, show_c, show_p, show_o) == c]
            if not sel:
                cells.append("–")
                continue
            e = sum(r["status"] == "error" for r in sel)
            cells.append(f"{sum(_is_true(r['completed']) for r in sel)}/{len(sel)}" + (f" ({e} error)" if e else ""))
        md.append(f"| {t} | " + " | ".join(cells) + " |")
    md += ["", "## Ratio to the optimum", "",
           "Planner lap time over the OCP's from the same start, over the tasks where both finished. "
           "'OCP failed' counts starts where Ipopt found no optimum (or the OCP raised): they do not count.", "",
           "| track | surface | " + ("plant | " if show_p else "") + ("obstacles | " if show_o else "") +
           "tasks | completed | OCP solved | OCP failed | ratios | mean | median | min | max |",
           "|---|---|" + ("---|" if show_p else "") + ("---|" if show_o else "") + "---|---|---|---|---|---|---|---|---|"]
    for t in tracks:
        groups = _ordered((r["surface"], _plant(r) if show_p else None, _obstacles(r) if show_o else None)
                          for r in rows if r["track"] == t)
        for s, plant, obst in groups:
            sel = [r for r in rows if r["track"] == t and r["surface"] == s and (plant is None or _plant(r) == plant)
                   and (obst is None or _obstacles(r) == obst)]
            asked = [r for r in sel if r.get("ocp_status")]
            solved = [r for r in asked if number(r["ocp_time_s"]) is not None]
            ratios = [x for x in (number(r["ratio"]) for r in sel) if x is not None]
            stats = ((statistics.fmean(ratios), statistics.median(ratios), min(ratios), max(ratios))
                     if ratios else (None,) * 4)
            md.append(f"| {t} | {s} | " + (f"{plant} | " if show_p else "") + (f"{obst} | " if show_o else "") +
                      f"{len(sel)} | {sum(_is_true(r['completed']) for r in sel)} | "
                      f"{len(solved) if asked else '–'} | {len(asked) - len(solved) if asked else '–'} | "
                      f"{len(ratios)} | " + " | ".join(_fmt(x, ".3f") for x in stats) + " |")
    md += ["", "## Every task", "",
           "| track | surface | vehicle | config | " + ("plant | " if show_p else "") + ("obstacles | " if show_o else "") +
           "s0 nominal (m) | s0 (m) | status | lap time (s) | OCP (s) | "
           "ratio | failed / unsafe cycles | plan time median / p95 / max (ms) | wall (s) | error |",
           "|---|---|---|---|" + ("---|" if show_p else "") + ("---|" if show_o else "")
           + "---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        s0n = number(r.get("s0_nominal_m"))
        ocp = _fmt(number(r["ocp_time_s"]))
        if r.get("ocp_status") and number(r["ocp_time_s"]) is None:
            ocp = f"no optimum ({r['ocp_status']})"
        md.append(
            f"| {r['track']} | {r['surface']} | {r['vehicle']} | {r['config']} | "
            + (f"{_plant(r)} | " if show_p else "") + (f"{_obstacles(r)} | " if show_o else "") + f"{_fmt(s0n, '.1f')} | "
            f"{_fmt(number(r['s0_m']), '.1f')} | {r['status']} | {_fmt(number(r['finish_time_s']), '.2f')} | "
            f"{ocp} | {_fmt(number(r['ratio']), '.3f')} | {r['failed_plans'] or '–'} / {r.get('unsafe_plans') or '–'} | "
            f"{_fmt(number(r['plan_time_median_ms']), '.0f')} / {_fmt(number(r['plan_time_p95_ms']), '.0f')} / "
            f"{_fmt(number(r['plan_time_max_ms']), '.0f')} | {_fmt(number(r['wall_s']), '.1f')} | "
            f"{(r['error'] or '').replace('|', '/')} |")
    if show_p:
        md += _plant_sections(rows)
    for title, name in figures:
        md += ["", f"## {title}", "", f"![{title}]({name})"]
    return "\n".join(md) + "\n"


def _plant_sections(rows: Sequence[Mapping[str, str]]) -> list[str]:
    """The summary's lines on plants: every drive that did not finish, and
    the tracking figures per task (closed loop only)."""
    md = ["", "## Drives that did not finish", ""]
    failed = [r for r in rows if not _is_true(r["completed"])]
    if not failed:
        md.append("Every drive finished.")
    else:
        md += ["Where: the station at which the drive ended (off_road: the first sample off the road).", "",
               "| track | plant | config | s0 (m) | status | reason | where (m) | error |", "|---|---|---|---|---|---|---|---|"]
        for r in failed:
            md.append(f"| {r['track']} | {_plant(r)} | {r['config']} | {_fmt(number(r['s0_m']), '.1f')} | "
                      f"{r['status']} | {r.get('reason') or '–'} | {_fmt(number(r.get('end_s_m')), '.1f')} | "
                      f"{(r['error'] or '').replace('|', '/') or '–'} |")
    tracked = [r for r in rows if number(r.get("lateral_error_rms_m")) is not None]
    if tracked:
        md += ["", "## Tracking", "",
               "Closed-loop drives: errors of the driven car from its committed reference, in the reference's "
               "path frame.", "",
               "| track | plant | config | s0 (m) | status | lateral RMS / max (m) | heading RMS (rad) | "
               "beta RMS (rad) | saturated | unrealised / alternative plans | failed / from the reference | "
               "D estimate / planned (x nominal) |",
               "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in tracked:
            md.append(f"| {r['track']} | {_plant(r)} | {r['config']} | {_fmt(number(r['s0_m']), '.1f')} | "
                      f"{r['status']} | {_fmt(number(r['lateral_error_rms_m']))} / "
                      f"{_fmt(number(r['lateral_error_max_m']))} | {_fmt(number(r['heading_error_rms_rad']), '.4f')} | "
                      f"{_fmt(number(r['beta_error_rms_rad']), '.4f')} | {_fmt(number(r['saturation_share']), '.3f')} | "
                      f"{r.get('unrealised_plans') or '–'} / {r.get('alternative_plans') or '–'} | "
                      f"{r.get('failed_plans') or '–'} / "
                      f"{r.get('reference_plans') or '–'} | {_fmt(number(r.get('D_scale_estimate')), '.3f')} / "
                      f"{_fmt(number(r.get('D_scale_planned')), '.2f')} |")
    return md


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
