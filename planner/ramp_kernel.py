"""The ramp families' per-child work, compiled: drivability, poses, stray.

The ESM, straight and bicycle families give each child as samples of ``(v,
beta, r)`` at every integration step (linear ramps, or the bicycle model's
rollout). What the search needs of a child then follows from those samples
alone, by three rules of :class:`planner.primitives.PrimitiveLibrary`:

* the drivability gap (:meth:`~planner.primitives.PrimitiveLibrary.drivable`):
  at each check sample, the smallest squared distance [(m/s^2)^2] between
  the acceleration the ramp asks for and one the full model produces there
  with an input of the grid over the input box;
* the pose (:meth:`~planner.primitives.PrimitiveLibrary._poses`): the
  kinematics (MODEL.md eq. 1) by the trapezoid rule;
* the corners' stray between road checks and the longest chord
  (:func:`planner.transient.stray_and_chord`).

:class:`RampKernel` writes these as one CasADi ``SX`` function of one child,
built from :mod:`esm.model`'s symbolic face (the same definition as the
numpy rules), and compiles it to C (:mod:`esm.common.compiled`). The numpy
rules stay the reference (``PrimitiveLibrary(..., compiled=False)``); the
compiled kernel agrees with them to rounding (tested). The poses are the
same arithmetic in the same order; the drivability gap differs in the last
bits, because numpy's vectorised ``arctan`` and ``tan`` round differently
from the C library's.
"""
from __future__ import annotations

import dataclasses
import logging

import casadi as ca
import numpy as np

from esm.common.compiled import CompiledFunction, compiled_function
from esm.model import StateIndex, dynamics, kinematics
from esm.params import Surface, Vehicle
from planner.transient import stray_and_chord

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class RampSummaries:
    """What the search needs of each ramp child (C rows).

    Attributes:
        gap2: (C, n_checks) drivability gap at each check sample [(m/s^2)^2].
        xc_m, yc_m, psic_rad: (C, K) pose at the road-check sub-steps, in the
            start's body frame.
        stray_m, chord_m: (C,) as :meth:`planner.primitives.PrimitiveLibrary._between_checks`.
    """

    gap2: np.ndarray
    xc_m: np.ndarray
    yc_m: np.ndarray
    psic_rad: np.ndarray
    stray_m: np.ndarray
    chord_m: np.ndarray


