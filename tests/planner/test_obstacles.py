"""Static obstacles: exact distances with known answers, the search's swept
test (a cone grazed between two check sub-steps is refused; no accepted
child of a real batch touches an obstacle at any integration step; its C
gives numpy's numbers and answers, and numpy stands in without a compiler),
road and x, y placement giving the same check, every bad input (exit 2
naming the file, the obstacle and the field), and a wall that blocks the
road (``no_plan`` with the blocked reason, exit 1, a summary.json)."""
from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely

from esm.params import load_surface, load_vehicle
from planner.__main__ import main as planner_main
from planner.drive import drive, start_state
from planner.errors import PlannerError, RoadError
from planner.primitives import StartKey
from planner.road import Circle, Polygon, Rectangle, footprint_clearance, load_road, shipped_tracks
from planner.road.loader import shipped_obstacle_files
import planner.road.obstacles as obstacles_module
from planner.road.obstacles import SweptCheck, parse_obstacles, rectangle_piece_distance
from planner.search import Planner
from machine_free import machine_free

ROOT = Path(__file__).resolve().parents[2]
WALL = Path(__file__).resolve().parent / "fixtures" / "obstacles" / "wall.yaml"
L, W = 4.5, 2.0                               # the reference car's footprint [m]


def clearance(obstacle, x, y, psi):
    return float(footprint_clearance([obstacle], x, y, psi, L, W))


# ------------------------------------------------------------ known answers

@pytest.mark.parametrize("obstacle, pose, expected", [
    # a cone 5 m ahead of the CoG: 5 - 2.25 (half-length) - 0.25
    (Circle(5.0, 0.0, 0.25), (0.0, 0.0, 0.0), 2.5),
    # off the front-left corner (2.25, 1): hypot(1.75, 2) - 0.5
    (Circle(4.0, 3.0, 0.5), (0.0, 0.0, 0.0), math.hypot(1.75, 2.0) - 0.5),
    # car turned to +y: the cone is ahead again
    (Circle(0.0, 4.0, 0.25), (0.0, 0.0, math.pi / 2), 4.0 - 2.25 - 0.25),
    # car at (1, 2) heading 30 deg, cone 3 m to its left: 3 - 1 (half-width) - 0.2
    (Circle(1.0 - 3.0 * math.sin(math.pi / 6), 2.0 + 3.0 * math.cos(math.pi / 6), 0.2),
     (1.0, 2.0, math.pi / 6), 1.8),
    # a cone inside the car, between the corners (a corner-only check misses it)
    (Circle(0.5, 0.2, 0.1), (0.0, 0.0, 0.0), 0.0),
    # a 2 x 2 square turned 45 deg at (10, 0): its vertex (10 - sqrt 2, 0) is nearest
    (Rectangle(10.0, 0.0, 2.0, 2.0, math.pi / 4), (0.0, 0.0, 0.0), 10.0 - math.sqrt(2.0) - 2.25),
    # a parked car alongside, 5 m to the left: its side at y = 4 - ... , ours at y = 1
    (Rectangle(0.0, 5.0, 4.0, 2.0, 0.0), (0.0, 0.0, 0.0), 3.0),
    # a thin barrier straight through the middle of the car, no vertex inside it
    (Rectangle(0.0, 0.0, 10.0, 0.2, math.pi / 2), (0.0, 0.0, 0.0), 0.0),
    # a triangle beyond the front-left corner (2.25, 1): its vertex (3, 3) is nearest
    (Polygon(((3.0, 3.0), (5.0, 3.0), (4.0, 5.0))), (0.0, 0.0, 0.0), math.hypot(0.75, 2.0)),
    # a concave U whose arms reach past the car's sides: nearest at the inner
    # face of the bottom, 1 m below the car's rear-right edge
    (Polygon(((-4.0, -3.0), (4.0, -3.0), (4.0, 3.0), (3.0, 3.0), (3.0, -2.0), (-3.0, -2.0), (-3.0, 3.0),
              (-4.0, 3.0))), (0.0, 0.0, 0.0), 0.75),
    # the same U, car turned 90 deg: its corner (1, -2.25) reaches the bottom's inner face (y = -2)
    (Polygon(((-4.0, -3.0), (4.0, -3.0), (4.0, 3.0), (3.0, 3.0), (3.0, -2.0), (-3.0, -2.0), (-3.0, 3.0),
              (-4.0, 3.0))), (0.0, 0.0, math.pi / 2), 0.0),
])
def test_distance_from_the_car_to_each_shape_by_hand(obstacle, pose, expected):
    assert clearance(obstacle, *pose) == pytest.approx(expected, abs=1e-12)


