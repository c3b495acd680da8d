"""The comparison report, with a DriveResult-like stand-in for the planner
(so the test does not depend on the planner's speed), and the corner table."""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from ocp import plots
from ocp.compare import run_comparison, write_report
from ocp.corners import Corner, corner_table, find_corners, passage, time_lost_split, to_lap_window
from ocp.optimize import scenario, solve
from ocp.report.__main__ import main as report_main
from planner.road import load_road


@dataclasses.dataclass
class FakeDrive:
    status: str
    completed: bool
    on_road: bool
    finish_time_s: float | None
    trajectory: object
    plan_time_ms: np.ndarray
    replans: int
    max_abs_beta_rad: float
    drift_time_share: float
    failed_plans: int = 0
    unsafe_plans: int = 0
    family_share: dict = dataclasses.field(default_factory=dict)


ARC_START_M, ARC_END_M = 30.0, 30.0 + 15.0 * math.pi      # the uturn's R 15 m, 180 deg arc


def test_report_shows_the_refined_drive_beside_the_searched_one(tmp_path):
    """With a refine config the scenario is driven twice; the second drive
    (here the optimum at 95 % of its speed, the first at 90 %) gets its own
    lap, ratio, corner table and trajectory, and summary.json records both."""
    coarse = solve(scenario("uturn", n_intervals=40))
    traj = coarse.trajectory
    configs = []

    def drive_fn(track, v0_mps, laps=1, config_path=None, s0_m=0.0):
        configs.append(config_path)
        k = 0.95 if config_path == "refine.yaml" else 0.9
        t = dataclasses.replace(traj, t_s=traj.t_s / k, v_mps=traj.v_mps * k)
        d = FakeDrive("finished", True, True, float(t.t_s[-1]), t, np.array([10.0]), 14, t.max_abs_beta_rad(),
                      t.drift_time_share())
        if config_path == "refine.yaml":
            d.refined_plans, d.refine_fallbacks = 9, {"capped": 2, "no_recovery": 3}
        return d

    comp = run_comparison("uturn", n_intervals=40, drive_fn=drive_fn, refine_config="refine.yaml")
    assert configs == [None, "refine.yaml"]
    paths = write_report(comp, tmp_path / "r")
    summary = json.loads(paths["summary"].read_text())
    ref = summary["refined"]
    assert ref["ratio"] == pytest.approx(summary["ratio"] * 0.9 / 0.95, rel=1e-9)
    assert ref["refined_plans"] == 9 and ref["refine_fallbacks"] == {"capped": 2, "no_recovery": 3}
    (row,) = ref["corners"]
    assert row["planner_time_s"] == pytest.approx(row["ocp_time_s"] / 0.95, rel=1e-9)
    md = paths["report_md"].read_text()
    assert "## With refinement" in md and "9 of 14 cycles refined" in md and "capped 2, no_recovery 3" in md
    assert paths["refined_trajectory"].is_file()
    assert "<h2>With refinement</h2>" in paths["report_html"].read_text()
    # without a refine config: one drive, no refined section
    assert "refined" not in run_comparison("uturn", n_intervals=40, drive_fn=drive_fn).summary()


def test_report_from_a_drive_like_result(tmp_path):
    s0 = 10.0
    coarse = solve(scenario("uturn", n_intervals=40, s0_m=s0))
    traj = coarse.trajectory
    assert traj.s_m[0] == s0
    # a slower "planner": the same path at 90 % of the speed
    slow = dataclasses.replace(traj, t_s=traj.t_s / 0.9, v_mps=traj.v_mps * 0.9)
    share = {"esm": 0.25, "straight": 0.05, "transient": 0.7}

    def drive_fn(track, v0_mps, laps=1, config_path=None, s0_m=0.0):
        assert track == "uturn" and v0_mps == 12.0 and laps == 1 and s0_m == s0
        return FakeDrive("finished", True, True, float(slow.t_s[-1]), slow, np.array([10.0, 20.0, 30.0]), 3,
                         slow.max_abs_beta_rad(), slow.drift_time_share(), family_share=share)

    comp = run_comparison("uturn", n_intervals=40, drive_fn=drive_fn, s0_m=s0)
    assert comp.ocp.success and comp.s0_m == s0
    assert comp.ocp.min_time_s == pytest.approx(coarse.min_time_s, rel=1e-9)
    assert comp.study.n_intervals == [10, 20, 40]
    assert comp.ratio == np.float64(slow.t_s[-1]) / comp.ocp.min_time_s
    paths = write_report(comp, tmp_path / "r", plots.report_figures(comp))
    summary = json.loads(paths["summary"].read_text())
    assert summary["planner_time_s"] > summary["ocp_time_s"] > 0
    assert summary["ratio"] == comp.ratio
    assert summary["s0_m"] == s0
    assert summary["planner_plan_time_median_ms"] == 25.0            # the replanning cycles: 20 and 30 ms
    assert summary["planner_plan_time_max_ms"] == 30.0
    assert summary["planner_family_time_share"] == share
    # one corner, the arc; the planner is the OCP slowed to 90 %: it takes 1/0.9 of each time
    (row,) = summary["corners"]
    assert row["corner"] == 1 and row["direction"] == "left"
    assert row["s_start_m"] == pytest.approx(ARC_START_M, abs=1e-6)
    assert row["s_end_m"] == pytest.approx(ARC_END_M, abs=1e-6)
    assert row["min_radius_m"] == pytest.approx(15.0)
    assert row["planner_time_s"] == pytest.approx(row["ocp_time_s"] / 0.9, rel=1e-9)
    assert row["time_lost_s"] == pytest.approx(row["ocp_time_s"] * (1 / 0.9 - 1), rel=1e-9)
    assert row["planner_apex_v_mps"] == pytest.approx(0.9 * row["ocp_apex_v_mps"], rel=1e-9)
    assert row["planner_entry_v_mps"] == pytest.approx(0.9 * row["ocp_entry_v_mps"], rel=1e-9)
    assert ARC_START_M <= row["ocp_apex_s_m"] <= ARC_END_M
    lost = summary["planner_time_s"] - summary["ocp_time_s"]
    assert summary["time_lost_total_s"] == pytest.approx(lost)
    assert summary["time_lost_corners_s"] + summary["time_lost_elsewhere_s"] == pytest.approx(lost)
    html = paths["report_html"].read_text()
    assert html.count("data:image/png;base64,") == 3
    assert "<h2>Corners</h2>" in html
    md = paths["report_md"].read_text()
    assert "ratio planner / optimum" in md and "Mesh study" in md
    assert "transient 70 %, esm 25 %, straight 5 %" in md
    assert "Start: s = 10 m" in md
    assert "| 1 | left | 30.0–77.1 | 15.0 | 180 |" in md
    assert all((tmp_path / "r" / f"{k}.png").is_file() for k in ("track", "signals", "mesh_study"))
    assert paths["planner_trajectory"].is_file() and paths["ocp_trajectory"].is_file()