class RampKernel:
    """The compiled per-child rules of the ramp families.

    Args:
        vehicle, surface: the car and the surface.
        dt_s: integration step [s] of the samples.
        steps: integration steps in one primitive (``M``; a child has ``M + 1``
            samples).
        check_stride: integration steps between two road checks.
        check_samples: sample indices of the drivability checks.
        input_grid: ``(delta values [rad], lam values)`` of the drivability grid.
        duration_s: primitive duration [s] (the ramp's mean rates are
            ``(end - start) / duration``).
        compiled: compile to C (cached on disk); False evaluates the same
            function in CasADi's virtual machine.
        cache_dir: folder of the compiled libraries.
    """

    def __init__(self, vehicle: Vehicle, surface: Surface, dt_s: float, steps: int, check_stride: int,
                 check_samples: list[int], input_grid: tuple[np.ndarray, np.ndarray], duration_s: float,
                 compiled: bool = True, cache_dir=None):
        if steps % check_stride:
            raise ValueError(f"check_stride must divide steps ({steps}), got {check_stride}")
        self.vehicle, self.surface = vehicle, surface
        self.dt_s, self.steps, self.check_stride = float(dt_s), int(steps), int(check_stride)
        self.check_samples = [int(j) for j in check_samples]
        if any(not 0 <= j <= steps for j in self.check_samples):
            raise ValueError(f"check samples must lie in [0, {steps}], got {self.check_samples}")
        self.duration_s = float(duration_s)
        self.n_checks = len(self.check_samples)
        self.K = self.steps // self.check_stride
        self._function = self._build(np.asarray(input_grid[0], float), np.asarray(input_grid[1], float))
        self.compiled: CompiledFunction | None = None
        self._columns = None
        if compiled:
            self.compiled = compiled_function(self._function, cache_dir=cache_dir)
            self._columns = self.compiled.columns
        self._maps: dict[int, ca.Function] = {}

    def _build(self, du: np.ndarray, dl: np.ndarray) -> ca.Function:
        """``z = (V, B, R)`` samples, 3 (M+1) -> ``(gap2 per check, xc, yc,
        psic per check sub-step, stray, chord)``."""
        n = self.steps + 1
        z = ca.SX.sym("z", 3 * n)
        V, B, R = ([z[i * n + j] for j in range(n)] for i in range(3))
        veh, sur, Ts = self.vehicle, self.surface, self.duration_s
        out = []
        # Drivability gap: the rule of PrimitiveLibrary.drivable, at each check sample.
        need_long = (V[-1] - V[0]) / Ts
        # Every (delta, lam) of the grid at once: the model on a column of inputs.
        grid_delta = ca.DM(np.repeat(du, len(dl)))
        grid_lam = ca.DM(np.tile(dl, len(du)))
        for j in self.check_samples:
            v, b, r = V[j], B[j], R[j]
            need_lat = v * (r + (B[-1] - B[0]) / Ts)
            dyn = dynamics(veh, sur, v, b, r, grid_delta, grid_lam)
            gx = dyn.v_dot - need_long
            gy = v * (dyn.beta_dot + r) - need_lat
            out.append(ca.mmin(gx * gx + gy * gy))
        # Poses: the trapezoid rule of PrimitiveLibrary._poses.
        half_dt = 0.5 * self.dt_s
        psi, X, Y = [ca.SX(0.0)], [ca.SX(0.0)], [ca.SX(0.0)]
        vx0, vy0 = kinematics(V[0], B[0], psi[0])
        vx, vy = [vx0], [vy0]
        for j in range(1, n):
            psi.append(psi[-1] + (R[j] + R[j - 1]) * half_dt)
            a, c = kinematics(V[j], B[j], psi[j])
            vx.append(a); vy.append(c)
            X.append(X[-1] + (vx[j] + vx[j - 1]) * half_dt)
            Y.append(Y[-1] + (vy[j] + vy[j - 1]) * half_dt)
        checks = range(self.check_stride, n, self.check_stride)
        out += [X[j] for j in checks] + [Y[j] for j in checks] + [psi[j] for j in checks]
        S = StateIndex
        samples = []
        for j in range(n):
            s6 = [ca.SX(0.0)] * len(S)
            s6[S.X], s6[S.Y], s6[S.PSI] = X[j], Y[j], psi[j]
            samples.append(s6)
        stray, chord = stray_and_chord(samples, self.check_stride, veh.length_m, veh.width_m)
        out += [stray, chord]
        return ca.Function("ramp_summary", [z], [ca.cse(ca.vertcat(*out))], ["z"], ["summary"])

    def evaluate(self, V: np.ndarray, B: np.ndarray, R: np.ndarray) -> RampSummaries:
        """The summaries of children given by their samples ``V, B, R``
        (C, M+1) (on this thread; the compiled call releases the interpreter
        lock, so helper threads go on meanwhile)."""
        C, K, nc = V.shape[0], self.K, self.n_checks
        rows = np.empty((C, 3 * (self.steps + 1)))
        m = self.steps + 1
        rows[:, :m], rows[:, m:2 * m], rows[:, 2 * m:] = V, B, R
        if C == 0:
            out = np.zeros((0, nc + 3 * K + 2))
        elif self._columns is not None:
            out = self._columns(rows)
        else:
            fm = self._maps.get(C)
            if fm is None:
                fm = self._maps[C] = self._function.map(C)
            out = np.asarray(fm(rows.T)).T
        return RampSummaries(gap2=out[:, :nc], xc_m=out[:, nc:nc + K], yc_m=out[:, nc + K:nc + 2 * K],
                             psic_rad=out[:, nc + 2 * K:nc + 3 * K], stray_m=out[:, nc + 3 * K],
                             chord_m=out[:, nc + 3 * K + 1])
