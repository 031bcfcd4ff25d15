"""T-RRT (thesis §2.4, Algorithms 1-3, decision 11): torchprox.planning.trrt."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from torchprox.costmap import Grid
from torchprox.errors import InvalidInputError
from torchprox.planning.objective import cost_at, objective, path_cost_integral, path_length
from torchprox.planning.trrt import Segments, TRRTConfig, TRRTResult, plan_trrt

ROOM = Grid((0.0, 0.0), (100, 100), 0.1)  # 10 m x 10 m


def centres(grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    h, w = grid.shape
    xs = grid.origin[0] + (np.arange(w) + 0.5) * grid.resolution
    ys = grid.origin[1] + (np.arange(h) + 0.5) * grid.resolution
    return np.meshgrid(xs, ys)


def gaussian(grid: Grid, x: float, y: float, sigma: float, peak: float = 1.0) -> np.ndarray:
    xx, yy = centres(grid)
    return peak * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * sigma**2))


def dense_costs(path: np.ndarray, cost: np.ndarray, grid: Grid, spacing: float) -> np.ndarray:
    """Costs at points every ``spacing`` metres along every segment of ``path``."""
    pts = [path[:1]]
    for a, b in itertools.pairwise(path):
        k = max(1, math.ceil(np.linalg.norm(b - a) / spacing))
        s = np.linspace(0.0, 1.0, k + 1)[1:, None]
        pts.append(a + s * (b - a))
    return cost_at(cost, grid, np.concatenate(pts))


def check_tree(r: TRRTResult, cfg: TRRTConfig) -> None:
    """Structure every result shares: parents precede children, edges <= step, refinement count."""
    n = r.tree_size
    assert r.tree_nodes.shape == (n, 2) and r.tree_parents.shape == (n,) and r.tree_costs.shape == (n,)
    assert r.tree_parents[0] == -1 and (r.tree_parents[1:] >= 0).all()
    assert (r.tree_parents[1:] < np.arange(1, n)).all()
    edges = np.linalg.norm(r.tree_nodes[1:] - r.tree_nodes[r.tree_parents[1:]], axis=1)
    body = edges[:-1] if r.success and n > 1 else edges  # the goal edge may be up to the tolerance
    assert (body <= cfg.step + 1e-9).all()
    assert int((body < cfg.step - 1e-9).sum()) == r.n_refine
    assert r.n_refine <= cfg.rho * n + 1  # Algorithm 3 lets one refinement node past the ratio at most
    assert r.iterations <= cfg.max_iterations


# ---------------------------------------------------------------------------------------- empty room


def test_empty_room_reaches_goal_straight():
    cost = np.zeros(ROOM.shape)
    start, goal = (1.0, 1.5), (8.5, 9.0)
    cfg = TRRTConfig()
    r = plan_trrt(cost, ROOM, start, goal, config=cfg)
    assert r.success
    assert r.path.dtype == np.float64 and r.path.shape[1] == 2
    np.testing.assert_array_equal(r.path[0], start)
    np.testing.assert_array_equal(r.path[-1], goal)
    np.testing.assert_array_equal(r.raw_path[0], start)
    np.testing.assert_array_equal(r.raw_path[-1], goal)
    straight = math.dist(start, goal)
    assert r.length_m <= 1.1 * straight
    assert r.length_m == pytest.approx(path_length(r.path))
    assert r.objective == pytest.approx(objective(r.path, cost, ROOM, cfg.cost_weight))
    assert path_length(r.raw_path) >= r.length_m - 1e-9
    assert 1 <= r.iterations <= cfg.max_iterations and r.seconds > 0
    assert r.temperature_final == cfg.temperature  # no uphill move on a flat map
    check_tree(r, cfg)
    assert "TRRTResult(" in repr(r)


def test_same_seed_same_plan_different_seed_different_tree():
    cost = np.zeros(ROOM.shape)
    a = plan_trrt(cost, ROOM, (1, 1), (9, 9), seed=3)
    b = plan_trrt(cost, ROOM, (1, 1), (9, 9), seed=3)
    c = plan_trrt(cost, ROOM, (1, 1), (9, 9), seed=4)
    np.testing.assert_array_equal(a.path, b.path)
    np.testing.assert_array_equal(a.tree_nodes, b.tree_nodes)
    assert a.iterations == b.iterations
    assert a.tree_nodes.shape != c.tree_nodes.shape or not np.array_equal(a.tree_nodes, c.tree_nodes)
    g1 = plan_trrt(cost, ROOM, (1, 1), (9, 9), seed=np.random.default_rng(7))
    g2 = plan_trrt(cost, ROOM, (1, 1), (9, 9), seed=np.random.default_rng(7))
    np.testing.assert_array_equal(g1.tree_nodes, g2.tree_nodes)
    assert plan_trrt(cost, ROOM, (1, 1), (9, 9), seed=None).success


def test_torch_inputs_match_numpy():
    cost = np.zeros(ROOM.shape)
    cost[:, 50] = np.inf
    cost[70:80, 50] = 0.0
    a = plan_trrt(cost, ROOM, (2.0, 2.0), (8.0, 2.0))
    b = plan_trrt(torch.from_numpy(cost).float(), ROOM, torch.tensor([2.0, 2.0]), torch.tensor([8.0, 2.0]))
    assert a.success
    np.testing.assert_array_equal(a.path, b.path)


def test_start_next_to_goal_needs_no_sampling():
    r = plan_trrt(np.zeros(ROOM.shape), ROOM, (5.0, 5.0), (5.1, 5.05))
    assert r.success and r.iterations == 0 and r.tree_size == 2
    np.testing.assert_array_equal(r.path, [[5.0, 5.0], [5.1, 5.05]])


# ----------------------------------------------------------------------------------------- obstacles


def test_wall_with_gap_never_crosses_lethal_cells():
    cost = np.zeros(ROOM.shape)
    cost[:, 48:52] = np.inf  # wall x in [4.8, 5.2)
    cost[60:70, 48:52] = 0.0  # gap y in [6, 7)
    cfg = TRRTConfig()
    r = plan_trrt(cost, ROOM, (2.0, 2.0), (8.0, 2.0), config=cfg)
    assert r.success and math.isfinite(r.objective)
    for path in (r.path, r.raw_path):
        assert np.isfinite(dense_costs(path, cost, ROOM, ROOM.resolution / 20)).all()
    # it went through the gap
    xs = np.linspace(0, 1, 2001)[:, None]
    crossing = [a + xs * (b - a) for a, b in zip(r.path[:-1], r.path[1:], strict=True)]
    pts = np.concatenate(crossing)
    at_wall = pts[np.abs(pts[:, 0] - 5.0) < 0.15]
    assert len(at_wall) and ((at_wall[:, 1] >= 6.0) & (at_wall[:, 1] < 7.0)).all()
    check_tree(r, cfg)


def test_unreachable_goal_fails_cleanly():
    cost = np.zeros(ROOM.shape)
    xx, yy = centres(ROOM)
    ring = np.abs(np.hypot(xx - 8.0, yy - 8.0) - 1.0) < 0.3
    cost[ring] = np.inf
    cfg = TRRTConfig(max_iterations=2000)
    r = plan_trrt(cost, ROOM, (2.0, 2.0), (8.0, 8.0), config=cfg)
    assert not r.success
    assert r.objective == math.inf and r.length_m == math.inf
    assert r.path.shape == (0, 2) and r.raw_path.shape == (0, 2)
    assert r.iterations == cfg.max_iterations
    assert np.isfinite(r.tree_costs).all()
    assert (np.hypot(r.tree_nodes[:, 0] - 8.0, r.tree_nodes[:, 1] - 8.0) > 1.0).all()
    check_tree(r, cfg)


def test_segment_check_is_exact_on_cell_corners():
    grid = Grid((0.0, 0.0), (4, 4), 1.0)
    cost = np.zeros(grid.shape)
    cost[2, 2] = np.inf  # cell x in [2, 3), y in [2, 3)
    seg = Segments(cost, grid)
    # the line x + y = 4 + e clips the lethal cell's lower-left corner (2, 2) when e > 0
    for e, expected in ((1e-6, math.inf), (1e-9, math.inf), (-1e-6, 0.0)):
        assert seg.max_cost(np.array([1.5, 2.5 + e]), np.array([2.5 + e, 1.5])) == expected
    assert seg.max_cost(np.array([0.5, 0.5]), np.array([3.5, 0.5])) == 0.0
    assert seg.max_cost(np.array([0.5, 0.5]), np.array([5.0, 0.5])) == math.inf  # leaves the grid


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_segment_check_never_misses_what_dense_sampling_sees(s):
    rng = np.random.default_rng(s)
    grid = Grid((-1.0, 2.0), (12, 15), 0.2)
    cost = rng.random(grid.shape)
    cost[rng.random(grid.shape) < 0.2] = np.inf
    seg = Segments(cost, grid)
    x_min, x_max, y_min, y_max = grid.extent
    p = np.array([rng.uniform(x_min, x_max), rng.uniform(y_min, y_max)])
    q = np.array([rng.uniform(x_min, x_max), rng.uniform(y_min, y_max)])
    exact = seg.max_cost(p, q)
    dense = dense_costs(np.stack([p, q]), cost, grid, grid.resolution / 50).max()
    assert exact >= dense
    assert exact == pytest.approx(dense) or exact == math.inf


# ------------------------------------------------------------------------------------ cost avoidance


def test_goes_around_a_person():
    cost = gaussian(ROOM, 5.0, 5.0, 0.8)
    start, goal = (1.0, 5.0), (9.0, 5.0)
    cfg = TRRTConfig()
    r = plan_trrt(cost, ROOM, start, goal, config=cfg)
    assert r.success
    straight = path_cost_integral(np.array([start, goal]), cost, ROOM)
    assert straight == pytest.approx(0.8 * math.sqrt(2 * math.pi), rel=0.05)
    assert path_cost_integral(r.path, cost, ROOM) < 0.25 * straight
    assert r.objective < objective(np.array([start, goal]), cost, ROOM, cfg.cost_weight)
    assert (r.tree_costs <= cfg.c_max).all()
    check_tree(r, cfg)


def test_decision_11_no_node_above_c_max():
    """A finite band costing 1.0 > c_max: parents (cost 0) are below c_max, candidates inside are
    above. At T = 10 the uphill test itself would accept them (exp(-0.1) = 0.9); Algorithm 2 as
    printed (testing the parent's c_i) would let the tree in; decision 11 keeps it out."""
    cost = np.zeros(ROOM.shape)
    cost[:, 40:60] = 1.0  # band x in [4, 6)
    cost[80:90, 40:60] = 0.0  # a free passage y in [8, 9)
    cfg = TRRTConfig(temperature=10.0, c_max=0.95)
    r = plan_trrt(cost, ROOM, (2.0, 2.0), (8.0, 2.0), config=cfg)
    assert r.success
    assert (r.tree_costs <= cfg.c_max).all()
    assert (cost_at(cost, ROOM, r.tree_nodes) <= cfg.c_max).all()
    # candidates into the band were certainly proposed: the tree lies along its edge
    assert ((r.tree_nodes[:, 0] > 4.0 - cfg.step) & (r.tree_nodes[:, 0] < 4.0) & (r.tree_nodes[:, 1] < 8.0)).any()
    # no tree edge cuts a corner of the band, and the smoothed path does not cut through it either
    for k in range(1, r.tree_size):
        edge = r.tree_nodes[[r.tree_parents[k], k]]
        assert (dense_costs(edge, cost, ROOM, ROOM.resolution / 10) <= cfg.c_max).all()
    assert (dense_costs(r.path, cost, ROOM, ROOM.resolution / 10) <= cfg.c_max).all()
    # without the cap the band is crossable
    free = plan_trrt(cost, ROOM, (2.0, 2.0), (8.0, 2.0), config=TRRTConfig(temperature=10.0, c_max=math.inf))
    assert free.success and (free.tree_costs > 0.95).any()


def test_start_above_c_max_can_be_left():
    cost = gaussian(ROOM, 2.0, 5.0, 0.6)
    cfg = TRRTConfig()
    r = plan_trrt(cost, ROOM, (2.0, 5.0), (8.0, 5.0), config=cfg)
    assert r.tree_costs[0] > cfg.c_max  # the robot stands where a person's cost peaks
    assert r.success and (r.tree_costs[1:] <= cfg.c_max).all()


def test_goal_edge_never_crosses_a_lethal_cell_even_without_c_max():
    """The goal is 0.2 m away, within the tolerance, behind a one-cell lethal wall: the straight
    connection must be refused also when c_max is inf (inf > inf is False)."""
    cost = np.zeros(ROOM.shape)
    cost[51, 20:80] = np.inf  # y in [5.1, 5.2)
    for cfg in (TRRTConfig(c_max=math.inf), TRRTConfig()):
        r = plan_trrt(cost, ROOM, (5.0, 5.05), (5.0, 5.25), config=cfg)
        assert r.success and r.iterations > 0 and r.length_m > 2.0
        assert np.isfinite(dense_costs(r.path, cost, ROOM, ROOM.resolution / 10)).all()


def test_goal_above_c_max_is_refused():
    cost = np.zeros(ROOM.shape)
    cost[80, 80] = 0.99
    with pytest.raises(InvalidInputError, match="goal.*c_max"):
        plan_trrt(cost, ROOM, (1.0, 1.0), (8.05, 8.05))


@pytest.mark.parametrize("kw", [{"temperature": 1e-3, "temperature_floor": 1e-4},
                                {"temperature": 1e-6, "temperature_floor": 1e-6},
                                {"temperature": 1e-3, "temperature_floor": 1e-9, "alpha": 1e6}])
def test_temperature_floor_holds_on_uphill_slopes(kw):
    xx, yy = centres(ROOM)
    # every step towards the goal is uphill, with ripples all over; the slopes are gentle (like a
    # Gaussian's tail), so accepted uphill moves keep dividing T by alpha
    cost = 1e-5 * (xx + 1 + np.sin(2 * np.pi * xx) * np.sin(2 * np.pi * yy))
    cfg = TRRTConfig(max_iterations=6000, **kw)
    r = plan_trrt(cost, ROOM, (0.5, 5.0), (9.5, 5.0), config=cfg)
    assert r.temperature_min == cfg.temperature_floor  # the clamp was reached...
    assert r.temperature_final >= cfg.temperature_floor  # ...and never undercut
    assert r.iterations <= cfg.max_iterations
    assert r.success
    check_tree(r, cfg)


def test_cost_per_metre_variant_runs():
    cost = gaussian(ROOM, 5.0, 5.0, 0.8)
    cfg = TRRTConfig(cost_per_metre=True)
    r = plan_trrt(cost, ROOM, (1.0, 5.0), (9.0, 5.0), config=cfg)
    assert r.success and (r.tree_costs <= cfg.c_max).all()


@pytest.mark.parametrize("rho", [0.0, 0.3, 1.0])
def test_refinement_ratio_bounds_refinement_nodes(rho):
    cost = gaussian(ROOM, 5.0, 5.0, 0.8)
    cfg = TRRTConfig(rho=rho, max_iterations=1500)
    r = plan_trrt(cost, ROOM, (1.0, 5.0), (9.0, 5.0), config=cfg)
    check_tree(r, cfg)
    if rho == 0.0:
        assert r.n_refine <= 1


def test_no_smoothing_returns_the_tree_path():
    r = plan_trrt(np.zeros(ROOM.shape), ROOM, (1, 1), (9, 9), config=TRRTConfig(smooth=False))
    np.testing.assert_array_equal(r.path, r.raw_path)


def test_perturbation_bends_the_path_around_a_person_toward_the_grid_optimum():
    """Shortcuts alone leave a straight chord through the person's tail (a fixed point of them);
    the perturbation pass (Mainprice et al. 2011) bends it around, to within 5 % of the grid-optimal
    planner on the same map and objective, and never makes a plan worse."""
    from torchprox.planning.grid_planner import plan_grid

    cost = gaussian(ROOM, 5.0, 4.7, 0.8, 0.9)
    best = plan_grid(cost, ROOM, (1, 5), (9, 5)).objective
    for seed in range(5):
        chord = plan_trrt(cost, ROOM, (1, 5), (9, 5), config=TRRTConfig(perturb_iterations=0), seed=seed)
        bent = plan_trrt(cost, ROOM, (1, 5), (9, 5), seed=seed)
        np.testing.assert_array_equal(chord.raw_path, bent.raw_path)  # same tree: smoothing draws later
        assert chord.objective > 1.15 * best
        assert bent.objective <= 1.05 * best
        assert bent.objective == pytest.approx(objective(bent.path, cost, ROOM))
        assert (dense_costs(bent.path, cost, ROOM, ROOM.resolution / 10) <= TRRTConfig().c_max).all()


# ---------------------------------------------------------------------------------------- properties


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31 - 1))
def test_paths_are_collision_free_and_tree_steps_bounded(s):
    rng = np.random.default_rng(s)
    grid = Grid((-2.0, 1.0), (60, 80), 0.1)  # 8 m x 6 m
    cost = 0.3 * rng.random(grid.shape)
    for _ in range(4):  # a few rectangular obstacles
        r0, c0 = rng.integers(0, 60), rng.integers(0, 80)
        cost[r0:r0 + rng.integers(3, 20), c0:c0 + rng.integers(3, 20)] = np.inf
    free = np.argwhere(np.isfinite(cost))
    a, b = free[rng.choice(len(free), 2, replace=False)]
    start, goal = (np.array([grid.origin[0] + (rc[1] + 0.5) * 0.1, grid.origin[1] + (rc[0] + 0.5) * 0.1])
                   for rc in (a, b))
    cfg = TRRTConfig(max_iterations=3000, step=0.3)
    r = plan_trrt(cost, grid, start, goal, config=cfg, seed=s)
    check_tree(r, cfg)
    assert np.isfinite(r.tree_costs).all()
    if not r.success:
        assert r.path.shape == (0, 2) and r.objective == math.inf
        return
    steps = np.linalg.norm(np.diff(r.raw_path, axis=0), axis=1)
    assert (steps[:-1] <= cfg.step + 1e-9).all() and steps[-1] <= cfg.tolerance + 1e-9
    for path in (r.raw_path, r.path):
        np.testing.assert_array_equal(path[0], start)
        np.testing.assert_array_equal(path[-1], goal)
        assert np.isfinite(dense_costs(path, cost, grid, grid.resolution / 20)).all()
    assert r.objective <= objective(r.raw_path, cost, grid, cfg.cost_weight) + 1e-9


