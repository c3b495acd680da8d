"""The part of a road that the optimal control problem (:mod:`ocp`) uses.

:class:`planner.road.Road` satisfies :class:`RoadLike`; so does any object
with these attributes and methods (e.g. a road with analytic geometry in a
test). Arc length ``s`` [m] follows the road's direction of travel; on a
closed road it may be given modulo ``length_m``.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from planner.road.frenet import RoadSample


@runtime_checkable
class RoadLike(Protocol):
    """A road as the OCP sees it.

    Attributes:
        name: track name (for messages and reports).
        closed: True for a loop (``s`` wraps modulo ``length_m``).
        length_m: one lap, or start to end line [m].
        finish_s_m: arc length of the end line [m].
        obstacles: static obstacles on the road (:mod:`planner.road.obstacles`
            shapes; ``()`` for none). The OCP reads it with ``()`` as the
            default, so a road object without it has none.
    """

    name: str
    closed: bool
    length_m: float
    finish_s_m: float
    obstacles: tuple

    def kappa(self, s: ArrayLike) -> np.ndarray:
        """Curvature [1/m] of the centreline at s [m], left turns positive."""
        ...

    def w_left(self, s: ArrayLike) -> np.ndarray:
        """Distance [m] from the centreline to the left edge at s [m]."""
        ...

    def w_right(self, s: ArrayLike) -> np.ndarray:
        """Distance [m] from the centreline to the right edge at s [m]."""
        ...

    def theta(self, s: ArrayLike) -> np.ndarray:
        """Heading [rad] of the centreline at s [m], counter-clockwise from +x."""
        ...

    def to_cartesian(self, s: ArrayLike, d: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Plane position (x, y) [m] of the point at lateral offset d [m]
        (left positive) from the centreline at s [m]."""
        ...

    def sample(self, ds_m: float = 0.5) -> RoadSample:
        """The road at uniform stations over [0, length_m], at most ds_m [m] apart."""
        ...
