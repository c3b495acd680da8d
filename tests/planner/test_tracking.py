"""The closed loop (planner/tracking.py and its use in planner/drive.py):
the LQR's model, convergence onto equilibria, the drive with a plant, and
the ideal plant's drive equal to the open-loop one bit for bit."""
import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.optimize import fsolve

from esm.model import InputIndex, StateIndex as S, dynamics
from esm.params import load_surface, load_vehicle
from esm.simulate import simulate
from planner.config import load_planner_config
from planner.drive import plant_limited_config, start_state
from planner.errors import PlannerError
from planner.plant import NoiseSigma, load_plant
from planner.road import load_road
from planner.road.footprint import edge_distance, footprint_corners_frenet
from planner.search import Planner
from planner.state import State
from planner.trajectory import COMMAND_COLUMNS, TRAJECTORY_COLUMNS, Trajectory
from planner.tracking import TrackingController, TrackingExecutor, path_frame_errors

DT = 0.02
QUIET = NoiseSigma(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _track(plant, states, inputs, x0, n_steps, segment=40):
    """Track a reference from the true state ``x0`` for ``n_steps``; the
    path-frame errors at every sample (the start included)."""
    veh, sur = load_vehicle(), load_surface()
    t = DT * np.arange(len(states))
    ex = TrackingExecutor(plant, veh, sur, DT, x0, inputs[0])
    ex.commit(t, states, inputs)
    xs = [x0]
    for k0 in range(1, n_steps + 1, segment):
        seg = slice(k0, min(k0 + segment, n_steps + 1))
        x, _ = ex.execute(t[seg], states[seg], inputs[seg])
        xs.append(x)
    xs = np.vstack([np.atleast_2d(a) for a in xs])
    return t[:len(xs)], path_frame_errors(xs, states[:len(xs)]), ex


def _offset(state, lateral_m, heading_rad):
    """``state`` moved ``lateral_m`` to the left of its path and turned by ``heading_rad``."""
    chi = state[S.PSI] + state[S.BETA]
    out = state.copy()
    out[S.X] -= lateral_m * math.sin(chi)
    out[S.Y] += lateral_m * math.cos(chi)
    out[S.PSI] += heading_rad
    return out


def _circle(v, beta, R, n):
    """A steady circle: (n, 6) states, counter-clockwise for R > 0."""
    r = v / R
    chi = r * DT * np.arange(n)
    states = np.zeros((n, 6))
    states[:, S.X], states[:, S.Y] = R * np.sin(chi), R * (1.0 - np.cos(chi))
    states[:, S.PSI], states[:, S.V], states[:, S.BETA], states[:, S.R] = chi - beta, v, beta, r
    return states


def _drift_equilibrium(R=15.0, beta=-0.4):
    """(v, delta, lam) of the steady drift at radius R and side-slip beta
    (MODEL.md's sanity point: about 7.182 m/s, 0.0422 rad, 0.4639)."""
    veh, sur = load_vehicle(), load_surface()

    def residual(p):
        v, delta, lam = p
        d = dynamics(veh, sur, v, beta, v / R, delta, lam)
        return [d.v_dot, d.beta_dot, d.r_dot]

    sol = fsolve(residual, [7.18, 0.042, 0.464], xtol=1e-13)
    assert np.max(np.abs(residual(sol))) < 1e-9
    return sol


def test_jacobians_match_finite_differences():
    """The LQR's A, B: the augmented one-step model's derivatives, checked
    against central differences of the numpy model (no lag, no dead time:
    the command is the input)."""
    veh, sur = load_vehicle(), load_surface()
    ctrl = TrackingController(veh, sur, load_plant("ideal"), DT)
    z = np.array([3.0, -1.0, 0.4, 9.0, -0.3, 0.5, 0.05, 0.4])
    c = np.array([0.05, 0.4])
    A, B = (np.asarray(m) for m in ctrl._jacobians(z, c))

    def step(x, u):
        return simulate(veh, sur, x, np.array([0.0, DT]), np.vstack([u, u]), dt_max_s=DT / 2,
                        interp="previous").states[-1]

    h = 1e-6
    for j in range(6):
        dx = np.zeros(6); dx[j] = h
        fd = (step(z[:6] + dx, c) - step(z[:6] - dx, c)) / (2 * h)
        assert np.allclose(A[:6, j], fd, atol=1e-6)
    for j in range(2):
        du = np.zeros(2); du[j] = h
        fd = (step(z[:6], c + du) - step(z[:6], c - du)) / (2 * h)
        assert np.allclose(B[:6, j], fd, atol=1e-6)


def test_straight_line_offset_converges():
    """Straight at constant speed (delta = lam = 0 holds 12 m/s): from 0.3 m
    left and 0.05 rad off (pointing away), the lagged plant (no noise) is
    back within 5 cm and 0.025 rad after 3 s, and within 2 cm after 4.5 s."""
    n = 400
    states = np.zeros((n, 6))
    states[:, S.X], states[:, S.V] = 12.0 * DT * np.arange(n), 12.0
    inputs = np.zeros((n, 2))
    plant = dataclasses.replace(load_plant("lagged"), noise_sigma=QUIET)
    t, err, _ = _track(plant, states, inputs, _offset(states[0], 0.3, 0.05), 299)
    assert abs(err["lateral_m"][0] - 0.3) < 1e-12
    lat, hd = np.abs(err["lateral_m"]), np.abs(err["heading_rad"])
    assert np.max(lat[t >= 3.0]) < 0.05 and np.max(hd[t >= 3.0]) < 0.025
    assert np.max(lat[t >= 4.5]) < 0.02


def test_steady_drift_offset_converges_with_noise():
    """A steady drift of the ESM (R = 15 m, beta = -0.4 rad): from 0.3 m and 0.05 rad off, the lagged plant, noise
    included, is within 6 cm, 0.03 rad of heading and 0.025 rad of
    side-slip after 2.5 s, and within 3 cm after 4.5 s."""
    v, delta, lam = _drift_equilibrium()
    n = 400
    states = _circle(v, -0.4, 15.0, n)
    inputs = np.tile([delta, lam], (n, 1))
    t, err, ex = _track(load_plant("lagged"), states, inputs, _offset(states[0], 0.3, 0.05), 299)
    late = t >= 2.5
    lat = np.abs(err["lateral_m"])
    assert np.max(lat[late]) < 0.06 and np.max(lat[t >= 4.5]) < 0.03
    assert np.max(np.abs(err["heading_rad"][late])) < 0.03
    assert np.max(np.abs(err["beta_rad"][late])) < 0.025
    # the feedforward alone never removes the offset
    ol = simulate(load_vehicle(), load_surface(), _offset(states[0], 0.3, 0.05), t, inputs[:len(t)],
                  interp="previous").states
    assert np.max(np.abs(path_frame_errors(ol, states[:len(t)])["lateral_m"][late])) > 0.2


def test_planner_plans_from_a_perturbed_off_lattice_state(manifold):
    veh, sur = load_vehicle(), load_surface()
    road = load_road("uturn")
    planner = Planner(manifold, road, veh, sur, load_planner_config())
    s = start_state(road, 12.0)
    st = State(s.x_m + 0.0123, s.y_m + 0.3071, s.psi_rad + 0.0437, 12.377, beta_rad=0.0131, r_radps=0.0219,
               delta_rad=0.0123, lam=0.0456)
    p = planner.plan(st)
    assert p.feasible and p.depth >= 2
    assert np.array_equal(p.states[0], st.to_array())
    assert tuple(p.inputs[0]) == (st.delta_rad, st.lam)


def _cli_drive(tmp_path, monkeypatch, name, *extra):
    """``python -m planner drive --track uturn`` in this process, without
    the pictures of the open-loop drive (they do not change the results)."""
    import planner.plots
    from planner.__main__ import main

    monkeypatch.setattr(planner.plots, "save_all", lambda *a, **k: [])
    out = tmp_path / name
    cfg = tmp_path / "machine_free.yaml"       # the searches' deadline off: the same plans on any machine
    cfg.write_text("base: default\ntiming:\n  search_deadline_s: 0.0\n")
    code = main(["drive", "--track", "uturn", "--config", str(cfg), "--out", str(out), *extra])
    return code, out


def test_ideal_plant_drive_equals_the_open_loop_drive_bit_for_bit(tmp_path, monkeypatch):
    code0, out0 = _cli_drive(tmp_path, monkeypatch, "default")
    code1, out1 = _cli_drive(tmp_path, monkeypatch, "ideal", "--plant", "ideal")
    assert code0 == code1 == 0
    a, b = Trajectory.from_csv(out0 / "trajectory.csv"), Trajectory.from_csv(out1 / "trajectory.csv")
    for f in dataclasses.fields(Trajectory):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert (x is None and y is None) or np.array_equal(x, y), f.name
    assert (out0 / "trajectory.csv").read_bytes() == (out1 / "trajectory.csv").read_bytes()
    s0, s1 = (json.loads((o / "summary.json").read_text()) for o in (out0, out1))
    assert s0["plant"]["name"] == "ideal" and s0["tracking"] is None
    drop = {"plan_time_ms", "first_plan_ms", "plant", "tracking"}
    assert {k: v for k, v in s0.items() if k not in drop} == {k: v for k, v in s1.items() if k not in drop}
    assert not a.has_commands


def test_lagged_plant_drive(tmp_path, monkeypatch):
    """The U-turn with the lagged plant: on the road to the end, the
    summary's tracking figures, the command columns, the rate limit, and
    the slowest cycle's split (searches, then realisation and design)."""
    code, out = _cli_drive(tmp_path, monkeypatch, "lagged", "--plant", "lagged")
    summary = json.loads((out / "summary.json").read_text())
    assert code == 0 and summary["completed"] and summary["on_road"]
    tk = summary["tracking"]
    for key in ("lateral_error_rms_m", "lateral_error_max_m", "heading_error_rms_rad", "beta_error_rms_rad",
                "saturation_share", "control_step_ms_p50", "control_step_ms_p99"):
        assert math.isfinite(tk[key]), key
    assert tk["lateral_error_rms_m"] < 0.3 and tk["lateral_error_max_m"] < 1.0
    assert summary["plant"]["name"] == "lagged" and summary["plant"]["steer_rate_max_radps"] == 3.0
    # the slowest cycle: its searches are a part of it (the realisation and LQR design the rest), and
    # the drive's thread computed for some of it
    pt = summary["plan_time_ms"]
    assert 0.0 < pt["max_cycle_search"] < pt["max"] and 0.0 < pt["max_cycle_cpu"]
    assert tk["recovered_plans"] == 0
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == TRAJECTORY_COLUMNS + COMMAND_COLUMNS
    tr = Trajectory.from_csv(out / "trajectory.csv")
    rate = np.abs(np.diff(tr.delta_rad)) / np.diff(tr.t_s)
    assert np.max(rate) <= 3.0 * (1 + 1e-6)                          # csv rounding: 9 digits
    veh = load_vehicle()
    assert np.all(np.abs(tr.delta_cmd_rad) <= veh.delta_max_rad + 1e-9)
    assert np.all((tr.lam_cmd >= veh.lam_min - 1e-9) & (tr.lam_cmd <= veh.lam_max + 1e-9))
    assert (out / "tracking.png").is_file()


def test_realised_reference_is_reproduced_by_the_model_and_keeps_a_consistent_one():
    """:meth:`TrackingExecutor.realise`: a consistent reference (the steady
    drift) comes back as itself; an inconsistent one (the same circle with
    a yaw rate 10 % too low for its path) comes back as what the nominal
    car does, which the lagged plant (no noise) then tracks to within a
    millimetre, while it is centimetres off the inconsistent one."""
    v, delta, lam = _drift_equilibrium()
    n = 200
    states = _circle(v, -0.4, 15.0, n)
    inputs = np.tile([delta, lam], (n, 1))
    plant = dataclasses.replace(load_plant("lagged"), noise_sigma=QUIET)
    veh, sur = load_vehicle(), load_surface()
    ex = TrackingExecutor(plant, veh, sur, DT, states[0], inputs[0], stress_friction_share=0.1)
    real = ex.realise(DT * np.arange(n), states, inputs)
    xs, us = real.states, real.inputs
    assert np.max(np.abs(xs - states)) < 1e-6 and np.max(np.abs(us - inputs)) < 1e-9
    # The stressed cars (D 10 % lower and higher) start at the plan's start and cannot hold the same drift.
    assert ex.stress_friction == (-0.1, 0.1) and len(real.stressed) == 2
    for x in real.stressed:
        assert np.array_equal(x[0], states[0])
        assert np.max(np.hypot(x[:, S.X] - states[:, S.X], x[:, S.Y] - states[:, S.Y])) > 0.01
    bad = states.copy()
    bad[:, S.R] *= 0.9                                       # r no longer matches the path's curvature
    real = ex.realise(DT * np.arange(n), bad, inputs)
    xs, us = real.states, real.inputs
    assert np.array_equal(xs[0], bad[0])
    _, err_real, _ = _track(plant, xs, us, xs[0], n - 1)
    _, err_bad, _ = _track(plant, bad, inputs, bad[0], n - 1)
    assert np.max(np.abs(err_real["lateral_m"])) < 1e-3
    assert np.max(np.abs(err_bad["lateral_m"])) > 0.01


def test_a_realisation_from_a_car_beside_the_plan_starts_there_and_converges_onto_it():
    """:meth:`TrackingExecutor.realise` with ``start`` (the reference
    fallback's plans, realised from the measured car): the realisation's
    first state is the car's, 0.3 m to the left of the steady drift and
    turned by 0.02 rad, and the controller brings it onto the drift's path
    (lateral error within 4 cm after 3 s and 1 cm after 4.5 s, heading
    within 0.02 rad after 2 s and 0.008 rad after 4 s, up to 6 s of the
    8 s reference); without
    ``start`` it is the drift itself."""
    v, delta, lam = _drift_equilibrium()
    n = 400
    t = DT * np.arange(n)
    states = _circle(v, -0.4, 15.0, n)
    inputs = np.tile([delta, lam], (n, 1))
    plant = dataclasses.replace(load_plant("lagged"), noise_sigma=QUIET)
    ex = TrackingExecutor(plant, load_vehicle(), load_surface(), DT, states[0], inputs[0])
    car = _offset(states[0], 0.3, 0.02)
    real = ex.realise(t, states, inputs, start=car)
    assert np.array_equal(real.states[0], car)
    err = path_frame_errors(real.states, states)
    upto = t <= 6.0
    lat, hd, tt = np.abs(err["lateral_m"])[upto], np.abs(err["heading_rad"])[upto], t[upto]
    assert lat[0] == pytest.approx(0.3, abs=1e-9)
    assert np.max(lat[tt >= 3.0]) < 0.04 and np.max(lat[tt >= 4.5]) < 0.01
    assert np.max(hd[tt >= 2.0]) < 0.02 and np.max(hd[tt >= 4.0]) < 0.008
    own = ex.realise(t, states, inputs)
    assert np.max(np.abs(own.states - states)) < 1e-6


def test_plans_for_a_plant_keep_its_rate_limit_share_and_the_extra_margin(manifold):
    """``plant_limited_config``: the lagged plant's 3 rad/s at the default
    share 0.8 gives the primitives 2.4 rad/s and the transients' beta bound
    becomes the closed loop's, the straight family follows its slip ramp
    and the ESM family keeps only its holding child; a plant without a rate
    limit keeps the config's rate. A tracked planner keeps
    ``closed_loop.extra_margin_m`` beyond the search margin below the root."""
    cfg = load_planner_config()
    lagged = plant_limited_config(cfg, load_plant("lagged"))
    assert lagged.primitives.delta_rate_max_radps == 0.8 * 3.0
    assert lagged.primitives.transient_beta_max_rad == cfg.closed_loop.transient_beta_max_rad == 1.0
    # Only full-reference ramps: the straight family follows its slip ramp, the ESM family holds its equilibrium.
    assert lagged.primitives.straight_slip_ramp and not cfg.primitives.straight_slip_ramp
    assert lagged.primitives.esm_r_offsets_radps == lagged.primitives.esm_beta_offsets_rad == (0.0,)
    assert lagged.primitives.esm_speed_offsets_mps == (0.0,) and len(cfg.primitives.esm_r_offsets_radps) > 1
    assert lagged.primitives.transient_speed_margin_mps == cfg.closed_loop.speed_margin_mps == 0.5
    assert cfg.primitives.transient_speed_margin_mps == 0.0
    free = plant_limited_config(cfg, load_plant("ideal"))             # no rate limit: only the beta bound
    assert free.primitives.delta_rate_max_radps == cfg.primitives.delta_rate_max_radps
    veh, sur = load_vehicle(), load_surface()
    road = load_road("uturn")
    tracked = Planner(manifold, road, veh, sur, lagged, tracked=True)
    assert tracked.tracking_margin_m == cfg.closed_loop.extra_margin_m > 0
    assert Planner(manifold, road, veh, sur, cfg).tracking_margin_m == 0.0
    p = tracked.plan(start_state(road, 12.0))
    assert p.feasible and p.depth >= 2
    M = cfg.timing.steps_per_primitive
    later = p.states[M:]                                     # after the first primitive
    s, d = footprint_corners_frenet(road, later[:, S.X], later[:, S.Y], later[:, S.PSI], veh.length_m, veh.width_m)
    clearance = float(np.min(edge_distance(road, s, d)))
    assert clearance >= cfg.road.road_margin_m + cfg.closed_loop.extra_margin_m - 0.01
    rate = np.abs(np.diff(p.inputs[:, InputIndex.DELTA])) / DT
    assert np.max(rate) <= 2.4 + 1e-9


def test_the_realisation_in_one_casadi_call_equals_the_step_by_step_rollout(manifold):
    """:meth:`TrackingExecutor.realise` rolls the controller and the car out
    in one CasADi call per car; the step-by-step rollout (the prediction's,
    in Python) gives the same states and applied inputs to rounding, on a
    U-turn plan under the lagged plant (a dead time, lags, a rate limit),
    for the nominal car and both stressed ones."""
    from collections import deque

    from planner.config import load_planner_config
    from planner.drive import start_state
    from planner.road import load_road
    from planner.search import Planner

    veh, sur = load_vehicle(), load_surface()
    road = load_road("uturn")
    plan = Planner(manifold, road, veh, sur, load_planner_config()).plan(start_state(road, 12.0))
    plant = load_plant("lagged")
    ex = TrackingExecutor(plant, veh, sur, DT, plan.states[0], plan.inputs[0], stress_friction_share=0.05)
    assert ex.controller.delay == 1
    real = ex.realise(plan.t_s, plan.states, plan.inputs)
    gains = ex.controller.design(plan.t_s, plan.states, plan.inputs)
    _, w = ex.controller.reference(plan.inputs)
    n = len(plan.t_s)
    for car, got in zip((None, *ex._stress_steps), (real.states, *real.stressed)):
        xs, us = ex._rollout(gains, plan.states[0].copy(), plan.inputs[0].copy(), deque([w[1].copy()]),
                             w[0].copy(), 0, n - 1, step=car)
        np.testing.assert_allclose(got[1:], xs, rtol=0, atol=1e-9)
        if car is None:
            np.testing.assert_allclose(real.inputs[1:], us, rtol=0, atol=1e-12)
    # the realisation is a real change of the plan (the rollout is not the identity)
    assert np.max(np.abs(real.states - plan.states)) > 1e-4


def test_the_compiled_controller_gives_the_same_gains_and_realisations_bit_for_bit(manifold):
    """``compiled=True`` (the drive's setting) runs the step Jacobians and
    the closed-loop steps compiled to C: on a U-turn plan under the lagged
    plant and under a 100 ms dead time, the LQR gains, the nominal
    realisation and both stressed ones are those of CasADi's virtual
    machine, bit for bit (skipped without a C compiler)."""
    from esm.common.compiled import find_compiler
    from planner.drive import start_state
    from planner.road import load_road
    from planner.search import Planner

    if find_compiler() is None:
        pytest.skip("no C compiler")
    veh, sur = load_vehicle(), load_surface()
    road = load_road("uturn")
    plan = Planner(manifold, road, veh, sur, load_planner_config()).plan(start_state(road, 12.0))
    for name in ("lagged", "mismatch_dead_time_100ms"):
        plant = load_plant(name)
        got = []
        for compiled in (False, True):
            ex = TrackingExecutor(plant, veh, sur, DT, plan.states[0], plan.inputs[0], stress_friction_share=0.05,
                                  compiled=compiled)
            got.append((ex.controller.design(plan.t_s, plan.states, plan.inputs).K,
                        ex.realise(plan.t_s, plan.states, plan.inputs)))
        (k_vm, r_vm), (k_c, r_c) = got
        assert np.array_equal(k_vm, k_c)
        assert np.array_equal(r_vm.states, r_c.states) and np.array_equal(r_vm.inputs, r_c.inputs)
        assert len(r_c.stressed) == 2
        assert all(np.array_equal(a, b) for a, b in zip(r_vm.stressed, r_c.stressed))
        assert np.max(np.abs(r_c.states - plan.states)) > 1e-4      # a real rollout, not the plan handed back



def test_the_recovery_stretch_is_the_drive_the_controller_will_make():
    """:meth:`TrackingExecutor.predict_stretch` (``closed_loop.recovery_root``):
    the true car starts 0.3 m left of a straight at 12 m/s and 0.05 rad
    off (the lagged plant without noise, so the truth is the nominal car).
    After 0.4 s driven, the stretch from the switch 0.2 s ahead to 1.6 s
    after it starts at the closed-loop prediction
    (:meth:`TrackingExecutor.predict`), and it is the drive the executor then
    makes, to 1e-6: the car drifts out to 0.53 m, then the controller
    brings it back to 0.14 m; the applied steering keeps the rate limit."""
    n = 400
    states = np.zeros((n, 6))
    states[:, S.X], states[:, S.V] = 12.0 * DT * np.arange(n), 12.0
    inputs = np.zeros((n, 2))
    plant = dataclasses.replace(load_plant("lagged"), noise_sigma=QUIET)
    veh, sur = load_vehicle(), load_surface()
    t = DT * np.arange(n)
    ex = TrackingExecutor(plant, veh, sur, DT, _offset(states[0], 0.3, 0.05), inputs[0])
    ex.commit(t, states, inputs)
    ex.execute(t[1:21], states[1:21], inputs[1:21])
    x, u = ex.predict_stretch(10, 80)
    assert x.shape == (81, 6) and u.shape == (81, 2)
    assert np.allclose(x[0], ex.predict(inputs[21:31]), rtol=0.0, atol=1e-12)
    driven, applied = ex.execute(t[21:111], states[21:111], inputs[21:111])
    assert np.allclose(x, driven[9:], rtol=0.0, atol=1e-6)
    assert np.allclose(u, applied[9:], rtol=0.0, atol=1e-6)
    lat = np.abs(path_frame_errors(x, states[30:111])["lateral_m"])
    assert 0.50 < lat[0] < np.max(lat) < 0.55 and lat[-1] < 0.15
    assert np.max(np.abs(np.diff(u[:, InputIndex.DELTA]))) <= plant.steer_rate_max_radps * DT + 1e-9


def test_the_yaw_inertia_stressed_cars_hold_a_steady_drift_and_part_in_a_transient():
    """``stress_inertia_share`` (``closed_loop.stress_inertia_share``): the
    plan is also driven on the cars with the yaw inertia 10 % lower and
    higher, after the friction-stressed ones. A steady drift needs no yaw
    moment, so the yaw inertia does not enter it: both cars hold the drift
    as the nominal car does (to 1e-6), while the friction-stressed cars
    drift off it. On a reference the model does not reproduce (the
    drift's yaw rate 10 % low), the controller must turn the car, and the
    two inertias answer differently: their paths part by more than a
    millimetre. A share of 1 or more is rejected."""
    v, delta, lam = _drift_equilibrium()
    n = 200
    states = _circle(v, -0.4, 15.0, n)
    inputs = np.tile([delta, lam], (n, 1))
    plant = dataclasses.replace(load_plant("lagged"), noise_sigma=QUIET)
    ex = TrackingExecutor(plant, load_vehicle(), load_surface(), DT, states[0], inputs[0],
                          stress_friction_share=0.05, stress_inertia_share=0.1)
    assert ex.stress_friction == (-0.05, 0.05) and ex.stress_inertia == (-0.1, 0.1)
    real = ex.realise(DT * np.arange(n), states, inputs)
    assert len(real.stressed) == 4
    grip_low, grip_high, light, heavy = real.stressed
    for x in (light, heavy):
        assert np.max(np.abs(x - states)) < 1e-6
    for x in (grip_low, grip_high):
        assert np.max(np.hypot(x[:, S.X] - states[:, S.X], x[:, S.Y] - states[:, S.Y])) > 0.01
    bad = states.copy()
    bad[:, S.R] *= 0.9
    real = ex.realise(DT * np.arange(n), bad, inputs)
    _, _, light, heavy = real.stressed
    assert np.max(np.hypot(light[:, S.X] - heavy[:, S.X], light[:, S.Y] - heavy[:, S.Y])) > 1e-3
    with pytest.raises(PlannerError, match="stress_inertia_share"):
        TrackingExecutor(plant, load_vehicle(), load_surface(), DT, states[0], inputs[0], stress_inertia_share=1.0)


def test_the_drive_gives_its_executor_the_configs_stressed_cars(manifold):
    """:func:`planner.drive.planner_for_plant` with the default config: a
    tracked plant's executor realises each plan on the cars with D 5 %
    lower and higher and with the yaw inertia 10 % lower and higher
    (``closed_loop.stress_friction_share``, ``stress_inertia_share``); the
    ideal plant has no executor."""
    from planner.drive import planner_for_plant, start_state
    from planner.road import load_road

    cfg = load_planner_config()
    assert (cfg.closed_loop.stress_friction_share, cfg.closed_loop.stress_inertia_share) == (0.05, 0.1)
    road, veh, sur = load_road("uturn"), load_vehicle(), load_surface()
    start = start_state(road, 12.0)
    _, ex = planner_for_plant(manifold, road, veh, sur, cfg, load_plant("lagged"), start, threads=1)
    assert ex.stress_friction == (-0.05, 0.05) and ex.stress_inertia == (-0.1, 0.1)
    assert len(ex._stress_steps) == 4
    _, none = planner_for_plant(manifold, road, veh, sur, cfg, load_plant("ideal"), start, threads=1)
    assert none is None
