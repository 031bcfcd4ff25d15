"""Plan a scenario's task on the robot's estimated social map and score it against the people's
true model (thesis §3.4 cross the room, §4.3 visit everyone, §5.2 approach one person).

For every leg (the whole path for ``cross``; one leg per person for ``visit`` and ``approach``)
the estimated social map is made with the perception range measured from the leg's start, at
the floor point under the robot's head frame (decision 14), merged with the static map
whose obstacles, and the room's walls, are inflated by the robot footprint's circumscribed
radius (:func:`lethal_cells`, decision 16: no path, pose or reference path puts the body
outside the room or into an obstacle). T-RRT plans the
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

Failures (:attr:`PlanOutcome.failure_reason`)
    A plan that fails is an outcome, not an exception: ``success`` is False and
    ``failure_reason`` says why, as ``"KIND: leg K/N (...): details"`` with ``KIND`` one of
    :data:`FAILURE_KINDS` (also in ``failure_kind``), for the first leg that failed:

    * :data:`START_IN_COLLISION`: the leg's start lies in an obstacle or within the robot
      footprint's circumscribed radius of one or of the room's walls (no pose of the body fits
      there), or outside the room;
    * :data:`GOAL_IN_COLLISION`: the same for the goal (a ``cross`` scenario's goal);
    * :data:`NO_FREE_APPROACH_POSE`: every approach-pose candidate around the person is blocked
      (the leg is skipped; the robot goes on to the next person from where it stands);
    * :data:`NO_COLLISION_FREE_PATH`: the inflated obstacles separate the start from the goal;
    * :data:`NO_PATH_UNDER_C_MAX` (T-RRT): the goal itself costs more than ``TRRTConfig.c_max``,
      or every way to it crosses cells that do (people block the way);
    * :data:`ITERATION_BUDGET_EXHAUSTED` (T-RRT): a way under ``c_max`` exists, but the tree did
      not reach the goal in ``TRRTConfig.max_iterations`` samples.

    The last three are told apart, after T-RRT failed, by the 4-connected components of the
    estimated map's finite cells and of its cells costing at most ``c_max`` (an edge passes
    through a 4-connected chain of cells); nothing of this runs, and no random number is drawn
    for it, when a leg succeeds. The failed legs' entries in ``legs`` carry their own
    ``failure_kind`` and ``failure_reason``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ..costmap import merge_static, social_cost_map
from ..errors import InvalidInputError
from ..scenarios import Scenario
from ..social import PRIVATE_THRESHOLD, SocialModel
from ..validate import check_choice, check_instance, check_int, check_number
from .grid_planner import GridPlanResult, plan_grid, plan_grid_window
from .objective import DEFAULT_COST_WEIGHT, cell_of, cost_at, inflate_obstacles, objective, path_length
from .planners import PLANNERS, Planner
from .static_map import StaticMap, static_map
from .trrt import TRRTConfig, TRRTResult

if TYPE_CHECKING:
    from ..robot import RobotModel

__all__ = [
    "APPROACH_RADIUS",
    "FAILURE_KINDS",
    "FRONT_CONE",
    "GOAL_IN_COLLISION",
    "ITERATION_BUDGET_EXHAUSTED",
    "NO_COLLISION_FREE_PATH",
    "NO_FREE_APPROACH_POSE",
    "NO_PATH_UNDER_C_MAX",
    "START_IN_COLLISION",
    "PlanOutcome",
    "approach_pose",
    "approach_stops",
    "lethal_cells",
    "plan_scenario",
    "plan_scenario_legs",
    "planning_map",
    "score_plan",
    "score_reward_terms",
    "true_optimal_length",
]

#: Normalised distance ``r`` of an approach pose (between B_p at 2 and B_i at 3).
APPROACH_RADIUS = 2.5
#: Half-angle (rad) of the cone in front of a person, about their heading, where approach poses
#: are looked for first: 75 degrees (module docstring). :func:`~torchprox.feedback.tuning.approach_errors`
#: clips its bearings to it.
FRONT_CONE = math.radians(75.0)

#: Why a plan failed (:attr:`PlanOutcome.failure_kind`; the module docstring, Failures).
START_IN_COLLISION = "start in collision"
GOAL_IN_COLLISION = "goal in collision"
NO_FREE_APPROACH_POSE = "no free approach pose"
NO_COLLISION_FREE_PATH = "no collision-free path"
NO_PATH_UNDER_C_MAX = "no path under c_max"
ITERATION_BUDGET_EXHAUSTED = "iteration budget exhausted"
FAILURE_KINDS = (START_IN_COLLISION, GOAL_IN_COLLISION, NO_FREE_APPROACH_POSE, NO_COLLISION_FREE_PATH,
                 NO_PATH_UNDER_C_MAX, ITERATION_BUDGET_EXHAUSTED)


@dataclass
class PlanOutcome:
    """What :func:`plan_scenario` found; ``to_json`` gives the ``plan.json`` document.

    Lengths are in metres, costs are objective values ``J = L + w * integral c ds`` (metres),
    ``plan_seconds`` wall-clock seconds. On failure ``length_m``, ``cost`` and
    ``unacceptable_degree`` are ``inf``; ``true_optimal_length_m`` is ``inf`` when the true
    model leaves a person no approach pose or the grid finds no path on the true map; ``to_json``
    writes every non-finite number as ``null``.

    ``failure_kind`` is None on success, else one of :data:`FAILURE_KINDS` (the first failed
    leg's); ``failure_reason`` is None on success, else ``"KIND: leg K/N (...): details"``
    naming the leg, the person, the point and the setting involved (module docstring, Failures).

    The field's measures (docs/metrics.md §7) over the legs planned: ``min_person_distance_m``
    (centre to centre), ``min_body_clearance_m`` (the footprint to a centre), ``space_compliance``
    and the ``intimate``/``personal``/``social_fraction`` bands (fractions of ``length_m``), and
    the properties :attr:`spl` and :attr:`heading_change_rad`; ``min_distance_m`` is the disc
    clearance of ``evaluate_path``. ``timings_s`` holds the wall-clock seconds of each phase of
    :func:`plan_scenario` (``map``, ``inflation``, ``search``, ``smoothing``, ``reference``,
    ``metrics``). ``plan_seconds`` covers the legs only; the inflation, the reference plan on the
    true map (``L_opt``, counted in ``reference``) and the metrics run outside it, so the phases
    may add up to more than ``plan_seconds``.
    """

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
    failure_reason: str | None = None
    failure_kind: str | None = None
    min_person_distance_m: float = math.inf
    min_body_clearance_m: float = math.inf
    social_fraction: float = 0.0
    space_compliance: float = 0.0
    timings_s: dict[str, float] = field(default_factory=dict)

    @property
    def dl(self) -> float:
        """``dL = L_est - L_opt`` (m), decision 9."""
        return self.length_m - self.true_optimal_length_m

    @property
    def spl(self) -> float:
        """Success weighted by path length against ``L_opt`` (:func:`torchprox.metrics.spl`; NaN
        where ``true_optimal_length_m`` is ``inf``)."""
        from ..metrics import spl

        return spl(self.success, self.length_m if self.success else 0.0, self.true_optimal_length_m)

    @property
    def heading_change_rad(self) -> float:
        """Total absolute turning along ``path`` (rad; :func:`torchprox.metrics.heading_change`)."""
        from ..metrics import heading_change

        return heading_change(self.path) if len(self.path) else 0.0

    def to_json(self, start, goal) -> dict[str, Any]:
        """The ``plan.json`` document: standard JSON (``json.dumps(..., allow_nan=False)`` accepts
        it), every non-finite number written as ``null``, with ``failure_kind`` and
        ``failure_reason`` (``null`` on success)."""
        def f(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return _json_safe({
            "scenario": self.scenario, "task": self.task, "seed": self.seed, "success": self.success,
            "start": [float(v) for v in start], "goal": None if goal is None else [float(v) for v in goal],
            "waypoints": [[float(a), float(b)] for a, b in self.waypoints],
            "path": self.path.tolist(), "length_m": f(self.length_m), "cost": f(self.cost),
            "optimal_path": self.optimal_path.tolist(), "optimal_length_m": f(self.optimal_length_m),
            "optimal_cost": f(self.optimal_cost), "true_optimal_length_m": f(self.true_optimal_length_m),
            "dl_m": f(self.dl), "interaction_degree": self.interaction_degree,
            "unacceptable_degree": self.unacceptable_degree, "min_distance_m": f(self.min_distance_m),
            "min_person_distance_m": f(self.min_person_distance_m),
            "min_body_clearance_m": f(self.min_body_clearance_m), "spl": f(self.spl),
            "space_compliance": self.space_compliance, "intimate_fraction": self.intimate_fraction,
            "personal_fraction": self.personal_fraction, "social_fraction": self.social_fraction,
            "heading_change_rad": self.heading_change_rad,
            "plan_seconds": self.plan_seconds, "timings_s": dict(self.timings_s), "legs": self.legs,
            "failure_kind": self.failure_kind, "failure_reason": self.failure_reason,
        })


def _json_safe(x):
    """``x`` with numpy scalars and arrays as Python values and every non-finite float as None."""
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return _json_safe(x.tolist())
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def lethal_cells(scenario: Scenario, robot: RobotModel | None = None) -> np.ndarray:
    """(H, W) bool cells of ``scenario.grid()`` where the robot's base may not stand (decision
    16): :func:`~torchprox.planning.objective.inflate_obstacles` of the cells the obstacle boxes
    and the space beyond the room overlap (:meth:`~torchprox.scenarios.Scenario.occupancy` with
    ``cover=True``), with the walls, by the footprint's circumscribed radius. Every point of a free
    cell has the whole footprint, at any heading, inside the room and off every box; the merged
    maps of :func:`planning_map` and :func:`plan_scenario` are ``inf`` here.

    Args:
        scenario: the :class:`~torchprox.scenarios.Scenario`.
        robot: the :class:`~torchprox.robot.RobotModel` (default: the shipped robot).

    Returns:
        The read-only ``lethal`` array of :func:`~torchprox.planning.static_map.static_map`, built
        once per room, obstacle set and footprint.
    """
    return static_map(scenario, robot).lethal


def _merged(model: SocialModel, scenario: Scenario, head: torch.Tensor, inflated: np.ndarray) -> np.ndarray:
    grid = scenario.grid()
    with torch.no_grad():
        social = social_cost_map(model, scenario.people.to(model.dtype), head.to(model.dtype), grid)
    return merge_static(social.double().cpu(), torch.tensor(inflated)).numpy()


def planning_map(scenario: Scenario, model: SocialModel | None = None, *, robot: RobotModel | None = None,
                 position=None, yaw: float | None = None) -> np.ndarray:
    """(H, W) float64 merged map on ``scenario.grid()`` that the robot plans on from ``position``
    (x, y m; default the scenario's start) facing ``yaw`` (rad; default the scenario's): ``model``'s
    social cost (default ``thesis-initial``) with the perception range measured from the floor
    point under the head frame (decision 14), ``inf`` in the obstacles inflated by the robot
    footprint's circumscribed radius. The first leg of :func:`plan_scenario` plans on this map."""
    from ..robot import default_robot

    model = SocialModel.from_preset("thesis-initial", dtype=torch.float64) if model is None else model
    check_instance("model", model, SocialModel)
    check_instance("scenario", scenario, Scenario)
    robot = default_robot() if robot is None else robot
    inflated = lethal_cells(scenario, robot)
    if position is None and yaw is None:
        head = robot.start_head_position(scenario)
    else:
        pos = scenario.start if position is None else position
        head = _head_at(robot, pos, scenario.yaw if yaw is None else yaw)
    return _merged(model, scenario, head, inflated)


