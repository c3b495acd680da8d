"""The other route of the planning-speed issue, measured: numba kernels.

The issue allows the hot loop as numba kernels instead of CasADi's generated
C, if they are pinned to esm.model. This bench writes the transient family's
per-child summary (RK4 at 0.04 s with Hermite samples, check poses, end
state, speed range, corner stray and chord) once more as a numba kernel, for
this measurement only: it is a second copy of the physics, so it is not part
of the library. It first checks the kernel against the compiled CasADi
summary on one batch (the same numbers to 1e-9), then times both on that
batch (46 children, serial, CPU time) and prints the medians, the ratio and
numba's one-off compile time.

numba is not a dependency of the project; without it this bench says so and
skips (so ``make bench`` goes on). To run it, install numba beside the
project, for example into a scratch folder:

    .venv/bin/pip install --target /tmp/nbsite numba
    PYTHONPATH=/tmp/nbsite .venv/bin/python bench/bench_numba.py [--repeats N]
"""
from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from esm.model import SLIP_EPS
from esm.params import load_surface, load_vehicle
from planner.road.footprint import corner_body_offsets
from planner.transient import TransientModel

DT, STEPS, RAMP, SUBSTEPS, STRIDE = 0.02, 40, 10, 2, 5


def make_kernel(veh, sur):
    """The numba kernel of one batch: rows (C, 7) -> summaries (C, 3K + 7)."""
    import numba

    m, Iz, lf, lr, h_cg, g = veh.mass_kg, veh.yaw_inertia_kgm2, veh.lf_m, veh.lr_m, veh.cog_height_m, veh.gravity_mps2
    L = veh.wheelbase_m
    B, C_, D, E = sur.B, sur.C, sur.D, sur.E
    v_floor = veh.v_min_mps
    ca_, cb_ = (np.asarray(a, dtype=float) for a in corner_body_offsets(veh.length_m, veh.width_m))
    h = DT * SUBSTEPS
    n_rk, ramp_t = STEPS // SUBSTEPS, RAMP * DT
    K = STEPS // STRIDE
    eps = SLIP_EPS

    @numba.njit(cache=False, fastmath=False)
    def mf(s):
        Bs = B * s
        return D * math.sin(C_ * math.atan(Bs - E * (Bs - math.atan(Bs))))

    @numba.njit(cache=False, fastmath=False)
    def rhs(x, delta, lam, out):
        v = max(x[3], v_floor)
        beta, r = x[4], x[5]
        vx, vy = v * math.cos(beta), v * math.sin(beta)
        af = delta - math.atan2(vy + lf * r, vx)
        ar = -math.atan2(vy - lr * r, vx)
        syf = math.tan(af)
        sf = math.sqrt(syf * syf + eps * eps)
        kf = mf(sf) / sf
        mxf, myf = 0.0, syf * kf
        sxr, syr = lam / (1.0 + lam), math.tan(ar) / (1.0 + lam)
        sr = math.sqrt(sxr * sxr + syr * syr + eps * eps)
        kr = mf(sr) / sr
        mxr, myr = sxr * kr, syr * kr
        a = mxf * math.cos(delta) - myf * math.sin(delta)
        X = m * g * (a * lr + mxr * lf) / (L + h_cg * (a - mxr))
        Fzf, Fzr = (m * g * lr - h_cg * X) / L, (m * g * lf + h_cg * X) / L
        Fxf, Fyf, Fxr, Fyr = Fzf * mxf, Fzf * myf, Fzr * mxr, Fzr * myr
        db = delta - beta
        out[3] = (Fxf * math.cos(db) - Fyf * math.sin(db) + Fxr * math.cos(beta) + Fyr * math.sin(beta)) / m
        out[4] = (Fxf * math.sin(db) + Fyf * math.cos(db) - Fxr * math.sin(beta) + Fyr * math.cos(beta)) / (m * v) - r
        out[5] = (lf * (Fyf * math.cos(delta) + Fxf * math.sin(delta)) - lr * Fyr) / Iz
        out[0] = x[3] * math.cos(x[2] + x[4])
        out[1] = x[3] * math.sin(x[2] + x[4])
        out[2] = x[5]

    @numba.njit(cache=False, fastmath=False)
    def batch(rows, res):
        n_s = STEPS + 1
        S = np.empty((n_s, 6))
        x, k1, k2, k3 = np.empty(6), np.empty(6), np.empty(6), np.empty(6)
        k4, f1, tmp = np.empty(6), np.empty(6), np.empty(6)
        for c in range(rows.shape[0]):
            d0, l0, dT, lT = rows[c, 3], rows[c, 4], rows[c, 5], rows[c, 6]
            x[:] = 0.0
            x[3], x[4], x[5] = rows[c, 0], rows[c, 1], rows[c, 2]
            S[0] = x
            rhs(x, d0, l0, k1)
            j_out = 0
            for j in range(n_rk):
                t = j * h
                wh, we, wn = min((t + 0.5 * h) / ramp_t, 1.0), min((t + h) / ramp_t, 1.0), min((j + 1) * h / ramp_t, 1.0)
                tmp[:] = x + (0.5 * h) * k1
                rhs(tmp, d0 + wh * (dT - d0), l0 + wh * (lT - l0), k2)
                tmp[:] = x + (0.5 * h) * k2
                rhs(tmp, d0 + wh * (dT - d0), l0 + wh * (lT - l0), k3)
                tmp[:] = x + h * k3
                rhs(tmp, d0 + we * (dT - d0), l0 + we * (lT - l0), k4)
                x1 = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
                rhs(x1, d0 + wn * (dT - d0), l0 + wn * (lT - l0), f1)
                for i in range(1, SUBSTEPS):
                    th = i / SUBSTEPS
                    t2, t3 = th * th, th * th * th
                    S[j_out + i] = ((2 * t3 - 3 * t2 + 1) * x + ((t3 - 2 * t2 + th) * h) * k1
                                    + (-2 * t3 + 3 * t2) * x1 + ((t3 - t2) * h) * f1)
                j_out += SUBSTEPS
                S[j_out] = x1
                x[:] = x1
                k1[:] = f1
            for k in range(K):
                res[c, k] = S[(k + 1) * STRIDE, 0]
                res[c, K + k] = S[(k + 1) * STRIDE, 1]
                res[c, 2 * K + k] = S[(k + 1) * STRIDE, 2]
            res[c, 3 * K], res[c, 3 * K + 1], res[c, 3 * K + 2] = S[-1, 3], S[-1, 4], S[-1, 5]
            res[c, 3 * K + 3], res[c, 3 * K + 4] = S[:, 3].min(), S[:, 3].max()
            stray, chord2 = 0.0, 0.0
            for j0 in range(0, STEPS, STRIDE):
                for ic in range(4):
                    cs, sn = math.cos(S[j0, 2]), math.sin(S[j0, 2])
                    ax = S[j0, 0] + ca_[ic] * cs - cb_[ic] * sn
                    ay = S[j0, 1] + ca_[ic] * sn + cb_[ic] * cs
                    cs, sn = math.cos(S[j0 + STRIDE, 2]), math.sin(S[j0 + STRIDE, 2])
                    ux = S[j0 + STRIDE, 0] + ca_[ic] * cs - cb_[ic] * sn - ax
                    uy = S[j0 + STRIDE, 1] + ca_[ic] * sn + cb_[ic] * cs - ay
                    L2 = ux * ux + uy * uy
                    chord2 = max(chord2, L2)
                    for j in range(j0 + 1, j0 + STRIDE):
                        cs, sn = math.cos(S[j, 2]), math.sin(S[j, 2])
                        px = S[j, 0] + ca_[ic] * cs - cb_[ic] * sn - ax
                        py = S[j, 1] + ca_[ic] * sn + cb_[ic] * cs - ay
                        tt = min(max((px * ux + py * uy) / max(L2, 1e-18), 0.0), 1.0)
                        stray = max(stray, math.sqrt((px - tt * ux) ** 2 + (py - tt * uy) ** 2))
            res[c, 3 * K + 5], res[c, 3 * K + 6] = stray, math.sqrt(chord2)

    return batch


