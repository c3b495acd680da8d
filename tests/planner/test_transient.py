"""Full-model transient primitives (planner.transient) against the model."""
import numpy as np
import pytest

from esm.model import StateIndex as S
from esm.simulate import simulate
from planner.transient import TransientModel, input_profile

DT, STEPS, RAMP = 0.02, 40, 10


@pytest.fixture(scope="module")
def model(vehicle, gravel):
    return TransientModel(vehicle, gravel, DT, STEPS, RAMP)


def _equilibrium(manifold, R_m, beta_rad):
    """The manifold's equilibrium nearest to (R, beta)."""
    i = int(np.argmin(np.abs(manifold.R_m - R_m) / abs(R_m) + np.abs(manifold.beta_rad - beta_rad)))
    return (manifold.v_mps[i], manifold.beta_rad[i], manifold.yaw_rate_radps[i], manifold.delta_rad[i],
            manifold.lam[i], manifold.R_m[i])


def test_input_profile_ramps_then_holds():
    u = input_profile(np.array([0.1, -0.2]), np.array([0.5, 0.2]), 40, 10)
    np.testing.assert_allclose(u[:, 0], [0.1, -0.2])
    np.testing.assert_allclose(u[:, 5], [0.3, 0.0])
    np.testing.assert_allclose(u[:, 10:], np.array([[0.5], [0.2]]) * np.ones(31))


def test_holding_an_equilibrium_stays_there(model, manifold):
    v, b, r, d, lam, R = _equilibrium(manifold, -15.0, 0.4)
    ro = model.rollouts(v, b, r, d, lam, np.array([d]), np.array([lam]))
    st = ro.states[0]
    assert np.max(np.abs(st[:, S.V] - v)) < 1e-6
    assert np.max(np.abs(st[:, S.BETA] - b)) < 1e-6
    assert np.max(np.abs(st[:, S.R] - r)) < 1e-6
    # and the CoG runs on the circle of radius R = v / r about (0, R) in the start frame
    # (the velocity points at beta from the body axis, so the centre is rotated by beta)
    cx, cy = -R * np.sin(b), R * np.cos(b)
    np.testing.assert_allclose(np.hypot(st[:, S.X] - cx, st[:, S.Y] - cy), abs(R), atol=1e-4)


def test_rollouts_match_the_simulator(model, vehicle, gravel):
    dT = np.array([-0.6, -0.2, 0.0, 0.3, 0.6])
    lT = np.array([-0.5, 0.0, 0.4, 1.0, 1.5])
    ro = model.rollouts(12.0, -0.45, 0.7, 0.05, 0.5, dT, lT)
    t = np.arange(STEPS + 1) * DT
    for i in range(len(dT)):
        u = np.column_stack([ro.delta_rad[i], ro.lam[i]])
        sim = simulate(vehicle, gravel, ro.states[i, 0], t, u, dt_max_s=0.002)     # 10x finer steps
        end_err = np.abs(sim.states[-1] - ro.states[i, -1])
        assert np.hypot(end_err[S.X], end_err[S.Y]) < 0.01
        assert end_err[S.PSI] < 0.005 and end_err[S.BETA] < 0.005
        # with the simulator on the same step the arithmetic is the same
        same = simulate(vehicle, gravel, ro.states[i, 0], t, u, dt_max_s=DT)
        np.testing.assert_allclose(same.states, ro.states[i], rtol=0, atol=1e-9)


def test_a_deep_drift_unwinds_within_two_primitives(model, manifold, vehicle):
    """From the beta = -0.6 equilibrium on a left turn of about 25 m, two
    ramp-and-hold primitives over the input grid reach |beta| < 0.1."""
    v, b, r, d, lam, _ = _equilibrium(manifold, 24.7, -0.6)
    assert b == pytest.approx(-0.6, abs=0.02)
    dT = np.repeat(np.linspace(-vehicle.delta_max_rad, vehicle.delta_max_rad, 9), 5)
    lT = np.tile(np.linspace(vehicle.lam_min, vehicle.lam_max, 5), 9)
    first = model.rollouts(v, b, r, d, lam, dT, lT)
    assert np.min(np.abs(first.states[:, -1, S.BETA])) > 0.1        # one primitive is not enough
    best = np.inf
    for i in range(len(dT)):
        e = first.states[i, -1]
        if not vehicle.v_min_mps <= e[S.V] <= vehicle.v_max_mps:
            continue
        second = model.rollouts(e[S.V], e[S.BETA], e[S.R], dT[i], lT[i], dT, lT)
        ok = second.states[:, :, S.V].min(axis=1) >= vehicle.v_min_mps
        best = min(best, float(np.min(np.abs(second.states[ok, -1, S.BETA]))))
    assert best < 0.1


