"""planner.ramp_kernel: the compiled per-child rules of the ramp families
against the numpy rules of PrimitiveLibrary (the reference)."""
import copy
import dataclasses

import numpy as np
import pytest

from esm.common.compiled import find_compiler
from esm.params import load_surface, load_vehicle
from planner.config import load_planner_config
from planner.primitives import Family, PrimitiveLibrary, StartKey
from planner.ramp_kernel import RampKernel

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


@pytest.fixture(scope="module")
def libs(manifold):
    veh, sur, cfg = load_vehicle(), load_surface(), load_planner_config()
    return (PrimitiveLibrary(manifold, veh, sur, cfg, compiled=False),
            PrimitiveLibrary(manifold, veh, sur, cfg, compiled=True, threads=2))


def _starts(manifold, n=40, seed=5):
    """Starts across the manifold (equilibria with their inputs) and near
    straight driving."""
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(manifold.v_mps), n, replace=False)
    keys = [StartKey(float(manifold.v_mps[i]), float(manifold.beta_rad[i]), float(manifold.yaw_rate_radps[i]),
                     float(manifold.delta_rad[i]), float(manifold.lam[i])) for i in idx]
    keys += [StartKey(12.0, 0.0, 0.0, 0.0, 0.0), StartKey(8.0, 0.05, -0.1, 0.02, 0.1)]
    return keys


def _ramp_rows(lib, k):
    """The ramp families' samples (V, B, R) of start k, bicycle rows included."""
    fam, v1, b1, r1, d1, ls, l1 = lib._ramp_targets(k)
    V, B, R, _, _ = lib._ramps(k, v1, b1, r1, d1, ls, l1)
    bike = lib._bicycle(k)
    if bike is not None:
        V, B, R = np.vstack([V, bike[2]]), np.vstack([B, bike[3]]), np.vstack([R, bike[4]])
    return V, B, R


@needs_cc
def test_kernel_poses_and_stray_are_the_numpy_rules(libs, manifold):
    """Poses: the same arithmetic, bit for bit; stray and chord to 1e-12 m;
    the drivability verdict with the compiled gap is the numpy rule's on
    every child, and the gaps agree to rounding."""
    ref, _ = libs
    kernel = RampKernel(ref.vehicle, ref.surface, ref.dt, ref.M, ref.check_stride, ref._input_grid)
    assert all(c.compiled for c in kernel.compiled)
    fast = copy.copy(ref)
    fast.ramp_kernel = kernel
    n_rows = n_ok = 0
    rng = np.random.default_rng(3)
    for k in _starts(manifold):
        V, B, R = _ramp_rows(ref, k)
        if len(V) == 0:
            continue
        got = kernel.poses(V, B, R)
        X, Y, psi = ref._poses(V, B, R)
        ci = ref.check_idx
        np.testing.assert_array_equal(got.xc_m, X[:, ci])
        np.testing.assert_array_equal(got.yc_m, Y[:, ci])
        np.testing.assert_array_equal(got.psic_rad, psi[:, ci])
        stray, chord = ref._between_checks(X, Y, psi)
        np.testing.assert_allclose(got.stray_m, stray, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got.chord_m, chord, rtol=0, atol=1e-12)
        ok = ref.drivable(V, B, R)
        np.testing.assert_array_equal(fast.drivable(V, B, R), ok)
        v, b, r = V[:, 10], B[:, 10], R[:, 10]
        nl, nt = rng.normal(0, 3, len(v)), rng.normal(0, 3, len(v))
        np.testing.assert_allclose(kernel.gap2(v, b, r, nl, nt), ref._grid_gap2(v, b, r, nl, nt), rtol=1e-9, atol=1e-12)
        n_rows += len(V); n_ok += int(ok.sum())
    assert n_rows > 500 and 0 < n_ok < n_rows            # both verdicts occur


@needs_cc
def test_kernel_compiled_equals_its_virtual_machine(libs):
    ref, _ = libs
    kw = dict(vehicle=ref.vehicle, surface=ref.surface, dt_s=ref.dt, steps=ref.M, check_stride=ref.check_stride,
              input_grid=ref._input_grid)
    V, B, R = _ramp_rows(ref, StartKey(10.0, -0.3, 0.6, 0.05, 0.4))
    fast, vm = RampKernel(compiled=True, **kw), RampKernel(compiled=False, **kw)
    a, b = fast.poses(V, B, R), vm.poses(V, B, R)
    for f in dataclasses.fields(a):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name))
    np.testing.assert_array_equal(fast.gap2(V[:, 5], B[:, 5], R[:, 5], V[:, 1], B[:, 2]),
                                  vm.gap2(V[:, 5], B[:, 5], R[:, 5], V[:, 1], B[:, 2]))


@needs_cc
def test_compiled_library_gives_the_reference_batches(libs, manifold):
    """The compiled library (transient rows on two threads, ramp rules in C)
    gives the reference library's children: the same rows, families and end
    states, and the same check poses and strays to rounding."""
    ref, fast = libs
    for k in _starts(manifold, n=12, seed=9):
        a, b = ref._compute(k), fast._compute(k)
        np.testing.assert_array_equal(a.family, b.family)
        for f in ("v_mps", "beta_rad", "r_radps", "delta_rad", "lam", "x_m", "y_m", "psi_rad", "xc_m", "yc_m"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
        np.testing.assert_allclose(a.stray_m, b.stray_m, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.corner_x_m, b.corner_x_m, rtol=0, atol=0)
        assert np.any(a.family == Family.TRANSIENT)


def test_a_check_stride_that_does_not_divide_the_steps_is_refused(vehicle, gravel):
    grid = (np.array([0.0]), np.array([0.0]))
    with pytest.raises(ValueError, match="check_stride"):
        RampKernel(vehicle, gravel, 0.02, 40, 7, grid, compiled=False)
