"""Sweeps over plants (``ocp.sweep --plants``): the ``plant`` column and the
tracking columns, resume keys that include the plant (and results files from
before plants, read as ``ideal``), bad plants exiting 2 before anything runs,
``ideal`` rows equal to the direct drive, and the OCP solved once per start
whatever the plants.

The sweeps run on one 2-worker LocalCluster (shared by the module) on a
30 m straight written here, so each drive takes a few seconds; the OCP test
uses stand-in task functions (no solve)."""
from __future__ import annotations

import csv
import functools
import shutil
import sys
import uuid
from pathlib import Path

import pytest

from esm.manifold import default_cache_dir
from esm.params import load_surface, load_vehicle
from ocp.sweep import build_tasks, run_sweep
from ocp.sweep.__main__ import main
from ocp.sweep.results import ALL_COLUMNS, read_results, row_key, summary_markdown, write_results
from ocp.sweep.tasks import plant_for_task, task_row_base
from planner.config import CONFIG_DIR
from planner.drive import drive_scenario
from planner.plant import PLANT_DIR, load_plant

distributed = pytest.importorskip("distributed")
cloudpickle = pytest.importorskip("cloudpickle")

PLANTS = ("ideal", "lagged", "mismatch_D_m15")
#: The default config without the cycle's deadline, so that a row equals the
#: direct drive however slow or loaded the machine (two workers on two cores).
NO_DEADLINE = CONFIG_DIR / "no_deadline.yaml"
#: Columns that do not depend on the wall clock (those of the old layout).
DETERMINISTIC = ("track", "vehicle", "surface", "config", "s0_m", "v0_mps", "status", "completed", "finish_time_s",
                 "max_abs_beta_rad", "drift_time_share", "failed_plans", "unsafe_plans", "replans", "on_road",
                 "error", "s0_nominal_m", "surface_D")
TRACKING = ("lateral_error_rms_m", "lateral_error_max_m", "heading_error_rms_rad", "beta_error_rms_rad",
            "saturation_share")
#: The columns added with plants.
NEW = ("plant", "reason", "end_s_m") + TRACKING + ("unrealised_plans", "reference_plans", "alternative_plans",
                                                   "stress_waived_plans", "prefix_plans")


@pytest.fixture(scope="module")
def track(tmp_path_factory):
    p = tmp_path_factory.mktemp("plant_sweep_track") / "short.yaml"
    p.write_text("name: short\nwidth_m: 10.0\nclosed: false\nsegments:\n  - straight: {length_m: 30.0}\n")
    return p


@pytest.fixture(scope="module")
def esm_cache(manifold):
    """The session's ESM cache (built once for every test), where the workers load it from."""
    return default_cache_dir()


@pytest.fixture(scope="module")
def client():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cl, distributed.Client(cl) as c:
        yield c


@pytest.fixture(scope="module")
def swept(track, esm_cache, client, tmp_path_factory):
    """One start of the straight under the three plants, run once for the module."""
    out = tmp_path_factory.mktemp("plant_sweep_out")
    tasks = build_tasks([track], plants=PLANTS, configs=[NO_DEADLINE], cache_dir=esm_cache)
    outcome = run_sweep(tasks, out, client=client)
    return tasks, out, outcome


def _read(path):
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        return tuple(reader.fieldnames), list(reader)


