"""Path planning on social cost maps (thesis §2.4, §3.4): the objective, the planners and their
table :data:`PLANNERS`, the batched T-RRT, and the tasks (:func:`plan_scenario`)."""

from .batch import plan_trrt_batch
from .grid_planner import GridPlanResult, plan_grid
from .objective import (
                        DEFAULT_COST_WEIGHT,
                        as_cost_array,
                        cost_at,
                        inflate_obstacles,
                        objective,
                        path_cost_integral,
                        path_length,
)
from .planners import PLANNERS, Planner
from .static_map import StaticMap, static_map
from .tasks import PlanOutcome, plan_scenario
from .trrt import TRRTConfig, TRRTResult, plan_trrt

__all__ = [
    "DEFAULT_COST_WEIGHT", "PLANNERS", "GridPlanResult", "PlanOutcome", "Planner", "StaticMap", "TRRTConfig",
    "TRRTResult", "as_cost_array", "cost_at", "inflate_obstacles", "objective", "path_cost_integral", "path_length",
    "plan_grid", "plan_scenario", "plan_trrt", "plan_trrt_batch", "static_map",
]