def approach_pose(model: SocialModel, scenario: Scenario, person: int, head, merged: np.ndarray,
                  robot_xy) -> tuple[float, float] | None:
    """The approach pose for ``person`` (see the module docstring).

    Args:
        model: the robot's :class:`~torchprox.social.SocialModel` (its estimate).
        scenario: the :class:`~torchprox.scenarios.Scenario`; ``person`` indexes its people.
        person: index of the person to approach.
        head: (2,) floor point (x, y) m of the robot's head frame, where the perception range is
            measured from (decision 14).
        merged: (H, W) the estimated merged map the robot plans on (:func:`planning_map`).
        robot_xy: (x, y) m of the robot's base: the nearest free candidate wins.

    Returns:
        ``(x m, y m)`` of the pose at normalised distance :data:`APPROACH_RADIUS`, or None if
        every candidate is blocked.
    """
    grid = scenario.grid()
    return _approach_pose(model, scenario, person, head, lambda pts: cost_at(merged, grid, pts), robot_xy)


def _point_costs(model: SocialModel, scenario: Scenario, terms, inflated: np.ndarray):
    """``points (M, 2) -> (M,)`` costs of the merged map :func:`_merged` would make, read at the
    points' cells without making the map: the model's sum (eq. 3.1) over the people's ``terms``
    (:meth:`~torchprox.social.SocialModel.person_terms` from the head point) at those cells'
    centres, the same values as the map's (tested), ``inf`` in lethal cells and off the grid.
    Approach poses need the map at a few hundred candidates, not at every cell."""
    grid = scenario.grid()
    xs, ys = grid.axes(model.dtype, model.device)

    def cost(points: np.ndarray) -> np.ndarray:
        row, col, inside = cell_of(np.asarray(points, dtype=np.float64), grid)
        return np.where(inside, _cell_costs(model, terms, inflated, xs, ys, row, col), np.inf)

    return cost


