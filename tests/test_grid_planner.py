"""Grid-optimal reference planner (torchprox.planning.grid_planner)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import torch

from torchprox.costmap import Grid
from torchprox.errors import InvalidInputError
from torchprox.planning.grid_planner import CONNECTIVITIES, METRIC_BIAS, grid_graph, plan_grid
from torchprox.planning.objective import cost_at, objective

nx = pytest.importorskip("networkx")  # a dependency of torch


def _centre(grid: Grid, r: int, c: int) -> np.ndarray:
    x0, y0 = grid.origin
    return np.array([x0 + (c + 0.5) * grid.resolution, y0 + (r + 0.5) * grid.resolution])


def _touches(grid: Grid, a: np.ndarray, b: np.ndarray, r: int, c: int) -> bool:
    """Does the closed segment a-b meet the closed square of cell (r, c)? (Liang-Barsky)"""
    x0, y0 = grid.origin
    lo = np.array([x0 + c * grid.resolution, y0 + r * grid.resolution])
    hi = lo + grid.resolution
    t0, t1 = 0.0, 1.0
    d = b - a
    for k in range(2):
        if abs(d[k]) < 1e-15:
            if a[k] < lo[k] - 1e-12 or a[k] > hi[k] + 1e-12:
                return False
            continue
        u0, u1 = sorted(((lo[k] - a[k]) / d[k], (hi[k] - a[k]) / d[k]))
        t0, t1 = max(t0, u0), min(t1, u1)
    return t0 <= t1 + 1e-12


def _reference_graph(cost: np.ndarray, grid: Grid, w: float, connectivity: int) -> nx.DiGraph:
    """The same graph built edge by edge in Python: weight = objective() of the two-point
    segment; an edge exists only if the segment touches no lethal cell (geometric test)."""
    h, wd = grid.shape
    g = nx.DiGraph()
    for r in range(h):
        for c in range(wd):
            if math.isinf(cost[r, c]):
                continue
            a = _centre(grid, r, c)
            for dr, dc in CONNECTIVITIES[connectivity]:
                rr, cc = r + dr, c + dc
                if not (0 <= rr < h and 0 <= cc < wd):
                    continue
                b = _centre(grid, rr, cc)
                box = [(i, j) for i in range(min(r, rr), max(r, rr) + 1) for j in range(min(c, cc), max(c, cc) + 1)]
                if any(math.isinf(cost[i, j]) and _touches(grid, a, b, i, j) for i, j in box):
                    continue
                g.add_edge((r, c), (rr, cc), weight=objective(np.stack([a, b]), cost, grid, w))
    return g


def _random_problem(seed: int, shape=(6, 6)):
    rng = np.random.default_rng(seed)
    origin = (float(rng.uniform(-3, 3)), float(rng.uniform(-3, 3)))
    grid = Grid(origin, shape, float(rng.choice([0.05, 0.07, 0.1, 0.3])))
    cost = rng.random(shape) * rng.choice([0.5, 3.0])
    cost[rng.random(shape) < 0.2] = np.inf
    free = np.argwhere(np.isfinite(cost))
    i, j = rng.choice(len(free), 2, replace=False)
    x0, y0 = grid.origin
    res = grid.resolution
    pts = [np.array([x0 + (c + rng.uniform(0.05, 0.95)) * res, y0 + (r + rng.uniform(0.05, 0.95)) * res])
           for r, c in (free[i], free[j])]
    return grid, cost, pts[0], pts[1], (tuple(free[i]), tuple(free[j]))


@pytest.mark.parametrize("connectivity", [4, 8, 16])
def test_edge_weights_equal_objective_of_each_segment(connectivity):
    for seed in range(3):
        grid, cost, *_ = _random_problem(seed, (7, 8))
        ref = _reference_graph(cost, grid, 2.5, connectivity)
        m = grid_graph(cost, grid, cost_weight=2.5, connectivity=connectivity).tocoo()
        w = grid.shape[1]
        ours = {((u // w, u % w), (v // w, v % w)): x for u, v, x in zip(m.row, m.col, m.data, strict=False)}
        assert set(ours) == set(ref.edges)
        for e, x in ours.items():
            assert x == pytest.approx(ref.edges[e]["weight"], rel=1e-12)


@pytest.mark.parametrize("connectivity", [4, 8, 16])
def test_optimal_against_brute_force_graph(connectivity):
    """networkx's Dijkstra on the edge-by-edge reference graph gives the same optimum."""
    checked = 0
    for seed in range(12):
        grid, cost, s, g, (cs, cg) = _random_problem(seed)
        w = 3.0
        res = plan_grid(cost, grid, s, g, cost_weight=w, connectivity=connectivity)
        ref = _reference_graph(cost, grid, w, connectivity)
        try:
            inner = nx.dijkstra_path_length(ref, cs, cg)
        except (nx.NetworkXNoPath, nx.NodeNotFound):
            assert not res.success and res.objective == math.inf
            continue
        best = (objective(np.stack([s, _centre(grid, *cs)]), cost, grid, w) + inner
                + objective(np.stack([_centre(grid, *cg), g]), cost, grid, w))
        assert res.success
        assert res.objective == pytest.approx(best, rel=1e-9)
        checked += 1
    assert checked >= 6


