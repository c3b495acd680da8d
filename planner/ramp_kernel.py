"""The ramp families' per-child work, compiled: drivability gap, poses, stray.

The ESM, straight and bicycle families give each child as samples of ``(v,
beta, r)`` at every integration step (linear ramps, or the bicycle model's
rollout). Two rules of :class:`planner.primitives.PrimitiveLibrary` then
cost the most numpy work per cache miss:

* the drivability gap (the inner step of
  :meth:`~planner.primitives.PrimitiveLibrary.drivable`): at a check sample,
  the smallest squared distance [(m/s^2)^2] between the acceleration the
  ramp asks for and one the full model produces there with an input of the
  grid over the input box (the `feasibility_n_*` keys: 156 inputs by default);
* the pose and stray (:meth:`~planner.primitives.PrimitiveLibrary._poses`,
  :meth:`~planner.primitives.PrimitiveLibrary._between_checks`): the
  kinematics (MODEL.md eq. 1) by the trapezoid rule, and the corners' stray
  between road checks (:func:`planner.transient.stray_and_chord`).

:class:`RampKernel` writes each as a CasADi ``SX`` function of one child (or
one check sample), built from :mod:`esm.model`'s symbolic face, the same
definition the numpy rules use, and compiles them to C
(:mod:`esm.common.compiled`). The library keeps the drivability rule's own
shortcuts (the friction cap, later checks only for the children still
standing) and calls the compiled gap where numpy would evaluate the grid.
The numpy rules stay the reference (``PrimitiveLibrary(...,
compiled=False)``). The poses are the same arithmetic in the same order, bit
for bit; the gap differs in the last bits, because numpy's vectorised
``arctan`` and ``tan`` round differently from the C library's (tested: the
verdicts agree).
"""
from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from esm.common.compiled import CompiledFunction, compiled_function
from esm.common.memo import BuiltFunctions
from esm.model import StateIndex, dynamics, kinematics
from esm.params import Surface, Vehicle
from planner.transient import check_corners, stray_and_chord

#: The gap and pose functions built in this process, by car, surface, step, stride and grid.
_BUILT = BuiltFunctions(maxsize=8)


@dataclasses.dataclass(frozen=True)
class RampPoses:
    """Poses and strays of ramp children (C rows).

    Attributes:
        xc_m, yc_m, psic_rad: (C, K) pose at the road-check sub-steps, in the
            start's body frame.
        stray_m, chord_m: (C,) as :meth:`planner.primitives.PrimitiveLibrary._between_checks`.
        corner_x_m, corner_y_m: (C, 4K) the footprint's corners at the
            check sub-steps (as :class:`planner.primitives.PrimitiveBatch`).
    """

    xc_m: np.ndarray
    yc_m: np.ndarray
    psic_rad: np.ndarray
    stray_m: np.ndarray
    chord_m: np.ndarray
    corner_x_m: np.ndarray
    corner_y_m: np.ndarray


def _run(compiled: CompiledFunction | None, fn: ca.Function, maps: dict, rows: np.ndarray) -> np.ndarray:
    """``fn`` on each row of ``rows`` (compiled if it is), one output per row."""
    if rows.shape[0] == 0:
        return np.zeros((0, fn.nnz_out(0)))
    if compiled is not None and compiled.columns is not None:
        return compiled.columns(rows)
    fm = maps.get((fn.name(), rows.shape[0]))
    if fm is None:
        fm = maps[(fn.name(), rows.shape[0])] = fn.map(rows.shape[0])
    return np.asarray(fm(rows.T)).T