def _cell_costs(model: SocialModel, terms, inflated: np.ndarray, xs: torch.Tensor, ys: torch.Tensor,
                row: np.ndarray, col: np.ndarray) -> np.ndarray:
    """float64 values of :func:`_merged`'s map at the cells ``(row, col)`` (int arrays of one
    shape): the model's sum over the people's ``terms`` at those cells' centres (``xs``, ``ys``:
    the grid's axes in the model's dtype), ``inf`` in lethal cells."""
    r, c = torch.from_numpy(row.reshape(-1)), torch.from_numpy(col.reshape(-1))
    with torch.no_grad():
        social = model.cost_from_terms(terms, torch.stack([xs[c], ys[r]], -1)).double().cpu().numpy()
    return np.where(inflated[row, col], np.inf, social.reshape(row.shape))


def _terms_at(model: SocialModel, scenario: Scenario, head):
    with torch.no_grad():
        return model.person_terms(scenario.people.to(model.dtype), torch.as_tensor(head, dtype=model.dtype))


def _approach_pose(model: SocialModel, scenario: Scenario, person: int, head, lookup,
                   robot_xy, terms=None) -> tuple[float, float] | None:
    """:func:`approach_pose` with the merged map read through ``lookup(points (M, 2)) -> (M,)``
    (and the people's ``terms`` seen from ``head``, when the caller has them)."""
    people = scenario.people.to(model.dtype)
    t = _terms_at(model, scenario, head) if terms is None else terms
    x, y = float(people[person, 0]), float(people[person, 1])
    heading = float(people[person, 4])
    k_front, k_back, k_lat = (float(k[person]) for k in (t.k_front, t.k_back, t.k_lat))
    amplitude = float(model.amplitude.detach())
    own = math.exp(-0.5 * APPROACH_RADIUS**2) * amplitude
    for cone, limit in ((FRONT_CONE, 0.05), (math.pi, PRIVATE_THRESHOLD * amplitude)):
        phi = np.linspace(-cone, cone, 121)
        k_f = np.where(np.cos(phi) > 0, k_front, k_back)
        # 2 k = 1 / sigma^2: r^2 = d^2 (cos^2 / sigma_f^2 + sin^2 / sigma_s^2)
        d = APPROACH_RADIUS / np.sqrt(2 * k_f * np.cos(phi) ** 2 + 2 * k_lat * np.sin(phi) ** 2)
        cand = np.stack([x + d * np.cos(heading + phi), y + d * np.sin(heading + phi)], -1)
        others = lookup(cand) - own  # what the others add at the candidate
        free = np.isfinite(others) & (others < limit)
        if free.any():
            dist = np.linalg.norm(cand - np.asarray(robot_xy, dtype=np.float64), axis=1)
            best = int(np.argmin(np.where(free, dist, np.inf)))
            return float(cand[best, 0]), float(cand[best, 1])
    return None


def _head_at(robot, xy, yaw) -> torch.Tensor:
    """(2,) floor point of the head frame with the base at ``xy`` (m) facing ``yaw`` (rad), the
    pose built in float64 as :meth:`~torchprox.robot.RobotModel.start_head_position` builds it."""
    return robot.head_floor_position(torch.tensor([xy[0], xy[1], yaw], dtype=torch.float64))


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


