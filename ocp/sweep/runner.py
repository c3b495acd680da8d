"""Run a sweep on Dask: skip the tasks already answered in ``results.csv``,
submit the others (one Dask task per scenario), write each row as it
arrives, then ``summary.md``.

*The OCP once per start.* The OCP of a task depends on its start (track,
vehicle, surface, s0, v0) and its obstacle file
(:meth:`ocp.sweep.tasks.SweepTask.ocp_key`), not on its planner config or
its plant. The runner therefore drives every task with
the OCP off and solves each start's OCP once, as a Dask task of its own
(submitted first, as the longest), or takes it from a stored row of that
start; a drive's row is written when its start's OCP is known
(:func:`ocp.sweep.tasks.with_ocp` adds the figures and the ratio). Every row
of a start holds the solve's ``ocp_wall_s``; the first row written with it
counts it in its ``wall_s`` too.

The cluster is a :class:`distributed.LocalCluster` (one single-threaded
worker process per core) unless a client or a scheduler address is given.
Processes, not threads: the planner is pure Python and NumPy held by the GIL,
and CasADi/Ipopt are not meant to be shared between threads.
"""
from __future__ import annotations

import asyncio
import dataclasses
import logging
import os
import time
import uuid
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from ocp.sweep.errors import SweepError
from ocp.sweep.results import (OCP_WORKER_ERROR_PREFIX, RESULTS_NAME, SUMMARY_NAME, WORKER_ERROR_PREFIX, is_done,
                               number, ocp_row_key, read_results, row_key, to_cells, write_results, write_summary)
from ocp.sweep.tasks import SweepTask, _fmt_exc, error_row, ocp_columns, run_task, with_ocp

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class SweepProgress:
    """Where a running sweep is, passed to the progress callback after each row.

    Attributes:
        done: tasks of this run finished so far.
        total: tasks this run has to do (those not already in ``results.csv``).
        skipped: tasks already answered in ``results.csv``.
        elapsed_s: wall time since the first submission [s].
        remaining_s: estimate of the wall time left [s] (elapsed / done x left).
        task: the task just finished.
        row: its row (cells as written).
    """

    done: int
    total: int
    skipped: int
    elapsed_s: float
    remaining_s: float
    task: SweepTask
    row: Mapping[str, str]


@dataclasses.dataclass(frozen=True)
class SweepOutcome:
    """What a sweep wrote.

    Attributes:
        rows: every row of ``results.csv`` (cells), in file order.
        ran: tasks run now.
        skipped: tasks found answered in ``results.csv``.
        errors: rows of this run with status ``error``.
        wall_s: wall time of this run's tasks, from the first submission [s].
        task_wall_s: sum of this run's tasks' own wall times [s].
        workers: workers of the cluster (None when nothing had to run).
        results_path, summary_path: the files.
    """

    rows: list[dict[str, str]]
    ran: int
    skipped: int
    errors: int
    wall_s: float
    task_wall_s: float
    workers: int | None
    results_path: Path
    summary_path: Path


FigureHook = Callable[[Sequence[Mapping[str, str]], Path], Sequence[tuple[str, str]]]
#: Dask priority added to the OCP solves, so that they start before the drives
#: (the rows of a start wait for its OCP).
OCP_PRIORITY = 10 ** 9


