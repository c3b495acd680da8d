"""Sweeps: many scenarios (track x surface x vehicle x config x plant x
obstacle file x start point) driven by the planner, each optionally measured against the
OCP (solved once per start), fanned out over a Dask cluster.

* :mod:`ocp.sweep.tasks` -- the task list (:func:`build_tasks`, the start
  points, the straight-start rule) and the task itself (:func:`run_task`,
  one scenario -> one result row; :func:`ocp_columns`, the OCP of a start);
* :mod:`ocp.sweep.results` -- the columns, ``results.csv`` (atomic,
  resumable) and ``summary.md``;
* :mod:`ocp.sweep.runner` -- :func:`run_sweep`: skip what is done, submit the
  rest to Dask, write each row as it arrives;
* :mod:`ocp.sweep.plots` -- the pictures (imported by the command line only).

The command line is ``python -m ocp.sweep`` (see ``__main__.py``). Like
:mod:`ocp.report` it compares the planner with the optimum, so it lives in
``ocp/``; it adds no physics: a task is exactly one library drive (and one
OCP solve).
"""
from ocp.sweep.errors import SweepError
from ocp.sweep.results import COLUMNS, EXTRA_COLUMNS
from ocp.sweep.runner import SweepOutcome, SweepProgress, run_sweep
from ocp.sweep.tasks import (STRAIGHT_KAPPA_1PM, STRAIGHT_LENGTH_M, SweepTask, build_tasks, ocp_columns, run_task,
                             start_points, straight_start)

__all__ = ["COLUMNS", "EXTRA_COLUMNS", "STRAIGHT_KAPPA_1PM", "STRAIGHT_LENGTH_M", "SweepError", "SweepOutcome",
           "SweepProgress", "SweepTask", "build_tasks", "ocp_columns", "run_sweep", "run_task", "start_points",
           "straight_start"]