def test_distances_agree_with_shapely_at_random_poses():
    rng = np.random.default_rng(7)
    shapes = [Rectangle(1.0, 2.0, 4.5, 1.9, 0.7),
              Polygon(((0.0, 0.0), (3.0, 0.0), (3.0, 3.0), (1.5, 1.0), (0.0, 3.0))),   # concave
              Circle(0.5, -1.0, 0.25)]
    x, y, psi = rng.uniform(-8, 10, 400), rng.uniform(-8, 10, 400), rng.uniform(-4, 4, 400)
    for shape in shapes:
        got = footprint_clearance([shape], x, y, psi, L, W)
        a, b = 0.5 * L, 0.5 * W
        cars = [shapely.Polygon([(xi + c * u - s * v, yi + s * u + c * v) for u, v in ((a, b), (a, -b), (-a, -b), (-a, b))])
                for xi, yi, c, s in zip(x, y, np.cos(psi), np.sin(psi))]
        if isinstance(shape, Circle):        # shapely circles are polygons: use the centre, less the radius
            ref = np.maximum([c.distance(shapely.Point(shape.x_m, shape.y_m)) - shape.radius_m for c in cars], 0.0)
        else:
            ref = [c.distance(shape.polygon()) for c in cars]
        np.testing.assert_allclose(got, ref, atol=1e-9)
        assert np.sum(got == 0.0) > 10                      # some poses do touch


# -------------------------------------------------------- the swept test

@dataclasses.dataclass(frozen=True)
class Batch:
    """A batch of children (the fields the swept test reads): check poses (C, K) in
    the start frame, and each child's corner stray and chord (C,) [m]."""

    xc_m: np.ndarray
    yc_m: np.ndarray
    psic_rad: np.ndarray
    stray_m: np.ndarray
    chord_m: np.ndarray

    def __len__(self):
        return len(self.xc_m)


def diagonal_slide(step_m=1.4):
    """The car slides diagonally (a drift) by (step, step) between the start
    and its one check, heading unchanged: chord = step sqrt 2, no stray."""
    return Batch(np.array([[step_m]]), np.array([[step_m]]), np.zeros((1, 1)), np.zeros(1),
                 np.array([step_m * math.sqrt(2.0)]))


def test_a_cone_grazed_between_two_check_substeps_is_refused():
    batch = diagonal_slide(1.4)
    margin = 0.05
    check = SweptCheck([Circle(2.85, -0.2, 0.1)], L, W, margin)
    cone = check.pieces[0]
    # Both checked footprints clear the cone by 0.5 m ...
    for x, y in ((0.0, 0.0), (1.4, 1.4)):
        assert clearance(Circle(2.85, -0.2, 0.1), x, y, 0.0) == pytest.approx(0.5)
    # ... but halfway between them the car covers it.
    assert clearance(Circle(2.85, -0.2, 0.1), 0.7, 0.7, 0.0) == 0.0
    # The guarantee asks for the hull's gap, 1.4 * 1.4 / 2.8 = 0.7 m, plus the margin.
    req = check.requirement_m(batch.xc_m, batch.yc_m, batch.psic_rad, batch.stray_m, batch.chord_m)
    np.testing.assert_allclose(req, [[0.75, 0.75]])
    assert cone.radius_m == 0.1
    assert not check.clear(batch, np.array([0]), 0.0, 0.0, 0.0)[0]
    # Placed elsewhere, the same motion passes a cone that keeps 0.8 m from both footprints.
    far = Circle(2.25 + 1.4 + 0.9, -1.0 - 0.9, 0.1)
    assert min(clearance(far, 0.0, 0.0, 0.0), clearance(far, 1.4, 1.4, 0.0)) > 0.75
    assert SweptCheck([far], L, W, margin).clear(batch, np.array([0]), 0.0, 0.0, 0.0)[0]
    # The batch frame is the node's: the same test, moved and turned, gives the same answer.
    c, s = math.cos(1.0), math.sin(1.0)
    moved = Circle(10.0 + c * 2.85 + s * 0.2, -3.0 + s * 2.85 - c * 0.2, 0.1)
    assert not SweptCheck([moved], L, W, margin).clear(batch, np.array([0]), 10.0, -3.0, 1.0)[0]


