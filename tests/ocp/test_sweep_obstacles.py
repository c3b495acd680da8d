"""Sweeps over obstacle files (``ocp.sweep --obstacles``): the ``obstacles``
column and the resume key (results files from before obstacles read as
``none``), a bad obstacle file exiting 2 before anything runs, and the OCP
solved once per start *and* obstacle file.

One real sweep of a 30 m straight with and without a cone, on a one-worker
LocalCluster (a few seconds per drive)."""
from __future__ import annotations

import csv
from pathlib import Path

import pytest

from esm.manifold import default_cache_dir
from ocp.sweep import build_tasks, run_sweep
from ocp.sweep.__main__ import main
from ocp.sweep.results import ALL_COLUMNS, read_results, row_key
from planner.config import CONFIG_DIR
from planner.drive import drive_scenario

distributed = pytest.importorskip("distributed")

TRACK = "name: short\nwidth_m: 10.0\nclosed: false\nsegments:\n  - straight: {length_m: 30.0}\n"
#: The default config without the cycle's deadline: the row equals the direct
#: drive however slow or loaded the machine.
NO_DEADLINE = CONFIG_DIR / "no_deadline.yaml"
CONE = "description: a cone in the middle\nobstacles:\n  - circle: {s_m: 18.0, d_m: 0.0, radius_m: 0.25}\n"


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("obstacle_sweep")
    (folder / "short.yaml").write_text(TRACK)
    (folder / "cone.yaml").write_text(CONE)
    return folder / "short.yaml", folder / "cone.yaml"


@pytest.mark.parametrize("body, names", [
    ("obstacles:\n  - circle: {s_m: 10.0, d_m: 0.0, radius_m: -1}\n", ("bad_cone.yaml", "radius_m")),
    ("obstacles:\n  - circle: {s_m: 10.0, d_m: 0.0, radius_m: 0.3, side: up}\n", ("bad_cone.yaml", "side")),
    ("obstacles:\n  - circle: {s_m: 10.0, d_m: 40.0, radius_m: 0.3}\n", ("bad_cone.yaml", "off the road")),
    (None, ("no_such_obstacles",)),
])
def test_bad_obstacle_file_exits_2_before_running(files, tmp_path, capsys, monkeypatch, body, names):
    import ocp.sweep.runner

    def must_not_run(*args, **kwargs):
        raise AssertionError("the sweep ran")

    monkeypatch.setattr(ocp.sweep.runner, "run_sweep", must_not_run)
    track, _ = files
    obstacles = "no_such_obstacles"
    if body is not None:
        obstacles = tmp_path / "bad_cone.yaml"
        obstacles.write_text(body)
    out = tmp_path / "out"
    code = main(["--tracks", str(track), "--obstacles", f"none,{obstacles}", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("ocp.sweep: error:")
    assert all(n in err[0] for n in names), err[0]
    assert not out.exists()


def test_a_sweep_row_names_its_obstacle_file_and_resumes_by_it(files, manifold, tmp_path):
    track, cone = files
    cache = default_cache_dir()
    tasks = build_tasks([track], obstacles=["none", cone], configs=[NO_DEADLINE], cache_dir=cache)
    assert [t.obstacles_name for t in tasks] == ["none", "cone"] and len({t.key() for t in tasks}) == 2
    with_ocp = build_tasks([track], obstacles=["none", cone], ocp=True)
    assert len({t.ocp_key() for t in with_ocp}) == 2               # the OCP depends on the obstacles
    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cl, distributed.Client(cl) as client:
        outcome = run_sweep(tasks[1:], out, client=client)
        assert outcome.ran == 1 and outcome.errors == 0
        with open(out / "results.csv", newline="") as fh:
            reader = csv.DictReader(fh)
            header, rows = tuple(reader.fieldnames), list(reader)
        assert header == ALL_COLUMNS and "obstacles" in header
        (row,) = rows
        assert row["obstacles"] == "cone" and row["status"] == "finished"
        res = drive_scenario(str(track), 12.0, config_path=NO_DEADLINE, cache_dir=cache, obstacles=str(cone))  # that drive
        assert res.obstacle_free and float(row["finish_time_s"]) == res.finish_time_s
        assert "obstacles cone" in (out / "summary.md").read_text()
        # a results file from before the obstacles column: its rows are 'none', and resume as such
        old = tmp_path / "old"
        old.mkdir()
        old_columns = [c for c in ALL_COLUMNS if c != "obstacles"]
        base = dict(row, obstacles="")
        with open(old / "results.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=old_columns, lineterminator="\n")
            w.writeheader()
            w.writerow({c: base[c] for c in old_columns})
        (stored,) = read_results(old / "results.csv")
        assert stored["obstacles"] == "none" and row_key(stored) == tasks[0].key()
        again = run_sweep(tasks[:1], old, client=client)
        assert (again.ran, again.skipped) == (0, 1)
    assert Path(out / "results.csv").is_file()