def test_objective_is_objective_of_path_and_endpoints_exact():
    grid, cost, s, g, _ = _random_problem(5, (20, 30))
    cost[np.isinf(cost)] = 0.5
    res = plan_grid(torch.as_tensor(cost), grid, torch.as_tensor(s), g)
    assert res.success
    assert res.objective == objective(res.path, cost, grid)
    assert res.length_m == pytest.approx(np.linalg.norm(np.diff(res.path, axis=0), axis=1).sum())
    assert res.path.dtype == np.float64 and res.path.shape[1] == 2
    assert np.array_equal(res.path[0], s) and np.array_equal(res.path[-1], g)
    # the points between are cell centres
    inner = res.path[1:-1]
    frac = (inner - np.array(grid.origin)) / grid.resolution - 0.5
    assert np.allclose(frac, np.round(frac), atol=1e-9)
    assert res.seconds > 0


@pytest.mark.parametrize("angle_deg", [0.0, 13.28, 22.5, 30.0, 45.0, 60.0, 77.0])
def test_free_map_is_nearly_straight(angle_deg):
    """On a free map the length exceeds the straight line by at most the metric bias of the
    move set (goal on a cell centre); off-centre end points add their own short segments."""
    grid = Grid((0.0, 0.0), (60, 60), 0.1)
    cost = np.zeros(grid.shape)
    a = math.radians(angle_deg)
    s = _centre(grid, 5, 5)
    g = _centre(grid, 5 + round(50 * math.sin(a)), 5 + round(50 * math.cos(a)))
    straight = float(np.linalg.norm(g - s))
    res = plan_grid(cost, grid, s, g)
    assert res.success
    assert straight - 1e-9 <= res.objective <= 1.03 * straight
    for conn in (4, 8, 16):
        r = plan_grid(cost, grid, s, g, connectivity=conn)
        assert straight - 1e-9 <= r.length_m <= METRIC_BIAS[conn] * straight + 1e-9
    # exact start and goal inside their cells: at most half a cell diagonal more at each end
    off = plan_grid(cost, grid, s + [0.03, -0.04], g + [-0.02, 0.045])
    assert off.length_m <= 1.03 * straight + 2 * 0.1 / math.sqrt(2)


def test_wall_with_gap_goes_through_gap():
    grid = Grid((0.0, 0.0), (40, 40), 0.1)
    cost = np.zeros(grid.shape)
    cost[:, 20] = np.inf
    cost[30:33, 20] = 0.0  # gap at y in [3.0, 3.3)
    res = plan_grid(cost, grid, (0.55, 0.55), (3.55, 0.55))
    assert res.success and math.isfinite(res.objective)
    # dense samples of the path never land in a lethal cell
    t = np.linspace(0, 1, 200)[:, None]
    dense = np.concatenate([a + t * (b - a) for a, b in zip(res.path[:-1], res.path[1:], strict=False)])
    assert np.isfinite(cost_at(cost, grid, dense)).all()
    at_wall = dense[(dense[:, 0] >= 2.0) & (dense[:, 0] < 2.1)]
    assert len(at_wall) and (at_wall[:, 1] >= 3.0).all() and (at_wall[:, 1] < 3.3).all()


def test_no_corner_cutting_between_lethal_cells():
    grid = Grid((0.0, 0.0), (2, 2), 1.0)
    cost = np.array([[0.0, np.inf], [np.inf, 0.0]])
    res = plan_grid(cost, grid, (0.5, 0.5), (1.5, 1.5), connectivity=8)
    assert not res.success  # the diagonal would touch both lethal cells at their corner


