"""Grid-optimal reference planner on the one objective of :mod:`torchprox.planning.objective`.

:func:`plan_grid` returns the polyline of cell centres (with the exact start and goal as its end
points) that minimises ``J = L + w * integral c ds`` (:func:`~torchprox.planning.objective.objective`)
among all polylines whose segments are the graph's moves. It is the reference ``L_opt`` of the
reward's ``dL`` (decision 9) and the yardstick any sampling planner (T-RRT) is compared with.

Graph
    Nodes are the grid's cells (node ``row * W + col``); lethal cells (``cost == inf``) have no
    edges. A directed edge joins a cell's centre to the centre of each neighbour in the move set:

    * ``connectivity=4``: the 4 axial moves (length ``res``). A shortest 4-connected path is a
      Manhattan path: its length exceeds the straight line by up to ``sqrt(2)`` (+41 %, at 45°).
    * ``connectivity=8``: plus the 4 diagonals (``sqrt(2) res``). Worst excess +8.24 %, at
      22.5° (``sqrt(4 - 2 sqrt 2)``).
    * ``connectivity=16`` (default): plus the 8 knight moves ``(±1, ±2), (±2, ±1)``
      (``sqrt(5) res``). Worst excess +2.75 %, at 13.3° (``sqrt(10 - 4 sqrt 5)``, at
      ``atan(sqrt 5 - 2)``, between the axial and the knight direction; +1.3 % at most
      between the knight and the diagonal directions).

    (A shortest free-space path combines the two moves either side of the goal's direction;
    between the axial move and a move of slope 1/a the length is ``dx + k dy`` with
    ``k = len - a``, and ``(dx + k dy) / sqrt(dx^2 + dy^2)`` peaks at ``sqrt(1 + k^2)`` where
    ``dy / dx = k``: :data:`METRIC_BIAS`.)

    On a free map these bounds are the whole error of the returned length; with costs the
    optimum over grid polylines can also differ from the continuous optimum by where the
    polyline crosses cell borders.

Edge weights
    The weight of an edge is *exactly* ``objective([centre_u, centre_v], cost, grid, w)``: the
    same sub-segment count (``objective.sub_segments``), the same midpoints and the same
    cell look-up, evaluated with the same floating-point operations for all cells at once (the
    sample row depends only on the row and the sample column only on the column, so each
    sample is one ``cost[rows, cols]`` gather). Hence the graph's shortest path minimises the
    objective itself, and a path's graph distance equals ``objective`` of the path up to
    summation order (about 1e-15 relative). A knight move's middle sample lies on a cell border
    by construction; the cell look-up (``floor``) then decides, as it does for any path.

Lethal cells and corner cutting
    An edge exists only if no sample of it is lethal (``inf``), and, stricter than the
    objective's samples, only if the segment never *touches* a lethal cell: a diagonal touches
    its two side cells at their common corner, so it needs both to be non-lethal (no squeezing
    between two obstacle corners); a knight move crosses four cells (its own two plus the two
    it passes between), all of which must be non-lethal. The optimum is therefore over grid
    polylines that keep off lethal cells, and its objective is always finite.

Start and goal
    The exact start joins the centre of the cell containing it, and the centre of the goal's
    cell joins the exact goal, each with its ``objective`` as weight; start and goal in the
    same cell give the direct segment. Start or goal outside the grid is an input error; in a
    lethal cell, or with no path between them, the result has ``success=False``, an empty path
    and ``objective = length_m = inf``.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..costmap import Grid
from ..errors import InvalidInputError
from ..validate import as_number, as_point, check_choice, check_instance, is_int
from .objective import DEFAULT_COST_WEIGHT, as_cost_array, cell_of, objective, path_length, sub_segments

if TYPE_CHECKING:
    from scipy.sparse import csr_matrix

__all__ = ["CONNECTIVITIES", "METRIC_BIAS", "GridPlanResult", "grid_graph", "grid_moves", "plan_grid"]

#: Move sets: (d_row, d_col) offsets of each connectivity, in edge order.
CONNECTIVITIES: dict[int, tuple[tuple[int, int], ...]] = {
    4: ((0, 1), (1, 0), (0, -1), (-1, 0)),
    8: ((0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1)),
    16: ((0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1),
         (1, 2), (2, 1), (1, -2), (2, -1), (-1, 2), (-2, 1), (-1, -2), (-2, -1)),
}

#: Worst-case ratio of a shortest free-space grid path to the straight line, per connectivity
#: (the grid's metric bias): ``sqrt 2`` at 45°, ``sqrt(4 - 2 sqrt 2)`` at 22.5°, ``sqrt(10 - 4 sqrt 5)``
#: at 13.3°.
METRIC_BIAS: dict[int, float] = {4: math.sqrt(2.0), 8: math.sqrt(4.0 - 2.0 * math.sqrt(2.0)),
                                 16: math.sqrt(10.0 - 4.0 * math.sqrt(5.0))}


@dataclass(frozen=True)
class GridPlanResult:
    """Result of :func:`plan_grid`.

    Attributes:
        path: (P, 2) float64 polyline in metres: the exact start, the centres of the cells passed,
            the exact goal (empty (0, 2) when ``success`` is False).
        success: whether a path was found.
        objective: :func:`~torchprox.planning.objective.objective` of ``path`` (``inf`` on failure).
        length_m: length of ``path`` in metres (``inf`` on failure).
        seconds: wall-clock time of the call.
    """

    path: np.ndarray
    success: bool
    objective: float
    length_m: float
    seconds: float


def grid_moves(connectivity: int) -> tuple[tuple[int, int], ...]:
    """The (d_row, d_col) moves of ``connectivity``.

    Args:
        connectivity: 4, 8 or 16 (a Python or numpy int).

    Returns:
        The moves, in edge order (:data:`CONNECTIVITIES`).

    Raises:
        InvalidInputError: any other value (a bool included).
    """
    check_choice("connectivity", int(connectivity) if is_int(connectivity) else connectivity, CONNECTIVITIES)
    return CONNECTIVITIES[connectivity]


def _check_weight(cost_weight) -> float:
    return as_number("cost_weight", cost_weight, lo=0.0)


def _centres(grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """Cell-centre x of each column (W,) and y of each row (H,), float64 (the path's points)."""
    h, w = grid.shape
    x0, y0 = grid.origin
    return x0 + (np.arange(w) + 0.5) * grid.resolution, y0 + (np.arange(h) + 0.5) * grid.resolution


def _index(idx: np.ndarray):
    """``idx`` as a slice where it is consecutive (a view instead of a gather), else itself."""
    if len(idx) and idx[-1] - idx[0] == len(idx) - 1 and (len(idx) < 2 or bool((np.diff(idx) == 1).all())):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


#: Grids up to this many cells keep their moves' geometry between plans (:func:`_move_geometry`;
#: about 250 bytes a cell for the 16 moves, so at most 8 such grids hold about 2 GB).
GEOMETRY_CACHE_CELLS = 1 << 20


def _move_geometry(grid: Grid, dr: int, dc: int):
    """What :func:`_window_weights` computes from the grid alone, for the move ``(dr, dc)``: the
    source cells' (row slice, col slice), the segment lengths and piece counts, and for each piece
    count the sample cells' row and column indices (slices where consecutive). Kept for grids of
    at most :data:`GEOMETRY_CACHE_CELLS` cells: a robot plans many maps on one grid, and this is
    most of the table's arithmetic that is not the map's."""
    h, wd = (int(v) for v in grid.shape)
    key = ((float(grid.origin[0]), float(grid.origin[1])), (h, wd), float(grid.resolution))
    if h * wd > GEOMETRY_CACHE_CELLS:
        return _geometry(*key, dr, dc)
    return _cached_geometry(*key, dr, dc)


def _geometry(origin: tuple[float, float], shape: tuple[int, int], resolution: float, dr: int, dc: int):
    grid = Grid(origin, shape, resolution)
    h, wd = shape
    res = resolution
    x0, y0 = origin
    xs, ys = _centres(grid)
    rs = slice(max(0, -dr), max(max(0, -dr), min(h, h - dr)))
    cs = slice(max(0, -dc), max(max(0, -dc), min(wd, wd - dc)))
    if rs.start == rs.stop or cs.start == cs.stop:  # the grid is too small for this move
        return rs, cs, None, None, ()
    r = np.arange(h)[rs]
    col = np.arange(wd)[cs]
    p0y, p0x = ys[r], xs[col]
    segy, segx = ys[r + dr] - p0y, xs[col + dc] - p0x  # exactly np.diff of the path's points
    sq = segx[None, :] * segx[None, :] + segy[:, None] * segy[:, None]  # norm's (x*x).sum(), x then y
    seg_len = np.sqrt(sq)
    pieces = sub_segments(seg_len, res / 4.0)
    # one value per move type normally; the loop keeps exactness should rounding ever split it
    values = [n for n in range(int(pieces.min()), int(pieces.max()) + 1)
              if n == pieces.min() or n == pieces.max() or bool((pieces == n).any())]
    samples = []
    for n in values:
        cells = []
        for k in range(n):
            frac = (k + 0.5) / n
            rows = np.floor((p0y + frac * segy - y0) / res).astype(np.int64)
            cols = np.floor((p0x + frac * segx - x0) / res).astype(np.int64)
            # a sample between two centres lies in the grid; clip only guards the indexing
            cells.append((_index(np.clip(rows, 0, h - 1)), _index(np.clip(cols, 0, wd - 1))))
        samples.append((n, tuple(cells)))
    for a in (seg_len, pieces):
        a.flags.writeable = False
    return rs, cs, seg_len, pieces, tuple(samples)


_cached_geometry = functools.lru_cache(maxsize=8 * 16)(_geometry)  # 8 grids of 16 moves


def grid_graph(cost, grid: Grid, *, cost_weight: float = DEFAULT_COST_WEIGHT, connectivity: int = 16) -> csr_matrix:
    """The planner's directed graph as a ``scipy.sparse`` CSR matrix (H*W, H*W).

    Node ``row * W + col`` is the centre of cell ``[row, col]``; entry ``(u, v)`` is
    ``objective([centre_u, centre_v], cost, grid, cost_weight)`` for every allowed move (see the
    module docstring); absent entries are non-edges.
    """
    check_instance("grid", grid, Grid, what="a torchprox Grid")
    c = as_cost_array(cost, grid)
    w = _check_weight(cost_weight)
    moves = grid_moves(connectivity)
    return _graph(c, grid, w, moves)


def _graph(c: np.ndarray, grid: Grid, w: float, moves) -> csr_matrix:
    from scipy.sparse import csr_matrix  # scipy only when planning: `import torchprox` needs torch, numpy

    table = _weight_table(c, grid, w, moves)
    n, k = table.shape
    valid = np.isfinite(table)
    indices = _padded_structure(grid.shape, moves)[0].reshape(n, k)[valid]
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(valid.sum(1), out=indptr[1:])
    return csr_matrix((table[valid], indices, indptr), shape=(n, n))


def _weight_table(c: np.ndarray, grid: Grid, w: float, moves) -> np.ndarray:
    """(H*W, K) weight of move ``j`` from node ``u`` (``inf``: no edge): :func:`_window_weights`
    of the whole grid."""
    h, wd = grid.shape
    return _window_weights(c, grid, (0, h, 0, wd), w, moves)


@functools.lru_cache(maxsize=4)
def _padded_structure(shape: tuple[int, int], moves) -> tuple[np.ndarray, np.ndarray]:
    """CSR ``indices`` and ``indptr`` with every move of every node (targets off the grid point
    back at the node itself; their weight is ``inf``). Cached: a robot re-plans on one grid."""
    h, wd = shape
    n, k = h * wd, len(moves)
    rows, cols = np.divmod(np.arange(n, dtype=np.int32), np.int32(wd))
    table = np.empty((n, k), dtype=np.int32)
    for j, (dr, dc) in enumerate(moves):
        inside = (rows + dr >= 0) & (rows + dr < h) & (cols + dc >= 0) & (cols + dc < wd)
        table[:, j] = np.where(inside, rows * wd + cols + (dr * wd + dc), rows * wd + cols)
    indices = table.reshape(-1)
    indptr = np.arange(0, n * k + 1, k, dtype=np.int64 if n * k >= 2**31 else np.int32)
    indices.flags.writeable = False
    indptr.flags.writeable = False
    return indices, indptr


def _shortest(c: np.ndarray, grid: Grid, w: float, moves, src: int) -> tuple[np.ndarray, np.ndarray]:
    """Dijkstra from ``src``: (distances, predecessors). The graph keeps every node's K moves,
    the forbidden ones with weight ``inf``, which ``limit`` (the largest float) tells scipy to
    ignore; this skips compressing K*H*W entries (about 1 s on a 1000 x 1000 grid)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    n = c.size
    indices, indptr = _padded_structure(tuple(grid.shape), tuple(moves))
    graph = csr_matrix((_weight_table(c, grid, w, moves).reshape(-1), indices, indptr), shape=(n, n))
    return dijkstra(graph, directed=True, indices=src, return_predecessors=True, limit=np.finfo(np.float64).max)


def _window_weights(c_w: np.ndarray, grid: Grid, box: tuple[int, int, int, int], w: float, moves) -> np.ndarray:
    """(h*w, K) weights of the moves whose source and target both lie in the sub-grid ``box = (r0,
    r1, c0, c1)`` (rows r0..r1-1, columns c0..c1-1 of ``grid``), ``c_w`` being the merged map's
    values there; ``inf`` where a move is not allowed or leaves the box. Each weight is the
    segment's objective (module docstring, Edge weights) from the whole grid's move geometry
    (:func:`_move_geometry`, sliced), so a box's weights are the whole table's to the last bit;
    the same arithmetic as ``path_cost_integral``."""
    r0, r1, c0, c1 = box
    h, wd = r1 - r0, c1 - c0
    lethal = np.isinf(c_w)
    table = np.full((h, wd, len(moves)), np.inf)
    for j, (dr, dc) in enumerate(moves):
        rs, cs, seg_len, pieces, samples = _move_geometry(grid, dr, dc)
        ra, rb = max(r0, r0 - dr, rs.start), min(r1, r1 - dr, rs.stop)
        ca, cb = max(c0, c0 - dc, cs.start), min(c1, c1 - dc, cs.stop)
        if seg_len is None or ra >= rb or ca >= cb:
            continue
        sub_r, sub_c = slice(ra - rs.start, rb - rs.start), slice(ca - cs.start, cb - cs.start)
        seg, pcs = seg_len[sub_r, sub_c], pieces[sub_r, sub_c]
        integral = np.zeros_like(seg)
        for n, cells in samples:
            acc = np.zeros_like(seg)
            for rows, cols in cells:
                acc += c_w[_sub(rows, sub_r, r0)][:, _sub(cols, sub_c, c0)]
            integral = acc if len(samples) == 1 else np.where(pcs == n, acc, integral)
        integral *= seg / pcs
        ok = np.isfinite(integral)
        touched = [(0, 0), (dr, dc)]
        if abs(dr) == 1 and abs(dc) == 1:
            touched += [(dr, 0), (0, dc)]
        elif abs(dc) == 2:
            touched += [(0, dc // 2), (dr, dc // 2)]
        elif abs(dr) == 2:
            touched += [(dr // 2, 0), (dr // 2, dc)]
        for tr, tc in touched:
            ok &= ~lethal[ra - r0 + tr:rb - r0 + tr, ca - c0 + tc:cb - c0 + tc]
        weight = seg + w * integral if w > 0 else seg.copy()
        weight[~ok] = np.inf
        table[ra - r0:rb - r0, ca - c0:cb - c0, j] = weight
    return table.reshape(h * wd, len(moves))


def _sub(idx, part: slice, offset: int):
    """The entries ``part`` of a sample's cell indices (a slice or an index array) less
    ``offset``: a slice stays a slice (a view, not a gather)."""
    if isinstance(idx, slice):
        return slice(idx.start + part.start - offset, idx.start + part.stop - offset)
    return idx[part] - offset


def _ellipse_box(grid: Grid, a: np.ndarray, b: np.ndarray, major: float) -> tuple[int, int, int, int]:
    """(r0, r1, c0, c1): the cells, with a cell's margin, whose centres may lie in the ellipse of
    foci ``a``, ``b`` (m) and major axis ``major`` (m): every point ``p`` with
    ``|p - a| + |p - b| <= major``. The whole grid for an infinite ``major``."""
    h, wd = grid.shape
    if not math.isfinite(major):
        return 0, h, 0, wd
    half_a = major / 2.0
    focal = float(np.hypot(*(b - a))) / 2.0
    half_b = math.sqrt(max(half_a * half_a - focal * focal, 0.0))
    theta = math.atan2(float(b[1] - a[1]), float(b[0] - a[0]))
    hx = math.hypot(half_a * math.cos(theta), half_b * math.sin(theta))
    hy = math.hypot(half_a * math.sin(theta), half_b * math.cos(theta))
    mx, my = (a + b) / 2.0
    x0, y0 = grid.origin
    res = grid.resolution
    c0 = max(0, math.floor((mx - hx - x0) / res) - 1)
    c1 = min(wd, math.floor((mx + hx - x0) / res) + 2)
    r0 = max(0, math.floor((my - hy - y0) / res) - 1)
    r1 = min(h, math.floor((my + hy - y0) / res) + 2)
    return r0, r1, c0, c1


#: First window of :func:`plan_grid_window`: the ellipse whose major axis is this many times the
#: distance between the start's and the goal's cell centres (plus :data:`WINDOW_SLACK_M`).
WINDOW_STRETCH = 1.3
WINDOW_SLACK_M = 0.5


def plan_grid_window(cost_box, grid: Grid, start, goal, *, cost_weight: float = DEFAULT_COST_WEIGHT,
                     connectivity: int = 16) -> tuple[np.ndarray, bool]:
    """:func:`plan_grid`'s path (the same cells, node for node) found without the whole map.

    Every objective is at least the length of its path, so a path of objective ``D`` between the
    start's and the goal's cell centres lies in the ellipse of those foci and major axis ``D``.
    The search runs on the cells of such an ellipse's bounding box (``cost_box`` is asked for
    their merged-map values only), first for a guessed ``D``; if the best path there costs more
    than the guess, once more on the ellipse of that path's objective, which holds every better
    path. Inside the box every weight is :func:`plan_grid`'s (the same geometry and arithmetic),
    and scipy's Dijkstra settles nodes in the order of (distance, index), which a box preserves,
    so the path is :func:`plan_grid`'s exactly, ties included (tests/test_grid_planner.py).

    Args:
        cost_box: ``(r0, r1, c0, c1) -> (r1 - r0, c1 - c0)`` float64 merged-map values of those
            rows and columns (``inf`` lethal, no NaN).
        grid, start, goal, cost_weight, connectivity: as :func:`plan_grid` (the points inside
            the grid: checked by the caller).

    Returns:
        ``(path (P, 2) m, success)``: :func:`plan_grid`'s ``path`` and ``success``.
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    w = _check_weight(cost_weight)
    moves = grid_moves(connectivity)
    s, g = np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64)
    (s_row, s_col, _), (g_row, g_col, _) = cell_of(s, grid), cell_of(g, grid)
    sr, sc, gr, gc = int(s_row), int(s_col), int(g_row), int(g_col)
    if (sr, sc) == (gr, gc):
        ends = cost_box(sr, sr + 1, sc, sc + 1)
        return (np.empty((0, 2)), False) if math.isinf(ends[0, 0]) else (np.stack([s, g]), True)
    xs, ys = _centres(grid)
    a, b = np.array([xs[sc], ys[sr]]), np.array([xs[gc], ys[gr]])
    guess = WINDOW_STRETCH * float(np.hypot(*(b - a))) + WINDOW_SLACK_M
    while True:
        r0, r1, c0, c1 = box = _ellipse_box(grid, a, b, guess)
        c_w = cost_box(*box)
        if math.isinf(c_w[sr - r0, sc - c0]) or math.isinf(c_w[gr - r0, gc - c0]):
            return np.empty((0, 2)), False
        h, wd = r1 - r0, c1 - c0
        indices, indptr = _padded_structure.__wrapped__((h, wd), tuple(moves))
        graph = csr_matrix((_window_weights(c_w, grid, box, w, moves).reshape(-1), indices, indptr),
                           shape=(h * wd, h * wd))
        src, dst = (sr - r0) * wd + (sc - c0), (gr - r0) * wd + (gc - c0)
        limit = guess if math.isfinite(guess) else np.finfo(np.float64).max
        dist, pred = dijkstra(graph, directed=True, indices=src, return_predecessors=True, limit=limit)
        d = float(dist[dst])
        if math.isfinite(d) and d <= guess:
            break
        if not math.isfinite(guess):
            return np.empty((0, 2)), False  # the whole grid searched: no path at all
        guess = d if math.isfinite(d) else math.inf  # holds every better path; inf: search everything
    local = _chain(pred, src, dst)
    rows, cols = local // wd + r0, local % wd + c0
    return _path_through(s, g, rows * grid.shape[1] + cols, grid), True


