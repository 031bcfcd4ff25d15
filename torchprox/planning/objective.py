"""The objective every planner is measured on, written once.

``J(path) = L(path) + w * integral_path c(s) ds``: the path length ``L`` in metres plus
``w = cost_weight`` (default :data:`DEFAULT_COST_WEIGHT`, metres per unit cost-metre) times the
line integral of the merged cost map ``c`` along the path. ``c`` is piecewise constant: a point
costs what the grid cell containing it costs; points outside the grid cost ``inf`` (the room's
walls). The integral is a midpoint sum over sub-segments no longer than a quarter cell, so it is
exact up to where a sub-segment straddles a cell border.

Maps here are numpy or torch ``(H, W)`` arrays on a :class:`~torchprox.costmap.Grid`, ``inf`` in
lethal cells (obstacles and the room's walls inflated by the robot's footprint, see
``inflate_obstacles``).
"""

from __future__ import annotations

import math

import numpy as np

from ..costmap import Grid
from ..errors import InvalidInputError
from ..validate import as_number, as_path

__all__ = ["DEFAULT_COST_WEIGHT", "as_cost_array", "cell_of", "cost_at", "inflate_obstacles", "midpoint_samples",
           "objective", "path_cost_integral", "path_length", "sub_segments"]

#: Weight ``w`` of the cost integral in the objective (m per unit cost-metre): one metre walked
#: through a person's centre (cost A = 1) is worth four metres of detour.
DEFAULT_COST_WEIGHT = 4.0


def as_cost_array(cost, grid: Grid) -> np.ndarray:
    """(H, W) float64 numpy copy of a torch or numpy cost map, checked against ``grid``."""
    arr = cost.detach().cpu().numpy() if hasattr(cost, "detach") else np.asarray(cost)
    arr = np.asarray(arr, dtype=np.float64)
    if arr.shape != tuple(grid.shape):
        raise InvalidInputError(f"cost map must have the grid's shape {grid.shape}, got {arr.shape}")
    if np.isnan(arr).any():
        raise InvalidInputError("cost map contains NaN")
    if (arr < 0).any():
        raise InvalidInputError("cost map must be >= 0")
    return arr


def _path(path) -> np.ndarray:
    return as_path("path", path)


