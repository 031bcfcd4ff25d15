"""Social cost maps on a grid (eq. 3.1 sampled at cell centres), merged with a static map, and
their conversion to ROS ``costmap_2d`` values.

Grid convention: row ``r`` covers ``y in [y0 + r*res, y0 + (r+1)*res)`` and column ``c`` covers
``x in [x0 + c*res, ...)``; maps are ``(..., H, W)`` tensors indexed ``[row, col]`` (y, then x),
and a cell's cost is the cost at its centre.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from .errors import InvalidInputError
from .social import SocialModel, grid_gaussian_sum
from .validate import as_float_tensor, check_finite, check_instance, check_number, check_range

__all__ = [
    "FREE_SPACE",
    "INSCRIBED_OBSTACLE",
    "LETHAL_OBSTACLE",
    "MAX_GRID_CELLS",
    "MAX_NON_OBSTACLE",
    "Grid",
    "grid_cells",
    "merge_static",
    "social_cost_map",
    "to_ros_costmap",
]

#: ``costmap_2d`` values: 0 free .. 252 highest non-obstacle cost, 253 inscribed, 254 lethal;
#: 255 (unknown) is never written.
FREE_SPACE = 0
MAX_NON_OBSTACLE = 252
INSCRIBED_OBSTACLE = 253
LETHAL_OBSTACLE = 254

#: The most cells (``H * W``) a :class:`Grid` may have: 16 million, e.g. 4000 x 4000 cells, a
#: 200 m x 200 m floor at 5 cm (64 MB per float32 map). The thesis' rooms are 160 x 200 = 32,000
#: cells; a scenario file or an argument asking for 1e14 cells fails here, naming the limit,
#: instead of exhausting memory.
MAX_GRID_CELLS = 16_000_000


def grid_cells(size: tuple[float, float], resolution: float) -> float:
    """How many cells :meth:`Grid.from_size` would make for ``size = (width m, height m)`` at
    ``resolution`` m: a float, ``inf`` when it overflows (compare it with :data:`MAX_GRID_CELLS`
    before building anything)."""
    try:
        w, h = (max(1.0, math.ceil(s / resolution - 1e-9)) for s in size)
    except (OverflowError, ValueError, ZeroDivisionError):  # inf or nan cells
        return math.inf
    return float(w) * float(h)


@dataclass(frozen=True)
class Grid:
    """A regular 2-D grid.

    Attributes:
        origin: (x0, y0) of the lower-left corner of cell [0, 0], metres.
        shape: (H, W) rows (along y) and columns (along x); ``H * W`` at most
            :data:`MAX_GRID_CELLS`.
        resolution: cell side in metres (> 0).
    """

    origin: tuple[float, float]
    shape: tuple[int, int]
    resolution: float

    def __post_init__(self) -> None:
        if len(self.origin) != 2 or not all(math.isfinite(float(v)) for v in self.origin):
            raise InvalidInputError(f"origin must be two finite numbers (m), got {self.origin!r}")
        if len(self.shape) != 2 or not all(isinstance(n, int) and not isinstance(n, bool) and n > 0
                                           for n in self.shape):
            raise InvalidInputError(f"shape must be two positive ints (H, W), got {self.shape!r}")
        h, w = self.shape
        if h * w > MAX_GRID_CELLS:
            raise InvalidInputError(f"a {h} x {w} grid has {h * w:.1e} cells, more than the {MAX_GRID_CELLS:,}-cell "
                                    "limit (torchprox.costmap.MAX_GRID_CELLS)")
        check_number("resolution", self.resolution, lo=0.0, lo_open=True, what="a positive number of metres")

    @classmethod
    def from_size(cls, origin: tuple[float, float], size: tuple[float, float], resolution: float) -> Grid:
        """Grid covering ``size = (width_m, height_m)`` from ``origin`` (cells rounded up)."""
        if not all(math.isfinite(s) and s > 0 for s in size):
            raise InvalidInputError(f"size must be two positive widths (m), got {size!r}")
        check_number("resolution", resolution, lo=0.0, lo_open=True, what="a positive number of metres")
        cells = grid_cells(size, resolution)
        if cells > MAX_GRID_CELLS:
            raise InvalidInputError(f"a {size[0]:g} m x {size[1]:g} m grid at resolution {resolution:g} m has "
                                    f"{cells:.1e} cells, more than the {MAX_GRID_CELLS:,}-cell limit "
                                    "(torchprox.costmap.MAX_GRID_CELLS)")
        w, h = (max(1, math.ceil(s / resolution - 1e-9)) for s in size)
        return cls((float(origin[0]), float(origin[1])), (h, w), float(resolution))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) in metres, for ``matplotlib.imshow(..., origin="lower")``."""
        x0, y0 = self.origin
        h, w = self.shape
        return (x0, x0 + w * self.resolution, y0, y0 + h * self.resolution)

    def axes(self, dtype: torch.dtype = torch.float32, device=None) -> tuple[torch.Tensor, torch.Tensor]:
        """Cell-centre coordinates: columns' x (W,) and rows' y (H,), metres."""
        h, w = self.shape
        x0, y0 = self.origin
        xs = x0 + (torch.arange(w, dtype=dtype, device=device) + 0.5) * self.resolution
        ys = y0 + (torch.arange(h, dtype=dtype, device=device) + 0.5) * self.resolution
        return xs, ys

    def points(self, dtype: torch.dtype = torch.float32, device=None) -> torch.Tensor:
        """(H*W, 2) cell centres (x, y) in metres, row-major."""
        xs, ys = self.axes(dtype, device)
        yy, xx = torch.meshgrid(ys, xs, indexing="ij")
        return torch.stack([xx.reshape(-1), yy.reshape(-1)], -1)


