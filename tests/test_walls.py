"""decision 16: the room's walls are obstacles. No path, approach pose or reference path puts
the robot's body (a disc of the footprint's circumscribed radius) outside the room or into a box."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import torchprox as tp
from torchprox.planning import inflate_obstacles, plan_trrt_batch
from torchprox.planning.tasks import (
    NO_COLLISION_FREE_PATH,
    START_IN_COLLISION,
    lethal_cells,
    plan_scenario,
    plan_scenario_legs,
    planning_map,
)
from torchprox.robot import RobotModel
from torchprox.scenarios import Scenario

RHO = RobotModel().footprint().circumscribed_radius  # 0.32 m for the shipped robot


def _scene(name, people, start, goal, room, task="cross", obstacles=()):
    return Scenario(name=name, description="", task=task, start=start, goal=goal, room=room,
                    people=torch.tensor(people, dtype=torch.float64).reshape(-1, 7), obstacles=obstacles)


def _clearance(path, scenario: Scenario) -> float:
    """Smallest distance (m) from any point of the polyline (sampled every 5 mm) to the room's
    walls or to an obstacle box (exact geometry, not cells)."""
    p = np.asarray(path, dtype=np.float64)
    pts = np.concatenate([np.linspace(a, b, max(2, int(np.linalg.norm(b - a) / 0.005) + 2))
                          for a, b in itertools.pairwise(p)]) if len(p) > 1 else p
    w, h = scenario.room
    d = np.minimum.reduce([pts[:, 0], w - pts[:, 0], pts[:, 1], h - pts[:, 1]])
    for (x0, y0), (x1, y1) in scenario.obstacles:
        gx = np.maximum.reduce([x0 - pts[:, 0], np.zeros(len(pts)), pts[:, 0] - x1])
        gy = np.maximum.reduce([y0 - pts[:, 1], np.zeros(len(pts)), pts[:, 1] - y1])
        d = np.minimum(d, np.hypot(gx, gy))
    return float(d.min())


def _square_distance_brute(occ: np.ndarray, res: float, walls: bool) -> np.ndarray:
    """(H, W) distance from each cell's square to the nearest occupied square (or the boundary)."""
    h, w = occ.shape
    out = np.full((h, w), np.inf)
    rows, cols = np.nonzero(occ)
    for r in range(h):
        for c in range(w):
            if len(rows):
                gr = np.maximum(np.abs(rows - r) - 1, 0)
                gc = np.maximum(np.abs(cols - c) - 1, 0)
                out[r, c] = np.hypot(gr, gc).min() * res if not occ[r, c] else 0.0
            if walls:
                out[r, c] = min(out[r, c], min(r, c, h - 1 - r, w - 1 - c) * res)
    return out


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 0.45), st.booleans())
def test_inflation_is_the_square_distance(seed, radius, walls):
    rng = np.random.default_rng(seed)
    occ = rng.random((9, 11)) < 0.06
    grid = tp.Grid((0.0, 0.0), (9, 11), 0.1)
    want = occ | (_square_distance_brute(occ, 0.1, walls) < radius - 1e-9)
    np.testing.assert_array_equal(inflate_obstacles(occ, grid, radius, walls=walls), want)


def test_inflation_of_a_lone_cell_and_of_the_walls():
    grid = tp.Grid((0.0, 0.0), (10, 10), 0.1)
    occ = np.zeros((10, 10), dtype=bool)
    occ[5, 5] = True
    assert inflate_obstacles(occ, grid, 0.2, walls=False).sum() == 25  # squares < 0.2 m apart: 5 x 5
    assert inflate_obstacles(occ, grid, 0.0, walls=False).sum() == 1
    ring = inflate_obstacles(np.zeros((10, 10)), grid, 0.15)  # the two outer rings: 0 and 0.1 m from a wall
    assert ring.sum() == 100 - 36 and not ring[2:8, 2:8].any()
    assert not inflate_obstacles(np.zeros((10, 10)), grid, 0.3, walls=False).any()
    with pytest.raises(tp.InvalidInputError, match="radius"):
        inflate_obstacles(occ, grid, -1.0)


def test_covering_occupancy_covers_the_boxes_and_what_lies_beyond_the_room():
    s = _scene("cover", [], (0.5, 0.5), (2.0, 0.5), (2.47, 1.0), obstacles=(((1.03, 0.0), (1.12, 0.5)),))
    occ, cover = s.occupancy(), s.occupancy(cover=True)
    assert cover.shape == (20, 50) and occ.shape == cover.shape
    assert not occ[:, 20].any() and cover[:10, 20:23].all() and not cover[:10, 19].any()  # 1.00-1.15 m
    assert cover[:, 49].all() and not occ[:, 49].any()  # the last column, 2.45-2.50 m, pokes out


