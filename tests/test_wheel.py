"""What a user gets from ``pip install .``: build the wheel, install it into a
fresh virtual environment and run every command from a folder outside the
checkout, with no PYTHONPATH, so only the installed files can be used.

About 25 s of CPU, most of it the drive, so it runs with the rest of the
suite. Building the wheel needs the build requirement (setuptools) from the
package index, as ``pip install .`` does.
"""
from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from planner.road.loader import shipped_tracks_dir

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("esm", "planner", "ocp")
TIMEOUT_S = 600

# Not part of the source, kept out of the copy the wheel is built from: these
# folders of the checkout root (esm/build is a package, so only at the root) ...
_NOT_SOURCE_AT_ROOT = {".git", ".venv", "out", "build", "dist", ".pytest_cache", ".cache"}
# ... and these anywhere.
_NOT_SOURCE_ANYWHERE = shutil.ignore_patterns("__pycache__", "*.egg-info")


def _not_source(folder: str, names: list[str]) -> set[str]:
    skipped = set(_NOT_SOURCE_ANYWHERE(folder, names))
    if Path(folder) == ROOT:
        skipped |= _NOT_SOURCE_AT_ROOT & set(names)
    return skipped


def _clean_env(**extra: str) -> dict[str, str]:
    """The caller's environment without anything that points Python at a
    checkout or another environment."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON") and k != "VIRTUAL_ENV"}
    env.update(extra)
    return env


def _run(cmd: list, *, cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    p = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=TIMEOUT_S)
    assert p.returncode == 0, f"{' '.join(map(str, cmd))} exited {p.returncode}:\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return p


def _expected_wheel_files() -> set[str]:
    """Every module and data file of the source tree, by its path in the wheel."""
    names = {p.relative_to(ROOT).as_posix() for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")
             if "__pycache__" not in p.parts}
    names |= {p.relative_to(ROOT).as_posix() for p in (ROOT / "planner" / "configs").glob("*.yaml")}
    names |= {p.relative_to(ROOT).as_posix() for p in (ROOT / "planner" / "plants").glob("*.yaml")}
    names |= {p.relative_to(ROOT).as_posix() for p in (ROOT / "esm" / "data").rglob("*.yaml")}
    names |= {f"planner/tracks/{p.name}" for pattern in ("*.yaml", "*.csv") for p in (ROOT / "tracks").glob(pattern)}
    return names


@dataclass(frozen=True)
class Installed:
    wheel: Path
    python: Path       # interpreter of the venv holding the wheel
    purelib: Path      # that venv's site-packages
    work: Path         # empty folder outside the checkout, the commands' cwd
    cache: Path        # XDG_CACHE_HOME of the commands
    env: dict[str, str]

    def run(self, *args) -> subprocess.CompletedProcess:
        return _run([self.python, *args], cwd=self.work, env=self.env)


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Installed:
    base = tmp_path_factory.mktemp("wheel")
    src = base / "src"
    shutil.copytree(ROOT, src, ignore=_not_source)
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-w", base / "dist", src], cwd=base, env=_clean_env())
    (wheel,) = (base / "dist").glob("sbmp-*.whl")

    venv = base / "venv"
    _run([sys.executable, "-m", "venv", "--system-site-packages", venv], cwd=base, env=_clean_env())
    python = venv / "bin" / "python"
    purelib = Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                        cwd=base, env=_clean_env()).stdout.strip())
    # The dependencies (casadi, numpy, ...) come from the environment running
    # the tests, which need not be the system one --system-site-packages
    # reaches. A plain path line in a .pth only extends sys.path: the .pth
    # files in that folder (such as an editable install of this project) are
    # not run, and it comes after the venv's own site-packages.
    (purelib / "_sbmp_test_dependencies.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    _run([python, "-m", "pip", "install", "--no-deps", "--no-index", wheel], cwd=base, env=_clean_env())

    work = base / "work"
    work.mkdir()
    cache = base / "cache"
    env = _clean_env(XDG_CACHE_HOME=str(cache), MPLCONFIGDIR=str(base / "mplconfig"), MPLBACKEND="Agg")
    return Installed(wheel, python, purelib, work, cache, env)


def test_source_tree_finds_the_top_level_tracks_folder():
    assert shipped_tracks_dir() == ROOT / "tracks"


def test_wheel_holds_every_module_and_data_file(installed):
    with zipfile.ZipFile(installed.wheel) as z:
        names = set(z.namelist())
    missing = _expected_wheel_files() - names
    assert not missing, f"not in the wheel: {sorted(missing)}"
    assert "planner/tracks/uturn.yaml" in names and "esm/build/__main__.py" in names
    assert not any(n.startswith(("tests/", "bench/", "tracks/")) for n in names)


def test_packages_and_data_resolve_to_the_venv(installed):
    probe = ("import json, sys, esm, planner, ocp, esm.params, planner.config, planner.road\n"
             "print(json.dumps({'files': [m.__file__ for m in (esm, planner, ocp)],\n"
             "  'dirs': [str(esm.params.DATA_DIR), str(planner.config.CONFIG_DIR), str(planner.road.TRACKS_DIR)],\n"
             "  'tracks': planner.road.shipped_tracks(), 'path': sys.path}))\n")
    got = json.loads(installed.run("-c", probe).stdout)
    for f in got["files"] + got["dirs"]:
        assert Path(f).is_relative_to(installed.purelib), f
    assert Path(got["dirs"][2]) == installed.purelib / "planner" / "tracks"
    assert {"uturn", "wide_turn", "mixed_circuit"} <= set(got["tracks"])
    assert not any(p and Path(p).resolve() == ROOT for p in got["path"])


def test_esm_build_from_the_wheel(installed):
    out = installed.work / "esm.npz"
    installed.run("-m", "esm.build", "--no-plots", "--out", out)
    with np.load(out) as z:
        assert len(z["R_m"]) >= 1000
        assert json.loads(str(z["metadata_json"]))["surface"]["name"] == "gravel"


def test_planner_track_from_the_wheel(installed):
    out = installed.work / "uturn.png"
    p = installed.run("-m", "planner", "track", "--track", "uturn", "--out", out)
    assert "uturn: length 107.124 m, open" in p.stdout + p.stderr
    assert out.stat().st_size > 10000


def test_planner_drive_from_the_wheel(installed):
    out = installed.work / "drive"
    installed.run("-m", "planner", "drive", "--track", "uturn", "--out", out)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["track"] == "uturn" and summary["status"] == "finished"
    # the drive built its manifold in the test's cache, not the user's
    assert list((installed.cache / "sbmp" / "esm").glob("*.npz"))


def test_ocp_solve_from_the_wheel(installed):
    out = installed.work / "ocp"
    installed.run("-m", "ocp.solve", "--track", "uturn", "--out", out)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["track"] == "uturn" and summary["success"] is True
    assert summary["solver_status"] == "Solve_Succeeded"