class RampKernel:
    """The compiled per-child rules of the ramp families: two functions,
    so that the drivability rule keeps its shortcuts (later checks only for
    the children still standing, poses only for the drivable ones).

    Args:
        vehicle, surface: the car and the surface.
        dt_s: integration step [s] of the samples.
        steps: integration steps in one primitive (``M``; a child has ``M + 1``
            samples).
        check_stride: integration steps between two road checks.
        input_grid: ``(delta values [rad], lam values)`` of the drivability grid.
        compiled: compile to C (cached on disk); False evaluates the same
            functions in CasADi's virtual machine.
        cache_dir: folder of the compiled libraries.
    """

    def __init__(self, vehicle: Vehicle, surface: Surface, dt_s: float, steps: int, check_stride: int,
                 input_grid: tuple[np.ndarray, np.ndarray], compiled: bool = True, cache_dir=None):
        if steps % check_stride:
            raise ValueError(f"check_stride must divide steps ({steps}), got {check_stride}")
        self.vehicle, self.surface = vehicle, surface
        self.dt_s, self.steps, self.check_stride = float(dt_s), int(steps), int(check_stride)
        self.K = self.steps // self.check_stride
        du, dl = np.asarray(input_grid[0], float), np.asarray(input_grid[1], float)
        # Built once per car, surface, step, stride and grid in a process (esm.common.memo).
        key = (vehicle, surface, self.dt_s, self.steps, self.check_stride, tuple(du.tolist()), tuple(dl.tolist()))
        self._gap_fn, self._pose_fn = _BUILT.get(key, lambda: (self._gap_function(du, dl), self._pose_function()))
        self.compiled: tuple[CompiledFunction, CompiledFunction] | None = None
        if compiled:
            self.compiled = (compiled_function(self._gap_fn, cache_dir=cache_dir),
                             compiled_function(self._pose_fn, cache_dir=cache_dir))
        self._maps: dict = {}

    def _gap_function(self, du: np.ndarray, dl: np.ndarray) -> ca.Function:
        """``(v, beta, r, need_long, need_lat) -> gap2``: the smallest squared
        distance [(m/s^2)^2] between the needed acceleration (along, across
        the path) and the model's over the input grid: the inner rule of
        :meth:`planner.primitives.PrimitiveLibrary.drivable`."""
        z = ca.SX.sym("z", 5)
        v, b, r, need_long, need_lat = (z[i] for i in range(5))
        # Every (delta, lam) of the grid at once: the model on a column of inputs.
        dyn = dynamics(self.vehicle, self.surface, v, b, r, ca.DM(np.repeat(du, len(dl))), ca.DM(np.tile(dl, len(du))))
        gx = dyn.v_dot - need_long
        gy = v * (dyn.beta_dot + r) - need_lat
        return ca.Function("ramp_gap", [z], [ca.cse(ca.mmin(gx * gx + gy * gy))], ["z"], ["gap2"])

    def _pose_function(self) -> ca.Function:
        """``(V, B, R)`` samples, 3 (M+1) -> ``(xc, yc, psic per check
        sub-step, stray, chord, corners at the checks)``: the trapezoid rule of
        :meth:`planner.primitives.PrimitiveLibrary._poses` and the stray rule."""
        n = self.steps + 1
        z = ca.SX.sym("z", 3 * n)
        V, B, R = ([z[i * n + j] for j in range(n)] for i in range(3))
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
        out = [X[j] for j in checks] + [Y[j] for j in checks] + [psi[j] for j in checks]
        S = StateIndex
        samples = []
        for j in range(n):
            s6 = [ca.SX(0.0)] * len(S)
            s6[S.X], s6[S.Y], s6[S.PSI] = X[j], Y[j], psi[j]
            samples.append(s6)
        veh = self.vehicle
        stray, chord = stray_and_chord(samples, self.check_stride, veh.length_m, veh.width_m)
        out += [stray, chord] + check_corners(samples, self.check_stride, veh.length_m, veh.width_m)
        return ca.Function("ramp_poses", [z], [ca.cse(ca.vertcat(*out))], ["z"], ["summary"])

    def gap2(self, v: np.ndarray, beta: np.ndarray, r: np.ndarray, need_long_mps2: np.ndarray,
             need_lat_mps2: np.ndarray) -> np.ndarray:
        """(n,) drivability gap [(m/s^2)^2] at states ``(v, beta, r)`` (n,)
        for the needed accelerations along and across the path (n,) [m/s^2]."""
        rows = np.column_stack([v, beta, r, need_long_mps2, need_lat_mps2])
        return _run(self.compiled[0] if self.compiled else None, self._gap_fn, self._maps, rows)[:, 0]

    def poses(self, V: np.ndarray, B: np.ndarray, R: np.ndarray) -> RampPoses:
        """Check poses and strays of children given by their samples ``V, B,
        R`` (C, M+1)."""
        C, K, m = V.shape[0], self.K, self.steps + 1
        rows = np.empty((C, 3 * m))
        rows[:, :m], rows[:, m:2 * m], rows[:, 2 * m:] = V, B, R
        out = _run(self.compiled[1] if self.compiled else None, self._pose_fn, self._maps, rows)
        return RampPoses(xc_m=out[:, :K], yc_m=out[:, K:2 * K], psic_rad=out[:, 2 * K:3 * K],
                         stray_m=out[:, 3 * K], chord_m=out[:, 3 * K + 1], corner_x_m=out[:, 3 * K + 2:7 * K + 2],
                         corner_y_m=out[:, 7 * K + 2:])