def _legs(model: SocialModel, scenario: Scenario, robot, inflated: np.ndarray, order: list[int], *,
          maps: bool = True):
    """Yield (leg start, leg goal, merged estimated map, person index or None, head floor point)
    along the task; the robot faces along each leg it has driven. The goal is None for a person
    with no free approach pose: the robot stays where it is for the next person. ``maps=False``
    yields, instead of the map, the people's terms seen from the head point
    (:meth:`~torchprox.social.SocialModel.person_terms`) and reads the poses' costs from them
    without making a map (the same poses)."""
    pos, yaw = scenario.start, scenario.yaw
    head = robot.start_head_position(scenario)
    if scenario.task == "cross":
        seen = _merged(model, scenario, head, inflated) if maps else _terms_at(model, scenario, head)
        yield pos, scenario.goal, seen, None, head
        return
    grid = scenario.grid()
    for i in order:
        if maps:
            merged = _merged(model, scenario, head, inflated)
            goal = _approach_pose(model, scenario, i, head, lambda pts, m=merged: cost_at(m, grid, pts), pos)
        else:
            merged = terms = _terms_at(model, scenario, head)
            goal = _approach_pose(model, scenario, i, head, _point_costs(model, scenario, terms, inflated), pos,
                                  terms)
        yield pos, goal, merged, i, head
        if goal is None:  # the robot stays where it is, and so does its head
            continue
        yaw = math.atan2(goal[1] - pos[1], goal[0] - pos[0])
        pos = goal
        head = _head_at(robot, pos, yaw)


def approach_stops(scenario: Scenario, model: SocialModel, *, robot: RobotModel | None = None,
                   ) -> list[tuple[int, tuple[float, float], float, np.ndarray]]:
    """Where the robot stops at each person of a visit or approach task when it plans with
    ``model``: the approach poses of :func:`plan_scenario`'s legs, without planning the paths
    between them (the poses do not depend on the paths: each is chosen from the map seen from the
    previous pose, and the robot faces along the leg it drove).

    Args:
        scenario: a ``visit`` or ``approach`` scenario.
        model: the robot's model.
        robot: the :class:`~torchprox.robot.RobotModel` (default: the shipped robot, float64).

    Returns:
        One ``(person index, (x, y) m of the base, yaw rad, head floor point (2,) m)`` per person
        with a free approach pose, in the task's visiting order (a person without one is left
        out, as :func:`plan_scenario` leaves them unvisited).

    Raises:
        InvalidInputError: a ``cross`` scenario (it has nobody to approach), or a bad argument.
    """
    from ..robot import default_robot

    check_instance("scenario", scenario, Scenario)
    check_instance("model", model, SocialModel)
    if scenario.task == "cross":
        raise InvalidInputError("a 'cross' scenario approaches nobody: approach_stops needs a visit or approach task")
    robot = default_robot() if robot is None else robot
    inflated = lethal_cells(scenario, robot)
    out = []
    for start, goal, _, person, _ in _legs(model, scenario, robot, inflated, _visit_order(scenario, scenario.start),
                                           maps=False):
        if goal is None or person is None:
            continue
        yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
        head = _head_at(robot, goal, yaw).detach().cpu().numpy()
        out.append((int(person), (float(goal[0]), float(goal[1])), float(yaw), head))
    return out


def plan_scenario(scenario: Scenario, model: SocialModel | None = None, *, truth: SocialModel | None = None,
                  seed: int = 0, config: TRRTConfig | None = None, robot: RobotModel | None = None,
                  cost_weight: float = DEFAULT_COST_WEIGHT, planner: str = "trrt") -> PlanOutcome:
    """Plan ``scenario``'s task on ``model``'s estimated map (default ``thesis-initial``), score it
    against ``truth`` (default ``thesis-truth``): :func:`plan_scenario_legs`' outcome alone."""
    return plan_scenario_legs(scenario, model, truth=truth, seed=seed, config=config, robot=robot,
                              cost_weight=cost_weight, planner=planner)[0]


