"""Fuzzing the planner on random tracks: ``python -m planner.fuzz``.

* :mod:`planner.fuzz.checks` -- one case: load the random track through the
  file loaders, check the Frenet round trip, drive it, and judge the drive
  with the exact footprint rule (:class:`DriveOutcome`);
* ``__main__.py`` -- the command line: many cases (serially, or on a local
  Dask cluster), progress, ``record.json`` and the failing cases' files.

The tracks come from :mod:`planner.road.random_tracks`, as in the property
tests (tests/planner/test_random_drives.py).
"""
from planner.fuzz.checks import DriveOutcome, drive_case, run_one

__all__ = ["DriveOutcome", "drive_case", "run_one"]