def _chain(pred: np.ndarray, src: int, dst: int) -> np.ndarray:
    """The nodes of Dijkstra's shortest path from ``src`` to ``dst``, in order, from its
    predecessors ``pred``."""
    chain = [dst]
    while chain[-1] != src:
        chain.append(int(pred[chain[-1]]))
    return np.array(chain[::-1])


def _path_through(s: np.ndarray, g: np.ndarray, nodes: np.ndarray, grid: Grid) -> np.ndarray:
    """The exact start, the centres of ``nodes`` (row * W + col), the exact goal; a point equal
    to the one before it (a start or goal exactly on a centre) dropped."""
    _, wd = grid.shape
    xs, ys = _centres(grid)
    centres = np.stack([xs[nodes % wd], ys[nodes // wd]], -1)
    path = np.concatenate([s[None], centres, g[None]])
    keep = np.ones(len(path), dtype=bool)
    keep[1:] = np.any(path[1:] != path[:-1], axis=1)
    return path[keep]


def _point(name: str, value, grid: Grid) -> np.ndarray:
    p = as_point(name, value)
    _, _, inside = cell_of(p, grid)
    if not bool(inside):
        raise InvalidInputError(f"{name} {tuple(p)} lies outside the grid, extent {grid.extent}")
    return p


def _failure(t0: float) -> GridPlanResult:
    return GridPlanResult(np.empty((0, 2)), False, math.inf, math.inf, time.perf_counter() - t0)


def plan_grid(
    cost,
    grid: Grid,
    start,
    goal,
    *,
    cost_weight: float = DEFAULT_COST_WEIGHT,
    connectivity: int = 16,
) -> GridPlanResult:
    """Grid-optimal path from ``start`` to ``goal`` on the objective ``L + w * integral c ds``.

    Args:
        cost: (H, W) merged cost map (numpy or torch; ``inf`` in lethal cells, no NaN, >= 0).
        grid: the map's :class:`~torchprox.costmap.Grid`.
        start, goal: (x, y) in metres, inside the grid.
        cost_weight: ``w`` of the objective (>= 0; default
            :data:`~torchprox.planning.objective.DEFAULT_COST_WEIGHT`).
        connectivity: 4, 8 or 16 moves per cell (default 16: 8-connectivity plus knight moves;
            see the module docstring for each one's metric bias).

    Returns:
        :class:`GridPlanResult`; its ``objective`` is ``objective(path, cost, grid, cost_weight)``,
        comparable with any planner's. Dijkstra (``scipy.sparse.csgraph``) on the graph of
        :func:`grid_graph`.

    Raises:
        InvalidInputError: bad cost map, grid, points, weight or connectivity.
    """
    t0 = time.perf_counter()
    check_instance("grid", grid, Grid, what="a torchprox Grid")
    c = as_cost_array(cost, grid)
    w = _check_weight(cost_weight)
    moves = grid_moves(connectivity)
    s = _point("start", start, grid)
    g = _point("goal", goal, grid)
    (s_row, s_col, _), (g_row, g_col, _) = cell_of(s, grid), cell_of(g, grid)
    sr, sc, gr, gc = int(s_row), int(s_col), int(g_row), int(g_col)
    if math.isinf(c[sr, sc]) or math.isinf(c[gr, gc]):
        return _failure(t0)
    if (sr, sc) == (gr, gc):
        path = np.stack([s, g])
    else:
        _, wd = grid.shape
        src, dst = sr * wd + sc, gr * wd + gc
        dist, pred = _shortest(c, grid, w, moves, src)
        if not math.isfinite(dist[dst]):
            return _failure(t0)
        path = _path_through(s, g, _chain(pred, src, dst), grid)
    return GridPlanResult(path, True, objective(path, c, grid, w), path_length(path), time.perf_counter() - t0)
