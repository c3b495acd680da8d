"""Progress bars of the command lines (``python -m planner drive``,
``python -m ocp.report``, ``python -m ocp.sweep``), drawn with :mod:`tqdm`
on stderr.

Command-line code only: the library reports progress through callbacks
(:class:`planner.drive.DriveProgress` from :func:`planner.drive.drive`,
:class:`ocp.sweep.runner.SweepProgress` from :func:`ocp.sweep.runner.run_sweep`)
and never prints. A bar is drawn only when its stream is a terminal (so
pipes, log files, CI and the tests see none) and not with ``--quiet``
(:func:`add_quiet_argument`). While a bar is drawn, the console log lines
(``prog: message`` on stderr, :func:`esm.common.cli.run_cli`) are written
above it instead of through it.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import sys
from typing import Callable, Iterator, TextIO

#: Layout of a drive's bar: percentage, bar, metres driven of the total,
#: tqdm's elapsed wall time and estimate of the wall time left, then the
#: postfix (cycle, driving time, and the status at the end).
DRIVE_BAR_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} m [{elapsed}<{remaining}{postfix}]"


def add_quiet_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``-q``/``--quiet`` (``args.quiet``, a bool: no progress bar and
    no progress lines) to ``parser``."""
    parser.add_argument("-q", "--quiet", action="store_true",
                        help="no progress output (no progress bar, no progress lines on stderr); "
                             "warnings, errors and the result line remain")


def bar_enabled(quiet: bool = False, file: TextIO | None = None, enabled: bool | None = None) -> bool:
    """True if a bar is to be drawn on ``file`` (default stderr): never
    when ``quiet``; else ``enabled`` if given; else when ``file`` is a
    terminal (tqdm's own rule for ``disable=None``)."""
    if quiet:
        return False
    if enabled is not None:
        return bool(enabled)
    stream = sys.stderr if file is None else file
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):        # no isatty, or a closed stream
        return False


def make_bar(*, total: float | None, unit: str, desc: str, quiet: bool = False, file: TextIO | None = None,
             enabled: bool | None = None, **tqdm_kwargs):
    """A :class:`tqdm.tqdm` bar of ``total`` (in ``unit``) on ``file``
    (default stderr), labelled ``desc``, disabled unless
    :func:`bar_enabled`. Its rate and estimate of the time left are the
    averages since the bar started (``smoothing=0``: the work per second
    varies, corner to corner and task to task). Further keywords go to
    tqdm. Close it (``bar.close()``) when done, also on errors."""
    from tqdm import tqdm

    on = bar_enabled(quiet, file, enabled)
    stream = sys.stderr if file is None else file
    kwargs = {"smoothing": 0.0, "dynamic_ncols": True, "leave": True}
    if on and 0 in _terminal_size(stream):      # a pseudo-terminal without a size: tqdm would draw nothing
        kwargs.update(dynamic_ncols=False, ncols=80, nrows=24)
    return tqdm(total=total, unit=unit, desc=desc, file=stream, disable=not on, **(kwargs | tqdm_kwargs))


def _terminal_size(stream: TextIO) -> tuple[int, int] | tuple[()]:
    """(columns, lines) [characters] of the terminal of ``stream``; () if it has none."""
    try:
        return tuple(os.get_terminal_size(stream.fileno()))
    except (AttributeError, OSError, ValueError):
        return ()


@contextlib.contextmanager
def _log_above(on: bool) -> Iterator[None]:
    """While ``on``, the root logger's console handlers write through
    :meth:`tqdm.tqdm.write` (above any bar); else nothing changes."""
    if not on:
        yield
        return
    from tqdm.contrib.logging import logging_redirect_tqdm

    with logging_redirect_tqdm():
        yield