def cell_of(points: np.ndarray, grid: Grid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, inside) of the cells containing ``points`` (..., 2) in metres."""
    x0, y0 = grid.origin
    col = np.floor((points[..., 0] - x0) / grid.resolution).astype(np.int64)
    row = np.floor((points[..., 1] - y0) / grid.resolution).astype(np.int64)
    h, w = grid.shape
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    return np.clip(row, 0, h - 1), np.clip(col, 0, w - 1), inside


def cost_at(cost: np.ndarray, grid: Grid, points: np.ndarray) -> np.ndarray:
    """Cost of the cells containing ``points`` (..., 2); ``inf`` outside the grid."""
    row, col, inside = cell_of(np.asarray(points, dtype=np.float64), grid)
    return np.where(inside, cost[row, col], np.inf)


def sub_segments(seg_len: np.ndarray, step: float) -> np.ndarray:
    """Number of midpoint-rule pieces per segment: ``max(1, ceil(len / step))``, with a 1e-9
    tolerance so that a segment ``n`` steps long is ``n`` pieces whatever the rounding of its
    endpoints (without it, 83 of the 199 one-cell column steps of a 10 m, 0.05 m grid at
    ``step = res / 4`` got 5 pieces, putting the middle sample on a cell border)."""
    return np.maximum(1, np.ceil(seg_len / step - 1e-9)).astype(np.int64)


def midpoint_samples(p: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Midpoints (Q, 2) and lengths (Q,) of the sub-segments of the (P, 2) polyline ``p``, each
    segment cut into :func:`sub_segments` equal pieces no longer than ``step`` (midpoint rule)."""
    if len(p) < 2:
        return np.empty((0, 2)), np.empty(0)
    seg = np.diff(p, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    pieces = sub_segments(seg_len, step)
    idx = np.repeat(np.arange(len(seg)), pieces)
    k = np.arange(pieces.sum()) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    frac = (k + 0.5) / pieces[idx]
    return p[idx] + frac[:, None] * seg[idx], seg_len[idx] / pieces[idx]


def path_length(path) -> float:
    """Length in metres of the polyline ``path`` (P, 2)."""
    p = _path(path)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def path_cost_integral(path, cost, grid: Grid) -> float:
    """``integral_path c(s) ds`` (unit cost times metres) of the polyline ``path`` (P, 2) over the
    cost map ``cost`` (H, W); ``inf`` if the path touches a lethal cell or leaves the grid."""
    p = _path(path)
    c = as_cost_array(cost, grid)
    mids, lengths = midpoint_samples(p, grid.resolution / 4.0)
    vals = cost_at(c, grid, mids)
    if not np.isfinite(vals).all():
        return math.inf
    return float((vals * lengths).sum())


def objective(path, cost, grid: Grid, cost_weight: float = DEFAULT_COST_WEIGHT) -> float:
    """``L(path) + cost_weight * integral_path c ds`` (metres); ``inf`` through lethal cells."""
    cost_weight = as_number("cost_weight", cost_weight, lo=0.0)
    integral = path_cost_integral(path, cost, grid)
    if math.isinf(integral):  # lethal is lethal even at cost_weight 0 (0 * inf would be NaN)
        return math.inf
    return path_length(path) + cost_weight * integral


def inflate_obstacles(occupancy, grid: Grid, radius: float, *, walls: bool = True) -> np.ndarray:
    """(H, W) bool lethal cells of a disc-shaped robot body of ``radius`` metres (the footprint's
    circumscribed radius) among the obstacles ``occupancy`` (H, W) on ``grid`` (decision 16).

    Cells are squares, and an occupied cell is the whole of its square. A cell is lethal when it is
    occupied, or when its square comes closer than ``radius`` to an occupied cell's square, or
    (``walls``, the default) to the grid's boundary: outside the grid is an obstacle like any
    other. So a disc of ``radius`` about *any* point of a free cell stays inside the grid and off
    every occupied square; a path that keeps to free cells keeps the whole body clear. For
    offset ``(di, dj)`` cells the distance between the two squares is
    ``res * hypot(max(|di| - 1, 0), max(|dj| - 1, 0))``; a wall is ``i * res`` from the square of
    the ``i``-th cell in from it. (Exactly ``radius`` away is a touch, not an overlap: free.)

    Args:
        occupancy: (H, W) bool-like numpy or torch array, True where an obstacle is.
        grid: the :class:`~torchprox.costmap.Grid` of ``occupancy``.
        radius: the body's radius in metres (>= 0).
        walls: whether the grid's boundary is an obstacle (the room's walls); False inflates the
            occupied cells alone (for a local window into a larger map, whose border is not a wall).

    Returns:
        (H, W) bool numpy array, True in lethal cells.

    Raises:
        InvalidInputError: ``occupancy`` not of the grid's shape, or ``radius`` negative or not finite.
    """
    from scipy import ndimage

    occ = occupancy.detach().cpu().numpy() if hasattr(occupancy, "detach") else np.asarray(occupancy)
    occ = occ.astype(bool)
    if occ.shape != tuple(grid.shape):
        raise InvalidInputError(f"occupancy must have the grid's shape {grid.shape}, got {occ.shape}")
    radius = as_number("radius", radius, lo=0.0)
    if walls:
        occ = np.pad(occ, 1, constant_values=True)
    # the distance between two squares is the least centre distance from one square's centre to
    # the other's 3 x 3 block of cells: so the exact Euclidean distance transform (scipy) of the
    # occupied cells grown by their 8 neighbours gives every cell's distance to the nearest square
    grown = ndimage.binary_dilation(occ, structure=np.ones((3, 3), dtype=bool))
    if not grown.any():
        return occ
    lethal = occ | (ndimage.distance_transform_edt(~grown) * float(grid.resolution) < radius - 1e-9)
    return np.ascontiguousarray(lethal[1:-1, 1:-1]) if walls else lethal
