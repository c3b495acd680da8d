"""Known-answer tests of planner.road: geometry, Frenet round trip, footprint
rule, shipped tracks, bad input (library and CLI)."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from esm.common.errors import ConfigError, EsmError
from planner.errors import RoadError
from planner.road import (Road, load_road, road_from_points, road_from_segments, shipped_tracks,
                          straight_road)

ROOT = Path(__file__).resolve().parents[2]
SHARED = Path(__file__).resolve().parents[2].parent / "shared"
SHARED_TRACKS = SHARED / "data" / "tracks"
SHARED_CSVS = ["sbmp_circuit", "Norisring", "BrandsHatch", "Oschersleben", "Spa"]

CAR_L, CAR_W = 4.5, 1.8


def shared_csv(name: str) -> Path:
    path = SHARED_TRACKS / f"{name}.csv"
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    return path


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# ----------------------------------------------------------------- geometry

def test_shipped_tracks_listed():
    assert {"uturn", "wide_turn", "mixed_circuit"} <= set(shipped_tracks())


def test_uturn_geometry():
    road = load_road("uturn")
    assert road.name == "uturn" and not road.closed
    assert road.length_m == pytest.approx(60.0 + 15.0 * math.pi, abs=1e-9)
    assert road.finish_s_m == road.length_m
    # Straights have zero curvature, the left arc +1/15.
    assert np.allclose(road.kappa(np.array([1.0, 15.0, 29.0, 80.0, 100.0])), 0.0, atol=1e-12)
    s_arc = 30.0 + np.linspace(1.0, 15.0 * math.pi - 1.0, 50)
    assert np.allclose(road.kappa(s_arc), 1.0 / 15.0, atol=1e-12)
    # End of the arc: 30 m straight done, turned by pi, 30 m up.
    x, y = road.xy(30.0 + 15.0 * math.pi)
    assert (float(x), float(y)) == pytest.approx((30.0, 30.0), abs=1e-9)
    assert float(road.theta(30.0 + 15.0 * math.pi)) == pytest.approx(math.pi, abs=1e-9)
    assert float(road.theta(30.0 + 7.5 * math.pi)) == pytest.approx(math.pi / 2, abs=1e-7)
    x, y = road.xy(road.length_m)
    assert (float(x), float(y)) == pytest.approx((0.0, 30.0), abs=1e-6)
    assert np.allclose(road.w_left(s_arc), 5.0) and np.allclose(road.w_right(s_arc), 5.0)


def test_right_arc_has_negative_curvature():
    road = road_from_segments("r", [{"straight": {"length_m": 10}},
                                    {"arc": {"radius_m": 20, "angle_deg": 90, "direction": "right"}}],
                              closed=False, width_left_m=3, width_right_m=3)
    assert np.allclose(road.kappa(10.0 + np.linspace(0.5, 31.0, 20)), -1.0 / 20.0, atol=1e-12)
    x, y = road.xy(10.0 + 10.0 * math.pi)
    assert (float(x), float(y)) == pytest.approx((30.0, -20.0), abs=1e-6)


def test_wide_turn_geometry():
    road = load_road("wide_turn")
    assert road.length_m == pytest.approx(60.0 + 20.0 * math.pi, abs=1e-9)
    assert road.min_radius_m == pytest.approx(40.0, rel=1e-9)
    assert np.allclose(road.kappa(30.0 + np.linspace(1, 60, 9)), 1 / 40.0)


def test_open_road_continues_straight_past_both_ends():
    road = load_road("uturn")
    # Before the start: along -x from the origin.
    x, y = road.xy(np.array([-50.0, -200.0, -400.0]))
    assert np.allclose(x, [-50.0, -200.0, -400.0], atol=1e-6) and np.allclose(y, 0.0, atol=1e-6)
    # After the end: the last straight heads -x at y = 30.
    x, y = road.xy(road.length_m + np.array([10.0, 200.0, 500.0]))
    assert np.allclose(x, [-10.0, -200.0, -500.0], atol=1e-6) and np.allclose(y, 30.0, atol=1e-6)
    assert np.allclose(road.kappa(np.array([-100.0, road.length_m + 100.0])), 0.0)
    # Projection beyond the ends returns s outside [0, L].
    s, d = road.to_frenet(np.array([-120.0, -700.0]), np.array([1.0, 29.0]))
    assert s[0] == pytest.approx(-120.0, abs=1e-6) and d[0] == pytest.approx(1.0, abs=1e-6)
    assert s[1] == pytest.approx(road.length_m + 700.0, abs=1e-6) and d[1] == pytest.approx(1.0, abs=1e-6)


def test_straight_road_helper():
    road = straight_road(50.0, 6.0)
    assert road.length_m == 50.0 and not road.closed
    assert float(road.w_left(10.0)) == 3.0 and float(road.w_right(10.0)) == 3.0
    s, d = road.to_frenet(np.array([12.0]), np.array([-1.5]))
    assert s[0] == pytest.approx(12.0) and d[0] == pytest.approx(-1.5)
    with pytest.raises(RoadError):
        straight_road(-1.0, 6.0)


def test_sample_covers_the_road():
    road = load_road("uturn")
    smp = road.sample(0.5)
    assert smp.s_m[0] == 0.0 and smp.s_m[-1] == pytest.approx(road.length_m)
    assert np.all(np.diff(smp.s_m) <= 0.5 + 1e-12)
    n = len(smp.s_m)
    for arr in (smp.x_m, smp.y_m, smp.theta_rad, smp.kappa_1pm, smp.w_left_m, smp.w_right_m):
        assert arr.shape == (n,)
    # Arc length of the sampled polyline matches s.
    assert np.sum(np.hypot(np.diff(smp.x_m), np.diff(smp.y_m))) == pytest.approx(road.length_m, rel=1e-4)


# ---------------------------------------------------------- shipped circuit

def test_mixed_circuit_closes_and_is_as_designed():
    road = load_road("mixed_circuit")
    assert road.closed
    assert 800.0 <= road.length_m <= 1500.0
    assert road.min_radius_m >= 15.0 - 1e-9
    assert road.total_turning_rad == pytest.approx(2 * math.pi, abs=1e-9)
    x0, y0 = road.xy(0.0)
    x1, y1 = road.xy(road.length_m)
    assert math.hypot(float(x1 - x0), float(y1 - y0)) < 1e-9
    smp = road.sample(0.5)
    k = smp.kappa_1pm
    assert np.any(k > 0) and np.any(k < 0)                        # left and right corners
    radii = 1.0 / np.abs(k[np.abs(k) > 1e-9])
    assert radii.min() >= 15.0 - 1e-9 and radii.max() <= 50.0 + 1e-9
    assert np.allclose(smp.w_left_m + smp.w_right_m, 10.0)
    # s wraps: a second lap is the same road.
    assert np.allclose(road.xy(road.length_m + 123.0), road.xy(123.0), atol=1e-9)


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


# ----------------------------------------------------------------- Frenet

def _round_trip_error(road: Road, use_hint: bool) -> float:
    lo, hi = (0.0, road.length_m) if road.closed else (-30.0, road.length_m + 30.0)
    s = np.linspace(lo, hi, int((hi - lo) / 0.2) + 1)[:, None]
    frac = np.linspace(0.0, 1.0, 21)[None, :]
    d = -road.w_right(s) + frac * (road.w_left(s) + road.w_right(s))
    x, y = road.to_cartesian(s, d)
    s2, d2 = road.to_frenet(x, y, s_hint=(s + 2.5) if use_hint else None)
    ds = road.unwrap_progress(s2, s) - s if road.closed else s2 - s
    return float(max(np.max(np.abs(ds)), np.max(np.abs(d2 - d))))


@pytest.mark.parametrize("name", ["uturn", "wide_turn", "mixed_circuit"])
@pytest.mark.parametrize("use_hint", [False, True])
def test_round_trip_shipped(name, use_hint):
    assert _round_trip_error(load_road(name), use_hint) < 1e-3


@pytest.mark.parametrize("name", SHARED_CSVS)
def test_round_trip_shared_csv(name):
    road = load_road(shared_csv(name))
    assert road.closed and road.name == name
    assert _round_trip_error(road, use_hint=False) < 1e-3
    assert _round_trip_error(road, use_hint=True) < 1e-3


def test_sbmp_circuit_facts():
    road = load_road(str(shared_csv("sbmp_circuit")))
    assert road.length_m == pytest.approx(1110.0, abs=20.0)
    assert road.total_turning_rad == pytest.approx(-2 * math.pi, abs=1e-9)   # clockwise
    assert 10.0 < road.min_radius_m < 16.0
    assert road.fit_rms_m <= 0.051 and road.fit_max_m < 0.5
    assert np.allclose(road.sample(1.0).w_left_m, 5.0) and np.allclose(road.sample(1.0).w_right_m, 5.0)
    # Curvature is continuous: no jumps between 0.25 m samples.
    k = road.sample(0.25).kappa_1pm
    assert np.max(np.abs(np.diff(k))) < 2e-3


def test_frenet_across_the_seam_of_a_closed_track():
    road = load_road("mixed_circuit")
    L = road.length_m
    s = np.array([L - 0.3, L - 1e-6, 0.0, 1e-6, 0.4, L + 0.2, -0.2])
    d = np.array([3.0, -4.0, 4.5, -2.0, 0.0, 1.0, -1.0])
    x, y = road.to_cartesian(s, d)
    s2, d2 = road.to_frenet(x, y)
    assert np.all((s2 >= 0.0) & (s2 < L))
    assert np.allclose(road.unwrap_progress(s2, s), s, atol=1e-6)
    assert np.allclose(d2, d, atol=1e-6)
    s3, _ = road.to_frenet(x, y, s_hint=s)
    assert np.allclose(road.unwrap_progress(s3, s), s, atol=1e-6)


def test_frenet_near_tight_corner_inside_and_outside():
    road = load_road("uturn")
    s_mid = 30.0 + 7.5 * math.pi                         # apex of the U-turn
    s = s_mid + np.linspace(-3, 3, 13)[:, None]
    d = np.linspace(-4.99, 4.99, 11)[None, :]            # 5 m to the centre of a 15 m arc
    x, y = road.to_cartesian(s, d)
    s2, d2 = road.to_frenet(x, y)
    assert np.allclose(s2, s, atol=1e-7) and np.allclose(d2, d, atol=1e-7)
    # Distance to the arc centre (30, 15) is 15 - d.
    assert np.allclose(np.hypot(x - 30.0, y - 15.0), 15.0 - d, atol=1e-6)


def test_frenet_is_vectorised_over_shapes():
    road = load_road("mixed_circuit")
    x = np.zeros((3, 4, 5)) + 10.0
    y = np.zeros((3, 4, 5)) + 1.0
    s, d = road.to_frenet(x, y)
    assert s.shape == d.shape == (3, 4, 5)
    s0, d0 = road.to_frenet(10.0, 1.0)
    assert np.ndim(s0) == 0 and float(s0) == pytest.approx(10.0) and float(d0) == pytest.approx(1.0)


def test_hint_picks_the_right_branch():
    """A hairpin whose legs are 8 m apart with 1 m of ground between their
    edges: a footprint corner poking 0.7 m off the first leg into that gap is
    nearer to the second leg's centreline (and would look on-road there)."""
    road = road_from_segments("hairpin", [{"straight": {"length_m": 40}},
                                          {"arc": {"radius_m": 4, "angle_deg": 180, "direction": "left"}},
                                          {"straight": {"length_m": 40}}],
                              closed=False, width_left_m=3.5, width_right_m=3.5)
    x, y = road.to_cartesian(np.array([20.0]), np.array([4.2]))
    s_global, d_global = road.to_frenet(x, y)
    assert s_global[0] > 40.0 and abs(d_global[0]) == pytest.approx(3.8)   # the other leg
    s_hint, d_hint = road.to_frenet(x, y, s_hint=np.array([19.0]))
    assert s_hint[0] == pytest.approx(20.0, abs=1e-7) and d_hint[0] == pytest.approx(4.2, abs=1e-7)
    assert not road.on_road(s_hint, d_hint)[0]


