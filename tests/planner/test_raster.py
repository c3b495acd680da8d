"""planner.raster.RoadRaster against the exact projection (Road.to_frenet).

The error bound. The raster interpolates a function f of (x, y) bilinearly
on square cells of side h; for f twice differentiable on the cell,

    |f - I f| <= h^2 / 8 * (max |f_xx| + max |f_yy|).

With the Frenet relations ``grad d = n`` and ``grad s = g t`` (unit tangent
t, unit normal n, ``g = 1 / (1 - kappa d)``) the Hessians are

    H_d = -kappa g t t^T                       -> |d_xx| + |d_yy| <= |kappa| g
    H_s = g^3 kappa' d t t^T + g^2 kappa (t n^T + n t^T)
                                               -> |s_xx| + |s_yy| <= g^3 |kappa' d| + 2 g^2 |kappa|

(``kappa' = dkappa/ds``). ``|kappa| g`` is one over the distance to the
centre of curvature, so the bound on d is ``h^2 / (8 rho)``: 3.1 mm for a
0.5 m cell at the inner edge of the U-turn (rho = 15 - 5 = 10 m). The
maxima are taken over the road widened by a cell diagonal (a cell touching
the road), and multiplied by ``1 + 2 h sqrt(2) max |kappa| g`` because the
tangent turns a little within a cell (the two maxima are not at one point).
On the road away from the centreline, the edge distance ``e`` is ``w - d``
or ``w + d`` with constant widths on these tracks, so it has d's bound;
along the centreline e has a ridge (``w - |d|``) where the bilinear value
is below the exact one (conservative) by up to ``h / sqrt(2)``.

The bound on s needs curvature with a derivative: it holds on the CSV
circuit (a quintic spline) and on segment tracks away from the straight /
arc junctions, across which ``grad s`` jumps by ``g - 1``; within a cell of
such a junction the error is up to ``h sqrt(2) / 4 * max (g - 1)``
(6 cm on the U-turn when the junction runs through the middle of a cell).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from planner.raster import OFF_RASTER_E_M, RoadRaster
from planner.road import Road, load_road, road_from_segments

CELL_M = 0.5


def _bounds(road: Road, h: float) -> tuple[float, float]:
    """(bound on d and e, bound on s) [m] of the module docstring, over the
    road widened by one cell diagonal on both sides, s on a fine grid."""
    lo, hi = (0.0, road.length_m) if road.closed else (-20.0, road.length_m + 20.0)
    s = np.linspace(lo, hi, int((hi - lo) / 0.05) + 1)
    kap = road.kappa(s)
    dkap = np.gradient(kap, s)
    grow = h * math.sqrt(2.0)
    d = -(road.w_right(s) + grow)[:, None] + np.linspace(0.0, 1.0, 41)[None, :] * \
        (road.w_left(s) + road.w_right(s) + 2 * grow)[:, None]
    g = 1.0 / (1.0 - kap[:, None] * d)
    assert np.all(g > 0)                                  # no centre of curvature within reach
    hess_d = np.abs(kap)[:, None] * g
    hess_s = g ** 3 * np.abs(dkap[:, None] * d) + 2.0 * g ** 2 * np.abs(kap)[:, None]
    turn = 1.0 + 2.0 * grow * float(hess_d.max())
    return h * h / 8.0 * float(hess_d.max()) * turn, h * h / 8.0 * float(hess_s.max()) * turn


def _on_road_points(road: Road, count: int, seed: int):
    rng = np.random.default_rng(seed)
    lo, hi = (0.0, road.length_m) if road.closed else (-20.0, road.length_m + 20.0)
    s = rng.uniform(lo, hi, count)
    d = rng.uniform(-road.w_right(s), road.w_left(s))
    return s, d


def _compare(road: Road, raster: RoadRaster, s: np.ndarray, d: np.ndarray):
    """Raster errors in s, d and e [m] at the points (s, d), and the exact
    values, for points on the road."""
    x, y = road.to_cartesian(s, d)
    s_r, d_r, e_r = raster.frenet(x, y)
    s_x, d_x = road.to_frenet(x, y)
    e_x = road.edge_distance(s_x, d_x)
    assert np.array_equal(raster.edge_distance(x, y), e_r)
    return road.unwrap_progress(s_r, s_x) - s_x, d_r - d_x, e_r - e_x, s_x, d_x


@pytest.fixture(scope="module")
def uturn():
    road = load_road("uturn")
    return road, RoadRaster(road, CELL_M)


@pytest.fixture(scope="module")
def sbmp(shared_dir):
    path = shared_dir / "data" / "tracks" / "sbmp_circuit.csv"
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    road = load_road(path)
    return road, RoadRaster(road, CELL_M)


@pytest.mark.parametrize("which", ["uturn", "sbmp"])
def test_raster_d_and_edge_distance_within_the_bound(which, request):
    road, raster = request.getfixturevalue(which)
    # Constant widths: e is w - d or w + d off the centreline ridge.
    smp = road.sample(1.0)
    assert np.ptp(smp.w_left_m) == 0.0 and np.ptp(smp.w_right_m) == 0.0
    bound_d, _ = _bounds(road, raster.cell_m)
    assert bound_d < 1e-2                                 # millimetres, as raster.py says
    s, d = _on_road_points(road, 100_000, seed=3)
    err_s, err_d, err_e, _, d_x = _compare(road, raster, s, d)
    assert np.max(np.abs(err_d)) <= bound_d
    ridge = 0.5 * (road.w_left(s) - road.w_right(s))
    off_ridge = np.abs(d_x - ridge) > raster.cell_m * math.sqrt(2.0)
    assert np.max(np.abs(err_e[off_ridge])) <= bound_d
    # On the ridge the raster errs on the safe side only.
    assert np.max(err_e) <= bound_d
    assert np.min(err_e) >= -raster.cell_m / math.sqrt(2.0)
    # Near the edges, where it decides: same bound.
    near_edge = road.edge_distance(s, d) < 1.0
    assert np.count_nonzero(near_edge) > 1000
    assert np.max(np.abs(err_e[near_edge])) <= bound_d


def test_raster_s_within_the_bound_on_the_csv_circuit(sbmp):
    road, raster = sbmp
    _, bound_s = _bounds(road, raster.cell_m)
    assert bound_s < 3e-2
    s, d = _on_road_points(road, 100_000, seed=4)
    err_s, *_ = _compare(road, raster, s, d)
    assert np.max(np.abs(err_s)) <= bound_s


def test_raster_s_on_segment_tracks_away_from_and_at_junctions(uturn):
    road, raster = uturn
    h = raster.cell_m
    junctions = np.array([30.0, 30.0 + 15.0 * math.pi])
    s, d = _on_road_points(road, 100_000, seed=5)
    err_s, *_ = _compare(road, raster, s, d)
    # Away from the junctions (a cell diagonal, times g <= 1.5, in s): the
    # smooth bound, with kappa' = 0 there.
    g_max = 1.0 / (1.0 - 5.0 / 15.0)
    away = np.min(np.abs(s[:, None] - junctions[None, :]), axis=1) > h * math.sqrt(2.0) * g_max
    bound_s = h * h / 8.0 * 2.0 * g_max ** 2 / 15.0 * (1.0 + 2.0 * h * math.sqrt(2.0) / 10.0)
    assert np.max(np.abs(err_s[away])) <= bound_s
    # A junction through the middle of a cell (x = 30.25): the jump bound.
    road_j = road_from_segments("junction", [{"straight": {"length_m": 30.25}},
                                             {"arc": {"radius_m": 15, "angle_deg": 180, "direction": "left"}},
                                             {"straight": {"length_m": 30}}],
                                closed=False, width_left_m=5, width_right_m=5)
    raster_j = RoadRaster(road_j, h)
    rng = np.random.default_rng(6)
    s_j = 30.25 + rng.uniform(-1.0, 1.0, 20_000)
    d_j = rng.uniform(-5.0, 5.0, 20_000)
    err_sj, err_dj, *_ = _compare(road_j, raster_j, s_j, d_j)
    jump_bound = h * math.sqrt(2.0) / 4.0 * (g_max - 1.0) + bound_s
    assert np.max(np.abs(err_sj)) <= jump_bound
    assert np.max(np.abs(err_dj)) <= _bounds(road_j, h)[0]   # d stays smooth across junctions


@pytest.mark.parametrize("which", ["uturn", "sbmp"])
def test_points_far_off_the_road_are_off_the_raster(which, request):
    """A tile exists only where it or a neighbour holds road within the pad
    (4 m) of the edge, so a point more than two tile diagonals plus the pad
    and the largest width from the centreline lies on no tile."""
    from scipy.spatial import cKDTree

    road, raster = request.getfixturevalue(which)
    lo, hi = (0.0, road.length_m) if road.closed else (-250.0, road.length_m + 250.0)
    s_c = np.arange(lo, hi, 0.25)
    cx, cy = road.to_cartesian(s_c, np.zeros_like(s_c))
    tile_m = raster.tile_cells * raster.cell_m
    width = float(max(road.w_left(s_c).max(), road.w_right(s_c).max()))
    reach = 2.0 * math.sqrt(2.0) * tile_m + 4.0 + width + 1.0
    rng = np.random.default_rng(8)
    px = rng.uniform(cx.min() - 3 * reach, cx.max() + 3 * reach, 50_000)
    py = rng.uniform(cy.min() - 3 * reach, cy.max() + 3 * reach, 50_000)
    dist, _ = cKDTree(np.column_stack([cx, cy])).query(np.column_stack([px, py]))
    far = dist > reach
    assert np.count_nonzero(far) > 1000
    assert np.all(raster.edge_distance(px[far], py[far]) == OFF_RASTER_E_M)
    assert np.all(raster.frenet(px[far], py[far])[2] == OFF_RASTER_E_M)
    # Between the road and the end of the tiles, the raster says off the road too.
    between = (dist > width + 2.0) & ~far
    assert np.all(raster.edge_distance(px[between], py[between]) < 0.0)


@pytest.mark.parametrize("tile_cells", [64, 50])          # shifts, and plain floor division
def test_placed_min_edge_in_c_gives_numpys_numbers(tile_cells):
    """The compiled footprint check of a placed batch is edge_distance's
    arithmetic: the same numbers, NaN for a row with a point that is not
    finite, the off-raster value for points far away."""
    from esm.common.compiled import find_compiler
    if find_compiler() is None:
        pytest.skip("no C compiler")
    road = load_road("mixed_circuit")
    fast = RoadRaster(road, CELL_M, tile_cells=tile_cells, compiled=True)
    ref = RoadRaster(road, CELL_M, tile_cells=tile_cells)
    assert fast._placed_c is not None and ref._placed_c is None
    rng = np.random.default_rng(4)
    s = rng.uniform(0.0, road.length_m, 60)
    x0, y0 = road.to_cartesian(s, rng.uniform(-8.0, 8.0, 60))
    for i in range(60):
        bx, by = rng.normal(0.0, 4.0, (30, 32)), rng.normal(0.0, 4.0, (30, 32))
        if i == 0:
            bx[3, 5], by[4, 0], bx[6] = np.nan, np.inf, 1e6
        c0, s0 = np.cos(0.3 * i), np.sin(0.3 * i)
        a = fast.placed_min_edge(float(x0[i]), float(y0[i]), c0, s0, bx, by)
        with np.errstate(invalid="ignore"):
            b = ref.placed_min_edge(float(x0[i]), float(y0[i]), c0, s0, bx, by)
        np.testing.assert_array_equal(a, b)
        if i == 0:
            assert np.isnan(a[3]) and np.isnan(a[4]) and a[6] == OFF_RASTER_E_M
