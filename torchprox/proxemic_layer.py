"""A port of the cost model of ROS ``social_navigation_layers``' ProxemicLayer, the social costmap
layer integrators run today, so that our planners can be driven by it and compared with the
fuzzy model.

Source: ``social_navigation_layers/src/proxemic_layer.cpp`` (``ProxemicLayer::updateCosts``,
``gaussian``, ``get_radius``) and ``social_navigation_layers/cfg/ProxemicLayer.cfg`` (defaults:
amplitude 77, covariance 0.25, factor 5, cutoff 10) of the repository DLu/navigation_layers,
branch melodic, by David V. Lu!!, BSD licence; re-implemented here in numpy.

The model: each person at ``(cx, cy)`` m walking with velocity ``v`` m/s costs, at a point at
distance ``h`` m and bearing ``ma`` from them, ``amplitude * exp(-(mx^2 / (2 sx) + my^2 / (2 sy)))``
(costmap_2d units, 0..254), where ``mx, my`` are the offset along and across the walking direction
``atan2(vy, vx)``. In front of the person (the half-plane ``|wrap(ma - angle)| < pi/2``) the
variance along the walking direction is stretched to ``sx = covariance * (1 + factor * |v|)`` m^2
(``sy = covariance``); behind it is isotropic (``sx = sy = covariance``). A standing person has
angle ``atan2(0, 0) = 0`` and stretch 1, so is isotropic all round. Points where the Gaussian is
below ``cutoff`` are left untouched; others get ``max(old, (unsigned char) a)``, so costs are
truncated to integers and several people combine by their maximum, not their sum.

Ported as it is, quirks included:

* the Gaussian is sampled on each person's own window lattice, ``x = ox + (i + 0.5) res`` with
  ``ox`` the window's corner (``cx - base`` or shifted back by the stretched reach), **not** at the
  centre of the map cell ``i + dx`` it is written to (``dx = (int)((ox - x0) / res)``, C++
  truncation toward zero), so a cost can sit up to one cell off the cell centre it is stored in;
* the window is ``(int)((base + point) / res)`` cells square (``base``/``point`` the reaches
  ``sqrt(-2 var ln(cutoff / amplitude))`` behind / ahead) and is clipped to the map; the update
  window is the whole map (``min_i = min_j = 0``, ``max_i = W``, ``max_j = H``);
* the map starts free (zeros); NO_INFORMATION cells never occur;
* ``cutoff >= amplitude`` paints nothing (the source's early return).

Not ported: the people topic, frame transforms (people must be in the grid's frame), keep time,
``updateBounds``, and the robot's perception range (the layer has none).

Scaling to our costs: our planners take dimensionless costs where a lone person's centre costs the
model's amplitude ``A`` (default 1.0), and :func:`torchprox.costmap.to_ros_costmap` writes
``round(252 c / A)``. So a ROS cost ``v`` enters our planners as ``c = A v / 252``, the same
costmap_2d units in both directions (a Nav2 costmap holding both layers would hold these numbers);
the ProxemicLayer's peak of 77 is thus ``0.306 A``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .costmap import MAX_NON_OBSTACLE, Grid
from .errors import InvalidInputError
from .validate import FieldChecks, as_array, check_instance

__all__ = ["ProxemicLayer"]

_INT_LIMIT = 2.0**31  # C++ (int) casts beyond this are undefined behaviour in the source


def _radius(cutoff: float, amplitude: float, var: float) -> float:
    """``get_radius``: the distance (m) at which a Gaussian of variance ``var`` m^2 falls to ``cutoff``."""
    return math.sqrt(-2 * var * math.log(cutoff / amplitude))


def _span(d: int, width: int, size: int) -> tuple[int, int]:
    """The clipped window range ``[start, end)`` for a window of ``width`` cells at map index ``d``
    on a map axis of ``size`` cells, update window ``[0, size)`` (the source's clipping, verbatim)."""
    start, end = 0, width
    if d < 0:
        start = -d
    elif d + width > size:
        end = max(0, size - d)
    if start + d < 0:
        start = -d
    if end + d > size:
        end = size - d
    return start, end


def _gaussian(dx: np.ndarray, dy: np.ndarray, amplitude: float, varx: float, vary: float,
              skew: float) -> np.ndarray:
    """The source's ``gaussian`` on offsets ``dx, dy`` (m) from the person, same operation order."""
    h = np.sqrt(dx * dx + dy * dy)
    angle = np.arctan2(dy, dx)
    mx = np.cos(angle - skew) * h
    my = np.sin(angle - skew) * h
    return amplitude * np.exp(-(mx * mx / (2.0 * varx) + my * my / (2.0 * vary)))


@dataclass(frozen=True)
class ProxemicLayer:
    """The ROS ProxemicLayer's cost model (see the module docstring for the formula and quirks).

    Attributes:
        amplitude: peak cost at a person, costmap_2d units in (0, 254].
        covariance: variance of the Gaussian, m^2 (> 0).
        factor: stretch of the front variance per m/s of walking speed, s/m (>= 0).
        cutoff: costs below this are not painted, costmap_2d units in [1, 254].
        scale_amplitude: our models' amplitude ``A`` (> 0): a ROS cost ``v`` is our ``A v / 252``.
    """

    amplitude: float = 77.0
    covariance: float = 0.25
    factor: float = 5.0
    cutoff: float = 10.0
    scale_amplitude: float = 1.0

    def __post_init__(self) -> None:
        f = FieldChecks(self)
        f.number("amplitude", lo=0.0, hi=254.0, lo_open=True)
        f.number("covariance", lo=0.0, lo_open=True)
        f.number("factor", lo=0.0)
        f.number("cutoff", lo=1.0, hi=254.0)
        f.number("scale_amplitude", lo=0.0, lo_open=True)

    def costmap_2d(self, people, grid: Grid) -> np.ndarray:
        """The layer's costs on ``grid``, exactly as ``ProxemicLayer::updateCosts`` paints a free map.

        Args:
            people: (N, >=4) array-like or tensor, columns x m, y m, vx m/s, vy m/s in the grid's
                frame; further columns are ignored, so the (N, 7) torchprox people tensor
                ``[x, y, vx, vy, heading, gender, relationship]`` is taken as is (the ROS layer
                does not use the heading). N = 0 (or an empty sequence) gives zeros.
            grid: the :class:`~torchprox.costmap.Grid`; row = y index, column = x index.

        Returns:
            (H, W) uint8 costmap_2d costs, 0 (free) up to ``int(amplitude)``.

        Raises:
            InvalidInputError: ``grid`` is not a Grid; ``people`` is not 2-D with >= 4 columns,
                or its x, y, vx, vy hold NaN or infinite values, or a person's window or cell
                index exceeds C++ int range (a speed or distance the source does not define).
        """
        check_instance("grid", grid, Grid)
        p = as_array("people", people)
        if p.ndim == 1 and p.size == 0:  # [] : no people
            p = p.reshape(0, 4)
        if p.ndim != 2 or p.shape[1] < 4:
            raise InvalidInputError(f"people must have shape (N, >=4) [x m, y m, vx m/s, vy m/s, ...], got {p.shape}")
        if not np.isfinite(p[:, :4]).all():
            raise InvalidInputError("people's x, y, vx, vy contain NaN or infinite values")
        h_cells, w_cells = grid.shape
        out = np.zeros((h_cells, w_cells), dtype=np.uint8)
        if len(p) == 0 or self.cutoff >= self.amplitude:
            return out
        res, (x0, y0) = grid.resolution, grid.origin
        amp, covar, cutoff = self.amplitude, self.covariance, self.cutoff
        base = _radius(cutoff, amp, covar)
        for n, (cx, cy, vx, vy) in enumerate(p[:, :4].tolist()):
            angle = math.atan2(vy, vx)
            factor = 1.0 + math.sqrt(vx * vx + vy * vy) * self.factor
            point = _radius(cutoff, amp, covar * factor)
            oy = cy - base if math.sin(angle) > 0 else cy + (point - base) * math.sin(angle) - base
            ox = cx - base if math.cos(angle) >= 0 else cx + (point - base) * math.cos(angle) - base
            cells = ((base + point) / res, (ox - x0) / res, (oy - y0) / res)
            if not all(-_INT_LIMIT < c < _INT_LIMIT for c in cells):
                raise InvalidInputError(f"people[{n}] is too fast or too far from the grid: its window exceeds the "
                                        "C++ int range of costmap_2d cell indices (undefined in the source)")
            width = max(1, int(cells[0]))
            dx, dy = int(cells[1]), int(cells[2])  # worldToMapNoBounds: truncation toward zero
            (si, ei), (sj, ej) = _span(dx, width, w_cells), _span(dy, width, h_cells)
            if si >= ei or sj >= ej:
                continue
            xs = (ox + res / 2) + np.arange(si, ei, dtype=np.float64) * res  # the window's lattice
            ys = (oy + res / 2) + np.arange(sj, ej, dtype=np.float64) * res
            ddx = np.broadcast_to(xs[None, :] - cx, (ej - sj, ei - si))
            ddy = np.broadcast_to(ys[:, None] - cy, (ej - sj, ei - si))
            diff = np.fmod(np.arctan2(ddy, ddx) - angle + math.pi, 2 * math.pi)  # shortest_angular_distance
            diff = np.where(diff <= 0, diff + math.pi, diff - math.pi)
            a = np.where(np.abs(diff) < math.pi / 2, _gaussian(ddx, ddy, amp, covar * factor, covar, angle),
                         _gaussian(ddx, ddy, amp, covar, covar, 0.0))
            value = np.where(a < cutoff, 0, a).astype(np.uint8)  # (unsigned char) a truncates
            view = out[dy + sj:dy + ej, dx + si:dx + ei]
            np.maximum(view, value, out=view)
        return out

    def cost_map(self, people, head, grid: Grid) -> np.ndarray:
        """The layer's costs in our planners' units, ``costmap_2d(people, grid) * scale_amplitude / 252``.

        The interface the closed-loop simulator calls for every cost model.

        Args:
            people: (N, >=4) people, as for :meth:`costmap_2d` (the (N, 7) tensor or array).
            head: (2,) the robot's head floor point, m; accepted and ignored (the ROS layer has no
                perception range).
            grid: the :class:`~torchprox.costmap.Grid`.

        Returns:
            (H, W) float64 dimensionless costs, ``scale_amplitude * amplitude / 252`` at most.
        """
        return self.costmap_2d(people, grid).astype(np.float64) * self.scale_amplitude / float(MAX_NON_OBSTACLE)
