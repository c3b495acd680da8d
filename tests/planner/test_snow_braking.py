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
    got = rear_braking_share(snow, veh.lam_min, mu_y)
    assert np.allclose(got, expected, atol=0.01)