def test_plant_column_distinguishes_rows(swept, track, esm_cache):
    tasks, out, outcome = swept
    assert outcome.ran == 3 and outcome.errors == 0
    header, rows = _read(out / "results.csv")
    assert header == ALL_COLUMNS and all(c in header for c in NEW)
    assert [r["plant"] for r in rows] == list(PLANTS)
    assert len({row_key(r) for r in rows}) == 3 and len({t.key() for t in tasks}) == 3
    ideal, lagged, mismatch = rows
    assert all(ideal[c] == "" for c in TRACKING + ("unrealised_plans", "reference_plans", "alternative_plans",
                                                   "stress_waived_plans", "prefix_plans"))
    for r in (lagged, mismatch):
        assert all(float(r[c]) >= 0.0 for c in TRACKING) and int(r["unrealised_plans"]) >= 0
        assert int(r["reference_plans"]) >= 0 and int(r["alternative_plans"]) >= 0
    # the lagged row is the direct closed-loop drive (deterministic: seeded noise)
    res = drive_scenario(str(track), 12.0, config_path=NO_DEADLINE, cache_dir=esm_cache, plant="lagged")
    assert lagged["status"] == res.status and float(lagged["finish_time_s"]) == res.finish_time_s
    assert float(lagged["lateral_error_rms_m"]) == res.tracking.lateral_error_rms_m
    assert float(lagged["saturation_share"]) == res.tracking.saturation_share
    # a drive that did not finish says where it ended; a finished one does not
    for r in rows:
        assert (r["end_s_m"] == "") == (r["completed"] == "true")
    summary = (out / "summary.md").read_text()
    assert "| short | " + " | ".join("1/1" if r["completed"] == "true" else "0/1" for r in rows) + " |" in summary
    assert "gravel / lagged" in summary and "## Tracking" in summary and "## Drives that did not finish" in summary


def test_ideal_only_rows_equal_the_old_columns(swept, track, esm_cache):
    tasks, out, _ = swept
    default = build_tasks([track], configs=[NO_DEADLINE], cache_dir=esm_cache)     # no plants given: ideal alone
    assert [t.plant_name for t in default] == ["ideal"] and default[0] == tasks[0]
    ideal = read_results(out / "results.csv")[0]
    res = drive_scenario(str(track), 12.0, config_path=NO_DEADLINE, cache_dir=esm_cache)     # perfect actuation
    assert ideal["status"] == res.status == "finished" and float(ideal["finish_time_s"]) == res.finish_time_s
    assert float(ideal["max_abs_beta_rad"]) == res.max_abs_beta_rad and int(ideal["replans"]) == res.replans
    assert float(ideal["drift_time_share"]) == res.drift_time_share
    assert {c: ideal[c] for c in NEW} == {c: "" for c in NEW} | {"plant": "ideal"}
    # the summary of ideal rows alone has the layout it had before plants
    md = summary_markdown([ideal])
    assert "plant" not in md and "## Tracking" not in md and "| short | 1/1 |" in md


def test_rerun_does_not_recompute_and_keys_include_the_plant(swept, client, tmp_path):
    tasks, out, _ = swept
    shutil.copy(out / "results.csv", tmp_path / "results.csv")
    text = (tmp_path / "results.csv").read_text()
    again = run_sweep(tasks, tmp_path, client=client)
    assert (again.ran, again.skipped) == (0, 3) and (tmp_path / "results.csv").read_text() == text
    # the same start under another plant is another task: only the missing plant runs
    first = read_results(tmp_path / "results.csv")
    write_results(tmp_path / "results.csv", first[:1])                # the ideal row alone
    part = run_sweep(tasks[:2], tmp_path, client=client)
    assert (part.ran, part.skipped) == (1, 1)
    rows = read_results(tmp_path / "results.csv")
    assert [r["plant"] for r in rows] == ["ideal", "lagged"] and rows[0] == first[0]
    assert {c: rows[1][c] for c in DETERMINISTIC + TRACKING} == {c: first[1][c] for c in DETERMINISTIC + TRACKING}


def test_results_file_without_plant_column_resumes_as_ideal(swept, client, tmp_path):
    tasks, out, _ = swept
    old_columns = [c for c in ALL_COLUMNS if c not in NEW]
    ideal = read_results(out / "results.csv")[0]
    with open(tmp_path / "results.csv", "w", newline="") as fh:         # a file written before plants
        w = csv.DictWriter(fh, fieldnames=old_columns, lineterminator="\n")
        w.writeheader()
        w.writerow({c: ideal[c] for c in old_columns})
    (old,) = read_results(tmp_path / "results.csv")
    assert old["plant"] == "ideal" and row_key(old) == tasks[0].key()
    assert run_sweep(tasks[:1], tmp_path, client=client).ran == 0
    more = run_sweep(tasks[:2], tmp_path, client=client)               # add the lagged plant
    assert (more.ran, more.skipped) == (1, 1)
    header, rows = _read(tmp_path / "results.csv")
    assert header == ALL_COLUMNS and [r["plant"] for r in rows] == ["ideal", "lagged"]
    assert all(rows[0][c] == ideal[c] for c in old_columns if c not in ("wall_s", "drive_wall_s"))


