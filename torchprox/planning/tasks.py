"""Plan a scenario's task on the robot's estimated social map and score it against the people's
true model (thesis §3.4 cross the room, §4.3 visit everyone, §5.2 approach one person).

For every leg (the whole path for ``cross``; one leg per person for ``visit`` and ``approach``)
the estimated social map is made with the perception range measured from the leg's start, at
the floor point under the robot's head frame (SPEC decision 14), merged with the static map
whose obstacles are inflated by the robot footprint's circumscribed radius. T-RRT plans the
leg; the grid-optimal planner plans the same leg on the same map and objective (the quality
bar); the grid-optimal planner on the *true* map, through approach poses chosen from the true
model, gives ``L_opt`` for ``dL = L_est - L_opt`` (decision 9).

Approach poses (visit/approach): at normalised distance ``r = 2.5`` of the person's estimated
personal space, halfway between the private boundary (``r = 2``) and the quality-interaction
boundary (``r = 3``, docs/metrics.md); the candidate nearest the robot among those in front of
the person (within 75 degrees of their heading) where the others' estimated cost is below 0.05;
failing that (a group facing inward has its members' fronts toward each other), among those all
around the person where the others' cost stays below the private threshold. People are visited
nearest first.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from ..costmap import merge_static, social_cost_map
from ..errors import InvalidInputError
from ..scenarios import Scenario
from ..social import PRIVATE_THRESHOLD, SocialModel
from .grid_planner import plan_grid
from .objective import DEFAULT_COST_WEIGHT, cost_at, inflate_obstacles
from .trrt import TRRTConfig, plan_trrt

__all__ = ["APPROACH_RADIUS", "PlanOutcome", "approach_pose", "plan_scenario", "planning_map"]

#: Normalised distance ``r`` of an approach pose (between B_p at 2 and B_i at 3).
APPROACH_RADIUS = 2.5
_FRONT_CONE = math.radians(75.0)


@dataclass
class PlanOutcome:
    """What :func:`plan_scenario` found; ``to_json`` gives the ``plan.json`` document."""

    scenario: str
    task: str
    seed: int
    success: bool
    path: np.ndarray
    waypoints: list[tuple[float, float]]
    length_m: float
    cost: float
    optimal_path: np.ndarray
    optimal_length_m: float
    optimal_cost: float
    true_optimal_length_m: float
    interaction_degree: float
    unacceptable_degree: float
    min_distance_m: float
    intimate_fraction: float
    personal_fraction: float
    plan_seconds: float
    legs: list[dict[str, Any]] = field(default_factory=list)

    @property
    def dl(self) -> float:
        """``dL = L_est - L_opt`` (m), decision 9."""
        return self.length_m - self.true_optimal_length_m

    def to_json(self, start, goal) -> dict[str, Any]:
        def f(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {
            "scenario": self.scenario, "task": self.task, "seed": self.seed, "success": self.success,
            "start": [float(v) for v in start], "goal": None if goal is None else [float(v) for v in goal],
            "waypoints": [[float(a), float(b)] for a, b in self.waypoints],
            "path": self.path.tolist(), "length_m": f(self.length_m), "cost": f(self.cost),
            "optimal_path": self.optimal_path.tolist(), "optimal_length_m": f(self.optimal_length_m),
            "optimal_cost": f(self.optimal_cost), "true_optimal_length_m": f(self.true_optimal_length_m),
            "dl_m": f(self.dl), "interaction_degree": self.interaction_degree,
            "unacceptable_degree": self.unacceptable_degree, "min_distance_m": f(self.min_distance_m),
            "intimate_fraction": self.intimate_fraction, "personal_fraction": self.personal_fraction,
            "plan_seconds": self.plan_seconds, "legs": self.legs,
        }


def _merged(model: SocialModel, scenario: Scenario, head: torch.Tensor, inflated: np.ndarray) -> np.ndarray:
    grid = scenario.grid()
    with torch.no_grad():
        social = social_cost_map(model, scenario.people.to(model.dtype), head.to(model.dtype), grid)
    return merge_static(social.double().cpu(), torch.from_numpy(inflated)).numpy()


def planning_map(scenario: Scenario, model: SocialModel | None = None, *, robot=None, position=None,
                 yaw: float | None = None) -> np.ndarray:
    """(H, W) float64 merged map on ``scenario.grid()`` that the robot plans on from ``position``
    (x, y m; default the scenario's start) facing ``yaw`` (rad; default the scenario's): ``model``'s
    social cost (default ``thesis-initial``) with the perception range measured from the floor
    point under the head frame (decision 14), ``inf`` in the obstacles inflated by the robot
    footprint's circumscribed radius. The first leg of :func:`plan_scenario` plans on this map."""
    from ..robot import RobotModel

    model = SocialModel.from_preset("thesis-initial", dtype=torch.float64) if model is None else model
    if not isinstance(model, SocialModel):
        raise InvalidInputError(f"model must be a SocialModel, got {type(model).__name__}")
    if not isinstance(scenario, Scenario):
        raise InvalidInputError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    robot = RobotModel(dtype=torch.float64) if robot is None else robot
    inflated = inflate_obstacles(scenario.occupancy(), scenario.grid(), robot.footprint().circumscribed_radius)
    pos = scenario.start if position is None else position
    head = _head(robot, pos, scenario.yaw if yaw is None else yaw)
    return _merged(model, scenario, head, inflated)