def social_cost_map(
    model: SocialModel | Sequence[SocialModel],
    people,
    robot,
    grid: Grid,
    *,
    valid: torch.Tensor | None = None,
    cutoff: float | None = None,
    compiled: bool = False,
) -> torch.Tensor:
    """The social cost ``F`` (eq. 3.1) at every cell centre of ``grid``.

    Args:
        model: a :class:`SocialModel`, or a sequence of them (parameter sets) stacked on a new
            leading dimension.
        people: (..., N, 7) people tensor (see :class:`SocialModel`); leading dims are scenes.
        robot: (..., 2) floor point (x, y) m of the robot's head frame per scene, from which the
            perception range is measured (decision 14).
        grid: the :class:`Grid`.
        valid: optional (..., N) bool mask of real people (scenes padded to the same N).
        cutoff: optional cost below which a cell is set to 0 (like ROS' proxemic layer cutoff).
        compiled: evaluate with the grid-separable kernel fused by ``torch.compile`` (about 4x
            faster on large maps, a few seconds to compile on first use; same values). The
            default evaluates ``model(people, cell_centres, robot)`` in cache-sized tiles.

    Returns:
        (..., H, W) costs (dimensionless, ``A`` at a lone person's centre), or (P, ..., H, W)
        for P parameter sets.

    Raises:
        InvalidInputError: ``model`` is neither a :class:`SocialModel` nor a non-empty sequence of
            them, ``grid`` is not a :class:`Grid`, ``cutoff`` is negative or not finite, or
            the model refuses ``people``, ``robot`` or ``valid``.

    Examples:
        >>> import torch
        >>> from torchprox.social import SocialModel
        >>> model = SocialModel.from_preset("thesis-initial")
        >>> person = torch.tensor([[2.0, 1.5, 0.0, 0.0, 0.0, 0.0, 1.0]])  # x, y, vx, vy, heading, gender, rel.
        >>> grid = Grid((0.0, 0.0), (30, 40), 0.1)  # 4 m x 3 m at 0.1 m
        >>> cost = social_cost_map(model, person, torch.tensor([0.0, 1.5]), grid)
        >>> tuple(cost.shape), round(cost.max().item(), 3)  # (H, W); the cells nearest the centre
        ((30, 40), 0.99)
    """
    if not isinstance(model, SocialModel):
        models = list(model)
        if not models or not all(isinstance(m, SocialModel) for m in models):
            raise InvalidInputError("model must be a SocialModel or a non-empty sequence of SocialModel")
        return torch.stack([social_cost_map(m, people, robot, grid, valid=valid, cutoff=cutoff, compiled=compiled)
                            for m in models])
    check_instance("grid", grid, Grid)
    if cutoff is not None:
        check_number("cutoff", cutoff, lo=0.0, what="a non-negative cost")
    if compiled:
        xs, ys = grid.axes(model.dtype, model.device)
        terms = model.person_terms(people, robot)
        cost = _compiled_grid_sum()(xs, ys, terms, model.amplitudes(terms, valid))
    else:
        pts = grid.points(model.dtype, model.device)
        cost = model(people, pts, robot, valid=valid)
        cost = cost.reshape(*cost.shape[:-1], *grid.shape)
    if cutoff is not None:
        cost = torch.where(cost < cutoff, torch.zeros_like(cost), cost)
    return cost


