"""Drives on random tracks: a drive ends ``finished`` or ``no_plan`` (with a
reason), never with an exception; no sample leaves the road without the
drive saying ``off_road``, and none is called off the road while every
footprint corner is inside; a closed lap from any s0 ends back at s0.

Drives take seconds each, so the examples are few and deterministic here;
``make fuzz`` runs many more (python -m planner.fuzz)."""
from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings

from planner.fuzz.checks import drive_case
from planner.road import random_tracks as rt
from strategies import tracks
from machine_free import machine_free

DRIVES = settings(max_examples=2, derandomize=True, deadline=None, database=None,
                  suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow,
                                         HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def config():
    return machine_free()


def _check(outcome):
    assert outcome.exception is None, outcome.exception
    assert outcome.status in ("finished", "no_plan"), outcome
    if outcome.status == "no_plan":
        assert outcome.reason, outcome
    assert not outcome.unnoticed_off_road and not outcome.false_off_road
    if outcome.status == "finished" and outcome.closed:
        assert outcome.lap_end_error_m < 1.0 and abs(outcome.lap_progress_m - outcome.length_m) < 1.0


@DRIVES
@given(case=tracks("closed", small=True))
def test_drive_on_a_random_closed_track(case, manifold, vehicle, gravel, config):
    _check(drive_case(case, manifold, vehicle, gravel, config))


@settings(DRIVES, max_examples=1)
@given(case=tracks("open", small=True) | tracks("csv", small=True))
def test_drive_on_a_random_open_road_or_csv_lap(case, manifold, vehicle, gravel, config):
    _check(drive_case(case, manifold, vehicle, gravel, config))


def test_a_start_into_a_tight_corner_gives_no_plan_with_a_reason(manifold, vehicle, gravel, config):
    """Found by the generator (seed 3 of sample_closed(small=True), kept in
    tests/planner/fixtures/random/): a 137 m lap whose start at 13 m/s, 0.7 m
    into a 202 deg corner of 18 m radius, leaves no plan from the start."""
    text = (Path(__file__).parent / "fixtures" / "random" / "start_into_corner.yaml").read_text()
    case = rt.TrackCase("closed", "start_into_corner", ".yaml", text, s0_share=0.113558347901482)
    out = drive_case(case, manifold, vehicle, gravel, config)
    _check(out)
    assert out.status == "no_plan" and out.reason.startswith("no feasible plan from the start")