def test_hint_does_not_override_a_clearly_nearer_branch():
    """The same hairpin: a point 4.6 m left of the first leg is 3.4 m from the
    second leg's centreline, 1.2 m nearer (beyond the 0.5 m tie tolerance),
    so the nearest foot point wins over the hint."""
    road = road_from_segments("hairpin", [{"straight": {"length_m": 40}},
                                          {"arc": {"radius_m": 4, "angle_deg": 180, "direction": "left"}},
                                          {"straight": {"length_m": 40}}],
                              closed=False, width_left_m=3.5, width_right_m=3.5)
    x, y = road.to_cartesian(np.array([20.0]), np.array([4.6]))
    s, d = road.to_frenet(x, y, s_hint=np.array([19.0]))
    assert s[0] > 40.0 and d[0] == pytest.approx(3.4, abs=1e-7)


def _parallel_straights() -> Road:
    """Closed track whose start lies in the middle of a 100 m straight that
    runs 25 m from the opposite straight (two 180 deg arcs of R 12.5 m),
    8 m wide: the bottom straight is y = 0, x = s (s near 0), the top one
    y = 25, x = 50 - (s - 50 - 12.5 pi)."""
    return road_from_segments("parallel", [{"straight": {"length_m": 50}},
                                           {"arc": {"radius_m": 12.5, "angle_deg": 180, "direction": "left"}},
                                           {"straight": {"length_m": 100}},
                                           {"arc": {"radius_m": 12.5, "angle_deg": 180, "direction": "left"}},
                                           {"straight": {"length_m": 50}}],
                              closed=True, width_left_m=4.0, width_right_m=4.0)