def plan_scenario_legs(scenario: Scenario, model: SocialModel | None = None, *, truth: SocialModel | None = None,
                       seed: int = 0, config: TRRTConfig | None = None, robot: RobotModel | None = None,
                       cost_weight: float = DEFAULT_COST_WEIGHT, planner: str = "trrt",
                       true_optimal_length_m: float | None = None,
                       ) -> tuple[PlanOutcome, list[tuple[np.ndarray, np.ndarray]]]:
    """Plan ``scenario``'s task on ``model``'s estimated map (default ``thesis-initial``), score it
    against ``truth`` (default ``thesis-truth``).

    ``planner`` is the robot's planner: ``"trrt"`` (default; thesis Algorithms 1-3, seeded by
    ``seed``) or ``"grid"`` (the grid-optimal planner on the estimated map: deterministic, and
    on the true model exactly the plan behind ``L_opt``, so ``dL = 0`` there; the learners'
    reward uses it, docs/learning.md). Either way the reference ``optimal_*`` fields are the
    grid-optimal planner's on the estimated map.

    A plan that fails is returned, not raised: ``success`` False, with
    :attr:`PlanOutcome.failure_kind` and :attr:`PlanOutcome.failure_reason` (module docstring,
    Failures). :class:`~torchprox.errors.InvalidInputError` is for bad arguments only.

    ``true_optimal_length_m``: ``L_opt`` when the caller has it (:func:`true_optimal_length` of
    the same scenario, truth, robot and weight; it does not depend on ``model``), else planned here.

    Returns:
        ``(outcome, scored)``: the :class:`PlanOutcome`, and for each leg that was planned its
        ``(path (P, 2) m, head floor point (2,) m at the leg's start)``, what :func:`score_plan`
        scores the same plan against another truth with (a simulated person's noisy trial)."""
    from ..robot import default_robot

    model = SocialModel.from_preset("thesis-initial", dtype=torch.float64) if model is None else model
    truth = SocialModel.from_preset("thesis-truth", dtype=torch.float64) if truth is None else truth
    check_instance("model", model, SocialModel)
    check_instance("truth", truth, SocialModel)
    check_int("seed", seed)
    check_instance("scenario", scenario, Scenario)
    check_choice("planner", planner, tuple(PLANNERS))
    chosen = PLANNERS[planner]
    if true_optimal_length_m is not None:
        true_optimal_length_m = check_number("true_optimal_length_m", true_optimal_length_m, lo=0.0, finite=False,
                                             what="a length >= 0 (m; inf: the truth leaves no plan)")
    config = TRRTConfig(cost_weight=cost_weight) if config is None else config
    cost_weight = config.cost_weight  # one objective for T-RRT and both grid plans
    robot = default_robot() if robot is None else robot
    t_inflate = time.perf_counter()
    static = static_map(scenario, robot)
    inflated = static.lethal
    timings = dict.fromkeys(("map", "inflation", "search", "smoothing", "reference", "metrics"), 0.0)
    timings["inflation"] = time.perf_counter() - t_inflate
    order = _visit_order(scenario, scenario.start)
    n_legs = 1 if scenario.task == "cross" else len(order)
    t0 = time.perf_counter()
    t_leg = t0  # the legs' generator makes each map (and approach pose) between loop bodies
    paths, optimal, waypoints = [], [], []
    legs: list[dict[str, Any]] = []
    failures: list[tuple[str, str]] = []
    cost = optimal_cost = 0.0
    success = True
    scored: list[tuple[np.ndarray, np.ndarray]] = []
    rng = np.random.default_rng(seed)
    windowed = not chosen.seeded  # the grid planner: each leg from the map near it (_plan_leg_window)
    xs, ys = scenario.grid().axes(model.dtype, model.device)
    for start, goal, seen, person, head in _legs(model, scenario, robot, inflated, order, maps=not windowed):
        timings["map"] += time.perf_counter() - t_leg
        where = "leg 1/1 (start to goal)" if person is None else f"leg {len(legs) + 1}/{n_legs} (to person {person})"
        if goal is None:  # no approach pose: nothing to plan, the robot stays for the next person
            detail = (f"every candidate at r = {APPROACH_RADIUS} around person {person} (at "
                      f"{_xy(scenario.people[person, :2].tolist())}) lies in an obstacle, outside the room, or where "
                      f"the others' estimated cost reaches the private threshold; the robot stays at {_xy(start)}")
            failures.append((NO_FREE_APPROACH_POSE, f"{NO_FREE_APPROACH_POSE}: {where}: {detail}"))
            legs.append({"start": list(start), "goal": None, "person": person, "success": False, "cost": None,
                         "optimal_cost": None, "iterations": None, "seconds": 0.0,
                         "failure_kind": failures[-1][0], "failure_reason": failures[-1][1]})
            success = False
            cost += math.inf
            optimal_cost += math.inf
            t_leg = time.perf_counter()
            continue
        planned: tuple[Any, GridPlanResult, tuple[str, str] | None] | None = \
            _plan_leg_window(model, seen, static, start, goal, cost_weight, xs, ys) if windowed else None
        if planned is None:  # T-RRT, or a leg the windowed search cannot plan: the whole map says why
            merged = seen if not windowed else _merged(model, scenario, head, inflated)
            planned = _plan_leg(chosen, merged, static, start, goal, config, rng, cost_weight)
        res, ref, failure = planned
        ok = res is not None and bool(res.success)
        waypoints.append(goal)
        legs.append({"start": list(start), "goal": list(goal), "person": person, "success": ok,
                     "cost": res.objective if res is not None and ok else None, "optimal_cost": ref.objective,
                     "iterations": res.iterations if isinstance(res, TRRTResult) else None,
                     "seconds": res.seconds if res is not None else 0.0, "failure_kind": None, "failure_reason": None})
        if failure is not None:
            failures.append((failure[0], f"{failure[0]}: {where}: {failure[1]}"))
            legs[-1]["failure_kind"], legs[-1]["failure_reason"] = failures[-1]
        success &= ok
        cost += res.objective if res is not None else math.inf
        optimal_cost += ref.objective
        paths.append(res.path if res is not None and ok else np.asarray([start, goal], dtype=np.float64))
        optimal.append(ref.path)
        if res is not None and ok and len(scenario.people):
            scored.append((res.path, head.detach().cpu().numpy()))
        timings["reference"] += ref.seconds
        if isinstance(res, TRRTResult):
            timings["search"] += res.seconds - res.smooth_seconds
            timings["smoothing"] += res.smooth_seconds
        t_leg = time.perf_counter()
    seconds = time.perf_counter() - t0
    path = _concat(paths)
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if success else math.inf
    t_score = time.perf_counter()
    score = _score(scenario, scored, truth, robot, inflated, order, cost_weight, true_optimal_length_m)
    timings["reference"] += score["true_len_seconds"]  # the grid planner on the true map (L_opt)
    timings["metrics"] = time.perf_counter() - t_score - score["true_len_seconds"]
    opt = _concat(optimal)
    reason = None
    if failures:
        more = len(failures) - 1
        reason = failures[0][1] + (f" (and {more} more failed leg{'s' if more > 1 else ''}: see legs)" if more else "")
    return PlanOutcome(
        scenario=scenario.name, task=scenario.task, seed=seed, success=bool(success), path=path, waypoints=waypoints,
        length_m=length, cost=cost if success else math.inf, optimal_path=opt,
        optimal_length_m=float(np.linalg.norm(np.diff(opt, axis=0), axis=1).sum()) if len(opt) > 1 else 0.0,
        optimal_cost=optimal_cost, plan_seconds=seconds, legs=legs,
        failure_reason=reason, failure_kind=failures[0][0] if failures else None, timings_s=timings,
        **_score_fields(score, success, length),
    ), scored


