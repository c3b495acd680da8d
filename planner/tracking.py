"""Closed loop: a tracking controller drives the true plant along the plan.

The controller (:class:`TrackingController`) is a time-varying LQR along the
committed reference, at the planner's output step (``timing.integration_step_s``,
0.02 s: 50 Hz), with the plan's own inputs as its feedforward. Its model is
the nominal car (the planner's vehicle and surface) discretised by RK4, with
the state augmented by what the plant's actuators hold:

    z = (x, y, psi, v, beta, r,  a_delta, a_lam,  c_{k-d}, ..., c_{k-1})

``a`` the applied inputs (the output of the first-order lags) and the last
``d`` commands still travelling through the dead time. The control is the
command ``c_k``. The model's actuator is the plant's without its rate limit:
over one step the lag moves ``a`` by ``alpha (w - a)``, ``alpha = 1 -
exp(-dt / tau)``, toward the command ``w`` that reaches it (``c_{k-d}``), and
the car sees the lag's mean over the step, ``a + alpha_mean (w - a)``.

*Feedforward.* The reference's applied inputs are the plan's inputs at the
samples; the commands that make the lag pass through them are
``w_k = u_k + (u_{k+1} - u_k) / alpha`` (the lag inverted), issued ``d``
steps early, and clipped to the input box. With no lag and no dead time this
is the plan's input itself.

*Cost.* The Riccati cost weighs the errors in the reference's path frame
(the direction of its velocity, ``psi + beta``): lateral, heading, speed,
side-slip and yaw-rate errors firmly, the error along the path weakly (a car
that runs a little behind its reference in time is fine), the actuator
states lightly and the commands' deviation from the feedforward
(:class:`TrackingWeights`, Bryson scales). The backward recursion runs once
per committed reference, over all its samples, on the Jacobians of every
step (one mapped CasADi call).

*Why an LQR.* The reference is a full state-and-input trajectory at 50 Hz,
so a time-varying LQR on the model's own Jacobians is the natural tracker:
it couples steering and rear slip (in a drift the slip steers the car as
much as the front wheel does), it knows the lags and the dead time through
the augmented state, and all its cost is paid once per plan (the backward
recursion), leaving a matrix-vector product per control step. An MPC would
handle the input bounds and the rate limit properly, at a solve per step.

*The loop* (:class:`TrackingExecutor`). The plant
(:class:`planner.plant.PlantSimulator`) integrates the TRUE car
(:attr:`planner.plant.Plant.vehicle`, ``.surface``) with RK4 at a fine step,
with the actuators solved exactly (:func:`planner.plant.actuator_response`:
the lags, the steering rate limit, the dead time as a buffer of commands).
The controller sees the measured state: the true state plus Gaussian noise
from ``numpy.random.default_rng(noise_seed)``. It knows its own commands and
follows the actuators with the same exact response (the applied inputs are
not measured), and, when the measurements are noisy, filters them with a
Kalman filter on the nominal model (:class:`EstimatorNoise`): the side-slip
noise alone (0.5 deg) would otherwise misplace the velocity's direction and
so each new plan's root by about 0.1 m over T_plan.

*The state ahead for the next plan* (:meth:`TrackingExecutor.predict`): the
estimate propagated with the nominal model over T_plan, by default with the
controller in the loop (as the car will be driven); ``prediction="open_loop"``
feeds the committed reference's inputs open loop instead. Open loop, an
error at the start grows through the drift dynamics: on the U-turn, with
perfect actuators, the new roots then missed the car by up to 0.5 m and
0.2 rad; with the lagged plant the lap took 12.29 s with 0.84 m of lateral
error RMS, against 11.07 s and 0.026 m with the closed-loop prediction.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections import deque
from typing import Any, Callable

import casadi as ca
import numpy as np

from esm.common.compiled import compiled_function
from esm.common.memo import BuiltFunctions
from esm.model import InputIndex, StateIndex, casadi_state_derivative
from esm.params import Surface, Vehicle
from esm.simulate import rk4_step
from planner.errors import PlannerError
from planner.plant import (Plant, PlantSimulator, actuator_response, dead_time_steps, plant_step_function,
                           through_dead_time)

log = logging.getLogger(__name__)

#: The controller's Jacobian functions built in this process, by car, surface, step and actuators.
_BUILT = BuiltFunctions(maxsize=8)

N_STATES = len(StateIndex)
N_INPUTS = len(InputIndex)
MODEL_SUBSTEPS = 2
"""RK4 steps of the controller's model per control step."""
PREDICTIONS = ("closed_loop", "open_loop")
"""How the state ahead is predicted for the next plan (:meth:`TrackingExecutor.predict`)."""


@dataclasses.dataclass(frozen=True)
class TrackingWeights:
    """Bryson scales of the LQR cost: an error of this size costs 1 (the
    weight is ``1 / scale^2``). Errors are in the reference's path frame.
    The state scales are twice their first values: on references that the
    model reproduces (realised plans of full-reference primitives), the
    softer gains lost no plan to a realisation that spun, where the first
    ones amplified small errors in 24 m/s drift flips (measured under
    ``lagged``: mixed_circuit, Norisring and sbmp_circuit with 0 failed
    cycles, against 1, 1 and 0 with a no_plan on Norisring).

    Attributes:
        along_m: position error along the path [m] (weak: a lag in time is fine).
        lateral_m: position error across the path [m].
        heading_rad: yaw angle error [rad].
        speed_mps: speed error [m/s].
        beta_rad: side-slip error [rad].
        yaw_rate_radps: yaw-rate error [rad/s].
        applied_delta_rad: applied steering's deviation from the plan's [rad].
        applied_lam: applied rear slip's deviation from the plan's [-].
        command_delta_rad: steering command's deviation from the feedforward [rad].
        command_lam: rear-slip command's deviation from the feedforward [-].
        terminal_scale: the last sample's weights are this many times the others [-].
    """

    along_m: float = 4.0
    lateral_m: float = 0.1
    heading_rad: float = 0.04
    speed_mps: float = 0.6
    beta_rad: float = 0.04
    yaw_rate_radps: float = 0.1
    applied_delta_rad: float = 0.5
    applied_lam: float = 1.0
    command_delta_rad: float = 0.05
    command_lam: float = 0.1
    terminal_scale: float = 10.0