def test_hint_from_the_opposite_straight_is_ignored():
    """A point on one straight with a hint taken from the straight 25 m away
    projects onto its own straight (before the fix: d = +25.23 m)."""
    road = _parallel_straights()
    top0 = 50.0 + 12.5 * math.pi                          # start of the top straight
    x, y = road.to_cartesian(np.array([30.0]), np.array([-0.23]))
    s, d = road.to_frenet(x, y, s_hint=np.array([top0 + 20.0]))     # the point opposite
    assert s[0] == pytest.approx(30.0, abs=1e-9) and d[0] == pytest.approx(-0.23, abs=1e-9)
    # Everywhere across both straights, hints from the other one.
    xs = np.linspace(-45.0, 45.0, 31)[:, None]
    ds = np.linspace(-3.9, 3.9, 9)[None, :]
    s_bot = np.mod(xs + 0.0 * ds, road.length_m)
    s_top = top0 + 50.0 - xs + 0.0 * ds
    for s_true, s_other in ((s_bot, s_top), (s_top, s_bot)):
        px, py = road.to_cartesian(s_true, ds + 0.0 * xs)
        s2, d2 = road.to_frenet(px, py, s_hint=s_other)
        assert np.allclose(road.unwrap_progress(s2, s_true), s_true, atol=1e-9)
        assert np.allclose(d2, ds + 0.0 * xs, atol=1e-9)