def _score(scenario: Scenario, scored, truth: SocialModel, robot, inflated: np.ndarray, order: list[int],
           cost_weight: float, true_len: float | None = None) -> dict[str, Any]:
    """The measures of the legs ``scored`` against ``truth`` (per-person ``ids``, ``ud``, the
    distances, the band lengths) and ``L_opt`` (``true_len``: planned here unless given)."""
    from ..metrics import evaluate_paths

    ids = np.zeros(len(scenario.people))
    out: dict[str, Any] = {"ud": 0.0, "min_dist": math.inf, "min_centre": math.inf, "min_body": math.inf,
                           "intimate": 0.0, "personal": 0.0, "social": 0.0, "compliance": 0.0}
    metrics = evaluate_paths([p for p, _ in scored], scenario.people, np.stack([h for _, h in scored]), truth,
                             footprint=robot.footprint()) if scored else []
    for m in metrics:
        ids = np.maximum(ids, m.interaction_degrees)
        out["ud"] += m.unacceptable_degree
        out["min_dist"] = min(out["min_dist"], m.min_distance_m)
        out["min_centre"] = min(out["min_centre"], m.min_centre_distance_m)
        out["min_body"] = min(out["min_body"], m.min_body_clearance_m)
        for key, frac in (("intimate", m.intimate_fraction), ("personal", m.personal_fraction),
                          ("social", m.social_fraction), ("compliance", m.space_compliance)):
            out[key] += frac * m.length_m  # lengths: the fractions of the whole path below
    out["ids"] = ids
    t_true = time.perf_counter()
    out["true_len"] = _true_length(scenario, truth, robot, inflated, order, cost_weight) if true_len is None \
        else true_len
    out["true_len_seconds"] = time.perf_counter() - t_true
    return out


def _true_length(scenario: Scenario, truth: SocialModel, robot, inflated: np.ndarray, order: list[int],
                 cost_weight: float) -> float:
    """L_opt: the length of the grid-optimal plan of the task on the true map (true approach
    poses); inf when the truth leaves a person no approach pose (or the start or goal off the grid).

    Each leg is :func:`~torchprox.planning.grid_planner.plan_grid_window`: the same path as
    :func:`plan_grid` on the leg's merged map, found from the map's values near the leg only
    (computed from the people's terms at those cells' centres, :func:`_point_costs`' values), so
    the same length to the last bit (:func:`_true_length_full`, the whole-map route, is kept to
    test and time it against: ``true_optimal_length(..., search="full")``)."""
    grid = scenario.grid()
    xs, ys = grid.axes(truth.dtype, truth.device)
    true_len = 0.0
    for start, goal, terms, _, _ in _legs(truth, scenario, robot, inflated, order, maps=False):
        if goal is None or not _inside(grid, start, goal):
            return math.inf
        path, ok = plan_grid_window(_box_costs(truth, terms, inflated, xs, ys), grid, start, goal,
                                    cost_weight=cost_weight)
        true_len += path_length(path) if ok else math.inf
    return true_len