@dataclasses.dataclass(frozen=True)
class TrackingGains:
    """The LQR of one committed reference (N samples).

    Attributes:
        t_s: (N,) sample times [s].
        z_ref: (N, nz) reference augmented states (module docstring).
        c_ff: (N, 2) feedforward commands (:class:`esm.model.InputIndex`).
        K: (N, 2, nz) feedback gains: ``c = c_ff - K (z - z_ref)``.
        A_x: (N, 6, 6) the car's block of the one-step Jacobians (for the state estimator).
        riccati_ms: wall time of the Jacobians and the recursion [ms].
    """

    t_s: np.ndarray
    z_ref: np.ndarray
    c_ff: np.ndarray
    K: np.ndarray
    A_x: np.ndarray
    riccati_ms: float


def wrap_angle(a):
    """Angle(s) [rad] wrapped into [-pi, pi)."""
    return np.mod(np.asarray(a) + math.pi, 2.0 * math.pi) - math.pi


def path_frame_errors(states: np.ndarray, ref_states: np.ndarray) -> dict[str, np.ndarray]:
    """Errors of ``states`` (n, 6) against ``ref_states`` (n, 6) in each
    reference sample's path frame (its velocity direction ``psi + beta``):
    ``along_m``, ``lateral_m`` (positive left), ``heading_rad``, ``speed_mps``,
    ``beta_rad``, ``yaw_rate_radps``, each (n,)."""
    S = StateIndex
    chi = ref_states[:, S.PSI] + ref_states[:, S.BETA]
    dx, dy = states[:, S.X] - ref_states[:, S.X], states[:, S.Y] - ref_states[:, S.Y]
    c, s = np.cos(chi), np.sin(chi)
    return {"along_m": c * dx + s * dy, "lateral_m": -s * dx + c * dy,
            "heading_rad": wrap_angle(states[:, S.PSI] - ref_states[:, S.PSI]),
            "speed_mps": states[:, S.V] - ref_states[:, S.V],
            "beta_rad": states[:, S.BETA] - ref_states[:, S.BETA],
            "yaw_rate_radps": states[:, S.R] - ref_states[:, S.R]}


def casadi_actuator_response(a0: Any, target: Any, t_s: np.ndarray, tau_s: np.ndarray,
                             rate_max: np.ndarray) -> Any:
    """:func:`planner.plant.actuator_response` in CasADi: the applied inputs
    (2 x len(t_s)) at the times ``t_s`` [s] (numbers) after the command
    ``target`` (2, symbolic) started to act on actuators at ``a0`` (2,
    symbolic); ``tau_s`` [s] and ``rate_max`` [1/s] are numbers per input."""
    rows = []
    for i in range(N_INPUTS):
        tau, rate = float(tau_s[i]), float(rate_max[i])
        gap = target[i] - a0[i]
        sign, size = ca.sign(gap), ca.fabs(gap)
        finite = math.isfinite(rate)
        knee = rate * tau if finite else math.inf
        t_ramp = ca.if_else(size > knee, (size - knee) / rate, 0.0) if finite else 0.0
        free_gap = ca.fmin(size, knee) if finite else size
        cols = []
        for t in np.asarray(t_s, dtype=float):
            ramp = a0[i] + sign * (ca.fmin(rate * t, size) if finite else size)
            decay = ca.exp(-ca.fmax(t - t_ramp, 0.0) / tau) if tau > 0 else 0.0
            lagged = target[i] - sign * free_gap * decay
            out = ca.if_else(t < t_ramp, ramp, lagged) if finite else lagged
            cols.append(ca.if_else(size == 0.0, a0[i], out))
        rows.append(ca.horzcat(*cols))
    return ca.vertcat(*rows)


