"""Injected faults in a sweep: a worker killed mid-task gives a ``worker:``
error row and the rerun runs that task again (no duplicate rows); Ctrl-C
leaves a valid ``results.csv`` that a rerun resumes; a results folder that
cannot be written is a clear error (exit 2) that leaves the old results as
they were."""
from __future__ import annotations

import functools
import os
import signal
import sys

import pytest

from esm.manifold import load_or_build
from ocp.sweep import build_tasks, run_sweep
from ocp.sweep.__main__ import main
from ocp.sweep.results import read_results, row_key
from ocp.sweep.tasks import run_task
from readonly import read_only

distributed = pytest.importorskip("distributed")
cloudpickle = pytest.importorskip("cloudpickle")


@pytest.fixture(scope="module")
def setup(tmp_path_factory, vehicle, gravel):
    d = tmp_path_factory.mktemp("sweep_fault_tracks")
    paths = {}
    for name, seg in (("short", "straight: {length_m: 25.0}"), ("other", "straight: {length_m: 20.0}"),
                      ("third", "straight: {length_m: 15.0}")):
        paths[name] = d / f"{name}.yaml"
        paths[name].write_text(f"name: {name}\nwidth_m: 10.0\nclosed: false\nsegments:\n  - {seg}\n")
    cache = tmp_path_factory.mktemp("sweep_fault_esm")
    load_or_build(vehicle, gravel, cache_dir=cache)
    import dask

    # No retries: the first death of a worker fails its task (KilledWorker).
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                      dashboard_address=":0") as cl, distributed.Client(cl) as client:
            yield paths, cache, cl, client


def die_once(marker, task):
    """The task, except that the first call for 'short' kills its own worker."""
    if task.track_name == "short" and not os.path.exists(marker):
        open(marker, "w").close()
        os.kill(os.getpid(), signal.SIGKILL)
    return run_task(task)


def test_killed_worker_gives_an_error_row_and_the_rerun_resumes(setup, tmp_path):
    paths, cache, _, client = setup
    cloudpickle.register_pickle_by_value(sys.modules[__name__])     # the workers cannot import this module
    tasks = build_tasks([paths["short"], paths["other"]], cache_dir=cache)
    fn = functools.partial(die_once, str(tmp_path / "died"))
    first = run_sweep(tasks, tmp_path / "out", client=client, task_fn=fn)
    rows = read_results(tmp_path / "out" / "results.csv")
    assert [r["track"] for r in rows] == ["short", "other"]
    assert rows[0]["status"] == "error" and rows[0]["error"].startswith("worker: KilledWorker")
    # The one worker may have held the other task too when it died.
    lost = [r["track"] for r in rows if r["status"] == "error"]
    assert first.errors == len(lost) and all(r["status"] == "finished" for r in rows if r["track"] not in lost)
    again = run_sweep(tasks, tmp_path / "out", client=client, task_fn=fn)     # no --retry-errors needed
    rows2 = read_results(tmp_path / "out" / "results.csv")
    assert (again.ran, again.skipped, again.errors) == (len(lost), 2 - len(lost), 0)
    assert [r["track"] for r in rows2] == ["short", "other"] and len({row_key(r) for r in rows2}) == 2
    assert all(r["status"] == "finished" for r in rows2)


def test_interrupt_leaves_a_valid_results_file_and_the_rerun_resumes(setup, tmp_path):
    paths, cache, _, client = setup
    tasks = build_tasks([paths["short"], paths["other"]], cache_dir=cache)

    def interrupt(progress):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(tasks, tmp_path, client=client, on_progress=interrupt)
    (row,) = read_results(tmp_path / "results.csv")                 # the row done before Ctrl-C
    assert row["status"] == "finished"
    assert not list(tmp_path.glob("*.tmp"))
    again = run_sweep(tasks, tmp_path, client=client)
    rows = read_results(tmp_path / "results.csv")
    assert (again.ran, again.skipped) == (1, 1) and len({row_key(r) for r in rows}) == 2
    assert row in rows


def test_cli_interrupted_says_how_to_resume(setup, tmp_path, monkeypatch, capsys):
    paths, cache, cl, _ = setup
    import ocp.sweep.runner

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(ocp.sweep.runner, "run_sweep", interrupted)
    code = main(["--tracks", str(paths["short"]), "--scheduler", cl.scheduler_address, "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 130 and "interrupted" in err and "again to resume" in err and "Traceback" not in err


def test_read_only_results_folder_is_an_error_and_keeps_the_old_rows(setup, tmp_path, monkeypatch, capsys):
    paths, cache, cl, client = setup
    out = tmp_path / "out"
    run_sweep(build_tasks([paths["third"]], cache_dir=cache), out, client=client)
    before = (out / "results.csv").read_bytes()
    with read_only(out, monkeypatch):
        code = main(["--tracks", f"{paths['third']},{paths['other']}", "--scheduler", cl.scheduler_address,
                     "--esm-cache", str(cache), "--out", str(out)])
    err = [ln for ln in capsys.readouterr().err.splitlines() if "error" in ln]
    assert code == 2 and len(err) == 1 and err[0].startswith("ocp.sweep: error: ")
    assert str(out) in err[0] and "cannot write" in err[0]
    assert (out / "results.csv").read_bytes() == before