def approach_pose(model: SocialModel, scenario: Scenario, person: int, head, merged: np.ndarray,
                  robot_xy) -> tuple[float, float] | None:
    """The approach pose for ``person`` (see the module docstring), or None if every candidate
    is blocked. ``merged`` is the estimated merged map the robot plans on."""
    people = scenario.people.to(model.dtype)
    with torch.no_grad():
        t = model.person_terms(people, torch.as_tensor(head, dtype=model.dtype))
    x, y = float(people[person, 0]), float(people[person, 1])
    heading = float(people[person, 4])
    k_front, k_back, k_lat = (float(t[k][person]) for k in ("k_front", "k_back", "k_lat"))
    amplitude = float(model.amplitude.detach())
    own = math.exp(-0.5 * APPROACH_RADIUS**2) * amplitude
    for cone, limit in ((_FRONT_CONE, 0.05), (math.pi, PRIVATE_THRESHOLD * amplitude)):
        phi = np.linspace(-cone, cone, 121)
        k_f = np.where(np.cos(phi) > 0, k_front, k_back)
        # 2 k = 1 / sigma^2: r^2 = d^2 (cos^2 / sigma_f^2 + sin^2 / sigma_s^2)
        d = APPROACH_RADIUS / np.sqrt(2 * k_f * np.cos(phi) ** 2 + 2 * k_lat * np.sin(phi) ** 2)
        cand = np.stack([x + d * np.cos(heading + phi), y + d * np.sin(heading + phi)], -1)
        others = cost_at(merged, scenario.grid(), cand) - own  # what the others add at the candidate
        free = np.isfinite(others) & (others < limit)
        if free.any():
            dist = np.linalg.norm(cand - np.asarray(robot_xy, dtype=np.float64), axis=1)
            best = int(np.argmin(np.where(free, dist, np.inf)))
            return float(cand[best, 0]), float(cand[best, 1])
    return None


def _head(robot, xy, yaw) -> torch.Tensor:
    pose = torch.tensor([xy[0], xy[1], yaw], dtype=torch.float64)
    return robot.head_floor_position(pose)


def _visit_order(scenario: Scenario, start) -> list[int]:
    left = list(range(len(scenario.people)))
    pos = np.asarray(start, dtype=np.float64)
    order = []
    while left:
        d = [np.linalg.norm(scenario.people[i, :2].numpy() - pos) for i in left]
        i = left.pop(int(np.argmin(d)))
        order.append(i)
        pos = scenario.people[i, :2].numpy()
    return order


def _legs(model: SocialModel, scenario: Scenario, robot, inflated: np.ndarray, order: list[int]):
    """Yield (leg start, leg goal, merged estimated map, person index or None, head floor point)
    along the task; the robot faces along each leg it has driven."""
    pos, yaw = scenario.start, scenario.yaw
    if scenario.task == "cross":
        head = _head(robot, pos, yaw)
        yield pos, scenario.goal, _merged(model, scenario, head, inflated), None, head
        return
    for i in order:
        head = _head(robot, pos, yaw)
        merged = _merged(model, scenario, head, inflated)
        goal = approach_pose(model, scenario, i, head, merged, pos)
        if goal is None:
            raise InvalidInputError(f"no free approach pose for person {i} in scenario {scenario.name!r}")
        yield pos, goal, merged, i, head
        yaw = math.atan2(goal[1] - pos[1], goal[0] - pos[0])
        pos = goal


