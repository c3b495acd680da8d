"""Online estimate of the road's grip, and planning on the surface it finds.

The planner plans on a nominal surface; a real road has more or less grip
than that. In closed loop (:class:`planner.tracking.TrackingExecutor`) the
measurements tell how much: with the tyres' peak friction ``D`` lower, every
tyre force at the same slips is lower in proportion (the Magic Formula is
``D`` times a shape), so the measured car speeds up, turns and drifts less
than the nominal model predicts from the same inputs.

:class:`FrictionEstimator` fits one number, the scale ``c = D / D_nominal``,
to that difference. It cuts the measured drive into windows of
``window_steps`` control steps. From each window's start it integrates the
speed and side-slip of the full model (:func:`esm.model.casadi_state_derivative`)
with the inputs the actuators applied and the yaw rate as measured (both
read at every control step, linear in between), for the trial scales
``SCALES``, and adds up each trial's squared misfit of the speed and
side-slip over the window, each over its noise level. The start is measured
too, so it is fitted with each trial. The parabola through the smallest sum
and its two neighbours has its minimum at the estimate, and its curvature
gives the confidence (an inverse variance). Older windows fade by
``forgetting`` per window, so the estimate follows a road whose grip
changes.

Only ``D`` is estimated, and only from the translational dynamics. With
the yaw rate integrated as well, a car 10 % heavier (its yaw inertia
unchanged) or with its inertia 15 % off was read as 5-15 % more or less
grip, and the planner then planned for grip the road did not have: at the
same slips the tyre forces grow with the mass, and so does the yaw
acceleration, while the accelerations of the centre of gravity, which set
the speed and side-slip, do not. B, C, E, mass and inertia errors are left
to the feedback.

:class:`FrictionAdaptingPlanner` wraps the planner: before each plan, once
the estimate is confident (standard deviation at most ``std_max``) and
further than ``switch_threshold`` and than ``switch_sigmas`` of its
standard deviations from the scale it plans on, it plans on the surface of
the scale on a lattice of ``scale_step`` nearest to the estimate (less
``plan_sigmas`` deviations, 0 by default): that
surface's ESM (built once, then from the ESM cache) and a planner for it,
and it tells the executor to track, realise and predict on that surface too.
"""
from __future__ import annotations

import dataclasses
import functools
import logging
import math
import time
from typing import Callable

import casadi as ca
import numpy as np

from esm.model import InputIndex, StateIndex, casadi_state_derivative
from esm.params import Surface, Vehicle
from esm.simulate import rk4_step
from planner.errors import PlannerError

log = logging.getLogger(__name__)

N_STATES = len(StateIndex)
N_INPUTS = len(InputIndex)

#: The trial scales of D [-]: the estimate's parabola goes through the
#: misfits of the best one and its two neighbours.
SCALES = (0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3)
#: The states whose misfit is measured, and their misfit floors (noise-free
#: measurements still leave the linear input samples and the integration):
#: speed m/s, side-slip rad. The yaw rate is not fitted: it is taken as
#: measured (see the module docstring).
FIT_STATES = (StateIndex.V, StateIndex.BETA)
SIGMA_FLOOR = (0.02, 0.005)


@dataclasses.dataclass(frozen=True)
class FrictionEstimate:
    """The estimator's answer.

    Attributes:
        scale: estimated D over the nominal D [-] (1.0 while unknown).
        std: its standard deviation [-] (inf while unknown).
        windows: windows observed so far.
    """

    scale: float
    std: float
    windows: int


@dataclasses.dataclass(frozen=True)
class FrictionSwitch:
    """One change of the surface the planner plans on.

    Attributes:
        t_s: driving time of the plan that first used it [s].
        scale: the new surface's D over the nominal D [-].
        estimate: the estimate that triggered it [-], and ``std`` its standard deviation.
        build_s: wall time to get its ESM and planner [s] (0 when reused).
    """

    t_s: float
    scale: float
    estimate: float
    std: float
    build_s: float


def scaled_surface(surface: Surface, scale: float) -> Surface:
    """``surface`` with its peak friction D times ``scale``, named after it
    (``gravel_D0.90``), so that its ESM is cached apart."""
    if not (math.isfinite(scale) and scale > 0.0):
        raise PlannerError(f"friction: the D scale must be positive, got {scale!r}")
    if abs(scale - 1.0) < 1e-12:
        return surface
    return dataclasses.replace(surface, D=surface.D * scale, name=f"{surface.name}_D{scale:.2f}")


