"""The planners by name: one table, :data:`PLANNERS`, that every caller reads (as torchdiffeq's
``SOLVERS``): the tasks (:func:`~torchprox.planning.tasks.plan_scenario`), the learners' reward
(:class:`~torchprox.feedback.tuning.FeedbackReward`), the closed loop (:func:`~torchprox.crowd.run_episode`)
and the command line's ``--planner`` choices. Adding a planner is one function and one entry.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..costmap import Grid
from .grid_planner import GridPlanResult, plan_grid
from .trrt import TRRTConfig, TRRTResult, plan_trrt

__all__ = ["PLANNERS", "Planner"]


@dataclass(frozen=True)
class Planner:
    """A path planner on a cost map, as :data:`PLANNERS` holds it.

    Attributes:
        name: its name (the key in :data:`PLANNERS`, the value of ``--planner``).
        description: one line for help texts.
        plan: ``plan(cost (H, W), grid, start (2,) m, goal (2,) m, *, config, seed, cost_weight)``
            returning a result with ``success``, ``path`` ((K, 2) m), ``objective`` and ``seconds``
            (:class:`~torchprox.planning.grid_planner.GridPlanResult` or
            :class:`~torchprox.planning.trrt.TRRTResult`). ``config`` is a
            :class:`~torchprox.planning.trrt.TRRTConfig` (its ``cost_weight`` is T-RRT's ``w``);
            ``seed`` an int or a numpy ``Generator`` (drawn from by a seeded planner only);
            ``cost_weight`` the grid planner's ``w`` (m per unit cost-metre).
        seeded: whether it draws random numbers, so that its plan depends on ``seed``; the plan of
            a deterministic planner is the grid optimum of the same map itself.
        cost_bounded: whether it refuses cells costing more than ``config.c_max`` (T-RRT's
            transition test, thesis Algorithm 2), so that a goal above it cannot be reached.
    """

    name: str
    description: str
    plan: Callable[..., GridPlanResult | TRRTResult]
    seeded: bool
    cost_bounded: bool

    def max_cost(self, config: TRRTConfig) -> float:
        """The most a cell of its path may cost: ``config.c_max`` for a cost-bounded planner,
        else infinity (every finite cell)."""
        return float(config.c_max) if self.cost_bounded else math.inf


def _grid(cost: np.ndarray, grid: Grid, start: Any, goal: Any, *, config: TRRTConfig, seed: Any,
          cost_weight: float) -> GridPlanResult:
    return plan_grid(cost, grid, start, goal, cost_weight=cost_weight)


def _trrt(cost: np.ndarray, grid: Grid, start: Any, goal: Any, *, config: TRRTConfig, seed: Any,
          cost_weight: float) -> TRRTResult:
    return plan_trrt(cost, grid, start, goal, config=config, seed=seed)


#: name -> :class:`Planner`: ``"grid"``, the grid-optimal planner (Dijkstra on the 16-connected
#: grid, deterministic), and ``"trrt"``, T-RRT (thesis Algorithms 1-3, seeded).
PLANNERS: dict[str, Planner] = {
    "grid": Planner("grid", "the grid-optimal planner (Dijkstra over the cells; deterministic)", _grid,
                    seeded=False, cost_bounded=False),
    "trrt": Planner("trrt", "T-RRT (thesis Algorithms 1-3; seeded)", _trrt, seeded=True, cost_bounded=True),
}
