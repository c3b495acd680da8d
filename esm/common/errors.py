"""Exceptions raised by the :mod:`esm` package.

Every error a user can cause (a bad file, an unknown name, a value out of
range) is an :class:`EsmError`; command-line front ends map it to exit code 2.
"""


class EsmError(Exception):
    """Base class of every error the ``esm`` package raises on purpose."""


class ConfigError(EsmError):
    """A data file (vehicle, surface, track, settings) is missing, malformed
    or holds a value outside its allowed range. The message names the file
    and the field."""


class SolveError(EsmError):
    """A numerical solve could not produce the requested result."""