@functools.lru_cache(maxsize=8)
def _window_function(vehicle: Vehicle, surface: Surface, step_s: float, steps: int, substeps: int) -> ca.Function:
    """``(y0 (2), A (3 x (steps + 1)), c) -> (Y (2 x steps), J (2 steps x 2))``:
    the speed and side-slip (:data:`FIT_STATES`) over ``steps`` control
    steps from ``y0``, with the applied inputs and the measured yaw rate
    (``A``'s rows: steering, rear slip, yaw rate, at the samples, linear in
    between) and D scaled by ``c`` (RK4, ``substeps`` steps per control
    step); and the Jacobian of ``Y`` (stacked column by column) with respect
    to ``y0``. Their derivatives do not depend on the position and heading.
    Built once per car, surface and numbers in a process (functools.lru_cache;
    :mod:`esm.common.memo` says why)."""
    c = ca.SX.sym("c")
    y0 = ca.SX.sym("y0", len(FIT_STATES))
    A = ca.SX.sym("A", N_INPUTS + 1, steps + 1)
    surf = dataclasses.replace(surface, D=surface.D * c)
    h = step_s / substeps
    S = StateIndex

    def derivative(y, a):
        x = ca.SX.zeros(N_STATES)
        x[S.V], x[S.BETA], x[S.R] = y[0], y[1], a[N_INPUTS]
        dx = casadi_state_derivative(vehicle, surf, x, a[:N_INPUTS])
        return ca.vertcat(dx[S.V], dx[S.BETA])

    y, out = y0, []
    for k in range(steps):
        def a_at(t, k=k):
            w = t / step_s
            return (1.0 - w) * A[:, k] + w * A[:, k + 1]
        for i in range(substeps):
            t0 = i * h
            y = rk4_step(lambda t, ys, t0=t0: derivative(ys, a_at(t0 + t)), 0.0, y, h)
        out.append(y)
    Y = ca.horzcat(*out)
    return ca.Function("friction_window", [y0, A, c], [Y, ca.jacobian(ca.vec(Y), y0)], ["y0", "A", "c"], ["Y", "J"])