def _lag_factors(tau_s: np.ndarray, step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Per input: the share of the gap a first-order lag closes over one
    step (``alpha``) and its mean share over the step (``alpha_mean``); both
    1 without a lag."""
    tau = np.asarray(tau_s, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(tau > 0, step_s / np.where(tau > 0, tau, 1.0), math.inf)
        alpha = np.where(tau > 0, -np.expm1(-ratio), 1.0)
        mean = np.where(tau > 0, 1.0 - alpha / ratio, 1.0)
    return alpha, mean


class TrackingController:
    """Time-varying LQR along a committed reference (module docstring).

    Args:
        vehicle, surface: the controller's (nominal) model: the planner's car.
        plant: the plant's actuator and dead-time data (known to the
            controller; its vehicle and surface are not).
        step_s: control step [s] (the reference's sample step).
        weights: the cost's scales.
        compiled: evaluate the step Jacobians with the function compiled
            to C (:func:`esm.common.compiled.compiled_function`, from its
            disk cache after the first build): the same arithmetic, so the
            same gains bit for bit, about ten times faster. Without a C
            compiler CasADi's virtual machine is used (logged).
    """

    def __init__(self, vehicle: Vehicle, surface: Surface, plant: Plant, step_s: float,
                 weights: TrackingWeights = TrackingWeights(), compiled: bool = False):
        self.vehicle, self.surface, self.plant, self.step_s = vehicle, surface, plant, float(step_s)
        self.weights = weights
        self.delay = dead_time_steps(plant, self.step_s)
        self.alpha, self.alpha_mean = _lag_factors(plant.tau_s, self.step_s)
        self.nz = N_STATES + N_INPUTS * (1 + self.delay)
        U = InputIndex
        self.u_lo, self.u_hi = np.empty(N_INPUTS), np.empty(N_INPUTS)
        self.u_lo[U.DELTA], self.u_lo[U.LAM] = -vehicle.delta_max_rad, vehicle.lam_min
        self.u_hi[U.DELTA], self.u_hi[U.LAM] = vehicle.delta_max_rad, vehicle.lam_max
        # Built once per car, surface, step and actuator numbers in a process (esm.common.memo).
        key = (vehicle, surface, self.step_s, self.delay, tuple(np.ravel(self.alpha).tolist()),
               tuple(np.ravel(self.alpha_mean).tolist()))
        self._jacobians = _BUILT.get(key, self._jacobian_function)
        if compiled:
            self._jacobians = compiled_function(self._jacobians).function
        self._mapped: dict[int, ca.Function] = {}
        w, S = weights, StateIndex
        self._q_along, self._q_lateral = w.along_m ** -2.0, w.lateral_m ** -2.0
        self._q_states = {S.PSI: w.heading_rad ** -2.0, S.V: w.speed_mps ** -2.0, S.BETA: w.beta_rad ** -2.0,
                          S.R: w.yaw_rate_radps ** -2.0}
        self._q_applied = {U.DELTA: w.applied_delta_rad ** -2.0, U.LAM: w.applied_lam ** -2.0}
        self._R = np.zeros((N_INPUTS, N_INPUTS))
        self._R[U.DELTA, U.DELTA], self._R[U.LAM, U.LAM] = w.command_delta_rad ** -2.0, w.command_lam ** -2.0

    # ------------------------------------------------------------- the model
    def _jacobian_function(self) -> ca.Function:
        """``(z, c) -> (A, B)``: the Jacobians of the augmented one-step model."""
        z = ca.SX.sym("z", self.nz)
        c = ca.SX.sym("c", N_INPUTS)
        x, a = z[:N_STATES], z[N_STATES:N_STATES + N_INPUTS]
        buf = z[N_STATES + N_INPUTS:]
        w = buf[:N_INPUTS] if self.delay else c
        alpha, mean = ca.DM(self.alpha), ca.DM(self.alpha_mean)
        u = a + mean * (w - a)
        h = self.step_s / MODEL_SUBSTEPS
        for _ in range(MODEL_SUBSTEPS):
            x = rk4_step(lambda t, xs: casadi_state_derivative(self.vehicle, self.surface, xs, u), 0.0, x, h)
        parts = [x, a + alpha * (w - a)]
        if self.delay:
            parts += [buf[N_INPUTS:], c]
        z1 = ca.vertcat(*parts)
        return ca.Function("tracking_jacobians", [z, c], [ca.jacobian(z1, z), ca.jacobian(z1, c)])

    def _mapped_jacobians(self, n: int) -> ca.Function:
        if n not in self._mapped:
            self._mapped = {n: self._jacobians.map(n)}      # plans mostly keep one length
        return self._mapped[n]

    def reference(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The feedforward commands (N, 2) and the commands reaching the
        actuators (N, 2) that make the lags pass through the plan's
        ``inputs`` (N, 2) at the samples, clipped to the input box."""
        u = np.asarray(inputs, dtype=float)
        nxt = np.concatenate([u[1:], u[-1:]])
        w = np.clip(u + (nxt - u) / self.alpha, self.u_lo, self.u_hi)
        d = self.delay
        c_ff = np.concatenate([w[d:], np.repeat(w[-1:], d, axis=0)]) if d else w
        return c_ff, w

    def design(self, t_s: np.ndarray, states: np.ndarray, inputs: np.ndarray) -> TrackingGains:
        """The LQR of a reference: times (N,), states (N, 6), inputs (N, 2)."""
        t0 = time.perf_counter()
        S = StateIndex
        n = len(t_s)
        c_ff, w = self.reference(inputs)
        d = self.delay
        z_ref = np.empty((n, self.nz))
        z_ref[:, :N_STATES] = states
        z_ref[:, N_STATES:N_STATES + N_INPUTS] = inputs
        for j in range(d):          # buffer slot j holds the command that acts j steps later
            z_ref[:, N_STATES + N_INPUTS * (1 + j):N_STATES + N_INPUTS * (2 + j)] = \
                np.concatenate([w[j:], np.repeat(w[-1:], j, axis=0)])
        A_all, B_all = self._mapped_jacobians(n)(z_ref.T, c_ff.T)
        A = np.asarray(A_all).reshape(self.nz, n, self.nz).transpose(1, 0, 2)
        B = np.asarray(B_all).reshape(self.nz, n, N_INPUTS).transpose(1, 0, 2)
        # Q_k in the reference's path frame: rotate the position block by chi = psi + beta.
        chi = states[:, S.PSI] + states[:, S.BETA]
        c, s = np.cos(chi), np.sin(chi)
        q_al, q_lat = self._q_along, self._q_lateral
        Q = np.zeros((n, self.nz, self.nz))
        Q[:, S.X, S.X] = q_al * c * c + q_lat * s * s
        Q[:, S.Y, S.Y] = q_al * s * s + q_lat * c * c
        Q[:, S.X, S.Y] = Q[:, S.Y, S.X] = (q_al - q_lat) * c * s
        for idx, q in self._q_states.items():
            Q[:, idx, idx] = q
        for j, q in self._q_applied.items():          # the applied inputs follow the car's states in z
            Q[:, N_STATES + j, N_STATES + j] = q
        K = np.zeros((n, N_INPUTS, self.nz))
        P = self.weights.terminal_scale * Q[-1]
        R = self._R
        for k in range(n - 1, -1, -1):
            Ak, Bk = A[k], B[k]
            PB = P @ Bk
            G = R + Bk.T @ PB
            Kk = np.linalg.solve(G, PB.T @ Ak)
            K[k] = Kk
            P = Q[k] + Ak.T @ P @ (Ak - Bk @ Kk)
            P = 0.5 * (P + P.T)
        return TrackingGains(np.asarray(t_s, dtype=float), z_ref, c_ff, K, A[:, :N_STATES, :N_STATES].copy(),
                             1e3 * (time.perf_counter() - t0))

    def command(self, gains: TrackingGains, k: int, z: np.ndarray) -> tuple[np.ndarray, bool]:
        """The command at sample ``k`` for the (measured) augmented state
        ``z``, saturated to the input box, and whether it was saturated."""
        e = z - gains.z_ref[k]
        e[StateIndex.PSI] = wrap_angle(e[StateIndex.PSI])
        c = gains.c_ff[k] - gains.K[k] @ e
        sat = np.clip(c, self.u_lo, self.u_hi)
        return sat, bool(np.any(sat != c))


@dataclasses.dataclass(frozen=True)
class EstimatorNoise:
    """Process noise of the state estimator: the standard deviation of what
    the nominal model misses over one control step, per state (the
    measurement noise is the plant's ``noise_sigma``, known to the
    controller). Larger values trust the measurements more.

    The defaults are 0.3 x the first ones (0.01 m, 0.002 rad, 0.02 m/s,
    0.004 rad, 0.01 rad/s). With those the filter followed the measurements
    so closely that the LQR's high gains turned the noise into steering:
    measured under ``lagged`` on Oschersleben, the car ended a primitive up
    to 0.14 m (median 0.02 m) off its reference, against 0.05 m (0.013 m)
    with these, and without noise the error is 0.003 m.

    Attributes:
        x_m: position x [m].
        y_m: position y [m].
        psi_rad: yaw angle [rad].
        v_mps: speed [m/s].
        beta_rad: side-slip [rad].
        yaw_rate_radps: yaw rate [rad/s].
    """

    x_m: float = 0.003
    y_m: float = 0.003
    psi_rad: float = 0.0006
    v_mps: float = 0.006
    beta_rad: float = 0.0012
    yaw_rate_radps: float = 0.003

    def variances(self) -> np.ndarray:
        """(6,) the variances, ordered as :class:`esm.model.StateIndex`."""
        return np.array([self.x_m, self.y_m, self.psi_rad, self.v_mps, self.beta_rad, self.yaw_rate_radps]) ** 2


@dataclasses.dataclass
class _ExecLog:
    """What the executor measured about itself (lists of floats)."""

    step_ms: list[float] = dataclasses.field(default_factory=list)
    saturated: list[bool] = dataclasses.field(default_factory=list)
    riccati_ms: list[float] = dataclasses.field(default_factory=list)


class TrackingExecutor:
    """A :class:`planner.drive.ClosedLoopExecutor`: drives the true plant
    (:class:`planner.plant.PlantSimulator`) along each committed reference
    with a :class:`TrackingController`.

    The drive tells it every committed reference (:meth:`commit`) and asks
    it to drive one segment at a time (:meth:`execute`); the plant (the true
    car, the actuators, the dead-time buffer, the noise generator) and the
    controller's memory persist across segments and plans. The control step
    at a sample: measure (true state plus noise), compute the command of
    that sample, issue it to the plant; the command leaving the dead-time
    buffer then acts on the actuators until the next sample, while the true
    car is integrated.

    Args:
        plant: the plant (its vehicle and surface are the truth).
        vehicle, surface: the nominal model (the planner's car), for the controller.
        step_s: control step [s] = the reference's sample step.
        start_states: (6,) the true state at the start.
        start_inputs: (2,) the applied inputs at the start (the actuators
            and the dead-time buffer start there).
        weights: the LQR's cost scales.
        prediction: how :meth:`predict` propagates the state for the next
            plan's root: ``"closed_loop"`` or ``"open_loop"``.
        estimator: process noise of the state estimator, or None to use the
            raw measurements. The estimator is a Kalman filter on the
            nominal model (the prediction is the model's, the covariance is
            propagated with the committed reference's Jacobians); with
            noise-free measurements it is off (the estimate is the measurement).
        stress_friction_share: :meth:`realise` also drives each plan on the
            nominal car with the tyres' peak friction D this share [-] lower
            and higher (0, the default: only on the nominal car; the drive
            takes ``closed_loop.stress_friction_share``).
        stress_inertia_share: :meth:`realise` also drives each plan on the
            nominal car with its yaw inertia this share [-] lower and higher
            (0, the default: not; the drive takes
            ``closed_loop.stress_inertia_share``): a plan that flicks the
            car out of a drift only at the model's exact yaw response.
        friction: a :class:`planner.friction.FrictionEstimator` fed with
            every control step's measured state and applied inputs (the
            steering angle and rear slip sensors), or None (the default).
        compiled: the CasADi functions of the LQR design (the step
            Jacobians) and of :meth:`realise` (the closed-loop step of each
            car) compiled to C, each time the model's surface is set (from
            the disk cache after the first build): the same arithmetic, so
            the same gains and realisations bit for bit, faster (False, the
            default: CasADi's virtual machine).

    The "nominal car" above is the controller's model. It starts as
    ``vehicle`` on ``surface``; :meth:`set_model_surface` changes its
    surface (the planner then plans on that surface too).
    """

    def __init__(self, plant: Plant, vehicle: Vehicle, surface: Surface, step_s: float,
                 start_states: np.ndarray, start_inputs: np.ndarray,
                 weights: TrackingWeights = TrackingWeights(), prediction: str = "closed_loop",
                 estimator: EstimatorNoise | None = EstimatorNoise(), stress_friction_share: float = 0.0,
                 friction=None, compiled: bool = False, stress_inertia_share: float = 0.0):
        if prediction not in PREDICTIONS:
            raise PlannerError(f"tracking: prediction is {prediction!r}; allowed: {', '.join(PREDICTIONS)}")
        if not 0.0 <= stress_friction_share < 1.0:
            raise PlannerError(f"tracking: stress_friction_share is {stress_friction_share}; allowed: [0, 1)")
        if not 0.0 <= stress_inertia_share < 1.0:
            raise PlannerError(f"tracking: stress_inertia_share is {stress_inertia_share}; allowed: [0, 1)")
        #: Relative changes of the peak friction D of the cars a plan is also
        #: realised on (:meth:`realise`): ``(-share, +share)``, or none.
        self.stress_friction = ((-stress_friction_share, stress_friction_share) if stress_friction_share > 0 else ())
        #: Relative changes of the yaw inertia of the cars a plan is also
        #: realised on (after the friction ones): ``(-share, +share)``, or none.
        self.stress_inertia = ((-stress_inertia_share, stress_inertia_share) if stress_inertia_share > 0 else ())
        self.prediction = prediction
        self.plant = plant
        self.step_s = float(step_s)
        self.vehicle, self.weights = vehicle, weights
        self.model_switches: list = []
        self.compiled = bool(compiled)
        self.sim = PlantSimulator(plant, self.step_s, start_states, start_inputs)
        self._model_t = 0.5 * (self.step_s / MODEL_SUBSTEPS) * np.arange(2 * MODEL_SUBSTEPS + 1)
        self.set_model_surface(surface)
        # the controller's memory: its estimate of the applied inputs, its commands in the dead time
        self.a_est = np.asarray(start_inputs, dtype=float).copy()
        self.pending: deque[np.ndarray] = deque(self.a_est.copy() for _ in range(self.controller.delay))
        self.acting: np.ndarray | None = None     # command acting from the current sample (None before the first)
        self.measured = self.sim.measure()
        self._V = plant.noise_sigma.as_array() ** 2
        self._W = np.diag(estimator.variances()) if estimator is not None else None
        self.filtering = estimator is not None and bool(np.any(self._V > 0))
        self.x_hat = self.measured.copy()         # the controller's estimate of the true state
        self.P = np.diag(self._V)                 # its covariance
        self.gains: TrackingGains | None = None
        self.k_now = 0                            # committed-reference sample of the last control step
        self.t_now = 0.0                          # its time [s]
        self._carry_ms = 0.0                      # controller time spent since the last control step [ms]
        self.commands = np.zeros((0, N_INPUTS))   # commands at the last segment's samples
        self.log = _ExecLog()
        self.friction = friction
        if friction is not None:
            friction.push(self.measured, self.sim.a)

    def set_model_surface(self, surface: Surface, switch=None) -> None:
        """Make ``surface`` the controller's model surface: its LQR designs
        (from the next :meth:`commit` on; the committed reference's gains
        stay), its state estimate's prediction, :meth:`predict` and
        :meth:`realise` (the stressed cars scale this surface's D).
        ``switch``: the record of the change (kept in :meth:`friction_summary`)."""
        if switch is not None:
            self.model_switches.append(switch)
        self.surface = surface
        self.controller = TrackingController(self.vehicle, surface, self.plant, self.step_s, self.weights,
                                             compiled=self.compiled)
        self._nominal_step = plant_step_function(self.vehicle, surface, self.step_s, MODEL_SUBSTEPS)
        veh = self.vehicle
        stressed_cars = ([(veh, dataclasses.replace(surface, D=surface.D * (1.0 + f))) for f in self.stress_friction]
                         + [(dataclasses.replace(veh, yaw_inertia_kgm2=veh.yaw_inertia_kgm2 * (1.0 + f)), surface)
                            for f in self.stress_inertia])
        self._stress_steps = tuple(plant_step_function(v, s, self.step_s, MODEL_SUBSTEPS) for v, s in stressed_cars)
        # the closed-loop step of each car (0 nominal, then the stressed ones), compiled here, never in a cycle
        loop_steps = [self._closed_loop_step(step) for step in (self._nominal_step, *self._stress_steps)]
        if self.compiled:
            loop_steps = [compiled_function(f).function for f in loop_steps]
        self._loop_steps = tuple(loop_steps)
        self._rollouts: dict[tuple[int, int], ca.Function] = {}

    # --------------------------------------------------------------- helpers
    def _index(self, t: float) -> int:
        g = self.gains
        k = int(np.searchsorted(g.t_s, t - 0.5 * self.step_s))
        if k >= len(g.t_s) or abs(g.t_s[k] - t) > 1e-6:
            raise PlannerError(f"tracking: no committed reference sample at t = {t:.3f} s")
        return k

    def _control(self, k: int) -> np.ndarray:
        """The control step at committed-reference sample ``k``: compute the
        command from the measurement, issue it; return it."""
        t0 = time.perf_counter()
        self._correct()
        z = np.concatenate([self.x_hat, self.a_est, *self.pending])
        c, sat = self.controller.command(self.gains, k, z)
        self.acting = through_dead_time(self.pending, c)
        self.log.step_ms.append(1e3 * (time.perf_counter() - t0) + self._carry_ms)
        self._carry_ms = 0.0
        self.log.saturated.append(sat)
        self.k_now, self.t_now = k, float(self.gains.t_s[k])
        self.sim.issue(c)
        return c

    def _follow_actuators(self) -> None:
        """One step on in the controller's memory: the applied inputs (the
        known actuator response to the command acting now) and, when
        filtering, the state estimate's prediction by the nominal model."""
        t0 = time.perf_counter()
        U = actuator_response(self.a_est, self.acting, self._model_t, self.sim.tau, self.sim.rate)
        if self.filtering:
            A = self.gains.A_x[self.k_now]
            self.x_hat = np.asarray(self._nominal_step(self.x_hat, U.T)).ravel()
            self.P = A @ self.P @ A.T + self._W
        self.a_est = U[-1]
        self._carry_ms = 1e3 * (time.perf_counter() - t0)       # counted with the next control step

    def _correct(self) -> None:
        """The state estimate after the new measurement (Kalman update, the
        whole state measured)."""
        if not self.filtering:
            self.x_hat = self.measured.copy()
            return
        nu = self.measured - self.x_hat
        nu[StateIndex.PSI] = wrap_angle(nu[StateIndex.PSI])
        G = np.linalg.solve((self.P + np.diag(self._V)).T, self.P.T).T       # P (P + V)^-1
        self.x_hat = self.x_hat + G @ nu
        self.P = self.P - G @ self.P
        self.P = 0.5 * (self.P + self.P.T)

    # ------------------------------------------------------------ the protocol
    def commit(self, t_s: np.ndarray, states: np.ndarray, inputs: np.ndarray) -> None:
        """A new committed reference from the current sample on (times (N,),
        states (N, 6), inputs (N, 2)): design its LQR. At the very first
        commit, also issue the command of the current sample (then in
        :attr:`commands`)."""
        self.gains = self.controller.design(t_s, states, inputs)
        self.log.riccati_ms.append(self.gains.riccati_ms)
        if self.acting is None:
            self.commands = self._control(self._index(float(t_s[0])))[None, :]
        else:
            self.k_now = self._index(self.t_now)      # the current sample in the new reference

    def execute(self, t_s: np.ndarray, states: np.ndarray, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Drive the samples at times ``t_s`` (n,) (the reference's states and
        inputs there are those of the committed reference): the true states
        (n, 6) and the applied inputs (n, 2) right after each sample. The
        commands issued at those samples are then in :attr:`commands`."""
        if self.gains is None:
            raise PlannerError("tracking: execute before any reference was committed")
        n = len(t_s)
        xs, us, cs = np.empty((n, N_STATES)), np.empty((n, N_INPUTS)), np.empty((n, N_INPUTS))
        for i, t in enumerate(np.asarray(t_s, dtype=float)):
            xs[i] = self.sim.advance()
            self._follow_actuators()
            self.measured = self.sim.measure()
            cs[i] = self._control(self._index(t))
            if self.friction is not None:
                self.friction.push(self.measured, self.sim.a, self.x_hat)
            us[i] = self.sim.applied()
        self.commands = cs
        return xs, us

    def measured_state(self) -> np.ndarray:
        """(6,) the controller's view of the state at the last sample driven:
        the measurement, filtered by the estimator when it is noisy."""
        return self.x_hat.copy()

    def predict(self, inputs: np.ndarray) -> np.ndarray:
        """(6,) the state at the last sample driven (:meth:`measured_state`), propagated
        ``n = len(inputs)`` steps ahead with the nominal model.

        ``prediction == "open_loop"``: under ``inputs`` (n, 2) (the committed
        reference's), each held over one step. ``"closed_loop"``: with this
        controller in the loop along the committed reference (its commands
        through the known actuators and dead time), as the car will be
        driven; ``inputs`` then only gives ``n``.
        """
        x = self.x_hat.copy()
        cols = len(self._model_t)
        if self.prediction == "open_loop":
            for u in np.asarray(inputs, dtype=float):
                x = np.asarray(self._nominal_step(x, np.repeat(u[:, None], cols, axis=1))).ravel()
            return x
        return self.predict_stretch(len(inputs), 0)[0][0]

    def predict_stretch(self, n_ahead: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The nominal car driven by this controller along the committed
        reference (its known actuators and dead time in the loop) from the
        state at the last sample driven (:meth:`measured_state`): its states
        (n + 1, 6) and applied inputs (n + 1, 2) from the ``n_ahead``-th step
        ahead (the switch) to ``n`` steps after it. Always the closed-loop
        prediction, whatever :attr:`prediction` says: it is how the car will
        come back onto the reference. Past the reference's end the
        controller holds its last sample."""
        x = self.x_hat.copy()
        a = self.a_est.copy()
        xs, us = self._rollout(self.gains, x, a.copy(), deque(self.pending), self.acting, self.k_now, n_ahead + n)
        xs, us = np.vstack([x[None, :], xs]), np.vstack([a[None, :], us])
        return xs[n_ahead:], us[n_ahead:]

    def _rollout(self, gains: TrackingGains, x: np.ndarray, a: np.ndarray, pending: deque, acting: np.ndarray,
                 k0: int, n: int, step=None) -> tuple[np.ndarray, np.ndarray]:
        """``n`` steps of the nominal car under this controller along the
        reference of ``gains``, from the state ``x`` (6,) at its sample ``k0``
        with the applied inputs ``a`` (2,), the commands in the dead time
        ``pending`` (consumed) and the command ``acting`` now: the states
        (n, 6) and the applied inputs (n, 2) after each step. The actuators
        are the plant's known ones (lags, rate limit, dead time); past the
        reference's end the controller holds its last sample. ``step``: the
        car's one-step function (default the nominal car's)."""
        step = self._nominal_step if step is None else step
        n_ref = len(gains.t_s)
        xs, us = np.empty((n, N_STATES)), np.empty((n, N_INPUTS))
        for j in range(n):
            U = actuator_response(a, acting, self._model_t, self.sim.tau, self.sim.rate)
            x = np.asarray(step(x, U.T)).ravel()
            a = U[-1]
            xs[j], us[j] = x, a
            k = min(k0 + j + 1, n_ref - 1)
            c, _ = self.controller.command(gains, k, np.concatenate([x, a, *pending]))
            acting = through_dead_time(pending, c)
        return xs, us

    def _closed_loop_step(self, step: ca.Function) -> ca.Function:
        """CasADi function of one step of :meth:`_rollout` on the car of
        ``step``: ``(x, a, pending, acting, z_ref, c_ff, K) -> (x1, a1,
        pending1, acting1)``, with the dead-time buffer ``pending`` (2 d,
        oldest first), the reference's augmented state ``z_ref`` (nz) and
        feedforward ``c_ff`` (2) of the sample after the step and its gain
        ``K`` (2 nz, column-major)."""
        ctl = self.controller
        d, nz = ctl.delay, ctl.nz
        x = ca.SX.sym("x", N_STATES)
        a = ca.SX.sym("a", N_INPUTS)
        pend = ca.SX.sym("pending", N_INPUTS * d)
        acting = ca.SX.sym("acting", N_INPUTS)
        z_ref = ca.SX.sym("z_ref", nz)
        c_ff = ca.SX.sym("c_ff", N_INPUTS)
        K = ca.SX.sym("K", N_INPUTS * nz)
        U = casadi_actuator_response(a, acting, self._model_t, self.sim.tau, self.sim.rate)
        x1 = step(x, U)
        a1 = U[:, -1]
        e = ca.vertcat(x1, a1, pend) - z_ref
        two_pi = 2.0 * math.pi
        e[StateIndex.PSI] = e[StateIndex.PSI] - two_pi * ca.floor((e[StateIndex.PSI] + math.pi) / two_pi)
        c = ca.fmin(ca.fmax(c_ff - ca.mtimes(ca.reshape(K, N_INPUTS, nz), e), ctl.u_lo), ctl.u_hi)
        if d:
            acting1, pend1 = pend[:N_INPUTS], ca.vertcat(pend[N_INPUTS:], c)
        else:
            acting1, pend1 = c, pend
        return ca.Function("closed_loop_step", [x, a, pend, acting, z_ref, c_ff, K], [x1, a1, pend1, acting1])

    def _rollout_function(self, car: int, n: int) -> ca.Function:
        """:meth:`_closed_loop_step` of car ``car`` (0 nominal, then the
        stressed cars) accumulated over ``n`` steps (cached)."""
        key = (car, n)
        if key not in self._rollouts:
            self._rollouts[key] = self._loop_steps[car].mapaccum("closed_loop_rollout", n, [0, 1, 2, 3],
                                                                 [0, 1, 2, 3])
        return self._rollouts[key]

    def _rollout_casadi(self, gains: TrackingGains, x: np.ndarray, a: np.ndarray, pending: list, acting: np.ndarray,
                        n: int, car: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_rollout` from the reference's first sample (``k0 = 0``)
        in one CasADi call: the same steps, the same answers to rounding."""
        n_ref = len(gains.t_s)
        k = np.minimum(np.arange(1, n + 1), n_ref - 1)
        K = gains.K[k].transpose(0, 2, 1).reshape(n, -1).T           # column-major per step
        pend0 = np.concatenate(pending) if pending else np.zeros(0)
        xs, us, _, _ = self._rollout_function(car, n)(x, a, pend0, acting, gains.z_ref[k].T, gains.c_ff[k].T, K)
        return np.asarray(xs).T, np.asarray(us).T

    def realise(self, t_s: np.ndarray, states: np.ndarray, inputs: np.ndarray,
                nominal_ok: Callable[[np.ndarray], bool] | None = None,
                start: np.ndarray | None = None) -> Realisation:
        """The plan (times (N,), states (N, 6), inputs (N, 2)) as the nominal
        car would drive it under this controller: from the plan's first
        state (or from ``start`` (6,), a car beside the plan's start that the
        controller must first bring onto it), the nominal model with the plant's known actuators (lags, rate
        limit, dead time) and the LQR of the plan in the loop. Its states
        (N, 6) and applied inputs (N, 2) at the samples are a reference that
        the model reproduces (a full reference), unlike a plan whose states
        the primitives' inputs only approximate (the ESM family's are
        0.1-0.2 m off after a primitive). With a ``stress_friction_share``,
        the same controller also drives the plan on the cars whose tyres'
        peak friction is that share lower and higher (the
        :class:`Realisation`'s ``stressed``): a plan only the exact model
        can follow (a flip at 24 m/s on a knife's edge) falls apart there.
        With a ``stress_inertia_share``, so do the cars whose yaw inertia
        is that share lower and higher.
        The stressed cars are not driven when ``nominal_ok``, given the
        nominal car's states (N, 6), returns False (the plan is rejected
        anyway). The cost is one LQR design and N steps per car."""
        gains = self.controller.design(t_s, states, inputs)
        _, w = self.controller.reference(inputs)
        n = len(t_s)
        x = np.asarray(states[0] if start is None else start, dtype=float).copy()
        a = np.asarray(inputs[0], dtype=float).copy()
        delayed = [w[min(j, n - 1)].copy() for j in range(1, self.controller.delay + 1)]
        if n < 2:
            return Realisation(x[None, :], a[None, :], tuple(x[None, :] for _ in self._stress_steps))
        xs, us = self._rollout_casadi(gains, x, a, delayed, w[0], n - 1)
        stressed = []
        nominal = np.vstack([x[None, :], xs])
        skip = nominal_ok is not None and self._stress_steps and not nominal_ok(nominal)
        for car in () if skip else range(1, len(self._stress_steps) + 1):
            xv, _ = self._rollout_casadi(gains, x, a, delayed, w[0], n - 1, car=car)
            stressed.append(np.vstack([x[None, :], xv]))
        return Realisation(nominal, np.vstack([a[None, :], us]), tuple(stressed))

    def friction_summary(self) -> dict | None:
        """The friction estimate (None without an estimator): ``D_scale_estimate``
        and ``D_scale_std`` (D over the nominal D, and its standard
        deviation; None while unknown), ``windows`` fitted and
        ``fit_ms_median``, the median wall time of a window's fit [ms] (it
        runs after the step's command is issued, outside the control
        step's time), ``D_scale_model`` (the controller's
        model surface's D over the nominal) and ``switches``, each model
        change (:class:`planner.friction.FrictionSwitch` as a dict)."""
        if self.friction is None:
            return None
        est = self.friction.estimate()
        return {"D_scale_estimate": est.scale, "D_scale_std": est.std if math.isfinite(est.std) else None,
                "windows": est.windows,
                "fit_ms_median": float(np.median(self.friction.fit_ms)) if self.friction.fit_ms else 0.0,
                "D_scale_model": self.surface.D / self.friction.nominal_D,
                "switches": [dataclasses.asdict(w) for w in self.model_switches]}

    def stats(self) -> dict:
        """Saturation share and timing of the control steps and of the
        Riccati designs (floats), and the friction estimate
        (``friction``: :meth:`friction_summary`)."""
        ms, ric = np.asarray(self.log.step_ms), np.asarray(self.log.riccati_ms)
        return {"friction": self.friction_summary(),
                "saturation_share": float(np.mean(self.log.saturated)) if self.log.saturated else 0.0,
                "control_step_ms_p50": float(np.percentile(ms, 50)) if len(ms) else 0.0,
                "control_step_ms_p99": float(np.percentile(ms, 99)) if len(ms) else 0.0,
                "riccati_ms_median": float(np.median(ric)) if len(ric) else 0.0,
                "riccati_ms_max": float(np.max(ric)) if len(ric) else 0.0}


@dataclasses.dataclass(frozen=True)
class Realisation:
    """A plan as the controller would drive it (:meth:`TrackingExecutor.realise`).

    Attributes:
        states: (N, 6) the nominal car's states at the plan's samples.
        inputs: (N, 2) the inputs its actuators applied.
        stressed: the states (N, 6) of the same drive on each stressed car
            (:attr:`TrackingExecutor.stress_friction`, then
            :attr:`TrackingExecutor.stress_inertia`; empty without).
    """

    states: np.ndarray
    inputs: np.ndarray
    stressed: tuple[np.ndarray, ...] = ()


@dataclasses.dataclass(frozen=True)
class TrackingReport:
    """How well a closed-loop drive tracked its references.

    Attributes:
        t_s: (n,) driven sample times [s].
        s_m: (n,) driven progress [m].
        ref_states: (n, 6) the committed reference at those times.
        commands: (n, 2) the commands issued at those samples.
        errors: path-frame errors of the driven states (:func:`path_frame_errors`), (n,) each.
        lateral_error_rms_m, lateral_error_max_m: lateral error RMS / max |.| [m].
        heading_error_rms_rad: heading error RMS [rad].
        beta_error_rms_rad: side-slip error RMS [rad].
        saturation_share: share of control steps whose command hit the input box.
        control_step_ms_p50, control_step_ms_p99: wall time of a control step [ms].
        riccati_ms_median, riccati_ms_max: wall time of one LQR design (per committed plan) [ms].
        friction: the friction estimate's summary
            (:meth:`TrackingExecutor.friction_summary`), or None.
    """

    t_s: np.ndarray
    s_m: np.ndarray
    ref_states: np.ndarray
    commands: np.ndarray
    errors: dict
    lateral_error_rms_m: float
    lateral_error_max_m: float
    heading_error_rms_rad: float
    beta_error_rms_rad: float
    saturation_share: float
    control_step_ms_p50: float
    control_step_ms_p99: float
    riccati_ms_median: float
    riccati_ms_max: float
    friction: dict | None = None

    def summary(self) -> dict[str, float]:
        """The figures (for summary.json); ``friction`` only with a friction estimate."""
        keys = ("lateral_error_rms_m", "lateral_error_max_m", "heading_error_rms_rad", "beta_error_rms_rad",
                "saturation_share", "control_step_ms_p50", "control_step_ms_p99", "riccati_ms_median",
                "riccati_ms_max")
        out = {k: getattr(self, k) for k in keys}
        if self.friction is not None:
            out["friction"] = self.friction
        return out


def tracking_report(t_s: np.ndarray, s_m: np.ndarray, states: np.ndarray, ref_states: np.ndarray,
                    commands: np.ndarray, stats: dict[str, float]) -> TrackingReport:
    """The :class:`TrackingReport` of driven samples against their reference."""
    err = path_frame_errors(states, ref_states)

    def rms(a):
        return float(np.sqrt(np.mean(a * a))) if len(a) else 0.0

    lat = err["lateral_m"]
    return TrackingReport(t_s=t_s, s_m=s_m, ref_states=ref_states, commands=commands, errors=err,
                          lateral_error_rms_m=rms(lat),
                          lateral_error_max_m=float(np.max(np.abs(lat))) if len(lat) else 0.0,
                          heading_error_rms_rad=rms(err["heading_rad"]), beta_error_rms_rad=rms(err["beta_rad"]),
                          saturation_share=stats["saturation_share"],
                          control_step_ms_p50=stats["control_step_ms_p50"],
                          control_step_ms_p99=stats["control_step_ms_p99"],
                          riccati_ms_median=stats["riccati_ms_median"], riccati_ms_max=stats["riccati_ms_max"],
                          friction=stats.get("friction"))
