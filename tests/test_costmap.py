"""Grid cost maps: sampling, batching over scenes and parameter sets, static merge, ROS values."""

from __future__ import annotations

import math

import pytest
import torch

import torchprox as tp
from torchprox.costmap import INSCRIBED_OBSTACLE, LETHAL_OBSTACLE, Grid, merge_static, social_cost_map, to_ros_costmap
from torchprox.scenarios import builtin_scenario


def test_grid_points_are_cell_centres():
    g = Grid((1.0, -2.0), (2, 3), 0.5)
    pts = g.points()
    assert pts.shape == (6, 2)
    assert pts[0].tolist() == [1.25, -1.75]
    assert pts[2].tolist() == [2.25, -1.75]  # row-major: x varies fastest
    assert pts[3].tolist() == [1.25, -1.25]
    assert g.extent == (1.0, 2.5, -2.0, -1.0)
    assert Grid.from_size((0, 0), (10.0, 8.0), 0.05).shape == (160, 200)


@pytest.mark.parametrize("kw", [{"origin": (0, float("nan")), "shape": (2, 2), "resolution": 0.1},
                                {"origin": (0, 0), "shape": (0, 2), "resolution": 0.1},
                                {"origin": (0, 0), "shape": (2, 2), "resolution": -0.1}])
def test_bad_grid(kw):
    with pytest.raises(tp.InvalidInputError):
        Grid(**kw)


def test_cost_map_samples_the_model():
    scene = builtin_scenario("demo")
    model = tp.SocialModel(dtype=torch.float64)
    grid = Grid((0.0, 0.0), (8, 10), 1.0)
    cmap = social_cost_map(model, scene.people, scene.robot(), grid)
    assert cmap.shape == (8, 10)
    direct = model(scene.people, torch.tensor([[3.5, 2.5]], dtype=torch.float64), scene.robot())
    assert cmap[2, 3].item() == pytest.approx(direct.item(), rel=1e-12)


def test_batched_over_scenes_and_parameter_sets():
    scene = builtin_scenario("demo")
    people = torch.stack([scene.people, scene.people.flip(0)]).float()  # 2 scenes
    robots = torch.stack([scene.robot(), scene.robot() + 1.0]).float()
    grid = Grid((0.0, 0.0), (16, 20), 0.5)
    models = [tp.SocialModel.from_preset("thesis-initial"), tp.SocialModel.from_preset("thesis-truth")]
    maps = social_cost_map(models, people, robots, grid)
    assert maps.shape == (2, 2, 16, 20)
    torch.testing.assert_close(maps[1, 0], social_cost_map(models[1], people[0], robots[0], grid))
    torch.testing.assert_close(maps[0, 1], social_cost_map(models[0], people[1], robots[1], grid))
    assert not torch.allclose(maps[0], maps[1])  # the parameter sets really differ


def test_cutoff():
    scene = builtin_scenario("demo")
    grid = Grid((0.0, 0.0), (16, 20), 0.5)
    model = tp.SocialModel()
    full = social_cost_map(model, scene.people, scene.robot(), grid)
    cut = social_cost_map(model, scene.people, scene.robot(), grid, cutoff=0.1)
    assert torch.equal(cut, torch.where(full < 0.1, 0.0, full))
    with pytest.raises(tp.InvalidInputError, match="cutoff"):
        social_cost_map(model, scene.people, scene.robot(), grid, cutoff=-1.0)


def test_merge_static():
    social = torch.rand(2, 4, 5)
    occ = torch.zeros(4, 5)
    occ[1, 2] = 1.0
    occ[3, 4] = 0.5  # below the map_server occupied threshold 0.65
    merged = merge_static(social, occ)
    assert torch.isinf(merged[:, 1, 2]).all()
    assert torch.equal(merged[:, 3, 4], social[:, 3, 4])
    assert torch.equal(merge_static(social, occ > 0.4, lethal=100.0)[0, 3, 4], torch.tensor(100.0))
    with pytest.raises(tp.InvalidInputError, match="occupancy must have the map's shape"):
        merge_static(social, torch.zeros(3, 5))
    with pytest.raises(tp.InvalidInputError, match="occupancy must be <= 1"):
        merge_static(social, torch.full((4, 5), 2.0))


