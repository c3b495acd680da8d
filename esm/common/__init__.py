"""Basics every package of the project stands on.

They live under :mod:`esm` because ``esm`` is the bottom of the import
arrows (``planner`` and ``ocp`` import it, never the reverse):

* :mod:`esm.common.errors` -- the error types (``EsmError`` and its kinds) that
  every command-line front end maps to exit codes;
* :mod:`esm.common.strict_yaml` -- the one strict YAML loader for every data
  file (vehicles, surfaces, tracks, settings);
* :mod:`esm.common.atomic_write` -- atomic file writing for every result;
* :mod:`esm.common.cli` -- the one frame of every command-line front end.
"""