# ---------------------------------------------------------------------------------------- bad inputs


@pytest.mark.parametrize("start, match", [
    ((-0.5, 5.0), "start.*outside the grid"),
    ((5.0, 10.0), "start.*outside the grid"),
    ((float("nan"), 5.0), "start must be finite"),
    ((5.0, math.inf), "start must be finite"),
    ((5.05, 5.05), "start.*lethal"),
    ((1.0, 2.0, 3.0), "start must be two numbers"),
    ("ab", "start must be two numbers"),
])
def test_bad_start(start, match):
    cost = np.zeros(ROOM.shape)
    cost[50, 50] = np.inf
    with pytest.raises(InvalidInputError, match=match):
        plan_trrt(cost, ROOM, start, (9.0, 9.0))
    with pytest.raises(InvalidInputError, match=match.replace("start", "goal")):
        plan_trrt(cost, ROOM, (9.0, 9.0), start)


def test_bad_map_grid_config_seed():
    cost = np.zeros(ROOM.shape)
    with pytest.raises(InvalidInputError, match="shape"):
        plan_trrt(np.zeros((3, 3)), ROOM, (1, 1), (2, 2))
    with pytest.raises(InvalidInputError, match="NaN"):
        plan_trrt(np.full(ROOM.shape, np.nan), ROOM, (1, 1), (2, 2))
    with pytest.raises(InvalidInputError, match="grid"):
        plan_trrt(cost, (0, 0, 1), (1, 1), (2, 2))
    with pytest.raises(InvalidInputError, match="config"):
        plan_trrt(cost, ROOM, (1, 1), (2, 2), config={"step": 1.0})
    for seed in (-1, 1.5, "x", True):
        with pytest.raises(InvalidInputError, match="seed"):
            plan_trrt(cost, ROOM, (1, 1), (2, 2), seed=seed)