@functools.cache
def _compiled_grid_sum():
    # torch's default automatic dynamism: the first grid shape gets a static kernel tuned to it (a
    # robot keeps one map size), later shapes one dynamic kernel instead of a recompile each
    return torch.compile(grid_gaussian_sum)


def _occupied(occupancy, occupied_thresh: float, like: torch.Tensor) -> torch.Tensor:
    occ = occupancy if isinstance(occupancy, torch.Tensor) else torch.as_tensor(occupancy)
    if occ.dtype == torch.bool:
        mask = occ
    else:
        occ = as_float_tensor("occupancy", occ, like.dtype, like.device)
        check_range("occupancy", occ, 0.0, 1.0)
        mask = occ > occupied_thresh
    if mask.shape[-2:] != like.shape[-2:]:
        raise InvalidInputError(f"occupancy must have the map's shape (..., {like.shape[-2]}, {like.shape[-1]}), "
                                f"got {tuple(mask.shape)}")
    return mask.to(like.device)


def merge_static(
    social: torch.Tensor, occupancy, *, occupied_thresh: float = 0.65, lethal: float = math.inf
) -> torch.Tensor:
    """Merge a social cost map with a static occupancy map (thesis §3.1, Fig. 3.1).

    Args:
        social: (..., H, W) social costs.
        occupancy: (H, W) or (..., H, W) bool, or occupancy probability in [0, 1] (map_server
            convention: occupied where ``p > occupied_thresh``).
        lethal: cost written in occupied cells (default ``inf``: impassable).

    Returns:
        (..., H, W) merged costs: ``lethal`` where occupied, the social cost elsewhere.
    """
    check_finite("social", social)
    mask = _occupied(occupancy, occupied_thresh, social)
    return torch.where(mask, torch.full_like(social, lethal), social)


def to_ros_costmap(
    cost: torch.Tensor,
    *,
    max_cost: float = 1.0,
    occupancy=None,
    inscribed: torch.Tensor | None = None,
    occupied_thresh: float = 0.65,
) -> torch.Tensor:
    """Convert costs to ``costmap_2d`` values (uint8).

    Finite costs are scaled linearly, ``round(252 * cost / max_cost)``, clipped to 0..252;
    infinite costs and occupied cells become 254 (lethal); ``inscribed`` cells (bool mask, e.g.
    within the robot's inscribed radius of an obstacle) become 253. 255 is never written.

    Args:
        cost: (..., H, W) non-negative costs (``inf`` allowed for lethal cells).
        max_cost: the cost that maps to 252 (> 0), e.g. the model's amplitude ``A``.
        occupancy: optional static map as in :func:`merge_static`.
        inscribed: optional (..., H, W) bool mask.
    """
    check_number("max_cost", max_cost, lo=0.0, lo_open=True, what="a positive finite number")
    if not isinstance(cost, torch.Tensor) or not cost.is_floating_point():
        raise InvalidInputError("cost must be a floating-point tensor")
    if bool(torch.isnan(cost).any()):
        raise InvalidInputError("cost contains NaN")
    if bool((cost < 0).any()):
        raise InvalidInputError(f"cost must be >= 0, got a minimum of {cost.min().item():.6g}")
    lethal = torch.isinf(cost)
    finite = torch.where(lethal, torch.zeros_like(cost), cost)
    out = torch.round(finite / max_cost * MAX_NON_OBSTACLE).clamp(0, MAX_NON_OBSTACLE).to(torch.uint8)
    if inscribed is not None:
        if not isinstance(inscribed, torch.Tensor) or inscribed.dtype != torch.bool \
                or inscribed.shape[-2:] != cost.shape[-2:]:
            raise InvalidInputError("inscribed must be a bool tensor mask with the map's (H, W)")
        out = out.masked_fill(inscribed.to(cost.device), INSCRIBED_OBSTACLE)
    if occupancy is not None:
        lethal = lethal | _occupied(occupancy, occupied_thresh, cost)
    return out.masked_fill(lethal, LETHAL_OBSTACLE)
