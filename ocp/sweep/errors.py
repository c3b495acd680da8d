"""The error :mod:`ocp.sweep` raises on bad input (before any task runs)."""
from ocp.errors import OcpError


class SweepError(OcpError):
    """A sweep that cannot be set up: no tracks, a name given twice, a start
    count below one, a lap without a straight for the straight-start rule, a
    results file of another layout. Like every :class:`esm.common.errors.EsmError`
    it becomes exit code 2 in the command line."""
