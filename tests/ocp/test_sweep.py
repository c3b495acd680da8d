"""Sweeps on Dask (ocp.sweep): rows equal direct drives, resumability, error
rows, the start points and the straight-start rule, the command line.

The sweeps run on one 2-worker LocalCluster with processes (shared by the
module) over tiny open tracks written here, so each drive takes a few
seconds."""
from __future__ import annotations

import csv
import math

import pytest

from esm.manifold import load_or_build
from ocp.sweep import COLUMNS, build_tasks, run_sweep, start_points, straight_start
from ocp.sweep.__main__ import main
from ocp.sweep.results import ALL_COLUMNS, read_results, row_key, to_cells, write_results
from ocp.sweep.tasks import error_row
from planner.config import CONFIG_DIR
from planner.drive import drive_scenario
from planner.road import load_road

distributed = pytest.importorskip("distributed")

#: The default config without the cycle's deadline: a drive is then the same
#: however slow or loaded the machine (two workers on two cores).
NO_DEADLINE = CONFIG_DIR / "no_deadline.yaml"

#: Columns that do not depend on the wall clock.
DETERMINISTIC = ("track", "vehicle", "surface", "config", "s0_m", "v0_mps", "status", "completed", "finish_time_s",
                 "max_abs_beta_rad", "drift_time_share", "failed_plans", "unsafe_plans", "replans", "on_road",
                 "error")

TRACKS = {
    "short": ["straight: {length_m: 30.0}"],
    "bend": ["straight: {length_m: 15.0}", "arc: {radius_m: 30.0, angle_deg: 30.0, direction: left}",
             "straight: {length_m: 15.0}"],
    # 1.5 m wide: loads, but the 2 m wide car does not fit, so the drive raises at run time
    "narrow": ["straight: {length_m: 30.0}"],
}


