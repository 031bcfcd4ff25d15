"""Path planning on social cost maps (thesis §2.4, §3.4): the objective, planners, metrics."""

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
from .trrt import TRRTConfig, TRRTResult, plan_trrt

__all__ = ["DEFAULT_COST_WEIGHT", "GridPlanResult", "TRRTConfig", "TRRTResult", "as_cost_array", "cost_at",
           "inflate_obstacles", "objective", "path_cost_integral", "path_length", "plan_grid", "plan_trrt",
           "plan_trrt_batch"]
