"""Known-answer tests of the motion primitives."""
import numpy as np
import pytest

from esm.limits import longitudinal_limits
from esm.params import load_surface, load_vehicle
from planner.config import load_planner_config
from planner.primitives import Family, PrimitiveLibrary, StartKey


@pytest.fixture(scope="module")
def lib(manifold):
    veh, sur = load_vehicle(), load_surface()
    return PrimitiveLibrary(manifold, veh, sur, load_planner_config())


def test_straight_family_at_top_speed(lib):
    vmax = lib.vehicle.v_max_mps
    b = lib.batch(StartKey(vmax, 0.0, 0.0, 0.0, 0.0))
    st = b.family == Family.STRAIGHT
    assert np.any(st)
    assert np.all(b.beta_rad[st] == 0.0) and np.all(b.r_radps[st] == 0.0)
    assert np.all(b.v_mps[st] <= vmax)
    hold = st & (b.v_mps == vmax)
    assert np.count_nonzero(hold) == 1
    i = int(np.flatnonzero(hold)[0])
    assert b.x_m[i] == pytest.approx(vmax * lib.Ts, abs=1e-9)
    assert b.y_m[i] == pytest.approx(0.0, abs=1e-12) and b.psi_rad[i] == 0.0


def test_speed_changes_use_the_real_limits(lib):
    lim = longitudinal_limits(lib.vehicle, lib.surface)
    b = lib.batch(StartKey(15.0, 0.0, 0.0, 0.0, 0.0))
    dv = (b.v_mps - 15.0)[b.family != Family.TRANSIENT]       # the transients are the model itself
    assert dv.max() <= lim.accel_max_mps2 * lib.Ts + 1e-9
    assert -dv.min() <= lim.brake_max_mps2 * lib.Ts + 1e-9
    st = b.family[b.family != Family.TRANSIENT] == Family.STRAIGHT
    # The straight family reaches (nearly) the full limits, not a timid step.
    assert dv[st].max() > 0.95 * lim.accel_max_mps2 * lib.Ts
    assert -dv[st].min() > 0.95 * lim.brake_max_mps2 * lib.Ts
    # Accelerating straight primitives carry a positive rear slip, braking a negative one.
    lam = b.lam[b.family != Family.TRANSIENT]
    assert np.all(lam[st][dv[st] > 0.5] > 0) and np.all(lam[st][dv[st] < -0.5] < 0)


def test_esm_targets_are_on_the_manifold(lib):
    b = lib.batch(StartKey(8.0, -0.5, 0.5, 0.05, 0.5))
    esm = b.family == Family.ESM
    assert np.count_nonzero(esm) > 5
    assert np.all(b.beta_rad[esm] * b.r_radps[esm] < 0)
    v, d, lam, valid = lib.maps.lookup(b.beta_rad[esm], b.r_radps[esm])
    assert np.all(valid)
    offsets = np.asarray(lib.config.primitives.esm_speed_offsets_mps)
    dv = b.v_mps[esm] - v                     # the ESM speed plus one of the configured offsets
    assert np.all(np.min(np.abs(dv[:, None] - offsets[None, :]), axis=1) < 1e-9)
    assert np.allclose(b.delta_rad[esm], d) and np.allclose(b.lam[esm], lam)
    assert np.all(np.abs(v / b.r_radps[esm]) >= 10.0 - 1e-6)        # |R| >= 10 m on the manifold
    # Far from straight driving there are no straight or bicycle children.
    assert not np.any(b.family == Family.BICYCLE)


def test_bicycle_children_near_straight_driving(lib):
    b = lib.batch(StartKey(10.0, 0.0, 0.0, 0.0, 0.0))
    bk = b.family == Family.BICYCLE
    assert np.any(bk)
    assert np.all(np.abs(b.beta_rad[bk]) < lib.config.primitives.bicycle_beta_lin_rad)
    assert np.all(np.abs(b.r_radps[bk]) < lib.config.primitives.bicycle_r_lin_radps)
    d_lo, d_hi = lib.bicycle_inputs[0].min(), lib.bicycle_inputs[0].max()
    assert np.all((b.delta_rad[bk] >= d_lo) & (b.delta_rad[bk] <= d_hi))
    # Left steering turns left.
    left = bk & (b.delta_rad > 0.01)
    if np.any(left):
        assert np.all(b.r_radps[left] > 0) and np.all(b.y_m[left] > 0)