def plan_scenario(scenario: Scenario, model: SocialModel | None = None, *, truth: SocialModel | None = None,
                  seed: int = 0, config: TRRTConfig | None = None, robot=None,
                  cost_weight: float = DEFAULT_COST_WEIGHT, planner: str = "trrt") -> PlanOutcome:
    """Plan ``scenario``'s task on ``model``'s estimated map (default ``thesis-initial``), score it
    against ``truth`` (default ``thesis-truth``).

    ``planner`` is the robot's planner: ``"trrt"`` (default; thesis Algorithms 1-3, seeded by
    ``seed``) or ``"grid"`` (the grid-optimal planner on the estimated map: deterministic, and
    on the true model exactly the plan behind ``L_opt``, so ``dL = 0`` there; the learners'
    reward uses it, docs/learning.md). Either way the reference ``optimal_*`` fields are the
    grid-optimal planner's on the estimated map."""
    from ..metrics import evaluate_path
    from ..robot import RobotModel

    model = SocialModel.from_preset("thesis-initial", dtype=torch.float64) if model is None else model
    truth = SocialModel.from_preset("thesis-truth", dtype=torch.float64) if truth is None else truth
    for label, m in (("model", model), ("truth", truth)):
        if not isinstance(m, SocialModel):
            raise InvalidInputError(f"{label} must be a SocialModel, got {type(m).__name__}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InvalidInputError(f"seed must be an int, got {seed!r}")
    if not isinstance(scenario, Scenario):
        raise InvalidInputError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    if planner not in ("trrt", "grid"):
        raise InvalidInputError(f"planner must be 'trrt' or 'grid', got {planner!r}")
    config = TRRTConfig(cost_weight=cost_weight) if config is None else config
    cost_weight = config.cost_weight  # one objective for T-RRT and both grid plans
    robot = RobotModel(dtype=torch.float64) if robot is None else robot
    grid = scenario.grid()
    inflated = inflate_obstacles(scenario.occupancy(), grid, robot.footprint().circumscribed_radius)
    order = _visit_order(scenario, scenario.start)
    t0 = time.perf_counter()
    paths, optimal, legs, waypoints = [], [], [], []
    cost = optimal_cost = 0.0
    success = True
    ids = np.zeros(len(scenario.people))
    ud = 0.0
    min_dist = math.inf
    intimate = personal = 0.0
    rng = np.random.default_rng(seed)
    for start, goal, merged, person, head in _legs(model, scenario, robot, inflated, order):
        ref = plan_grid(merged, grid, start, goal, cost_weight=cost_weight)
        res = plan_trrt(merged, grid, start, goal, config=config, seed=rng) if planner == "trrt" else ref
        waypoints.append(goal)
        legs.append({"start": list(start), "goal": list(goal), "person": person, "success": res.success,
                     "cost": res.objective if res.success else None, "optimal_cost": ref.objective,
                     "iterations": res.iterations if planner == "trrt" else None, "seconds": res.seconds})
        success &= res.success
        cost += res.objective
        optimal_cost += ref.objective
        paths.append(res.path if res.success else np.asarray([start, goal], dtype=np.float64))
        optimal.append(ref.path)
        if res.success and len(scenario.people):
            m = evaluate_path(res.path, scenario.people, head.detach().cpu().numpy(), truth)
            ids = np.maximum(ids, m.interaction_degrees)
            ud += m.unacceptable_degree
            min_dist = min(min_dist, m.min_distance_m)
            intimate += m.intimate_fraction * m.length_m
            personal += m.personal_fraction * m.length_m
    seconds = time.perf_counter() - t0
    path = _concat(paths)
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if success else math.inf
    # L_opt: the grid-optimal plan of the same task on the true map (true approach poses)
    true_len = 0.0
    for start, goal, merged, _, _ in _legs(truth, scenario, robot, inflated, order):
        true_len += plan_grid(merged, grid, start, goal, cost_weight=cost_weight).length_m
    opt = _concat(optimal)
    return PlanOutcome(
        scenario=scenario.name, task=scenario.task, seed=seed, success=bool(success), path=path, waypoints=waypoints,
        length_m=length, cost=cost if success else math.inf, optimal_path=opt,
        optimal_length_m=float(np.linalg.norm(np.diff(opt, axis=0), axis=1).sum()) if len(opt) > 1 else 0.0,
        optimal_cost=optimal_cost, true_optimal_length_m=true_len, interaction_degree=float(ids.sum()),
        unacceptable_degree=ud if success else math.inf, min_distance_m=min_dist,
        intimate_fraction=intimate / length if success and length > 0 else 0.0,
        personal_fraction=personal / length if success and length > 0 else 0.0, plan_seconds=seconds, legs=legs,
    )


def _concat(paths: list[np.ndarray]) -> np.ndarray:
    parts = [p for p in paths if len(p)]
    if not parts:
        return np.zeros((0, 2))
    out = [parts[0]]
    for p in parts[1:]:
        out.append(p[1:] if np.allclose(p[0], out[-1][-1]) else p)
    return np.concatenate(out)
