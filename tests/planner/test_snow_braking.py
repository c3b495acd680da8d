"""Braking limits on a tyre whose friction peaks inside the slip bounds (snow)."""
import numpy as np

from esm.limits import longitudinal_limits
from esm.params import load_surface, load_vehicle
from planner.heuristic import rear_braking_share


def test_snow_braking_limit_is_peak_friction_times_rear_load():
    veh, snow = load_vehicle("reference_car"), load_surface("snow")
    # Rear-only braking at the friction peak D: b = D (g lf - h b) / L, solved by hand.
    L = veh.lf_m + veh.lr_m
    b_hand = snow.D * veh.gravity_mps2 * veh.lf_m / L / (1.0 + snow.D * veh.cog_height_m / L)
    lim = longitudinal_limits(veh, snow)
    assert abs(lim.brake_max_mps2 - b_hand) < 1e-3
    assert -0.3 < lim.lam_brake < -0.15          # the peak slip, not the bound -0.5


def test_snow_rear_braking_share_follows_friction_circle():
    veh, snow = load_vehicle("reference_car"), load_surface("snow")
    mu_y = np.array([0.0, 0.1, 0.2, 0.3])
    expected = np.sqrt(snow.D ** 2 - mu_y ** 2) / snow.D     # peak inside the bounds: the circle binds
    got = rear_braking_share(snow, longitudinal_limits(veh, snow).lam_brake, mu_y)
    assert np.allclose(got, expected, atol=0.01)


def test_gravel_keeps_full_braking_until_the_friction_circle_binds():
    """On gravel the slip bound, not the tyre, limits braking: mu_x at lam =
    -0.5 is below D, so the full braking stays available up to mu_y =
    sqrt(D^2 - mu_x^2), and past it the circle's remainder over mu_x."""
    from esm.model import magic_formula
    veh, gravel = load_vehicle("reference_car"), load_surface("gravel")
    lim = longitudinal_limits(veh, gravel)
    assert lim.lam_brake == veh.lam_min
    s = abs(lim.lam_brake) / (1.0 + lim.lam_brake)               # combined slip magnitude at alpha = 0
    mu_x = float(magic_formula(gravel, np.float64(s)))            # |mu_x| there, by the Magic Formula
    assert mu_x < gravel.D
    knee = np.sqrt(gravel.D ** 2 - mu_x ** 2)
    got = rear_braking_share(gravel, lim.lam_brake, np.array([0.0, 0.5 * knee, knee, 0.5 * (knee + gravel.D), gravel.D]))
    want = np.array([1.0, 1.0, 1.0, np.sqrt(gravel.D ** 2 - (0.5 * (knee + gravel.D)) ** 2) / mu_x, 0.0])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
