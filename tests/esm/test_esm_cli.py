"""``python -m esm.build``: output contract and errors."""
import json
import subprocess
import sys

import numpy as np

from esm.params import VEHICLE_DIR


def run(*args, cwd):
    return subprocess.run([sys.executable, "-m", "esm.build", *args], cwd=cwd, capture_output=True, text=True)


def test_build_writes_npz_json_and_pictures(tmp_path):
    out = tmp_path / "esm.npz"
    p = run("--out", str(out), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "no failed points" in p.stderr and "radii solved" in p.stderr
    with np.load(out) as z:
        n = len(z["R_m"])
        assert n >= 1000
        meta = json.loads(str(z["metadata_json"]))
    assert meta["vehicle"]["name"] == "reference_car" and meta["surface"]["name"] == "gravel"
    assert json.loads((tmp_path / "esm.json").read_text())["n_equilibria"] == n
    assert (tmp_path / "esm_equilibria.png").stat().st_size > 10000
    assert (tmp_path / "esm_inputs.png").stat().st_size > 10000
    assert not list(tmp_path.glob("*.tmp*"))


def _assert_clean_failure(p, tmp_path, *needles):
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert lines[-1].startswith("esm.build: error: ") and sum(": error: " in l for l in lines) == 1
    for n in needles:
        assert n in p.stderr
    assert not list(tmp_path.glob("**/*.npz"))


def test_unknown_vehicle(tmp_path):
    p = run("--vehicle", "nope", "--out", str(tmp_path / "x.npz"), cwd=tmp_path)
    _assert_clean_failure(p, tmp_path, "unknown vehicle 'nope'", "reference_car")


def test_missing_and_misspelled_fields(tmp_path):
    text = (VEHICLE_DIR / "reference_car.yaml").read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("lf_m: 1.283", "lf: 1.283"))
    p = run("--vehicle", str(bad), "--out", str(tmp_path / "x.npz"), cwd=tmp_path)
    _assert_clean_failure(p, tmp_path, "bad.yaml", "unknown field(s) lf", "allowed fields")
    bad.write_text(text.replace("cog_height_m: 0.589\n", ""))
    p = run("--vehicle", str(bad), "--out", str(tmp_path / "x.npz"), cwd=tmp_path)
    _assert_clean_failure(p, tmp_path, "bad.yaml", "missing field 'cog_height_m' [m]")


def test_surface_with_no_equilibria_in_range(tmp_path):
    # friction so low that even the widest circle needs v < v_min = 1 m/s
    ice = tmp_path / "glass.yaml"
    ice.write_text("name: glass\nB: 5.0\nC: 2.0\nD: 0.0001\nE: 1.0\nsource: a test surface\n")
    p = run("--surface", str(ice), "--out", str(tmp_path / "x.npz"), cwd=tmp_path)
    _assert_clean_failure(p, tmp_path, "no equilibria within the bounds", "glass")