class FrictionEstimator:
    """Least-squares estimate of D over its nominal value from measured states and applied inputs.

    Args:
        vehicle, surface: the nominal model (the planner's car and surface).
        step_s: control step [s] (the spacing of :meth:`push`'s samples).
        noise_sigma: (6,) the measurement noise's standard deviations
            (:class:`esm.model.StateIndex` order); the misfit of each fitted
            state is over the larger of its sigma and :data:`SIGMA_FLOOR`.
        window_steps: control steps per window.
        forgetting: factor [-] on the older windows' misfits per new window (1 = never forget).
        substeps: RK4 steps per control step.
        scale_range: the estimate is clipped to this range [-].
    """

    def __init__(self, vehicle: Vehicle, surface: Surface, step_s: float, noise_sigma: np.ndarray,
                 window_steps: int = 10, forgetting: float = 0.98, substeps: int = 2,
                 scale_range: tuple[float, float] = (0.7, 1.3)):
        if window_steps < 1:
            raise PlannerError(f"friction: window_steps must be >= 1, got {window_steps}")
        if not 0.0 < forgetting <= 1.0:
            raise PlannerError(f"friction: forgetting must be in (0, 1], got {forgetting}")
        self.window_steps = int(window_steps)
        self.forgetting = float(forgetting)
        self.scale_range = (float(scale_range[0]), float(scale_range[1]))
        self.nominal_D = float(surface.D)
        f = _window_function(vehicle, surface, float(step_s), self.window_steps, int(substeps))
        self._trials = f.map(len(SCALES))
        self._c = np.asarray(SCALES, dtype=float)
        sigma = np.asarray(noise_sigma, dtype=float)[list(FIT_STATES)]
        self._inv_sigma = 1.0 / np.maximum(sigma, np.asarray(SIGMA_FLOOR))
        self._sums = np.zeros(len(SCALES))
        self._windows = 0
        self._z: list[np.ndarray] = []
        self._a: list[np.ndarray] = []
        self._x0: list[np.ndarray] = []
        #: Wall time of each window's fit [ms].
        self.fit_ms: list[float] = []

    def push(self, measured: np.ndarray, applied: np.ndarray, start: np.ndarray | None = None) -> None:
        """One control step's sample: the measured state (6,) and the applied
        inputs (2,) at the same instant, and the state (6,) to integrate
        from when this sample starts a window (default the measured one; the
        executor gives its filtered estimate, whose noise is smaller). A
        window is fitted each time ``window_steps`` steps have come in; its
        last sample starts the next."""
        self._z.append(np.asarray(measured, dtype=float).copy())
        self._a.append(np.asarray(applied, dtype=float).copy())
        self._x0.append(self._z[-1] if start is None else np.asarray(start, dtype=float).copy())
        if len(self._z) > self.window_steps:
            t0 = time.perf_counter()
            self._fit_window(self._x0[0], np.asarray(self._z), np.asarray(self._a))
            self.fit_ms.append(1e3 * (time.perf_counter() - t0))
            self._z, self._a, self._x0 = self._z[-1:], self._a[-1:], self._x0[-1:]

    def _fit_window(self, x0: np.ndarray, Z: np.ndarray, A: np.ndarray) -> None:
        """Add one window's misfit per trial. The start is measured too, so
        it is fitted with each trial: the misfit is the least of
        ``|r + J d|^2 + |d / sigma|^2`` over a start correction ``d``
        (``r`` the weighted misfits from the measured start, ``J`` their
        derivatives by the start), linear in ``d``; from the raw start
        alone the noise biased the estimate (by -0.02 to -0.04 in a steady
        drift)."""
        n, H, fit, m = len(SCALES), self.window_steps, list(FIT_STATES), len(FIT_STATES)
        A = np.column_stack([A, Z[:, StateIndex.R]])                      # inputs and the measured yaw rate
        Y, J = self._trials(np.repeat(x0[fit][:, None], n, axis=1), np.tile(A.T, (1, n)), self._c)
        Y, J = np.asarray(Y), np.asarray(J)
        if not (np.all(np.isfinite(Y)) and np.all(np.isfinite(J))):
            return
        meas = Z[1:, fit].T                                               # (fitted state, step)
        w = np.tile(self._inv_sigma, H)                                   # weights of vec(Y)
        prior = self._inv_sigma ** 2
        sums = np.empty(n)
        for i in range(n):
            r = w * (Y[:, i * H:(i + 1) * H] - meas).ravel(order="F")
            Jw = w[:, None] * J[:, m * i:m * (i + 1)]
            M = Jw.T @ Jw + np.diag(prior)
            d = -np.linalg.solve(M, Jw.T @ r)
            e = r + Jw @ d
            sums[i] = e @ e + d @ (prior * d) + np.linalg.slogdet(M)[1]
        self._sums = self.forgetting * self._sums + sums
        self._windows += 1

    def estimate(self) -> FrictionEstimate:
        """The estimate so far: the minimum of the parabola through the
        smallest trial misfit sum and its two neighbours (clipped to
        ``scale_range``) and its standard deviation ``1 / sqrt(a)``, ``a``
        the parabola's leading coefficient (half its curvature: the sums
        are squared misfits over sigma, so half of them is a negative
        log-likelihood). Unknown (scale 1, std inf) before any window or
        when the parabola is not convex."""
        if self._windows == 0:
            return FrictionEstimate(1.0, math.inf, 0)
        j = int(np.clip(np.argmin(self._sums), 1, len(SCALES) - 2))
        a, b, _ = np.polyfit(self._c[j - 1:j + 2], self._sums[j - 1:j + 2], 2)
        if not a > 0.0:
            return FrictionEstimate(1.0, math.inf, self._windows)
        lo, hi = self.scale_range
        return FrictionEstimate(float(np.clip(-b / (2.0 * a), lo, hi)), float(1.0 / math.sqrt(a)),
                                self._windows)


