"""Transition-based RRT (T-RRT) on a 2-D cost map, as the thesis' §2.4, Algorithms 1-3.

The configuration space is the robot's floor position ``q = (x, y)`` in metres over a merged cost
map ``c`` (an ``(H, W)`` numpy or torch array on a :class:`~torchprox.costmap.Grid`): the social
cost, with ``inf`` in lethal cells (obstacles already inflated by the robot's footprint, see
:func:`~torchprox.planning.objective.inflate_obstacles`). A point costs what the cell containing it
costs; points outside the grid are lethal (the room's walls), as in
:func:`~torchprox.planning.objective.cost_at`.

Algorithm 1 (the loop)
    sample ``q_rand`` uniformly in :attr:`Grid.extent` (the goal itself with probability
    ``goal_bias``); ``q_near`` is its nearest tree node (Euclidean); if refinementControl allows it,
    extend: ``q_new = q_near + min(delta_T, d) * (q_rand - q_near) / d`` with
    ``d = |q_rand - q_near|``; the extension is null when the edge ``q_near -> q_new`` touches a
    lethal cell; if transitionTest accepts ``(c(q_near), c(q_new))``, ``q_new`` joins the tree with
    parent ``q_near``. The loop stops when a new node lies within ``goal_tolerance`` of the goal and
    the straight edge to the goal crosses no cell above ``c_max`` (the goal, which must itself pass
    the ``c_max`` test, is then appended without a stochastic test), or after ``max_iterations``
    samples. The tree's path thus never enters a cell costing more than ``c_max`` (except around a
    start that costs more).

Algorithm 2 (transitionTest), with SPEC decision 11
    The thesis' line 1 tests the *parent's* cost ``c_i > c_max``; that lets the tree step once into
    any cost, lethal-grade included. Here the *new* node's cost is tested: ``c_j > c_max`` is
    rejected (without touching ``T`` or ``nFail``, as line 2 returns before them). So is a new edge
    that passes through a cell costing more than ``c_max`` (more than ``max(c_max, c_i)``, so that a
    start above ``c_max`` can be left): without that an edge could cut the corner of a region the
    nodes may not enter, as lethal cells are excluded from edges by extend. Then ``c_j <= c_i``
    is accepted; an uphill move is accepted with probability ``exp(-(c_j - c_i) / T)``, after which
    ``T <- max(T / alpha_T, temperature_floor)`` and ``nFail <- 0``; a rejected uphill move raises
    ``T <- T * alpha_T`` (and resets ``nFail``) once ``nFail > nFail_max``, else ``nFail += 1``.

    The floor on ``T`` (decision 11) keeps repeated uphill acceptances (every tiny uphill step in a
    Gaussian tail halves ``T``) from driving ``T`` to a subnormal or to ``0.0``, where ``T * alpha_T``
    stays ``0`` and the tree can never climb again: it then samples until ``max_iterations`` without
    reaching the goal. OMPL's T-RRT has a ``min_temperature`` for the same reason (``10e-10`` in its
    former implementation, davetcoleman/ompl ``src/ompl/geometric/planners/rrt/src/TRRT.cpp``); the
    log of its issue "TRRT hangs" (ompl/ompl#154, 2dmap test) reports an auto-detected temperature
    scale ``K constant detected to be 0.000000`` before the hang.

Cost normalisation (a decision)
    The thesis compares raw costs: ``exp(-(c_j - c_i) / T)``, with ``T`` in cost units. OMPL's former
    TRRT divides by the edge length and by a constant ``K`` (the average state cost):
    ``exp(-((c_j - c_i) / d) / (K * T))``; OMPL's current TRRT divides the temperature decrease by
    the cost range seen so far (Devaurs et al.'s refinement). We keep the thesis' raw difference as
    the default because (a) the cost maps here have a fixed, known scale (a person's peak is the
    amplitude ``A = 1``, the private boundary ``exp(-2) = 0.135``), so ``T`` has a meaning without
    rescaling; (b) ``K`` only rescales the initial temperature and the floor (``T`` adapts anyway),
    and ``K`` = average cost is ``0`` on an empty map (as in ompl#154's log); (c) almost every edge
    has the same length ``delta_T``, so dividing by ``d`` mostly rescales ``T`` by ``1/delta_T``,
    except that it makes the short refinement edges look steep. ``TRRTConfig.cost_per_metre=True``
    gives the slope form ``(c_j - c_i) / d`` for comparison (without ``K``).

Algorithm 3 (refinementControl)
    A *refinement node* is one whose distance to its parent is below ``delta_T`` (counted when it is
    added; the root is not one). A sample is refused when ``d(q_near, q_rand) < delta_T`` and
    ``nbRefineNodes > rho_T * nbNodes``.

Collision checking
    An edge is checked exactly on the grid: every cell the segment's interior passes through (found
    from the segment's crossings of the grid lines) and both end cells. This is stricter than the
    objective's midpoint sum, so a path accepted here never has an infinite objective.

Smoothing (after the tree reached the goal; ``smooth=True``)
    Three passes, each keeping every segment collision-free and through no cell costing more than
    ``c_max`` (or than its ends), and each never increasing the objective
    ``J = L + w * integral c ds`` (:func:`~torchprox.planning.objective.objective`; ``J`` is additive
    over segments, so comparing a few segments with the ones they replace is comparing the whole
    paths):

    1. shortcuts, ``smoothing_iterations`` times: draw two path indices ``i < j``; if ``j > i + 1``
       and the straight segment ``p_i -> p_j`` is valid and costs no more than the sub-path it
       replaces, it replaces it;
    2. perturbation, ``perturb_iterations`` times (Mainprice et al., "Planning human-aware motions
       using a sampling-based costmap planner", ICRA 2011; OMPL's ``PathSimplifier::perturbPath``):
       the path is first cut into segments no longer than ``step``; then an interior waypoint drawn
       at random is moved by a Gaussian step and the move kept when the two segments through it
       cost less. The step's standard deviation shrinks geometrically from ``step / 2`` to a quarter
       cell over the pass. Shortcuts alone only straighten: a straight chord through a person's
       tail is a fixed point of them, while the optimum bends around the person (on the built-in
       scenarios this pass took the plans within 1.2x of the grid optimum from 88 % to 100 % of
       50, ``experiments/plan_builtins.py``). A move shifts a run of up to 9 consecutive
       waypoints by one Gaussian step, weighted by a tent (1 at the centre), so that a chain of
       waypoints can move together;
    3. shortcuts again, dropping the waypoints the perturbation left in straight runs.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields, replace

import numpy as np

from ..validate import as_point
from ..costmap import Grid
from ..errors import InvalidInputError
from .objective import DEFAULT_COST_WEIGHT, as_cost_array, cost_at, objective, path_length, sub_segments

__all__ = ["TRRTConfig", "TRRTResult", "plan_trrt", "restart_seeds"]


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _is_real(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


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
            exceeds it, or whose edge crosses a cell that does, is refused (SPEC decision 11).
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
    smooth: bool = True
    smoothing_iterations: int = 200
    perturb_iterations: int = 1500
    cost_weight: float = DEFAULT_COST_WEIGHT
    cost_per_metre: bool = False
    restarts: int = 1

    def __post_init__(self) -> None:
        def bad(name: str, what: str) -> InvalidInputError:
            return InvalidInputError(f"TRRTConfig.{name} must be {what}, got {getattr(self, name)!r}")

        def real(name: str) -> float:
            v = getattr(self, name)
            if not _is_real(v) or math.isnan(float(v)):
                raise bad(name, "a real number")
            return float(v)

        def integer(name: str, low: int) -> None:
            v = getattr(self, name)
            if not _is_int(v) or v < low:
                raise bad(name, f"an int >= {low}")

        for name, ok, what in (
            ("temperature", lambda v: math.isfinite(v) and v > 0, "a finite number > 0 (cost units)"),
            ("alpha", lambda v: math.isfinite(v) and v > 1, "a finite number > 1"),
            ("c_max", lambda v: v > 0, "a number > 0 (inf disables the test)"),
            ("step", lambda v: math.isfinite(v) and v > 0, "a finite number of metres > 0"),
            ("rho", lambda v: 0 <= v <= 1, "in [0, 1]"),
            ("goal_bias", lambda v: 0 <= v < 1, "in [0, 1)"),
            ("temperature_floor", lambda v: math.isfinite(v) and v > 0, "a finite number > 0 (cost units)"),
            ("cost_weight", lambda v: math.isfinite(v) and v >= 0, "a finite number >= 0"),
        ):
            if not ok(real(name)):
                raise bad(name, what)
        if self.goal_tolerance is not None:
            v = real("goal_tolerance")
            if not (math.isfinite(v) and v > 0):
                raise bad("goal_tolerance", "None or a finite number of metres > 0")
        integer("n_fail_max", 0)
        integer("max_iterations", 1)
        integer("smoothing_iterations", 0)
        integer("perturb_iterations", 0)
        integer("restarts", 1)
        for name in ("smooth", "cost_per_metre"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise bad(name, "a bool")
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

    def __repr__(self) -> str:  # the arrays would drown the numbers
        shown = ("success", "iterations", "tree_size", "objective", "length_m", "temperature_final", "seconds")
        body = ", ".join(f"{f.name}={getattr(self, f.name)!r}" for f in fields(self) if f.name in shown)
        return f"TRRTResult(path=<{len(self.path)} points>, {body})"


class _Segments:
    """Exact segment checks on one cost map: the maximum cost over the cells a segment touches."""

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
        for t0, t1 in zip(ts[:-1], ts[1:]):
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


def _point(name: str, value, cost: np.ndarray, grid: Grid) -> np.ndarray:
    p = as_point(name, value)
    x_min, x_max, y_min, y_max = grid.extent
    if not (x_min <= p[0] < x_max and y_min <= p[1] < y_max):
        raise InvalidInputError(f"{name} {p.tolist()} is outside the grid, whose extent is "
                                f"x in [{x_min}, {x_max}), y in [{y_min}, {y_max}) m")
    if not math.isfinite(float(cost_at(cost, grid, p))):
        raise InvalidInputError(f"{name} {p.tolist()} lies in a lethal cell (infinite cost)")
    return p


def _rng(seed) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is not None and not (_is_int(seed) and seed >= 0):
        raise InvalidInputError(f"seed must be a non-negative int, a numpy Generator or None, got {seed!r}")
    return np.random.default_rng(seed)


def _streams(rng: np.random.Generator) -> tuple[np.random.Generator, np.random.Generator]:
    """Two generators seeded from two draws of ``rng``: the search's uniforms and the smoother's.
    Separate streams let :func:`~torchprox.planning.batch.plan_trrt_batch` pre-draw the search's
    uniforms in blocks and still reproduce :func:`plan_trrt` exactly."""
    a, b = (int(v) for v in rng.integers(0, 2**63, size=2))
    return np.random.default_rng(a), np.random.default_rng(b)


def restart_seeds(seed, restarts: int) -> list[int]:
    """The seeds of ``restarts`` independent searches drawn from ``seed`` (``TRRTConfig.restarts``)."""
    return [int(v) for v in _rng(seed).integers(0, 2**63, size=restarts)]


def _best_of(c: np.ndarray, grid: Grid, start: np.ndarray, goal: np.ndarray, config: TRRTConfig,
             seeds: list[int], t_start: float) -> TRRTResult:
    one = replace(config, restarts=1)
    runs = [plan_trrt(c, grid, start, goal, config=one, seed=s) for s in seeds]
    return _pick_best(runs, time.perf_counter() - t_start)


def _pick_best(runs: list[TRRTResult], seconds: float) -> TRRTResult:
    """The run with the lowest objective (the first among equals; failures last), with
    ``iterations`` summed over ``runs`` and ``seconds`` set (``TRRTConfig.restarts``)."""
    best = min(runs, key=lambda r: r.objective)
    return replace(best, iterations=sum(r.iterations for r in runs), seconds=seconds)


def plan_trrt(cost, grid: Grid, start, goal, *, config: TRRTConfig | None = None,
              seed: int | np.random.Generator | None = 0) -> TRRTResult:
    """Plan a path from ``start`` to ``goal`` with T-RRT (thesis Algorithms 1-3, SPEC decision 11).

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
    """
    t_start = time.perf_counter()
    if config is None:
        config = TRRTConfig()
    if not isinstance(config, TRRTConfig):
        raise InvalidInputError(f"config must be a TRRTConfig, got {type(config).__name__}")
    if not isinstance(grid, Grid):
        raise InvalidInputError(f"grid must be a torchprox Grid, got {type(grid).__name__}")
    c = as_cost_array(cost, grid)
    p_start = _point("start", start, c, grid)
    p_goal = _point("goal", goal, c, grid)
    c_goal = float(cost_at(c, grid, p_goal))
    if c_goal > config.c_max:
        raise InvalidInputError(f"goal {p_goal.tolist()} costs {c_goal:.6g} > TRRTConfig.c_max "
                                f"({config.c_max!r}): no node there passes the transition test")
    if config.restarts > 1:
        return _best_of(c, grid, p_start, p_goal, config, restart_seeds(seed, config.restarts), t_start)
    search_rng, smooth_rng = _streams(_rng(seed))
    seg = _Segments(c, grid)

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
        # transitionTest (Algorithm 2 with SPEC decision 11: the new node's cost, and the cells of its
        # edge, against c_max)
        if c_j > c_max or edge_max > max(c_max, c_i):
            continue
        if c_j > c_i:
            dc = (c_j - c_i) / (min(step, d) if config.cost_per_metre else 1.0)
            if search_rng.random() < math.exp(-dc / temp):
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
        if d < step:
            n_refine += 1
        goal_index = try_goal(n - 1)

    success = goal_index >= 0
    empty = np.zeros((0, 2))
    raw, path = empty, empty
    obj = length = math.inf
    if success:
        chain = [goal_index]
        while parents[chain[-1]] >= 0:
            chain.append(int(parents[chain[-1]]))
        raw = nodes[chain[::-1]].copy()
        raw[0], raw[-1] = p_start, p_goal
        path = _smooth(raw, c, grid, seg, config, smooth_rng) if config.smooth else raw.copy()
        obj = objective(path, c, grid, config.cost_weight)
        length = path_length(path)
    return TRRTResult(
        path=path, success=success, iterations=iterations, tree_size=n, objective=float(obj),
        length_m=float(length), temperature_final=temp, temperature_min=t_min,
        seconds=time.perf_counter() - t_start, raw_path=raw, tree_nodes=nodes[:n].copy(),
        tree_parents=parents[:n].copy(), tree_costs=costs[:n].copy(), n_refine=n_refine,
    )


def _smooth(path: np.ndarray, c: np.ndarray, grid: Grid, seg: _Segments, config: TRRTConfig,
            rng: np.random.Generator) -> np.ndarray:
    """Shortcuts, perturbation, shortcuts (module docstring, Smoothing)."""
    p = _shortcut(path, c, grid, seg, config, rng)
    if config.perturb_iterations:
        p = _shortcut(_perturb(p, c, grid, seg, config, rng), c, grid, seg, config, rng)
    return p


#: Largest half-width (in waypoints) of one perturbation move.
_MAX_HALF_WIDTH = 4


def _perturb(path: np.ndarray, c: np.ndarray, grid: Grid, seg: _Segments, config: TRRTConfig,
             rng: np.random.Generator) -> np.ndarray:
    """Random waypoint moves that lower the objective (module docstring, Smoothing pass 2)."""
    step, c_max, w, iters = float(config.step), float(config.c_max), config.cost_weight, config.perturb_iterations
    pieces = sub_segments(np.linalg.norm(np.diff(path, axis=0), axis=1), step)
    p = np.concatenate([a + (b - a) * (np.arange(n)[:, None] / n) for a, b, n in zip(path[:-1], path[1:], pieces)]
                       + [path[-1:]])
    if len(p) < 3:
        return p
    end_cost = cost_at(c, grid, p)
    seg_j = [seg.objective(a, b, w) for a, b in zip(p[:-1], p[1:])]  # segment k joins p[k] and p[k+1]
    s0, s1 = step / 2.0, min(step / 2.0, grid.resolution / 4.0)
    last = len(p) - 1
    for it in range(iters):
        sigma = s0 * (s1 / s0) ** (it / max(1, iters - 1))
        i = int(rng.integers(1, last))
        h = int(rng.integers(0, _MAX_HALF_WIDTH + 1))  # move the waypoints i-h..i+h, a tent of weights
        lo, hi = max(1, i - h), min(last - 1, i + h)
        weight = 1.0 - np.abs(np.arange(lo, hi + 1) - i)[:, None] / (h + 1.0)
        moved = p[lo:hi + 1] + weight * rng.normal(0.0, sigma, 2)
        c_moved = [seg.at(x, y) for x, y in moved.tolist()]
        if not all(v <= c_max for v in c_moved):  # lethal cells: refused by clear() below
            continue
        trial = [p[lo - 1].tolist(), *moved.tolist(), p[hi + 1].tolist()]
        new_j = [seg.objective(a, b, w) for a, b in zip(trial[:-1], trial[1:])]
        if not sum(new_j) < sum(seg_j[lo - 1:hi + 1]):
            continue
        ends = [float(end_cost[lo - 1]), *c_moved, float(end_cost[hi + 1])]
        if not all(seg.clear(trial[k], trial[k + 1], max(c_max, ends[k], ends[k + 1])) for k in range(len(trial) - 1)):
            continue
        p[lo:hi + 1], end_cost[lo:hi + 1] = moved, c_moved
        seg_j[lo - 1:hi + 1] = new_j
    return p


def _shortcut(path: np.ndarray, c: np.ndarray, grid: Grid, seg: _Segments, config: TRRTConfig,
              rng: np.random.Generator) -> np.ndarray:
    """Random vertex-to-vertex shortcuts that keep the objective from increasing (module docstring)."""
    p = path.copy()
    w = config.cost_weight
    seg_j = [seg.objective(a, b, w) for a, b in zip(p[:-1], p[1:])]  # segment k joins p[k] and p[k+1]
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
