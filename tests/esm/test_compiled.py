"""esm.common.compiled: a CasADi function compiled to C, cached, loaded back."""
import casadi as ca
import numpy as np
import pytest

from esm.common.compiled import compiled_function, find_compiler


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