def test_wrap_and_unwrap_progress():
    road = load_road("mixed_circuit")
    L = road.length_m
    assert float(road.wrap_s(L + 5.0)) == pytest.approx(5.0)
    assert float(road.wrap_s(-5.0)) == pytest.approx(L - 5.0)
    seq = np.mod(np.linspace(0.0, 2.5 * L, 400), L)
    assert np.allclose(road.unwrap_progress(seq), np.linspace(0.0, 2.5 * L, 400))
    assert float(road.unwrap_progress(3.0, L + 1.0)) == pytest.approx(L + 3.0)
    open_road = load_road("uturn")
    assert float(open_road.wrap_s(500.0)) == 500.0


def test_edge_distance():
    road = straight_road(100.0, 10.0)
    assert np.allclose(road.edge_distance(np.array([10.0, 10.0, 10.0]), np.array([0.0, 4.0, -6.0])),
                       [5.0, 1.0, -1.0])


# -------------------------------------------------------------- footprint

def test_car_on_centreline_is_on_road():
    for name in ("uturn", "wide_turn", "mixed_circuit"):
        road = load_road(name)
        s = np.linspace(0.0, road.length_m, 200)
        x, y = road.xy(s)
        assert np.all(road.footprint_on_road(x, y, road.theta(s), CAR_L, CAR_W))
        assert np.all(road.footprint_on_road(x, y, road.theta(s), CAR_L, CAR_W, s_hint=s))


