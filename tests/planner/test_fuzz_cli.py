"""python -m planner.fuzz: the record and the failing cases' files."""
from __future__ import annotations

import json

import planner.fuzz.__main__ as fuzz
from planner.fuzz.checks import DriveOutcome

KEYS = {"closed_tracks", "open_roads", "csv_tracks", "completed", "no_plan", "no_plan_without_reason",
        "exceptions", "unnoticed_off_road", "false_off_road"}


def test_one_small_track_gives_its_record(tmp_path, capsys, manifold):
    """Seed 3 of the small closed tracks: a 137 m lap with no plan from the start."""
    code = fuzz.main(["--closed", "1", "--open", "0", "--csv", "0", "--small", "--seed", "3", "--out", str(tmp_path)])
    rec = json.loads((tmp_path / "record.json").read_text())
    assert code == 0 and KEYS <= set(rec)
    assert {k: rec[k] for k in KEYS} == {"closed_tracks": 1, "open_roads": 0, "csv_tracks": 0, "completed": 0,
                                         "no_plan": 1, "no_plan_without_reason": 0, "exceptions": 0,
                                         "unnoticed_off_road": 0, "false_off_road": 0}
    assert rec["failures"] == [] and not (tmp_path / "failures").exists()
    err = capsys.readouterr().err
    assert "[1/1] closed seed 3" in err and "every property held" in err


def test_a_failing_case_is_recorded_with_its_file(tmp_path, monkeypatch, capsys):
    def broken(case, *args):
        return DriveOutcome(name=case.name, kind=case.kind, status="exception", exception="ValueError: injected")

    monkeypatch.setattr(fuzz, "run_one", broken)
    code = fuzz.main(["--closed", "0", "--open", "1", "--csv", "0", "--small", "--out", str(tmp_path)])
    rec = json.loads((tmp_path / "record.json").read_text())
    assert code == 1 and rec["exceptions"] == 1 and len(rec["failures"]) == 1
    (fail,) = rec["failures"]
    assert fail["broke"] == ["exception"] and fail["exception"] == "ValueError: injected"
    assert (tmp_path / "failures" / "fuzz_open_0.yaml").read_text().startswith("name: fuzz_open_0\nclosed: false")
    assert "1 cases broke a property" in capsys.readouterr().err
