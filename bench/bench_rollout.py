"""The hot loop of a cache miss, by route, on the one model.

1. The transient family, one batch (46 children, 0.8 s): numpy (esm.model's
   numpy face stepped by esm.simulate.rk4_step over the batch), CasADi's
   virtual machine, and the same function compiled to C
   (esm.common.compiled), serial and shared with a helper thread. The CasADi
   routes return the search's per-child summary. For the RK4 steps 0.02 s
   and 0.04 s (the default; output samples Hermite interpolated).
2. The ramp families of a miss (ESM, straight, bicycle; from 40 starts on
   the manifold): the numpy rules (drivability, poses, stray, corners) and
   the compiled kernel (planner.ramp_kernel) inside the same rules.

Prints the median of several repeats (CPU time; wall time for the threaded
route) and the ratios to the compiled route.

    .venv/bin/python bench/bench_rollout.py [--repeats N]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from esm.manifold import load_or_build
from esm.model import StateIndex as S
from esm.model import dynamics, kinematics
from esm.params import load_surface, load_vehicle
from esm.simulate import rk4_step
from planner.config import load_planner_config
from planner.primitives import PrimitiveLibrary, StartKey
from planner.road.footprint import footprint_corners_xy
from planner.transient import TransientModel

DT, STEPS, RAMP = 0.02, 40, 10


def numpy_rollout(veh, sur, x0, d0, l0, dT, lT, h):
    """Ramp-and-hold rollouts of a batch in numpy (RK4 step h)."""
    C = len(dT)
    x = np.tile(x0, (C, 1))
    ramp_t = RAMP * DT

    def f(t, x_):
        w = min(t / ramp_t, 1.0)
        dyn = dynamics(veh, sur, np.maximum(x_[:, S.V], veh.v_min_mps), x_[:, S.BETA], x_[:, S.R],
                       d0 + w * (dT - d0), l0 + w * (lT - l0))
        xd, yd = kinematics(x_[:, S.V], x_[:, S.BETA], x_[:, S.PSI])
        out = np.empty_like(x_)
        out[:, S.X], out[:, S.Y], out[:, S.PSI] = xd, yd, x_[:, S.R]
        out[:, S.V], out[:, S.BETA], out[:, S.R] = dyn.v_dot, dyn.beta_dot, dyn.r_dot
        return out

    out = [x]
    for j in range(int(round(STEPS * DT / h))):
        x = rk4_step(f, j * h, x, h)
        out.append(x)
    return np.stack(out, axis=1)


def median_ms(fn, repeats: int, inner: int = 20, clock=time.process_time) -> float:
    """Median time of one call [ms] on ``clock`` (CPU time by default;
    ``time.perf_counter`` for the threaded route, whose CPU time counts
    both threads)."""
    fn()
    ts = []
    for _ in range(repeats):
        t0 = clock()
        for _ in range(inner):
            fn()
        ts.append((clock() - t0) / inner * 1e3)
    return float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    veh, sur = load_vehicle(), load_surface()
    D, L = np.meshgrid(np.linspace(-veh.delta_max_rad, veh.delta_max_rad, 9),
                       np.linspace(veh.lam_min, veh.lam_max, 5), indexing="ij")
    dT, lT = np.append(D.ravel(), 0.05), np.append(L.ravel(), 0.5)
    C = len(dT)
    start = (12.0, -0.45, 0.7, 0.05, 0.5)
    x0 = np.zeros(6)
    x0[S.V], x0[S.BETA], x0[S.R] = start[:3]
    for q in (1, 2):
        tm = TransientModel(veh, sur, DT, STEPS, RAMP, compiled=True, substeps=q, check_stride=5)
        vm = tm._summary.map(C)                         # what runs without a compiler
        tm2 = TransientModel(veh, sur, DT, STEPS, RAMP, compiled=True, substeps=q, check_stride=5, threads=2)
        Z = np.vstack([np.full((5, C), np.array(start)[:, None]), dT, lT])
        t_np = median_ms(lambda: numpy_rollout(veh, sur, x0, start[3], start[4], dT, lT, q * DT), args.repeats, 5)
        t_vm = median_ms(lambda: np.asarray(vm(Z)), args.repeats)
        t_c = median_ms(lambda: tm.summaries(*start, dT, lT), args.repeats)
        t_2 = median_ms(lambda: tm2.summaries(*start, dT, lT), args.repeats, 100, time.perf_counter)
        how = "compiled" if tm.compiled.compiled else f"NOT compiled ({tm.compiled.reason})"
        print(f"RK4 step {q * DT:.2f} s, {C} children: numpy {t_np:6.2f} ms ({t_np / t_c:4.1f} x), "
              f"CasADi virtual machine {t_vm:6.2f} ms ({t_vm / t_c:4.1f} x), C {t_c:6.2f} ms (1.0 x, {how}), "
              f"C with a helper thread {t_2:6.2f} ms wall ({t_2 / t_c:4.2f} x); the CasADi routes include "
              f"the conversion to numpy")
    ramp_families(veh, sur, args.repeats)


def ramp_families(veh, sur, repeats: int) -> None:
    """Section 2: the ramp families' rules per miss, numpy against compiled."""
    m = load_or_build(veh, sur)
    cfg = load_planner_config()
    ref = PrimitiveLibrary(m, veh, sur, cfg, compiled=False)
    fast = PrimitiveLibrary(m, veh, sur, cfg, compiled=True, threads=1)
    rng = np.random.default_rng(5)
    idx = rng.choice(len(m.v_mps), 40, replace=False)
    keys = [StartKey(float(m.v_mps[i]), float(m.beta_rad[i]), float(m.yaw_rate_radps[i]), float(m.delta_rad[i]),
                     float(m.lam[i])) for i in idx]
    samples = []
    for k in keys:
        fam, v1, b1, r1, d1, ls, l1 = ref._ramp_targets(k)
        V, B, R, _, _ = ref._ramps(k, v1, b1, r1, d1, ls, l1)
        samples.append((V, B, R))

    def numpy_rules():
        for V, B, R in samples:
            ok = ref.drivable(V, B, R)
            X, Y, psi = ref._poses(V[ok], B[ok], R[ok])
            ref._between_checks(X, Y, psi)
            ci = ref.check_idx
            footprint_corners_xy(X[:, ci], Y[:, ci], psi[:, ci], veh.length_m, veh.width_m)

    def compiled_rules():
        for V, B, R in samples:
            ok = fast.drivable(V, B, R)
            fast.ramp_kernel.poses(V[ok], B[ok], R[ok])

    n = len(samples)
    t_np = median_ms(numpy_rules, repeats, 3) / n
    t_c = median_ms(compiled_rules, repeats, 3) / n
    rows = np.mean([len(V) for V, _, _ in samples])
    print(f"ramp families, {n} starts ({rows:.0f} children each on average): numpy rules {t_np:.3f} ms a miss "
          f"({t_np / t_c:.1f} x), compiled kernel {t_c:.3f} ms (1.0 x)")


if __name__ == "__main__":
    main()
