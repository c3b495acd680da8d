"""Equilibria, the manifold file and its maps, the longitudinal limits."""
import dataclasses

import numpy as np
import pytest

from esm.equilibria import BuildSettings, solve_point
from esm.limits import longitudinal_limits
from esm.manifold import Manifold, load_or_build
from esm.model import dynamics, magic_formula


def test_every_saved_equilibrium_is_steady(vehicle, gravel, manifold):
    d = dynamics(vehicle, gravel, manifold.v_mps, manifold.beta_rad, manifold.yaw_rate_radps,
                 manifold.delta_rad, manifold.lam)
    assert np.max(np.abs(d.v_dot)) <= 1e-6 * vehicle.gravity_mps2
    assert np.max(np.abs(d.beta_dot)) <= 1e-6
    assert np.max(np.abs(d.r_dot)) <= 1e-6
    np.testing.assert_allclose(manifold.yaw_rate_radps, manifold.v_mps / manifold.R_m, rtol=1e-14)


def test_manifold_extent_and_rules(vehicle, manifold):
    assert len(manifold) >= 1000
    assert np.min(np.abs(manifold.R_m)) == pytest.approx(10.0)
    assert np.max(np.abs(manifold.R_m)) >= 200.0
    assert np.any(manifold.R_m > 0) and np.any(manifold.R_m < 0)
    assert np.all(manifold.beta_rad * manifold.yaw_rate_radps < 0)        # paper rule ii
    assert np.all(np.abs(manifold.delta_rad) <= vehicle.delta_max_rad)
    assert np.all((manifold.lam >= vehicle.lam_min) & (manifold.lam <= vehicle.lam_max))
    assert np.all((manifold.v_mps >= vehicle.v_min_mps) & (manifold.v_mps <= vehicle.v_max_mps))
    assert manifold.failures == ()


def test_left_and_right_turns_mirror(manifold):
    # both directions are solved independently; they must be mirror images
    left = manifold.R_m > 0
    right = manifold.R_m < 0
    order_l = np.lexsort((np.abs(manifold.beta_rad[left]), np.abs(manifold.R_m[left])))
    order_r = np.lexsort((np.abs(manifold.beta_rad[right]), np.abs(manifold.R_m[right])))
    L = {k: getattr(manifold, k)[left][order_l] for k in ("R_m", "v_mps", "beta_rad", "yaw_rate_radps", "delta_rad", "lam")}
    R = {k: getattr(manifold, k)[right][order_r] for k in L}
    assert len(L["R_m"]) == len(R["R_m"])
    for k in ("R_m", "beta_rad", "yaw_rate_radps", "delta_rad"):
        np.testing.assert_allclose(L[k], -R[k], rtol=1e-8, atol=1e-10)
    for k in ("v_mps", "lam"):
        np.testing.assert_allclose(L[k], R[k], rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("R, beta, v, delta, lam", [(15.0, -0.4, 7.18, 0.042, 0.464),
                                                   (50.0, -0.6, 14.07, -0.177, 0.858)])
def test_model_md_sanity_figures(vehicle, gravel, manifold, R, beta, v, delta, lam):
    got = solve_point(vehicle, gravel, R, beta, guess=(0.8 * v, 0.0, 0.5))
    assert got[0] == pytest.approx(v, rel=0.005) and got[2] == pytest.approx(lam, rel=0.005)
    # MODEL.md prints delta to three decimals (0.042 is +/-1.2 % by rounding alone):
    # 0.5 %, or half a unit of the last printed digit
    assert got[1] == pytest.approx(delta, rel=0.005, abs=0.0005)
    # the interpolated maps agree too (at r = v/R of the exact point)
    mv, md, ml, ok = manifold.maps.lookup(beta, got[0] / R)
    assert ok and float(mv) == pytest.approx(v, rel=0.005)
    assert float(md) == pytest.approx(delta, rel=0.01) and float(ml) == pytest.approx(lam, rel=0.005)


def test_maps_mask_where_no_equilibrium_exists(manifold):
    maps = manifold.maps
    # same-sign branch, tighter than R = 10 m, the straight strip, outside the grid
    _, _, _, ok = maps.lookup(np.array([0.3, -0.3, 0.0, -3.0]), np.array([0.3, 1.5, 0.0, 0.2]))
    assert not ok.any()
    # at interior equilibria the maps reproduce them
    near = lambda R: np.abs(np.abs(manifold.R_m) - R) < 0.1 * R     # built radii within 10 % of R
    i = np.flatnonzero(near(15.0) | near(50.0))
    v, d, lam, ok = maps.lookup(manifold.beta_rad[i], manifold.yaw_rate_radps[i])
    assert ok.mean() > 0.8
    np.testing.assert_allclose(v[ok], manifold.v_mps[i][ok], rtol=0.01)


def test_file_round_trip_and_cache(vehicle, gravel, manifold, tmp_path):
    p = manifold.save(tmp_path / "m.npz")
    back = Manifold.load(p)
    np.testing.assert_array_equal(back.v_mps, manifold.v_mps)
    assert back.vehicle == vehicle and back.surface == gravel and back.key == manifold.key
    with np.load(p) as z:
        for name in ("R_m", "v_mps", "beta_rad", "yaw_rate_radps", "delta_rad", "lambda"):
            assert z[name].shape == (len(manifold),)
    cached = load_or_build(vehicle, gravel, cache_dir=tmp_path / "c")
    assert len(list((tmp_path / "c").glob("*.npz"))) == 1
    again = load_or_build(vehicle, gravel, cache_dir=tmp_path / "c")
    np.testing.assert_array_equal(again.lam, cached.lam)
    other = load_or_build(vehicle, gravel, BuildSettings(n_radii=5), cache_dir=tmp_path / "c")
    assert len(other) < len(cached) and len(list((tmp_path / "c").glob("*.npz"))) == 2


def test_longitudinal_limits_match_hand_computation(vehicle, gravel):
    lim = longitudinal_limits(vehicle, gravel)
    g, L, h, lf = vehicle.gravity_mps2, vehicle.wheelbase_m, vehicle.cog_height_m, vehicle.lf_m
    # gravel: the rear tyre's friction still rises at the slip bounds
    mu_acc = float(magic_formula(gravel, 1.5 / 2.5))     # sx = lam/(1+lam) at lam = 1.5
    mu_brk = -float(magic_formula(gravel, 1.0))          # sx = -1 at lam = -0.5
    # X = mu Fzr, Fzr = (m g lf + h X)/L  =>  a = X/m = g lf mu / (L - h mu)
    assert lim.accel_max_mps2 == pytest.approx(g * lf * mu_acc / (L - h * mu_acc), rel=1e-9)
    assert lim.brake_max_mps2 == pytest.approx(-g * lf * mu_brk / (L - h * mu_brk), rel=1e-9)
    assert lim.lam_accel == pytest.approx(1.5) and lim.lam_brake == pytest.approx(-0.5)


def test_no_equilibrium_is_faster_than_the_friction_bound(vehicle, gravel, manifold):
    from esm.manifold import friction_speed_bound
    v_cap = np.array([friction_speed_bound(vehicle, gravel, R) for R in manifold.R_m])
    # the bound holds everywhere, and the drift equilibria of the tightest circle come near it
    assert np.all(manifold.v_mps <= v_cap)
    tight = np.abs(manifold.R_m) == np.min(np.abs(manifold.R_m))
    assert np.max(manifold.v_mps[tight] / v_cap[tight]) > 0.8
    # on a surface grippy enough to lift an axle the bound is not claimed
    assert friction_speed_bound(vehicle, dataclasses.replace(gravel, D=5.0), 10.0) is None
