"""Every shipped surface: the ESM built by continuation through folds, its
maps on a folded manifold, left/right mirror, and the surface data."""
import casadi as ca
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from esm.equilibria import BuildSettings
from esm.manifold import load_or_build, primary_sheet
from esm.model import dynamics
from esm.params import load_surface

SURFACES = ("gravel", "snow", "wet_asphalt", "asphalt", "ice")


@pytest.fixture(scope="module")
def manifolds(vehicle, tmp_path_factory):
    cache = tmp_path_factory.mktemp("esm_surfaces")
    return {name: load_or_build(vehicle, load_surface(name), cache_dir=cache) for name in SURFACES}


@pytest.mark.parametrize("name, B, C, D, E", [("asphalt", 10, 1.9, 1, 0.97), ("wet_asphalt", 12, 2.3, 0.82, 1),
                                              ("snow", 5, 2, 0.3, 1), ("ice", 4, 2, 0.1, 1)])
def test_surface_coefficients_are_the_typical_magic_formula_set(name, B, C, D, E):
    s = load_surface(name)
    assert (s.B, s.C, s.D, s.E) == (B, C, D, E)


@pytest.mark.parametrize("name", SURFACES)
def test_every_surface_builds_without_failures_and_steady(vehicle, manifolds, name):
    m = manifolds[name]
    assert m.failures == ()
    assert len(m) >= 1000
    d = dynamics(vehicle, m.surface, m.v_mps, m.beta_rad, m.yaw_rate_radps, m.delta_rad, m.lam)
    scaled = np.max(np.abs([d.v_dot / vehicle.gravity_mps2, d.beta_dot, d.r_dot]), axis=0)
    assert scaled.max() < 1e-9
    assert np.all(m.beta_rad * m.yaw_rate_radps < 0)
    assert np.all(np.abs(m.delta_rad) <= vehicle.delta_max_rad)
    assert np.all((m.lam >= vehicle.lam_min) & (m.lam <= vehicle.lam_max))
    assert np.all((m.v_mps >= vehicle.v_min_mps) & (m.v_mps <= vehicle.v_max_mps))


def test_gravel_manifold_is_the_one_beta_stepping_gave(manifolds):
    # no fold on gravel: one equilibrium per (R, beta), 5232 of them as before
    m = manifolds["gravel"]
    assert len(m) == 5232 and m.folds == () and m.primary.all()


@pytest.mark.parametrize("name", SURFACES)
def test_left_and_right_turns_mirror_on_every_surface(manifolds, name):
    m = manifolds[name]
    cols = ("R_m", "beta_rad", "yaw_rate_radps", "delta_rad", "v_mps", "lam")
    sides = []
    for sel in (m.R_m > 0, m.R_m < 0):
        order = np.lexsort((m.v_mps[sel], np.abs(m.beta_rad[sel]), np.abs(m.R_m[sel])))
        sides.append({k: getattr(m, k)[sel][order] for k in cols})
    left, right = sides
    assert len(left["R_m"]) == len(right["R_m"])
    for k in ("R_m", "beta_rad", "yaw_rate_radps", "delta_rad"):
        np.testing.assert_allclose(left[k], -right[k], rtol=1e-7, atol=1e-9)
    for k in ("v_mps", "lam"):
        np.testing.assert_allclose(left[k], right[k], rtol=1e-7, atol=1e-9)


def _branch_by_steering(vehicle, surface, R, delta_grid, guess):
    """Direct solve of the branch of radius R parameterised by the steering
    (which keeps moving through the fold in beta): (v, beta, lam) per delta."""
    z = ca.SX.sym("z", 3)
    delta = ca.SX.sym("delta")
    d = dynamics(vehicle, surface, z[0], z[1], z[0] / R, delta, z[2])
    rf = ca.rootfinder("by_delta", "newton", ca.Function(
        "g", [z, delta], [ca.vertcat(d.v_dot / vehicle.gravity_mps2, d.beta_dot, d.r_dot)]), {"abstol": 1e-13})
    out = []
    for dl in delta_grid:
        guess = np.array(rf(guess, dl)).ravel()
        out.append(guess)
    return np.array(out), rf


def test_continuation_passes_the_fold_near_the_tyre_peak(vehicle, manifolds):
    # Dry asphalt, R = 10 m: along the branch from straight running, beta
    # reaches a most-negative value and turns back (a fold); stepping in beta
    # used to stop there. Locate the fold independently: the extremum of
    # beta over the branch parameterised by the steering angle.
    m = manifolds["asphalt"]
    asphalt, R = m.surface, 10.0
    deltas = np.linspace(0.26, 0.36, 21)
    path, rf = _branch_by_steering(vehicle, asphalt, R, deltas, np.array([9.69, -0.005, 0.038]))
    i = int(np.argmin(path[:, 1]))
    assert 0 < i < len(deltas) - 1              # an interior minimum of beta: a fold
    beta_of = lambda dl: float(np.array(rf(path[i], dl)).ravel()[1])
    best = minimize_scalar(beta_of, bracket=(deltas[i - 1], deltas[i], deltas[i + 1]), tol=1e-10)
    v_fold = float(np.array(rf(path[i], best.x)).ravel()[0])
    folds = [f for f in m.folds if f["R_m"] == pytest.approx(R) and abs(f["beta_rad"]) < 0.05]
    assert len(folds) == 1 and folds[0]["located"]
    assert folds[0]["beta_rad"] == pytest.approx(best.fun, abs=1e-7)
    assert folds[0]["v_mps"] == pytest.approx(v_fold, abs=1e-5)
    assert folds[0]["delta_rad"] == pytest.approx(best.x, abs=1e-4)
    # the continuation went on past it: both sheets are in the manifold at the
    # grid side-slips between the fold and straight running
    at = lambda b: np.flatnonzero((np.abs(m.R_m - R) < 1e-9) & (np.abs(m.beta_rad - b) < 1e-9))
    for b in (-0.005, -0.015):
        k = at(b)
        assert len(k) == 2
        # and they match the direct solve (the faster sheet before the fold, the slower after)
        before = path[: i + 1][np.argmin(np.abs(path[: i + 1, 1] - b))]
        after = path[i:][np.argmin(np.abs(path[i:, 1] - b))]
        assert m.v_mps[k].max() == pytest.approx(before[0], abs=0.05)
        assert m.v_mps[k].min() == pytest.approx(after[0], abs=0.05)
    # the deep-drift branch, not joined to straight running on this tyre, is there too
    assert np.any((np.abs(m.R_m - R) < 1e-9) & (m.beta_rad < -0.3))