def test_corridor_keeps_the_body_off_the_walls():
    s = _scene("corridor", [(5.0, 1.25, 0, 0, 0.0, 0.0, 0.5)], (1.0, 1.25), (9.0, 1.25), (10.0, 2.5))
    for planner in ("grid", "trrt"):
        out = plan_scenario(s, seed=0, planner=planner)
        assert out.success, out.failure_reason
        for path in (out.path, out.optimal_path):
            assert _clearance(path, s) >= RHO - 1e-9, planner  # was 0.025 m (grid), 0.028 m (T-RRT)
    cost = planning_map(s)
    for res in plan_trrt_batch(np.stack([cost, cost]), s.grid(), (1.0, 1.25), (9.0, 1.25), seeds=[1, 2]):
        assert res.success and _clearance(res.path, s) >= RHO - 1e-9 and _clearance(res.raw_path, s) >= RHO - 1e-9


def test_near_wall_people_and_boxes():
    # a person against the bottom wall, one in a corner, and a box between them:
    # the approach poses, the legs and the reference paths keep the body inside and off the box
    s = _scene("near-wall", [(3.0, 0.5, 0, 0, math.pi / 2, 0.0, 0.9), (7.3, 3.6, 0, 0, 2.6, 1.0, 0.2)],
               (1.0, 3.0), None, (8.0, 4.0), task="visit", obstacles=(((5.0, 1.6), (5.4, 4.0)),))
    for planner in ("grid", "trrt"):
        out = plan_scenario(s, seed=0, planner=planner)
        assert out.success, out.failure_reason
        assert len(out.waypoints) == 2
        assert min(_clearance([w], s) for w in out.waypoints) >= RHO - 1e-9
        assert _clearance(out.path, s) >= RHO - 1e-9 and _clearance(out.optimal_path, s) >= RHO - 1e-9
    lethal = lethal_cells(s)
    assert lethal[:7, :].all() and lethal[:, :7].all() and not lethal[7, 7]  # 0.30 m from a wall: lethal


def test_where_no_pose_fits_the_reason_names_the_walls():
    narrow = _scene("narrow", [], (1.0, 0.3), (5.0, 0.3), (6.0, 0.6))  # 0.6 m < 2 x 0.32 m
    out = plan_scenario(narrow, seed=0)
    assert not out.success and out.failure_kind == START_IN_COLLISION
    assert "room's walls" in out.failure_reason and "0.32 m" in out.failure_reason
    # a box leaving 0.5 m to the top wall: the body (0.64 m) cannot pass, the plan says so
    gap = _scene("gap", [], (1.0, 1.0), (5.0, 1.0), (6.0, 2.0), obstacles=(((3.0, 0.0), (3.4, 1.5)),))
    for planner in ("grid", "trrt"):
        out = plan_scenario(gap, seed=0, planner=planner)
        assert not out.success and out.failure_kind == NO_COLLISION_FREE_PATH, (planner, out.failure_reason)


def test_the_gradient_learner_stops_only_where_the_body_fits():
    """Its +75 degree probe of the learning scenario's person 1 (4.6, 1.4) lies 0.23 m from the wall:
    it takes the mirror side there, and the people refuse a stop in the wall."""
    from torchprox.feedback import NOISE_FREE, SimulatedFeedback, SimulatedPeople
    from torchprox.planning.objective import cell_of
    from torchprox.scenarios import builtin_scenario
    from trainers.learners.gradient import GradientLearner

    scenario = builtin_scenario("learning")
    source = SimulatedFeedback(scenario, SimulatedPeople(noise=NOISE_FREE))
    learner = GradientLearner(source)
    lethal = lethal_cells(scenario)
    people = scenario.people.to(torch.float64)
    for _ in range(2):  # the sides alternate between episodes: both of them at every person
        for stop in learner.stops(people):
            row, col, inside = cell_of(np.asarray(stop[0]), scenario.grid())
            assert inside and not lethal[row, col]
    with pytest.raises(tp.InvalidInputError, match="person 1 .* body does not fit"):
        source.episode(lambda p: [((1.0, 1.0), 0.0, (1.0, 1.0)), ((4.6, 0.1), 0.0, (4.6, 0.1))] + [None] * 3)
    with pytest.raises(tp.InvalidInputError, match="stop for person 0 must be"):
        source.episode(lambda p: [(1.0, 2.0)] + [None] * 4)
    rows = source.episode(lambda p: [None, None, ((5.0, 3.0), 0.0, (5.0, 3.0)), None, None])
    assert [r.person for r in rows] == ["person2"]


def test_failure_words_and_bad_arguments():
    # a room that is not a whole number of cells: the cells beyond it are wall, not an obstacle
    s = _scene("odd", [], (2.30, 1.0), (1.0, 1.0), (2.47, 2.0))
    out = plan_scenario(s, seed=0, planner="grid")
    assert out.failure_kind == START_IN_COLLISION and "of the room's walls:" in out.failure_reason
    assert "obstacle" not in out.failure_reason
    with pytest.raises(tp.InvalidInputError, match="true_optimal_length_m"):
        plan_scenario_legs(s, planner="grid", true_optimal_length_m="x")
    # a grid given as lists (as Grid accepts) plans as before
    from torchprox.planning import plan_grid

    grid = tp.Grid([0.0, 0.0], [20, 20], 0.1)
    assert plan_grid(np.zeros((20, 20)), grid, (0.5, 0.5), (1.5, 1.5)).success
