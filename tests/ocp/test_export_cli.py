"""``--export`` of ``ocp.solve`` and ``ocp.report``: the optimal trajectory
as TUM's race trajectory and ForzaETH's waypoints."""
from __future__ import annotations

import dataclasses
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from ocp.cli import write_ocp_exports
from ocp.report.__main__ import main as report_main
from ocp.solve import __main__ as solve_cli
from planner.export import TUM_HEADER, WAYPOINT_KEYS, tum_raceline
from planner.trajectory import Trajectory


def _exit_code(main, argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:          # argparse rejects bad flags with exit 2
        return int(exc.code)


def test_solve_cli_exports_the_optimum(tmp_path, capsys):
    out = tmp_path / "o"
    rc = solve_cli.main(["--track", "uturn", "--N", "40", "--out", str(out), "--export", "tum",
                         "--export", "forzaeth", "--tum-heading", "east"])
    assert rc == 0
    traj = Trajectory.from_csv(out / "trajectory.csv")
    lines = (out / "raceline_tum.csv").read_text().splitlines()
    assert lines[0].startswith("# sbmp ocp.solve minimum-time optimum: uturn")
    assert "east" in lines[1] and lines[2] == "# " + TUM_HEADER
    data = np.loadtxt(out / "raceline_tum.csv", delimiter=";")
    assert data.shape == (len(traj), 7)
    assert data[:, [0, 1, 2, 3, 5]] == pytest.approx(tum_raceline(traj, "east").tum_array()[:, [0, 1, 2, 3, 5]],
                                                     abs=2e-7)
    assert data[0, 3] == pytest.approx(0.0, abs=1e-6)        # starts along +x: east is 0
    # the uturn's 180 deg left arc: the course turns by about pi (the car ends the lap not quite square)
    assert np.unwrap(data[:, 3])[-1] - data[0, 3] == pytest.approx(math.pi, abs=0.15)
    s = data[:, 0]
    assert np.all(np.diff(s) > 0) and s[-1] == pytest.approx(107.1, abs=8.0)
    assert (out / "raceline_states.csv").read_text().startswith("s_m,t_s,beta_rad,yaw_rate_radps,delta_rad,lambda\n")
    doc = json.loads((out / "raceline_forzaeth.json").read_text())
    wp = doc["global_traj_wpnts_iqp"]["wpnts"]
    assert len(wp) == len(traj) and tuple(wp[0]) == WAYPOINT_KEYS
    assert all(w["d_left"] + w["d_right"] == pytest.approx(10.0) for w in wp)     # the uturn is 10 m wide
    assert all(w["d_left"] >= 0 and w["d_right"] >= 0 for w in wp)


@pytest.mark.parametrize("bad", [["--export", "bogus"], ["--export", "tum,bogus"], ["--tum-heading", "up"]])
def test_solve_and_report_cli_reject_bad_export_values(tmp_path, capsys, bad):
    for main in (solve_cli.main, report_main):
        out = tmp_path / "o"
        assert _exit_code(main, ["--track", "uturn", "--out", str(out), *bad]) == 2
        err = capsys.readouterr().err
        assert "invalid choice" in err and "Traceback" not in err
        assert ("'tum', 'forzaeth'" in err) if bad[0] == "--export" else ("'north', 'east'" in err)
        assert not out.exists()


def test_report_help_says_the_optimum_is_exported(capsys):
    assert _exit_code(report_main, ["--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--export" in text and "the OCP's optimal trajectory" in text and "--tum-heading" in text


def test_failed_solve_exports_nothing_and_removes_stale_exports(tmp_path):
    stale = [tmp_path / n for n in ("raceline_tum.csv", "raceline_states.csv", "raceline_forzaeth.json")]
    for p in stale:
        p.write_text("old\n")
    args = SimpleNamespace(export=[("tum", "forzaeth")], tum_heading="north")
    assert write_ocp_exports(tmp_path, SimpleNamespace(success=False), None, args, "failed") == []
    assert not any(p.exists() for p in stale)
    assert write_ocp_exports(tmp_path, None, None, SimpleNamespace(export=[], tum_heading="north"), "x") == []


def test_report_cli_exports_the_ocp_optimum_not_the_planner_lap(tmp_path, monkeypatch):
    """``ocp.report --export tum``, with the planner replaced by a stand-in
    (the OCP slowed to 80 %) and without the pictures: the TUM file holds
    the OCP's optimum."""
    import ocp.compare
    from ocp import plots

    real = ocp.compare.run_comparison

    def drive_fn(track, v0_mps, laps=1, config_path=None, s0_m=0.0):
        traj = ocp.compare.solve(ocp.compare.scenario(track, n_intervals=16)).trajectory
        slow = dataclasses.replace(traj, t_s=traj.t_s / 0.8, v_mps=traj.v_mps * 0.8)
        return SimpleNamespace(status="finished", completed=True, on_road=True, finish_time_s=float(slow.t_s[-1]),
                               trajectory=slow, plan_time_ms=np.array([10.0]), replans=1,
                               max_abs_beta_rad=slow.max_abs_beta_rad(), drift_time_share=slow.drift_time_share(),
                               failed_plans=0, unsafe_plans=0, family_share={})

    monkeypatch.setattr(ocp.compare, "run_comparison", lambda *a, **k: real(*a, **(k | {"drive_fn": drive_fn})))
    monkeypatch.setattr(plots, "report_figures", lambda comp: {})
    out = tmp_path / "r"
    assert report_main(["--track", "uturn", "--N", "16", "--no-refine", "--out", str(out), "--export", "tum"]) == 0
    ocp_traj = Trajectory.from_csv(out / "ocp_trajectory.csv")
    data = np.loadtxt(out / "raceline_tum.csv", delimiter=";")
    assert (out / "raceline_tum.csv").read_text().startswith("# sbmp ocp.report minimum-time optimum: uturn")
    assert data[:, 5] == pytest.approx(ocp_traj.v_mps, abs=1e-6)         # the optimum's speeds, not 80 % of them
    assert not (out / "raceline_forzaeth.json").exists()
