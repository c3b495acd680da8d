"""Full-model transient primitives: drift entries, flips and exits.

The ESM family moves between steady states along straight lines in
``(v, beta, r)``; a drifting car does not unwind that way. While the side-slip
unwinds, the tyre forces still point to the old side, and the full model
leaves a drift through a short counter-yaw that a linear ramp cannot show.
This family asks the model itself: from the start's state and inputs, the
inputs ramp linearly to a target ``(delta, lam)`` within ``ramp_s`` (longer
where the actuators' rate limits need it) and are then held for the rest of
the primitive, and all six states are integrated
with RK4 (:func:`esm.simulate.rk4_step`'s scheme) on the one model of
:mod:`esm.model`. The targets form a grid over the whole input box, plus the
start's own inputs (hold), so entries, flips and exits are all among the
children. The states are exact for these inputs (to the integration step):
fed open loop to the model, the plan's inputs reproduce its states.

Why ramp-and-hold: steering and slip cannot jump (an actuator needs some
time, and a jump would excite the search with unphysical yaw kicks), and a
held input lets the car settle into the response it leads to. A grid over the
whole box, not a pattern around the start, is what makes flips reachable in
one primitive: the interesting inputs for leaving a drift (counter-steer
released, slip dropped) lie far from the drift's own inputs.

The rollout of one child is a CasADi function of RK4 steps built from
:mod:`esm.model`'s symbolic face (the same definition the ESM and the OCP
use), mapped over the batch of targets for the fine samples. For the search,
a second function on the same steps returns only a summary (check poses,
end, speed range, corner stray, corners); it is compiled to C once (:mod:`esm.common.compiled`, cached
on disk, built with the planner, never inside a planning cycle) and run over
the batch by the library's C row loop. The compiled library does the
virtual machine's arithmetic, bit for bit. With ``threads > 1`` that loop's
helper threads start on a batch and :meth:`TransientModel.start_summaries`
returns at once: the caller does its own numpy work (the other families)
while the rollouts run, then takes the rows left.
"""
from __future__ import annotations

import dataclasses
import logging
import math

import casadi as ca
import numpy as np

from esm.common.compiled import CompiledFunction, compiled_function
from esm.common.memo import BuiltFunctions
from esm.model import StateIndex, dynamics, kinematics
from esm.params import Surface, Vehicle
from planner.road.footprint import corner_body_offsets

log = logging.getLogger(__name__)

#: The rollout and summary functions built in this process, by car, surface and numbers.
_BUILT = BuiltFunctions(maxsize=8)

#: Inputs of the symbolic rollout, in order.
_ROLLOUT_INPUTS = ("v_mps", "beta_rad", "r_radps", "delta0_rad", "lam0", "delta_target_rad", "lam_target")


@dataclasses.dataclass(frozen=True)
class TransientRollouts:
    """Children of one start, at every integration step, in the start's body
    frame (origin at the start CoG, x along the start heading).

    Attributes:
        states: (C, M+1, 6) states ordered as :class:`esm.model.StateIndex`.
        delta_rad, lam: (C, M+1) the inputs applied at each sample (the input
            is linear between samples).
    """

    states: np.ndarray
    delta_rad: np.ndarray
    lam: np.ndarray


@dataclasses.dataclass(frozen=True)
class TransientSummaries:
    """What the search needs of each child of one start, without the samples
    in between: poses at the road-check sub-steps, the end, the speed range
    and the corners' stray between checks (in the start's body frame).

    Attributes:
        xc_m, yc_m, psic_rad: (C, K) pose at the check sub-steps (the last is the end).
        v_end_mps, beta_end_rad, r_end_radps: (C,) end dynamic state.
        v_min_mps, v_max_mps: (C,) speed range over every output sample.
        stray_m, chord_m: (C,) as :meth:`planner.primitives.PrimitiveLibrary._between_checks`.
        delta_end_rad, lam_end: (C,) the held inputs (the targets).
        corner_x_m, corner_y_m: (C, 4K) the footprint's corners at the
            check sub-steps (as :class:`planner.primitives.PrimitiveBatch`).
        beta_absmax_rad: (C,) largest |side-slip| over every output sample [rad].
        side_speed_max_mps: (C,) largest sideways speed ``v |sin(beta)|``
            (the body-frame lateral velocity) over every output sample [m/s].
    """

    xc_m: np.ndarray
    yc_m: np.ndarray
    psic_rad: np.ndarray
    v_end_mps: np.ndarray
    beta_end_rad: np.ndarray
    r_end_radps: np.ndarray
    v_min_mps: np.ndarray
    v_max_mps: np.ndarray
    stray_m: np.ndarray
    chord_m: np.ndarray
    delta_end_rad: np.ndarray
    lam_end: np.ndarray
    corner_x_m: np.ndarray
    corner_y_m: np.ndarray
    beta_absmax_rad: np.ndarray
    side_speed_max_mps: np.ndarray