def _box_costs(model: SocialModel, terms, inflated: np.ndarray, xs: torch.Tensor, ys: torch.Tensor):
    """``(r0, r1, c0, c1) -> (r1 - r0, c1 - c0)`` float64 values of :func:`_merged`'s map in those
    rows and columns, from the people's ``terms`` at the cells' centres (``inf`` lethal)."""
    def box(r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        row, col = np.meshgrid(np.arange(r0, r1), np.arange(c0, c1), indexing="ij")
        return _cell_costs(model, terms, inflated, xs, ys, row, col)

    return box


def _true_length_full(scenario: Scenario, truth: SocialModel, robot, inflated: np.ndarray, order: list[int],
                      cost_weight: float) -> float:
    """:func:`_true_length` by the whole-map route: each leg's merged map made in full and
    :func:`plan_grid` on it (the reference it is tested and timed against)."""
    grid = scenario.grid()
    true_len = 0.0
    for start, goal, merged, _, _ in _legs(truth, scenario, robot, inflated, order):
        if goal is None or not _inside(grid, start, goal):
            return math.inf
        true_len += plan_grid(merged, grid, start, goal, cost_weight=cost_weight).length_m
    return true_len


def true_optimal_length(scenario: Scenario, truth: SocialModel | None = None, *, robot: RobotModel | None = None,
                        cost_weight: float = DEFAULT_COST_WEIGHT, search: str = "window") -> float:
    """``L_opt`` of ``scenario``'s task (m): the grid-optimal plan on ``truth``'s map (default
    ``thesis-truth``) through the true approach poses, what ``dL`` is measured against (decision 9).

    It depends on the scenario, the truth, the robot and ``cost_weight`` only, not on the robot's
    model: a caller scoring many models against one truth computes it once and passes it to
    :func:`plan_scenario_legs` (``true_optimal_length_m``), as the learners' reward does.

    ``search``: ``"window"`` (default) plans each leg with
    :func:`~torchprox.planning.grid_planner.plan_grid_window` from the map near the leg;
    ``"full"`` makes each leg's whole map and runs :func:`plan_grid` on it (several times slower,
    the same value to the last bit: the reference experiments/bench_reward.py times it against).

    Returns:
        The length in metres; ``inf`` when the truth leaves a person no approach pose.
    """
    from ..robot import default_robot

    check_instance("scenario", scenario, Scenario)
    truth = SocialModel.from_preset("thesis-truth", dtype=torch.float64) if truth is None else truth
    check_instance("truth", truth, SocialModel)
    check_choice("search", search, ("window", "full"))
    robot = default_robot() if robot is None else robot
    length = _true_length if search == "window" else _true_length_full
    return length(scenario, truth, robot, lethal_cells(scenario, robot), _visit_order(scenario, scenario.start),
                  float(cost_weight))


def _score_fields(score: dict[str, Any], success: bool, length: float) -> dict[str, Any]:
    def frac(key: str) -> float:
        return score[key] / length if success and length > 0 else 0.0

    return {"true_optimal_length_m": score["true_len"], "interaction_degree": float(score["ids"].sum()),
            "unacceptable_degree": score["ud"] if success else math.inf, "min_distance_m": score["min_dist"],
            "min_person_distance_m": score["min_centre"], "min_body_clearance_m": score["min_body"],
            "intimate_fraction": frac("intimate"), "personal_fraction": frac("personal"),
            "social_fraction": frac("social"), "space_compliance": frac("compliance")}


def score_plan(outcome: PlanOutcome, scored, scenario: Scenario, truth: SocialModel, *, robot: RobotModel | None = None,
               cost_weight: float = DEFAULT_COST_WEIGHT) -> PlanOutcome:
    """The same plan (:func:`plan_scenario_legs`' ``outcome`` and ``scored`` legs) scored against
    another ``truth``: ID, UD, the minimum distance, the band fractions and ``L_opt`` (so ``dL``)
    recomputed, the path and everything the robot planned kept.

    What a simulated person's noisy trial needs (docs/learning.md, "Simulated people"): the
    robot's plan depends only on its own model, the score on that day's boundaries, so the plan is
    made once per model and scored once per trial. ``robot`` and ``cost_weight`` must be those
    the plan was made with (default: the shipped robot, :data:`DEFAULT_COST_WEIGHT`).

    Returns:
        A new :class:`PlanOutcome`; equal to ``plan_scenario(..., truth=truth)``'s for the same
        arguments.

    Raises:
        InvalidInputError: ``truth`` is not a :class:`~torchprox.social.SocialModel`.
    """
    import dataclasses

    from ..robot import default_robot

    check_instance("truth", truth, SocialModel)
    check_instance("scenario", scenario, Scenario)
    robot = default_robot() if robot is None else robot
    inflated = lethal_cells(scenario, robot)
    order = _visit_order(scenario, scenario.start)
    score = _score(scenario, scored, truth, robot, inflated, order, float(cost_weight))
    return dataclasses.replace(outcome, **_score_fields(score, outcome.success, outcome.length_m))


def score_reward_terms(outcome: PlanOutcome, scored, scenario: Scenario, truth: SocialModel, *,
                       robot: RobotModel | None = None, cost_weight: float = DEFAULT_COST_WEIGHT,
                       ) -> tuple[float, float, float]:
    """``(interaction_degree, unacceptable_degree, dl)`` of :func:`score_plan`'s outcome for the
    same arguments, the same values to the last bit (tests/test_tasks.py), without its other
    measures: what eq. 4.4's reward needs per noisy trial. The legs' terms come from one call
    of the model (:func:`~torchprox.metrics.path_degrees`) and ``L_opt`` from
    :func:`_true_length`'s windowed search.

    Args:
        outcome, scored: :func:`plan_scenario_legs`' outcome and scored legs.
        scenario: the scenario planned.
        truth: the people's model to score against.
        robot, cost_weight: those the plan was made with (defaults as :func:`score_plan`).

    Returns:
        ``(ID, UD, dL)``; UD is ``inf`` for a failed plan, as in :class:`PlanOutcome`.
    """
    from ..metrics import path_degrees
    from ..robot import default_robot

    check_instance("truth", truth, SocialModel)
    check_instance("scenario", scenario, Scenario)
    robot = default_robot() if robot is None else robot
    ids = np.zeros(len(scenario.people))
    ud = 0.0
    if scored:
        per_leg, uds = path_degrees([p for p, _ in scored], scenario.people, np.stack([h for _, h in scored]), truth)
        for leg_ids, leg_ud in zip(per_leg, uds, strict=True):
            ids = np.maximum(ids, leg_ids)
            ud += leg_ud
    true_len = _true_length(scenario, truth, robot, lethal_cells(scenario, robot),
                            _visit_order(scenario, scenario.start), float(cost_weight))
    return float(ids.sum()), ud if outcome.success else math.inf, outcome.length_m - true_len


def _plan_leg(planner: Planner, merged: np.ndarray, static: StaticMap, start, goal, config: TRRTConfig,
              rng: np.random.Generator, cost_weight: float) -> tuple[Any, GridPlanResult, tuple[str, str] | None]:
    """One leg on ``merged``: ``(result or None, the grid optimum of the same map, failure)``.

    ``failure`` is ``(kind, details)`` when the leg cannot be planned at all (:func:`_blocked`: the
    result is then None) or the planner found no path (:func:`_why`), else None. A deterministic
    planner's result is the grid optimum itself (it plans exactly that); a seeded one draws from
    ``rng`` only when the leg can be planned, so the legs' random streams are those of the calls
    made."""
    grid = static.grid
    failure = _blocked(merged, grid, static.boxes, static.radius, start, goal, planner, config)
    ref = plan_grid(merged, grid, start, goal, cost_weight=cost_weight) if _inside(grid, start, goal) else \
        GridPlanResult(np.empty((0, 2)), False, math.inf, math.inf, 0.0)
    res = None
    if failure is None:
        res = planner.plan(merged, grid, start, goal, config=config, seed=rng, cost_weight=cost_weight) \
            if planner.seeded else ref
        if not res.success:
            failure = _why(merged, grid, static.radius, start, goal, planner, config, res)
    return res, ref, failure


def _plan_leg_window(model: SocialModel, terms, static: StaticMap, start, goal, cost_weight: float,
                     xs: torch.Tensor, ys: torch.Tensor) -> tuple[Any, GridPlanResult, None] | None:
    """:func:`_plan_leg` for the grid planner without the leg's whole map: the same result
    (path, objective, length) from :func:`~torchprox.planning.grid_planner.plan_grid_window` on
    the map's values near the leg (``terms``: the people seen from the leg's head point), or None
    where the leg fails (an end off the grid or lethal, no path), which :func:`_plan_leg` then
    plans and explains on the whole map."""
    t0 = time.perf_counter()
    grid = static.grid
    if not _inside(grid, start, goal):
        return None
    costs = _box_costs(model, terms, static.lethal, xs, ys)
    seen: dict[str, Any] = {}

    def box(r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        seen["box"], seen["values"] = (r0, r1, c0, c1), costs(r0, r1, c0, c1)
        return seen["values"]

    path, ok = plan_grid_window(box, grid, start, goal, cost_weight=cost_weight)
    if not ok:
        return None
    # the objective reads the map along the path only, which lies in the last box
    c = np.full(grid.shape, np.inf)
    r0, r1, c0, c1 = seen["box"]
    c[r0:r1, c0:c1] = seen["values"]
    ref = GridPlanResult(path, True, objective(path, c, grid, cost_weight), path_length(path),
                         time.perf_counter() - t0)
    return ref, ref, None


def _xy(p) -> str:
    return f"({float(p[0]):.2f}, {float(p[1]):.2f}) m"


def _inside(grid, *points) -> bool:
    return all(bool(cell_of(np.asarray(p, dtype=np.float64), grid)[2]) for p in points)


def _blocked(merged: np.ndarray, grid, occupancy: np.ndarray, radius: float, start, goal, planner: Planner,
             config: TRRTConfig) -> tuple[str, str] | None:
    """(kind, details) when the leg cannot be planned at all: its start or goal in collision
    (lethal on ``merged``: an obstacle inflated by ``radius`` m, or off the grid), or, for
    a cost-bounded planner (T-RRT), a goal costing more than ``c_max``; else None. The conditions under which
    :func:`plan_trrt` would raise (and :func:`plan_grid` fail) on the leg."""
    for kind, label, p in ((START_IN_COLLISION, "start", start), (GOAL_IN_COLLISION, "goal", goal)):
        row, col, inside = cell_of(np.asarray(p, dtype=np.float64), grid)
        if not bool(inside):
            x_min, x_max, y_min, y_max = grid.extent
            return kind, (f"the {label} {_xy(p)} lies outside the room's grid (x in [{x_min:g}, {x_max:g}), "
                          f"y in [{y_min:g}, {y_max:g}) m)")
        if not math.isfinite(float(merged[row, col])):
            return kind, f"the {label} {_xy(p)} lies {_what_blocks(occupancy, grid, radius, int(row), int(col))}"
    if planner.cost_bounded:
        c_goal = float(cost_at(merged, grid, np.asarray(goal, dtype=np.float64)))
        if c_goal > planner.max_cost(config):
            return NO_PATH_UNDER_C_MAX, (f"the goal {_xy(goal)} itself costs {c_goal:.3g} > c_max = "
                                         f"{config.c_max:g} (TRRTConfig.c_max)")
    return None


def _what_blocks(occupancy: np.ndarray, grid, radius: float, row: int, col: int) -> str:
    """Why the cell (row, col) is lethal, for a failure reason: in an obstacle (``occupancy`` the
    boxes' covering cells), or within the footprint's radius of an obstacle, of the walls, or of both."""
    if occupancy[row, col]:
        return "in an obstacle"
    near_box = bool(inflate_obstacles(occupancy, grid, radius, walls=False)[row, col])
    near_wall = bool(inflate_obstacles(np.zeros_like(occupancy), grid, radius, walls=True)[row, col])
    what = " and ".join(w for w, near in (("an obstacle", near_box), ("the room's walls", near_wall)) if near) \
        or "an obstacle"
    return (f"within the robot footprint's circumscribed radius ({radius:.2f} m) of {what}: no pose of the body "
            f"fits there")


def _why(merged: np.ndarray, grid, radius: float, start, goal, planner: Planner, config: TRRTConfig,
         res) -> tuple[str, str]:
    """(kind, details) of a planner's failure on a leg whose start and goal are free (module
    docstring, Failures): 4-connected components of the finite cells, then of the cells costing
    at most ``c_max``. Reads ``merged`` only: no random number, no effect on other legs."""
    from scipy import ndimage

    (r0, c0, _), (r1, c1, _) = (cell_of(np.asarray(p, dtype=np.float64), grid) for p in (start, goal))
    sr, sc, gr, gc = int(r0), int(c0), int(r1), int(c1)
    finite = np.isfinite(merged)
    labels, _ = ndimage.label(finite)
    if not planner.cost_bounded or labels[sr, sc] != labels[gr, gc]:
        return NO_COLLISION_FREE_PATH, (f"the obstacles, inflated by the robot footprint's circumscribed radius "
                                        f"({radius:.2f} m), separate the start {_xy(start)} from the goal {_xy(goal)}")
    c_max = float(config.c_max)
    labels, _ = ndimage.label(finite & (merged <= c_max))
    if merged[sr, sc] <= c_max:
        reached = {int(labels[sr, sc])}
    else:  # the root may cost more: its first edge (at most step long) leaves it for a cell under c_max
        xs, ys = (a.numpy() for a in grid.axes(torch.float64))
        near = (xs[None, :] - float(start[0])) ** 2 + (ys[:, None] - float(start[1])) ** 2 <= float(config.step) ** 2
        reached = {int(v) for v in np.unique(labels[near])} - {0}
    if int(labels[gr, gc]) not in reached:
        return NO_PATH_UNDER_C_MAX, (f"every way from the start {_xy(start)} to the goal {_xy(goal)} crosses cells "
                                     f"costing more than c_max = {c_max:g} (TRRTConfig.c_max): people block the way")
    searches = f" over {config.restarts} searches" if config.restarts > 1 else ""
    samples = f"{res.iterations} sample{'' if res.iterations == 1 else 's'}"
    return ITERATION_BUDGET_EXHAUSTED, (f"T-RRT drew {samples}{searches} (TRRTConfig.max_iterations = "
                                        f"{config.max_iterations} per search) without reaching the goal {_xy(goal)}, "
                                        f"though a way under c_max = {c_max:g} exists: raise max_iterations or try "
                                        f"another seed")


def _concat(paths: list[np.ndarray]) -> np.ndarray:
    parts = [p for p in paths if len(p)]
    if not parts:
        return np.zeros((0, 2))
    out = [parts[0]]
    for p in parts[1:]:
        out.append(p[1:] if np.allclose(p[0], out[-1][-1]) else p)
    return np.concatenate(out)