@pytest.fixture(scope="module")
def car():
    return load_vehicle(), load_surface()


def test_no_accepted_child_touches_an_obstacle_at_any_integration_step(manifold, car):
    """The real primitives of every node of a U-turn plan (straight driving
    and drifts), placed at the origin, each against a cone or a small block
    dropped anywhere over their reach: every child the swept test accepts
    keeps the margin from the obstacle at every integration step (exact
    distances), and the test refuses only some of the children."""
    veh, sur = car
    road = load_road("uturn")
    planner = Planner(manifold, road, veh, sur, machine_free())
    plan = planner.plan(start_state(road, 12.0))
    rng = np.random.default_rng(0)
    accepted = refused = 0
    for k in plan.node_keys.tolist():
        key = StartKey(*k)
        batch = planner.library.batch(key)
        fine = [planner.library.fine(key, i) for i in range(len(batch))]
        X, Y, P = (np.array([getattr(f, name) for f in fine]) for name in ("x_m", "y_m", "psi_rad"))
        lo, hi = np.array([X.min() - 3.0, Y.min() - 3.0]), np.array([X.max() + 3.0, Y.max() + 3.0])
        for j in range(60):
            cx, cy = rng.uniform(lo, hi)
            ob = Circle(cx, cy, 0.25) if j % 2 else Rectangle(cx, cy, 1.0, 0.6, rng.uniform(-3.0, 3.0))
            if clearance(ob, 0.0, 0.0, 0.0) <= 0.5:
                continue                                   # not over the node itself
            ok = SweptCheck([ob], veh.length_m, veh.width_m, 0.05).clear(batch, np.arange(len(batch)), 0.0, 0.0, 0.0)
            ok_c = SweptCheck([ob], veh.length_m, veh.width_m, 0.05, compiled=True).clear(
                batch, np.arange(len(batch)), 0.0, 0.0, 0.0)
            assert np.array_equal(ok_c, ok)                # the C test (the search's): the same answers
            gap = footprint_clearance([ob], X, Y, P, veh.length_m, veh.width_m).min(axis=1)
            assert np.all(gap[ok] >= 0.05 - 1e-9), (k, j, gap[ok].min())
            accepted, refused = accepted + int(ok.sum()), refused + int((~ok).sum())
    assert accepted > 1000 and refused > 1000




def random_batch(rng, children=300, checks=8):
    """Children that drive and drift from the origin (heading 0): each check
    0.1 s on at 3-20 m/s, side-slip up to 1 rad, turning up to 1 rad/s, some
    standing still; ``stray`` and ``chord`` of plausible size."""
    v = rng.uniform(3.0, 20.0, (children, 1)) * (rng.random((children, 1)) > 0.05)
    psi = np.cumsum(rng.uniform(-0.1, 0.1, (children, checks)), axis=1)
    course = psi + rng.uniform(-1.0, 1.0, (children, 1))
    x, y = np.cumsum(0.1 * v * np.cos(course), axis=1), np.cumsum(0.1 * v * np.sin(course), axis=1)
    step = np.hypot(np.diff(x, axis=1, prepend=0.0), np.diff(y, axis=1, prepend=0.0))
    chord = np.max(step + 2.5 * np.abs(np.diff(psi, axis=1, prepend=0.0)), axis=1)
    return Batch(x, y, psi, rng.uniform(0.0, 0.05, children), chord)