def test_ros_costmap_values():
    cost = torch.tensor([[0.0, 0.5, 1.0, 3.0], [math.inf, 0.25, 0.999, 1e-4]])
    ros = to_ros_costmap(cost, max_cost=1.0)
    assert ros.dtype == torch.uint8
    assert ros.tolist() == [[0, 126, 252, 252], [LETHAL_OBSTACLE, 63, 252, 0]]
    inscribed = torch.zeros(2, 4, dtype=torch.bool)
    inscribed[0, 0] = True
    occ = torch.zeros(2, 4, dtype=torch.bool)
    occ[1, 1] = True
    ros = to_ros_costmap(cost, max_cost=2.0, inscribed=inscribed, occupancy=occ)
    assert ros[0, 0] == INSCRIBED_OBSTACLE and ros[1, 1] == LETHAL_OBSTACLE and ros[0, 2] == 126
    assert int(ros.max()) <= 254  # 255 (unknown) is never written
    with pytest.raises(tp.InvalidInputError, match="cost must be >= 0"):
        to_ros_costmap(-cost)
    with pytest.raises(tp.InvalidInputError, match="NaN"):
        to_ros_costmap(torch.tensor([[float("nan")]]))
    with pytest.raises(tp.InvalidInputError, match="max_cost"):
        to_ros_costmap(cost, max_cost=0.0)


def test_compiled_grid_kernel_matches_tiled_route():
    from torchprox.social import grid_gaussian_sum

    scene = builtin_scenario("demo")
    model = tp.SocialModel(dtype=torch.float64)
    grid = Grid((0.0, 0.0), (16, 20), 0.5)
    people = torch.stack([scene.people, scene.people.flip(0)])
    robots = torch.stack([scene.robot(), scene.robot() + 1.0])
    valid = torch.tensor([[True] * 5, [True, True, False, True, False]])
    tiled = social_cost_map(model, people, robots, grid, valid=valid)
    # the grid-separable formulation, eagerly and compiled
    terms = model.person_terms(people, robots)
    xs, ys = grid.axes(torch.float64)
    eager = grid_gaussian_sum(xs, ys, terms, model.amplitudes(terms, valid))
    torch.testing.assert_close(eager, tiled, rtol=1e-12, atol=1e-14)
    compiled = social_cost_map(model, people, robots, grid, valid=valid, compiled=True)
    torch.testing.assert_close(compiled, tiled, rtol=1e-12, atol=1e-14)


def test_grid_size_is_capped():
    from torchprox.costmap import MAX_GRID_CELLS, grid_cells

    with pytest.raises(tp.InvalidInputError, match=r"a 10000000 x 10000000 grid has 1.0e\+14 cells, more than the "
                                                   r"16,000,000-cell limit \(torchprox.costmap.MAX_GRID_CELLS\)"):
        Grid((0.0, 0.0), (10**7, 10**7), 0.05)
    with pytest.raises(tp.InvalidInputError, match="16,000,000-cell limit"):
        Grid.from_size((0.0, 0.0), (10.0, 8.0), 1e-6)
    with pytest.raises(tp.InvalidInputError, match="inf cells"):
        Grid.from_size((0.0, 0.0), (1e300, 1e300), 1e-300)
    assert Grid((0.0, 0.0), (4000, 4000), 0.05).shape == (4000, 4000)  # exactly at the limit
    assert grid_cells((10.0, 8.0), 0.05) == 32_000 and MAX_GRID_CELLS == 4000 * 4000
    with pytest.raises(tp.InvalidInputError, match="shape must be two positive ints"):
        Grid((0.0, 0.0), (True, 2), 0.05)
