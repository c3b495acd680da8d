"""esm.limits.traction_braking_passes against speed profiles worked out by
hand: v^2 grows by 2 a ds when speeding up and by 2 b ds going backwards
from a point the car must brake for."""
import numpy as np
import pytest

from esm.limits import traction_braking_passes

ACCEL, BRAKE = 2.0, 4.0


def test_flat_cap_from_below_speeds_up_then_holds_the_cap():
    # uneven stations: the passes work per interval
    s = np.concatenate([[0.0], np.cumsum(np.random.default_rng(3).uniform(0.2, 1.5, 150))])
    cap, v0 = 20.0, 5.0
    v = traction_braking_passes(s, np.full_like(s, cap), v0, ACCEL, BRAKE, hold_start=True)
    np.testing.assert_allclose(v, np.minimum(cap, np.sqrt(v0**2 + 2.0 * ACCEL * s)), rtol=1e-12)
    # the cap is reached at s = (20^2 - 5^2) / (2 * 2) = 93.75 m and kept from there on
    assert np.all(v[s >= 93.75] == cap) and np.all(v[s < 93.75] < cap)


def test_flat_cap_from_the_cap_stays_there():
    s = np.linspace(0.0, 50.0, 101)
    v = traction_braking_passes(s, np.full_like(s, 15.0), 15.0, ACCEL, BRAKE, hold_start=False)
    np.testing.assert_array_equal(v, 15.0)


def _low_point_case():
    s = np.linspace(0.0, 100.0, 201)
    cap = np.full_like(s, 30.0)
    i_low = 120                                          # s = 60 m
    cap[i_low] = 10.0
    return s, cap, i_low


def _low_point_answer(s, i_low):
    """Braking parabola before the low point, traction parabola after it."""
    s_low, v_low = s[i_low], 10.0
    before = np.sqrt(v_low**2 + 2.0 * BRAKE * np.clip(s_low - s, 0.0, None))
    after = np.sqrt(v_low**2 + 2.0 * ACCEL * np.clip(s - s_low, 0.0, None))
    return np.minimum(30.0, np.where(s <= s_low, before, after))


@pytest.mark.parametrize("hold_start", [True, False])
def test_single_low_point_gives_the_braking_and_traction_parabolas(hold_start):
    s, cap, i_low = _low_point_case()
    v = traction_braking_passes(s, cap, 30.0, ACCEL, BRAKE, hold_start=hold_start)
    expected = _low_point_answer(s, i_low)
    # sqrt(10^2 + 2 * 4 * 60) = 24.08 m/s: the car must already brake at the start
    assert expected[0] == pytest.approx(np.sqrt(580.0), rel=1e-12)
    np.testing.assert_allclose(v[1:], expected[1:], rtol=1e-12)
    assert v[i_low] == 10.0
    # hold_start keeps the car's speed; otherwise the braking pass lowers it
    assert v[0] == (30.0 if hold_start else pytest.approx(np.sqrt(580.0), rel=1e-12))


def test_start_speed_overrides_the_cap_at_the_first_station_only():
    s = np.linspace(0.0, 10.0, 11)
    v = traction_braking_passes(s, np.full_like(s, 8.0), 12.0, ACCEL, BRAKE, hold_start=True)
    assert v[0] == 12.0
    np.testing.assert_array_equal(v[1:], 8.0)