@pytest.fixture(scope="module")
def tracks(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep_tracks")
    paths = {}
    for name, segs in TRACKS.items():
        width = 1.5 if name == "narrow" else 10.0
        paths[name] = d / f"{name}.yaml"
        paths[name].write_text(f"name: {name}\nwidth_m: {width}\nclosed: false\nsegments:\n"
                               + "".join(f"  - {seg}\n" for seg in segs))
    return paths


@pytest.fixture(scope="module")
def esm_cache(tmp_path_factory, vehicle, gravel):
    d = tmp_path_factory.mktemp("sweep_esm")
    load_or_build(vehicle, gravel, cache_dir=d)        # the workers then load it from here
    return d


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cl, distributed.Client(cl) as client:
        yield cl, client


@pytest.fixture(scope="module")
def swept(tracks, esm_cache, cluster, tmp_path_factory):
    """The 2-task sweep (short, bend) run once for the module, without the
    cycle's deadline (so its rows equal direct drives on any machine)."""
    out = tmp_path_factory.mktemp("sweep_out")
    tasks = build_tasks([tracks["short"], tracks["bend"]], configs=[NO_DEADLINE], cache_dir=esm_cache)
    seen = []
    outcome = run_sweep(tasks, out, client=cluster[1], on_progress=seen.append)
    return tasks, out, outcome, seen


def _read(path):
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        return tuple(reader.fieldnames), list(reader)


def test_two_task_sweep_rows_equal_direct_drives(swept, tracks, esm_cache):
    tasks, out, outcome, seen = swept
    assert outcome.ran == 2 and outcome.skipped == 0 and outcome.errors == 0 and outcome.workers == 2
    assert [p.done for p in sorted(seen, key=lambda p: p.done)] == [1, 2] and all(p.total == 2 for p in seen)
    header, rows = _read(out / "results.csv")
    assert header[:len(COLUMNS)] == COLUMNS and header == ALL_COLUMNS
    assert [r["track"] for r in rows] == ["short", "bend"]          # task order, whatever the finishing order
    for row, name in zip(rows, ("short", "bend")):
        res = drive_scenario(str(tracks[name]), 12.0, config_path=NO_DEADLINE, cache_dir=esm_cache)
        # no search stops on a deadline, so both drives are the same
        assert int(row["late_plans"]) == res.late_plans == 0
        assert row["status"] == res.status == "finished"
        assert row["completed"] == "true"
        assert float(row["finish_time_s"]) == res.finish_time_s          # bit for bit through the CSV
        assert float(row["max_abs_beta_rad"]) == res.max_abs_beta_rad
        assert float(row["drift_time_share"]) == res.drift_time_share
        assert int(row["failed_plans"]) == res.failed_plans and int(row["replans"]) == res.replans
        assert float(row["s0_m"]) == 0.0 and float(row["v0_mps"]) == 12.0
        assert row["vehicle"] == "reference_car" and row["surface"] == "gravel" and row["config"] == "no_deadline"
        assert row["ocp_time_s"] == row["ratio"] == row["error"] == ""
        assert float(row["plan_time_median_ms"]) <= float(row["plan_time_p95_ms"]) <= float(row["plan_time_max_ms"])
        assert float(row["first_plan_ms"]) > 0.0 and int(row["replans"]) >= 2     # the cycles' times are the others'
    summary = (out / "summary.md").read_text()
    assert "| short | 1/1 |" in summary and "| bend | 1/1 |" in summary


def test_rerun_skips_rows_already_done(swept, cluster, tmp_path):
    tasks, out, _, _ = swept
    first = read_results(out / "results.csv")
    # an interrupted sweep: only the second task's row made it to the file
    write_results(tmp_path / "results.csv", first[1:])
    outcome = run_sweep(tasks, tmp_path, client=cluster[1])
    assert (outcome.ran, outcome.skipped) == (1, 1)
    rows = read_results(tmp_path / "results.csv")
    assert [r["track"] for r in rows] == ["short", "bend"] and len({row_key(r) for r in rows}) == 2
    assert rows[1] == first[1]                                   # the stored row untouched
    assert {c: rows[0][c] for c in DETERMINISTIC} == {c: first[0][c] for c in DETERMINISTIC}
    text = (tmp_path / "results.csv").read_text()
    again = run_sweep(tasks, tmp_path, client=cluster[1])
    assert (again.ran, again.skipped) == (0, 2)
    assert (tmp_path / "results.csv").read_text() == text


def test_failing_task_gives_an_error_row_and_the_sweep_goes_on(tracks, esm_cache, cluster, tmp_path):
    tasks = build_tasks([tracks["narrow"], tracks["short"]], cache_dir=esm_cache)
    outcome = run_sweep(tasks, tmp_path, client=cluster[1])
    assert outcome.ran == 2 and outcome.errors == 1
    bad, good = read_results(tmp_path / "results.csv")
    assert bad["track"] == "narrow" and bad["status"] == "error" and bad["completed"] == "false"
    assert "footprint is not on the road" in bad["error"] and bad["finish_time_s"] == ""
    assert good["status"] == "finished" and good["error"] == ""
    assert "| narrow | 0/1 (1 error) |" in (tmp_path / "summary.md").read_text()
    # a task function that raises on the worker itself (not inside run_task)
    broken = run_sweep(tasks[1:], tmp_path / "broken", client=cluster[1], task_fn=len)
    (row,) = read_results(tmp_path / "broken" / "results.csv")
    assert broken.errors == 1 and row["status"] == "error" and row["error"].startswith("worker: TypeError")


def test_cli_against_a_running_scheduler(tracks, esm_cache, cluster, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["--tracks", str(tracks["narrow"]), "--scheduler", cluster[0].scheduler_address,
                 "--esm-cache", str(esm_cache), "--out", str(out)])
    assert code == 1                                  # done, but a task raised
    (row,) = read_results(out / "results.csv")
    assert row["status"] == "error" and (out / "summary.md").is_file()
    assert "[1/1] narrow" in capsys.readouterr().err


def test_start_points_and_the_straight_start_rule():
    mixed = load_road("mixed_circuit")          # segment geometry known exactly (tracks/mixed_circuit.yaml)
    L = 650.0 + 110.0 * math.pi
    assert start_points(mixed, 8) == pytest.approx([k * L / 8 for k in range(8)], abs=1e-6)
    assert start_points(load_road("uturn"), 8) == [0.0]
    assert straight_start(mixed, 0.0) == 0.0                 # on the 100 m start straight already
    # k = 1: in the first corner (R 40 m, ends at 100 + 20 pi); next straight is 60 m long
    s = straight_start(mixed, L / 8)
    assert 100.0 + 20.0 * math.pi <= s <= 100.0 + 20.0 * math.pi + 0.25
    # k = 3: 8 m before the hairpin; the 40 m straight after it is not longer than 40 m, so
    # the start moves past the R 20 m corner to the 200 m back straight
    end_r20 = 100 + 20 * math.pi + 60 + 25 * math.pi + 80 + 15 * math.pi + 40 + 10 * math.pi
    s = straight_start(mixed, 3 * L / 8)
    assert end_r20 <= s <= end_r20 + 0.25
    # wraps round the lap: from inside the last corner (R 30 m) to just after it, the start straight
    assert straight_start(mixed, L - 81.0) == pytest.approx(L - 80.0, abs=0.25)


def test_a_row_is_found_again_by_its_task():
    moved = build_tasks(["mixed_circuit"], starts=8, straight_starts=True)
    plain = build_tasks(["mixed_circuit"], starts=8)
    for t in moved + plain:
        assert row_key(to_cells(error_row(t, "x"))) == t.key()        # through the CSV cells and back
    # the same nominal start moved by the straight-start rule is another task
    assert moved[0].key() == plain[0].key() and moved[1].key() != plain[1].key()
    assert moved[1].s0_nominal_m == plain[1].s0_m and moved[1].s0_m > plain[1].s0_m


def test_cli_bad_input_and_dry_run(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["--tracks", "no_such_track", "--out", str(out)]) == 2
    assert main(["--tracks", "uturn", "--starts", "0", "--out", str(out)]) == 2
    assert main(["--tracks", "uturn", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("ocp.sweep: error:") == 3 and "Traceback" not in err
    assert not out.exists()
    assert main(["--tracks", "mixed_circuit,uturn", "--starts", "8", "--straight-starts", "--dry-run",
                 "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1 + 8 + 1                         # header, 8 starts on the lap, uturn only at 0
    assert lines[1].split()[5:7] == ["0.000", "0.000"] and lines[-1].split()[1] == "uturn"
    assert not out.exists()