@pytest.mark.parametrize("field, value", [
    ("temperature", 0.0), ("temperature", -1.0), ("temperature", math.inf), ("temperature", math.nan),
    ("alpha", 1.0), ("alpha", 0.5), ("alpha", math.inf),
    ("n_fail_max", -1), ("n_fail_max", 2.5), ("n_fail_max", True),
    ("c_max", 0.0), ("c_max", -0.1), ("c_max", math.nan),
    ("step", 0.0), ("step", -0.25), ("step", math.inf),
    ("rho", -0.1), ("rho", 1.5),
    ("goal_bias", 1.0), ("goal_bias", -0.1),
    ("goal_tolerance", 0.0), ("goal_tolerance", math.inf),
    ("max_iterations", 0), ("max_iterations", 10.0),
    ("temperature_floor", 0.0), ("temperature_floor", math.inf),
    ("smooth", 1), ("smoothing_iterations", -1), ("perturb_iterations", 1.5), ("cost_weight", -1.0),
    ("cost_per_metre", "yes"),
    ("temperature", "hot"),
])
def test_bad_config(field, value):
    with pytest.raises(InvalidInputError, match=rf"TRRTConfig\.{field}"):
        TRRTConfig(**{field: value})


def test_temperature_below_floor_is_refused():
    with pytest.raises(InvalidInputError, match="temperature_floor"):
        TRRTConfig(temperature=1e-10, temperature_floor=1e-9)


