"""The store of built CasADi functions (esm.common.memo) and the planner
objects that take their functions from it."""
import dataclasses
import threading

import numpy as np
import pytest

from esm.common.memo import BuiltFunctions
from planner.ramp_kernel import RampKernel
from planner.transient import TransientModel


def test_a_key_is_built_once_and_the_least_recently_used_goes_first():
    store, calls = BuiltFunctions(maxsize=2), []

    def build(name):
        return lambda: calls.append(name) or name.upper()

    assert store.get("a", build("a")) == "A" and store.get("a", build("a")) == "A"
    assert calls == ["a"] and (store.hits, store.misses) == (1, 1)
    store.get("b", build("b"))
    store.get("a", build("a"))            # a is now the most recently used
    store.get("c", build("c"))            # so b goes
    assert len(store) == 2 and calls == ["a", "b", "c"]
    store.get("a", build("a"))
    store.get("b", build("b"))
    assert calls == ["a", "b", "c", "b"]


def test_a_store_must_keep_something():
    with pytest.raises(ValueError, match="maxsize must be at least 1, got 0"):
        BuiltFunctions(maxsize=0)


def test_threads_asking_for_one_key_get_one_value():
    store, seen = BuiltFunctions(), []
    barrier = threading.Barrier(4)

    def ask():
        barrier.wait()
        seen.append(store.get("k", lambda: object()))

    threads = [threading.Thread(target=ask) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    # Two threads may both build before either keeps its value; the store
    # keeps one of them, and every later call gets that one.
    kept = store.get("k", lambda: None)
    assert len(seen) == 4 and len(store) == 1 and any(kept is v for v in seen)
    assert store.get("k", lambda: None) is kept


def test_a_second_transient_model_of_the_same_car_shares_the_first_ones_functions(vehicle, gravel):
    a = TransientModel(vehicle, gravel, 0.02, 40, 10, check_stride=10)
    b = TransientModel(vehicle, gravel, 0.02, 40, 10, check_stride=10)
    assert a._one is b._one and a._summary is b._summary
    # a different rate limit, stride, car or surface builds its own
    assert TransientModel(vehicle, gravel, 0.02, 40, 10, check_stride=10, delta_rate_max_radps=3.0)._one is not a._one
    assert TransientModel(vehicle, gravel, 0.02, 40, 10, check_stride=20)._summary is not a._summary
    heavier = dataclasses.replace(vehicle, mass_kg=1.1 * vehicle.mass_kg)
    assert TransientModel(heavier, gravel, 0.02, 40, 10, check_stride=10)._one is not a._one
    grippier = dataclasses.replace(gravel, D=1.1 * gravel.D)
    assert TransientModel(vehicle, grippier, 0.02, 40, 10, check_stride=10)._one is not a._one


def test_a_shared_function_gives_the_rollouts_of_one_built_alone(vehicle, gravel, manifold):
    """The store's function is the one a model would build itself, so the
    rollouts agree bit for bit."""
    shared = TransientModel(vehicle, gravel, 0.02, 40, 10, check_stride=10)
    alone = TransientModel(vehicle, gravel, 0.02, 40, 10, check_stride=10)
    alone._one, alone._summary = alone._functions()
    assert alone._one is not shared._one
    i = len(manifold.v_mps) // 2
    v, b, r, d, lam = (float(manifold.v_mps[i]), float(manifold.beta_rad[i]), float(manifold.yaw_rate_radps[i]),
                       float(manifold.delta_rad[i]), float(manifold.lam[i]))
    targets = (np.array([d, 0.0, -0.3]), np.array([lam, 0.2, 0.8]))
    np.testing.assert_array_equal(shared.rollouts(v, b, r, d, lam, *targets).states,
                                  alone.rollouts(v, b, r, d, lam, *targets).states)


def test_a_second_ramp_kernel_of_the_same_grid_shares_its_functions(vehicle, gravel):
    grid = (np.linspace(-0.5, 0.5, 5), np.linspace(-0.5, 1.5, 5))
    a = RampKernel(vehicle, gravel, 0.02, 40, 10, grid, compiled=False)
    b = RampKernel(vehicle, gravel, 0.02, 40, 10, grid, compiled=False)
    assert a._gap_fn is b._gap_fn and a._pose_fn is b._pose_fn
    finer = (np.linspace(-0.5, 0.5, 7), grid[1])
    assert RampKernel(vehicle, gravel, 0.02, 40, 10, finer, compiled=False)._gap_fn is not a._gap_fn


def test_the_closed_loops_model_functions_are_built_once_per_car_surface_and_numbers(vehicle, gravel):
    """The plant's step, the friction estimator's window and the tracking
    controller's Jacobians: the same arguments give the same function,
    another surface (D) or step gives another."""
    from planner.friction import _window_function
    from planner.plant import load_plant, plant_step_function
    from planner.tracking import TrackingController

    grippier = dataclasses.replace(gravel, D=1.1 * gravel.D)
    step = plant_step_function(vehicle, gravel, 0.02, 2)
    assert plant_step_function(vehicle, gravel, 0.02, 2) is step
    assert plant_step_function(vehicle, grippier, 0.02, 2) is not step
    assert plant_step_function(vehicle, gravel, 0.04, 2) is not step
    window = _window_function(vehicle, gravel, 0.02, 10, 2)
    assert _window_function(vehicle, gravel, 0.02, 10, 2) is window
    assert _window_function(vehicle, grippier, 0.02, 10, 2) is not window
    lagged, ideal = load_plant("lagged"), load_plant("ideal")
    a = TrackingController(vehicle, gravel, lagged, 0.02)
    assert TrackingController(vehicle, gravel, lagged, 0.02)._jacobians is a._jacobians
    # the ideal plant has no lag and no dead time: another augmented model
    assert TrackingController(vehicle, gravel, ideal, 0.02)._jacobians is not a._jacobians
    assert TrackingController(vehicle, grippier, lagged, 0.02)._jacobians is not a._jacobians
