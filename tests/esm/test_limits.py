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


# ---------------------------------------------------------------------------
# Quasi-steady braking drifts (esm.limits.drift_braking)

def _slsqp_drift_braking(vehicle, surface, v, a_lat, beta_max):
    """The largest quasi-steady deceleration at (v, a_lat), found by an
    independent method: SLSQP over (beta, delta, lam) with beta_dot = r_dot = 0."""
    from scipy.optimize import minimize

    from esm.model import dynamics

    def f(z):
        return dynamics(vehicle, surface, v, z[0], a_lat / v, z[1], z[2])

    bounds = [(-beta_max, beta_max), (-vehicle.delta_max_rad, vehicle.delta_max_rad),
              (vehicle.lam_min, vehicle.lam_max)]
    best = None
    for z0 in ([-1.0, 0.0, 0.0], [-1.0, 0.5, 0.0], [-0.6, 0.5, 0.0], [-1.0, 0.0, 0.7], [-0.6, 0.0, 0.7]):
        res = minimize(lambda z: f(z).v_dot, z0, method="SLSQP", bounds=bounds, options={"maxiter": 300, "ftol": 1e-12},
                       constraints=[{"type": "eq", "fun": lambda z: f(z).beta_dot},
                                    {"type": "eq", "fun": lambda z: f(z).r_dot}])
        if res.success and abs(f(res.x).beta_dot) < 1e-7 and abs(f(res.x).r_dot) < 1e-7:
            if best is None or res.fun < best:
                best = res.fun
    return -best


@pytest.fixture(scope="module")
def drift_table():
    from esm.limits import drift_braking
    from esm.params import load_surface, load_vehicle
    vehicle, gravel = load_vehicle("reference_car"), load_surface("gravel")
    return vehicle, gravel, drift_braking(vehicle, gravel)


def test_drift_braking_is_the_straight_braking_limit_without_a_curve(drift_table):
    from esm.limits import longitudinal_limits
    vehicle, gravel, table = drift_table
    assert table.a_lat_mps2[0] == 0.0
    assert table.brake_mps2[0] == pytest.approx(longitudinal_limits(vehicle, gravel).brake_max_mps2, rel=1e-9)
    assert table.beta_rad[0] == 0.0 and table.lam[0] == pytest.approx(vehicle.lam_min)


def test_drift_braking_states_are_quasi_steady_and_the_optimum_of_an_independent_solver(drift_table):
    from esm.model import dynamics
    vehicle, gravel, table = drift_table
    v = table.speeds_mps[0]
    g = vehicle.gravity_mps2
    for i, a in enumerate(table.a_lat_mps2):
        b = table.brake_mps2[i]
        # never beyond the friction circle of the whole car
        assert b ** 2 + a ** 2 <= (gravel.D * g) ** 2 * (1 + 1e-9)
        if b > 0.0 and a > 0.0:
            dyn = dynamics(vehicle, gravel, v, table.beta_rad[i], a / v, table.delta_rad[i], table.lam[i])
            assert abs(dyn.beta_dot) < 1e-7 and abs(dyn.r_dot) < 1e-6
            assert -dyn.v_dot >= b - 1e-9          # the table keeps the least over its speeds
            assert abs(table.beta_rad[i]) <= 1.0 + 1e-12
    # Against SLSQP at 12 m/s, |beta| <= 1 rad: the table's state (on a 0.05 rad grid of beta) is within 0.5 %
    for a in (1.6, 3.0, 4.0):
        i = int(round(a / (table.a_lat_mps2[1] - table.a_lat_mps2[0])))
        ref = _slsqp_drift_braking(vehicle, gravel, v, a, 1.0)
        dyn = dynamics(vehicle, gravel, v, table.beta_rad[i], a / v, table.delta_rad[i], table.lam[i])
        assert ref * 0.995 <= -dyn.v_dot <= ref + 1e-6
    # The physics: a car sliding round a curve brakes at about twice the rear axle's straight-line limit.
    curve = (table.a_lat_mps2 >= 1.4) & (table.a_lat_mps2 <= 2.2)
    assert np.all(table.brake_mps2[curve] > 1.9 * table.brake_mps2[0])
    # Near the cornering limit there is no quasi-steady braking left.
    assert np.all(table.brake_mps2[table.a_lat_mps2 >= 4.8] == 0.0)


def test_drift_braking_lookup_never_reads_above_both_neighbours(drift_table):
    _, gravel, table = drift_table
    da = table.a_lat_mps2[1] - table.a_lat_mps2[0]
    # on the grid: the entry itself
    np.testing.assert_array_equal(table.at(table.a_lat_mps2), table.brake_mps2)
    # between grid points: never above the lesser neighbour
    lo = np.arange(len(table.a_lat_mps2) - 1)
    a = (lo + np.random.default_rng(5).uniform(0.01, 0.99, len(lo))) * da
    got = table.at(a)
    assert np.all(got <= np.minimum(table.brake_mps2[lo], table.brake_mps2[lo + 1]))
    np.testing.assert_array_equal(table.at(-a), got)            # a right turn mirrors a left one
    assert table.at(np.array([table.a_lat_mps2[-1] + 1.0]))[0] == 0.0
