"""esm.common.compiled: a CasADi function compiled to C, cached, loaded back."""
import gc
import os

import casadi as ca
import numpy as np
import pytest

from esm.common.compiled import compiled_function, compiled_library, find_compiler


def _fn():
    x = ca.SX.sym("x", 3)
    y = ca.vertcat(ca.sin(x[0]) * ca.atan(x[1]) + ca.sqrt(1 + x[2] ** 2), ca.exp(-x[0]) * x[2])
    return ca.Function("probe", [x], [y]).map(4)


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
def test_compiled_equals_the_virtual_machine_and_is_cached(tmp_path):
    f = _fn()
    X = np.random.default_rng(1).normal(size=(3, 4))
    first = compiled_function(f, cache_dir=tmp_path)
    assert first.compiled and first.library.exists() and first.compile_time_s > 0
    np.testing.assert_array_equal(np.asarray(first.function(X)), np.asarray(f(X)))     # bit for bit
    again = compiled_function(f, cache_dir=tmp_path)
    assert again.compiled and again.library == first.library and again.compile_time_s == 0.0
    assert len(list(tmp_path.glob("*.so"))) == 1


def test_a_failing_compiler_falls_back_to_the_virtual_machine(tmp_path):
    f = _fn()
    out = compiled_function(f, cache_dir=tmp_path, compiler="false")      # `false` exits with 1
    assert not out.compiled and out.function is f and "compile failed" in out.reason
    assert not list(tmp_path.glob("*.so"))


def _one_child():
    x = ca.SX.sym("x", 3)
    return ca.Function("probe_rows", [x], [ca.vertcat(ca.atan2(x[0], x[1]) * x[2], ca.tan(x[1]) - x[0], x[2] ** 2)])


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
@pytest.mark.parametrize("helpers", [0, 1, 3])
def test_row_loop_equals_casadi_on_every_row_with_any_helpers(tmp_path, helpers):
    """A one-in, one-out function gets the C row loop: serially and shared
    with helper threads (any number, rows not a multiple of the chunk) it
    gives CasADi's numbers, bit for bit."""
    f = _one_child()
    out = compiled_function(f, cache_dir=tmp_path)
    assert out.columns is not None
    rows = np.random.default_rng(2).normal(size=(23, 3))
    ref = np.asarray(f.map(23)(rows.T)).T
    np.testing.assert_array_equal(out.columns(rows), ref)
    pool = out.columns.pool(helpers)
    assert pool.threads == helpers
    for _ in range(3):                                             # the pool serves batch after batch
        job = pool.start(rows, chunk=4)
        np.testing.assert_array_equal(job.finish(), ref)
        np.testing.assert_array_equal(job.finish(), ref)           # a second finish returns the same rows
    np.testing.assert_array_equal(out.columns(rows[:0]), np.zeros((0, 3)))


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
def test_row_loop_rejects_a_wrong_shape(tmp_path):
    out = compiled_function(_one_child(), cache_dir=tmp_path)
    with pytest.raises(ValueError, match=r"expected an \(n, 3\) array"):
        out.columns(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="out must be"):
        out.columns(np.zeros((4, 3)), out=np.zeros((3, 3)))


def test_functions_of_several_inputs_get_no_row_loop(tmp_path):
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    out = compiled_function(ca.Function("two_in", [x, y], [x * y]), cache_dir=tmp_path)
    assert out.columns is None


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
def test_compiled_library_is_cached_by_its_source(tmp_path):
    src = "double twice(double x) { return 2.0 * x; }\n"
    first = compiled_library("twice", src, cache_dir=tmp_path)
    assert first.library is not None and first.compile_time_s > 0
    again = compiled_library("twice", src, cache_dir=tmp_path)
    assert again.library == first.library and again.compile_time_s == 0.0
    other = compiled_library("twice", src + "/* changed */\n", cache_dir=tmp_path)
    assert other.library != first.library
    broken = compiled_library("broken", "this is not C", cache_dir=tmp_path)
    assert broken.library is None and "compile failed" in broken.reason


@pytest.mark.skipif(find_compiler() is None or not os.path.isdir("/proc/self/task"),
                    reason="no C compiler, or no /proc to count threads")
def test_pools_stop_their_helpers_when_collected(tmp_path):
    """A pool's helper threads go with it: many pools made and dropped
    leave no thread behind."""
    out = compiled_function(_one_child(), cache_dir=tmp_path)
    rows = np.random.default_rng(3).normal(size=(5, 3))
    before = len(os.listdir("/proc/self/task"))
    for _ in range(20):
        pool = out.columns.pool(2)
        assert len(os.listdir("/proc/self/task")) >= before + 2
        pool.start(rows).finish()
        del pool
        gc.collect()
    assert len(os.listdir("/proc/self/task")) == before


@pytest.mark.skipif(find_compiler() is None or not hasattr(os, "fork"), reason="no C compiler, or no fork")
def test_a_forked_child_does_its_batches_alone(tmp_path):
    """The helpers are not forked with a process: in a child, a pool's batch
    is done by the caller alone, with the same numbers."""
    import multiprocessing
    out = compiled_function(_one_child(), cache_dir=tmp_path)
    pool = out.columns.pool(1)
    rows = np.random.default_rng(4).normal(size=(9, 3))
    ref = pool.start(rows).finish().copy()
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()

    def child():
        queue.put(pool.start(rows).finish())

    proc = ctx.Process(target=child)
    proc.start()
    got = queue.get(timeout=30)
    proc.join(timeout=30)
    assert proc.exitcode == 0
    np.testing.assert_array_equal(got, ref)