def test_report_cli_start_off_the_road_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "r"
    assert report_main(["--track", "uturn", "--s0", "500", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0] and "s0" in err[0]
    assert not out.exists()


def test_corners_of_segment_tracks():
    (c,) = find_corners(load_road("uturn"))
    assert (c.number, c.direction) == (1, "left")
    assert c.s_start_m == pytest.approx(ARC_START_M, abs=1e-6) and c.s_end_m == pytest.approx(ARC_END_M, abs=1e-6)
    assert c.min_radius_m == pytest.approx(15.0) and c.turning_rad == pytest.approx(math.pi, abs=1e-6)
    # mixed_circuit: 7 arcs; the S-bend (right R25 straight into left R25) is two corners
    mixed = load_road("mixed_circuit")
    got = find_corners(mixed)
    want = [("left", 40, 100.0), ("right", 25, 222.832), ("left", 25, 262.102), ("left", 15, 381.372),
            ("right", 20, 468.496), ("left", 50, 699.911), ("left", 30, 868.451)]
    assert [(k.direction, round(k.min_radius_m)) for k in got] == [(d, r) for d, r, _ in want]
    assert [k.s_start_m for k in got] == pytest.approx([s for _, _, s in want], abs=1e-3)
    assert got[1].s_end_m == pytest.approx(got[2].s_start_m, abs=1e-6)
    # a start inside the first corner (100 .. 162.83 m) splits it at the line
    L = mixed.length_m
    late = find_corners(mixed, 120.0)
    assert len(late) == 8
    assert late[0].s_start_m == pytest.approx(120.0) and late[0].s_end_m == pytest.approx(got[0].s_end_m, abs=1e-3)
    assert late[-1].s_start_m == pytest.approx(100.0 + L, abs=1e-3) and late[-1].s_end_m == pytest.approx(120.0 + L)
    assert [k.s_start_m for k in late[1:-1]] == pytest.approx([s for _, _, s in want[1:]], abs=1e-3)


class _RippleRoad:
    """An open road whose curvature is 0.05 1/m over s = 50 .. 80 m with a
    ripple of +-0.045 1/m on it (period 2 m, so it dips below the corner
    threshold of 1/60 1/m every 2 m), and a kink (0.5 m at 0.08 1/m) at s = 20 m."""

    closed = False
    length_m = finish_s_m = 120.0

    def kappa(self, s):
        s = np.asarray(s, dtype=float)
        arc = (s >= 50.0) & (s < 80.0)
        k = np.where(arc, 0.05 + 0.045 * np.sin(math.pi * s), 0.0)
        return k + np.where((s >= 20.0) & (s < 20.5), 0.08, 0.0)

    def theta(self, s):
        grid = np.linspace(-10.0, 130.0, 140001)
        k = self.kappa(grid)
        th = np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * np.diff(grid))])
        return np.interp(s, grid, th)


def test_corners_ignore_ripple_and_kinks():
    (c,) = find_corners(_RippleRoad())
    assert c.direction == "left"
    assert c.s_start_m == pytest.approx(50.0, abs=1e-3) and c.s_end_m == pytest.approx(80.0, abs=1e-3)
    assert c.turning_rad == pytest.approx(30 * 0.05, abs=0.01)
    assert c.min_radius_m == pytest.approx(1 / 0.095, rel=1e-3)
    # without the smoothing and the merging, the ripple cuts the arc into pieces too small to count
    assert find_corners(_RippleRoad(), smooth_m=0.0, merge_gap_m=0.0) == []