def test_compiled_swept_check_gives_the_numpy_numbers_and_answers():
    """The C kernels of the search's test: the exact distances and the
    requirements are numpy's, bit for bit, and over random batches placed at
    random nodes among 25 obstacles (circles, rectangles, a concave polygon)
    the compiled test accepts and refuses exactly the children that numpy
    does, which are those the definition (exact distance of every check pose
    against its requirement, all pieces) refuses."""
    rng = np.random.default_rng(11)
    shapes = [Circle(1.0, 0.5, 0.25), Rectangle(0.3, -1.0, 4.5, 1.9, 0.7),
              Polygon(((0.0, 0.0), (3.0, 0.0), (3.0, 3.0), (1.5, 1.0), (0.0, 3.0))),
              Polygon(((0.0, 0.0), (2.0, -0.5), (3.0, 1.0), (1.5, 2.5), (-0.5, 1.5)))]   # convex pentagon
    check = SweptCheck(shapes, L, W, 0.05, compiled=True)
    if not check.compiled:
        pytest.skip("no C compiler")
    x, y, psi = rng.uniform(-6, 7, 4000), rng.uniform(-6, 7, 4000), rng.uniform(-4, 4, 4000)
    touching = 0
    for piece in check.pieces:
        ref = rectangle_piece_distance(x, y, psi, 0.5 * L, 0.5 * W, piece)
        assert np.array_equal(check.piece_distances_c(x, y, psi, piece), ref)
        touching += int(np.sum(ref == 0.0))
    assert touching > 500
    for _ in range(3):
        batch = random_batch(rng)
        req = check.requirement_m(batch.xc_m, batch.yc_m, batch.psic_rad, batch.stray_m, batch.chord_m)
        assert np.array_equal(check.requirement_c(batch), req)
    accepted = refused = 0
    for trial in range(6):
        x0, y0, psi0 = rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-4, 4)
        c0, s0 = math.cos(psi0), math.sin(psi0)
        obstacles = []
        for j in range(24):                       # near the node, none over it
            u, v = rng.uniform(-5.0, 30.0), rng.uniform(-20.0, 20.0)
            cx, cy = x0 + c0 * u - s0 * v, y0 + s0 * u + c0 * v
            obstacles.append(Circle(cx, cy, rng.uniform(0.1, 0.4)) if j % 3 else
                             Rectangle(cx, cy, rng.uniform(0.5, 4.5), rng.uniform(0.3, 2.0), rng.uniform(-3, 3)))
        obstacles.append(Polygon(tuple((x0 + c0 * a - s0 * b, y0 + s0 * a + c0 * b) for a, b in
                                       ((6.0, 3.0), (9.0, 3.0), (9.0, 6.0), (7.5, 4.0), (6.0, 6.0)))))
        obstacles = [o for o in obstacles if clearance(o, x0, y0, psi0) > 0.5]
        by_numpy, by_c = SweptCheck(obstacles, L, W, 0.05), SweptCheck(obstacles, L, W, 0.05, compiled=True)
        batch = random_batch(rng)
        rows = np.flatnonzero(rng.random(len(batch)) < 0.9)
        extra = 0.1 * (trial % 2)
        ok = by_numpy.clear(batch, rows, x0, y0, psi0, extra)
        assert np.array_equal(by_c.clear(batch, rows, x0, y0, psi0, extra), ok)
        # The definition: every check pose (the node first) against its requirement, every piece.
        X = np.concatenate([np.zeros((len(rows), 1)), batch.xc_m[rows]], axis=1)
        Y = np.concatenate([np.zeros((len(rows), 1)), batch.yc_m[rows]], axis=1)
        P = np.concatenate([np.zeros((len(rows), 1)), batch.psic_rad[rows]], axis=1)
        gap = footprint_clearance(obstacles, x0 + c0 * X - s0 * Y, y0 + s0 * X + c0 * Y, psi0 + P, L, W)
        req = by_numpy.requirement_m(batch.xc_m[rows], batch.yc_m[rows], batch.psic_rad[rows],
                                     batch.stray_m[rows], batch.chord_m[rows]) + extra
        np.testing.assert_array_equal(ok, np.all(gap >= req, axis=1))
        accepted, refused = accepted + int(ok.sum()), refused + int((~ok).sum())
        assert by_c.clear(batch, rows, x0 + 500.0, y0, psi0).all()       # far from every obstacle
    assert accepted > 300 and refused > 300


def test_swept_check_falls_back_to_numpy_without_a_compiler(monkeypatch, caplog):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.setattr(obstacles_module, "_KERNELS", None)          # as in a new process
    check = SweptCheck([Circle(2.85, -0.2, 0.1)], L, W, 0.05, compiled=True)
    assert not check.compiled and "numpy, not C" in caplog.text
    assert not check.clear(diagonal_slide(1.4), np.array([0]), 0.0, 0.0, 0.0)[0]


