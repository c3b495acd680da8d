"""The plant as data (planner/plant.py, planner/plants/): loading, bases,
errors, the actuators' exact response and the true car's integration."""
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from esm.common.errors import ConfigError
from esm.model import InputIndex as U, StateIndex as S
from esm.params import SURFACE_DIR, load_surface, load_vehicle
from esm.simulate import simulate
from planner.plant import PLANT_DIR, PlantSimulator, actuator_response, dead_time_steps, load_plant

ROOT = Path(__file__).resolve().parents[2]
DT = 0.02


def _write(folder: Path, name: str, text: str) -> Path:
    p = folder / name
    p.write_text(text)
    return p


def test_shipped_plants():
    ideal, lagged = load_plant("ideal"), load_plant("lagged")
    assert load_plant().name == "ideal"                      # the default
    assert ideal.is_perfect_for(load_vehicle(), load_surface())
    assert not lagged.is_perfect_for(load_vehicle(), load_surface())
    assert (lagged.steer_tau_s, lagged.steer_rate_max_radps, lagged.slip_tau_s, lagged.dead_time_s) == \
        (0.1, 3.0, 0.05, 0.02)
    sigma = lagged.noise_sigma
    assert (sigma.x_m, sigma.y_m, sigma.v_mps) == (0.02, 0.02, 0.05)
    assert sigma.psi_rad == pytest.approx(math.radians(0.2))
    assert sigma.beta_rad == pytest.approx(math.radians(0.5))
    assert sigma.yaw_rate_radps == pytest.approx(math.radians(0.5))
    assert lagged.vehicle == load_vehicle() and lagged.surface == load_surface()
    assert ideal.steer_rate_limit_radps == math.inf and lagged.steer_rate_limit_radps == 3.0
    assert dead_time_steps(lagged, DT) == 1 and dead_time_steps(ideal, DT) == 0
    d = lagged.to_dict()
    assert d["noise_sigma"]["beta_rad"] == sigma.beta_rad and d["surface"]["name"] == "gravel"


def test_variant_changes_only_its_keys_and_nested_sigma(tmp_path):
    p = _write(tmp_path, "v.yaml", "base: lagged\ndead_time_s: 0.04\nnoise_sigma:\n  x_m: 0.1\n")
    v, lagged = load_plant(p), load_plant("lagged")
    assert v.dead_time_s == 0.04 and v.noise_sigma.x_m == 0.1
    assert v.noise_sigma.y_m == lagged.noise_sigma.y_m and v.steer_tau_s == lagged.steer_tau_s
    # a base given as a path relative to the variant's folder
    q = _write(tmp_path, "w.yaml", "base: v.yaml\nnoise_seed: 7\n")
    w = load_plant(q)
    assert w.noise_seed == 7 and w.dead_time_s == 0.04


def test_plant_with_its_own_surface_file(tmp_path):
    """Model mismatch as data: a surface file next to the plant file (a
    relative path), with a lower peak friction."""
    sub = tmp_path / "data"
    sub.mkdir()
    text = (SURFACE_DIR / "gravel.yaml").read_text()
    text = text.replace("name: gravel", "name: worn_gravel").replace("D: 0.6", "D: 0.55")
    assert "D: 0.55" in text
    _write(sub, "worn.yaml", text)
    p = _write(tmp_path, "mismatch.yaml", "base: ideal\nsurface: data/worn.yaml\n")
    plant = load_plant(p)
    assert plant.surface.name == "worn_gravel" and plant.surface.D == 0.55
    assert plant.surface_file == str(sub / "worn.yaml")
    assert not plant.is_perfect_for(load_vehicle(), load_surface())
    # the true car integrates that surface: on a steady cornering input it
    # turns less than the nominal car would
    x0 = np.array([0.0, 0.0, 0.0, 10.0, 0.0, 0.0])
    a = np.array([0.1, 0.0])
    true, nominal = PlantSimulator(plant, DT, x0, a), PlantSimulator(load_plant("ideal"), DT, x0, a)
    for _ in range(50):
        true.issue(a), nominal.issue(a)
        true.advance(), nominal.advance()
    assert true.x[S.R] < nominal.x[S.R] - 1e-3