def test_passage_and_time_lost_arithmetic():
    corner = Corner(1, 10.0, 20.0, "left", 15.0, 1.0)
    t = np.linspace(0.0, 10.0, 101)
    # planner: 5 m/s, slowing to 3 m/s at t = 3 s, back to 5 m/s (s integrated exactly, piecewise linear v)
    v_p = np.interp(t, [0.0, 2.0, 3.0, 4.0, 10.0], [5.0, 5.0, 3.0, 5.0, 5.0])
    s_p = np.concatenate([[0.0], np.cumsum(0.5 * (v_p[1:] + v_p[:-1]) * np.diff(t))])
    p = passage(corner, t, s_p, v_p)
    assert p.t_entry_s == pytest.approx(2.0)                     # 5 m/s for 2 s
    assert p.apex_v_mps == pytest.approx(3.0) and p.apex_s_m == pytest.approx(14.0)   # 10 + 4 at t = 3 s
    assert p.t_exit_s == pytest.approx(4.4)      # 8 m from 2 s to 4 s (mean 4 m/s), the last 2 m at 5 m/s
    assert p.time_s == pytest.approx(2.4)
    ocp_t, ocp_s, ocp_v = t, 10.0 * t, np.full_like(t, 10.0)    # 10 m/s throughout: 1.0 s .. 2.0 s
    rows = corner_table([corner], (t, s_p, v_p), (ocp_t, ocp_s, ocp_v))
    (row,) = rows
    assert row["ocp_time_s"] == pytest.approx(1.0) and row["ocp_apex_v_mps"] == 10.0
    assert row["planner_time_s"] == pytest.approx(p.time_s)
    assert row["time_lost_s"] == pytest.approx(1.4)
    assert row["gap_at_exit_s"] == pytest.approx(4.4 - 2.0)
    assert row["planner_exit_v_mps"] == pytest.approx(5.0) and row["planner_entry_v_mps"] == pytest.approx(5.0)
    split = time_lost_split(rows, 30.0, 27.5)
    assert split["time_lost_total_s"] == 2.5
    assert split["time_lost_corners_s"] == pytest.approx(1.4)
    assert split["time_lost_elsewhere_s"] == pytest.approx(1.1)
    # a trajectory that stops before the exit has no figures
    short = corner_table([corner], (t[:30], s_p[:30], v_p[:30]), (ocp_t, ocp_s, ocp_v))[0]
    assert short["planner_time_s"] is None and short["time_lost_s"] is None and short["ocp_time_s"] == pytest.approx(1.0)
    assert time_lost_split([short], None, 27.5)["time_lost_corners_s"] is None


def test_progress_mapped_to_the_lap_window():
    road = load_road("mixed_circuit")
    L = road.length_m
    # the planner counts a start past half a lap from s0 - L, the OCP from s0
    assert to_lap_window(road, np.array([800.0 - L, 900.0 - L]), 800.0) == pytest.approx([800.0, 900.0])
    assert to_lap_window(road, np.array([800.0, 900.0]), 800.0) == pytest.approx([800.0, 900.0])
    assert to_lap_window(road, np.array([-0.01, 5.0]), 0.0) == pytest.approx([-0.01, 5.0])


def test_report_cli_bad_refine_config_exits_2_and_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "refine.yaml"
    bad.write_text("base: default\nrefine: {enabled: yes_please}\n")
    out = tmp_path / "r"
    assert report_main(["--track", "uturn", "--refine-config", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "refine" in err and "enabled" in err and "Traceback" not in err
    assert not out.exists()



def test_report_planner_guess_starts_the_ocp_from_the_drive(tmp_path):
    """guess='planner' warm-starts the OCP from the first drive's lap (here
    the optimum itself, slowed to 90 %), and reaches the same optimum; a
    drive that does not finish falls back to the settings' guess."""
    opt = solve(scenario("uturn", n_intervals=40))
    traj = dataclasses.replace(opt.trajectory, t_s=opt.trajectory.t_s / 0.9, v_mps=opt.trajectory.v_mps * 0.9)

    def drive_fn(track, v0_mps, laps=1, config_path=None, s0_m=0.0, status="finished"):
        return FakeDrive(status, status == "finished", True, float(traj.t_s[-1]), traj, np.array([10.0]), 14,
                         traj.max_abs_beta_rad(), traj.drift_time_share())

    comp = run_comparison("uturn", n_intervals=40, drive_fn=drive_fn, guess="planner", study_factors=(1,))
    assert comp.ocp.success and comp.ocp.guess == "trajectory"
    assert comp.ocp.min_time_s == pytest.approx(opt.min_time_s, rel=1e-6)
    failed = run_comparison("uturn", n_intervals=40, guess="planner", study_factors=(1,),
                            drive_fn=lambda *a, **k: drive_fn(*a, **k, status="no_plan"))
    assert failed.ocp.success and failed.ocp.guess == "profile"