def test_road_and_xy_placement_give_the_same_check(tmp_path):
    road = load_road("uturn")
    s, d, rel = 45.0, -1.5, 0.4
    x, y = (float(v) for v in road.to_cartesian(s, d))
    th = float(road.theta(s))
    sd = [(44.0, -4.0), (46.0, -4.0), (45.0, -2.0)]
    xy = [tuple(float(v) for v in road.to_cartesian(a, b)) for a, b in sd]
    by_road = parse_obstacles("t", [{"circle": {"s_m": s, "d_m": d, "radius_m": 0.3}},
                                    {"rectangle": {"s_m": s, "d_m": d, "length_m": 3.0, "width_m": 1.0,
                                                   "heading_rad": rel}},
                                    {"polygon": {"sd_points": [list(p) for p in sd]}}], road)
    by_xy = parse_obstacles("t", [{"circle": {"x_m": x, "y_m": y, "radius_m": 0.3}},
                                  {"rectangle": {"x_m": x, "y_m": y, "length_m": 3.0, "width_m": 1.0,
                                                 "heading_rad": th + rel}},
                                  {"polygon": {"points": [list(p) for p in xy]}}], road)
    rng = np.random.default_rng(5)
    px, py, pp = x + rng.uniform(-6, 6, 300), y + rng.uniform(-6, 6, 300), rng.uniform(-3, 3, 300)
    for a, b in zip(by_road, by_xy):
        assert a.kind == b.kind and a.position_fields != b.position_fields
        np.testing.assert_allclose(footprint_clearance([a], px, py, pp, L, W),
                                   footprint_clearance([b], px, py, pp, L, W), atol=1e-9)
        assert a.s_lo_m == pytest.approx(b.s_lo_m, abs=1e-6) and a.s_hi_m == pytest.approx(b.s_hi_m, abs=1e-6)
    batch = diagonal_slide(1.4)
    for a, b in zip(by_road, by_xy):
        for pose in ((x - 3.0, y, 0.3), (x, y - 4.0, 1.2)):
            assert (SweptCheck([a], L, W, 0.05).clear(batch, np.array([0]), *pose)
                    == SweptCheck([b], L, W, 0.05).clear(batch, np.array([0]), *pose))
    # s-range of the road-placed circle: its centre's station +- about its radius
    assert by_road[0].s_lo_m < s < by_road[0].s_hi_m and by_road[0].s_hi_m - by_road[0].s_lo_m < 0.7


# ------------------------------------------------------------- bad input

TRACK = """name: t
closed: false
width_m: 8.0
segments:
  - straight: {length_m: 60.0}
obstacles:
  - circle: {x_m: 40.0, y_m: 2.0, radius_m: 0.3}
"""

