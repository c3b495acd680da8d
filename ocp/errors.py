"""Exceptions raised by the :mod:`ocp` package.

:class:`OcpError` derives from :class:`esm.common.errors.EsmError`, so the command
line front ends map it (like every other user error) to exit code 2 with a
one-line message. Ipopt failing to converge is *not* an exception: it is
reported in :class:`ocp.result.OcpResult` (``success``, ``status``).
"""
from esm.common.errors import EsmError


class OcpError(EsmError):
    """The minimum-time problem is ill-posed before any solve: a start state
    off the road or outside the car's speed range, an end arc length outside
    the road, a mesh that is too coarse, a warm start that does not cover the
    problem. The message says what is wrong and by how much."""