class PendingSummaries:
    """Summaries of one batch, possibly still being computed by helper
    threads (:class:`esm.common.compiled.ColumnJob`); :meth:`result` joins in
    with the rows left and waits for the rest."""

    def __init__(self, build, out: np.ndarray | None = None, job=None):
        self._build, self._out, self._job = build, out, job

    def result(self) -> TransientSummaries:
        """The :class:`TransientSummaries`."""
        out = self._job.finish() if self._job is not None else self._out
        return self._build(out)


def corners_at(samples: list, length_m: float, width_m: float) -> list:
    """Symbolic footprint corners of each sample (the (6,) states): per
    sample, the four ``(x, y)`` in the order and the arithmetic of
    :func:`planner.road.footprint.footprint_corners_xy`."""
    S = StateIndex
    offsets = list(zip(*(a.tolist() for a in corner_body_offsets(length_m, width_m))))
    corners = []
    for x in samples:
        c, s_ = ca.cos(x[S.PSI]), ca.sin(x[S.PSI])
        corners.append([(x[S.X] + a * c - b * s_, x[S.Y] + a * s_ + b * c) for a, b in offsets])
    return corners


def check_corners(samples: list, stride: int, length_m: float, width_m: float) -> list:
    """The corners at the check samples (every ``stride``-th after the
    first), flat: every x (check by check, corner by corner), then every y,
    as a batch's ``corner_x_m``, ``corner_y_m`` rows."""
    corners = corners_at(samples[stride::stride], length_m, width_m)
    return [xy[0] for cs in corners for xy in cs] + [xy[1] for cs in corners for xy in cs]


def stray_and_chord(samples: list, stride: int, length_m: float, width_m: float):
    """Symbolic corner stray and longest chord of one child (the rule of
    :meth:`planner.primitives.PrimitiveLibrary._between_checks`): ``samples``
    are the (6,) states at every output step, checks every ``stride`` steps."""
    corners = corners_at(samples, length_m, width_m)
    n_corners = len(corners[0])
    stray, chord2 = ca.SX(0.0), ca.SX(0.0)
    for j0 in range(0, len(samples) - 1, stride):
        for ic in range(n_corners):
            ax, ay = corners[j0][ic]
            ux, uy = corners[j0 + stride][ic][0] - ax, corners[j0 + stride][ic][1] - ay
            L2 = ux * ux + uy * uy
            chord2 = ca.fmax(chord2, L2)
            for j in range(j0 + 1, j0 + stride):
                px, py = corners[j][ic][0] - ax, corners[j][ic][1] - ay
                t = ca.fmin(ca.fmax((px * ux + py * uy) / ca.fmax(L2, 1e-18), 0.0), 1.0)
                stray = ca.fmax(stray, ca.sqrt((px - t * ux) ** 2 + (py - t * uy) ** 2))
    return stray, ca.sqrt(chord2)


def hermite(x0, f0, x1, f1, h: float, theta: float):
    """Cubic Hermite interpolant at ``t0 + theta h`` of a solution with
    values ``x0, x1`` and derivatives ``f0, f1`` at ``t0`` and ``t0 + h``."""
    t2, t3 = theta * theta, theta * theta * theta
    h00, h10, h01, h11 = 2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + theta, -2 * t3 + 3 * t2, t3 - t2
    return h00 * x0 + (h10 * h) * f0 + h01 * x1 + (h11 * h) * f1


def input_profile(u0: np.ndarray, u_target: np.ndarray, steps: int, ramp_steps) -> np.ndarray:
    """Ramp-and-hold input samples: (C, steps+1) from ``u0`` (C,) to
    ``u_target`` (C,) linearly over the first ``ramp_steps`` steps (one
    number, or (C,) per child), then held at the target exactly; every
    sample lies between ``u0`` and ``u_target``."""
    n = np.maximum(np.asarray(ramp_steps, dtype=float), 1.0)
    w = np.minimum(np.arange(steps + 1)[None, :] * (1.0 / np.atleast_1d(n))[:, None], 1.0)
    u0 = np.asarray(u0, dtype=float)[:, None]
    ut = np.asarray(u_target, dtype=float)[:, None]
    # the blend can round one unit in the last place past both ends (e.g.
    # -0.6 to -0.6 giving -0.6000000000000001, outside the input box): keep
    # it between them, as the exact ramp is
    return np.clip(ut * w + u0 * (1.0 - w), np.minimum(u0, ut), np.maximum(u0, ut))


