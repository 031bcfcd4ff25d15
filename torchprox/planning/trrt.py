"""Transition-based RRT (T-RRT) on a 2-D cost map: the thesis' §2.4, Algorithms 1-3.

:func:`plan_trrt` grows a tree over the floor position ``(x, y)`` (m) on a merged cost map (``inf``
lethal, outside the grid lethal), then smooths and scores the path (``J = L + w * integral c ds``).
Algorithm 1 is the loop (goal-biased samples, nearest node, a step of ``delta_T``, goal connection),
Algorithm 2 the transition test (uphill accepted with probability ``exp(-dc / T)``, adaptive ``T``),
Algorithm 3 the refinement control (at most about ``rho_T`` of the nodes refine explored space).

Decisions (each in full, with its reasons, in ``docs/trrt.md``):

* the new node's cost and its edge's cells are tested against ``c_max`` (decision 11);
* ``T`` never falls below ``temperature_floor`` (decision 11);
* ``temperature_rule="self-tuning"`` replaces Algorithm 2's adaptive ``T`` by the self-tuning rule
  of Devaurs et al. (2013) as OMPL's T-RRT has it (decision 20; :func:`self_tuning_test`);
* costs are compared raw, in cost units, as in the thesis (``cost_per_metre``: the slope form);
* edges are checked exactly on the grid (:class:`Segments`), stricter than the objective;
* smoothing is shortcuts, perturbation, shortcuts, none raising ``J`` (:func:`smooth_path`).

The helpers published here are shared with :func:`~torchprox.planning.batch.plan_trrt_batch`.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field, fields, replace

import numpy as np

from ..costmap import Grid
from ..errors import InvalidInputError
from ..validate import FieldChecks, as_point, check_instance, check_int
from .objective import DEFAULT_COST_WEIGHT, as_cost_array, cost_at, objective, path_length, sub_segments

__all__ = ["MAX_HALF_WIDTH", "TEMPERATURE_RULES", "Segments", "TRRTConfig", "TRRTResult", "check_goal_cost",
           "check_grid_and_config", "check_point", "finish_plan", "pick_best", "plan_trrt", "restart_seeds",
           "seed_streams", "self_tuning_test", "smooth_path", "tree_path"]

#: Largest half-width, in waypoints, of one perturbation move (smoothing pass 2, ``docs/trrt.md``):
#: a move shifts up to ``2 * MAX_HALF_WIDTH + 1`` consecutive waypoints.
MAX_HALF_WIDTH = 4
#: The former name, read by ``torchprox.feedback.tuning`` until it reads :data:`MAX_HALF_WIDTH`.


#: :attr:`TRRTConfig.temperature_rule`'s choices (decision 20).
TEMPERATURE_RULES = ("thesis", "self-tuning")
#: The self-tuning rule's constants, OMPL's (TRRT.cpp): the factor on ``T`` after a refusal
#: (``tempChangeFactor``, ``exp(0.1)``), the fraction of the tree's cost range in the decrease after
#: an acceptance (0.1), and the climb below which a move is accepted without a test (1e-4).
SELF_TUNING_RAISE = math.exp(0.1)
SELF_TUNING_RANGE_FRACTION = 0.1
SELF_TUNING_FREE_CLIMB = 1e-4


def self_tuning_test(dc: float, temp: float, c_best: float, c_worst: float) -> tuple[bool, float]:
    """The self-tuning transition test of Devaurs et al. (2013) for an uphill move of ``dc`` (cost
    units, or cost per metre with ``cost_per_metre``) at temperature ``temp``, as OMPL's T-RRT has
    it (decision 20): a climb below :data:`SELF_TUNING_FREE_CLIMB` is accepted as it is;
    otherwise the move is accepted iff ``exp(-dc / T) > 0.5``, and then
    ``T <- T / exp(dc / (0.1 (c_worst - c_best)))`` (``c_best``, ``c_worst``: the lowest and
    highest node cost in the tree; unchanged while their range is at most 1e-4), else
    ``T <- T * exp(0.1)``. No random draw, no failure counter. Returns ``(accepted, new T)``;
    the caller keeps ``T`` above the floor."""
    if dc < SELF_TUNING_FREE_CLIMB:
        return True, temp
    if math.exp(-dc / temp) > 0.5:
        spread = c_worst - c_best
        if abs(spread) > SELF_TUNING_FREE_CLIMB:
            temp /= math.exp(dc / (SELF_TUNING_RANGE_FRACTION * spread))
        return True, temp
    return False, temp * SELF_TUNING_RAISE


@dataclass(frozen=True)
class TRRTConfig:
    """Parameters of :func:`plan_trrt` (thesis symbols in brackets). Every field is keyword-settable
    and checked on construction; a bad value raises :class:`~torchprox.errors.InvalidInputError`
    naming the field.

    Attributes:
        temperature: initial temperature ``T`` (cost units; > 0, >= ``temperature_floor``).
            Default ``1e-3``: a thousandth of a person's peak cost, so the first uphill moves are
            refused unless nearly flat (``exp(-0.01 / 1e-3) = 4.5e-5``) and ``T`` rises to the map's
            slopes by the adaptive rule (x2 per ``nFail_max + 2`` consecutive uphill refusals).
        alpha: temperature adjustment factor ``alpha_T`` (> 1). Default 2.0 (OMPL's former
            ``temp_change_factor``).
        n_fail_max: maximum number of consecutive rejections ``nFail_max`` (int >= 0). Default 10
            (OMPL's former ``max_states_failed``): ``T`` doubles after 12 consecutive uphill refusals.
        c_max: maximum cost ``c_max`` (> 0; ``inf`` disables the test). A node whose own cost
            exceeds it, or whose edge crosses a cell that does, is refused (decision 11).
            Default 0.95: just under a person's peak ``A = 1`` (with sigma 0.8 m, the refused disc
            has radius 0.26 m); the private boundary costs ``exp(-2) = 0.135``. Smoothing never
            creates a segment through a cell above it.
        step: extension step size ``delta_T`` in metres (> 0). Default 0.25 m (five cells at
            0.05 m, about a footprint radius).
        rho: refinement ratio ``rho_T`` in [0, 1]. Default 0.1 (OMPL's ``frontierNodeRatio``,
            Jaillet et al.'s choice): at most about one node in ten refines explored space.
        goal_bias: probability in [0, 1) of sampling the goal instead of a uniform point.
            Default 0.1.
        goal_tolerance: metres (> 0); a new node this close to the goal tries to connect to it in a
            straight line. ``None`` (default): equal to ``step``.
        max_iterations: samples drawn (Algorithm 1 loops) before giving up (int >= 1). Default 20000.
        temperature_floor: ``T`` never falls below it (> 0). Default 1e-9 (OMPL's former
            ``min_temperature``, 10e-10).
        temperature_rule: ``"thesis"`` (default; Algorithm 2: an uphill move accepted with
            probability ``exp(-dc / T)``, ``T / alpha`` after each accepted one, ``T * alpha`` after
            ``nFail_max + 2`` consecutive refusals) or ``"self-tuning"`` (decision 20: Devaurs et
            al. 2013 as OMPL's T-RRT implements it, :func:`self_tuning_test`; ``alpha`` and
            ``n_fail_max`` are then unused). Every thesis table and figure uses the thesis' rule.
        smooth: shortcut-smooth the path found (default True).
        smoothing_iterations: shortcut attempts in each of the two shortcut passes (int >= 0).
            Default 200.
        perturb_iterations: waypoint perturbations tried (int >= 0; 0 skips the pass). Default 1500
            (about 0.15 s for an 8 m path on this project's machine).
        cost_weight: weight ``w`` of the cost integral in the objective (>= 0, m per unit
            cost-metre), used by smoothing and reported. Default
            :data:`~torchprox.planning.objective.DEFAULT_COST_WEIGHT`.
        cost_per_metre: if True, the transition test uses the cost slope ``(c_j - c_i) / d_ij`` (cost
            per metre, Jaillet et al. 2008 / OMPL's former TRRT) instead of the thesis' raw
            difference ``c_j - c_i``. Default False (the thesis form).
        restarts: independent searches (int >= 1), each smoothed; the plan with the lowest
            objective is returned. Default 1 (the thesis' single search). A search ends at its
            first path, and smoothing only improves a path locally, so one search can keep a
            path on the wrong side of a person (``docs/cross_room.md``, "Surprises"); restarts
            are the remedy, at their cost in time. Restart ``k`` is ``plan_trrt`` with the
            ``k``-th of ``restarts`` seeds drawn from ``seed``; the result's tree is the winner's,
            its ``iterations`` and ``seconds`` the sums over all searches.
    """

    temperature: float = 1e-3
    alpha: float = 2.0
    n_fail_max: int = 10
    c_max: float = 0.95
    step: float = 0.25
    rho: float = 0.1
    goal_bias: float = 0.1
    goal_tolerance: float | None = None
    max_iterations: int = 20000
    temperature_floor: float = 1e-9
    temperature_rule: str = "thesis"
    smooth: bool = True
    smoothing_iterations: int = 200
    perturb_iterations: int = 1500
    cost_weight: float = DEFAULT_COST_WEIGHT
    cost_per_metre: bool = False
    restarts: int = 1

    def __post_init__(self) -> None:
        check = FieldChecks(self)
        cost_units = "a finite number > 0 (cost units)"
        check.number("temperature", lo=0.0, lo_open=True, what=cost_units)
        check.number("alpha", lo=1.0, lo_open=True)
        check.number("c_max", lo=0.0, lo_open=True, finite=False, what="a number > 0 (inf disables the test)")
        check.number("step", lo=0.0, lo_open=True, what="a finite number of metres > 0")
        check.number("rho", lo=0.0, hi=1.0)
        check.number("goal_bias", lo=0.0, hi=1.0, hi_open=True)
        check.number("temperature_floor", lo=0.0, lo_open=True, what=cost_units)
        check.number("cost_weight", lo=0.0)
        if self.goal_tolerance is not None:
            check.number("goal_tolerance", lo=0.0, lo_open=True, what="None or a finite number of metres > 0")
        for name, low in (("n_fail_max", 0), ("max_iterations", 1), ("smoothing_iterations", 0),
                          ("perturb_iterations", 0), ("restarts", 1)):
            check.int(name, at_least=low)
        check.bool("smooth")
        check.bool("cost_per_metre")
        check.choice("temperature_rule", TEMPERATURE_RULES)
        if self.temperature < self.temperature_floor:
            raise InvalidInputError(f"TRRTConfig.temperature ({self.temperature!r}) must be >= "
                                    f"TRRTConfig.temperature_floor ({self.temperature_floor!r})")

    @property
    def tolerance(self) -> float:
        """The goal tolerance in metres (``goal_tolerance``, or ``step`` when that is None)."""
        return float(self.step if self.goal_tolerance is None else self.goal_tolerance)


@dataclass
class TRRTResult:
    """What :func:`plan_trrt` returns.

    Attributes:
        path: (P, 2) float64 waypoints (x, y) in metres from the start to the goal, smoothed when
            ``config.smooth``; a (0, 2) array when ``success`` is False.
        success: whether the tree reached the goal.
        iterations: Algorithm 1 loops run (samples drawn), <= ``config.max_iterations`` (summed
            over the searches when ``config.restarts > 1``).
        tree_size: number of tree nodes (the start, accepted nodes, and the goal when reached).
        objective: ``J(path) = L + w * integral c ds`` (metres) of ``path``; ``inf`` on failure.
        length_m: length of ``path`` in metres; ``inf`` on failure.
        temperature_final: the temperature ``T`` when the search stopped (cost units).
        temperature_min: the lowest ``T`` reached (>= ``config.temperature_floor``).
        seconds: wall-clock time of the whole call (search and smoothing).
        raw_path: (Q, 2) the tree's path before smoothing (consecutive points at most ``step``
            apart, the last edge at most the goal tolerance); (0, 2) on failure.
        tree_nodes: (n, 2) node positions in metres, in insertion order (node 0 is the start).
        tree_parents: (n,) int64 parent index of each node, ``-1`` for the start.
        tree_costs: (n,) cost ``c`` of each node.
        n_refine: number of refinement nodes (Algorithm 3's nbRefineNodes).
        smooth_seconds: the part of ``seconds`` spent smoothing (summed over the searches when
            ``config.restarts > 1``; per problem in a batch).
    """

    path: np.ndarray
    success: bool
    iterations: int
    tree_size: int
    objective: float
    length_m: float
    temperature_final: float
    temperature_min: float
    seconds: float
    raw_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    tree_nodes: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    tree_parents: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    tree_costs: np.ndarray = field(default_factory=lambda: np.zeros(0))
    n_refine: int = 0
    smooth_seconds: float = 0.0

    def __repr__(self) -> str:  # the arrays would drown the numbers
        shown = ("success", "iterations", "tree_size", "objective", "length_m", "temperature_final", "seconds")
        body = ", ".join(f"{f.name}={getattr(self, f.name)!r}" for f in fields(self) if f.name in shown)
        return f"TRRTResult(path=<{len(self.path)} points>, {body})"


class Segments:
    """Exact segment checks on one cost map: the maximum cost over the cells a segment touches
    (``docs/trrt.md``, Collision checking), and the objective of one segment.

    Mostly plain Python floats: a search's edges cross a few cells, where numpy's per-call
    overhead would dominate. The motion validator of ``experiments/ompl_trrt.cpp`` (driven by
    ``experiments/_ompl.py``) does the same arithmetic in the same order as :meth:`max_cost`.

    Args:
        cost: (H, W) float64 cost map (``inf`` in lethal cells), as
            :func:`~torchprox.planning.objective.as_cost_array` returns it.
        grid: the map's :class:`~torchprox.costmap.Grid`.
    """

    def __init__(self, cost: np.ndarray, grid: Grid):
        self.cost = cost
        self.grid = grid
        self.x0, self.y0 = (float(v) for v in grid.origin)
        self.res = float(grid.resolution)
        self.h, self.w = grid.shape
        self.quarter = self.res / 4.0  # the objective's midpoint-rule step
        self.rows = cost.tolist()  # Python floats: one-cell look-ups without numpy's per-call overhead

    def at(self, x: float, y: float) -> float:
        """Cost of the cell containing ``(x, y)``; ``inf`` outside the grid (``cost_at`` for one point)."""
        col = math.floor((x - self.x0) / self.res)
        row = math.floor((y - self.y0) / self.res)
        if 0 <= row < self.h and 0 <= col < self.w:
            return self.rows[row][col]
        return math.inf

    def max_cost(self, p, q) -> float:
        """Max cost of every cell the segment ``p -> q`` passes through (``inf`` if it leaves the grid).

        Plain Python floats (the segments here cross a few cells; numpy's per-call overhead
        would dominate): the crossings of the grid lines, then the cell of each midpoint between
        consecutive crossings, and of both ends."""
        px, py, qx, qy = float(p[0]), float(p[1]), float(q[0]), float(q[1])
        res = self.res
        ts = [0.0, 1.0]
        for a, b, o in ((px, qx, self.x0), (py, qy, self.y0)):
            if b != a:
                lo, hi = (a, b) if a < b else (b, a)
                for k in range(math.ceil((lo - o) / res), math.floor((hi - o) / res) + 1):
                    t = (o + k * res - a) / (b - a)
                    if 0.0 < t < 1.0:
                        ts.append(t)
        ts.sort()
        dx, dy = qx - px, qy - py
        worst = max(self.at(px, py), self.at(qx, qy))
        for t0, t1 in itertools.pairwise(ts):
            s = 0.5 * (t0 + t1)
            v = self.at(px + s * dx, py + s * dy)
            if v > worst:
                worst = v
                if worst == math.inf:
                    break
        return worst


    def clear(self, p, q, limit: float) -> bool:
        """Whether the segment ``p -> q`` touches no lethal cell and no cell costing more than
        ``limit`` (lethal is refused also when ``limit`` is inf, as with ``c_max = inf``)."""
        worst = self.max_cost(p, q)
        return worst <= limit and worst != math.inf

    def objective(self, p, q, w: float) -> float:
        """``objective([p, q], cost, grid, w)`` of one segment, by the same midpoint rule
        (:func:`~torchprox.planning.objective.sub_segments` pieces of at most a quarter cell), in
        plain Python floats for short segments and numpy for long ones; equal to it up to
        summation order, and ``inf`` through a lethal cell whatever ``w``."""
        px, py = float(p[0]), float(p[1])
        dx, dy = float(q[0]) - px, float(q[1]) - py
        length = math.hypot(dx, dy)
        n = max(1, math.ceil(length / self.quarter - 1e-9))
        if n > 24:  # long segments (shortcuts): numpy's per-call overhead pays off
            t = (np.arange(n) + 0.5) / n
            col = np.floor((px + t * dx - self.x0) / self.res)
            row = np.floor((py + t * dy - self.y0) / self.res)
            inside = (row >= 0) & (row < self.h) & (col >= 0) & (col < self.w)
            if not inside.all():
                return math.inf
            total = float(self.cost[row.astype(np.int64), col.astype(np.int64)].sum())
        else:
            total = 0.0
            for k in range(n):
                s = (k + 0.5) / n
                total += self.at(px + s * dx, py + s * dy)
        if total == math.inf:
            return math.inf
        return length + w * total * (length / n)


def check_grid_and_config(grid, config) -> TRRTConfig:
    """The planner's config once it and ``grid`` are checked.

    Args:
        grid: must be a :class:`~torchprox.costmap.Grid`.
        config: a :class:`TRRTConfig`, or None for ``TRRTConfig()``.

    Returns:
        ``config`` (a new ``TRRTConfig()`` when it is None).

    Raises:
        InvalidInputError: ``config`` is not a TRRTConfig or ``grid`` is not a Grid.
    """
    config = TRRTConfig() if config is None else config
    check_instance("config", config, TRRTConfig)
    check_instance("grid", grid, Grid, what="a torchprox Grid")
    return config


def check_point(name: str, value, cost: np.ndarray, grid: Grid) -> np.ndarray:
    """A start or goal of a search: two finite numbers, inside the grid, not in a lethal cell.

    Args:
        name: the argument's name in messages (``"start"``, ``"goals[3]"``).
        value: (x, y) in metres (a sequence, numpy array or torch tensor).
        cost: (H, W) float64 cost map (``inf`` in lethal cells).
        grid: the map's :class:`~torchprox.costmap.Grid`.

    Returns:
        (2,) float64 ``[x, y]`` in metres.

    Raises:
        InvalidInputError: not two finite numbers, outside :attr:`Grid.extent`, or in a lethal cell.
    """
    p = as_point(name, value)
    x_min, x_max, y_min, y_max = grid.extent
    if not (x_min <= p[0] < x_max and y_min <= p[1] < y_max):
        raise InvalidInputError(f"{name} {p.tolist()} is outside the grid, whose extent is "
                                f"x in [{x_min}, {x_max}), y in [{y_min}, {y_max}) m")
    if not math.isfinite(float(cost_at(cost, grid, p))):
        raise InvalidInputError(f"{name} {p.tolist()} lies in a lethal cell (infinite cost)")
    return p


def check_goal_cost(name: str, goal: np.ndarray, cost: np.ndarray, grid: Grid, config: TRRTConfig) -> float:
    """The cost of the goal's cell, which must be at most ``config.c_max`` (decision 11: no
    node above ``c_max`` passes the transition test, so such a goal could never be reached).

    Args:
        name: the argument's name in messages.
        goal: (2,) float64 ``[x, y]`` in metres, as :func:`check_point` returns it.
        cost: (H, W) float64 cost map.
        grid: the map's :class:`~torchprox.costmap.Grid`.
        config: the search's :class:`TRRTConfig`.

    Returns:
        The goal's cost (cost units).

    Raises:
        InvalidInputError: the goal costs more than ``config.c_max``.
    """
    c_goal = float(cost_at(cost, grid, goal))
    if c_goal > config.c_max:
        raise InvalidInputError(f"{name} {goal.tolist()} costs {c_goal:.6g} > TRRTConfig.c_max "
                                f"({config.c_max!r}): no node there passes the transition test")
    return c_goal


def _rng(seed) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is not None:
        check_int("seed", seed, at_least=0, what="a non-negative int, a numpy Generator or None")
    return np.random.default_rng(seed)


def seed_streams(seed) -> tuple[np.random.Generator, np.random.Generator]:
    """The two generators of one search: the search's uniforms and the smoother's.

    They are seeded from two draws of ``seed``'s generator. Separate streams let
    :func:`~torchprox.planning.batch.plan_trrt_batch` pre-draw the search's uniforms in blocks and
    still reproduce :func:`plan_trrt` exactly.

    Args:
        seed: a non-negative int, a ``numpy.random.Generator`` (advanced in place by two draws)
            or None (fresh entropy).

    Returns:
        ``(search_rng, smooth_rng)``.

    Raises:
        InvalidInputError: ``seed`` is none of these.
    """
    a, b = (int(v) for v in _rng(seed).integers(0, 2**63, size=2))
    return np.random.default_rng(a), np.random.default_rng(b)


def restart_seeds(seed, restarts: int) -> list[int]:
    """The seeds of ``restarts`` independent searches drawn from ``seed`` (``TRRTConfig.restarts``).

    Args:
        seed: as :func:`seed_streams` takes it.
        restarts: how many seeds (>= 1).

    Returns:
        ``restarts`` ints in ``[0, 2**63)``.

    Raises:
        InvalidInputError: a bad ``seed``.
    """
    return [int(v) for v in _rng(seed).integers(0, 2**63, size=restarts)]


def _best_of(c: np.ndarray, grid: Grid, start: np.ndarray, goal: np.ndarray, config: TRRTConfig,
             seeds: list[int], t_start: float) -> TRRTResult:
    one = replace(config, restarts=1)
    runs = [plan_trrt(c, grid, start, goal, config=one, seed=s) for s in seeds]
    return pick_best(runs, time.perf_counter() - t_start)


def pick_best(runs: list[TRRTResult], seconds: float) -> TRRTResult:
    """The best of independent searches of one problem (``TRRTConfig.restarts``).

    Args:
        runs: the searches' results (at least one).
        seconds: wall-clock time to report for the whole.

    Returns:
        A copy of the run with the lowest objective (the first among equals; failures, whose
        objective is ``inf``, last), with ``iterations`` summed over ``runs`` and ``seconds`` set.
    """
    best = min(runs, key=lambda r: r.objective)
    return replace(best, iterations=sum(r.iterations for r in runs), seconds=seconds,
                   smooth_seconds=sum(r.smooth_seconds for r in runs))


def tree_path(nodes: np.ndarray, parents: np.ndarray, goal_index: int, start: np.ndarray,
              goal: np.ndarray) -> np.ndarray:
    """The tree's path from the root to node ``goal_index``, read back through the parents.

    Args:
        nodes: (n, 2) node positions in metres (node 0 is the root, the start).
        parents: (n,) int parent index of each node, negative for the root.
        goal_index: the node the path ends at (the goal's node).
        start, goal: (2,) in metres: the path's first and last points are set to them exactly.

    Returns:
        (Q, 2) float64 waypoints in metres, a new array.
    """
    chain = [int(goal_index)]
    while parents[chain[-1]] >= 0:
        chain.append(int(parents[chain[-1]]))
    raw = nodes[chain[::-1]].copy()
    raw[0], raw[-1] = start, goal
    return raw


def smooth_path(path: np.ndarray, cost: np.ndarray, grid: Grid, config: TRRTConfig, rng: np.random.Generator,
                segments: Segments | None = None) -> np.ndarray:
    """Shortcuts, perturbation, shortcuts (``docs/trrt.md``, Smoothing), never raising the objective.

    Args:
        path: (P, 2) float64 waypoints in metres, every segment valid (the tree's path).
        cost: (H, W) float64 cost map.
        grid: the map's :class:`~torchprox.costmap.Grid`.
        config: its ``smoothing_iterations``, ``perturb_iterations`` (0 skips the perturbation and
            the second shortcut pass), ``step``, ``c_max`` and ``cost_weight`` apply.
        rng: the smoother's generator (advanced in place).
        segments: :class:`Segments` on ``cost`` to reuse (built when None).

    Returns:
        (P', 2) float64 waypoints with the same end points, a new array.
    """
    seg = Segments(cost, grid) if segments is None else segments
    p = _shortcut(path, cost, grid, seg, config, rng)
    if config.perturb_iterations:
        p = _shortcut(_perturb(p, cost, grid, seg, config, rng), cost, grid, seg, config, rng)
    return p


def finish_plan(cost: np.ndarray, grid: Grid, config: TRRTConfig, start: np.ndarray, goal: np.ndarray, *,
                nodes: np.ndarray, parents: np.ndarray, costs: np.ndarray, goal_index: int, iterations: int,
                temperature_final: float, temperature_min: float, n_refine: int, smooth_rng: np.random.Generator,
                segments: Segments | None = None) -> TRRTResult:
    """The :class:`TRRTResult` of a finished search: its path read back (:func:`tree_path`),
    smoothed when ``config.smooth`` (:func:`smooth_path`) and scored (objective, length).

    Args:
        cost: (H, W) float64 cost map the search ran on.
        grid: the map's :class:`~torchprox.costmap.Grid`.
        config: the search's :class:`TRRTConfig`.
        start, goal: (2,) float64 in metres.
        nodes: (n, 2) the tree's node positions in metres, in insertion order (node 0 is the start).
        parents: (n,) int64 parent index of each node, ``-1`` for the start.
        costs: (n,) cost of each node.
        goal_index: the goal's node, or a negative number when the search did not reach it.
        iterations: Algorithm 1 loops run.
        temperature_final: ``T`` when the search stopped (cost units).
        temperature_min: the lowest ``T`` reached.
        n_refine: number of refinement nodes (Algorithm 3's nbRefineNodes).
        smooth_rng: the smoother's generator (the second of :func:`seed_streams`), advanced in place.
        segments: :class:`Segments` on ``cost`` for the smoother to reuse (built when None).

    Returns:
        The result, with copies of the tree's arrays and ``seconds = 0.0`` (the caller times its
        call). On failure ``path`` and ``raw_path`` are (0, 2) and ``objective = length_m = inf``.
    """
    success = bool(goal_index >= 0)
    raw = path = np.zeros((0, 2))
    obj = length = math.inf
    smooth_seconds = 0.0
    if success:
        raw = tree_path(nodes, parents, goal_index, start, goal)
        t_smooth = time.perf_counter()
        path = smooth_path(raw, cost, grid, config, smooth_rng, segments) if config.smooth else raw.copy()
        smooth_seconds = time.perf_counter() - t_smooth
        obj = objective(path, cost, grid, config.cost_weight)
        length = path_length(path)
    return TRRTResult(
        path=path, success=success, iterations=int(iterations), tree_size=len(nodes), objective=float(obj),
        length_m=float(length), temperature_final=float(temperature_final),
        temperature_min=float(temperature_min), seconds=0.0, raw_path=raw, tree_nodes=nodes.copy(),
        tree_parents=parents.copy(), tree_costs=costs.copy(), n_refine=int(n_refine), smooth_seconds=smooth_seconds,
    )


def plan_trrt(cost, grid: Grid, start, goal, *, config: TRRTConfig | None = None,
              seed: int | np.random.Generator | None = 0) -> TRRTResult:
    """Plan a path from ``start`` to ``goal`` with T-RRT (thesis Algorithms 1-3, decision 11;
    ``docs/trrt.md``).

    Args:
        cost: (H, W) merged cost map (numpy or torch, float; ``inf`` in lethal cells, >= 0, no NaN).
        grid: the map's :class:`~torchprox.costmap.Grid`.
        start: (x, y) in metres, inside the grid and not in a lethal cell (its cost may exceed
            ``c_max``: the root is not tested).
        goal: (x, y) in metres, inside the grid, not lethal and costing at most ``config.c_max``.
        config: a :class:`TRRTConfig` (default: ``TRRTConfig()``).
        seed: an int (default 0: the same plan on every call), a ``numpy.random.Generator`` (used
            and advanced in place) or None (fresh entropy).

    Returns:
        A :class:`TRRTResult`. Failing to reach the goal within ``max_iterations`` is not an
        error: ``success`` is False, ``path`` is empty and ``objective`` is ``inf``.

    Raises:
        InvalidInputError: a bad map, point, config or seed (the message names which).

    Examples:
        An empty 5 m x 5 m room (0.05 m cells), corner to corner: the smoothed path is the straight
        line, 4 sqrt(2) = 5.657 m long.

        >>> import numpy as np
        >>> from torchprox.costmap import Grid
        >>> grid = Grid.from_size((0.0, 0.0), (5.0, 5.0), 0.05)
        >>> result = plan_trrt(np.zeros(grid.shape), grid, (0.5, 0.5), (4.5, 4.5), seed=0)
        >>> result.success
        True
        >>> result.path[0].tolist(), result.path[-1].tolist()
        ([0.5, 0.5], [4.5, 4.5])
        >>> round(result.length_m, 3), round(result.objective, 3)
        (5.657, 5.657)
    """
    t_start = time.perf_counter()
    config = check_grid_and_config(grid, config)
    c = as_cost_array(cost, grid)
    p_start = check_point("start", start, c, grid)
    p_goal = check_point("goal", goal, c, grid)
    c_goal = check_goal_cost("goal", p_goal, c, grid, config)
    if config.restarts > 1:
        return _best_of(c, grid, p_start, p_goal, config, restart_seeds(seed, config.restarts), t_start)
    search_rng, smooth_rng = seed_streams(seed)
    seg = Segments(c, grid)

    step, rho, c_max, tol = float(config.step), float(config.rho), float(config.c_max), config.tolerance
    alpha, floor, n_fail_max = float(config.alpha), float(config.temperature_floor), int(config.n_fail_max)
    x_min, x_max, y_min, y_max = grid.extent
    width, height = x_max - x_min, y_max - y_min

    cap = config.max_iterations + 2
    nodes = np.empty((cap, 2))
    parents = np.full(cap, -1, dtype=np.int64)
    costs = np.empty(cap)
    nodes[0] = p_start
    costs[0] = float(cost_at(c, grid, p_start))
    n, n_refine = 1, 0
    temp, t_min, n_fail = float(config.temperature), float(config.temperature), 0
    self_tuning = config.temperature_rule == "self-tuning"
    c_best = c_worst = float(costs[0])  # the tree's cost range, for the self-tuning rule
    goal_index = -1

    def try_goal(k: int) -> int:
        """Connect node k straight to the goal if close and clear; the goal's index, or -1."""
        nonlocal n
        gx, gy = nodes[k, 0] - p_goal[0], nodes[k, 1] - p_goal[1]
        d = math.sqrt(gx * gx + gy * gy)
        if d > tol:
            return -1
        if not seg.clear(nodes[k], p_goal, max(c_max, float(costs[k]))):
            return -1
        if d == 0.0:
            return k
        nodes[n], parents[n], costs[n] = p_goal, k, c_goal
        n += 1
        return n - 1

    goal_index = try_goal(0)
    iterations = 0
    while goal_index < 0 and iterations < config.max_iterations:
        iterations += 1
        # sampleRandomConfiguration
        u = search_rng.random(3)
        if u[0] < config.goal_bias:
            rx, ry = float(p_goal[0]), float(p_goal[1])
        else:
            rx, ry = x_min + u[1] * width, y_min + u[2] * height
        # findNearestNeighbor (brute force; ties go to the oldest node)
        dx = nodes[:n, 0] - rx
        dy = nodes[:n, 1] - ry
        k = int(np.argmin(dx * dx + dy * dy))
        d = math.sqrt(float(dx[k] * dx[k] + dy[k] * dy[k]))
        # refinementControl (Algorithm 3)
        if d < step and n_refine > rho * n:
            continue
        # extend: null when the sample is the node itself or the edge touches a lethal cell
        if d == 0.0:
            continue
        f = min(step, d) / d
        q_new = np.array([nodes[k, 0] + f * (rx - nodes[k, 0]), nodes[k, 1] + f * (ry - nodes[k, 1])])
        edge_max = seg.max_cost(nodes[k], q_new)
        if not math.isfinite(edge_max):
            continue
        c_i, c_j = float(costs[k]), seg.at(q_new[0], q_new[1])
        # transitionTest (Algorithm 2 with decision 11: the new node's cost, and the cells of its
        # edge, against c_max)
        if c_j > c_max or edge_max > max(c_max, c_i):
            continue
        if c_j > c_i:
            dc = (c_j - c_i) / (min(step, d) if config.cost_per_metre else 1.0)
            if self_tuning:
                accepted, temp = self_tuning_test(dc, temp, c_best, c_worst)
                temp = max(temp, floor)
                t_min = min(t_min, temp)
                if not accepted:
                    continue
            elif search_rng.random() < math.exp(-dc / temp):
                temp = max(temp / alpha, floor)
                t_min = min(t_min, temp)
                n_fail = 0
            else:
                if n_fail > n_fail_max:
                    temp *= alpha
                    n_fail = 0
                else:
                    n_fail += 1
                continue
        # addNewNode, addNewEdge
        nodes[n], parents[n], costs[n] = q_new, k, c_j
        n += 1
        c_best, c_worst = min(c_best, c_j), max(c_worst, c_j)
        if d < step:
            n_refine += 1
        goal_index = try_goal(n - 1)

    result = finish_plan(c, grid, config, p_start, p_goal, nodes=nodes[:n], parents=parents[:n], costs=costs[:n],
                         goal_index=goal_index, iterations=iterations, temperature_final=temp, temperature_min=t_min,
                         n_refine=n_refine, smooth_rng=smooth_rng, segments=seg)
    result.seconds = time.perf_counter() - t_start
    return result


def _perturb(path: np.ndarray, c: np.ndarray, grid: Grid, seg: Segments, config: TRRTConfig,
             rng: np.random.Generator) -> np.ndarray:
    """Random waypoint moves that lower the objective (``docs/trrt.md``, Smoothing pass 2)."""
    step, c_max, w, iters = float(config.step), float(config.c_max), config.cost_weight, config.perturb_iterations
    pieces = sub_segments(np.linalg.norm(np.diff(path, axis=0), axis=1), step)
    p = np.concatenate([a + (b - a) * (np.arange(n)[:, None] / n) for a, b, n in
                        zip(path[:-1], path[1:], pieces, strict=False)]
                       + [path[-1:]])
    if len(p) < 3:
        return p
    end_cost = cost_at(c, grid, p)
    seg_j = [seg.objective(a, b, w) for a, b in itertools.pairwise(p)]  # segment k joins p[k] and p[k+1]
    s0, s1 = step / 2.0, min(step / 2.0, grid.resolution / 4.0)
    last = len(p) - 1
    for it in range(iters):
        sigma = s0 * (s1 / s0) ** (it / max(1, iters - 1))
        i = int(rng.integers(1, last))
        h = int(rng.integers(0, MAX_HALF_WIDTH + 1))  # move the waypoints i-h..i+h, a tent of weights
        lo, hi = max(1, i - h), min(last - 1, i + h)
        weight = 1.0 - np.abs(np.arange(lo, hi + 1) - i)[:, None] / (h + 1.0)
        moved = p[lo:hi + 1] + weight * rng.normal(0.0, sigma, 2)
        c_moved = [seg.at(x, y) for x, y in moved.tolist()]
        if not all(v <= c_max for v in c_moved):  # lethal cells: refused by clear() below
            continue
        trial = [p[lo - 1].tolist(), *moved.tolist(), p[hi + 1].tolist()]
        new_j = [seg.objective(a, b, w) for a, b in itertools.pairwise(trial)]
        if not sum(new_j) < sum(seg_j[lo - 1:hi + 1]):
            continue
        ends = [float(end_cost[lo - 1]), *c_moved, float(end_cost[hi + 1])]
        if not all(seg.clear(trial[k], trial[k + 1], max(c_max, ends[k], ends[k + 1])) for k in range(len(trial) - 1)):
            continue
        p[lo:hi + 1], end_cost[lo:hi + 1] = moved, c_moved
        seg_j[lo - 1:hi + 1] = new_j
    return p


def _shortcut(path: np.ndarray, c: np.ndarray, grid: Grid, seg: Segments, config: TRRTConfig,
              rng: np.random.Generator) -> np.ndarray:
    """Random vertex-to-vertex shortcuts that keep the objective from increasing (``docs/trrt.md``, Smoothing)."""
    p = path.copy()
    w = config.cost_weight
    seg_j = [seg.objective(a, b, w) for a, b in itertools.pairwise(p)]  # segment k joins p[k] and p[k+1]
    for _ in range(config.smoothing_iterations):
        if len(p) <= 2:
            break
        i, j = sorted(int(v) for v in rng.choice(len(p), size=2, replace=False))
        if j - i < 2:
            continue
        direct = seg.objective(p[i], p[j], w)
        if not direct <= sum(seg_j[i:j]):
            continue
        # no new cell above c_max (the ends may be: a start above c_max is allowed)
        if not seg.clear(p[i], p[j], max(config.c_max, float(cost_at(c, grid, p[[i, j]]).max()))):
            continue
        p = np.concatenate([p[:i + 1], p[j:]])
        seg_j[i:j] = [direct]
    return p