def test_config_defaults_and_tolerance():
    cfg = TRRTConfig()
    assert cfg.tolerance == cfg.step == 0.25
    assert TRRTConfig(goal_tolerance=0.1).tolerance == 0.1
    assert TRRTConfig(c_max=math.inf).c_max == math.inf
    with pytest.raises(AttributeError):
        cfg.step = 1.0  # frozen


def test_restarts_keep_the_best_of_independent_searches():
    cost = gaussian(ROOM, 5.0, 5.0, 1.0, 0.9)
    cfg = TRRTConfig(restarts=3, perturb_iterations=300)
    best = plan_trrt(cost, ROOM, (1, 1), (9, 9), config=cfg, seed=4)
    from torchprox.planning.trrt import restart_seeds

    one = TRRTConfig(perturb_iterations=300)
    runs = [plan_trrt(cost, ROOM, (1, 1), (9, 9), config=one, seed=s) for s in restart_seeds(4, 3)]
    assert best.objective == min(r.objective for r in runs)
    assert best.iterations == sum(r.iterations for r in runs)
    winner = min(runs, key=lambda r: r.objective)
    np.testing.assert_array_equal(best.path, winner.path)
    with pytest.raises(InvalidInputError, match="restarts"):
        TRRTConfig(restarts=0)