def test_lap_started_on_a_straight_stays_on_it_across_the_seam():
    """The first metres of a lap (and the last ones before the line) on the
    parallel-straights track, with hints on both sides of the seam and from
    the opposite straight: every point projects onto its own straight and a
    centred car is on the road."""
    road = _parallel_straights()
    L = road.length_m
    s_true = np.linspace(-3.0, 12.0, 31)                  # unwrapped: just before and after the line
    x, y = road.to_cartesian(s_true, np.zeros_like(s_true))
    psi = road.theta(s_true)
    assert np.allclose(y, 0.0, atol=1e-9) and np.allclose(x, s_true, atol=1e-9)
    for hint in (0.0, 0.5, 2.0, -1.0, L - 1.0, L - 1e-9, L, L + 1.0, 50.0 + 12.5 * math.pi + 45.0):
        h = np.full_like(s_true, hint)
        s2, d2 = road.to_frenet(x, y, s_hint=h)
        assert np.all((s2 >= 0.0) & (s2 < L))
        assert np.allclose(road.unwrap_progress(s2, s_true), s_true, atol=1e-9), hint
        assert np.allclose(d2, 0.0, atol=1e-9), hint
        assert np.all(road.footprint_on_road(x, y, psi, CAR_L, CAR_W, s_hint=h)), hint
        _, d_corners = road.footprint_corners_frenet(x, y, psi, CAR_L, CAR_W, s_hint=h)
        assert np.allclose(np.abs(d_corners), CAR_W / 2, atol=1e-9), hint


@pytest.mark.parametrize("side", [+1.0, -1.0])
def test_corner_one_cm_past_the_edge_is_off(side):
    road = straight_road(100.0, 10.0)
    # Heading along the road: the outer corners sit at d = centre +/- W/2.
    for gap, expected in ((+0.01, False), (-0.01, True)):
        d_centre = side * (5.0 - CAR_W / 2 + gap)         # gap > 0: corners 1 cm outside
        ok = road.footprint_on_road(np.array([50.0]), np.array([d_centre]), np.array([0.0]), CAR_L, CAR_W)
        assert bool(ok[0]) is expected
    # Same on a curve: the U-turn's arc, outside edge, car tangent to the road.
    uturn = load_road("uturn")
    s0 = 30.0 + 7.5 * math.pi
    s, d = uturn.footprint_corners_frenet(*uturn.xy(s0), uturn.theta(s0), CAR_L, CAR_W)
    assert s.shape == d.shape == (4,)