def run_sweep(tasks: Sequence[SweepTask], out_dir: str | Path, *, client: Any = None, scheduler: str | None = None,
              n_workers: int | None = None, retry_errors: bool = False,
              on_progress: Callable[[SweepProgress], None] | None = None,
              on_start: Callable[[int, int], None] | None = None,
              figures: FigureHook | None = None,
              task_fn: Callable[[SweepTask], Mapping[str, Any]] = run_task,
              ocp_fn: Callable[[SweepTask], Mapping[str, Any]] = ocp_columns) -> SweepOutcome:
    """Run the tasks not yet answered in ``out_dir/results.csv``.

    Args:
        tasks: from :func:`ocp.sweep.tasks.build_tasks`.
        out_dir: results folder (``results.csv``, ``summary.md`` and figures).
        client: a :class:`distributed.Client` to use (left open).
        scheduler: address of a running scheduler (``tcp://HOST:PORT``), used if no client.
        n_workers: worker processes of the local cluster (default: one per core).
        retry_errors: run again the tasks whose stored row is an error.
        on_progress: called after each row is written.
        on_start: called once before the cluster starts, when there are
            tasks to run, with the number of tasks to run and of those
            skipped (already in ``results.csv``) [-] (a progress bar's total).
        figures: called with all rows and ``out_dir`` after the last row;
            writes pictures there and returns their (title, file name) for the summary.
        task_fn: the task (default :func:`ocp.sweep.tasks.run_task`); it must be
            importable by the workers, take a task and return its row. It
            is given the tasks with ``ocp`` off (the runner adds the OCP).
        ocp_fn: the OCP of a start (default :func:`ocp.sweep.tasks.ocp_columns`),
            run once per :meth:`~ocp.sweep.tasks.SweepTask.ocp_key` not answered
            by a stored row; importable by the workers, it takes a task and
            returns its OCP columns.

    Every row is written to ``results.csv`` atomically as it arrives, so an
    interrupted sweep (Ctrl-C, a killed process) leaves a valid file with the
    rows done so far, and a rerun runs only the rest. A task whose worker
    died gives an error row starting with ``worker:`` (an OCP whose worker
    died: ``ocp: worker:`` in the rows of its start); a rerun runs it again.

    Raises:
        SweepError: a ``results.csv`` of another layout, a results folder that
            cannot be written (checked before any task runs; the files already
            there are left as they were), a scheduler that cannot be reached.
    """
    out = Path(out_dir)
    results_path, summary_path = out / RESULTS_NAME, out / SUMMARY_NAME
    stored = {row_key(r): r for r in read_results(results_path)}
    order = list(dict.fromkeys([t.key() for t in tasks] + list(stored)))
    todo = [t for t in tasks if not (t.key() in stored and is_done(stored[t.key()], want_ocp=t.ocp,
                                                                    retry_errors=retry_errors))]
    todo = list({t.key(): t for t in todo}.values())
    skipped = len({t.key() for t in tasks}) - len(todo)
    ocp_known = _stored_ocp(stored.values(), retry_errors)
    log.info("%d tasks, %d already in %s, %d to run", len(tasks), skipped, results_path, len(todo))

    def rows_now() -> list[dict[str, str]]:
        return [stored[k] for k in order if k in stored]

    wall, busy, errors, workers = 0.0, 0.0, 0, None
    if todo:
        _check_writable(out)
        t0 = time.perf_counter()
        done = 0
        if on_start is not None:
            on_start(len(todo), skipped)
        with _cluster(client, scheduler, n_workers) as cl:
            workers = len(cl.nthreads())
            if not workers:
                log.warning("the scheduler has no workers yet: the tasks wait for one")
            for task, row in _results(cl, todo, task_fn, ocp_fn, ocp_known):
                cells = to_cells(row)
                stored[task.key()] = cells
                try:
                    write_results(results_path, rows_now())
                except OSError as exc:
                    raise SweepError(f"{results_path}: cannot write results ({exc.strerror or exc}); the "
                                     f"rows written before are kept") from None
                done += 1
                errors += cells["status"] == "error"
                busy += float(row.get("wall_s") or 0.0)
                elapsed = time.perf_counter() - t0
                if on_progress is not None:
                    on_progress(SweepProgress(done=done, total=len(todo), skipped=skipped, elapsed_s=elapsed,
                                              remaining_s=elapsed / done * (len(todo) - done), task=task,
                                              row=cells))
        wall = time.perf_counter() - t0
    rows = rows_now()
    if rows and (todo or not summary_path.is_file()):     # a rerun with nothing to do keeps the summary (and its timing)
        figs = list(figures(rows, out)) if figures is not None else []
        write_summary(summary_path, rows, figures=figs,
                      timing={"wall_s": wall, "task_wall_s": busy, "tasks_run": len(todo), "workers": workers}
                      if todo else None)
    return SweepOutcome(rows=rows, ran=len(todo), skipped=skipped, errors=errors, wall_s=wall, task_wall_s=busy,
                        workers=workers, results_path=results_path, summary_path=summary_path)


def _check_writable(folder: Path) -> None:
    """Create ``folder`` and write (then remove) a probe file in it.

    Raises:
        SweepError: the folder cannot be created or written.
    """
    import tempfile

    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".write-probe", delete=True):
            pass
    except OSError as exc:
        raise SweepError(f"{folder}: cannot write results there ({exc.strerror or exc})") from None


class _cluster:
    """Context manager yielding a client: the given one (left open), one on
    ``scheduler``, or one on a new :class:`distributed.LocalCluster`."""

    def __init__(self, client: Any, scheduler: str | None, n_workers: int | None):
        self.client, self.scheduler, self.n_workers = client, scheduler, n_workers
        self._owned: list[Any] = []

    def __enter__(self):
        if self.client is not None:
            return self.client
        from distributed import Client, LocalCluster

        if self.scheduler is not None:
            try:
                c = Client(self.scheduler, timeout="10s")
            except (OSError, asyncio.TimeoutError, TimeoutError) as exc:
                raise SweepError(f"cannot reach the Dask scheduler at {self.scheduler}: {exc}") from None
            self._owned.append(c)
            return c
        n = self.n_workers or os.cpu_count() or 1
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0")     # a free port: other clusters may run here
        self._owned.append(cluster)
        c = Client(cluster)
        self._owned.append(c)
        return c

    def __exit__(self, *exc):
        for obj in reversed(self._owned):
            obj.close()
        return False


