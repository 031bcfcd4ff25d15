"""Closed-loop social navigation among people who walk (``docs/crowd.md``).

The thesis plans once in a fixed scene; here the robot drives through a crowd that moves and
reacts to it, replanning on the current social map, and the episode is scored as the field's
benchmarks score it (Francis et al. 2023; SocNavBench; HuNavSim).

People
    Simulated with the social-force model of the ``socialforce`` package (S. Kreiss, PyTorch;
    Helbing and Molnar 1995, with the elliptical pedestrian potential of Moussaid/Johansson and a
    field of view): every person heads for their next waypoint (:class:`~torchprox.scenarios.Walk`)
    at their preferred speed, pushed off each other, the robot (a pedestrian to them) and the
    walls and obstacle boxes (``PedSpacePotential`` on their outlines, sampled every 0.1 m). A
    person without waypoints walks on along their initial velocity and leaves the scene at the
    room's edge (within 0.8 m of it); one who reaches their last waypoint leaves there (a door), unless they loop;
    a standing person (no walk, no velocity) holds their place. Steps of ``1 / people_hz`` s,
    each integrated in two leapfrog sub-steps.

The robot (:class:`PepperLimits`)
    A holonomic base within Pepper's limits (NAOqi ALMotion's maxima, as qiBullet's
    ``PepperVirtual`` states them): 0.55 m/s, 0.55 m/s^2, 2.0 rad/s, 3.0 rad/s^2. Every
    ``1 / replan_hz`` s it plans from where it is to its goal on the merged map of the current
    people: the cost model's social cost (:class:`CostModel`), ``inf`` in the walls and boxes
    inflated by the footprint's circumscribed radius (:func:`~torchprox.planning.tasks.lethal_cells`)
    and in a disc of ``PERSON_RADIUS`` + that radius about every person (the robot's obstacle
    layer sees bodies whatever the social model; its own cell excepted, so that it can always
    plan away). The grid planner (default) or T-RRT plans; a failed plan makes it brake. Between
    plans a pure-pursuit controller follows the path (0.5 m look-ahead), slowing to stop at the
    goal, its velocity change and turn rate limited each step.

An episode (:func:`run_episode`) ends at the goal (within ``goal_tolerance_m``), at a collision
(a person's body, a disc of ``PERSON_RADIUS``, touches the robot's footprint rectangle, checked
at five points of every step) or at ``duration_s`` (timeout). Everything is seeded: the same
scenario, model and seed give the same episode, bit for bit, on one machine.

Measures (:data:`RECORD_KEYS`, docs/crowd.md): see :func:`run_episode`.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import torch

from .costmap import Grid, social_cost_map
from .errors import InvalidInputError, require_extra
from .metrics import (
    COMPLIANCE_RADIUS,
    INTIMATE_BAND,
    PERSON_RADIUS,
    PERSONAL_BAND,
    trajectory_normalised_distance,
)
from .planning.grid_planner import plan_grid
from .planning.objective import DEFAULT_COST_WEIGHT, cell_of
from .planning.planners import PLANNERS, Planner
from .planning.tasks import lethal_cells
from .planning.trrt import TRRTConfig
from .scenarios import MIN_CLEARANCE, CrowdSettings, Scenario
from .social import SocialModel
from .validate import FieldChecks, brief, check_choice, check_instance, check_int, check_number

if TYPE_CHECKING:
    from .robot import RobotModel

__all__ = ["BASELINE_MODELS", "RECORD_KEYS", "CostModel", "Episode", "NoSocialCost", "PepperLimits",
           "SocialCost", "cost_model", "footprint_distance", "optimal_length", "run_episode", "step_min_distance",
           "time_to_collision"]

#: The cost models every comparison names (besides model files and presets).
BASELINE_MODELS = ("none", "ros-proxemic", "thesis-initial")
#: The keys of an episode's record (``episodes.json``), in order.
RECORD_KEYS = ("model", "seed", "success", "collision", "timeout", "time_to_goal_s", "path_length_m", "spl",
               "min_person_distance_m", "min_ttc_s", "space_compliance", "intimate_time_fraction",
               "personal_time_fraction", "mean_jerk", "interaction_degree", "unacceptable_degree")

_LOOKAHEAD = 0.5  # m: pure pursuit's look-ahead along the path
_WAYPOINT_REACHED = 0.5  # m: a walker turns to their next waypoint this close to it
_EDGE = 0.8  # m: a walker without waypoints leaves the scene this close to the room's edge (the walls'
# potential holds a walker pressing toward them about 0.65 m off)
_DEFAULT_WALK_SPEED = 1.2  # m/s: a walker's preferred speed when neither the walk nor the velocity gives one
_STANDING_SPEED = 1e-6  # m/s: socialforce caps speeds at 1.3 x this, so a standing person holds their place
_GUARD_HORIZON = 1.0  # s: the safety layer's look-ahead (a braking robot stops within 1 s at 0.55 m/s^2)
_GUARD_RADIUS = 0.6  # m: centre distance the safety layer keeps free (bodies touch at 0.41-0.52 m)


@dataclass(frozen=True)
class PepperLimits:
    """The base's limits (NAOqi ALMotion's maxima for Pepper: ``MaxVelXY`` 0.55 m/s, ``MaxAccXY``
    0.55 m/s^2, ``MaxVelTheta`` 2.0 rad/s, ``MaxAccTheta`` 3.0 rad/s^2; qiBullet's ``PepperVirtual``
    uses the same). Pepper's base is omnidirectional, so the controller sets a velocity vector.

    Attributes:
        max_speed: m/s (> 0). max_accel: m/s^2 (> 0), the cap on the velocity's change.
        max_yaw_rate: rad/s (> 0). max_yaw_accel: rad/s^2 (> 0).

    Raises:
        InvalidInputError: a limit that is not a positive finite number.
    """

    max_speed: float = 0.55
    max_accel: float = 0.55
    max_yaw_rate: float = 2.0
    max_yaw_accel: float = 3.0

    def __post_init__(self) -> None:
        f = FieldChecks(self)
        for name in ("max_speed", "max_accel", "max_yaw_rate", "max_yaw_accel"):
            f.number(name, lo=0.0, lo_open=True)


class CostModel(Protocol):
    """What the loop plans with: ``cost_map(people, head, grid)`` gives the (H, W) float64 social
    cost (dimensionless, in our units: a lone person's centre costs the amplitude ``A``) of the
    people ((N, 7) float64 tensor) seen from the head floor point ``head`` ((2,) m) on ``grid``."""

    def cost_map(self, people: torch.Tensor, head: torch.Tensor, grid: Grid) -> np.ndarray: ...


class NoSocialCost:
    """The ``none`` model: no social cost at all (obstacles and bodies only)."""

    def cost_map(self, people: torch.Tensor, head: torch.Tensor, grid: Grid) -> np.ndarray:
        """(H, W) zeros."""
        return np.zeros(grid.shape)


class SocialCost:
    """A :class:`~torchprox.social.SocialModel` as a :class:`CostModel` (eq. 3.1, evaluated in the
    model's dtype, returned as float64)."""

    def __init__(self, model: SocialModel) -> None:
        self.model = check_instance("model", model, SocialModel)

    def cost_map(self, people: torch.Tensor, head: torch.Tensor, grid: Grid) -> np.ndarray:
        """(H, W) social cost of ``people`` seen from ``head`` (decision 14)."""
        if not len(people):
            return np.zeros(grid.shape)
        m = self.model
        with torch.no_grad():
            c = social_cost_map(m, people.to(m.dtype), head.to(m.dtype), grid)
        return c.double().cpu().numpy()


def cost_model(spec: str, *, device: torch.device | str | None = None) -> tuple[str, Any]:
    """``(name, CostModel)`` for a ``--models`` entry: ``none``, ``ros-proxemic`` (ROS
    ``social_navigation_layers``' ProxemicLayer, :mod:`torchprox.proxemic_layer`), a preset name
    (``thesis-initial``, ...), or a model file (any :func:`torchprox.load_model` reads; named by
    its stem). The fuzzy models run in float32 (the planning map needs no more).

    Raises:
        InvalidInputError: none of these.
    """
    from .social import PRESETS

    if not isinstance(spec, str) or not spec:
        raise InvalidInputError(f"model: must be a name or a file, got {brief(spec)}")
    if spec == "none":
        return spec, NoSocialCost()
    if spec == "ros-proxemic":
        from .proxemic_layer import ProxemicLayer

        return spec, ProxemicLayer()
    if spec in PRESETS and not Path(spec).exists():
        return spec, SocialCost(SocialModel.from_preset(spec, dtype=torch.float32, device=device))
    path = Path(spec)
    if not path.exists():
        raise InvalidInputError(f"model: {spec!r} is neither none, ros-proxemic, a preset "
                                f"({', '.join(sorted(PRESETS))}) nor an existing model file")
    from .export import load_model

    loaded = load_model(path)
    if not isinstance(loaded, SocialModel):
        raise InvalidInputError(f"model: {spec!r} holds a {type(loaded).__name__}, not a SocialModel (a FIS alone "
                                "has no personal space to plan with)")
    return path.stem, SocialCost(loaded.to(dtype=torch.float32, device=device))


@dataclass
class Episode:
    """One closed-loop episode: its record and its trajectories.

    Attributes:
        record: the measures, keyed by :data:`RECORD_KEYS`, plus ``scenario``, ``planner``,
            ``end`` (``"goal"``, ``"collision"``, ``"timeout"``), ``steps``, ``replans``,
            ``failed_plans`` and ``wall_s`` (the seconds it took: the one entry that differs
            between two runs of the same episode).
        times: (T,) s, from 0 in steps of ``1 / people_hz``.
        robot: (T, 3) robot pose ``[x m, y m, yaw rad]``.
        people: (T, N, 4) ``[x m, y m, vx m/s, vy m/s]`` of every person of the scenario.
        present: (T, N) bool: in the scene (not yet left).
        plans: ``(time s, (P, 2) path m)`` of every successful plan.
        maps: ``(time s, (H, W) float32 social cost)`` of the model at every replan (the costs
            it planned on, before the walls and the people's bodies are made lethal), kept only
            with ``run_episode(..., keep_maps=True)``; empty otherwise.
    """

    record: dict[str, Any]
    times: np.ndarray
    robot: np.ndarray
    people: np.ndarray
    present: np.ndarray
    plans: list[tuple[float, np.ndarray]] = field(default_factory=list)
    maps: list[tuple[float, np.ndarray]] = field(default_factory=list)


def optimal_length(scenario: Scenario, robot: RobotModel | None = None) -> float:
    """SPL's ``L_opt`` (m): the shortest collision-free length from the scenario's start to within
    ``goal_tolerance_m`` of its goal past the walls and boxes alone: the grid planner's shortest
    path (cost weight 0, on :func:`~torchprox.planning.tasks.lethal_cells`), string-pulled through
    free cells (so an open room's is the straight line, without the lattice's detour), less the
    tolerance, where an episode ends (exact when the last ``goal_tolerance_m`` is straight).
    ``inf`` where no path exists."""
    grid = scenario.grid()
    lethal = lethal_cells(scenario, robot)
    res = plan_grid(np.where(lethal, np.inf, 0.0), grid, scenario.start, scenario.goal, cost_weight=0.0)
    if not res.success:
        return math.inf
    path = _string_pull(np.asarray(res.path, dtype=np.float64), lethal, grid)
    tolerance = (scenario.crowd or CrowdSettings()).goal_tolerance_m
    return max(0.0, float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) - tolerance)


def _sample(a, b, spacing: float) -> np.ndarray:
    """Points from ``a`` to ``b`` (both included), at most ``spacing`` m apart, at least two."""
    return np.linspace(a, b, max(2, math.ceil(math.dist(a, b) / spacing) + 1))


def _string_pull(path: np.ndarray, lethal: np.ndarray, grid: Grid, step: float = 0.02) -> np.ndarray:
    """``path`` with every vertex skipped that a straight line through free cells (sampled every
    ``step`` m) can skip, from the start on: the lattice path's any-angle shortening (an empty
    room's start-goal line, for one)."""
    def free(a: np.ndarray, b: np.ndarray) -> bool:
        rows, cols, _ = cell_of(_sample(a, b, step), grid)
        return not lethal[rows, cols].any()

    out, i = [path[0]], 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not free(path[i], path[j]):
            j -= 1
        out.append(path[j])
        i = j
    return np.asarray(out)


def _outlines(scenario: Scenario, spacing: float = 0.1) -> list[torch.Tensor]:
    """The room's four walls and each box's outline as point lists (socialforce's boundaries)."""
    w, h = scenario.room

    def seg(a, b) -> np.ndarray:
        return _sample(a, b, spacing)

    walls = [seg((0, 0), (w, 0)), seg((w, 0), (w, h)), seg((w, h), (0, h)), seg((0, h), (0, 0))]
    for (x0, y0), (x1, y1) in scenario.obstacles:
        walls.append(np.concatenate([seg((x0, y0), (x1, y0)), seg((x1, y0), (x1, y1)), seg((x1, y1), (x0, y1)),
                                     seg((x0, y1), (x0, y0))]))
    return [torch.tensor(p, dtype=torch.float32) for p in walls]


def footprint_distance(centres: np.ndarray, pose: np.ndarray, box: tuple[float, float, float, float]) -> np.ndarray:
    """(N,) distance (m) from points ``centres`` (N, 2) to the footprint rectangle ``box`` =
    ``(x_min, x_max, y_min, y_max)`` m of the base frame at ``pose`` ``(x m, y m, yaw rad)``; 0 inside.
    A person collides when theirs is below ``PERSON_RADIUS``."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    rel = centres - pose[:2]
    u = rel[:, 0] * c + rel[:, 1] * s
    v = rel[:, 1] * c - rel[:, 0] * s
    x_min, x_max, y_min, y_max = box
    gx = np.maximum(np.maximum(x_min - u, 0.0), u - x_max)
    gy = np.maximum(np.maximum(y_min - v, 0.0), v - y_max)
    return np.hypot(gx, gy)


def step_min_distance(r0, r1, q0, q1) -> np.ndarray:
    """(N,) least centre distance over a step in which the robot moves r0 -> r1 and each person
    q0 -> q1 ((N, 2)), both in straight lines at constant speed (exact)."""
    d0 = q0 - r0
    dd = (q1 - q0) - (r1 - r0)
    a = (dd * dd).sum(-1)
    t = np.where(a > 0, np.clip(-(d0 * dd).sum(-1) / np.where(a > 0, a, 1.0), 0.0, 1.0), 0.0)
    return np.linalg.norm(d0 + t[:, None] * dd, axis=-1)


def time_to_collision(p: np.ndarray, v: np.ndarray, radius: float = MIN_CLEARANCE) -> float:
    """Least time (s) until any relative position ``p`` (N, 2) m moving at ``v`` (N, 2) m/s comes
    within ``radius`` m (default 0.45: bodies as discs); 0 if one is within already, ``inf`` if
    none is on a collision course."""
    if not len(p):
        return math.inf
    c = (p * p).sum(-1) - radius**2
    if (c <= 0).any():
        return 0.0
    a = (v * v).sum(-1)
    b = 2.0 * (p * v).sum(-1)
    disc = b * b - 4.0 * a * c
    ok = (a > 0) & (b < 0) & (disc >= 0)
    if not ok.any():
        return math.inf
    t = (-b[ok] - np.sqrt(disc[ok])) / (2.0 * a[ok])
    return float(t.min())


class _Crowd:
    """The people's side of the loop: socialforce's simulator over the present people and the robot."""

    def __init__(self, scenario: Scenario, settings: CrowdSettings, rng: np.random.Generator) -> None:
        # the maintained social-force package (docs/crowd.md says why this one)
        socialforce = require_extra("socialforce", "crowd", "the walking people of torchprox.crowd")

        self.scenario = scenario
        people = scenario.people.numpy()
        n = len(people)
        w, h = scenario.room
        walks = scenario.walks or (None,) * n
        jitter = rng.uniform(-1.0, 1.0, (n, 2)) * settings.position_jitter_m
        speed_scale = 1.0 + rng.uniform(-1.0, 1.0, n) * settings.speed_jitter
        self.pos = np.clip(people[:, :2] + jitter, 0.3, [w - 0.3, h - 0.3])
        for i in range(n):  # a jittered start never puts a person on the robot's start or goal
            for p in (scenario.start, scenario.goal):
                if p is not None and math.dist(self.pos[i], p) < MIN_CLEARANCE + 0.3:
                    self.pos[i] = people[i, :2]
        self.vel = people[:, 2:4].copy()
        self.heading = people[:, 4].copy()
        self.factors = people[:, 5:7].copy()
        self.waypoints: list[tuple[tuple[float, float], ...]] = [()] * n
        self.loop = np.zeros(n, dtype=bool)
        self.target = np.zeros(n, dtype=int)
        self.speed = np.full(n, _STANDING_SPEED)
        self.far = np.full((n, 2), np.nan)
        for i in range(n):
            walk = walks[i]
            v0 = float(np.hypot(*self.vel[i]))
            if walk is not None and walk.waypoints:
                self.waypoints[i] = walk.waypoints
                self.loop[i] = walk.loop
                self.speed[i] = (walk.speed or v0 or _DEFAULT_WALK_SPEED) * speed_scale[i]
            elif v0 > 0:  # a constant-velocity walker: heads far along their initial direction
                self.speed[i] = (walk.speed if walk is not None and walk.speed else v0) * speed_scale[i]
                self.far[i] = self.pos[i] + self.vel[i] / v0 * 1e3
                self.vel[i] *= self.speed[i] / v0
        self.standing = np.array([not self.waypoints[i] and np.isnan(self.far[i, 0]) for i in range(n)], dtype=bool)
        self.present = np.ones(n, dtype=bool)
        self.acc = np.zeros((n, 2))
        dt = 1.0 / settings.people_hz
        self.walls = _outlines(scenario)
        self.space = socialforce.potentials.PedSpacePotential(list(self.walls))
        self.heading = people[:, 4].copy()
        self.sim = socialforce.Simulator(ped_space=self.space, delta_t=dt / 2, oversampling=1)
        self._update_headings()

    def destinations(self) -> np.ndarray:
        dest = self.far.copy()
        for i, pts in enumerate(self.waypoints):
            if pts:
                dest[i] = pts[self.target[i]]
        return dest

    def _update_headings(self) -> None:
        """A walker's heading is their direction of motion (above 0.1 m/s), else their last one."""
        moving = np.hypot(self.vel[:, 0], self.vel[:, 1]) > 0.1
        self.heading = np.where(moving, np.arctan2(self.vel[:, 1], self.vel[:, 0]), self.heading)

    def tensor(self) -> torch.Tensor:
        """(N_present, 7) float64 people as the cost models see them (headings as of the last step)."""
        rows = np.concatenate([self.pos, self.vel, self.heading[:, None], self.factors], 1)[self.present]
        return torch.from_numpy(rows)

    def step(self, robot_poses: list[np.ndarray], robot_v: np.ndarray, box: tuple[float, float, float, float]) -> None:
        """Advance the present people by one step: two socialforce sub-steps (``oversampling=1``
        each), the robot among them twice over, as a pedestrian (the anticipating ped-ped
        potential) and as its footprint's outline (a boundary: the strong, short-range potential
        of walls). Before each sub-step the robot's row is set to its own pose then
        (``robot_poses``: (x, y, yaw) at the start of each sub-step) and velocity ``robot_v``, so
        that no force of the crowd's moves it (the controller does)."""
        idx = np.flatnonzero(self.present)
        dest = self.destinations()[idx]
        rows = np.zeros((len(idx) + 1, 10))
        rows[:-1, 0:2], rows[:-1, 2:4], rows[:-1, 4:6] = self.pos[idx], self.vel[idx], self.acc[idx]
        rows[:-1, 6:8], rows[:-1, 8], rows[:-1, 9] = dest, 0.5, self.speed[idx]
        rows[-1, 6:8], rows[-1, 8], rows[-1, 9] = np.nan, 0.5, max(float(np.hypot(*robot_v)), _STANDING_SPEED)
        state = torch.tensor(rows, dtype=torch.float32)
        for pose in robot_poses:
            self.space.space = [*self.walls, torch.tensor(_outline(pose, box), dtype=torch.float32)]
            state[-1, 0:2] = torch.tensor(pose[:2], dtype=torch.float32)
            state[-1, 2:4] = torch.tensor(robot_v, dtype=torch.float32)
            state[-1, 4:6] = 0.0
            with torch.no_grad():
                state = self.sim(state)
        out = state.double().numpy()
        stand = self.standing[idx]
        new_pos, new_vel = out[:-1, 0:2], out[:-1, 2:4]
        new_pos[stand], new_vel[stand] = self.pos[idx][stand], 0.0
        self.pos[idx], self.vel[idx], self.acc[idx] = new_pos, new_vel, out[:-1, 4:6]
        self._update_headings()
        w, h = self.scenario.room
        for i in idx:
            pts = self.waypoints[i]
            if pts and math.dist(self.pos[i], pts[self.target[i]]) < _WAYPOINT_REACHED:
                if self.target[i] + 1 < len(pts):
                    self.target[i] += 1
                elif self.loop[i]:
                    self.target[i] = 0
                else:
                    self.present[i] = False  # reached the door
            x, y = self.pos[i]
            if min(x, y, w - x, h - y) < 0.0:
                self.present[i] = False  # out of the room
            elif not pts and not self.standing[i]:
                # a walker without waypoints leaves by the edge they walk toward (the walls' push
                # keeps them from reaching it)
                vx, vy = self.vel[i]
                if (x < _EDGE and vx < 0) or (w - x < _EDGE and vx > 0) or (y < _EDGE and vy < 0) \
                        or (h - y < _EDGE and vy > 0):
                    self.present[i] = False


def _outline(pose: np.ndarray, box: tuple[float, float, float, float], spacing: float = 0.05) -> np.ndarray:
    """(P, 2) points every ``spacing`` m along the footprint rectangle at ``pose`` (x, y, yaw)."""
    x_min, x_max, y_min, y_max = box
    corners = [(x_min, y_min), (x_max, y_min), (x_max, y_max), (x_min, y_max), (x_min, y_min)]
    pts = np.concatenate([_sample(a, b, spacing)[:-1] for a, b in itertools.pairwise(corners)])
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return pose[:2] + pts @ np.array([[c, s], [-s, c]])


def _guard(pos: np.ndarray, vel: np.ndarray, new_vel: np.ndarray, centres: np.ndarray, velocities: np.ndarray,
           limits: PepperLimits, dt: float) -> np.ndarray:
    """The safety layer between plans (a collision monitor's slow-down zone) for the people who
    walk: the largest fraction (1, 3/4, 1/2, 1/4, else 0) of ``new_vel`` under which, people keeping
    their velocities for :data:`_GUARD_HORIZON` s, no centre comes within :data:`_GUARD_RADIUS` of
    the robot's while approaching it; the velocity then changes toward it within the acceleration
    limit, as every change does."""
    if not len(centres):
        return new_vel
    ts = np.linspace(dt, _GUARD_HORIZON, round(_GUARD_HORIZON / dt))
    now = np.linalg.norm(centres - pos, axis=1)
    for frac in (1.0, 0.75, 0.5, 0.25):  # else: 0
        v = new_vel * frac
        rel = (centres[None] + ts[:, None, None] * velocities[None]) - (pos + ts[:, None, None] * v)
        d = np.linalg.norm(rel, axis=-1)
        # only an approach counts: a person already close may be left (distance growing)
        if not ((d < _GUARD_RADIUS) & (d < now[None] + 1e-9)).any():
            break
    else:
        v = np.zeros(2)
    return _accelerate(vel, v, limits, dt)  # slowing down obeys the acceleration limit too


def _accelerate(vel: np.ndarray, want: np.ndarray, limits: PepperLimits, dt: float) -> np.ndarray:
    """The velocity after one step from ``vel`` toward ``want`` (m/s), its change capped at
    ``max_accel * dt``."""
    dv = want - vel
    n = float(np.hypot(*dv))
    cap = limits.max_accel * dt
    return vel + (dv if n <= cap else dv * (cap / n))


def _body_mask(xs: np.ndarray, ys: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """(H, W) bool: cell centres within ``radius`` of any of ``centres`` (N, 2)."""
    mask = np.zeros((len(ys), len(xs)), dtype=bool)
    for cx, cy in centres:
        cols = np.flatnonzero(np.abs(xs - cx) <= radius)
        rows = np.flatnonzero(np.abs(ys - cy) <= radius)
        if len(cols) and len(rows):
            d2 = (xs[cols][None, :] - cx) ** 2 + (ys[rows][:, None] - cy) ** 2
            mask[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1] |= d2 <= radius * radius
    return mask


def _follow(path: np.ndarray | None, pos: np.ndarray, vel: np.ndarray, limits: PepperLimits, dt: float) -> np.ndarray:
    """The velocity (2,) m/s after one step of pure pursuit on ``path`` (None: brake), limited in
    speed and in change per step."""
    if path is None or len(path) < 2:
        want = np.zeros(2)
    else:
        seg = np.diff(path, axis=0)
        lengths = np.linalg.norm(seg, axis=1)
        rel = pos - path[:-1]
        t = np.clip((rel * seg).sum(1) / np.where(lengths > 0, lengths**2, 1.0), 0.0, 1.0)
        near = path[:-1] + t[:, None] * seg
        k = int(np.argmin(np.linalg.norm(near - pos, axis=1)))
        along = np.concatenate([[0.0], np.cumsum(lengths)])
        s = along[k] + t[k] * lengths[k]
        remaining = along[-1] - s
        s_target = min(s + _LOOKAHEAD, along[-1])
        j = min(int(np.searchsorted(along, s_target, side="right")) - 1, len(seg) - 1)
        frac = 0.0 if lengths[j] == 0 else (s_target - along[j]) / lengths[j]
        target = path[j] + frac * seg[j]
        d = target - pos
        dn = float(np.hypot(*d))
        speed = min(limits.max_speed, math.sqrt(2.0 * limits.max_accel * max(remaining, 0.0)))
        want = np.zeros(2) if dn < 1e-9 else d / dn * min(speed, dn / dt)
    return _accelerate(vel, want, limits, dt)


def _turn(yaw: float, rate: float, vel: np.ndarray, limits: PepperLimits, dt: float) -> tuple[float, float]:
    """(yaw rad, yaw rate rad/s) after one step of turning toward the direction of motion."""
    if float(np.hypot(*vel)) < 0.05:
        want_rate = 0.0
    else:
        err = math.remainder(math.atan2(vel[1], vel[0]) - yaw, 2 * math.pi)
        want_rate = max(-limits.max_yaw_rate, min(limits.max_yaw_rate, err / dt))
    d = max(-limits.max_yaw_accel * dt, min(limits.max_yaw_accel * dt, want_rate - rate))
    rate = rate + d
    return math.remainder(yaw + rate * dt, 2 * math.pi), rate


def run_episode(scenario: Scenario, model: CostModel, *, name: str = "model", seed: int = 0, planner: str = "grid",
                robot: RobotModel | None = None, truth: SocialModel | None = None, limits: PepperLimits | None = None,
                trrt_config: TRRTConfig | None = None, optimal_length_m: float | None = None,
                keep_maps: bool = False) -> Episode:
    """Drive the robot from the scenario's start to its goal among its walking people (module
    docstring), replanning with ``model``'s social map, and score the episode.

    Args:
        scenario: a ``cross`` :class:`~torchprox.scenarios.Scenario`; its ``crowd`` settings (default
            :class:`~torchprox.scenarios.CrowdSettings`) give the rates, time limit and jitter.
        model: the :class:`CostModel` the robot plans with (:func:`cost_model` makes one).
        name: the model's name in the record.
        seed: the episode's seed: the people's jittered starts and speeds, and T-RRT's samples.
        planner: a name of :data:`~torchprox.planning.PLANNERS`: ``"grid"`` (grid-optimal, default)
            or ``"trrt"``.
        robot: the :class:`~torchprox.robot.RobotModel` (footprint, head; default the shipped one).
        truth: the people's true model, for ID and UD only (default ``thesis-truth``); no planner
            sees it.
        limits: the base's :class:`PepperLimits`.
        trrt_config: T-RRT's settings (default: ``TRRTConfig(perturb_iterations=300)``, a fifth of
            the smoother's perturbations: a plan lives for one replanning period).
        optimal_length_m: SPL's ``L_opt`` (default :func:`optimal_length`, computed here).
        keep_maps: keep the model's social cost map of every replan in :attr:`Episode.maps`
            (for a bag: :func:`torchprox.ros.bag.write_bag`; 0.1 MB a map on a 80 x 300 grid).

    Returns:
        An :class:`Episode`. Its record holds, over the steps until the end:

        * ``success`` (reached the goal), ``collision``, ``timeout``; ``time_to_goal_s`` (None
          unless success); ``path_length_m`` (driven); ``spl`` = success x ``L_opt / max(L, L_opt)``;
        * ``min_person_distance_m``: the least centre distance to a present person (exact over
          each step's straight-line motion of both); ``min_ttc_s``: the least time to collision of
          bodies as discs of 0.45 m at constant velocities (None: never on a collision course);
        * ``space_compliance``: the fraction of steps with a person's centre within 0.5 m;
          ``intimate_time_fraction`` (nearest centre < 0.45 m) and ``personal_time_fraction``
          (0.45-1.2 m), HuNavSim's bands;
        * ``mean_jerk``: the mean norm of the robot's jerk (m/s^3), third differences of its position;
        * ``interaction_degree`` and ``unacceptable_degree``: ID and UD (docs/metrics.md) along the
          trajectory against the truth with every step's people and perception range:
          ``ID = sum_i clip(3 - min_t r_i, 0, 1)``, ``UD = sum_i sum_t max(0, 2 - r_i(t)) ds_t``.

    Raises:
        InvalidInputError: not a ``cross`` scenario, a model without ``cost_map``, a bad planner,
            seed, robot, truth, limits, T-RRT config or ``optimal_length_m``.

    Examples:
        Across a standing group and its passers-by with the ROS proxemic layer's costs (the
        first 5 s; ``torchprox crowd`` runs whole episodes for several models):

        >>> from dataclasses import replace
        >>> from torchprox.scenarios import builtin_scenario
        >>> scene = builtin_scenario("crowd-group")
        >>> scene = replace(scene, crowd=replace(scene.crowd, duration_s=5.0))
        >>> name, model = cost_model("ros-proxemic")
        >>> ep = run_episode(scene, model, name=name, seed=0)
        >>> ep.record["end"], ep.record["steps"], ep.robot.shape, ep.people.shape   # 10 Hz, 8 people
        ('timeout', 50, (51, 3), (51, 8, 4))
        >>> ep.record["collision"], round(ep.record["path_length_m"], 1) <= 0.55 * 5.0
        (False, True)
    """
    from .robot import RobotModel, default_robot

    check_instance("scenario", scenario, Scenario)
    if scenario.task != "cross" or scenario.goal is None:
        raise InvalidInputError(f"scenario: the closed loop drives start to goal (task 'cross'), got task "
                                f"{scenario.task!r}")
    if not callable(getattr(model, "cost_map", None)):
        raise InvalidInputError(f"model: must have cost_map(people, head, grid) (a torchprox.crowd.CostModel), "
                                f"got {brief(model)}")
    check_choice("planner", planner, tuple(PLANNERS))
    chosen = PLANNERS[planner]
    seed = check_int("seed", seed, at_least=0)
    if not isinstance(name, str) or not name:
        raise InvalidInputError(f"name: must be a non-empty string, got {brief(name)}")
    settings = scenario.crowd or CrowdSettings()
    robot = default_robot() if robot is None else check_instance("robot", robot, RobotModel)
    truth = SocialModel.from_preset("thesis-truth", dtype=torch.float64) if truth is None else \
        check_instance("truth", truth, SocialModel)
    limits = PepperLimits() if limits is None else check_instance("limits", limits, PepperLimits)
    trrt_config = TRRTConfig(perturb_iterations=300) if trrt_config is None else \
        check_instance("trrt_config", trrt_config, TRRTConfig)
    if optimal_length_m is not None:
        check_number("optimal_length_m", optimal_length_m, lo=0.0, finite=False)
    wall0 = time.perf_counter()
    grid = scenario.grid()
    xs, ys = (a.numpy() for a in grid.axes(torch.float64))
    static = lethal_cells(scenario, robot)
    fp = robot.footprint()
    box = (float(fp.x_min), float(fp.x_max), float(fp.y_min), float(fp.y_max))
    body = PERSON_RADIUS + float(fp.circumscribed_radius)
    l_opt = optimal_length(scenario, robot) if optimal_length_m is None else float(optimal_length_m)
    rng = np.random.default_rng(seed)
    crowd = _Crowd(scenario, settings, rng)
    trrt_rng = np.random.default_rng([seed, 1])

    dt = 1.0 / settings.people_hz
    replan_every = max(1, round(settings.people_hz / settings.replan_hz))
    n_steps = math.ceil(settings.duration_s * settings.people_hz - 1e-9)
    goal = np.asarray(scenario.goal, dtype=np.float64)
    pos = np.asarray(scenario.start, dtype=np.float64)
    vel = np.zeros(2)
    yaw, rate = float(scenario.yaw), 0.0
    n = len(scenario.people)
    times, poses, ppl, present, vels = [0.0], [(pos[0], pos[1], yaw)], [np.concatenate([crowd.pos, crowd.vel], 1)], \
        [crowd.present.copy()], [vel.copy()]
    heads: list[np.ndarray] = []
    full_people: list[np.ndarray] = []
    plans: list[tuple[float, np.ndarray]] = []
    maps: list[tuple[float, np.ndarray]] = []
    path: np.ndarray | None = None
    replans = failed = 0
    min_dist, min_ttc = math.inf, math.inf
    end = "timeout"

    def head_of(p: np.ndarray, theta: float) -> torch.Tensor:
        return robot.head_floor_position(torch.tensor([p[0], p[1], theta], dtype=torch.float64))

    def snapshot() -> None:
        heads.append(head_of(pos, yaw).numpy())
        rows = np.concatenate([crowd.pos, crowd.vel, crowd.heading[:, None], crowd.factors], 1)
        full_people.append(rows)

    snapshot()
    for k in range(n_steps):
        if k % replan_every == 0:
            people_now = crowd.tensor()
            merged = _planning_map(model, name, people_now, head_of(pos, yaw), grid, static,
                                   _body_mask(xs, ys, people_now[:, :2].numpy(), body), pos,
                                   keep=maps if keep_maps else None, at=k * dt)
            replans += 1
            path = _replan(chosen, merged, grid, pos, goal, trrt_config, trrt_rng)
            if path is not None:
                plans.append((k * dt, path))
            else:
                failed += 1
        new_vel = _follow(path, pos, vel, limits, dt)
        here = np.flatnonzero(crowd.present & ~crowd.standing)  # the plan keeps off those who stand
        new_vel = _guard(pos, vel, new_vel, crowd.pos[here], crowd.vel[here], limits, dt)
        new_pos = pos + 0.5 * (vel + new_vel) * dt
        new_yaw, rate = _turn(yaw, rate, new_vel, limits, dt)
        q0 = crowd.pos.copy()
        was = crowd.present.copy()
        half = (pos + 0.5 * (new_pos - pos), yaw + 0.5 * math.remainder(new_yaw - yaw, 2 * math.pi))
        crowd.step([np.array([pos[0], pos[1], yaw]), np.array([half[0][0], half[0][1], half[1]])],
                   0.5 * (vel + new_vel), box)
        idx = np.flatnonzero(was)
        hit = False
        if len(idx):
            d = step_min_distance(pos, new_pos, q0[idx], crowd.pos[idx])
            min_dist = min(min_dist, float(d.min()))
            hit = _collides(pos, new_pos, yaw, new_yaw, q0[idx], crowd.pos[idx], box)
        pos, vel, yaw = new_pos, new_vel, new_yaw
        idx = np.flatnonzero(crowd.present)
        min_ttc = min(min_ttc, time_to_collision(crowd.pos[idx] - pos, crowd.vel[idx] - vel))
        times.append((k + 1) * dt)
        poses.append((pos[0], pos[1], yaw))
        ppl.append(np.concatenate([crowd.pos, crowd.vel], 1))
        present.append(crowd.present.copy())
        vels.append(vel.copy())
        snapshot()
        if hit:
            end = "collision"
            break
        if float(np.hypot(*(pos - goal))) <= settings.goal_tolerance_m:
            end = "goal"
            break

    t_arr, robot_arr = np.asarray(times), np.asarray(poses)
    people_arr, present_arr = np.asarray(ppl).reshape(len(times), n, 4), np.asarray(present).reshape(len(times), n)
    record = _episode_record(name, seed, t_arr, robot_arr, people_arr, present_arr, np.asarray(full_people),
                             np.asarray(heads), truth, dt, l_opt, end, min_dist, min_ttc)
    record.update({"scenario": scenario.name, "planner": planner, "end": end, "steps": len(times) - 1,
                   "replans": replans, "failed_plans": failed, "wall_s": time.perf_counter() - wall0})
    return Episode(record, t_arr, robot_arr, people_arr, present_arr, plans, maps)


def _planning_map(model: CostModel, name: str, people: torch.Tensor, head: torch.Tensor, grid: Grid,
                  static: np.ndarray, bodies: np.ndarray, pos: np.ndarray, *,
                  keep: list[tuple[float, np.ndarray]] | None = None, at: float = 0.0) -> np.ndarray:
    """(H, W) the map a replan plans on: ``model``'s costs with the static lethal cells and the
    people's ``bodies`` (lethal discs) set to inf, except the robot's own cell at ``pos`` unless
    static (it stands there). ``keep``: a list the model's costs are appended to, at time ``at``."""
    try:
        merged = np.array(model.cost_map(people, head, grid), dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"model {name!r}: cost_map did not give a float (H, W) array: {exc}") from None
    if merged.shape != grid.shape or np.isnan(merged).any() or (merged < 0).any():
        raise InvalidInputError(f"model {name!r}: cost_map gave shape {merged.shape} or NaN/negative costs")
    if keep is not None:
        keep.append((at, merged.astype(np.float32)))
    blocked = static | bodies
    r0, c0, _ = cell_of(pos, grid)
    blocked[r0, c0] = static[r0, c0]
    merged[blocked] = np.inf
    return merged


def _replan(planner: Planner, merged: np.ndarray, grid: Grid, pos: np.ndarray, goal: np.ndarray,
            config: TRRTConfig, rng: np.random.Generator) -> np.ndarray | None:
    """The new (K, 2) m path from ``pos`` to ``goal`` on ``merged``, or None where ``planner``
    finds none (or cannot start: the robot's cell lethal, or the goal above its cost bound)."""
    r0, c0, _ = cell_of(pos, grid)
    if not (math.isfinite(merged[r0, c0]) and merged[cell_of(goal, grid)[:2]] <= planner.max_cost(config)):
        return None
    res = planner.plan(merged, grid, pos, goal, config=config, seed=rng, cost_weight=DEFAULT_COST_WEIGHT)
    return np.asarray(res.path, dtype=np.float64) if res.success else None


def _collides(pos: np.ndarray, new_pos: np.ndarray, yaw: float, new_yaw: float, q0: np.ndarray, q1: np.ndarray,
              box: tuple[float, float, float, float]) -> bool:
    """Whether a person's body disc (:data:`PERSON_RADIUS`) touches the footprint rectangle ``box``
    during a step of the robot from (``pos``, ``yaw``) to (``new_pos``, ``new_yaw``) while the people
    move from ``q0`` (P, 2) m to ``q1``: five samples along the step, both moving linearly."""
    for f in (0.0, 0.25, 0.5, 0.75, 1.0):
        pose = np.array([*(pos + f * (new_pos - pos)), yaw + f * math.remainder(new_yaw - yaw, 2 * math.pi)])
        if (footprint_distance(q0 + f * (q1 - q0), pose, box) < PERSON_RADIUS).any():
            return True
    return False


def _episode_record(name: str, seed: int, t_arr: np.ndarray, robot_arr: np.ndarray, people_arr: np.ndarray,
                    present_arr: np.ndarray, full_people: np.ndarray, heads: np.ndarray, truth: SocialModel,
                    dt: float, l_opt: float, end: str, min_dist: float, min_ttc: float) -> dict[str, Any]:
    """The field's measures of one episode (module docstring), keyed as :data:`RECORD_KEYS`."""
    n = people_arr.shape[1]
    xy = robot_arr[:, :2]
    step_len = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    length = float(step_len.sum())
    success = end == "goal"
    centre = np.linalg.norm(people_arr[:, :, :2] - xy[:, None, :], axis=-1)
    centre = np.where(present_arr, centre, np.inf)
    # the bands and compliance over the T steps (the state after each), not the start state
    nearest = (centre.min(axis=1) if n else np.full(len(t_arr), np.inf))[1:]
    if len(t_arr) >= 4:
        jerk = np.diff(xy, n=3, axis=0) / dt**3
        mean_jerk = float(np.linalg.norm(jerk, axis=1).mean())
    else:
        mean_jerk = 0.0
    if n:
        r = trajectory_normalised_distance(xy, full_people, heads, truth)
        r = np.where(present_arr, r, np.inf)
        interaction = float(np.clip(3.0 - r.min(axis=0), 0.0, 1.0).sum())
        ds = np.concatenate([[0.0], step_len])
        unacceptable = float((np.maximum(0.0, 2.0 - r) * ds[:, None]).sum())
    else:
        interaction = unacceptable = 0.0

    def finite(x: float) -> float | None:
        return float(x) if math.isfinite(x) else None

    record: dict[str, Any] = {
        "model": name, "seed": seed, "success": success, "collision": end == "collision", "timeout": end == "timeout",
        "time_to_goal_s": float(t_arr[-1]) if success else None, "path_length_m": length,
        "spl": (1.0 if l_opt == 0.0 else float(l_opt / max(length, l_opt))) if success and math.isfinite(l_opt)
        else 0.0,
        "min_person_distance_m": finite(min_dist), "min_ttc_s": finite(min_ttc),
        "space_compliance": float((nearest < COMPLIANCE_RADIUS).mean()),
        "intimate_time_fraction": float((nearest < INTIMATE_BAND).mean()),
        "personal_time_fraction": float(((nearest >= INTIMATE_BAND) & (nearest < PERSONAL_BAND)).mean()),
        "mean_jerk": mean_jerk, "interaction_degree": interaction, "unacceptable_degree": unacceptable,
    }
    return record