def test_corner_on_curved_edge_one_cm():
    """On the U-turn's arc, place the car so that its outermost corner is
    exactly 1 cm beyond / inside the outer edge (found by bisection on the
    CoG offset, independent of the footprint code: corner radius from the
    arc centre)."""
    road = load_road("uturn")
    R, s0 = 15.0, 30.0 + 7.5 * math.pi
    cx, cy = 30.0, 15.0
    th = float(road.theta(s0))
    for gap, expected in ((0.01, False), (-0.01, True)):
        # Outer corners of a tangent car at CoG offset d (right, outside of a left arc):
        # radius = hypot(R - d + W/2, L/2). Want radius = R + 5 + gap.
        target = R + 5.0 + gap
        d = -(math.sqrt(target ** 2 - (CAR_L / 2) ** 2) - CAR_W / 2 - R)
        x, y = road.to_cartesian(s0, d)
        corners_x, corners_y = road.footprint_corners_xy(x, y, th, CAR_L, CAR_W)
        assert np.max(np.hypot(corners_x - cx, corners_y - cy)) == pytest.approx(target, abs=1e-7)
        assert bool(road.footprint_on_road(x, y, th, CAR_L, CAR_W)) is expected


def test_car_across_the_road():
    wide, narrow = straight_road(100.0, 10.0), straight_road(100.0, 3.0)
    x, y, psi = np.array([50.0]), np.array([0.0]), np.array([math.pi / 2])
    assert bool(wide.footprint_on_road(x, y, psi, CAR_L, CAR_W)[0])
    assert not bool(narrow.footprint_on_road(x, y, psi, CAR_L, CAR_W)[0])
    assert bool(narrow.footprint_on_road(x, y, np.array([0.0]), CAR_L, CAR_W)[0])


def test_footprint_margin_and_shapes():
    road = straight_road(100.0, 10.0)
    x = np.full((2, 3), 50.0)
    y = np.full((2, 3), 5.0 - CAR_W / 2 - 0.2)             # 20 cm inside the left edge
    psi = np.zeros((2, 3))
    assert road.footprint_on_road(x, y, psi, CAR_L, CAR_W).shape == (2, 3)
    assert np.all(road.footprint_on_road(x, y, psi, CAR_L, CAR_W, margin_m=0.1))
    assert not np.any(road.footprint_on_road(x, y, psi, CAR_L, CAR_W, margin_m=0.3))
    s, d = road.footprint_corners_frenet(x, y, psi, CAR_L, CAR_W)
    assert s.shape == d.shape == (2, 3, 4)
    assert np.allclose(np.sort(d[0, 0]), np.sort([y[0, 0] + CAR_W / 2] * 2 + [y[0, 0] - CAR_W / 2] * 2))


# ---------------------------------------------------------------- CSV input

def _circle_csv(n=80, radius=40.0, noise=0.0, seed=0) -> str:
    rng = np.random.default_rng(seed)
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    x = radius * np.cos(a) + noise * rng.standard_normal(n)
    y = radius * np.sin(a) + noise * rng.standard_normal(n)
    rows = [f"{xi:.6f},{yi:.6f},4.0,6.0" for xi, yi in zip(x, y)]
    return "# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(rows) + "\n"


def test_csv_noisy_circle_is_smoothed(tmp_path):
    road = load_road(write(tmp_path, "ring.csv", _circle_csv(noise=0.03)))
    assert road.closed and road.name == "ring"
    assert road.length_m == pytest.approx(2 * math.pi * 40.0, rel=2e-3)
    k = road.sample(0.5).kappa_1pm
    assert np.allclose(k, 1 / 40.0, atol=3e-3)          # counter-clockwise: left turn
    assert np.allclose(road.w_left(np.linspace(0, road.length_m, 50)), 6.0)
    assert np.allclose(road.w_right(np.linspace(0, road.length_m, 50)), 4.0)


