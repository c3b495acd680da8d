"""Command lines of the OCP: exit codes and files."""
from __future__ import annotations

import json

from ocp.solve import __main__ as solve_cli


def test_solve_cli_writes_files(tmp_path, capsys):
    out = tmp_path / "o"
    rc = solve_cli.main(["--track", "uturn", "--N", "40", "--out", str(out)])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["solver_status"] == "Solve_Succeeded" and summary["N"] == 40
    assert (out / "trajectory.csv").is_file() and (out / "problem.json").is_file()


def test_solve_cli_off_road_start_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "o"
    rc = solve_cli.main(["--track", "uturn", "--d0", "4.5", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "off the road" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_solve_cli_unknown_track_exits_2(tmp_path, capsys):
    rc = solve_cli.main(["--track", "no_such_track", "--out", str(tmp_path / "o")])
    assert rc == 2 and "no_such_track" in capsys.readouterr().err


def test_solve_cli_ipopt_failure_exits_1(tmp_path, capsys):
    cfg = tmp_path / "s.yaml"
    cfg.write_text("ipopt: {max_iter: 2}\n")
    out = tmp_path / "o"
    rc = solve_cli.main(["--track", "uturn", "--N", "40", "--out", str(out), "--config", str(cfg)])
    err = capsys.readouterr().err
    assert rc == 1 and "Maximum_Iterations_Exceeded" in err
    assert json.loads((out / "summary.json").read_text())["min_time_s"] is None


def _main_exit_code(argv) -> int:
    try:
        return solve_cli.main(argv)
    except SystemExit as exc:          # argparse rejects bad flags with exit 2
        return int(exc.code)


def test_solve_cli_guess_takes_only_its_listed_values(tmp_path, capsys):
    out = tmp_path / "o"
    assert _main_exit_code(["--track", "uturn", "--guess", "racing", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--guess" in err and "centreline" in err and "profile" in err and "planner" in err
    assert "Traceback" not in err and not out.exists()


def test_solve_cli_bad_wall_time_exits_2(tmp_path, capsys):
    out = tmp_path / "o"
    for bad in ("-1", "0", "inf", "soon"):
        assert _main_exit_code(["--track", "uturn", "--max-wall-time", bad, "--out", str(out)]) == 2
        assert "--max-wall-time" in capsys.readouterr().err
    assert not out.exists()


def test_solve_cli_settings_guess_is_checked_by_the_strict_loader(tmp_path, capsys):
    cfg = tmp_path / "s.yaml"
    cfg.write_text("options: {guess: racing}\n")
    out = tmp_path / "o"
    assert solve_cli.main(["--track", "uturn", "--config", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(cfg) in err and "guess" in err and "centreline" in err and not out.exists()


def test_solve_cli_wall_time_limit_exits_1_with_advice(tmp_path, capsys):
    out = tmp_path / "o"
    rc = solve_cli.main(["--track", "uturn", "--max-wall-time", "0.001", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1 and "Maximum_WallTime_Exceeded" in err and "wall-clock" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["solver_status"] == "Maximum_WallTime_Exceeded" and summary["guess"] == "profile"


def test_solve_cli_centreline_guess(tmp_path, capsys):
    out = tmp_path / "o"
    assert solve_cli.main(["--track", "uturn", "--guess", "centreline", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["guess"] == "centreline" and summary["solver_status"] == "Solve_Succeeded"
    assert json.loads((out / "problem.json").read_text())["options"]["guess"] == "centreline"


def test_solve_cli_planner_guess_starts_from_the_planners_lap(tmp_path, capsys, manifold):
    out = tmp_path / "o"
    assert solve_cli.main(["--track", "uturn", "--guess", "planner", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["guess"] == "trajectory" and summary["solver_status"] == "Solve_Succeeded"
    assert abs(summary["min_time_s"] - 9.7529) < 0.01
    assert "driving the planner" in capsys.readouterr().err
