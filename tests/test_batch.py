"""Batched T-RRT (torchprox.planning.batch): the same plans as the scalar loop, many at a time."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from torchprox.costmap import Grid
from torchprox.errors import InvalidInputError
from torchprox.planning import TRRTConfig, plan_trrt, plan_trrt_batch
from torchprox.planning.batch import _BatchSegments
from torchprox.planning.trrt import Segments

ROOM = Grid((0.0, 0.0), (100, 100), 0.1)  # 10 m x 10 m


def bump(x: float, y: float, sigma: float, peak: float) -> np.ndarray:
    xs = (np.arange(100) + 0.5) * 0.1
    xx, yy = np.meshgrid(xs, xs)
    return peak * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * sigma**2))


def scenes(n: int, seed: int = 0) -> np.ndarray:
    """``n`` maps: two people each and a lethal wall with a gap whose side varies."""
    rng = np.random.default_rng(seed)
    maps = []
    for i in range(n):
        m = bump(*rng.uniform(3, 7, 2), 0.8, 0.9) + bump(*rng.uniform(2, 8, 2), 0.5, 1.0)
        if i % 2:
            m[30:33, 0:70] = np.inf
        else:
            m[60:63, 30:100] = np.inf
        maps.append(m)
    return np.stack(maps)


def assert_same(a, b) -> None:
    assert a.success == b.success and a.iterations == b.iterations and a.tree_size == b.tree_size
    np.testing.assert_array_equal(a.tree_nodes, b.tree_nodes)
    np.testing.assert_array_equal(a.tree_parents, b.tree_parents)
    np.testing.assert_array_equal(a.tree_costs, b.tree_costs)
    np.testing.assert_array_equal(a.raw_path, b.raw_path)
    np.testing.assert_array_equal(a.path, b.path)
    assert a.n_refine == b.n_refine
    assert a.temperature_final == b.temperature_final and a.temperature_min == b.temperature_min
    assert a.objective == b.objective or (math.isinf(a.objective) and math.isinf(b.objective))


@pytest.mark.parametrize("cfg", [TRRTConfig(), TRRTConfig(cost_per_metre=True, smooth=False),
                                 TRRTConfig(restarts=2, perturb_iterations=300, max_iterations=6000),
                                 TRRTConfig(rho=0.0, goal_bias=0.0, temperature=0.1, c_max=0.5, max_iterations=4000),
                                 TRRTConfig(temperature_rule="self-tuning"),
                                 TRRTConfig(temperature_rule="self-tuning", cost_per_metre=True, smooth=False)])
def test_each_plan_is_the_scalar_plan_bit_for_bit(cfg):
    maps = scenes(6)
    starts = np.array([[1.0, 1.0], [1.0, 9.0], [9.0, 1.0], [1.0, 1.0], [2.0, 5.0], [5.0, 0.5]])
    goals = np.array([[9.0, 9.0], [9.0, 1.0], [1.0, 9.0], [9.0, 9.5], [8.0, 5.0], [5.0, 9.5]])
    seeds = [3, 1, 4, 1, 5, 9]
    goals_ok = [i for i in range(6) if maps[i][int(goals[i, 1] / 0.1), int(goals[i, 0] / 0.1)] <= cfg.c_max]
    maps, starts, goals, seeds = maps[goals_ok], starts[goals_ok], goals[goals_ok], [seeds[i] for i in goals_ok]
    out = plan_trrt_batch(maps, ROOM, starts, goals, config=cfg, seeds=seeds)
    assert len(out) == len(maps) >= 4
    for b, r in enumerate(out):
        assert_same(r, plan_trrt(maps[b], ROOM, starts[b], goals[b], config=cfg, seed=seeds[b]))
        assert r.seconds > 0


def test_failures_and_torch_inputs_and_shared_points():
    maps = scenes(3)
    maps[1][:, 50] = np.inf  # a wall across the room: unreachable
    cfg = TRRTConfig(max_iterations=1500)
    out = plan_trrt_batch(torch.from_numpy(maps), ROOM, torch.tensor([1.0, 1.0]), (9.0, 9.0), config=cfg)
    assert not out[1].success and out[1].iterations == 1500 and len(out[1].path) == 0
    assert math.isinf(out[1].objective)
    for b, r in enumerate(out):
        assert_same(r, plan_trrt(maps[b], ROOM, (1.0, 1.0), (9.0, 9.0), config=cfg, seed=b))


def test_start_within_tolerance_of_goal_needs_no_sampling():
    out = plan_trrt_batch(np.zeros((2, 100, 100)), ROOM, [[5.0, 5.0], [1.0, 1.0]], [[5.1, 5.0], [9.0, 9.0]])
    assert out[0].iterations == 0 and out[0].tree_size == 2 and out[1].iterations > 0


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.floats(-0.3, 10.3), min_size=4, max_size=4), st.integers(0, 10**6))
def test_vectorised_segment_check_is_the_scalar_one(xy, seed):
    """Including segments on grid lines, through corners, and leaving the grid."""
    cost = np.random.default_rng(seed).random((100, 100))
    cost[np.random.default_rng(seed + 1).random((100, 100)) < 0.1] = np.inf
    p = np.array(xy[:2])
    q = p + np.clip(np.array(xy[2:]) - p, -0.25, 0.25)  # a tree edge is at most one step long
    q = np.round(q, 1) if seed % 3 == 0 else q  # on grid lines
    scalar = Segments(cost, ROOM).max_cost(p, q)
    batch = _BatchSegments(cost[None], ROOM, 0.5).max_cost(np.zeros(1, dtype=np.int64), p[None], q[None])[0]
    assert batch == scalar


def test_bad_batches_name_the_problem():
    maps = np.zeros((2, 100, 100))
    with pytest.raises(InvalidInputError, match="shape \\(B, H, W\\)"):
        plan_trrt_batch(np.zeros((100, 100)), ROOM, (1, 1), (9, 9))
    with pytest.raises(InvalidInputError, match="at least one"):
        plan_trrt_batch([], ROOM, (1, 1), (9, 9))
    with pytest.raises(InvalidInputError, match="one seed per map"):
        plan_trrt_batch(maps, ROOM, (1, 1), (9, 9), seeds=[0])
    with pytest.raises(InvalidInputError, match=r"seeds\[1\]"):
        plan_trrt_batch(maps, ROOM, (1, 1), (9, 9), seeds=[0, -1])
    with pytest.raises(InvalidInputError, match="starts must have shape"):
        plan_trrt_batch(maps, ROOM, np.zeros((3, 2)), (9, 9))
    with pytest.raises(InvalidInputError, match=r"goals\[1\].*outside"):
        plan_trrt_batch(maps, ROOM, (1, 1), [[9, 9], [11, 9]])
    hot = maps.copy()
    hot[1, 90, 90] = 0.99
    with pytest.raises(InvalidInputError, match=r"goals\[1\].*c_max"):
        plan_trrt_batch(hot, ROOM, (1, 1), (9.05, 9.05))
    nan = maps.copy()
    nan[0, 0, 0] = np.nan
    with pytest.raises(InvalidInputError, match="NaN"):
        plan_trrt_batch(nan, ROOM, (1, 1), (9, 9))
    with pytest.raises(InvalidInputError, match="config"):
        plan_trrt_batch(maps, ROOM, (1, 1), (9, 9), config={"step": 0.1})
    with pytest.raises(InvalidInputError, match="grid"):
        plan_trrt_batch(maps, (0, 0, 0.1), (1, 1), (9, 9))
