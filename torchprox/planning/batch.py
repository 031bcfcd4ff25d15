"""Many T-RRT problems in one call: :func:`plan_trrt_batch` grows ``B`` trees in lockstep.

Each Algorithm 1 iteration (thesis §2.4) is one set of numpy operations over all the trees that
have not finished, so the learners of chapter 4, which plan on thousands of maps, pay the
interpreter's overhead once per iteration rather than once per tree. Tree ``b`` is the tree
:func:`~torchprox.planning.trrt.plan_trrt` grows for the same map, points, config and seed, node
for node and bit for bit, and so is its smoothed path: the input checks, the random streams, the
path read-back, the smoothing and the result are :mod:`~torchprox.planning.trrt`'s own functions.
Smoothing runs per plan after the search (``config.smooth=False`` gives the raw paths at the full
batched rate). ``docs/trrt.md`` ("Many plans at once") says how the batched loop stays exact.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from ..costmap import Grid
from ..errors import InvalidInputError
from ..validate import check_int
from .objective import as_cost_array, cost_at
from .trrt import (
    TRRTConfig,
    TRRTResult,
    check_goal_cost,
    check_grid_and_config,
    check_point,
    finish_plan,
    pick_best,
    restart_seeds,
    seed_streams,
    self_tuning_test,
)

__all__ = ["plan_trrt_batch"]

_BLOCK = 4096  # uniforms pre-drawn per tree at a time


class _BatchSegments:
    """The exact segment check of :meth:`~torchprox.planning.trrt.Segments.max_cost` for one segment
    per row, vectorised.

    Segments are at most ``max_len`` metres long, so each crosses at most
    ``floor(max_len / res) + 1`` grid lines per axis; the crossings are padded to that count."""

    def __init__(self, costs: np.ndarray, grid: Grid, max_len: float):
        n_b, self.h, self.w = costs.shape
        # one lethal cell of border: a point outside the grid clips onto it (``at``), so one
        # gather gives ``inf`` there without a separate inside mask
        padded = np.full((n_b, self.h + 2, self.w + 2), np.inf)
        padded[:, 1:-1, 1:-1] = costs
        self.flat = padded.ravel()
        self.stride = (self.h + 2) * (self.w + 2)
        self.x0, self.y0 = (float(v) for v in grid.origin)
        self.res = float(grid.resolution)
        self.k = math.floor(max_len / self.res) + 2
        self.offsets = np.arange(self.k, dtype=np.float64)

    def at(self, b: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Cost of the cell containing ``(x[i], y[i])`` on map ``b[i]`` (``inf`` outside)."""
        # any cell outside the grid clips onto the lethal border (index 0 or h + 1 / w + 1)
        row = np.clip(np.floor((y - self.y0) / self.res), -1, self.h) + 1
        col = np.clip(np.floor((x - self.x0) / self.res), -1, self.w) + 1
        base = (b * self.stride).reshape(b.shape + (1,) * (x.ndim - b.ndim))
        return self.flat[base + (row * (self.w + 2) + col).astype(np.int64)]

    def max_cost(self, b: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(S,) max cost over the cells segment ``p[i] -> q[i]`` (each (S, 2)) passes through on map ``b[i]``."""
        ts = [np.zeros((len(b), 1)), np.ones((len(b), 1))]
        for axis, o in ((0, self.x0), (1, self.y0)):
            a, e = p[:, axis], q[:, axis]
            lo, hi = np.minimum(a, e), np.maximum(a, e)
            first = np.ceil((lo - o) / self.res)
            last = np.floor((hi - o) / self.res)
            k = first[:, None] + self.offsets  # candidate grid lines
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # t = +-inf: no crossing
                t = (o + k * self.res - a[:, None]) / (e - a)[:, None]
            ok = (e != a)[:, None] & (k <= last[:, None]) & (t > 0.0) & (t < 1.0)
            ts.append(np.where(ok, t, 1.0))
        t = np.sort(np.concatenate(ts, axis=1), axis=1)
        s = 0.5 * (t[:, :-1] + t[:, 1:])
        dx, dy = (q[:, 0] - p[:, 0])[:, None], (q[:, 1] - p[:, 1])[:, None]
        mids = self.at(b, p[:, 0:1] + s * dx, p[:, 1:2] + s * dy).max(axis=1)
        ends = np.maximum(self.at(b, p[:, 0], p[:, 1]), self.at(b, q[:, 0], q[:, 1]))
        return np.maximum(mids, ends)


def _as_points(name: str, value, b: int) -> np.ndarray:
    arr = value.detach().cpu().numpy() if hasattr(value, "detach") else np.asarray(value)
    try:
        arr = np.asarray(arr, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be numbers of shape ({b}, 2), got {value!r}") from exc
    if arr.shape == (2,):
        arr = np.broadcast_to(arr, (b, 2))
    if arr.shape != (b, 2):
        raise InvalidInputError(f"{name} must have shape ({b}, 2) or (2,) (x, y in m), got {arr.shape}")
    return arr


def plan_trrt_batch(costs, grid: Grid, starts, goals, *, config: TRRTConfig | None = None,
                    seeds: Sequence[int] | None = None) -> list[TRRTResult]:
    """Plan ``B`` problems with T-RRT at once; result ``b`` equals
    ``plan_trrt(costs[b], grid, starts[b], goals[b], config=config, seed=seeds[b])`` (``docs/trrt.md``).

    Args:
        costs: (B, H, W) merged cost maps on one ``grid`` (numpy or torch, or a sequence of (H, W)
            maps; ``inf`` in lethal cells, >= 0, no NaN).
        grid: the maps' :class:`~torchprox.costmap.Grid`.
        starts, goals: (B, 2) or one (2,) point for all, metres; each as ``plan_trrt`` requires
            (inside the grid, not lethal; each goal costing at most ``config.c_max``).
        config: one :class:`~torchprox.planning.trrt.TRRTConfig` for all (default ``TRRTConfig()``).
        seeds: ``B`` non-negative ints (default ``0, 1, ..., B - 1``).

    Returns:
        ``B`` :class:`~torchprox.planning.trrt.TRRTResult`; each one's ``seconds`` is the
        batch's wall-clock time divided by ``B`` (the amortised time per plan).

    Raises:
        InvalidInputError: bad maps, points, config or seeds, naming the problem index.
    """
    t_start = time.perf_counter()
    config = check_grid_and_config(grid, config)
    if hasattr(costs, "detach"):
        costs = costs.detach().cpu().numpy()
    if isinstance(costs, np.ndarray):
        if costs.ndim != 3:
            raise InvalidInputError(f"costs must have shape (B, H, W), got {costs.shape}")
        maps = list(costs)
    elif isinstance(costs, Sequence) and not isinstance(costs, (str, bytes)):
        maps = list(costs)
    else:  # not check_instance: a str is a Sequence too
        raise InvalidInputError(f"costs must be a (B, H, W) array or a sequence of (H, W) maps, "
                                f"got {type(costs).__name__}")
    n_b = len(maps)
    if n_b == 0:
        raise InvalidInputError("costs must hold at least one map")
    c = np.stack([as_cost_array(m, grid) for m in maps])
    seeds = list(range(n_b)) if seeds is None else list(seeds)
    if len(seeds) != n_b:
        raise InvalidInputError(f"seeds must hold one seed per map ({n_b}), got {len(seeds)}")
    for i, s in enumerate(seeds):
        check_int(f"seeds[{i}]", s, at_least=0, what="a non-negative int")
    starts, goals = _as_points("starts", starts, n_b), _as_points("goals", goals, n_b)
    for i in range(n_b):
        check_point(f"starts[{i}]", starts[i], c[i], grid)
        check_point(f"goals[{i}]", goals[i], c[i], grid)
    c_goal = np.array([check_goal_cost(f"goals[{i}]", goals[i], c[i], grid, config) for i in range(n_b)])

    if config.restarts > 1:  # each problem's restarts become problems of their own
        k = config.restarts
        expanded = [seed for s in seeds for seed in restart_seeds(int(s), k)]
        runs = plan_trrt_batch(np.repeat(c, k, axis=0), grid, np.repeat(starts, k, axis=0), np.repeat(goals, k, axis=0),
                               config=replace(config, restarts=1), seeds=expanded)
        per_plan = (time.perf_counter() - t_start) / n_b
        return [pick_best(runs[i * k:(i + 1) * k], per_plan) for i in range(n_b)]
    streams = [seed_streams(int(s)) for s in seeds]
    search = [a for a, _ in streams]
    step, rho, c_max, tol = float(config.step), float(config.rho), float(config.c_max), config.tolerance
    alpha, floor, n_fail_max = float(config.alpha), float(config.temperature_floor), int(config.n_fail_max)
    goal_bias = float(config.goal_bias)
    x_min, x_max, y_min, y_max = grid.extent
    width, height = x_max - x_min, y_max - y_min
    seg = _BatchSegments(c, grid, max(step, tol))

    cap = config.max_iterations + 2
    nodes = np.zeros((n_b, cap, 2))
    parents = np.full((n_b, cap), -1, dtype=np.int64)
    node_cost = np.zeros((n_b, cap))
    nodes[:, 0] = starts
    node_cost[:, 0] = [float(cost_at(c[i], grid, starts[i])) for i in range(n_b)]
    n = np.ones(n_b, dtype=np.int64)
    n_refine = np.zeros(n_b, dtype=np.int64)
    temp = np.full(n_b, float(config.temperature))
    t_min = temp.copy()
    self_tuning = config.temperature_rule == "self-tuning"
    c_best, c_worst = node_cost[:, 0].copy(), node_cost[:, 0].copy()  # each tree's cost range (self-tuning)
    n_fail = np.zeros(n_b, dtype=np.int64)
    goal_index = np.full(n_b, -1, dtype=np.int64)
    iterations = np.zeros(n_b, dtype=np.int64)
    uniforms = np.stack([g.random(_BLOCK) for g in search])
    ptr = np.zeros(n_b, dtype=np.int64)

    def try_goal(rows: np.ndarray, k: np.ndarray) -> None:
        """Algorithm 1's goal connection from node ``k[i]`` of tree ``rows[i]``."""
        g = goals[rows]
        gx, gy = nodes[rows, k, 0] - g[:, 0], nodes[rows, k, 1] - g[:, 1]
        d = np.sqrt(gx * gx + gy * gy)
        near = d <= tol
        if not near.any():
            return
        rows, k, d, g = rows[near], k[near], d[near], g[near]
        worst = seg.max_cost(rows, nodes[rows, k], g)
        ok = np.isfinite(worst) & (worst <= np.maximum(c_max, node_cost[rows, k]))
        rows, k, d, g = rows[ok], k[ok], d[ok], g[ok]
        at_goal = d == 0.0
        goal_index[rows[at_goal]] = k[at_goal]
        r, kk = rows[~at_goal], k[~at_goal]
        slot = n[r]
        nodes[r, slot], parents[r, slot], node_cost[r, slot] = g[~at_goal], kk, c_goal[r]
        n[r] += 1
        goal_index[r] = slot

    try_goal(np.arange(n_b), np.zeros(n_b, dtype=np.int64))
    while True:
        rows = np.flatnonzero((goal_index < 0) & (iterations < config.max_iterations))
        if not rows.size:
            break
        low = rows[ptr[rows] + 4 > _BLOCK]
        for i in low:  # refill: keep the unread uniforms, then the stream's next ones
            rest = uniforms[i, ptr[i]:]
            uniforms[i] = np.concatenate([rest, search[i].random(_BLOCK - len(rest))])
            ptr[i] = 0
        iterations[rows] += 1
        # sampleRandomConfiguration
        u = uniforms[rows[:, None], ptr[rows][:, None] + np.arange(3)]
        ptr[rows] += 3
        to_goal = u[:, 0] < goal_bias
        rx = np.where(to_goal, goals[rows, 0], x_min + u[:, 1] * width)
        ry = np.where(to_goal, goals[rows, 1], y_min + u[:, 2] * height)
        # findNearestNeighbor (brute force; ties go to the oldest node)
        m = int(n[rows].max())
        dx = nodes[rows, :m, 0] - rx[:, None]
        dy = nodes[rows, :m, 1] - ry[:, None]
        d2 = np.where(np.arange(m) < n[rows][:, None], dx * dx + dy * dy, np.inf)
        k = np.argmin(d2, axis=1)
        d = np.sqrt(d2[np.arange(len(rows)), k])
        # refinementControl (Algorithm 3); extend is null when the sample is the node itself
        go = ~((d < step) & (n_refine[rows] > rho * n[rows])) & (d != 0.0)
        rows, k, d, rx, ry = rows[go], k[go], d[go], rx[go], ry[go]
        if not rows.size:
            continue
        f = np.minimum(step, d) / d
        near = nodes[rows, k]
        q_new = np.stack([near[:, 0] + f * (rx - near[:, 0]), near[:, 1] + f * (ry - near[:, 1])], -1)
        edge_max = seg.max_cost(rows, near, q_new)
        c_i = node_cost[rows, k]
        c_j = seg.at(rows, q_new[:, 0], q_new[:, 1])
        # transitionTest (Algorithm 2 with decision 11)
        go = np.isfinite(edge_max) & ~(c_j > c_max) & ~(edge_max > np.maximum(c_max, c_i))
        rows, k, d, q_new, c_i, c_j = rows[go], k[go], d[go], q_new[go], c_i[go], c_j[go]
        uphill = c_j > c_i
        if uphill.any():
            r = rows[uphill]
            dc = (c_j - c_i)[uphill] / (np.minimum(step, d[uphill]) if config.cost_per_metre else 1.0)
            if self_tuning:
                accept = np.zeros(len(r), dtype=bool)
                # the scalar test, tree by tree (few trees climb at once; each keeps its own T and range)
                for q, (tree, climb) in enumerate(zip(r.tolist(), dc.tolist(), strict=True)):
                    accept[q], t = self_tuning_test(climb, float(temp[tree]), float(c_best[tree]),
                                                    float(c_worst[tree]))
                    temp[tree] = max(t, floor)
                    t_min[tree] = min(t_min[tree], temp[tree])
            else:
                draw = uniforms[r, ptr[r]]
                ptr[r] += 1
                # math.exp, as the scalar loop: numpy's SIMD exp may differ in the last bit
                accept = draw < np.array([math.exp(v) for v in (-dc / temp[r]).tolist()])
                ra, rr = r[accept], r[~accept]
                temp[ra] = np.maximum(temp[ra] / alpha, floor)
                t_min[ra] = np.minimum(t_min[ra], temp[ra])
                n_fail[ra] = 0
                raise_t = n_fail[rr] > n_fail_max
                temp[rr[raise_t]] *= alpha
                n_fail[rr[raise_t]] = 0
                n_fail[rr[~raise_t]] += 1
            keep = ~uphill
            keep[np.flatnonzero(uphill)[accept]] = True
            rows, k, d, q_new, c_j = rows[keep], k[keep], d[keep], q_new[keep], c_j[keep]
        if not rows.size:
            continue
        # addNewNode, addNewEdge
        slot = n[rows]
        nodes[rows, slot], parents[rows, slot], node_cost[rows, slot] = q_new, k, c_j
        n[rows] += 1
        n_refine[rows] += d < step
        c_best[rows], c_worst[rows] = np.minimum(c_best[rows], c_j), np.maximum(c_worst[rows], c_j)
        try_goal(rows, slot)

    results = [finish_plan(c[i], grid, config, starts[i], goals[i], nodes=nodes[i, :n[i]], parents=parents[i, :n[i]],
                           costs=node_cost[i, :n[i]], goal_index=goal_index[i], iterations=iterations[i],
                           temperature_final=temp[i], temperature_min=t_min[i], n_refine=n_refine[i],
                           smooth_rng=streams[i][1]) for i in range(n_b)]
    per_plan = (time.perf_counter() - t_start) / n_b
    for r in results:
        r.seconds = per_plan
    return results