def test_compiled_batch_equals_the_virtual_machine(vehicle, gravel, tmp_path):
    """The planner's batches run compiled (serially or on two threads); the
    summaries are the virtual machine's, bit for bit, and the one-child path
    of the fine samples holds the same numbers."""
    C = 46
    kw = dict(substeps=2, check_stride=5, cache_dir=tmp_path)
    vm = TransientModel(vehicle, gravel, DT, STEPS, RAMP, compiled=False, **kw)
    dT = np.linspace(-vehicle.delta_max_rad, vehicle.delta_max_rad, C)
    lT = np.linspace(vehicle.lam_min, vehicle.lam_max, C)[::-1]
    start = (12.0, -0.45, 0.7, 0.05, 0.5)
    ref = vm.summaries(*start, dT, lT)
    for threads in (1, 2):
        tm = TransientModel(vehicle, gravel, DT, STEPS, RAMP, compiled=True, threads=threads, **kw)
        got = tm.summaries(*start, dT, lT)
        if tm.compiled.compiled:
            for f in ("xc_m", "yc_m", "psic_rad", "v_end_mps", "beta_end_rad", "stray_m", "chord_m", "v_min_mps"):
                np.testing.assert_array_equal(getattr(got, f), getattr(ref, f))
    one = vm.rollouts(*start, dT[7:8], lT[7:8])                       # one child: the fine samples' path
    np.testing.assert_array_equal(one.states[0, 5::5, S.X], ref.xc_m[7])
    np.testing.assert_array_equal(one.states[0, -1, S.BETA], ref.beta_end_rad[7])


def test_rk4_substeps_with_hermite_samples_match_the_simulator(vehicle, gravel):
    """RK4 at 0.04 s (the default): the RK4 nodes are the simulator's on the
    same step, and every output sample (nodes and Hermite samples between
    them) is within 1 cm and 0.005 rad of a 20x finer simulation."""
    tm = TransientModel(vehicle, gravel, DT, STEPS, RAMP, substeps=2)
    dT = np.array([-0.6, -0.2, 0.0, 0.3, 0.6])
    lT = np.array([-0.5, 0.0, 0.4, 1.0, 1.5])
    ro = tm.rollouts(12.0, -0.45, 0.7, 0.05, 0.5, dT, lT)
    t = np.arange(STEPS + 1) * DT
    for i in range(len(dT)):
        u = np.column_stack([ro.delta_rad[i], ro.lam[i]])
        nodes = simulate(vehicle, gravel, ro.states[i, 0], t[::2], u[::2], dt_max_s=2 * DT)
        np.testing.assert_allclose(ro.states[i, ::2], nodes.states, rtol=0, atol=1e-9)
        fine = simulate(vehicle, gravel, ro.states[i, 0], t, u, dt_max_s=0.001)
        err = np.abs(fine.states - ro.states[i])
        assert np.max(np.hypot(err[:, S.X], err[:, S.Y])) < 0.01
        assert np.max(err[:, S.PSI]) < 0.005 and np.max(err[:, S.BETA]) < 0.005


def test_summaries_are_the_rollouts_at_the_checks(vehicle, gravel):
    """The search's summaries (compiled path) hold the rollouts' own numbers
    at the check sub-steps and the end, and the stray equals the numpy rule
    of PrimitiveLibrary._between_checks to 1e-12 m."""
    from planner.primitives import PrimitiveLibrary
    stride = 5
    tm = TransientModel(vehicle, gravel, DT, STEPS, RAMP, substeps=2, check_stride=stride)
    dT = np.array([-0.6, -0.2, 0.0, 0.3, 0.6])
    lT = np.array([-0.5, 0.0, 0.4, 1.0, 1.5])
    ro = tm.rollouts(12.0, -0.45, 0.7, 0.05, 0.5, dT, lT)
    sm = tm.summaries(12.0, -0.45, 0.7, 0.05, 0.5, dT, lT)
    ci = np.arange(stride, STEPS + 1, stride)
    np.testing.assert_array_equal(sm.xc_m, ro.states[:, ci, S.X])
    np.testing.assert_array_equal(sm.psic_rad, ro.states[:, ci, S.PSI])
    np.testing.assert_array_equal(sm.beta_end_rad, ro.states[:, -1, S.BETA])
    np.testing.assert_array_equal(sm.v_min_mps, ro.states[:, :, S.V].min(axis=1))
    np.testing.assert_array_equal(sm.beta_absmax_rad, np.abs(ro.states[:, :, S.BETA]).max(axis=1))
    lib = PrimitiveLibrary.__new__(PrimitiveLibrary)          # only the geometry of the stray rule
    lib.vehicle, lib.check_stride, lib.check_idx = vehicle, stride, ci
    stray, chord = lib._between_checks(ro.states[:, :, S.X], ro.states[:, :, S.Y], ro.states[:, :, S.PSI])
    assert np.all(stray > 0.0)
    np.testing.assert_allclose(sm.stray_m, stray, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sm.chord_m, chord, rtol=0, atol=1e-12)


