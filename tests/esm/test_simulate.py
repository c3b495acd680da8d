"""esm.simulate against motions with a known answer: coasting, constant
drive on a straight, held inputs on the steady circles of the ESM, and the
fourth order of the RK4 step."""
import math

import numpy as np
import pytest

from esm.common.errors import EsmError
from esm.model import StateIndex as S
from esm.model import magic_formula
from esm.simulate import simulate


def _held(t_s, delta, lam):
    return np.tile([delta, lam], (len(t_s), 1))


def _straight_drive_accel(vehicle, surface, lam):
    """Forward acceleration on a straight at rear slip ``lam`` (beta = r =
    delta = 0), worked out by hand: only the rear tyre pulls, with friction
    mu = MF(lam / (1 + lam)); the rear load Fzr = (m g lf + h mu Fzr) / L
    gives Fzr = m g lf / (L - h mu), and a = mu Fzr / m."""
    mu = float(magic_formula(surface, lam / (1.0 + lam)))
    Fzr = vehicle.mass_kg * vehicle.gravity_mps2 * vehicle.lf_m / (vehicle.wheelbase_m - vehicle.cog_height_m * mu)
    return mu * Fzr / vehicle.mass_kg


def test_coasting_straight_keeps_speed_and_heading(vehicle, gravel):
    # no slip anywhere: no tyre force, and the model has no drag
    psi0, v0 = 0.3, 12.0
    t = np.linspace(0.0, 5.0, 26)
    res = simulate(vehicle, gravel, np.array([1.0, -2.0, psi0, v0, 0.0, 0.0]), t, _held(t, 0.0, 0.0))
    np.testing.assert_allclose(res.state(S.X), 1.0 + v0 * t * math.cos(psi0), atol=1e-9)
    np.testing.assert_allclose(res.state(S.Y), -2.0 + v0 * t * math.sin(psi0), atol=1e-9)
    np.testing.assert_array_equal(res.state(S.V), v0)
    np.testing.assert_array_equal(res.state(S.PSI), psi0)
    np.testing.assert_array_equal(res.state(S.BETA), 0.0)
    np.testing.assert_array_equal(res.state(S.R), 0.0)
    np.testing.assert_array_equal(res.t_s, t)
    assert res.inputs.shape == (len(t), 2)


def test_constant_drive_slip_gives_constant_acceleration(vehicle, gravel):
    lam, v0 = 0.5, 5.0
    a = _straight_drive_accel(vehicle, gravel, lam)
    assert a == pytest.approx(1.626, abs=1e-3)              # mu = 0.311 at lam = 0.5 on gravel
    t = np.linspace(0.0, 2.0, 9)
    res = simulate(vehicle, gravel, np.array([0.0, 0.0, 0.0, v0, 0.0, 0.0]), t, _held(t, 0.0, lam))
    np.testing.assert_allclose(res.state(S.V), v0 + a * t, rtol=1e-10)
    np.testing.assert_allclose(res.state(S.X), v0 * t + 0.5 * a * t**2, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res.state(S.Y), 0.0, atol=1e-12)
    np.testing.assert_allclose(res.state(S.BETA), 0.0, atol=1e-12)


def test_previous_holds_each_sample_and_linear_ramps(vehicle, gravel):
    lam, v0 = 0.1, 5.0
    a = _straight_drive_accel(vehicle, gravel, lam)
    t = np.array([0.0, 1.0, 2.0])
    u = np.array([[0.0, 0.0], [0.0, lam], [0.0, lam]])
    x0 = np.array([0.0, 0.0, 0.0, v0, 0.0, 0.0])
    held = simulate(vehicle, gravel, x0, t, u, interp="previous").state(S.V)
    assert held[1] == pytest.approx(v0, abs=1e-12)          # coasts on the first interval
    assert held[2] == pytest.approx(v0 + a, rel=1e-10)      # full drive on the second
    ramped = simulate(vehicle, gravel, x0, t, u, interp="linear").state(S.V)
    assert v0 + 0.1 * a < ramped[1] < v0 + 0.9 * a         # slip ramps up from 0 on the first
    assert ramped[2] - ramped[1] == pytest.approx(a, rel=1e-10)