def test_batch_is_cached_and_fine_samples_agree(lib):
    k = StartKey(12.0, 0.0, 0.0, 0.0, 0.0)
    b1 = lib.batch(k)
    assert lib.batch(k) is b1
    for i in range(len(b1)):
        fs = lib.fine(k, i)
        assert fs.x_m[-1] == b1.x_m[i] and fs.y_m[-1] == b1.y_m[i] and fs.psi_rad[-1] == b1.psi_rad[i]
        assert fs.x_m[lib.check_idx[0]] == b1.xc_m[i, 0]
        assert fs.v_mps[0] == 12.0


def test_fine_samples_are_cached_and_read_only(lib):
    """A plan asks for its primitives again in the next cycles: the fine
    samples are computed once per (start, child) and cannot be changed."""
    k = StartKey(11.0, 0.0, 0.0, 0.0, 0.0)
    b = lib.batch(k)
    i = int(np.flatnonzero(b.family == Family.STRAIGHT)[0])
    first = lib.fine(k, i)
    assert lib.fine(k, i) is first
    with pytest.raises(ValueError):
        first.v_mps[0] = 0.0


def test_rate_limited_keeps_the_ends_and_the_limit(lib):
    """The projection of an input sequence onto the rate limit: the ends are
    kept, every step is within the limit, and a sequence already within it
    is unchanged."""
    M, dt = lib.M, lib.dt
    rate = 3.0
    u = np.zeros(M + 1)
    u[1:-1], u[-1] = 0.4, -0.5                 # jumps of 0.4 and 0.9 rad at the ends
    out = lib.rate_limited(u, rate)
    assert out[0] == 0.0 and out[-1] == -0.5
    assert np.max(np.abs(np.diff(out))) <= rate * dt + 1e-12
    # the middle, which both ends can reach at the limit, keeps the wanted 0.4
    assert out[M // 2] == pytest.approx(0.4)
    smooth = 0.3 * np.sin(np.linspace(0.0, np.pi, M + 1))
    np.testing.assert_array_equal(lib.rate_limited(smooth, rate), smooth)


def test_every_family_ramps_its_inputs_within_the_rate_limits(lib, manifold):
    """Fine samples of every child of a drifting start and of a straight
    start: the first sample holds the start's inputs and no step of either
    input is faster than the configured limits."""
    p = lib.config.primitives
    v, d, lam, ok = lib.maps.lookup(np.array([0.4]), np.array([-0.5]))
    assert ok[0]
    starts = [StartKey(float(v[0]), 0.4, -0.5, float(d[0]), float(lam[0])),
              StartKey(12.0, 0.0, 0.0, 0.0, 0.0), StartKey(12.0, 0.0, 0.0, 0.05, 0.04)]
    seen = set()
    for k in starts:
        b = lib.batch(k)
        for i in range(len(b)):
            fs = lib.fine(k, i)
            seen.add(int(b.family[i]))
            assert fs.delta_rad[0] == pytest.approx(k.delta_rad, abs=1e-12)
            assert fs.lam[0] == pytest.approx(k.lam, abs=1e-12)
            assert fs.delta_rad[-1] == pytest.approx(b.delta_rad[i], abs=1e-12)
            assert np.max(np.abs(np.diff(fs.delta_rad))) <= p.delta_rate_max_radps * lib.dt + 1e-9
            assert np.max(np.abs(np.diff(fs.lam))) <= p.lam_rate_max_ps * lib.dt + 1e-9
    assert seen == {Family.ESM, Family.STRAIGHT, Family.BICYCLE, Family.TRANSIENT}


def test_bicycle_children_need_a_start_inside_the_linear_region(lib):
    """The linear tyres hold only for the linear region's inputs: a start
    under full wheel spin has no bicycle children (its inputs would ramp
    from there), the same state with small inputs has."""
    lam_spin = lib.vehicle.lam_max
    spin = lib.batch(StartKey(10.0, 0.0, 0.0, 0.0, lam_spin))
    calm = lib.batch(StartKey(10.0, 0.0, 0.0, 0.0, 0.04))
    assert not np.any(spin.family == Family.BICYCLE)
    assert np.any(calm.family == Family.BICYCLE)


@pytest.fixture(scope="module")
def tracked_lib(manifold):
    """The library a tracked car's planner uses (``lagged``: the closed-loop changes of
    :func:`planner.drive.plant_limited_config`)."""
    from planner.drive import plant_limited_config
    from planner.plant import load_plant

    cfg = plant_limited_config(load_planner_config(), load_plant("lagged"))
    return PrimitiveLibrary(manifold, load_vehicle(), load_surface(), cfg)


def test_a_straight_slip_ramp_is_a_full_reference(lib, tracked_lib):
    """From full throttle on the straight (lam at the traction peak), the
    straight family's hardest braking child: fed to the full model, its
    inputs reproduce its speed with ``straight_slip_ramp`` (the slip ramps
    down at its rate limit, 0.4 s, and the speed follows the straight-line
    acceleration along the ramp), but not with the constant-rate speed of
    the default, which brakes from the first sample."""
    from esm.model import StateIndex as S
    from esm.simulate import simulate

    veh, sur = lib.vehicle, lib.surface
    assert tracked_lib.config.primitives.straight_slip_ramp and not lib.config.primitives.straight_slip_ramp
    lim = longitudinal_limits(veh, sur)
    k = StartKey(15.0, 0.0, 0.0, 0.0, float(lim.lam_accel))
    gaps = {}
    for name, lb in (("constant", lib), ("ramp", tracked_lib)):
        b = lb.batch(k)
        st = np.flatnonzero(b.family == Family.STRAIGHT)
        i = int(st[np.argmin(b.v_mps[st])])                    # the hardest braking straight child
        fs = lb.fine(k, i)
        t = np.arange(lb.M + 1) * lb.dt
        x0 = np.array([0.0, 0.0, 0.0, k.v_mps, 0.0, 0.0])
        sim = simulate(veh, sur, x0, t, np.column_stack([fs.delta_rad, fs.lam]))
        gaps[name] = float(np.max(np.abs(sim.states[:, S.V] - fs.v_mps)))
        if name == "ramp":
            # The slip leaves the traction peak at the rate limit, and the end lies on the speed lattice.
            assert np.max(np.abs(np.diff(fs.lam))) <= lb.config.primitives.lam_rate_max_ps * lb.dt + 1e-12
            assert fs.lam[0] == pytest.approx(k.lam) and fs.lam[-1] < 0.0
            q = lb.config.primitives.lattice_v_mps
            assert b.v_mps[i] / q == pytest.approx(round(b.v_mps[i] / q), abs=1e-9)
            # Full braking comes only after the slip has come down: less speed lost than the limit allows.
            assert 15.0 - b.v_mps[i] < lim.brake_max_mps2 * lb.Ts
    assert gaps["ramp"] < 0.02
    assert gaps["constant"] > 0.3


def test_a_start_just_above_top_speed_has_children_for_a_tracked_car(lib, tracked_lib):
    """A measured car 0.02 m/s above the 30 m/s top speed, turning a little
    (BrandsHatch under ``lagged``): no child stays at or below the top
    speed, so the plain library has none; the tracked car's transients may
    go ``closed_loop.speed_margin_mps`` (0.5 m/s) above it."""
    k = StartKey(lib.vehicle.v_max_mps + 0.02, -0.10, 0.13, -0.08, -0.01)
    assert len(lib.batch(k)) == 0
    b = tracked_lib.batch(k)
    margin = tracked_lib.config.primitives.transient_speed_margin_mps
    assert margin == 0.5 and np.count_nonzero(b.family == Family.TRANSIENT) > 10
    assert np.all(b.v_mps <= lib.vehicle.v_max_mps + margin + 1e-9)



def test_a_tracked_car_drops_transients_drifting_past_the_peak_bound(manifold, lib, tracked_lib):
    """A left-hand drift at beta -0.9 rad, 14 m/s: some transients swing
    their side-slip past 1.2 rad within the primitive and still end within
    the end bound. The tracked library (``closed_loop.transient_beta_peak_max_rad``
    = 1.2 rad) drops exactly those: its transients are those of the same
    library without the peak bound whose largest |beta| over every output
    sample is at most 1.2 rad. The plain library's peak bound is off (0)."""
    import dataclasses

    peak = tracked_lib.config.primitives.transient_beta_peak_max_rad
    assert peak == 1.2 and lib.config.primitives.transient_beta_peak_max_rad == 0.0
    cfg = tracked_lib.config
    free = PrimitiveLibrary(manifold, tracked_lib.vehicle, tracked_lib.surface, dataclasses.replace(
        cfg, primitives=dataclasses.replace(cfg.primitives, transient_beta_peak_max_rad=0.0)))
    k = StartKey(14.0, -0.9, 1.0, 0.3, 1.0)

    def transients(lb):
        b = lb.batch(k)
        idx = np.flatnonzero(b.family == Family.TRANSIENT)
        peaks = [float(np.max(np.abs(lb.fine(k, int(i)).beta_rad))) for i in idx]
        return {(float(b.delta_rad[i]), float(b.lam[i])): p for i, p in zip(idx, peaks)}

    bounded, unbounded = transients(tracked_lib), transients(free)
    assert any(p > peak for p in unbounded.values()), "the start should have children past the bound"
    assert bounded and set(bounded) == {u for u, p in unbounded.items() if p <= peak}
    assert max(bounded.values()) <= peak


@pytest.mark.parametrize("key", [StartKey(8.0, -0.5, 0.5, 0.05, 0.5), StartKey(6.0, 0.0, 0.0, 0.0, 0.0)])
def test_every_child_carries_its_peak_sideways_speed(manifold, lib, tracked_lib, key):
    """With a sideways-speed bound (a tracked car's library has
    ``closed_loop.side_speed_max_mps`` = 20 m/s) each child's
    ``side_speed_max_mps`` is the largest ``v |sin(beta)|`` over its samples
    at every integration step (the search bounds it), in every family: here
    the ideal car's library with the bound, in a left-hand drift at 8 m/s
    (ESM moves and transients) and straight driving at 6 m/s (straight
    ramps, the linear bicycle's children and transients). Without a bound
    (the ideal car's default) the library skips the sines (NaN)."""
    assert tracked_lib.config.primitives.side_speed_max_mps == 20.0
    assert lib.config.primitives.side_speed_max_mps == 0.0 and np.isnan(lib.batch(key).side_speed_max_mps).all()
    lib = PrimitiveLibrary(manifold, load_vehicle(), load_surface(),
                           load_planner_config().replace(primitives={"side_speed_max_mps": 20.0}))
    b = lib.batch(key)
    peaks = np.array([np.max(np.abs(fs.v_mps * np.sin(fs.beta_rad)))
                      for fs in (lib.fine(key, i) for i in range(len(b)))])
    np.testing.assert_allclose(b.side_speed_max_mps, peaks, rtol=0.0, atol=1e-9)
    assert np.all(b.side_speed_max_mps >= abs(key.v_mps * np.sin(key.beta_rad)) - 1e-12)   # the start is a sample
    families = set(b.family.tolist())
    assert families >= ({Family.ESM, Family.TRANSIENT} if key.beta_rad else
                        {Family.STRAIGHT, Family.BICYCLE, Family.TRANSIENT})
    if not key.beta_rad:                        # straight ahead, the straight family never slides
        assert np.all(b.side_speed_max_mps[b.family == Family.STRAIGHT] == 0.0)
