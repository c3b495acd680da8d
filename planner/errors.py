"""Exceptions raised by the :mod:`planner` package.

They derive from :mod:`esm.common.errors`, so a front end that maps
:class:`esm.common.errors.EsmError` to exit code 2 handles them too.
"""
from esm.common.errors import ConfigError, EsmError


class RoadError(ConfigError):
    """A track file (segment YAML or point CSV) is missing or malformed, or
    describes an impossible road (a closed track that does not close, a corner
    tighter than the road is wide). The message names the file and the line
    or segment."""


class PlannerError(EsmError):
    """The planner or its driving loop was asked for something it cannot do
    (e.g. a start state off the road)."""