def ramp_steps_for(change: np.ndarray, rate_max: float, dt_s: float, ramp_steps: int, substeps: int) -> np.ndarray:
    """Output steps (C,) of a rate-limited ramp: at least ``ramp_steps``,
    long enough that ``|change|`` is covered at ``rate_max`` [1/s], rounded
    up to whole RK4 steps (``substeps`` output steps), so that every kink of
    the input lies on an RK4 node. ``rate_max`` = inf: ``ramp_steps``."""
    need = np.abs(np.asarray(change, dtype=float)) / (rate_max * dt_s) if np.isfinite(rate_max) else 0.0
    n = np.maximum(float(ramp_steps), need)
    return substeps * np.ceil(n / substeps - 1e-9)


class TransientModel:
    """Integrates ramp-and-hold input profiles on the full model, in batches.

    Args:
        vehicle, surface: the car and the surface.
        dt_s: output step [s].
        steps: output steps in one primitive.
        ramp_steps: steps over which the inputs ramp to their target
            (``ramp_s = ramp_steps dt_s``); the input is linear between
            samples, so the ramp is exact.
        compiled: compile the per-child summary function to C now (cached
            on disk); False runs it in CasADi's virtual machine. Same numbers.
        cache_dir: folder of the compiled libraries (default
            :func:`esm.common.compiled.default_compiled_dir`).
        threads: threads that evaluate the children of a batch: with more
            than one (and the compiled row loop), ``threads - 1`` helper
            threads start on a batch at once while the caller goes on
            (:meth:`start_summaries`), and the caller takes the rows left
            when it asks for the result; without a compiler, CasADi's thread
            map. The children are independent, so any number gives the same
            numbers.
        substeps: output steps per RK4 step (the RK4 step is
            ``substeps dt_s``; it must divide ``steps`` and ``ramp_steps``).
        delta_rate_max_radps, lam_rate_max_ps: largest steering rate
            [rad/s] and rear-slip rate [1/s] of a ramp: a larger change
            ramps for longer than ``ramp_steps`` (:func:`ramp_steps_for`), and
            a target the limit cannot reach within the primitive is moved
            towards the start's input until it can
            (:meth:`reachable_targets`; the children then end at the moved
            target). Default: no limit.

    Attributes:
        compiled: the :class:`esm.common.compiled.CompiledFunction` of the
            compiled batch size (None without one), with its compile time.
    """

    #: Children a thread takes at a time when a batch is shared among threads.
    CHUNK_ROWS = 2

    def __init__(self, vehicle: Vehicle, surface: Surface, dt_s: float, steps: int, ramp_steps: int,
                 compiled: bool = False, cache_dir=None, substeps: int = 1,
                 check_stride: int | None = None, threads: int = 1,
                 delta_rate_max_radps: float = math.inf, lam_rate_max_ps: float = math.inf):
        if not 1 <= ramp_steps <= steps:
            raise ValueError(f"ramp_steps must be in [1, {steps}], got {ramp_steps}")
        if substeps < 1 or steps % substeps or ramp_steps % substeps:
            raise ValueError(f"substeps must divide steps ({steps}) and ramp_steps ({ramp_steps}), got {substeps}")
        self.vehicle, self.surface = vehicle, surface
        self.dt_s, self.steps, self.ramp_steps = float(dt_s), int(steps), int(ramp_steps)
        self.substeps = int(substeps)
        if not (delta_rate_max_radps > 0.0 and lam_rate_max_ps > 0.0):
            raise ValueError(f"input rate limits must be positive, got {delta_rate_max_radps}, {lam_rate_max_ps}")
        self.delta_rate_max_radps, self.lam_rate_max_ps = float(delta_rate_max_radps), float(lam_rate_max_ps)
        self.check_stride = int(check_stride) if check_stride is not None else self.steps
        if self.check_stride < 1 or self.steps % self.check_stride:
            raise ValueError(f"check_stride must divide steps ({steps}), got {check_stride}")
        # Built once per car, surface and these numbers in a process (esm.common.memo).
        key = (vehicle, surface, self.dt_s, self.steps, self.ramp_steps, self.substeps, self.check_stride,
               self.delta_rate_max_radps, self.lam_rate_max_ps)
        self._one, self._summary = _BUILT.get(key, self._functions)
        self._mapped: dict[int, ca.Function] = {1: self._one}
        self._summaries: dict[int, ca.Function] = {}
        if threads < 1:
            raise ValueError(f"threads must be at least 1, got {threads}")
        self.threads = int(threads)
        self.compiled: CompiledFunction | None = None
        self._child = self._summary
        self._columns = None
        if compiled:
            self.compiled = compiled_function(self._summary, cache_dir=cache_dir)
            self._child = self.compiled.function
            self._columns = self.compiled.columns
        #: Helper threads of the compiled batches (None: serial, or no compiler).
        self._pool = self._columns.pool(self.threads - 1) if self._columns is not None and self.threads > 1 else None

    def _functions(self) -> tuple[ca.Function, ca.Function]:
        """The rollout of one child, ``z (7) -> states (6, M+1)`` at every
        output step, and its summary for the search, ``z (7) -> (11K + 8,)``:
        check poses (x, y, psi per check), end (v, beta, r), speed range,
        stray and chord, the corners at the checks (x, then y), and the
        largest |beta| over the samples.

        RK4 steps of ``substeps`` output steps; between two RK4 nodes the
        output samples come from the cubic Hermite interpolant of the states
        and their derivatives at the nodes (fourth-order accurate, as the
        steps are; the derivative at a node is the next step's first stage,
        so the samples cost one extra model call per primitive).

        Built for compact machine code: one RK4 step (with its Hermite
        samples) is an ``SX`` function of its own, called once per step
        from an ``MX`` function, and the summary of the samples is another.
        The compiled library then holds the step's body once (the time and
        the ramps' rates are its inputs) instead of once per step, so the
        main thread's share of a batch does not run with a cold instruction
        cache. Both functions
        are built on the same steps, so the summary holds the rollout's
        numbers, bit for bit.
        """
        S = StateIndex
        n_s = len(S)
        q = self.substeps
        h, n_rk = self.dt_s * q, self.steps // q
        # One RK4 step: (x, k1, inputs, t) -> (x1, f1, samples in between),
        # the same function for every step. Each input ramps linearly over its
        # own time T (at least the ramp time, longer where the rate limit
        # needs it; a whole number of RK4 steps, so the kinks lie on nodes):
        # u(t) = target w + start (1 - w), w = min(t / T, 1), so the hold's
        # input is the target itself, exactly.
        x, k1 = ca.SX.sym("x", n_s), ca.SX.sym("k1", n_s)
        u = ca.SX.sym("u", 6)                  # delta0, lam0, delta_target, lam_target, 1/T_delta, 1/T_lam
        t_sym = ca.SX.sym("t")

        def rhs(x_, tau):
            wd, wl = ca.fmin(tau * u[4], 1.0), ca.fmin(tau * u[5], 1.0)
            return self._rhs(x_, u[2] * wd + u[0] * (1.0 - wd), u[3] * wl + u[1] * (1.0 - wl))

        k2 = rhs(x + (0.5 * h) * k1, t_sym + 0.5 * h)
        k3 = rhs(x + (0.5 * h) * k2, t_sym + 0.5 * h)
        k4 = rhs(x + h * k3, t_sym + h)
        x1 = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        f1 = rhs(x1, t_sym + h)                                      # the next step's first stage
        mids = [hermite(x, k1, x1, f1, h, i / q) for i in range(1, q)]
        step = ca.Function("transient_step", [x, k1, u, t_sym],
                           [x1, f1, ca.horzcat(*mids) if mids else ca.SX(n_s, 0)])
        first = ca.Function("transient_first", [x, u], [rhs(x, 0.0)])
        # The summary of the samples (6 x (M+1)).
        X = ca.SX.sym("samples", n_s, self.steps + 1)
        cols = [X[:, j] for j in range(self.steps + 1)]
        checks = cols[self.check_stride::self.check_stride]
        out = [c[i] for i in (S.X, S.Y, S.PSI) for c in checks]
        end = cols[-1]
        out += [end[S.V], end[S.BETA], end[S.R]]
        v_lo, v_hi = cols[0][S.V], cols[0][S.V]
        for c in cols[1:]:
            v_lo, v_hi = ca.fmin(v_lo, c[S.V]), ca.fmax(v_hi, c[S.V])
        veh = self.vehicle
        stray, chord = stray_and_chord(cols, self.check_stride, veh.length_m, veh.width_m)
        out += [v_lo, v_hi, stray, chord] + check_corners(cols, self.check_stride, veh.length_m, veh.width_m)
        beta_peak, side_peak = ca.fabs(cols[0][S.BETA]), ca.fabs(cols[0][S.V] * ca.sin(cols[0][S.BETA]))
        for c in cols[1:]:
            beta_peak = ca.fmax(beta_peak, ca.fabs(c[S.BETA]))
            side_peak = ca.fmax(side_peak, ca.fabs(c[S.V] * ca.sin(c[S.BETA])))
        out += [beta_peak, side_peak]
        post = ca.Function("transient_post", [X], [ca.cse(ca.vertcat(*out))])
        # The rollout: the steps in a row, from the start.
        z = ca.MX.sym("z", len(_ROLLOUT_INPUTS))
        inv_t = [1.0 / (self.dt_s * self._ramp_steps_mx(z[i_t] - z[i_0], rate))
                 for i_0, i_t, rate in ((3, 5, self.delta_rate_max_radps), (4, 6, self.lam_rate_max_ps))]
        uz = ca.vertcat(z[3], z[4], z[5], z[6], inv_t[0], inv_t[1])
        xm = ca.vertcat(0.0, 0.0, 0.0, z[0], z[1], z[2])          # the start: origin, heading 0, (v, beta, r)
        km = first(xm, uz)
        samples = [xm]
        for j in range(n_rk):
            xm, km, mid = step(xm, km, uz, j * h)
            samples += [mid[:, i] for i in range(q - 1)] + [xm]
        states = ca.horzcat(*samples)
        return (ca.Function("transient_rollout", [z], [states], ["z"], ["states"]),
                ca.Function("transient_summary", [z], [post(states)], ["z"], ["summary"]))

    def _ramp_steps_mx(self, change, rate_max: float):
        """:func:`ramp_steps_for` of this model, symbolic (CasADi)."""
        n = ca.MX(float(self.ramp_steps))
        if math.isfinite(rate_max):
            n = ca.fmax(n, ca.fabs(change) / (rate_max * self.dt_s))
        return self.substeps * ca.ceil(n / self.substeps - 1e-9)

    def ramp_steps_of(self, delta0_rad: float, lam0: float, delta_target_rad: np.ndarray,
                   lam_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Output steps (C,) over which steering and rear slip ramp to each
        target (:func:`ramp_steps_for`): the rollouts' own rule."""
        q = self.substeps
        return (ramp_steps_for(np.asarray(delta_target_rad) - delta0_rad, self.delta_rate_max_radps, self.dt_s,
                               self.ramp_steps, q),
                ramp_steps_for(np.asarray(lam_target) - lam0, self.lam_rate_max_ps, self.dt_s, self.ramp_steps, q))

    def reachable_targets(self, delta0_rad: float, lam0: float, delta_target_rad: np.ndarray,
                          lam_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The targets, each moved towards the start's input until the rate
        limit reaches it within the primitive (unchanged without limits)."""
        T = self.steps * self.dt_s
        reach = lambda u0, uT, rate: u0 + np.clip(np.asarray(uT, dtype=float) - u0, -rate * T, rate * T)
        return (reach(delta0_rad, delta_target_rad, self.delta_rate_max_radps),
                reach(lam0, lam_target, self.lam_rate_max_ps))

    def _rhs(self, x, delta, lam):
        """The model's state derivative (6,) at state ``x`` (6,) under ``(delta, lam)``."""
        S = StateIndex
        v = ca.fmax(x[S.V], self.vehicle.v_min_mps)         # the model needs v > 0; such children are dropped
        dyn = dynamics(self.vehicle, self.surface, v, x[S.BETA], x[S.R], delta, lam)
        xd, yd = kinematics(x[S.V], x[S.BETA], x[S.PSI])
        out = [None] * len(S)
        out[S.X], out[S.Y], out[S.PSI] = xd, yd, x[S.R]
        out[S.V], out[S.BETA], out[S.R] = dyn.v_dot, dyn.beta_dot, dyn.r_dot
        return ca.vertcat(*out)

    def _inputs_matrix(self, v_mps, beta_rad, r_radps, delta0_rad, lam0, dT, lT) -> np.ndarray:
        Z = np.empty((len(_ROLLOUT_INPUTS), len(dT)))
        Z[0], Z[1], Z[2], Z[3], Z[4] = v_mps, beta_rad, r_radps, delta0_rad, lam0
        Z[5], Z[6] = dT, lT
        return Z

    def start_summaries(self, v_mps: float, beta_rad: float, r_radps: float, delta0_rad: float, lam0: float,
                        delta_target_rad: np.ndarray, lam_target: np.ndarray) -> PendingSummaries:
        """Start computing :meth:`summaries`; the returned
        :class:`PendingSummaries` gives them. With the compiled column loop
        and ``threads > 1`` the batch runs on the worker threads and this
        returns at once; otherwise it is computed here."""
        dT, lT = self.reachable_targets(delta0_rad, lam0, delta_target_rad, lam_target)
        C, K = len(dT), self.steps // self.check_stride
        n_out = 3 * K + 7 + 8 * K + 2

        def build(out: np.ndarray) -> TransientSummaries:          # out: (C, n_out), one child per row
            return TransientSummaries(
                xc_m=out[:, :K], yc_m=out[:, K:2 * K], psic_rad=out[:, 2 * K:3 * K],
                v_end_mps=out[:, 3 * K], beta_end_rad=out[:, 3 * K + 1], r_end_radps=out[:, 3 * K + 2],
                v_min_mps=out[:, 3 * K + 3], v_max_mps=out[:, 3 * K + 4], stray_m=out[:, 3 * K + 5],
                chord_m=out[:, 3 * K + 6], delta_end_rad=dT, lam_end=lT,
                corner_x_m=out[:, 3 * K + 7:7 * K + 7], corner_y_m=out[:, 7 * K + 7:11 * K + 7],
                beta_absmax_rad=out[:, 11 * K + 7], side_speed_max_mps=out[:, 11 * K + 8])

        if C == 0:
            return PendingSummaries(build, np.zeros((0, n_out)))
        Z = self._inputs_matrix(v_mps, beta_rad, r_radps, delta0_rad, lam0, dT, lT)
        if self._columns is None:
            fm = self._summaries.get(C)
            if fm is None:
                fm = self._summaries[C] = (self._child.map(C, "thread", self.threads) if self.threads > 1
                                           else self._child.map(C))
            return PendingSummaries(build, np.asarray(fm(Z)).T)
        rows = np.ascontiguousarray(Z.T)
        if self._pool is None:
            return PendingSummaries(build, self._columns(rows))
        return PendingSummaries(build, job=self._pool.start(rows, self.CHUNK_ROWS))

    def summaries(self, v_mps: float, beta_rad: float, r_radps: float, delta0_rad: float, lam0: float,
                  delta_target_rad: np.ndarray, lam_target: np.ndarray) -> TransientSummaries:
        """What the search needs of each child (C,): see
        :class:`TransientSummaries`. Compiled when the model was built with
        ``compiled`` (on ``threads`` threads); the numbers are those of
        :meth:`rollouts` at the same samples, bit for bit."""
        return self.start_summaries(v_mps, beta_rad, r_radps, delta0_rad, lam0, delta_target_rad,
                                    lam_target).result()

    def rollouts(self, v_mps: float, beta_rad: float, r_radps: float, delta0_rad: float, lam0: float,
                 delta_target_rad: np.ndarray, lam_target: np.ndarray) -> TransientRollouts:
        """Integrate one start under each target input (C,).

        Args:
            v_mps, beta_rad, r_radps: the start's dynamic state.
            delta0_rad, lam0: the inputs applied at the start.
            delta_target_rad, lam_target: (C,) the targets of the ramps.
        """
        dT, lT = self.reachable_targets(delta0_rad, lam0, delta_target_rad, lam_target)
        C = len(dT)
        if C == 0:
            e = np.zeros((0, self.steps + 1))
            return TransientRollouts(np.zeros((0, self.steps + 1, len(StateIndex))), e, e)
        fm = self._mapped.get(C)
        if fm is None:
            fm = self._mapped[C] = self._one.map(C)
        flat = np.asarray(fm(self._inputs_matrix(v_mps, beta_rad, r_radps, delta0_rad, lam0, dT, lT)))                              # (6, C (M+1)), child-major blocks
        states = flat.reshape(len(StateIndex), C, self.steps + 1).transpose(1, 2, 0)
        n_delta, n_lam = self.ramp_steps_of(delta0_rad, lam0, dT, lT)
        delta = input_profile(np.full(C, delta0_rad), dT, self.steps, n_delta)
        lam = input_profile(np.full(C, lam0), lT, self.steps, n_lam)
        return TransientRollouts(np.ascontiguousarray(states), delta, lam)
