"""Progress of long work (issue 23): the drive's progress callback, the
command line's bar (planner.progress) and ``--quiet``."""
from __future__ import annotations

import io

import numpy as np
import pytest

from esm.params import load_surface, load_vehicle
from planner.__main__ import build_parser
from planner.drive import DriveProgress, drive, start_state
from planner.progress import TaskProgress, bar_enabled, drive_progress
from planner.road import load_road
from planner.search import Planner
from machine_free import machine_free


#: A short open road (66.18 m: 20 m, a 60 deg left arc of 25 m radius, 20 m):
#: seven cycles, a tenth of the uturn drive's time.
SHORT_BEND = """name: short_bend
width_m: 10.0
closed: false
segments:
  - straight: {length_m: 20.0}
  - arc: {radius_m: 25.0, angle_deg: 60.0, direction: left}
  - straight: {length_m: 20.0}
"""


def test_drive_calls_progress_once_per_cycle_up_to_the_lap_length(manifold, tmp_path):
    (tmp_path / "short_bend.yaml").write_text(SHORT_BEND)
    road = load_road(tmp_path / "short_bend.yaml")
    assert road.finish_s_m == pytest.approx(40.0 + 25.0 * np.pi / 3.0)
    planner = Planner(manifold, road, load_vehicle(), load_surface(), machine_free())
    seen: list[DriveProgress] = []
    res = drive(planner, start_state(road, 12.0), progress=seen.append)
    assert res.status == "finished" and res.replans >= 5
    assert len(seen) == res.replans                     # one per planning cycle (the last with the status)
    assert [p.cycle for p in seen] == list(range(len(seen)))
    s = [p.s_driven_m for p in seen]
    assert all(b > a for a, b in zip(s, s[1:]))
    replan_s = planner.config.timing.replan_period_s
    assert [p.t_drive_s for p in seen[:-1]] == pytest.approx([replan_s * (k + 1) for k in range(len(seen) - 1)])
    assert [p.s_total_m for p in seen] == pytest.approx([road.finish_s_m] * len(seen))
    assert [p.status for p in seen[:-1]] == [None] * (len(seen) - 1)
    last = seen[-1]
    assert last.status == "finished"
    assert last.s_driven_m == pytest.approx(road.finish_s_m, abs=1.0)       # to a step past the line
    assert last.t_drive_s == pytest.approx(res.finish_time_s, abs=0.05)
    assert seen[0].s_driven_m == pytest.approx(replan_s * 12.0, rel=0.2)    # the first T_rep at about v0
    again = drive(planner, start_state(road, 12.0))                          # the callback changes nothing
    assert again.finish_time_s == res.finish_time_s
    assert np.array_equal(again.trajectory.x_m, res.trajectory.x_m)


def _feed(progress) -> None:
    for k, s in enumerate((0.0, 40.0, 120.0, 250.0)):
        progress(DriveProgress(cycle=k, s_driven_m=s, s_total_m=250.0, t_drive_s=0.8 * k,
                               status="finished" if s == 250.0 else None))


def test_drive_bar_writes_the_distance_and_cycles_and_quiet_writes_nothing():
    out = io.StringIO()
    with drive_progress(quiet=True, file=out, enabled=True) as progress:
        _feed(progress)
    assert out.getvalue() == ""
    with drive_progress(file=out) as progress:          # not a terminal: no bar
        _feed(progress)
    assert out.getvalue() == ""
    with drive_progress(file=out, enabled=True, desc="uturn") as progress:
        _feed(progress)
    text = out.getvalue()
    assert "uturn: 100%" in text
    assert "250/250 m" in text and "0/250 m" in text
    assert "cycle 3, t 2.4 s, finished" in text
    assert not bar_enabled(file=io.StringIO()) and bar_enabled(file=io.StringIO(), enabled=True)


def test_drive_bar_is_closed_on_an_error():
    out = io.StringIO()
    with pytest.raises(RuntimeError, match="boom"):
        with drive_progress(file=out, enabled=True) as progress:
            progress(DriveProgress(cycle=0, s_driven_m=10.0, s_total_m=100.0, t_drive_s=0.8))
            raise RuntimeError("boom")
    assert "10/100 m" in out.getvalue() and out.getvalue().endswith("\n")     # closed: the line ended


def test_task_bar_counts_tasks_and_quiet_writes_nothing():
    out = io.StringIO()
    with TaskProgress(quiet=True, file=out, enabled=True) as bar:
        bar.start(2)
        bar.done("task 1 done")
    assert out.getvalue() == ""
    with TaskProgress(file=out) as bar:                  # no terminal: the lines alone
        bar.start(2)
        bar.done("task 1 done")
    assert out.getvalue() == "task 1 done\n"
    out = io.StringIO()
    with TaskProgress(file=out, enabled=True, desc="sweep") as bar:
        bar.start(3)
        bar.done("task 1 done")
        bar.done("task 2 done", errors=1)
    text = out.getvalue()
    assert "task 1 done\n" in text and "task 2 done\n" in text
    assert "sweep:  67%" in text and "2/3" in text and "1 error" in text


def test_planner_drive_accepts_quiet():
    parser = build_parser()
    assert parser.parse_args(["drive", "--track", "uturn", "--quiet"]).quiet is True
    assert parser.parse_args(["drive", "--track", "uturn", "-q"]).quiet is True
    assert parser.parse_args(["drive", "--track", "uturn"]).quiet is False


def test_report_and_sweep_accept_quiet():
    from ocp.report.__main__ import parser as report_parser
    from ocp.sweep.__main__ import parser as sweep_parser

    assert report_parser().parse_args(["--track", "uturn", "-q"]).quiet is True
    assert report_parser().parse_args(["--track", "uturn"]).quiet is False
    assert sweep_parser().parse_args(["--tracks", "uturn", "--out", "x", "--quiet"]).quiet is True
    assert sweep_parser().parse_args(["--tracks", "uturn", "--out", "x"]).quiet is False