BAD = {   # the faulty obstacle line -> the words the message must hold
    "unknown": ("  - circle: {x_m: 30.0, y_m: 0.0, radus_m: 0.3}", "radus_m"),
    "missing": ("  - circle: {x_m: 30.0, y_m: 0.0}", "'radius_m'"),
    "negative": ("  - circle: {x_m: 30.0, y_m: 0.0, radius_m: -0.25}", "'radius_m'"),
    "zero": ("  - rectangle: {s_m: 30.0, d_m: 0.0, length_m: 0.0, width_m: 1.9}", "'length_m'"),
    "crossing": ("  - polygon: {points: [[30, -1], [32, 1], [32, -1], [30, 1]]}", "'points'"),
    "off_road": ("  - circle: {s_m: 30.0, d_m: 9.0, radius_m: 0.5}", "'s_m', 'd_m'"),
    "both": ("  - circle: {x_m: 30.0, y_m: 0.0, s_m: 30.0, d_m: 0.0, radius_m: 0.3}", "'s_m'"),
    "kind": ("  - cone: {x_m: 30.0, y_m: 0.0, radius_m: 0.3}", "'cone'"),
    "start": ("  - rectangle: {s_m: 1.0, d_m: 0.5, length_m: 1.0, width_m: 1.0}", "'s_m', 'd_m'"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_obstacle_exits_2_naming_file_obstacle_and_field(case, tmp_path, capsys):
    line, words = BAD[case]
    path = tmp_path / f"{case}.yaml"
    path.write_text(TRACK + line + "\n")
    out = tmp_path / "out"
    code = planner_main(["drive", "--track", str(path), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(f"planner: error: {path}: obstacle 2 of 2, line 8"), err[0]
    assert words in err[0], err[0]
    assert not out.exists()
    if case == "crossing":
        assert "crosses itself" in err[0]
    if case == "off_road":
        assert "wholly off the road" in err[0]
    if case == "start":
        assert "start pose" in err[0]


def test_bad_sidecar_exits_2_through_the_command_line(tmp_path):
    """A sidecar file for a CSV-free track, through a real process: exit 2,
    one error line naming the sidecar, the obstacle and the field."""
    side = tmp_path / "obstacles.yaml"
    side.write_text("obstacles:\n  - circle: {s_m: 20.0, d_m: 0.0, radius_m: 0.2}\n"
                    "  - rectangle: {s_m: 60.0, d_m: 0.0, length_m: 2.0, width_m: -1.0}\n")
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, "-m", "planner", "track", "--track", "uturn", "--obstacles", str(side),
                          "--out", str(out / "t.png")], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert run.returncode == 2, run.stderr
    lines = [ln for ln in run.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in run.stderr
    assert lines[0].startswith(f"planner: error: {side}: obstacle 2 of 2, line 3 (rectangle)")
    assert "'width_m'" in lines[0] and not out.exists()
    with pytest.raises(RoadError, match="unknown field"):
        side.write_text("obstacles: []\ntrack: uturn\n")
        load_road("uturn", obstacles=side)


def test_start_overlap_is_refused_by_the_drive_itself(manifold, car):
    veh, sur = car
    road = load_road("uturn")
    planner = Planner(manifold, road.with_obstacles(parse_obstacles(
        "file.yaml", [{"circle": {"s_m": 2.0, "d_m": 0.5, "radius_m": 0.2}}], road)), veh, sur,
        machine_free())
    with pytest.raises(PlannerError, match=r"file.yaml: obstacle 1 of 1 \(circle\): fields 's_m', 'd_m'"):
        drive(planner, start_state(road, 12.0))


# ------------------------------------------------------- shipped files

def test_shipped_scenarios_load_and_the_sidecar_is_not_a_track():
    assert "sbmp_circuit" in shipped_obstacle_files() and "sbmp_circuit" not in shipped_tracks()
    assert {"uturn_cone", "mixed_circuit_obstacles"} <= set(shipped_tracks())
    cone, = load_road("uturn_cone").obstacles
    assert cone.radius_m == 0.25 and cone.s_lo_m < 30 + 7.5 * math.pi < cone.s_hi_m
    kinds = [o.kind for o in load_road("mixed_circuit_obstacles").obstacles]
    assert sorted(kinds) == ["circle", "polygon", "rectangle"]
    parked = load_road("mixed_circuit_obstacles").obstacles[kinds.index("rectangle")]
    assert (parked.length_m, parked.width_m) == (4.5, 1.9)
    # --obstacles on a track with its own obstacles adds to them
    both = load_road("uturn_cone", obstacles=WALL)
    assert [o.kind for o in both.obstacles] == ["circle", "rectangle"]


# ------------------------------------------------------------- the wall

def test_a_full_width_wall_ends_no_plan_blocked_exit_1_with_summary(tmp_path, capsys, monkeypatch):
    """A wall across the U-turn's first straight: the drive stops short of
    it with ``no_plan`` and the blocked reason, exits 1 and writes summary.json.
    (The pictures are left out: they take most of a drive's time and are not
    what this test is about; test_obstacles_are_drawn checks the drawing.)"""
    import planner.plots
    monkeypatch.setattr(planner.plots, "save_all", lambda *args, **kw: [])
    out = tmp_path / "wall"
    code = planner_main(["drive", "--track", "uturn", "--obstacles", str(WALL), "--out", str(out)])
    capsys.readouterr()
    assert code == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "no_plan" and summary["obstacles"] == 1 and summary["obstacle_free"] is True
    reason = summary["reason"]
    assert reason.startswith("blocked at s = ") and reason.endswith(" m")
    s_blocked = float(reason.split("=")[1].split()[0])
    assert 15.0 < s_blocked < 25.0 - 0.25                    # short of the wall's face
    assert 0.0 < summary["obstacle_clearance_m"] < 3.0


def test_obstacles_are_drawn(tmp_path):
    """Every picture draws the road through one helper that adds the
    obstacles: one patch each, exact outlines."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from planner.plots import _road
    from planner.plots_road import draw_obstacles, plot_road

    road = load_road("mixed_circuit_obstacles")
    fig = plot_road(road)
    assert len(fig.axes[0].patches) == 3
    fig, ax = plt.subplots()
    _road(ax, road)                                       # trajectory, tree, GIF and tracking pictures
    assert len(ax.patches) == 3
    draw_obstacles(ax, road.obstacles[:1])
    np.testing.assert_allclose(ax.patches[-1].get_xy()[:4], road.obstacles[0].corners())
    plt.close("all")