def test_the_self_tuning_temperature_rule_is_ompls():
    """Decision 20: accept an uphill move iff exp(-dc / T) > 0.5, then T / exp(dc / (0.1 range)),
    else T * exp(0.1); a climb under 1e-4 passes untested; a zero cost range leaves T alone."""
    from torchprox.planning.trrt import self_tuning_test

    ok, t = self_tuning_test(0.05, 0.1, 0.0, 0.5)  # exp(-0.5) = 0.61 > 0.5
    assert ok and t == pytest.approx(0.1 / math.exp(0.05 / (0.1 * 0.5)))
    ok, t = self_tuning_test(0.1, 0.1, 0.0, 0.5)  # exp(-1) = 0.37
    assert not ok and t == pytest.approx(0.1 * math.exp(0.1))
    assert self_tuning_test(5e-5, 1e-9, 0.0, 1.0) == (True, 1e-9)
    assert self_tuning_test(0.01, 1.0, 0.3, 0.3) == (True, 1.0)
    with pytest.raises(InvalidInputError, match="temperature_rule"):
        TRRTConfig(temperature_rule="annealing")
    room = Grid(origin=(0.0, 0.0), shape=(100, 100), resolution=0.1)
    hill = np.fromfunction(lambda r, c: 0.6 * np.exp(-(((r - 50) ** 2 + (c - 50) ** 2) / 300.0)), (100, 100))
    res = plan_trrt(hill, room, (1.0, 5.0), (9.0, 5.0), config=TRRTConfig(temperature_rule="self-tuning"), seed=2)
    assert res.success and res.temperature_min >= TRRTConfig().temperature_floor