def _equilibrium(manifold, radius_m, drifting):
    """The ESM row nearest ``radius_m`` with the largest (drifting) or the
    smallest |beta|."""
    near = np.flatnonzero(np.abs(manifold.R_m - radius_m) <= 0.15 * abs(radius_m))
    beta = np.abs(manifold.beta_rad[near])
    return int(near[np.argmax(beta) if drifting else np.argmin(beta)])


@pytest.mark.parametrize("radius_m", [20.0, -20.0])
@pytest.mark.parametrize("drifting", [True, False])
def test_held_equilibrium_inputs_drive_its_circle(vehicle, gravel, manifold, radius_m, drifting):
    i = _equilibrium(manifold, radius_m, drifting)
    R, v, beta, r = (float(a[i]) for a in (manifold.R_m, manifold.v_mps, manifold.beta_rad, manifold.yaw_rate_radps))
    assert (abs(beta) > 0.5) == drifting and np.sign(R) == np.sign(radius_m)
    lap_s = 2.0 * math.pi / abs(r)
    t = np.linspace(0.0, lap_s, 41)
    psi0 = 0.4
    res = simulate(vehicle, gravel, np.array([3.0, 4.0, psi0, v, beta, r]), t,
                   _held(t, manifold.delta_rad[i], manifold.lam[i]), dt_max_s=0.01)
    np.testing.assert_allclose(res.state(S.V), v, atol=1e-6)
    np.testing.assert_allclose(res.state(S.BETA), beta, atol=1e-6)
    np.testing.assert_allclose(res.state(S.R), r, atol=1e-6)
    # the centre lies R to the left of the velocity (to the right for R < 0)
    course = psi0 + beta
    centre = np.array([3.0 - R * math.sin(course), 4.0 + R * math.cos(course)])
    dist = np.hypot(res.state(S.X) - centre[0], res.state(S.Y) - centre[1])
    np.testing.assert_allclose(dist, abs(R), atol=1e-4)
    assert abs(R) == pytest.approx(v / abs(r), rel=1e-12)
    # one lap later: back at the start, turned by a full revolution
    assert np.hypot(res.states[-1, S.X] - 3.0, res.states[-1, S.Y] - 4.0) < 1e-4
    assert res.states[-1, S.PSI] - psi0 == pytest.approx(math.copysign(2.0 * math.pi, r), abs=1e-6)


def test_rk4_error_shrinks_16_fold_per_halved_step(vehicle, gravel):
    # a transient: steering and driving from straight running
    x0 = np.array([0.0, 0.0, 0.0, 10.0, 0.0, 0.0])
    t = np.array([0.0, 0.6])
    u = _held(t, 0.1, 0.05)
    reference = simulate(vehicle, gravel, x0, t, u, dt_max_s=0.0025).states[-1]
    errors = [np.max(np.abs(simulate(vehicle, gravel, x0, t, u, dt_max_s=h).states[-1] - reference))
              for h in (0.04, 0.02, 0.01)]
    assert errors[0] > 1e-9                                  # far above the reference's own error
    for coarse, fine in zip(errors, errors[1:]):
        assert 12.0 < coarse / fine < 20.0                   # 2**4 = 16 for a fourth-order method


def test_bad_arguments_and_stopping_raise(vehicle, gravel):
    x0 = np.array([0.0, 0.0, 0.0, 5.0, 0.0, 0.0])
    t = np.array([0.0, 1.0])
    with pytest.raises(EsmError, match="interp"):
        simulate(vehicle, gravel, x0, t, _held(t, 0.0, 0.0), interp="cubic")
    with pytest.raises(EsmError, match="shapes"):
        simulate(vehicle, gravel, x0[:5], t, _held(t, 0.0, 0.0))
    with pytest.raises(EsmError, match="strictly increasing"):
        simulate(vehicle, gravel, x0, np.array([0.0, 1.0, 1.0]), _held(np.zeros(3), 0.0, 0.0))
    # full braking from 5 m/s stops the car well within 3 s
    with pytest.raises(EsmError, match="speed fell"):
        simulate(vehicle, gravel, x0, np.array([0.0, 3.0]), _held(t, 0.0, vehicle.lam_min))