class FrictionAdaptingPlanner:
    """A planner (:class:`planner.drive.PlannerLike`) that plans on the
    surface of the executor's friction estimate.

    Args:
        make_planner: builds the planner for a surface (its ESM included).
        executor: the closed loop's executor: it has a ``friction``
            (:class:`FrictionEstimator`), ``set_model_surface(surface, switch)``
            and ``model_switches``, where each switch is recorded.
        surface: the nominal surface (scale 1).
        scale_step: the planning surfaces' D scales are multiples of this [-].
        switch_threshold: plan on a new scale only when the estimate is
            further than this [-] from the current one.
        std_max: ... and its standard deviation is at most this [-].
        switch_sigmas: ... and it is further than this many standard
            deviations from the current scale [-] (0: no such rule).
        plan_sigmas: the scale planned on is the multiple of ``scale_step``
            nearest to the estimate less this many standard deviations [-]
            (0: nearest to the estimate): over-estimating the grip is the
            dangerous side.
    """

    def __init__(self, make_planner: Callable[[Surface], object], executor, surface: Surface,
                 scale_step: float, switch_threshold: float, std_max: float, switch_sigmas: float = 0.0,
                 plan_sigmas: float = 0.0):
        self._make = make_planner
        self.executor = executor
        self.surface = surface
        self.scale_step, self.switch_threshold, self.std_max = float(scale_step), float(switch_threshold), float(std_max)
        self.switch_sigmas, self.plan_sigmas = float(switch_sigmas), float(plan_sigmas)
        self.scale = 1.0
        self._planners = {1.0: make_planner(surface)}
        self.current = self._planners[1.0]

    @property
    def switches(self) -> list[FrictionSwitch]:
        """The surface switches so far (the executor's record of them)."""
        return self.executor.model_switches

    @property
    def road(self):
        return self.current.road

    @property
    def config(self):
        return self.current.config

    @property
    def vehicle(self):
        return self.current.vehicle

    def target_scale(self, est: FrictionEstimate) -> float:
        """The scale to plan on, given the estimate ``est``: the current one
        unless ``est`` is confident and far enough (beyond the threshold and
        beyond ``switch_sigmas`` standard deviations), else the multiple of
        ``scale_step`` nearest to it less ``plan_sigmas`` deviations."""
        gap = abs(est.scale - self.scale)
        if est.std > self.std_max or gap <= self.switch_threshold or gap <= self.switch_sigmas * est.std:
            return self.scale
        return round(round((est.scale - self.plan_sigmas * est.std) / self.scale_step) * self.scale_step, 6)

    def plan(self, state, t0_s: float = 0.0, s_ref_m: float | None = None, keep_tree: bool = False,
             realtime: bool = True, **deadline):
        est = self.executor.friction.estimate()
        log.debug("t = %.2f s: grip estimate D x %.3f (std %.3f, %d windows)", t0_s, est.scale, est.std, est.windows)
        scale = self.target_scale(est)
        if scale != self.scale:
            t0 = time.perf_counter()
            surface = scaled_surface(self.surface, scale)
            built = scale not in self._planners
            if built:
                self._planners[scale] = self._make(surface)
            build_s = time.perf_counter() - t0
            switch = FrictionSwitch(float(t0_s), scale, est.scale, est.std, build_s if built else 0.0)
            self.executor.set_model_surface(surface, switch)
            log.info("t = %.2f s: grip estimate D x %.3f (std %.3f); planning on D x %.2f (%s in %.1f s)",
                     t0_s, est.scale, est.std, scale, "built" if built else "reused", build_s)
            self.scale, self.current = scale, self._planners[scale]
        return self.current.plan(state, t0_s=t0_s, s_ref_m=s_ref_m, keep_tree=keep_tree, realtime=realtime,
                                 **deadline)

    def recovery_plan(self, state, t0_s: float = 0.0, s_ref_m: float | None = None):
        """The current planner's :meth:`planner.search.Planner.recovery_plan`."""
        return self.current.recovery_plan(state, t0_s=t0_s, s_ref_m=s_ref_m)

    def alternative(self, fault_sample: int, max_expansions: int, deadline: float = float("inf")):
        """The current planner's :meth:`planner.search.Planner.alternative`
        (the last plan came from it)."""
        return self.current.alternative(fault_sample, max_expansions, deadline)


__all__ = ["FIT_STATES", "FrictionAdaptingPlanner", "FrictionEstimate", "FrictionEstimator", "FrictionSwitch",
           "SCALES", "SIGMA_FLOOR", "scaled_surface"]
