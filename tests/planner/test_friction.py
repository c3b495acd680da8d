"""The online friction estimate and the planner that follows it (planner/friction.py)."""
import dataclasses
import math

import numpy as np
import pytest

from esm.params import load_surface, load_vehicle
from planner.errors import PlannerError
from planner.friction import (FrictionAdaptingPlanner, FrictionEstimate, FrictionEstimator, FrictionSwitch,
                              scaled_surface)
from planner.plant import PlantSimulator, load_plant

DT = 0.02


def _estimate_on(plant_name: str, noise: bool, steps: int = 200) -> FrictionEstimate:
    """Drive the plant's true car open loop for ``steps`` control steps with
    smooth commands (a weave under part throttle, no spin) and return the
    estimate from its samples."""
    veh, sur = load_vehicle(), load_surface()
    plant = load_plant(plant_name).on_nominal(veh, sur)
    sim = PlantSimulator(plant, DT, np.array([0.0, 0.0, 0.0, 12.0, 0.0, 0.0]), np.array([0.0, 0.3]))
    est = FrictionEstimator(veh, sur, DT, plant.noise_sigma.as_array())
    est.push(sim.measure() if noise else sim.x, sim.a)
    for k in range(steps):
        t = k * DT
        sim.issue(np.array([0.15 * math.sin(1.5 * t), 0.6 + 0.3 * math.sin(1.1 * t)]))
        sim.advance()
        est.push(sim.measure() if noise else sim.x, sim.a)
    return est


@pytest.mark.parametrize("plant, scale", [("lagged", 1.0), ("mismatch_D_m10", 0.9), ("mismatch_D_p15", 1.15),
                                          ("mismatch_mass_p10", 1.0), ("mismatch_inertia_m15", 1.0),
                                          ("mismatch_inertia_p15", 1.0), ("mismatch_lags_x2", 1.0)])
def test_estimate_finds_the_true_peak_friction_without_noise(plant, scale):
    """The true D over the nominal; a heavier car, another yaw inertia or
    slower actuators are not read as another grip (the estimate fits the
    speed and side-slip with the yaw rate as measured)."""
    est = _estimate_on(plant, noise=False).estimate()
    assert est.windows == 20
    assert est.scale == pytest.approx(scale, abs=0.02)       # the misfit is not quite a parabola in D
    assert est.std < 0.05


def test_estimate_with_the_lagged_plants_noise_stays_near_the_truth():
    est = _estimate_on("mismatch_D_m10", noise=True).estimate()
    assert est.scale == pytest.approx(0.9, abs=0.03)


def test_estimate_is_unknown_before_a_window_and_a_window_needs_its_steps():
    veh, sur = load_vehicle(), load_surface()
    est = FrictionEstimator(veh, sur, DT, np.zeros(6), window_steps=10)
    assert est.estimate() == FrictionEstimate(1.0, math.inf, 0)
    for _ in range(10):                       # 10 samples = 9 steps: no window yet
        est.push(np.array([0.0, 0.0, 0.0, 10.0, 0.0, 0.0]), np.zeros(2))
    assert est.estimate().windows == 0
    with pytest.raises(PlannerError, match="forgetting"):
        FrictionEstimator(veh, sur, DT, np.zeros(6), forgetting=0.0)


def test_scaled_surface_scales_d_only_and_is_named_apart():
    sur = load_surface()
    s = scaled_surface(sur, 0.9)
    assert s.D == pytest.approx(0.9 * sur.D)
    assert (s.B, s.C, s.E) == (sur.B, sur.C, sur.E)
    assert s.name == "gravel_D0.90"
    assert scaled_surface(sur, 1.0) is sur
    with pytest.raises(PlannerError):
        scaled_surface(sur, 0.0)


class _Executor:
    """The two things the adapting planner asks of the executor."""

    def __init__(self):
        self.friction = self
        self.est = FrictionEstimate(1.0, math.inf, 0)
        self.surfaces = []
        self.model_switches = []

    def estimate(self):
        return self.est

    def set_model_surface(self, surface, switch=None):
        self.surfaces.append((surface, switch))
        self.model_switches.append(switch)


class _Planner:
    def __init__(self, surface):
        self.surface, self.road, self.config, self.vehicle = surface, "road", "config", "car"
        self.calls = 0

    def plan(self, state, t0_s=0.0, s_ref_m=None, keep_tree=False, realtime=True):
        self.calls += 1
        return self.surface.D


