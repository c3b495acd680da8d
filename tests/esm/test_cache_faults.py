"""Injected faults in the disk caches: a damaged ESM file is rebuilt, a
damaged compiled library is compiled again, each with a warning."""
from __future__ import annotations

import ctypes
import logging

import numpy as np
import pytest

from esm.common.compiled import compiled_library, find_compiler
from esm.common.errors import ConfigError
from esm.manifold import ARRAY_FIELDS, Manifold, load_or_build


def _spoil(path, how):
    data = bytearray(path.read_bytes())
    if how == "truncated":
        path.write_bytes(bytes(data[: len(data) // 2]))
    elif how == "flipped":                  # one byte in the middle of the arrays
        data[len(data) // 2] ^= 0xFF
        path.write_bytes(bytes(data))
    elif how == "garbage":
        path.write_bytes(b"not a zip file at all" * 10)
    elif how == "empty":
        path.write_bytes(b"")


@pytest.fixture(scope="module")
def built(tmp_path_factory, vehicle, gravel):
    d = tmp_path_factory.mktemp("esm_faults")
    m = load_or_build(vehicle, gravel, cache_dir=d)
    (path,) = d.glob("*.npz")
    return m, path, path.read_bytes()


@pytest.mark.parametrize("how", ["truncated", "flipped", "garbage", "empty"])
def test_damaged_esm_file_is_refused(built, how, tmp_path):
    _, path, good = built
    bad = tmp_path / path.name
    bad.write_bytes(good)
    _spoil(bad, how)
    with pytest.raises(ConfigError, match="damaged|not an ESM file") as exc:
        Manifold.load(bad)
    assert str(bad) in str(exc.value)


def test_damaged_esm_cache_is_rebuilt_with_a_warning(built, vehicle, gravel, caplog):
    m, path, good = built
    path.write_bytes(good)
    _spoil(path, "flipped")
    with caplog.at_level(logging.WARNING, logger="esm.manifold"):
        again = load_or_build(vehicle, gravel, cache_dir=path.parent)
    assert any("rebuilding" in r.getMessage() for r in caplog.records)
    for f in ARRAY_FIELDS:
        np.testing.assert_array_equal(getattr(again, f), getattr(m, f))
    Manifold.load(path)                                     # replaced by a good file


def test_arrays_that_disagree_with_their_hash_are_refused(built, tmp_path):
    """An npz rewritten with one value changed (valid zip, valid CRCs) but the
    stored hash of the old arrays."""
    import io
    import json

    _, path, good = built
    with np.load(io.BytesIO(good)) as z:
        members = {k: z[k] for k in z.files}
    members["v_mps"] = members["v_mps"].copy()
    members["v_mps"][7] += 1e-9
    bad = tmp_path / path.name
    np.savez(bad, **members)
    assert json.loads(str(members["metadata_json"]))["arrays_sha256"]
    with pytest.raises(ConfigError, match="do not match their stored hash"):
        Manifold.load(bad)


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
@pytest.mark.parametrize("how", ["truncated", "flipped", "no_stamp"])
def test_damaged_compiled_library_is_compiled_again(tmp_path, how, caplog):
    src = "double thrice(double x) { return 3.0 * x; }\n"
    first = compiled_library("thrice", src, cache_dir=tmp_path)
    lib = first.library
    assert lib is not None and lib.with_name(lib.name + ".sha256").is_file()
    if how == "no_stamp":
        lib.with_name(lib.name + ".sha256").unlink()
    else:
        _spoil(lib, how)
    with caplog.at_level(logging.WARNING, logger="esm.common.compiled"):
        again = compiled_library("thrice", src, cache_dir=tmp_path)
    assert again.library == lib and again.compile_time_s > 0          # compiled now, not taken from the cache
    assert any("compiling it again" in r.getMessage() for r in caplog.records)
    fn = ctypes.CDLL(str(again.library)).thrice
    fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_double]
    assert fn(2.5) == 7.5
    third = compiled_library("thrice", src, cache_dir=tmp_path)
    assert third.compile_time_s == 0.0                                 # and cached again
