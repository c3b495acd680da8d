"""A small store of built CasADi functions, shared by the objects of one process.

Building the symbolic functions of a planner's primitives (the transients'
rollouts and the ramp families' poses) takes a second or two: every RK4
step and every sample is an expression graph. The functions depend only on
the car, the surface and a few numbers of the config (steps, stride, rate
limits), and a :class:`casadi.Function` never changes once built. So a
second planner for the same car and surface in the same process (a test
suite, a notebook, a sweep worker that drives several tasks) takes the
functions built for the first instead of building them again. The results
are the same bit for bit: it is the same function.

The store is bounded (least recently used out first) and guarded by a lock;
it holds functions only, so it changes no behaviour, only the time it takes
to build an object.
"""
from __future__ import annotations

import collections
import threading
from typing import Callable, Hashable, TypeVar

T = TypeVar("T")


class BuiltFunctions:
    """Functions built once per key, kept for reuse.

    Args:
        maxsize: how many keys are kept (the least recently used goes first).
    """

    def __init__(self, maxsize: int = 8):
        if maxsize < 1:
            raise ValueError(f"maxsize must be at least 1, got {maxsize}")
        self.maxsize = int(maxsize)
        self._items: collections.OrderedDict[Hashable, object] = collections.OrderedDict()
        self._lock = threading.Lock()
        #: calls that found their key, and calls that built it
        self.hits, self.misses = 0, 0

    def get(self, key: Hashable, build: Callable[[], T]) -> T:
        """What ``build()`` returns for ``key``: the kept value if there is
        one, else ``build()`` (called outside the lock), kept from now on.
        ``key`` must hold everything the value is built from."""
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                self.hits += 1
                return self._items[key]  # type: ignore[return-value]
        value = build()
        with self._lock:
            self.misses += 1
            self._items[key] = value
            self._items.move_to_end(key)
            while len(self._items) > self.maxsize:
                self._items.popitem(last=False)
        return value

    def __len__(self) -> int:
        return len(self._items)
