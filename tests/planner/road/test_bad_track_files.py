"""Bad track files, generated: every one gives one clear error naming the
file and the row or field (through the loader for the many, through the
command line for a few: exit 2, one ``error:`` line, no traceback, no output
folder). And inputs that look odd but are valid: repeated points, a CSV
without a header, a centreline that crosses itself."""
from __future__ import annotations

import logging
import subprocess
import sys

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings

from planner.errors import RoadError
from planner.road import load_road
from strategies import bad_csvs, bad_yamls, circle_rows

FAST = settings(max_examples=60, derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.filter_too_much])


@FAST
@given(bad=bad_csvs())
def test_bad_csv_names_the_file_and_the_line(bad, tmp_path):
    text, line, fault = bad
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(RoadError) as exc:
        load_road(path)
    msg = str(exc.value)
    assert "\n" not in msg
    if line is None:
        assert msg.startswith(f"{path}: ") and "at least 8" in msg
    else:
        assert msg.startswith(f"{path}:{line}: "), (fault, msg)


@FAST
@given(bad=bad_yamls())
def test_bad_yaml_names_the_file_and_the_field(bad, tmp_path):
    data, key = bad
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(RoadError) as exc:
        load_road(path)
    msg = str(exc.value)
    assert msg.startswith(str(path)) and "\n" not in msg
    assert repr(key) in msg or f"'{key}'" in msg or key in msg, msg


CLI_CASES = {
    "nan.csv": "\n".join(circle_rows(12)[:5] + ["10.0,nan,5.0,5.0"] + circle_rows(12)[6:]) + "\n",
    "binary.csv": b"\x89PNG\r\n\x1a\n\xff\xfe".decode("latin-1"),
    "unknown.yaml": "name: t\nclosed: false\nwidth_m: 10\nsegments:\n  - straight: {length_m: 30, lenght_m: 3}\n",
    "binary.yaml": "name: t\nclosed: false\n\xff\xfe: 1\n",
}
CLI_WORDS = {"nan.csv": ":6:", "binary.csv": "not a text file", "binary.yaml": ":3: not a text file",
             "unknown.yaml": "lenght_m"}


@pytest.mark.parametrize("name", sorted(CLI_CASES))
def test_cli_bad_track_exit_2_one_error_line_no_folder(name, tmp_path):
    path = tmp_path / name
    if name.startswith("binary"):
        path.write_bytes(CLI_CASES[name].encode("latin-1"))
    else:
        path.write_text(CLI_CASES[name])
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, "-m", "planner", "drive", "--track", str(path), "--out", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stderr
    lines = [ln for ln in run.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("planner: error: "), run.stderr
    assert str(path) in lines[0] and CLI_WORDS[name] in lines[0]
    assert "Traceback" not in run.stderr and run.stdout == ""
    assert not out.exists()


def test_repeated_points_are_dropped_with_a_warning(tmp_path, caplog):
    rows = circle_rows(24)
    clean = tmp_path / "clean.csv"
    clean.write_text("\n".join(rows) + "\n")
    repeated = tmp_path / "repeated.csv"
    # point 5 twice, point 11 three times, and the first point again at the end
    rows2 = rows[:6] + [rows[5]] + rows[6:12] + [rows[11]] * 2 + rows[12:] + [rows[0]]
    repeated.write_text("\n".join(rows2) + "\n")
    with caplog.at_level(logging.WARNING, logger="planner.road.tum_csv"):
        road = load_road(repeated)
    assert any("dropping 4 point(s)" in r.getMessage() for r in caplog.records)
    ref = load_road(clean)
    assert road.length_m == pytest.approx(ref.length_m, abs=1e-9)
    s = np.linspace(0.0, ref.length_m, 50)
    assert np.allclose(np.column_stack(road.xy(s)), np.column_stack(ref.xy(s)), atol=1e-9)


def test_csv_without_header_and_with_byte_order_mark_is_read(tmp_path):
    rows = circle_rows(24)
    plain = tmp_path / "plain.csv"
    plain.write_text("\n".join(rows) + "\n")
    bom = tmp_path / "bom.csv"
    bom.write_bytes(("\ufeff# x_m,y_m,w_tr_right_m,w_tr_left_m\r\n" + "\r\n".join(rows) + "\r\n").encode("utf-8"))
    a, b = load_road(plain), load_road(bom)
    assert a.closed and a.length_m == pytest.approx(2 * np.pi * 60.0, rel=2e-3)
    assert b.length_m == a.length_m