def test_adapting_planner_switches_only_on_a_confident_distant_estimate_and_reuses_planners():
    sur = load_surface()
    built = []

    def make(surface):
        built.append(surface.D)
        return _Planner(surface)

    ex = _Executor()
    p = FrictionAdaptingPlanner(make, ex, sur, scale_step=0.05, switch_threshold=0.035, std_max=0.02)
    assert p.plan(None, 0.0) == pytest.approx(0.6)
    ex.est = FrictionEstimate(0.88, 0.05, 10)           # far, not confident: stay
    assert p.plan(None, 0.8) == pytest.approx(0.6)
    ex.est = FrictionEstimate(0.97, 0.01, 20)           # confident, within the threshold: stay
    assert p.plan(None, 1.6) == pytest.approx(0.6)
    ex.est = FrictionEstimate(0.88, 0.01, 30)           # confident and far: D x 0.90
    assert p.plan(None, 2.4) == pytest.approx(0.54)
    assert ex.surfaces[-1][0].D == pytest.approx(0.54) and ex.surfaces[-1][1].scale == pytest.approx(0.9)
    ex.est = FrictionEstimate(1.01, 0.01, 40)           # back to nominal: the first planner again
    assert p.plan(None, 3.2) == pytest.approx(0.6)
    ex.est = FrictionEstimate(0.91, 0.01, 50)
    assert p.plan(None, 4.0) == pytest.approx(0.54)
    assert built == pytest.approx([0.6, 0.54])          # each surface's planner built once
    assert [w.scale for w in p.switches] == pytest.approx([0.9, 1.0, 0.9])
    assert p.switches[2].build_s == 0.0
    assert p.road == "road" and p.vehicle == "car"


def test_a_noisy_estimate_near_the_threshold_stays_put_with_the_sigma_rule():
    """sbmp_circuit under ``lagged`` read 1.039 +/- 0.027 for a while: past
    the 0.035 threshold, so without the rule it planned on D x 1.05. With
    ``switch_sigmas`` 2 it needs a gap of 0.054 at that deviation and stays
    on the nominal surface; a 10 % gap at the same deviation still switches."""
    sur = load_surface()
    ex = _Executor()
    kw = dict(scale_step=0.05, switch_threshold=0.035, std_max=0.04)
    loose = FrictionAdaptingPlanner(_Planner, ex, sur, **kw)
    strict = FrictionAdaptingPlanner(_Planner, _Executor(), sur, switch_sigmas=2.0, **kw)
    for p in (loose, strict):
        p.executor.est = FrictionEstimate(1.039, 0.027, 20)
    assert loose.target_scale(loose.executor.est) == pytest.approx(1.05)
    assert strict.target_scale(strict.executor.est) == 1.0
    assert strict.target_scale(FrictionEstimate(1.10, 0.027, 30)) == pytest.approx(1.10)
    assert strict.target_scale(FrictionEstimate(1.06, 0.027, 30)) == pytest.approx(1.05)


def test_tracking_executor_feeds_the_estimate_and_switches_its_model():
    """The closed loop holding MODEL.md's steady drift (R = 15 m, beta = -0.4
    rad, the nominal car's equilibrium) on a road with 10 % less grip, noise
    included: after 8 s the executor's estimate is D x 0.9 within three of
    its own standard deviations, which are below 0.05. A model switch is
    recorded and moves the model's D."""
    from test_tracking import _circle, _drift_equilibrium

    from planner.tracking import TrackingExecutor

    veh, sur = load_vehicle(), load_surface()
    v, delta, lam = _drift_equilibrium()
    n = 401
    states = _circle(v, -0.4, 15.0, n)
    inputs = np.tile([delta, lam], (n, 1))
    t = DT * np.arange(n)
    plant = load_plant("mismatch_D_m10").on_nominal(veh, sur)
    est = FrictionEstimator(veh, sur, DT, plant.noise_sigma.as_array())
    ex = TrackingExecutor(plant, veh, sur, DT, states[0], inputs[0], friction=est)
    ex.commit(t, states, inputs)
    for k0 in range(1, n, 40):
        seg = slice(k0, min(k0 + 40, n))
        ex.execute(t[seg], states[seg], inputs[seg])
    summary = ex.friction_summary()
    assert summary["windows"] == 40
    assert summary["D_scale_std"] < 0.05
    assert abs(summary["D_scale_estimate"] - 0.9) < 3.0 * summary["D_scale_std"]
    assert summary["D_scale_model"] == 1.0 and summary["switches"] == []
    switch = FrictionSwitch(8.0, 0.9, summary["D_scale_estimate"], summary["D_scale_std"], 1.0)
    ex.set_model_surface(scaled_surface(sur, 0.9), switch)
    assert ex.friction_summary()["D_scale_model"] == pytest.approx(0.9)
    assert ex.friction_summary()["switches"] == [dataclasses.asdict(switch)]


def test_plan_sigmas_plans_on_the_lower_side_of_a_noisy_estimate():
    """Oschersleben with 10 % more grip read 1.137 +/- 0.032 at t = 2.4 s:
    nearest to the estimate is D x 1.15, one deviation below it 1.105 and so
    D x 1.10. A sure estimate plans on its own step either way."""
    sur = load_surface()
    kw = dict(scale_step=0.05, switch_threshold=0.035, std_max=0.04, switch_sigmas=2.0)
    nearest = FrictionAdaptingPlanner(_Planner, _Executor(), sur, **kw)
    lower = FrictionAdaptingPlanner(_Planner, _Executor(), sur, plan_sigmas=1.0, **kw)
    early = FrictionEstimate(1.137, 0.032, 12)
    assert nearest.target_scale(early) == pytest.approx(1.15)
    assert lower.target_scale(early) == pytest.approx(1.10)
    sure = FrictionEstimate(0.899, 0.005, 60)
    assert nearest.target_scale(sure) == lower.target_scale(sure) == pytest.approx(0.90)