def median_ms(fn, repeats: int, inner: int = 50) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(inner):
            fn()
        ts.append((time.process_time() - t0) / inner * 1e3)
    return float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    try:
        import numba
    except ImportError:                     # optional: `make bench` goes on without it
        print("bench_numba: skipped, numba is not installed (see bench/bench_numba.py to run it)")
        return
    veh, sur = load_vehicle(), load_surface()
    tm = TransientModel(veh, sur, DT, STEPS, RAMP, compiled=True, substeps=SUBSTEPS, check_stride=STRIDE)
    if tm._columns is None:
        print(f"bench_numba: the CasADi route is not compiled ({tm.compiled.reason})", file=sys.stderr)
        raise SystemExit(2)
    D_, L_ = np.meshgrid(np.linspace(-veh.delta_max_rad, veh.delta_max_rad, 9),
                         np.linspace(veh.lam_min, veh.lam_max, 5), indexing="ij")
    dT, lT = np.append(D_.ravel(), 0.05), np.append(L_.ravel(), 0.5)
    rows = np.ascontiguousarray(tm._inputs_matrix(12.0, -0.45, 0.7, 0.05, 0.5, dT, lT).T)
    K = STEPS // STRIDE
    kernel = make_kernel(veh, sur)
    res = np.empty((rows.shape[0], 3 * K + 7))
    t0 = time.perf_counter()
    kernel(rows, res)
    jit_s = time.perf_counter() - t0
    ref = tm._columns(rows)[:, :3 * K + 7]
    gap = float(np.max(np.abs(res - ref)))
    if not gap <= 1e-9:
        print(f"bench_numba: the numba kernel is {gap:.3g} from the compiled summary (more than 1e-9)", file=sys.stderr)
        raise SystemExit(1)
    t_nb = median_ms(lambda: kernel(rows, res), args.repeats)
    t_c = median_ms(lambda: tm._columns(rows), args.repeats)
    print(f"transient batch, {rows.shape[0]} children (numba {numba.__version__}, largest gap to the compiled "
          f"summary {gap:.1e}): numba {t_nb:.3f} ms ({t_nb / t_c:.2f} x), CasADi C {t_c:.3f} ms (1.0 x); "
          f"numba's first call (JIT) {jit_s:.1f} s")


if __name__ == "__main__":
    main()