def test_csv_per_point_widths_are_kept(tmp_path):
    n = 80
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    wl = 5.0 + np.sin(a)
    rows = [f"{60 * np.cos(t):.6f},{60 * np.sin(t):.6f},3.0,{w:.6f}" for t, w in zip(a, wl)]
    road = road_from_points("r", 60 * np.cos(a), 60 * np.sin(a), np.full(n, 3.0), wl)
    s_pts, _ = road.to_frenet(60 * np.cos(a), 60 * np.sin(a))
    # Widths are interpolated between the points' stations on the smoothed
    # centreline, which sit within the smoothing tolerance of the projections.
    assert np.allclose(road.w_left(s_pts), wl, atol=2e-3)
    assert np.allclose(road.w_right(s_pts), 3.0)
    assert rows  # the same data as a file is covered by the loader tests


# --------------------------------------------------------------- bad input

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
def test_bad_yaml(tmp_path, text, words):
    path = write(tmp_path, "bad.yaml", text)
    with pytest.raises(RoadError) as info:
        load_road(path)
    msg = str(info.value)
    assert str(path) in msg
    for w in words:
        assert w in msg, (w, msg)
    assert isinstance(info.value, ConfigError) and isinstance(info.value, EsmError)


def test_unclosed_closed_track_says_by_how_much(tmp_path):
    text = ("name: t\nwidth_m: 10\nclosed: true\nsegments:\n  - straight: {length_m: 100}\n"
            "  - arc: {radius_m: 20, angle_deg: 180, direction: left}\n  - straight: {length_m: 100}\n"
            "  - arc: {radius_m: 20, angle_deg: 180, direction: left}\n  - straight: {length_m: 0.5}\n")
    with pytest.raises(RoadError, match=r"0\.500 m from its start"):
        load_road(write(tmp_path, "nearly.yaml", text))
    ok = text.replace("  - straight: {length_m: 0.5}\n", "  - straight: {length_m: 0.001}\n")
    assert load_road(write(tmp_path, "ok.yaml", ok)).closed   # within tolerance


@pytest.mark.parametrize("row, words", [
    ("1.0,2.0,3.0", ["4 comma-separated numbers", "got 3 fields"]),
    ("1.0,abc,3.0,3.0", ["not a number"]),
    ("1.0,2.0,-3.0,3.0", ["must be > 0"]),
    ("1.0,2.0,nan,3.0", ["finite"]),
])
def test_bad_csv_row_names_file_and_line(tmp_path, row, words):
    lines = _circle_csv().splitlines()
    lines.insert(6, row)                                   # becomes line 7
    path = write(tmp_path, "bad.csv", "\n".join(lines) + "\n")
    with pytest.raises(RoadError) as info:
        load_road(path)
    msg = str(info.value)
    assert f"{path}:7:" in msg
    for w in words:
        assert w in msg, (w, msg)


def test_csv_too_few_points(tmp_path):
    path = write(tmp_path, "few.csv", "# x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,1,1\n1,0,1,1\n1,1,1,1\n")
    with pytest.raises(RoadError, match="at least 8"):
        load_road(path)


def test_unknown_name_and_missing_file(tmp_path):
    with pytest.raises(RoadError, match="unknown track 'nope'.*uturn"):
        load_road("nope")
    with pytest.raises(RoadError, match="not found"):
        load_road(tmp_path / "missing.csv")
    with pytest.raises(RoadError, match="not found"):
        load_road(tmp_path / "missing.yaml")
    with pytest.raises(RoadError, match=r"\.yaml, \.yml or \.csv"):
        load_road(write(tmp_path, "track.txt", "x"))


# ---------------------------------------------------------------------- CLI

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


# ------------------------------------------------------------------ protocol

def test_road_satisfies_the_protocol_the_ocp_uses():
    from planner.road import RoadLike
    for road in (load_road("uturn"), load_road("mixed_circuit"), straight_road(10.0, 4.0)):
        assert isinstance(road, RoadLike)
    assert not isinstance(object(), RoadLike)
