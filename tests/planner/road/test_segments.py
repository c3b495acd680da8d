"""Tests of planner.road.segments: segment geometry, the shipped circuit's
closure, and bad segment files (each message names the file and segment)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from esm.common.errors import ConfigError, EsmError
from planner.errors import RoadError
from planner.road import load_road, road_from_segments, straight_road

ROOT = Path(__file__).resolve().parents[3]


def test_right_arc_has_negative_curvature():
    road = road_from_segments("r", [{"straight": {"length_m": 10}},
                                    {"arc": {"radius_m": 20, "angle_deg": 90, "direction": "right"}}],
                              closed=False, width_left_m=3, width_right_m=3)
    assert np.allclose(road.kappa(10.0 + np.linspace(0.5, 31.0, 20)), -1.0 / 20.0, atol=1e-12)
    x, y = road.xy(10.0 + 10.0 * math.pi)
    assert (float(x), float(y)) == pytest.approx((30.0, -20.0), abs=1e-6)


def test_straight_road_helper():
    road = straight_road(50.0, 6.0)
    assert road.length_m == 50.0 and not road.closed
    assert float(road.w_left(10.0)) == 3.0 and float(road.w_right(10.0)) == 3.0
    s, d = road.to_frenet(np.array([12.0]), np.array([-1.5]))
    assert s[0] == pytest.approx(12.0) and d[0] == pytest.approx(-1.5)
    with pytest.raises(RoadError):
        straight_road(-1.0, 6.0)


def test_mixed_circuit_yaml_closes_numerically():
    """Re-integrate the file's segments by hand (independent of the road
    module) and check the end pose."""
    import yaml
    data = yaml.safe_load((ROOT / "tracks" / "mixed_circuit.yaml").read_text())
    x = y = th = 0.0
    for seg in data["segments"]:
        (kind, p), = seg.items()
        if kind == "straight":
            x, y = x + p["length_m"] * math.cos(th), y + p["length_m"] * math.sin(th)
        else:
            sg = 1.0 if p["direction"] == "left" else -1.0
            cx, cy = x - sg * p["radius_m"] * math.sin(th), y + sg * p["radius_m"] * math.cos(th)
            th += sg * math.radians(p["angle_deg"])
            x, y = cx + sg * p["radius_m"] * math.sin(th), cy - sg * p["radius_m"] * math.cos(th)
    assert math.hypot(x, y) < 1e-9
    assert th == pytest.approx(2 * math.pi, abs=1e-12)


GOOD_HEAD = "name: t\nwidth_m: 10\nclosed: false\n"


@pytest.mark.parametrize("text, words", [
    ("width_m: 10\nclosed: false\nsegments:\n  - straight: {length_m: 30}\n", ["missing field 'name'"]),
    ("name: t\nclosed: false\nsegments:\n  - straight: {length_m: 30}\n", ["missing field 'width_m'"]),
    (GOOD_HEAD + "segments:\n  - straight: {length_m: 30}\n  - arc: {radius_m: -15, angle_deg: 90, direction: left}\n",
     ["segment 2 of 2", "line 6", "radius_m", "> 0"]),
    (GOOD_HEAD + "segments:\n  - arc: {radius_m: 15, angle_deg: 90, direction: up}\n",
     ["segment 1 of 1", "direction", "'up'", "left, right"]),
    (GOOD_HEAD + "segments:\n  - arc: {radius_m: 15, angle_deg: 90}\n", ["segment 1", "missing field 'direction'"]),
    (GOOD_HEAD + "segments:\n  - bend: {radius_m: 15}\n", ["segment 1", "unknown segment kind 'bend'"]),
    (GOOD_HEAD + "segments:\n  - straight: {length_m: 30, width_m: 3}\n", ["segment 1", "unknown field"]),
    (GOOD_HEAD + "segments: []\n", ["empty"]),
    (GOOD_HEAD + "segments:\n  - arc: {radius_m: 4, angle_deg: 90, direction: left}\n", ["segment 1", "half-width"]),
    ("name: t\nwidth_m: 10\nclosed: true\nsegments:\n  - straight: {length_m: 100}\n"
     "  - arc: {radius_m: 20, angle_deg: 180, direction: left}\n  - straight: {length_m: 90}\n"
     "  - arc: {radius_m: 20, angle_deg: 180, direction: left}\n",
     ["does not close", "10.000 m from its start", "dx=+10.000"]),
    ("name: t\nwidth_m: 10\nclosed: true\nsegments:\n  - straight: {length_m: 100}\n"
     "  - arc: {radius_m: 20, angle_deg: 170, direction: left}\n  - straight: {length_m: 100}\n",
     ["does not close", "deg"]),
    ("name: t\nwidth_m: 10\nwidth_left_m: 5\nclosed: false\nsegments:\n  - straight: {length_m: 1}\n",
     ["either 'width_m'"]),
    ("name: t\nwidth_m: [10\n", ["not valid YAML"]),
])
def test_bad_yaml(write, text, words):
    path = write("bad.yaml", text)
    with pytest.raises(RoadError) as info:
        load_road(path)
    msg = str(info.value)
    assert str(path) in msg
    for w in words:
        assert w in msg, (w, msg)
    assert isinstance(info.value, ConfigError) and isinstance(info.value, EsmError)


def test_unclosed_closed_track_says_by_how_much(write):
    text = ("name: t\nwidth_m: 10\nclosed: true\nsegments:\n  - straight: {length_m: 100}\n"
            "  - arc: {radius_m: 20, angle_deg: 180, direction: left}\n  - straight: {length_m: 100}\n"
            "  - arc: {radius_m: 20, angle_deg: 180, direction: left}\n  - straight: {length_m: 0.5}\n")
    with pytest.raises(RoadError, match=r"0\.500 m from its start"):
        load_road(write("nearly.yaml", text))
    ok = text.replace("  - straight: {length_m: 0.5}\n", "  - straight: {length_m: 0.001}\n")
    assert load_road(write("ok.yaml", ok)).closed   # within tolerance