@pytest.mark.parametrize("body, field", [
    ("base: ideal\nsteer_tua_s: 0.1\n", "steer_tua_s"),                       # unknown key
    ("base: ideal\nsteer_tau_s: -0.1\n", "steer_tau_s"),                      # negative time constant
    ("base: ideal\nslip_tau_s: fast\n", "slip_tau_s"),                        # wrong type
    ("base: ideal\nnoise_seed: 1.5\n", "noise_seed"),                         # wrong type
    ("base: ideal\nnoise_sigma:\n  z_m: 0.1\n", "z_m"),                       # unknown nested key
    ("base: ideal\nnoise_sigma:\n  x_m: -1\n", "x_m"),                        # negative sigma
    ("base: ideal\nnoise_sigma: 0.1\n", "noise_sigma"),                       # not a mapping
    ("base: ideal\nvehicle: no_such_car.yaml\n", "vehicle"),                  # missing data file
    ("steer_tau_s: 0.1\n", "steer_rate_max_radps"),                           # no base: every key
    ("base: no_such_plant\n", "base"),                                        # unknown base
])
def test_bad_plant_file_names_file_and_field(tmp_path, body, field):
    p = _write(tmp_path, "bad_plant.yaml", body)
    with pytest.raises(ConfigError, match=field) as exc:
        load_plant(p)
    assert "bad_plant.yaml" in str(exc.value)


def test_base_cycle_is_an_error(tmp_path):
    _write(tmp_path, "a.yaml", "base: b.yaml\n")
    _write(tmp_path, "b.yaml", "base: a.yaml\n")
    with pytest.raises(ConfigError, match="cycle"):
        load_plant(tmp_path / "a.yaml")


def test_dead_time_must_be_whole_steps(tmp_path):
    plant = load_plant(_write(tmp_path, "odd.yaml", "base: lagged\ndead_time_s: 0.03\n"))
    with pytest.raises(ConfigError, match="dead_time_s") as exc:
        dead_time_steps(plant, DT)
    assert "odd.yaml" in str(exc.value)