def test_cost_blob_avoided_or_crossed():
    grid = Grid((0.0, 0.0), (40, 80), 0.1)
    xs = (np.arange(80) + 0.5) * 0.1
    ys = (np.arange(40) + 0.5) * 0.1
    cost = np.exp(-((xs[None] - 4.0) ** 2 + (ys[:, None] - 2.0) ** 2) / (2 * 0.5**2))
    s, g = (0.55, 2.05), (7.55, 2.05)
    avoid = plan_grid(cost, grid, s, g, cost_weight=20.0)
    cross = plan_grid(cost, grid, s, g, cost_weight=0.0)
    d_avoid = np.linalg.norm(avoid.path - [4.0, 2.0], axis=1).min()
    d_cross = np.linalg.norm(cross.path - [4.0, 2.0], axis=1).min()
    assert d_avoid > 1.0 and d_cross < 0.1
    assert cross.length_m == pytest.approx(7.0)
    assert avoid.length_m > cross.length_m
    # each is optimal under its own weight
    assert objective(avoid.path, cost, grid, 20.0) < objective(cross.path, cost, grid, 20.0)
    assert objective(cross.path, cost, grid, 0.0) <= objective(avoid.path, cost, grid, 0.0)


def test_unreachable_and_lethal_endpoints():
    grid = Grid((0.0, 0.0), (20, 20), 0.1)
    cost = np.zeros(grid.shape)
    cost[:, 10] = np.inf
    res = plan_grid(cost, grid, (0.25, 0.25), (1.75, 0.25))
    assert not res.success and res.objective == math.inf and res.length_m == math.inf
    assert res.path.shape == (0, 2)
    assert not plan_grid(cost, grid, (1.05, 0.25), (0.25, 0.25)).success


def test_same_cell_is_direct_segment():
    grid = Grid((0.0, 0.0), (5, 5), 1.0)
    cost = np.full(grid.shape, 0.5)
    res = plan_grid(cost, grid, (2.1, 2.2), (2.8, 2.9))
    assert res.success and res.path.shape == (2, 2)
    assert res.objective == pytest.approx(math.hypot(0.7, 0.7) * (1 + 4.0 * 0.5))


def test_start_on_a_centre_gives_no_duplicate_point():
    grid = Grid((0.0, 0.0), (10, 10), 0.1)
    res = plan_grid(np.zeros(grid.shape), grid, _centre(grid, 1, 1), _centre(grid, 1, 8))
    assert len(res.path) == 8 and res.length_m == pytest.approx(0.7)


@pytest.mark.parametrize("shape", [(1, 6), (2, 6), (6, 1), (1, 1)])
def test_thin_grids(shape):
    grid = Grid((0.0, 0.0), shape, 0.5)
    h, w = shape
    res = plan_grid(np.zeros(shape), grid, (0.1, 0.1), (w * 0.5 - 0.1, h * 0.5 - 0.1))
    assert res.success
    assert res.length_m == pytest.approx(math.hypot(w * 0.5 - 0.2, h * 0.5 - 0.2), rel=0.05)


def test_sizes_run_fast():
    rng = np.random.default_rng(0)
    grid = Grid((0.0, 0.0), (160, 200), 0.05)
    cost = rng.random(grid.shape) * 0.3
    t = time.perf_counter()
    res = plan_grid(cost, grid, (0.7, 0.7), (9.3, 7.3))
    assert res.success and time.perf_counter() - t < 3.0  # about 0.04 s on 2 cores


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"cost": np.zeros((3, 3))}, "shape"),
        ({"cost": np.full((10, 10), np.nan)}, "NaN"),
        ({"cost": -np.ones((10, 10))}, ">= 0"),
        ({"grid": (0, 0)}, "grid"),
        ({"start": (5.0, 0.5)}, "outside"),
        ({"goal": (0.5, -0.01)}, "outside"),
        ({"start": (0.5,)}, "start"),
        ({"start": (np.nan, 0.5)}, "start"),
        ({"goal": "ab"}, "goal"),
        ({"cost_weight": -1.0}, "cost_weight"),
        ({"cost_weight": math.nan}, "cost_weight"),
        ({"cost_weight": True}, "cost_weight"),
        ({"connectivity": 6}, "connectivity"),
        ({"connectivity": True}, "connectivity"),
    ],
)
def test_bad_inputs(kwargs, match):
    args = {"cost": np.zeros((10, 10)), "grid": Grid((0.0, 0.0), (10, 10), 0.1), "start": (0.15, 0.15),
            "goal": (0.85, 0.85)}
    args.update(kwargs)
    with pytest.raises(InvalidInputError, match=match):
        plan_grid(args.pop("cost"), args.pop("grid"), args.pop("start"), args.pop("goal"), **args)