@contextlib.contextmanager
def drive_progress(*, quiet: bool = False, file: TextIO | None = None, enabled: bool | None = None,
                   desc: str = "drive") -> Iterator[Callable]:
    """A drive's progress bar: yields the callback to give
    :func:`planner.drive.drive` (or :func:`planner.drive.drive_scenario`)
    as ``progress``.

    The bar starts at the first call (after the first plan, so that loading
    the ESM does not count in the rate): metres driven out of
    :attr:`~planner.drive.DriveProgress.s_total_m` [m] (the lap distance,
    or ``laps`` laps), with tqdm's elapsed wall time and estimate of the
    wall time left, and as postfix the planning cycle and the driving time
    [s] (then the status the drive stopped with). The bar is closed when
    the block ends, also on an error or Ctrl-C.

    Args:
        quiet: no bar (``--quiet``).
        file: stream of the bar (default stderr).
        enabled: True draws the bar on any stream, False never; None (the
            default) only on a terminal (:func:`bar_enabled`).
        desc: the bar's label.
    """
    on = bar_enabled(quiet, file, enabled)
    bar = None

    def update(p) -> None:
        """Move the bar to the :class:`planner.drive.DriveProgress` ``p``."""
        nonlocal bar
        if not on:
            return
        if bar is None:
            bar = make_bar(total=max(float(p.s_total_m), 0.0), unit="m", desc=desc, file=file, enabled=True,
                           bar_format=DRIVE_BAR_FORMAT)
        post = f"cycle {p.cycle}, t {p.t_drive_s:.1f} s" + (f", {p.status}" if p.status else "")
        bar.set_postfix_str(post, refresh=False)
        bar.update(min(max(float(p.s_driven_m), 0.0), bar.total) - bar.n)
        if p.status is not None:
            bar.refresh()

    try:
        with _log_above(on):
            yield update
    finally:
        if bar is not None:
            bar.close()


class TaskProgress:
    """A bar over a batch of tasks (a sweep's): :meth:`start` once with
    their number, :meth:`done` as each finishes, :meth:`close` at the end.

    Without a bar (not a terminal), the lines given to :meth:`done` go to
    the stream as before; with ``quiet``, nothing is written at all.

    Args:
        quiet: no bar and no lines (``--quiet``).
        file: the stream (default stderr).
        enabled: as :func:`drive_progress`.
        desc: the bar's label.
        unit: what a task is called on the bar.
    """

    def __init__(self, *, quiet: bool = False, file: TextIO | None = None, enabled: bool | None = None,
                 desc: str = "tasks", unit: str = "task"):
        self.quiet, self.file, self.desc, self.unit = quiet, file, desc, unit
        self.on = bar_enabled(quiet, file, enabled)
        """True if a bar is drawn."""
        self.bar = None
        """The :class:`tqdm.tqdm` bar once started (None before, or without a bar)."""
        self._log = None

    def start(self, total: int) -> None:
        """Start the bar over ``total`` tasks [-] (console log lines then go above it)."""
        if not self.on or self.bar is not None:
            return
        self.bar = make_bar(total=int(total), unit=self.unit, desc=self.desc, file=self.file, enabled=True)
        self._log = _log_above(True)
        self._log.__enter__()

    def done(self, line: str | None = None, *, errors: int = 0) -> None:
        """One more task finished: advance the bar (postfix: ``errors``, the
        failed tasks so far [-], if any) and write ``line`` above it (or
        alone without a bar; nothing with ``quiet``)."""
        if self.quiet:
            return
        out = sys.stderr if self.file is None else self.file
        if self.bar is None:
            if line is not None:
                print(line, file=out, flush=True)
            return
        if errors:
            self.bar.set_postfix_str(f"{errors} error{'s' if errors != 1 else ''}", refresh=False)
        self.bar.update(1)
        if line is not None:
            self.bar.write(line, file=out)          # above the bar, which is drawn again below it

    def close(self) -> None:
        """Close the bar and give the console log lines their stream back."""
        if self._log is not None:
            self._log.__exit__(None, None, None)
            self._log = None
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self) -> "TaskProgress":
        """The progress itself (``with TaskProgress(...) as bar:``)."""
        return self

    def __exit__(self, *exc) -> bool:
        """Close it (:meth:`close`), also on an error; the error goes on."""
        self.close()
        return False