def _stored_ocp(rows: Iterable[Mapping[str, str]], retry_errors: bool) -> dict[tuple, dict[str, Any]]:
    """The OCP columns of each start answered in stored rows (by
    :func:`ocp.sweep.results.ocp_row_key`): rows of a drive that did not
    raise, with an OCP status that is not a worker's death (nor an error,
    when errors are retried)."""
    known: dict[tuple, dict[str, Any]] = {}
    for r in rows:
        status, error = r.get("ocp_status") or "", str(r.get("error") or "")
        if (not status or r.get("status") == "error" or error.startswith(OCP_WORKER_ERROR_PREFIX)
                or (retry_errors and status == "error")):
            continue
        iterations = number(r.get("ocp_iterations"))
        known.setdefault(ocp_row_key(r), {
            "ocp_time_s": number(r.get("ocp_time_s")), "ocp_status": status,
            "ocp_iterations": int(iterations) if iterations is not None else None,
            "ocp_wall_s": number(r.get("ocp_wall_s")),
            "error": error if status == "error" and error.startswith("ocp: ") else None})
    return known


def _results(client: Any, tasks: Sequence[SweepTask], task_fn: Callable, ocp_fn: Callable,
             ocp_known: Mapping[tuple, Mapping[str, Any]]):
    """(task, row) as the rows are complete: a drive without OCP when it
    finishes, a drive with one when it and its start's OCP are done (the
    OCP solved once per start not in ``ocp_known``). A task whose future
    fails (the task function raised, or its worker died) gives an error
    row; an OCP whose future fails gives ``ocp_status`` ``error`` with
    :data:`ocp.sweep.results.OCP_WORKER_ERROR_PREFIX` in its start's rows."""
    from distributed import as_completed

    run = uuid.uuid4().hex[:8]
    ocp_done = {k: dict(v) for k, v in ocp_known.items()}
    solve: dict[tuple, SweepTask] = {}
    for t in tasks:
        if t.ocp and t.ocp_key() not in ocp_done:
            solve.setdefault(t.ocp_key(), t)
    # The OCPs first, then the longest drives (Dask runs higher priorities
    # first): fewer idle workers at the end of a sweep whose tasks differ in length.
    ocp_futures = {client.submit(ocp_fn, t, key=f"sweep-{run}-ocp-{i}", pure=False,
                                 priority=OCP_PRIORITY + int(t.distance_m)): k
                   for i, (k, t) in enumerate(solve.items())}
    futures = {client.submit(task_fn, dataclasses.replace(t, ocp=False), key=f"sweep-{run}-{i}", pure=False,
                             priority=int(t.distance_m)): t
               for i, t in enumerate(tasks)}
    waiting: dict[tuple, list[tuple[SweepTask, dict[str, Any]]]] = {}
    counted: set[tuple] = set()        # starts whose solve's wall time is in a row's wall_s

    def merged(task: SweepTask, row: dict[str, Any]) -> dict[str, Any]:
        key = task.ocp_key()
        ocp = ocp_done[key]
        out = with_ocp(row, ocp)
        if key in solve and key not in counted and out is not row:
            counted.add(key)
            out["wall_s"] = float(out.get("wall_s") or 0.0) + float(ocp.get("ocp_wall_s") or 0.0)
        return out

    for fut in as_completed(list(ocp_futures) + list(futures)):
        if fut in ocp_futures:
            key = ocp_futures.pop(fut)
            try:
                ocp_done[key] = dict(fut.result())
            except (Exception, asyncio.CancelledError) as exc:
                log.warning("the OCP of %s failed on its worker: %s", solve[key].label(), exc)
                ocp_done[key] = {"ocp_status": "error", "error": OCP_WORKER_ERROR_PREFIX + _fmt_exc(exc)}
            fut.release()
            for task, row in waiting.pop(key, []):
                yield task, merged(task, row)
            continue
        task = futures.pop(fut)
        try:
            row = dict(fut.result())
        except (Exception, asyncio.CancelledError) as exc:
            log.warning("task %s failed on its worker: %s", task.label(), exc)
            row = error_row(task, WORKER_ERROR_PREFIX + _fmt_exc(exc))
        fut.release()
        if not task.ocp or row.get("status") == "error":
            yield task, row
        elif task.ocp_key() in ocp_done:
            yield task, merged(task, row)
        else:
            waiting.setdefault(task.ocp_key(), []).append((task, row))