def _window_problem(seed: int):
    """Maps that stress the windowed search: free space (every cell ties with its mirror image),
    costs quantised to a few levels (more ties), blobs, a wall whose gap lies far off the
    straight line (the first window misses it: a second pass), a sealed wall (no path)."""
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(8, 40)), int(rng.integers(8, 48)))
    grid = Grid((float(rng.uniform(-2, 2)), float(rng.uniform(-2, 2))), shape, float(rng.choice([0.05, 0.1, 0.25])))
    kind = seed % 5
    h, w = shape
    cost = np.zeros(shape)
    if kind == 1:
        cost = rng.integers(0, 3, shape) * 0.25
    elif kind == 2:
        rr, cc = np.mgrid[0:h, 0:w]
        for _ in range(3):
            r0, c0 = rng.uniform(0, h), rng.uniform(0, w)
            cost += np.exp(-((rr - r0) ** 2 + (cc - c0) ** 2) / rng.uniform(4, 40))
    elif kind in (3, 4):
        col = w // 2
        cost[:, col] = np.inf
        if kind == 3:
            gap = int(rng.choice([0, h - 2]))  # near the top or the bottom edge
            cost[gap:gap + 2, col] = 0.0
    cost[rng.random(shape) < 0.05] = np.inf
    x0, y0 = grid.origin
    res = grid.resolution
    left, right = (0, max(1, w // 2 - 1)), (min(w - 1, w // 2 + 1), w)
    pts = []
    for lo, hi in (left, right):
        r, c = int(rng.integers(0, h)), int(rng.integers(lo, hi))
        on_centre = rng.random() < 0.3
        u, v = (0.5, 0.5) if on_centre else rng.uniform(0.02, 0.98, 2)
        pts.append(np.array([x0 + (c + u) * res, y0 + (r + v) * res]))
    return grid, cost, pts[0], pts[1]


@pytest.mark.parametrize("connectivity", [4, 8, 16])
@pytest.mark.parametrize("seed", range(20))
def test_windowed_search_returns_plan_grids_path_exactly(seed, connectivity):
    """plan_grid_window finds plan_grid's path node for node (ties broken the same way), from
    the map's values in the boxes it asks for, whatever the map: free, tied, blobs, a far gap,
    no path."""
    from torchprox.planning.grid_planner import plan_grid_window

    grid, cost, s, g = _window_problem(seed)
    w = float(np.random.default_rng(seed).choice([0.0, 4.0]))
    asked = []

    def box(r0, r1, c0, c1):
        asked.append((r1 - r0) * (c1 - c0))
        return cost[r0:r1, c0:c1].copy()

    ref = plan_grid(cost, grid, s, g, cost_weight=w, connectivity=connectivity)
    path, ok = plan_grid_window(box, grid, s, g, cost_weight=w, connectivity=connectivity)
    assert ok == ref.success
    assert np.array_equal(path, ref.path)  # bit for bit, so the length and objective are too
    assert len(asked) <= 3


def test_windowed_search_reads_a_small_part_of_a_large_map():
    from torchprox.planning.grid_planner import plan_grid_window

    grid = Grid((0.0, 0.0), (160, 200), 0.05)
    cost = np.zeros(grid.shape)
    asked = []

    def box(r0, r1, c0, c1):
        asked.append((r1 - r0) * (c1 - c0))
        return cost[r0:r1, c0:c1]

    path, ok = plan_grid_window(box, grid, (2.0, 2.0), (4.0, 2.5))
    assert ok and np.array_equal(path, plan_grid(cost, grid, (2.0, 2.0), (4.0, 2.5)).path)
    assert len(asked) == 1 and asked[0] < grid.shape[0] * grid.shape[1] / 8  # one box, an eighth of the map