def test_cli_bad_plant_exits_2_without_files(tmp_path):
    out = tmp_path / "out"
    bad = _write(tmp_path, "bad_plant.yaml", "base: lagged\nsteer_tau_s: -1\n")
    r = subprocess.run([sys.executable, "-m", "planner", "drive", "--track", "uturn", "--plant", str(bad),
                        "--out", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("planner: error:") and "Traceback" not in r.stderr
    assert "bad_plant.yaml" in lines[0] and "steer_tau_s" in lines[0]
    assert not out.exists()


def test_shipped_plant_files_document_every_key():
    for p in PLANT_DIR.glob("*.yaml"):
        assert "#" in p.read_text()


# ------------------------------------------------------------------ actuators
def test_actuator_response_known_answers():
    t = np.array([0.0, 0.05, 0.1, 0.3])
    a0, c = np.array([0.0, 0.0]), np.array([0.01, 1.0])
    # pure first-order lags, no rate limit: c (1 - exp(-t / tau))
    out = actuator_response(a0, c, t, np.array([0.1, 0.05]), np.array([math.inf, math.inf]))
    assert np.allclose(out[:, 0], 0.01 * (1 - np.exp(-t / 0.1)), rtol=0, atol=1e-15)
    assert np.allclose(out[:, 1], 1.0 * (1 - np.exp(-t / 0.05)), rtol=0, atol=1e-15)
    # no lag: the target at once (also at t = 0, the value right after the command acts)
    assert np.array_equal(actuator_response(a0, c, t, np.zeros(2), np.full(2, math.inf)), np.tile(c, (4, 1)))
    # no lag, rate limit 3/s: a ramp to the target
    out = actuator_response(a0, np.array([0.6, 0.0]), t, np.zeros(2), np.array([3.0, math.inf]))
    assert np.allclose(out[:, 0], np.minimum(3.0 * t, 0.6))
    # lag 0.1 s with rate limit 3/s from 0 to 0.6: ramp until the gap is 0.3 (t = 0.1), then exponential
    out = actuator_response(a0, np.array([0.6, 0.0]), t, np.array([0.1, 0.0]), np.array([3.0, math.inf]))
    expect = np.where(t < 0.1, 3.0 * t, 0.6 - 0.3 * np.exp(-(t - 0.1) / 0.1))
    assert np.allclose(out[:, 0], expect, rtol=0, atol=1e-15)


def test_applied_steering_never_exceeds_the_rate_limit():
    plant = load_plant("lagged")
    rng = np.random.default_rng(3)
    sim = PlantSimulator(plant, DT, np.array([0.0, 0.0, 0.0, 10.0, 0.0, 0.0]), np.zeros(2))
    fine = []
    for _ in range(100):
        sim.issue(np.array([rng.choice([-0.6, 0.6]), 0.2]))
        fine.append(actuator_response(sim.a, sim.acting, sim.stage_t, sim.tau, sim.rate)[:, U.DELTA])
        sim.advance()
    rates = np.diff(np.concatenate(fine)) / (sim.stage_t[1] - sim.stage_t[0])
    rates = rates[np.abs(rates) > 0]
    assert np.max(np.abs(rates)) <= plant.steer_rate_max_radps * (1 + 1e-9)
    assert np.max(np.abs(rates)) > 0.99 * plant.steer_rate_max_radps        # it does bind


def test_no_lag_no_dead_time_is_ideal_actuation(tmp_path):
    """With lags 0 and no dead time the plant integrates its commands held
    over each step, as esm.simulate does; with tiny lags it differs by
    integration accuracy only."""
    veh, sur = load_vehicle(), load_surface()
    n = 60
    t = DT * np.arange(n + 1)
    cmd = np.column_stack([0.3 * np.sin(2.0 * t), 0.2 + 0.3 * np.cos(3.0 * t)])
    x0 = np.array([1.0, 2.0, 0.3, 11.0, -0.05, 0.1])
    ref = simulate(veh, sur, x0, t, cmd, interp="previous").states
    for tau, tol in ((0.0, 1e-9), (1e-4, 2e-3)):
        text = f"base: ideal\nsteer_tau_s: {tau}\nslip_tau_s: {tau}\n"
        sim = PlantSimulator(load_plant(_write(tmp_path, "p.yaml", text)), DT, x0, cmd[0])
        xs = [x0]
        for k in range(n):
            sim.issue(cmd[k])
            xs.append(sim.advance())
        err = np.abs(np.array(xs) - ref)
        assert err[:, [S.X, S.Y]].max() < tol, tau
        assert err[:, [S.PSI, S.BETA, S.R]].max() < tol, tau


def test_dead_time_delays_the_commands_by_whole_steps(tmp_path):
    plant = load_plant(_write(tmp_path, "d.yaml", "base: ideal\ndead_time_s: 0.04\n"))
    sim = PlantSimulator(plant, DT, np.array([0.0, 0.0, 0.0, 10.0, 0.0, 0.0]), np.zeros(2))
    acting = [sim.issue(np.array([0.01 * k, 0.0]))[U.DELTA] for k in range(1, 6)]
    assert acting == [0.0, 0.0, 0.01, 0.02, 0.03]


def test_noise_is_reproducible_from_its_seed(tmp_path):
    x0 = np.array([0.0, 0.0, 0.0, 10.0, 0.0, 0.0])

    def draws(plant):
        sim = PlantSimulator(plant, DT, x0, np.zeros(2))
        return np.array([sim.measure() for _ in range(20)])

    lagged = load_plant("lagged")
    other = load_plant(_write(tmp_path, "s.yaml", "base: lagged\nnoise_seed: 21\n"))
    a, b, c = draws(lagged), draws(lagged), draws(other)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)
    z = (a - x0) / lagged.noise_sigma.as_array()
    assert 0.5 < np.std(z) < 1.5                          # scaled by the sigmas, per state
    assert np.array_equal(draws(load_plant("ideal")), np.tile(x0, (20, 1)))