@pytest.mark.parametrize("body, names", [
    ("base: lagged\nsteer_tau_s: -1\n", ("bad_plant.yaml", "steer_tau_s")),
    ("base: lagged\nsteer_tua_s: 0.1\n", ("bad_plant.yaml", "steer_tua_s")),
    ("base: lagged\nsurface: no_such/surface.yaml\n", ("bad_plant.yaml", "surface")),
    ("base: lagged\ndead_time_s: 0.03\n", ("bad_plant.yaml", "dead_time_s")),   # not whole 0.02 s steps
    (None, ("no_such_plant",)),
    ("base: ideal\n", ("two plants", "ideal")),                                  # a second plant named ideal
])
def test_bad_plant_exits_2_before_running(tmp_path, capsys, monkeypatch, body, names):
    import ocp.sweep.runner

    def must_not_run(*args, **kwargs):
        raise AssertionError("the sweep ran")

    monkeypatch.setattr(ocp.sweep.runner, "run_sweep", must_not_run)
    if body is None:
        plant = "no_such_plant"
    else:
        folder = tmp_path / ("ideal" if "two plants" in names else "p")
        folder.mkdir()
        plant = folder / ("ideal.yaml" if "two plants" in names else "bad_plant.yaml")
        plant.write_text(body)
    out = tmp_path / "out"
    first = "ideal" if "two plants" in names else "lagged"
    code = main(["--tracks", "uturn", "--plants", f"{first},{plant}", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("ocp.sweep: error:")
    assert all(n in err[0] for n in names), err[0]
    assert not out.exists()


def test_plant_truth_in_a_sweep():
    """A plant at the format's default car and surface drives the task's own
    ones; a plant naming its truth keeps it."""
    snow, car = load_surface("snow"), load_vehicle("reference_car")
    ideal = plant_for_task(load_plant("ideal"), car, snow)
    assert ideal.is_perfect_for(car, snow) and ideal.surface == snow
    lagged = plant_for_task(load_plant("lagged"), car, snow)
    assert lagged.surface == snow and lagged.steer_tau_s == 0.1
    mismatch = plant_for_task(load_plant("mismatch_D_m15"), car, snow)
    assert mismatch.surface.name == "gravel_D_m15" and mismatch.vehicle == car
    assert mismatch.surface_file == str(PLANT_DIR / "truth" / "gravel_D_m15.yaml")


# ------------------------------------------------------------------ the OCP once per start

def _fake_drive(task):
    """A stand-in drive: a lap time per plant, the OCP never asked for."""
    assert not task.ocp, "the runner must drive with the OCP off"
    fin = {"ideal": 20.0, "lagged": 21.0, "mismatch_D_m15": 22.0}[task.plant_name] + task.s0_m / 1000.0
    return task_row_base(task) | {"status": "finished", "completed": True, "finish_time_s": fin, "wall_s": 1.0,
                                  "drive_wall_s": 1.0, "on_road": True}


def _fake_ocp(folder, task):
    """A stand-in OCP that leaves a file per call in ``folder``."""
    (Path(folder) / f"{task.track_name}-{task.s0_m:.3f}-{uuid.uuid4().hex}").touch()
    return {"ocp_time_s": 16.0 + task.s0_m / 1000.0, "ocp_status": "Solve_Succeeded", "ocp_iterations": 12,
            "ocp_wall_s": 5.0}


def test_ocp_is_solved_once_per_start_whatever_the_plants(client, tmp_path):
    cloudpickle.register_pickle_by_value(sys.modules[__name__])     # the workers cannot import this module
    calls = tmp_path / "calls"
    calls.mkdir()
    ocp_fn = functools.partial(_fake_ocp, str(calls))
    tasks = build_tasks(["mixed_circuit"], plants=PLANTS, starts=2, ocp=True)
    assert len(tasks) == 6 and len({t.ocp_key() for t in tasks}) == 2
    out = tmp_path / "out"
    outcome = run_sweep(tasks, out, client=client, task_fn=_fake_drive, ocp_fn=ocp_fn)
    assert outcome.ran == 6 and outcome.errors == 0
    assert len(list(calls.iterdir())) == 2                          # one solve per start, not per plant
    rows = read_results(out / "results.csv")
    for r in rows:
        s0 = float(r["s0_m"])
        assert float(r["ocp_time_s"]) == 16.0 + s0 / 1000.0 and r["ocp_status"] == "Solve_Succeeded"
        assert float(r["ratio"]) == float(r["finish_time_s"]) / float(r["ocp_time_s"])
        assert float(r["ocp_wall_s"]) == 5.0
    # the solve's time counts once per start in the rows' wall times
    assert sorted(float(r["wall_s"]) for r in rows) == [1.0] * 4 + [6.0] * 2
    # a rerun that lost a row takes the OCP of its start from the rows kept
    write_results(out / "results.csv", rows[1:])
    again = run_sweep(tasks, out, client=client, task_fn=_fake_drive, ocp_fn=ocp_fn)
    assert (again.ran, again.skipped) == (1, 5) and len(list(calls.iterdir())) == 2
    assert read_results(out / "results.csv")[0]["ocp_time_s"] == rows[0]["ocp_time_s"]


@pytest.mark.parametrize("keep", ["failed", "all"])
def test_trajectories_of_the_drives_that_did_not_finish_are_kept(track, esm_cache, tmp_path, monkeypatch, keep):
    """``ocp.sweep --trajectories``: a task whose drive does not finish (here
    cut at 1 s of driving, ``time_limit``) writes its ``trajectory.csv``,
    named after its key, into the folder; a drive that finishes writes one
    only with ``all``, and its file ends past the finish time of its row."""
    import dataclasses

    import planner.drive as pd
    from ocp.sweep.tasks import TRAJECTORY_CHOICES
    from ocp.sweep.tasks import run_task
    from planner.config import load_planner_config
    from planner.trajectory import Trajectory

    assert TRAJECTORY_CHOICES == ("none", "failed", "all")
    (task,) = build_tasks([track], cache_dir=esm_cache)
    folder = tmp_path / "trajectories"
    task = dataclasses.replace(task, trajectories=keep, trajectory_dir=str(folder))
    path = folder / task.trajectory_name()
    assert task.trajectory_name() == "short__reference_car__gravel__default__ideal__none__s0_0.000m.csv"
    row = run_task(task)
    assert row["status"] == "finished"
    if keep == "all":
        tr = Trajectory.from_csv(path)
        assert tr.t_s[-1] >= row["finish_time_s"] and tr.t_s[0] == 0.0
    else:
        assert not path.exists()
    real = pd.drive
    monkeypatch.setattr(pd, "drive", lambda *a, **k: real(*a, **(k | {"max_time_s": 1.0})))
    row = run_task(task)
    assert row["status"] == "time_limit"
    tr = Trajectory.from_csv(path)
    assert 1.0 <= tr.t_s[-1] <= 1.0 + load_planner_config().timing.replan_period_s + 1e-9


def test_bad_trajectories_choice_exits_2(tmp_path, capsys):
    out = tmp_path / "o"
    with pytest.raises(SystemExit) as exc:
        main(["--tracks", "uturn", "--trajectories", "some", "--out", str(out)])
    assert exc.value.code == 2 and "invalid choice: 'some'" in capsys.readouterr().err
    assert not out.exists()
