"""Time-domain simulation of the full model for given input histories.

Fixed-step classical Runge-Kutta (RK4) on the six states of
:class:`esm.model.StateIndex`, with inputs interpolated between the given
samples (linearly, or held from the previous sample). Used to check that
planned references and optimal-control solutions are drivable.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from esm.common.errors import EsmError
from esm.model import StateIndex, state_derivative
from esm.params import Surface, Vehicle

INTERPOLATIONS = ("linear", "previous")


@dataclass(frozen=True)
class SimResult:
    """Simulated trajectory.

    Attributes:
        t_s: sample times, s, shape (N,).
        states: states at ``t_s``, shape (N, 6), columns as :class:`StateIndex`.
        inputs: inputs at ``t_s``, shape (N, 2), columns as :class:`esm.model.InputIndex`.
    """

    t_s: np.ndarray
    states: np.ndarray
    inputs: np.ndarray

    def state(self, index: StateIndex) -> np.ndarray:
        """One state column by name, e.g. ``res.state(StateIndex.BETA)``."""
        return self.states[:, index]


def rk4_step(f: Callable[[float, np.ndarray], np.ndarray], t: float, x: np.ndarray, h: float) -> np.ndarray:
    """One classical Runge-Kutta step of ``x' = f(t, x)`` from time ``t`` [s]
    over ``h`` [s]. ``x`` may hold one state (6,) or a batch (..., 6); ``f``
    returns an array of the same shape. The one RK4 of the project: the
    simulator and the planner's model-based primitives both step with it."""
    k1 = f(t, x)
    k2 = f(t + 0.5 * h, x + (0.5 * h) * k1)
    k3 = f(t + 0.5 * h, x + (0.5 * h) * k2)
    k4 = f(t + h, x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _input_at(t: float, t_s: np.ndarray, u: np.ndarray, interp: str) -> np.ndarray:
    if interp == "linear":
        return np.array([np.interp(t, t_s, u[:, j]) for j in range(u.shape[1])])
    k = int(np.clip(np.searchsorted(t_s, t, side="right") - 1, 0, len(t_s) - 1))
    return u[k]


def simulate(vehicle: Vehicle, surface: Surface, x0: np.ndarray, t_s: np.ndarray, inputs: np.ndarray,
             *, dt_max_s: float = 0.002, interp: str = "linear") -> SimResult:
    """Integrate the full model from ``x0`` over the times ``t_s``.

    Args:
        x0: initial state (6,), ordered as :class:`StateIndex`.
        t_s: increasing sample times, s, shape (N,); ``t_s[0]`` is the start.
        inputs: inputs (delta rad, lam) at ``t_s``, shape (N, 2).
        dt_max_s: largest integration step, s (each interval is split evenly).
        interp: ``"linear"`` between samples, or ``"previous"`` (zero-order
            hold of the sample at the start of each interval).

    Raises:
        EsmError: inconsistent shapes, non-increasing times, unknown ``interp``,
            or the speed leaving the model's domain (v <= 0).
    """
    t_s = np.asarray(t_s, dtype=float)
    u = np.asarray(inputs, dtype=float)
    x = np.asarray(x0, dtype=float).copy()
    if interp not in INTERPOLATIONS:
        raise EsmError(f"simulate: interp is {interp!r}; allowed values: {', '.join(INTERPOLATIONS)}")
    if x.shape != (len(StateIndex),) or t_s.ndim != 1 or u.shape != (len(t_s), 2):
        raise EsmError(f"simulate: shapes x0 {x.shape}, t_s {t_s.shape}, inputs {u.shape}; "
                       "expected (6,), (N,), (N, 2)")
    if np.any(np.diff(t_s) <= 0):
        raise EsmError("simulate: t_s must be strictly increasing")
    out = np.empty((len(t_s), len(StateIndex)))
    out[0] = x

    def f_interval(k_interval: int) -> Callable[[float, np.ndarray], np.ndarray]:
        if interp == "previous":
            return lambda t, xs: state_derivative(vehicle, surface, xs, u[k_interval])
        return lambda t, xs: state_derivative(vehicle, surface, xs, _input_at(t, t_s, u, interp))

    for k in range(len(t_s) - 1):
        span = t_s[k + 1] - t_s[k]
        n = max(1, math.ceil(span / dt_max_s - 1e-9))
        h = span / n
        t = t_s[k]
        f = f_interval(k)
        for _ in range(n):
            x = rk4_step(f, t, x, h)
            t += h
            if not x[StateIndex.V] > 0:
                raise EsmError(f"simulate: speed fell to {x[StateIndex.V]:.3g} m/s at t = {t:.3f} s; "
                               "the model needs v > 0")
        out[k + 1] = x
    return SimResult(t_s, out, u)
