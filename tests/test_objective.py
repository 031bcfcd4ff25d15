"""The planning objective: length + w * cost integral over the piecewise-constant map."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import torchprox as tp
from torchprox.planning import cost_at, objective, path_cost_integral, path_length

GRID = tp.Grid((0.0, 0.0), (10, 10), 0.1)  # 1 m x 1 m


def test_known_integrals():
    c = np.zeros((10, 10))
    c[:, 5:] = 1.0  # right half costs 1
    assert path_length([[0.05, 0.05], [0.95, 0.05]]) == pytest.approx(0.9)
    assert path_cost_integral([[0.05, 0.05], [0.95, 0.05]], c, GRID) == pytest.approx(0.45)
    assert objective([[0.05, 0.05], [0.95, 0.05]], c, GRID, cost_weight=2.0) == pytest.approx(0.9 + 2 * 0.45)
    assert path_cost_integral([[0.2, 0.1], [0.2, 0.9]], c, GRID) == 0.0
    assert path_cost_integral([[0.5, 0.5]], c, GRID) == 0.0  # a single point has no length
    # crossing the x = 0.5 border mid-piece misassigns at most one quarter-cell piece (0.025 m)
    assert path_cost_integral(torch.tensor([[0.05, 0.05], [0.95, 0.95]]), torch.tensor(c), GRID) == pytest.approx(
        0.45 * math.sqrt(2), abs=0.025)


def test_lethal_and_outside_are_infinite():
    c = np.zeros((10, 10))
    c[5, 5] = np.inf
    assert objective([[0.05, 0.55], [0.95, 0.55]], c, GRID) == math.inf
    assert objective([[0.05, 0.05], [1.5, 0.05]], np.zeros((10, 10)), GRID) == math.inf
    assert cost_at(c, GRID, np.array([[0.55, 0.55], [-0.1, 0.5], [0.05, 0.05]])).tolist() == [math.inf, math.inf, 0.0]


@given(st.lists(st.tuples(st.floats(0.01, 0.99), st.floats(0.01, 0.99)), min_size=2, max_size=6),
       st.floats(0.0, 3.0))
@settings(max_examples=50, deadline=None)
def test_constant_map_integral_is_cost_times_length(points, value):
    c = np.full((10, 10), value)
    assert path_cost_integral(points, c, GRID) == pytest.approx(value * path_length(points), rel=1e-9, abs=1e-12)


def test_bad_inputs():
    with pytest.raises(tp.InvalidInputError, match="path must have shape"):
        path_length(np.zeros((3, 3)))
    with pytest.raises(tp.InvalidInputError, match="path contains NaN"):
        path_length([[0.0, float("nan")]])
    with pytest.raises(tp.InvalidInputError, match="grid's shape"):
        path_cost_integral([[0, 0], [0.5, 0.5]], np.zeros((3, 3)), GRID)
    with pytest.raises(tp.InvalidInputError, match="NaN"):
        path_cost_integral([[0, 0], [0.5, 0.5]], np.full((10, 10), np.nan), GRID)
    with pytest.raises(tp.InvalidInputError, match="cost_weight"):
        objective([[0, 0], [0.5, 0.5]], np.zeros((10, 10)), GRID, cost_weight=-1)


def test_one_cell_steps_are_four_pieces_whatever_the_rounding():
    from torchprox.planning.objective import sub_segments

    grid = tp.Grid.from_size((0.0, 0.0), (10.0, 8.0), 0.05)
    xs, _ = grid.axes(torch.float64)
    steps = np.diff(xs.numpy())
    assert (sub_segments(np.abs(steps), 0.05 / 4) == 4).all()


def test_zero_weight_keeps_lethal_infinite():
    c = np.zeros((10, 10))
    c[5, 5] = np.inf
    assert objective([[0.05, 0.55], [0.95, 0.55]], c, GRID, cost_weight=0.0) == math.inf
