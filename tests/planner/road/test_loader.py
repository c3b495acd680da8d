"""Tests of planner.road.loader and the ``track`` command: shipped names,
unknown names and missing files, the picture, bad tracks on the command line."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from planner.errors import RoadError
from planner.road import load_road, shipped_tracks

ROOT = Path(__file__).resolve().parents[3]
GOOD_HEAD = "name: t\nwidth_m: 10\nclosed: false\n"


def test_shipped_tracks_listed():
    assert {"uturn", "wide_turn", "mixed_circuit"} <= set(shipped_tracks())


def test_unknown_name_and_missing_file(tmp_path, write):
    with pytest.raises(RoadError, match="unknown track 'nope'.*uturn"):
        load_road("nope")
    with pytest.raises(RoadError, match="not found"):
        load_road(tmp_path / "missing.csv")
    with pytest.raises(RoadError, match="not found"):
        load_road(tmp_path / "missing.yaml")
    with pytest.raises(RoadError, match=r"\.yaml, \.yml or \.csv"):
        load_road(write("track.txt", "x"))


def _cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "planner", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def test_cli_track_writes_picture(tmp_path):
    out = tmp_path / "pics" / "u.png"
    res = _cli("track", "--track", "uturn", "--out", out)
    assert res.returncode == 0, res.stderr
    assert out.is_file() and out.stat().st_size > 10_000
    line = res.stdout.strip()
    assert "\n" not in line
    for w in ("uturn", "107.124 m", "open", "min radius 15.00 m", "width 10.00 m"):
        assert w in line


@pytest.mark.parametrize("content, suffix", [
    (GOOD_HEAD + "segments:\n  - arc: {radius_m: -15, angle_deg: 90, direction: left}\n", ".yaml"),
    ("name: t\nwidth_m: 10\nclosed: true\nsegments:\n  - straight: {length_m: 100}\n", ".yaml"),
    ("# x_m,y_m,w_tr_right_m,w_tr_left_m\n1,2,3\n", ".csv"),
    (None, ".yaml"),
])
def test_cli_bad_track(tmp_path, content, suffix):
    path = tmp_path / f"bad{suffix}"
    if content is not None:
        path.write_text(content)
    out = tmp_path / "never.png"
    res = _cli("track", "--track", path, "--out", out)
    assert res.returncode == 2
    err = res.stderr.strip()
    assert err.count("\n") == 0 and "Traceback" not in res.stderr
    assert str(path) in err
    assert not out.exists()
    assert res.stdout == ""


def test_cli_unknown_name(tmp_path):
    res = _cli("track", "--track", "no_such_track", "--out", tmp_path / "x.png")
    assert res.returncode == 2 and "unknown track" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "x.png").exists()


def test_cli_main_is_callable(tmp_path, capsys):
    from planner.__main__ import main
    assert main(["track", "--track", "wide_turn", "--out", str(tmp_path / "w.png")]) == 0
    assert "wide_turn" in capsys.readouterr().out
    assert main([]) == 2