def test_rate_limited_ramps_take_longer_and_stay_exact(vehicle, gravel):
    """Under rate limits a large input change ramps for longer (whole RK4
    steps), never faster than the limit; a target beyond the limit's reach
    within the primitive is moved towards the start; the states still match
    a fine simulation of the reported inputs."""
    rate_d, rate_l = 3.0, 5.0
    tm = TransientModel(vehicle, gravel, DT, STEPS, RAMP, substeps=2, delta_rate_max_radps=rate_d,
                        lam_rate_max_ps=rate_l)
    free = TransientModel(vehicle, gravel, DT, STEPS, RAMP, substeps=2)
    dT = np.array([0.6, -0.6, 0.1])
    lT = np.array([1.5, -0.5, 0.2])
    ro = tm.rollouts(12.0, 0.3, -0.5, -0.5, 0.0, dT, lT)
    for u, rate in ((ro.delta_rad, rate_d), (ro.lam, rate_l)):
        assert np.max(np.abs(np.diff(u, axis=1))) <= rate * DT + 1e-9
    # 1.1 rad at 3 rad/s: 0.3667 s, rounded up to 0.40 s (10 RK4 steps of 0.04 s)
    n_delta, n_lam = tm.ramp_steps_of(-0.5, 0.0, dT, lT)
    np.testing.assert_array_equal(n_delta, [20, 10, 10])      # 0.6 rad: 0.2 s, the ramp time
    np.testing.assert_array_equal(n_lam, [16, 10, 10])      # 1.5 at 5/s: 0.3 s -> 16 steps (0.32 s)
    np.testing.assert_allclose(ro.delta_rad[0, 20:], 0.6, rtol=0, atol=1e-15)
    # without limits the same targets ramp in RAMP steps
    ro_free = free.rollouts(12.0, 0.3, -0.5, -0.5, 0.0, dT, lT)
    np.testing.assert_allclose(ro_free.delta_rad[0, RAMP:], 0.6, rtol=0, atol=1e-15)
    assert np.max(np.abs(np.diff(ro_free.delta_rad, axis=1))) > 1.5 * rate_d * DT     # 5.5 rad/s
    t = np.arange(STEPS + 1) * DT
    for i in range(len(dT)):
        u = np.column_stack([ro.delta_rad[i], ro.lam[i]])
        sim = simulate(vehicle, gravel, ro.states[i, 0], t, u, dt_max_s=0.002)
        err = np.abs(sim.states[-1] - ro.states[i, -1])
        assert np.hypot(err[S.X], err[S.Y]) < 0.01 and err[S.PSI] < 0.005
    # beyond reach: 0.8 s at 0.5 rad/s covers 0.4 rad, so -0.5 -> 0.6 ends at -0.1
    slow = TransientModel(vehicle, gravel, DT, STEPS, RAMP, substeps=2, delta_rate_max_radps=0.5)
    d_reach, _ = slow.reachable_targets(-0.5, 0.0, dT, lT)
    np.testing.assert_allclose(d_reach, [-0.1, -0.6, -0.1])
    summ = slow.summaries(12.0, 0.3, -0.5, -0.5, 0.0, dT, lT)
    np.testing.assert_allclose(summ.delta_end_rad, d_reach)


def test_input_profile_never_leaves_the_segment_between_its_ends():
    """The linear blend rounds; the profile is kept between its ends, so a
    ramp from the box's edge to the box's edge stays exactly on it (found on
    a U-turn plan whose steering read -0.6000000000000001 against a 0.6 rad
    bound)."""
    prof = input_profile(np.array([-0.6, -0.6, 0.1]), np.array([-0.6, 0.3, -0.6]), 40, np.array([5, 7, 40]))
    assert np.all(prof[0] == -0.6)
    assert np.all((prof[1] >= -0.6) & (prof[1] <= 0.3)) and prof[1, -1] == 0.3
    assert np.all((prof[2] >= -0.6) & (prof[2] <= 0.1)) and prof[2, 0] == 0.1 and prof[2, -1] == -0.6