def test_primary_sheet_is_the_fastest_per_radius_and_side_slip():
    R = np.array([10.0, 10.0, 10.0, 20.0, 20.0])
    beta = np.array([-0.1, -0.1, -0.2, -0.1, -0.1])
    v = np.array([5.0, 7.0, 6.0, 9.0, 9.5])
    np.testing.assert_array_equal(primary_sheet(R, beta, v), [False, True, True, False, True])


@pytest.mark.parametrize("name", ("asphalt", "wet_asphalt"))
def test_maps_of_a_folded_manifold_follow_the_primary_sheet(manifolds, name):
    m = manifolds[name]
    assert len(m.folds) > 0 and not m.primary.all()     # folded: several equilibria at some (R, beta)
    p = m.primary
    # the primary sheet is single-valued over (beta, r): at each side-slip r falls as |R| grows
    for side in (1.0, -1.0):
        sel = np.flatnonzero(p & (np.sign(m.R_m) == side))
        kb = np.round(m.beta_rad[sel] / 1e-9).astype(np.int64)
        order = sel[np.lexsort((np.abs(m.R_m[sel]), kb))]
        same_beta = np.diff(np.round(m.beta_rad[order] / 1e-9).astype(np.int64)) == 0
        assert np.all(np.diff(np.abs(m.yaw_rate_radps[order]))[same_beta] < 0)
    # where (R, beta) holds two equilibria, the maps give the faster one (the
    # slower one is at another r); the sheet ends at a fold, so some of these
    # points lie on the masked edge
    key = lambda i: (round(float(m.R_m[i]), 6), round(float(m.beta_rad[i]), 9))
    primary_at = {key(i): i for i in np.flatnonzero(p)}
    fast = np.unique([primary_at[key(j)] for j in np.flatnonzero(~p)])
    v, _, _, ok = m.maps.lookup(m.beta_rad[fast], m.yaw_rate_radps[fast])
    assert ok.mean() > 0.5
    np.testing.assert_allclose(v[ok], m.v_mps[fast][ok], rtol=0.01)


def test_seeded_branches_are_found_only_once(vehicle):
    # a coarse build: every (R, beta, v) appears once however many seeds reach its branch
    from esm.manifold import build

    m = build(vehicle, load_surface("wet_asphalt"), BuildSettings(n_radii=6, seed_spacing_rad=0.1))
    keys = np.round(np.column_stack([m.R_m, m.beta_rad, m.v_mps]), 6)
    assert len(np.unique(keys, axis=0)) == len(keys)
    assert m.failures == ()


def _run(args, tmp_path):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", *args], cwd=tmp_path, capture_output=True, text=True,
                          env=__import__("os").environ | {"XDG_CACHE_HOME": str(tmp_path / "cache")})


def test_ice_u_turn_from_12_mps_is_reported_infeasible_by_the_planner_and_the_ocp(tmp_path):
    # on ice (D = 0.1) the rear-braked car cannot slow from 12 m/s to the
    # ~3.8 m/s of a 15 m circle within the 30 m straight: no drive exists
    import json

    p = _run(["planner", "drive", "--track", "uturn", "--v0", "12", "--surface", "ice", "--out", "drv"], tmp_path)
    assert p.returncode == 1, p.stderr
    assert "status no_plan" in p.stderr and "infeasible on this surface" in p.stderr
    assert "Traceback" not in p.stderr
    s = json.loads((tmp_path / "drv" / "summary.json").read_text())
    assert s["surface"] == "ice" and s["vehicle"] == "reference_car"
    assert s["status"] == "no_plan" and not s["completed"] and s["on_road"]
    p = _run(["ocp.solve", "--track", "uturn", "--v0", "12", "--surface", "ice", "--N", "30", "--out", "ocp"], tmp_path)
    assert p.returncode == 1, p.stderr
    assert "Infeasible_Problem_Detected" in p.stderr and "infeasible on this surface" in p.stderr
    assert "Traceback" not in p.stderr
    s = json.loads((tmp_path / "ocp" / "summary.json").read_text())
    assert s["surface"] == "ice" and s["solver_status"] == "Infeasible_Problem_Detected" and s["min_time_s"] is None
    problem = json.loads((tmp_path / "ocp" / "problem.json").read_text())
    assert problem["surface"]["name"] == "ice" and problem["vehicle"]["name"] == "reference_car"
    assert not (tmp_path / "ocp" / "trajectory.csv").exists()


def test_unknown_surface_on_the_scenario_commands_is_a_one_line_error(tmp_path):
    for args in (["planner", "drive", "--track", "uturn"], ["ocp.solve", "--track", "uturn"],
                 ["ocp.report", "--track", "uturn"]):
        p = _run([*args, "--surface", "lava", "--out", "o"], tmp_path)
        assert p.returncode == 2 and "unknown surface 'lava'" in p.stderr and "Traceback" not in p.stderr
        assert not (tmp_path / "o").exists()
